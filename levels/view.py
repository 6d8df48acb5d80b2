"""The drawing kit every game view shares: palettes, the font, cached text, sounds.

This is the lower half of the app's theme (``game/ui/theme.py`` builds on it):
views live in ``levels/`` and may not import ``game/``, so what they need of
the theme is here, and the app hands the chosen :class:`Palette` to a view
through :meth:`ViewKit.set_palette` (a view without one uses
:data:`STANDARD`).

- **Palettes.** :data:`STANDARD` is built on the Okabe–Ito colour-blind-safe
  set (Okabe & Ito 2008, "Color Universal Design"): the two states a subject
  must tell apart (in symmetry / not, good / warning) differ in hue *and* in
  lightness (sky blue ≈ 70 % against vermillion ≈ 45 % luminance-ish), so
  they stay distinct under protanopia, deuteranopia and in grey scale.
  :data:`HIGH_CONTRAST` is white, yellow and black: every text colour against
  its background has a WCAG contrast ratio of at least 7:1 (checked in the
  tests with the WCAG 2.x relative-luminance formula, see :func:`contrast_ratio`).
- **One font family.** Noto Sans, the font pygame_gui ships and the menus use,
  found through the installed package (never copied); pygame's default font
  if it is missing.
- **Text.** :class:`TextCache` renders each distinct (text, size, colour)
  once; a frame costs blits, not glyph rasterising.
- **Sounds.** :class:`Sounds` plays the short WAVs of ``assets/sounds``
  (coin, miss, start, end). The mixer starts lazily; any failure (no audio
  device, the dummy driver refusing) silences it instead of raising.
"""

from __future__ import annotations

import importlib.util
import weakref
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

ASSETS = Path(__file__).resolve().parents[1] / "assets"
SOUNDS_DIR = ASSETS / "sounds"
#: sound name -> WAV file (coin.wav stays where tunnels has always had it)
SOUND_FILES: dict[str, Path] = {
    "coin": ASSETS / "tunnels" / "coin.wav",
    "miss": SOUNDS_DIR / "miss.wav",
    "start": SOUNDS_DIR / "start.wav",
    "end": SOUNDS_DIR / "end.wav",
}

RGB = tuple[int, int, int]


@dataclass(frozen=True)
class Palette:
    """Colours (RGB 0..255) by role, shared by the views, the HUD and the instruction screen."""

    name: str
    bg: RGB  # window background
    panel: RGB  # a panel or tunnel lane behind the action
    text: RGB  # main text
    dim: RGB  # secondary text, outlines
    accent: RGB  # the subject's own hand / cursor
    guide: RGB  # what to follow: the healthy hand, the target
    good: RGB  # "doing it right": in symmetry, a coin caught
    warn: RGB  # "not right": out of symmetry, a wall touched
    coin: RGB
    tunnel: RGB  # the tunnel's inside
    wall: RGB  # the tunnel's walls
    line: RGB  # faint structure lines (mirror line, centre line)
    trace_old: RGB  # the older part of a trace
    hud_bg: RGB  # the HUD bar
    banner_bg: RGB  # behind a warning banner
    grid: RGB  # chart grid lines and plot frames
    emphasis: RGB  # the headline value of a table
    highlight: RGB  # the ring around the current session in a chart, a time cursor
    #: chart lines, one per series, in this order (Okabe–Ito in the standard palette)
    series: tuple[RGB, ...] = ()


#: Okabe–Ito based: blue #0072B2 / sky blue #56B4E9 / vermillion #D55E00 / yellow #F0E442
STANDARD = Palette(
    name="standard",
    bg=(18, 22, 30),
    panel=(30, 36, 48),
    text=(236, 238, 244),
    dim=(160, 166, 182),
    accent=(230, 159, 0),  # Okabe–Ito orange: the subject's cursor
    guide=(204, 121, 167),  # reddish purple: the healthy hand, the guide to follow
    good=(86, 180, 233),  # sky blue (light) ...
    warn=(213, 94, 0),  # ... against vermillion (dark): hue and lightness differ
    coin=(240, 228, 66),  # yellow
    tunnel=(0, 80, 130),
    wall=(150, 200, 240),
    line=(70, 76, 94),
    trace_old=(44, 70, 100),
    hud_bg=(28, 30, 40),
    banner_bg=(150, 60, 10),
    grid=(55, 60, 78),
    emphasis=(250, 220, 120),
    highlight=(250, 250, 250),
    series=(
        (86, 180, 233),
        (230, 159, 0),
        (0, 158, 115),
        (204, 121, 167),
        (240, 228, 66),
        (213, 94, 0),
        (0, 114, 178),
    ),
)

