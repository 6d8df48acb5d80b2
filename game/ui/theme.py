"""The app's look: one font family, a colour-blind-safe palette, a high-contrast mode.

The palettes, the font and the text cache live in :mod:`levels.view` (game
views are below ``game/`` and may not import it); this module is the app's
side of them:

- :func:`font` is the one font of the app (Noto Sans, the family pygame_gui
  draws the menus with), used by every game view and the instruction
  screen; :func:`ui_font` is the same font sized like pygame's default font,
  behind ``App.font`` (the HUD, results charts, notices);
- :func:`palette_for` picks the palette from the per-user settings: the
  ``[app]`` key ``high_contrast = true`` selects :data:`HIGH_CONTRAST`,
  anything else the Okabe–Ito based :data:`STANDARD`;
- :func:`apply_palette` hands the palette to a game view that takes one
  (``set_palette``), so the HUD, the instruction screen and the game agree;
- :func:`gui_theme` is the pygame_gui theme (``game/ui/theme.json``) recoloured
  for a palette, for the menus' ``UIManager`` (a dict pygame_gui accepts as a
  theme).
"""

from __future__ import annotations

import copy
import json
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any  # Any: pygame_gui theme values (JSON)

from levels.view import (
    HIGH_CONTRAST,
    PALETTES,
    STANDARD,
    Palette,
    TextCache,
    contrast_ratio,
    font,
    font_path,
    palette_named,
)

if TYPE_CHECKING:
    from game.runtime.settings import UserSettings
    from levels.base import LevelView

__all__ = [
    "HIGH_CONTRAST",
    "PALETTES",
    "STANDARD",
    "Palette",
    "TextCache",
    "apply_palette",
    "apply_text_scale",
    "contrast_ratio",
    "font",
    "font_path",
    "gui_theme",
    "palette_for",
    "palette_named",
    "ui_font",
]

THEME_JSON = Path(__file__).with_name("theme.json")
#: the per-user settings key (``[app]`` table) that turns high contrast on
HIGH_CONTRAST_KEY = "high_contrast"


#: Noto Sans at this fraction of a size is as wide as pygame's default font at that size
DEFAULT_FONT_WIDTH = 0.7


def ui_font(px: int, bold: bool = False) -> Any:
    """The app's font for a layout made with pygame's default font at ``px``.

    Noto Sans draws a text about 1.4 times as wide as pygame's default font
    at the same size, so the size is scaled by :data:`DEFAULT_FONT_WIDTH`:
    the menus' family, the old widths (``App.font`` callers keep their layout).
    """
    return font(max(6, round(px * DEFAULT_FONT_WIDTH)), bold)


def palette_for(settings: UserSettings | Mapping[str, Any] | None) -> Palette:
    """The palette the user's settings ask for (``high_contrast = true``), else the standard one.

    ``settings`` is anything with ``get(key)`` (``game.runtime.settings.UserSettings``,
    a dict) or None. A setting that is not a boolean is ignored (standard).
    """
    if settings is None:
        return STANDARD
    try:
        value = settings.get(HIGH_CONTRAST_KEY)
    except Exception:  # an unreadable settings file must not keep a game from starting
        return STANDARD
    return HIGH_CONTRAST if value is True else STANDARD


def apply_palette(view: LevelView, palette: Palette) -> bool:
    """Give ``view`` the palette when it takes one; True when it did."""
    setter = getattr(view, "set_palette", None)
    if not callable(setter):
        return False
    setter(palette)
    return True


def apply_text_scale(view: LevelView, factor: float) -> bool:
    """Give ``view`` the user's text size (``ui_scale``) when it takes one; True when it did."""
    setter = getattr(view, "set_text_scale", None)
    if not callable(setter):
        return False
    setter(factor)
    return True


def _hex(rgb: tuple[int, int, int]) -> str:
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def gui_theme(palette: Palette = STANDARD, base: Mapping[str, Any] | None = None) -> dict:
    """The menus' pygame_gui theme for ``palette``: ``theme.json`` with its colours replaced.

    The standard palette returns the theme unchanged (its colours were chosen
    with it); high contrast sets black backgrounds, white text and borders
    and a yellow selection, on every element block of the theme.
    """
    theme = copy.deepcopy(dict(base) if base is not None else json.loads(THEME_JSON.read_text()))
    if palette == STANDARD:
        return theme
    colours = {
        "normal_bg": _hex(palette.panel),
        "hovered_bg": _hex(palette.line),
        "disabled_bg": _hex(palette.bg),
        "selected_bg": _hex(palette.accent),
        "active_bg": _hex(palette.accent),
        "dark_bg": _hex(palette.bg),
        "normal_text": _hex(palette.text),
        "hovered_text": _hex(palette.accent),
        "selected_text": _hex(palette.bg),
        "disabled_text": _hex(palette.dim),
        "normal_border": _hex(palette.text),
        "hovered_border": _hex(palette.accent),
        "text_cursor": _hex(palette.text),
    }
    #: text that carries a meaning keeps it: a message, an error, a hint
    meaning = {"#message": palette.good, "#error": palette.warn, "#hint": palette.dim,
               "#centre_hint": palette.dim}  # fmt: skip
    for name, block in theme.items():
        if not isinstance(block, dict):
            continue
        own = block.setdefault("colours", {})
        for key in list(own) or list(colours):
            if key in colours and not str(own.get(key, "")).endswith("00000000"):
                own[key] = colours[key]  # transparent backgrounds stay transparent
        if name in meaning:
            own["normal_text"] = _hex(meaning[name])
    return theme
