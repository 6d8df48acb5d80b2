"""UI scaling and layout checks for every screen, from 640×360 to 4K.

The UI is designed at 1280×720 (scale 1). A window of another size gets the
scale ``min(w/1280, h/720)``, clamped to [:data:`MIN_SCALE`, :data:`MAX_SCALE`],
times the user's ``ui_scale`` setting (:data:`SETTING_RANGE`). Screens size
their widgets with :meth:`Layout.px` and the pygame_gui theme's fonts follow
the same scale (:func:`scaled_theme`).

:func:`layout_problems` lists what does not fit on a built screen: a widget
outside the window (or outside its container), a label too small for its text,
a text box whose text needs scrolling. The layout test runs it over every
screen at several window sizes.

No pygame at import time.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from levels.view import fit_text

__all__ = ["Layout", "fit_text", "layout_problems", "scaled_theme", "ui_scale"]

DESIGN_SIZE = (1280, 720)
#: below this the default font is no longer readable (15 px hint text -> 11 px)
MIN_SCALE = 0.75
#: 4K (3840×2160) is scale 3
MAX_SCALE = 4.0
#: the user's ``ui_scale`` setting multiplies the window's scale
SETTING_RANGE = (0.75, 2.0)
#: the choices the settings offer, as (label, factor)
SCALE_CHOICES: tuple[tuple[str, float], ...] = (
    ("small", 0.85),
    ("normal", 1.0),
    ("large", 1.25),
    ("huge", 1.5),
)


def ui_scale(size: tuple[int, int], setting: float = 1.0) -> float:
    """The UI scale of a window of ``size`` px: ``min(w/1280, h/720)`` clamped, × ``setting``.

    ``setting`` is clamped to :data:`SETTING_RANGE` (NaN counts as 1). The
    result lies in [MIN_SCALE·0.75, MAX_SCALE·2]; it is rounded to 1/20 so that
    small resizes reuse the same fonts.
    """
    w, h = size
    base = min(w / DESIGN_SIZE[0], h / DESIGN_SIZE[1])
    base = min(MAX_SCALE, max(MIN_SCALE, base))
    s = float(setting) if math.isfinite(float(setting)) else 1.0
    s = min(SETTING_RANGE[1], max(SETTING_RANGE[0], s))
    return round(base * s * 20) / 20


@dataclass(frozen=True)
class Layout:
    """Lengths for one window: ``px(v)`` is ``v`` design pixels at this scale."""

    size: tuple[int, int]
    scale: float

    @classmethod
    def for_window(cls, size: tuple[int, int], setting: float = 1.0) -> Layout:
        return cls((int(size[0]), int(size[1])), ui_scale(size, setting))

    @property
    def w(self) -> int:
        return self.size[0]

    @property
    def h(self) -> int:
        return self.size[1]

    def px(self, v: float) -> int:
        return max(1, round(v * self.scale))

    @property
    def margin(self) -> int:
        return self.px(16)

    @property
    def row_h(self) -> int:
        """Height of a one-line widget (button, entry, drop-down)."""
        return self.px(36)

    @property
    def gap(self) -> int:
        return self.px(8)

    def column(self, design_width: float) -> tuple[int, int]:
        """(x, width) of a centred column ``design_width`` wide that fits between the margins."""
        width = min(self.px(design_width), self.w - 2 * self.margin)
        return (self.w - width) // 2, width


def _scale_px(text: Any, scale: float) -> Any:
    try:
        return str(max(1, round(float(text) * scale)))
    except (TypeError, ValueError):
        return text


def scaled_theme(theme: Mapping[str, Any], scale: float) -> dict[str, Any]:
    """A copy of a pygame_gui theme dict with every font size × ``scale``.

    Borders and shadows stay as they are (1-2 px lines look right at any size).
    """
    out = copy.deepcopy(dict(theme))
    for block in out.values():
        if isinstance(block, dict):
            font = block.get("font")
            if isinstance(font, dict) and "size" in font:
                font["size"] = _scale_px(font["size"], scale)
    return out


# -- checks -----------------------------------------------------------------------
def _collapsed(el: Any) -> bool:
    """True inside a widget shrunk to nothing (an unneeded scroll bar is 0 px wide)."""
    seen: set[int] = set()
    c: Any = el
    while c is not None and id(c) not in seen:
        seen.add(id(c))
        if c.rect.width == 0 or not getattr(c, "visible", True):
            return True
        owner = getattr(c, "parent_element", None)
        c = owner if owner is not None else getattr(c, "ui_container", None)
    return False


def _visible_elements(manager: Any) -> list[Any]:
    out = []
    for el in manager.get_sprite_group().sprites():
        if _collapsed(el):
            continue
        if type(el).__name__ == "UIContainer":  # invisible; its widgets are checked
            continue
        out.append(el)
    return out


def _scroll_view(el: Any) -> Any:
    """The visible rect of the scrolling container whose scrolled area holds ``el``, or None."""
    c = getattr(el, "ui_container", None)
    seen: set[int] = set()
    scrolled = False
    while c is not None and id(c) not in seen:  # the root container is its own container
        seen.add(id(c))
        ids = getattr(c, "object_ids", None) or []
        if ids and ids[-1] == "#scrollable_container":
            scrolled = True
        elif scrolled and ids and ids[-1] == "#view_container":
            return c.rect
        c = getattr(c, "ui_container", None)
    return None


def _text_size(el: Any, text: str) -> tuple[int, int]:
    font = getattr(el, "font", None)
    if font is None or not text:
        return (0, 0)
    return tuple(font.get_rect(text).size)


def layout_problems(manager: Any, window_size: tuple[int, int]) -> list[str]:
    """What does not fit on a built pygame_gui screen of ``window_size`` px.

    - a widget that reaches outside the window (widgets in a scrolling container:
      outside the container's width; vertical overflow is what it scrolls);
    - a label whose text is wider or taller than its rect (pygame_gui cuts it);
    - a text box whose text needs a scroll bar (the help texts must show whole),
      unless it was made with ``#scrolling`` in its object id.
    """
    from pygame_gui.elements import UIDropDownMenu, UILabel, UITextBox

    problems: list[str] = []
    w, h = window_size
    for el in _visible_elements(manager):
        r = el.rect
        name = f"{type(el).__name__}({_describe(el)!r})"
        area = _scroll_view(el)
        if area is not None:
            if r.left < area.left - 1 or r.right > area.right + 1:
                problems.append(f"{name} at {tuple(r)} sticks out of its scroll area {tuple(area)}")
        elif r.width > 0 and (r.left < 0 or r.top < 0 or r.right > w or r.bottom > h):
            problems.append(f"{name} at {tuple(r)} lies outside the {w}x{h} window")
        if isinstance(el, UILabel):
            tw, th = _text_size(el, el.text)
            if tw > el.relative_rect.width or th > el.relative_rect.height:
                problems.append(
                    f"{name} is too small: text {tw}x{th} px in {el.relative_rect.size}"
                )
        elif isinstance(el, UITextBox) and not isinstance(el, UIDropDownMenu):
            ids = getattr(el, "object_ids", None) or []
            if getattr(el, "scroll_bar", None) is not None and "#scrolling" not in ids:
                problems.append(f"{name} at {tuple(r)} needs scrolling: its text is cut off")
    return problems


def _describe(el: Any) -> str:
    text = getattr(el, "text", None)
    if isinstance(text, str) and text:
        return text[:40]
    ids = getattr(el, "object_ids", None)
    return str(ids[-1]) if ids else ""