#: black, white and yellow, thick differences for low vision
HIGH_CONTRAST = Palette(
    name="high-contrast",
    bg=(0, 0, 0),
    panel=(20, 20, 20),
    text=(255, 255, 255),
    dim=(230, 230, 230),
    accent=(255, 255, 0),
    guide=(255, 170, 0),
    good=(0, 255, 255),
    warn=(255, 110, 220),
    coin=(255, 255, 0),
    tunnel=(40, 40, 90),
    wall=(255, 255, 255),
    line=(160, 160, 160),
    trace_old=(110, 110, 110),
    hud_bg=(0, 0, 0),
    banner_bg=(120, 0, 90),
    grid=(110, 110, 110),
    emphasis=(255, 255, 0),
    highlight=(255, 255, 255),
    series=(
        (0, 255, 255),
        (255, 255, 0),
        (255, 110, 220),
        (255, 170, 0),
        (255, 255, 255),
        (120, 255, 120),
    ),
)

PALETTES: dict[str, Palette] = {p.name: p for p in (STANDARD, HIGH_CONTRAST)}


def palette_named(name: str) -> Palette:
    """The palette called ``name`` (``standard`` or ``high-contrast``); a clear error otherwise."""
    try:
        return PALETTES[name]
    except KeyError:
        raise ValueError(f"unknown palette {name!r}; choose from {', '.join(PALETTES)}") from None


def relative_luminance(rgb: RGB) -> float:
    """WCAG 2.x relative luminance of an sRGB colour, 0 (black) .. 1 (white)."""

    def lin(c: int) -> float:
        v = c / 255.0
        return v / 12.92 if v <= 0.04045 else ((v + 0.055) / 1.055) ** 2.4

    r, g, b = (lin(c) for c in rgb)
    return 0.2126 * r + 0.7152 * g + 0.0722 * b


def contrast_ratio(a: RGB, b: RGB) -> float:
    """WCAG contrast ratio (L1 + 0.05) / (L2 + 0.05), 1 .. 21."""
    la, lb = sorted((relative_luminance(a), relative_luminance(b)), reverse=True)
    return (la + 0.05) / (lb + 0.05)


def palette_colours(p: Palette) -> dict[str, RGB]:
    return {f.name: getattr(p, f.name) for f in fields(p) if f.name not in ("name", "series")}


# -- the font ------------------------------------------------------------------
def font_path(bold: bool = False) -> Path | None:
    """Noto Sans (Regular or Bold) from the installed pygame_gui, or None when it is absent.

    Found with ``importlib.util.find_spec``, which locates the package without
    importing it (pygame_gui's import is slow and not needed by a game view).
    """
    spec = importlib.util.find_spec("pygame_gui")
    if spec is None or not spec.submodule_search_locations:
        return None
    name = "NotoSans-Bold.ttf" if bold else "NotoSans-Regular.ttf"
    for root in spec.submodule_search_locations:
        path = Path(root) / "data" / name
        if path.is_file():
            return path
    return None


_FONTS: dict[tuple[int, bool], Any] = {}


def font(px: int, bold: bool = False) -> Any:
    """The shared font at ``px`` pixels (pygame size), cached; pygame's default without Noto."""
    import pygame

    px = max(6, int(px))
    key = (px, bold)
    f = _FONTS.get(key)
    if f is None:
        if not pygame.font.get_init():
            pygame.font.init()
        path = font_path(bold)
        f = pygame.font.Font(str(path) if path is not None else None, px)
        _FONTS[key] = f
    return f


class TextCache:
    """Text images by (text, size, colour, bold), rendered once and kept (at most ``limit``)."""

    def __init__(self, limit: int = 512) -> None:
        self.limit = limit
        self._cache: dict[tuple[str, int, tuple[int, ...], bool], Any] = {}
        self.renders = 0  # how many times a glyph run was rasterised (tests, bench)

    def render(self, text: str, px: int, colour: RGB, bold: bool = False) -> Any:
        key = (text, int(px), tuple(colour), bold)
        img = self._cache.get(key)
        if img is None:
            if len(self._cache) >= self.limit:
                self._cache.clear()
            img = self._cache[key] = render_text(font(px, bold), text, colour)
            self.renders += 1
        return img

    def fit(self, text: str, px: int, colour: RGB, max_width: int, bold: bool = False) -> Any:
        """``text`` at ``px`` or, when wider than ``max_width``, at the largest size that fits."""
        img = self.render(text, px, colour, bold)
        while img.get_width() > max_width and px > 8:
            px = max(8, int(px * max_width / img.get_width()) if img.get_width() else px - 1)
            img = self.render(text, px, colour, bold)
            if img.get_width() > max_width:
                px -= 1
                img = self.render(text, px, colour, bold)
        return img


