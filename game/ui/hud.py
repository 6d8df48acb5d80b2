"""Heads-up display drawn over a running game: title, score, time, pause/stale message.

The HUD is the one place where the subject reads the score and the time. A
game view that knows its own words gives them through ``view.status(snapshot)``
(``{"score": ..., "time": ...}``, e.g. tunnels' "This run 3.2 · Coins 2 ·
Best 16.8" and "Time left 4:12"); otherwise the HUD shows the session's score
and, with a session end, the time left (else the time played). So a best-run
score never stands beside a different current one, and no clock counts up
beside a "time left".

Layout: title left, score centred, time right; when they do not all fit the
key hint goes first, then the title is shortened to its first words, then the
score text is drawn smaller, so nothing ever overlaps (checked at 640×360).
Text images are cached and re-rendered only when their text changes, so the
HUD costs a few blits per frame (the app shell's overhead budget is 1 ms).
"""

from __future__ import annotations

import math
from typing import Any

from game.ui.format import format_clock, format_countdown, format_score, short_title
from levels.view import STANDARD, Palette, render_text

__all__ = ["Hud", "format_clock", "format_countdown", "format_score", "short_title"]

HUD_FG = STANDARD.text
HUD_BG = STANDARD.hud_bg
GAP = 20  # px between HUD items at 720 px


class TextCache:
    """Render a line once per distinct text (per slot)."""

    def __init__(self, font: Any, colour: tuple[int, int, int] = HUD_FG) -> None:
        self.font = font
        self.colour = colour
        self._slots: dict[str, tuple[str, Any]] = {}

    def get(self, slot: str, text: str) -> Any:
        cached = self._slots.get(slot)
        if cached is not None and cached[0] == text:
            return cached[1]
        img = render_text(self.font, text, self.colour)
        self._slots[slot] = (text, img)
        return img


class Hud:
    """A top bar with the game title, score, key hint and time; a banner when paused.

    The bar sits above the level view, which gets the rest of the window
    (:meth:`view_rect`), so the HUD never covers what a level draws. ``draw``
    takes plain values so it runs with an empty scene as well (the frame
    benchmark measures exactly that).
    """

    def __init__(self, font: Any, big_font: Any, palette: Palette = STANDARD) -> None:
        import pygame

        self.pg = pygame
        self.palette = palette
        self.text = TextCache(font, palette.text)
        self.dim = TextCache(font, palette.dim)
        self.big = TextCache(big_font, palette.text)
        self._small: TextCache | None = None
        fh = font.get_height()
        #: the bar's padding and the items' margin: a fraction of the text height
        self.pad = max(6, round(fh * 0.4))
        self.bar_height = fh + self.pad
        self._banner_bg: dict[tuple[int, int], Any] = {}
        #: where the last frame put each item (x, width): tests check nothing overlaps
        self.placed: dict[str, tuple[int, int]] = {}
        #: where the last draw put the title, score and time (layout checks)
        self.last_rects: dict[str, Any] = {}

    def view_rect(self, size: tuple[int, int]) -> Any:
        """The part of a window of ``size`` pixels left for the level view."""
        w, h = size
        return self.pg.Rect(0, self.bar_height, w, max(1, h - self.bar_height))

    def _small_cache(self) -> TextCache:
        if self._small is None:
            from levels.view import font as shared_font

            px = max(10, int(self.text.font.get_height() * 0.55))
            self._small = TextCache(shared_font(px), self.palette.text)
        return self._small

    def draw(
        self,
        surface: Any,
        *,
        title: str,
        score: float,
        t: float,
        duration: float | None = None,
        paused: str | None = None,
        hint: str = "Esc pause · F2 therapist",
        score_text: str | None = None,
        time_text: str | None = None,
    ) -> None:
        """Draw the bar; ``score_text``/``time_text`` (a view's ``status``) win over the numbers."""
        w = surface.get_width()
        if score_text is None:
            score_text = f"Score {format_score(score)}"
        if time_text is None:
            if duration is not None and math.isfinite(duration):
                time_text = f"Time left {format_countdown(duration - t)}"
            else:
                time_text = f"Time {format_clock(t)}"
        h = self.bar_height
        gap = max(8, int(GAP * h / 48))
        score_img = self.text.get("score", score_text)
        time_img = self.text.get("time", time_text) if time_text else None
        time_w = time_img.get_width() if time_img is not None else 0
        if score_img.get_width() > w - time_w - 3 * gap:  # too long even alone: smaller
            score_img = self._small_cache().get("score", score_text)
        left = self.text.get("title", title)
        # centred score; the title must end before it, the time start after it
        score_x = (w - score_img.get_width()) // 2
        score_x = max(gap, min(score_x, w - time_w - 2 * gap - score_img.get_width()))
        if self.pad + left.get_width() + gap > score_x:
            left = self.text.get("title", short_title(title))
            if self.pad + left.get_width() + gap > score_x:
                from game.ui.layout import fit_text  # cut with an ellipsis, or no title at all

                cut = fit_text(self.text.font, short_title(title), score_x - gap - self.pad)
                left = self.text.get("title", cut) if cut.strip() else None
        surface.fill(self.palette.hud_bg, (0, 0, w, h))
        self.placed = {}

        self.last_rects = {}

        def put(name: str, img: Any, x: int) -> None:
            y = (h - img.get_height()) // 2
            surface.blit(img, (x, y))
            self.placed[name] = (x, img.get_width())
            self.last_rects[name] = self.pg.Rect(x, y, img.get_width(), img.get_height())

        if left is not None:
            put("title", left, self.pad)
        else:
            self.last_rects["title"] = self.pg.Rect(self.pad, h // 2, 0, 0)
        put("score", score_img, score_x)
        score_end = score_x + score_img.get_width()
        if time_img is not None:
            x_time = w - time_w - self.pad
            put("time", time_img, x_time)
            hint_img = self.dim.get("hint", hint)
            x_hint = x_time - hint_img.get_width() - gap
            if x_hint > score_end + gap:  # only when it fits
                put("hint", hint_img, x_hint)
        if paused:
            self.draw_banner(surface, paused)

    def draw_banner(self, surface: Any, text: str) -> None:
        img = self.big.get("banner", text)
        rect = img.get_rect(center=(surface.get_width() // 2, surface.get_height() // 3))
        box = rect.inflate(2 * self.pad * 2, 2 * self.pad)
        bg = self._banner_bg.get(box.size)
        if bg is None:
            bg = self.pg.Surface(box.size, self.pg.SRCALPHA)
            bg.fill((*self.palette.banner_bg, 225))
            self._banner_bg = {box.size: bg}
        surface.blit(bg, box)
        surface.blit(img, rect)
