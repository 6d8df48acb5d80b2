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
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

# the design size (scale 1) and the clamp of a window's own scale: below 0.75 the default
# font is no longer readable (15 px hint text -> 11 px); 4K (3840×2160) is scale 3
from levels.view import DESIGN_SIZE, MAX_SCALE, MIN_SCALE, fit_text

__all__ = [
    "Layout",
    "fit_text",
    "ink_findings",
    "layout_findings",
    "layout_problems",
    "min_text_height",
    "scaled_theme",
    "text_findings",
    "ui_scale",
]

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


#: the pygame_gui element types that draw text. pygame_gui 0.6.14 never reads the
#: theme's ``defaults.font`` for them (each falls back to its own built-in 14 pt font),
#: so :func:`scaled_theme` gives every one of them the default font explicitly.
TEXT_ELEMENTS: tuple[str, ...] = (
    "button",
    "label",
    "text_box",
    "text_entry_line",
    "text_entry_box",
    "drop_down_menu",
    "selection_list",
    "tool_tip",
    "panel",
    "window",
    "horizontal_slider",
)


#: lengths in a theme block's ``misc`` that hold text, so they scale with the fonts
SCALED_MISC: tuple[str, ...] = ("list_item_height",)


def scaled_theme(theme: Mapping[str, Any], scale: float) -> dict[str, Any]:
    """A copy of a pygame_gui theme dict with every font size × ``scale``.

    Every element type of :data:`TEXT_ELEMENTS` without a font of its own gets
    the theme's ``defaults.font`` (pygame_gui would not use it otherwise), so
    buttons, labels, drop-downs, text entries, selection lists and text boxes
    scale with the titles; the rows of lists (:data:`SCALED_MISC`) scale with
    them. Borders and shadows stay as they are (1-2 px lines look right at any
    size).
    """
    out = copy.deepcopy(dict(theme))
    defaults = out.get("defaults")
    default_font = defaults.get("font") if isinstance(defaults, dict) else None
    if isinstance(default_font, dict):
        for kind in TEXT_ELEMENTS:
            block = out.setdefault(kind, {})
            if isinstance(block, dict) and "font" not in block:
                block["font"] = dict(default_font)
    for block in out.values():
        if isinstance(block, dict):
            font = block.get("font")
            if isinstance(font, dict) and "size" in font:
                font["size"] = _scale_px(font["size"], scale)
            misc = block.get("misc")
            if isinstance(misc, dict):
                for key in SCALED_MISC:
                    if key in misc:
                        misc[key] = _scale_px(misc[key], scale)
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
    """What does not fit on a built pygame_gui screen of ``window_size`` px, one line each
    (``widget problem``; see :func:`layout_findings`)."""
    return [f"{widget} {problem}" for widget, problem in layout_findings(manager, window_size)]


def layout_findings(manager: Any, window_size: tuple[int, int]) -> list[tuple[str, str]]:
    """(widget, problem) pairs of a built pygame_gui screen of ``window_size`` px:

    - a widget that reaches outside the window (widgets in a scrolling container:
      outside the container's width; vertical overflow is what it scrolls);
    - a label whose text is wider or taller than its rect (pygame_gui cuts it);
    - a button, text entry or drop-down whose text is taller than its rect, or a
      button whose text is wider (pygame_gui cuts both);
    - a text box whose text needs a scroll bar (the help texts must show whole),
      unless it was made with ``#scrolling`` in its object id.
    """
    from pygame_gui.elements import UIButton, UIDropDownMenu, UILabel, UITextBox, UITextEntryLine

    problems: list[tuple[str, str]] = []
    w, h = window_size
    for el in _visible_elements(manager):
        r = el.rect
        name = f"{type(el).__name__}({_describe(el)!r})"
        area = _scroll_view(el)
        if area is not None:
            if r.left < area.left - 1 or r.right > area.right + 1:
                problems.append(
                    (name, f"at {tuple(r)} sticks out of its scroll area {tuple(area)}")
                )
        elif r.width > 0 and (r.left < 0 or r.top < 0 or r.right > w or r.bottom > h):
            problems.append((name, f"at {tuple(r)} lies outside the {w}x{h} window"))
        if isinstance(el, UILabel):
            tw, th = _text_size(el, el.text)
            if tw > el.relative_rect.width or th > el.relative_rect.height:
                problems.append(
                    (name, f"is too small: text {tw}x{th} px in {tuple(el.relative_rect.size)}")
                )
        elif isinstance(el, UIButton) and isinstance(getattr(el, "text", None), str):
            tw, th = _text_size(el, el.text)
            if th > el.relative_rect.height or tw > el.relative_rect.width - 4:
                problems.append(
                    (name, f"cuts its text: {tw}x{th} px in {tuple(el.relative_rect.size)}")
                )
        elif isinstance(el, UITextEntryLine):
            _tw, th = _text_size(el, "Ag")
            if th > el.relative_rect.height - 2:
                problems.append(
                    (name, f"is lower than its text: {th} px in {el.relative_rect.height} px")
                )
        elif isinstance(el, UITextBox) and not isinstance(el, UIDropDownMenu):
            ids = getattr(el, "object_ids", None) or []
            if getattr(el, "scroll_bar", None) is not None and "#scrolling" not in ids:
                problems.append((name, f"at {tuple(r)} needs scrolling: its text is cut off"))
    return problems