class Sounds:
    """Play the shared short sounds by name; silent when there is no audio.

    ``played`` counts what was played (tests use it without an audio device).
    """

    def __init__(self, files: dict[str, Path] | None = None) -> None:
        self.files = dict(SOUND_FILES if files is None else files)
        self._loaded: dict[str, Any] = {}
        self.failed = False
        self.played: dict[str, int] = {}

    def load(self, name: str) -> Any:
        import pygame

        snd = self._loaded.get(name)
        if snd is None:
            if not pygame.mixer.get_init():
                pygame.mixer.init()
            snd = self._loaded[name] = pygame.mixer.Sound(str(self.files[name]))
        return snd

    def play(self, name: str) -> bool:
        """Play ``name``; False (and silent from now on) when audio is not available."""
        if self.failed:
            return False
        import pygame

        try:
            self.load(name).play()
        except (pygame.error, OSError, KeyError):
            self.failed = True  # no audio here: stay silent
            return False
        self.played[name] = self.played.get(name, 0) + 1
        return True


#: the UI is designed at this window size (scale 1)
DESIGN_SIZE = (1280, 720)
#: the window's own scale is clamped to this range (below, text is unreadable; 4K is 3)
MIN_SCALE, MAX_SCALE = 0.75, 4.0


def view_scale(size: tuple[int, int], text_scale: float = 1.0) -> float:
    """The drawing scale of a surface of ``size`` px: ``min(w/1280, h/720)`` clamped to
    [:data:`MIN_SCALE`, :data:`MAX_SCALE`], × the user's text size ``text_scale`` (the
    same rule as the app's ``game.ui.layout.ui_scale``, which views may not import)."""
    w, h = size
    base = min(w / DESIGN_SIZE[0], h / DESIGN_SIZE[1])
    return min(MAX_SCALE, max(MIN_SCALE, base)) * text_scale


class ViewKit:
    """What a view holds of the theme: its palette, text cache, sounds and text size.

    The app calls :meth:`set_palette` when the subject's settings ask for
    another palette (high contrast) and :meth:`set_text_scale` with the user's
    text size; the view reads ``kit.palette`` each frame and sizes its text with
    :meth:`scale`.
    """

    def __init__(self, palette: Palette = STANDARD) -> None:
        self.palette = palette
        self.text = TextCache()
        self.sounds = Sounds()
        self.text_scale = 1.0
        self.version = 0  # bumped on every palette or text-size change: layers redraw

    def set_palette(self, palette: Palette) -> None:
        if palette != self.palette:
            self.palette = palette
            self.version += 1

    def set_text_scale(self, factor: float) -> None:
        if factor != self.text_scale:
            self.text_scale = float(factor)
            self.version += 1

    def scale(self, size: tuple[int, int]) -> float:
        """The scale to draw at on a surface of ``size`` px (:func:`view_scale`)."""
        return view_scale(size, self.text_scale)


def fit_text(font: Any, text: str, width: int, ellipsis: str = "…") -> str:
    """``text`` cut to ``width`` px in ``font`` (pygame font: ``size(text)``), with an ellipsis."""
    if width <= 0:
        return ""
    if font.size(text)[0] <= width:
        return text
    lo, hi = 0, len(text)
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if font.size(text[:mid].rstrip() + ellipsis)[0] <= width:
            lo = mid
        else:
            hi = mid - 1
    return text[:lo].rstrip() + ellipsis if lo else ""


# -- text probe: where every text went (the screenshots command's checks) ---------------
#: while a probe runs: text images rendered by :func:`render_text`, by identity -> (text, px)
_PROBE_TEXTS: weakref.WeakKeyDictionary[Any, tuple[str, int]] | None = None


@dataclass(frozen=True)
class TextDraw:
    """One text image blitted while a probe ran, in the probed root surface's pixels.

    Attributes:
        text: the text.
        height: the font's line height, px.
        rect: where the whole image was meant to go (x, y, w, h).
        ink: the part of ``rect`` its glyphs cover (x, y, w, h).
        box: the surface (or clip) it was drawn into (x, y, w, h): text outside it is cut.
    """

    text: str
    height: int
    rect: tuple[int, int, int, int]
    ink: tuple[int, int, int, int]
    box: tuple[int, int, int, int]


def _xywh(rect: Any) -> tuple[int, int, int, int]:
    return (int(rect[0]), int(rect[1]), int(rect[2]), int(rect[3]))


def render_text(
    font_: Any, text: str, colour: RGB | tuple[int, ...], background: Any = None
) -> Any:
    """``font_.render(text, True, colour)``: the one way text is rasterised (views, charts,
    the HUD), so that a :func:`text_probe` can tell where every text went."""
    img = font_.render(text, True, colour, background)
    if _PROBE_TEXTS is not None:
        _PROBE_TEXTS[img] = (text, int(font_.get_height()))
    return img


_PROBE_CLASS: Any = None


def _probe_class() -> Any:
    """A ``pygame.Surface`` that records the text blitted onto it (made once, lazily)."""
    global _PROBE_CLASS
    if _PROBE_CLASS is not None:
        return _PROBE_CLASS
    import pygame

    class ProbeSurface(pygame.Surface):
        """Records every :func:`render_text` image blitted onto it (or onto a subsurface
        of it), and takes over the records of another probe surface blitted onto it
        (a chart drawn once into a cached surface)."""

        def _root_texts(self) -> list[TextDraw]:
            root = self.get_abs_parent()
            texts = root.__dict__.get("_texts")
            if texts is None:
                texts = root.__dict__["_texts"] = []
            return texts

        def blit(
            self, source: Any, dest: Any = (0, 0), area: Any = None, special_flags: int = 0
        ) -> Any:
            rect = super().blit(source, dest, area, special_flags)
            probe = _PROBE_TEXTS
            if probe is None:
                return rect
            ox, oy = self.get_abs_offset()
            clip = self.get_clip().move(ox, oy)
            if isinstance(dest, pygame.Rect):
                x, y = dest.topleft
            else:
                x, y = int(dest[0]), int(dest[1])
            src = pygame.Rect(area) if area is not None else source.get_rect()
            info = probe.get(source)
            if info is not None:
                text, height = info
                whole = pygame.Rect(x + ox, y + oy, src.width, src.height)
                ink = source.get_bounding_rect().clip(src).move(x + ox - src.x, y + oy - src.y)
                self._root_texts().append(
                    TextDraw(text, height, _xywh(whole), _xywh(ink), _xywh(clip))
                )
            elif isinstance(source, ProbeSurface):
                texts = source.get_abs_parent().__dict__.get("_texts") or []
                sx, sy = source.get_abs_offset()
                dx, dy = x + ox - src.x - sx, y + oy - src.y - sy
                shown = src.move(sx, sy)
                for t in texts:
                    if not shown.colliderect(t.rect):
                        continue
                    box = pygame.Rect(t.box).clip(shown).move(dx, dy).clip(clip)
                    self._root_texts().append(
                        TextDraw(
                            t.text,
                            t.height,
                            _xywh(pygame.Rect(t.rect).move(dx, dy)),
                            _xywh(pygame.Rect(t.ink).move(dx, dy)),
                            _xywh(box),
                        )
                    )
            return rect

    _PROBE_CLASS = ProbeSurface
    return ProbeSurface


def probing() -> bool:
    """True while a :func:`text_probe` runs."""
    return _PROBE_TEXTS is not None


def new_surface(size: tuple[int, int], flags: int = 0) -> Any:
    """A ``pygame.Surface`` for a cached drawing (a chart, a table); a probe surface while a
    :func:`text_probe` runs, so its texts are followed onto the screen."""
    import pygame

    cls = _probe_class() if _PROBE_TEXTS is not None else pygame.Surface
    return cls(size, flags)


class text_probe:  # noqa: N801 - used as a context manager, like contextlib's
    """``with text_probe() as probe: ...``: texts rendered meanwhile are followed;
    ``probe.surface(size)`` makes a surface to draw a frame into and ``probe.texts(s)``
    lists the :class:`TextDraw` records of that surface."""

    def __enter__(self) -> text_probe:
        global _PROBE_TEXTS
        self._before = _PROBE_TEXTS
        _PROBE_TEXTS = weakref.WeakKeyDictionary()
        return self

    def __exit__(self, *exc: object) -> None:
        global _PROBE_TEXTS
        _PROBE_TEXTS = self._before

    @staticmethod
    def surface(size: tuple[int, int]) -> Any:
        return _probe_class()(size)

    @staticmethod
    def texts(surface: Any) -> list[TextDraw]:
        return list(surface.get_abs_parent().__dict__.get("_texts") or [])

    @staticmethod
    def clear(surface: Any) -> None:
        surface.get_abs_parent().__dict__["_texts"] = []