# -- text as drawn: what a captured frame shows --------------------------------------
#: the smallest text a screen may draw, in design px (Noto Sans size at scale 1)
MIN_FONT_PX = 12
#: Noto Sans: line height / size, and capital height / size
LINE_PER_PX = 1.36
CAP_PER_PX = 0.72


def min_text_height(scale: float) -> int:
    """The smallest line height (px) a text may have at UI ``scale`` (:data:`MIN_FONT_PX`)."""
    return math.floor(MIN_FONT_PX * LINE_PER_PX * scale * 0.9)


def text_findings(
    texts: Sequence[Any], window_size: tuple[int, int], scale: float
) -> list[tuple[str, str]]:
    """(text, problem) pairs of the texts one scene drew (``levels.view.TextDraw`` records):

    - a text smaller than :func:`min_text_height` at this scale;
    - a text cut by the surface or clip it was drawn into, or outside the window;
    - two texts whose glyphs overlap (a shadow under its own text, and a banner three
      times the other's size over it, excepted).
    """
    import pygame

    out: list[tuple[str, str]] = []
    window = pygame.Rect(0, 0, *window_size)
    least = min_text_height(scale)
    seen: set[tuple[str, str]] = set()

    def add(widget: str, problem: str) -> None:
        if (widget, problem) not in seen:
            seen.add((widget, problem))
            out.append((widget, problem))

    for t in texts:
        if not t.text.strip():
            continue
        name = f"text({t.text[:40]!r})"
        ink = pygame.Rect(t.ink)
        if ink.width == 0 or ink.height == 0:
            continue
        if t.height < least:
            add(name, f"is too small: {t.height} px high, at least {least} px at scale {scale:g}")
        box = pygame.Rect(t.box)
        if not window.contains(ink):
            add(name, f"at {tuple(ink)} lies outside the {window_size[0]}x{window_size[1]} window")
        elif not box.inflate(2, 2).contains(ink):
            add(name, f"at {tuple(ink)} is cut by its box {tuple(box)}")
    inks = [(t, pygame.Rect(t.ink)) for t in texts if t.text.strip()]
    for i, (a, ra) in enumerate(inks):
        for b, rb in inks[i + 1 :]:
            if not ra.colliderect(rb):
                continue
            both = ra.clip(rb)
            if both.width < 2 or both.height < 2:
                continue
            if a.text == b.text and abs(ra.x - rb.x) <= 8 * scale and abs(ra.y - rb.y) <= 8 * scale:
                continue  # a shadow or outline under its own text
            if max(a.height, b.height) >= 3 * min(a.height, b.height):
                continue  # a banner over the game (3, 2, 1): meant to cover what is under it
            add(f"text({a.text[:40]!r})", f"overlaps text({b.text[:40]!r}) at {tuple(both)}")
    return out


def _has_cap(text: str) -> bool:
    return any(c.isdigit() or (c.isalpha() and c.isupper()) for c in text)


def ink_findings(
    manager: Any,
    frame: Any,
    window_size: tuple[int, int],
    scale: float,
    offset: tuple[int, int] = (0, 0),
) -> list[tuple[str, str]]:
    """(widget, problem) pairs from the glyphs the widgets left in a captured ``frame``.

    For every visible label, button and text entry whose text has a capital or a
    digit, the height of what its text drew (pixels unlike the widget's own
    background, inside its border) must reach a capital letter's height at
    :data:`MIN_FONT_PX` × ``scale``: this catches a font the theme did not reach.
    """
    import numpy as np
    import pygame
    from pygame_gui.elements import UIButton, UILabel, UITextEntryLine

    out: list[tuple[str, str]] = []
    least = math.floor(MIN_FONT_PX * CAP_PER_PX * scale * 0.85)
    bounds = frame.get_rect()
    for el in _visible_elements(manager):
        if not isinstance(el, UILabel | UIButton | UITextEntryLine):
            continue
        text = el.get_text() if isinstance(el, UITextEntryLine) else getattr(el, "text", "")
        if not isinstance(text, str) or not _has_cap(text):
            continue
        view = _scroll_view(el)
        if view is not None and not view.contains(el.rect):
            continue  # scrolled partly out of sight: its text is meant to be cut
        inset = 3 if isinstance(el, UIButton | UITextEntryLine) else 0
        r = el.rect.move(offset).inflate(-2 * inset, -2 * inset).clip(bounds)
        if r.width < 4 or r.height < 4:
            continue
        pixels = pygame.surfarray.pixels3d(frame.subsurface(r)).astype(np.int16)
        flat = pixels.reshape(-1, 3)
        packed = (flat[:, 0].astype(np.int32) << 16) | (flat[:, 1] << 8) | flat[:, 2]
        values, counts = np.unique(packed, return_counts=True)
        bg = values[np.argmax(counts)]
        bg_rgb = np.array([(bg >> 16) & 255, (bg >> 8) & 255, bg & 255], dtype=np.int16)
        ink = np.abs(pixels - bg_rgb).max(axis=2) > 60
        rows = np.flatnonzero(ink.any(axis=0))
        if rows.size == 0:
            continue
        height = int(rows[-1] - rows[0] + 1)
        if height < least:
            name = f"{type(el).__name__}({_describe(el)!r})"
            out.append(
                (name, f"draws its text {height} px high, at least {least} px at scale {scale:g}")
            )
    return out


def _describe(el: Any) -> str:
    text = getattr(el, "text", None)
    if isinstance(text, str) and text:
        return text[:40]
    ids = getattr(el, "object_ids", None)
    return str(ids[-1]) if ids else ""
