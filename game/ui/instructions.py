"""The screen before play: what to do, an animated demonstration, then 3-2-1.

Every game starts with it when a person plays (not a virtual player, not a
replay): :class:`InstructionsScene` shows the game's title, its instructions
in plain words (the view's ``instructions`` lines), how to control it (the
level's ``input_help``) and, when the view can draw one, an animated example
(``view.draw_demo(surface, t)``); Space, Enter, a click or a gamepad button
starts the countdown, or it starts by itself after ``auto_start_s``; a
subject's second session of the same game in one app run starts at the
countdown (:func:`seen_before`). The
countdown shows 3, 2, 1 and "Go!" over the game's first frame, and plays the
start sound on "Go!". A game whose view counts down itself before each run
(``counts_down``: tunnels' rest shows 3, 2, 1 and "Go!") gets no second one.

The play scene runs it as its first phase (``PlayScene(instructions=True)``,
which :meth:`game.ui.app.App.start_session` asks for): the session is not
stepped until :attr:`InstructionsScene.finished`, and the play scene stays
the top of the scene stack, so Esc and F2 work as in the game. Time here is
frame time handed to :meth:`update`, never the wall clock.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any  # Any: pygame surfaces and fonts; a view's optional extras

from levels.base import LevelView
from levels.view import STANDARD, Palette, Sounds, TextCache, view_scale

if TYPE_CHECKING:
    from game.runtime.session import Session
    from game.ui.scenes import Host

COUNTDOWN_S = 3.0  # "3", "2", "1", one second each
GO_S = 0.6  # "Go!" stays this long over the running game
AUTO_START_S = 20.0  # the instructions start the countdown by themselves after this
START_KEYS = ("space", "return", "enter", "kp enter")


def wants_instructions(session: Session) -> bool:
    """True when a person plays this session: no virtual player and not a replay."""
    if session.player is not None:
        return False
    return session.options.device != "replay"


def seen_before(app: Host, subject: str | None, game: str) -> bool:
    """True when this subject has played this game before in this app run (and records it).

    A second session of the same game ("play again") starts at the 3-2-1
    countdown; the page is shown once per subject and game while the app runs.
    Kept on the app object (``instructions_seen``), not in a global.
    """
    seen = app.instructions_seen
    key = (subject, game)
    if key in seen:
        return True
    seen.add(key)
    return False


def wrap(text: str, fits: Callable[[str], bool]) -> list[str]:
    """``text`` broken at spaces into lines for which ``fits(line)`` holds (a long word alone)."""
    lines: list[str] = []
    line = ""
    for word in text.split():
        trial = f"{line} {word}".strip()
        if line and not fits(trial):
            lines.append(line)
            line = word
        else:
            line = trial
    if line:
        lines.append(line)
    return lines


class InstructionsScene:
    """Instructions with a demonstration, then a 3-2-1 countdown (see the module docstring).

    Args:
        title: the game's title.
        lines: instructions in plain words, one sentence each.
        controls: how to control the game (``LevelSpec.input_help``).
        demo: ``demo(surface, t)`` draws an animated example at ``t`` s, or None.
        palette: colours (the user's palette: standard or high contrast).
        sounds: where the start sound is played (silent without audio).
        auto_start_s: seconds after which the countdown starts by itself (None: never).
        countdown_only: start at the 3-2-1 (the subject has read the page already).
        countdown: False for a game that counts down itself before each run (its
            view's ``counts_down``, as tunnels' rest does): no second 3-2-1.
        text_scale: the user's text size, over the window's own scale.
    """

    def __init__(
        self,
        title: str,
        lines: Sequence[str],
        controls: Sequence[str] = (),
        demo: Callable[[Any, float], None] | None = None,
        *,
        palette: Palette = STANDARD,
        sounds: Sounds | None = None,
        auto_start_s: float | None = AUTO_START_S,
        countdown_only: bool = False,
        countdown: bool = True,
        text_scale: float = 1.0,
    ) -> None:
        self.title = title
        self.lines = tuple(lines)
        self.controls = tuple(controls)
        self.demo = demo
        self.palette = palette
        self.sounds = sounds if sounds is not None else Sounds()
        self.auto_start_s = auto_start_s
        #: the user's text size (``ui_scale``): the page's text follows it
        self.text_scale = float(text_scale)
        self.text = TextCache()
        #: "instructions" -> "countdown" -> "go" -> "done"
        self.countdown = countdown
        self.phase = "countdown" if countdown_only else "instructions"
        if self.phase == "countdown" and not countdown:
            self.phase = "done"
        self.t = 0.0  # s in this phase
        self._demo_surface: Any = None

    @classmethod
    def for_view(
        cls, title: str, view: LevelView, controls: Sequence[str] = (), **kw: Any
    ) -> InstructionsScene:
        """The instruction screen of a game from its view's ``instructions`` and ``draw_demo``."""
        lines = tuple(getattr(view, "instructions", ()) or ())
        if not lines:
            lines = (f"Play {title}. Follow the screen.",)
        # the view's plain words for its controls; else the level's input help
        controls = tuple(getattr(view, "controls", ()) or controls)
        demo = getattr(view, "draw_demo", None)
        kw.setdefault("countdown", not getattr(view, "counts_down", False))
        return cls(title, lines, controls, demo if callable(demo) else None, **kw)

    # -- state ------------------------------------------------------------------
    @property
    def finished(self) -> bool:
        """The game may run: the countdown reached "Go!" (shown over the running game)."""
        return self.phase in ("go", "done")

    @property
    def covers_game(self) -> bool:
        """The instruction page fills the window (the game view is not drawn)."""
        return self.phase == "instructions"

    def start_countdown(self) -> None:
        if self.phase == "instructions":
            self.phase, self.t = ("countdown" if self.countdown else "done"), 0.0

    def count(self) -> int:
        """The number shown during the countdown: 3, 2, 1 (0 outside it)."""
        if self.phase != "countdown":
            return 0
        return max(1, math.ceil(COUNTDOWN_S - self.t - 1e-9))

    def update(self, frame_dt: float) -> None:
        """Advance by ``frame_dt`` s of frame time."""
        if not math.isfinite(frame_dt) or frame_dt <= 0:
            return
        self.t += frame_dt
        eps = 1e-9  # a sum of frame times: 180 frames of 1/60 s are 3 s
        if self.phase == "instructions":
            if self.auto_start_s is not None and self.t >= self.auto_start_s - eps:
                self.start_countdown()
        elif self.phase == "countdown" and self.t >= COUNTDOWN_S - eps:
            self.phase, self.t = "go", 0.0
            self.sounds.play("start")
        elif self.phase == "go" and self.t >= GO_S - eps:
            self.phase = "done"

    def handle(self, events: Sequence[Any]) -> bool:
        """Start the countdown on Space/Enter, a click or a gamepad button; True if used."""
        import pygame

        if self.phase != "instructions":
            return False
        for ev in events:
            start = ev.type in (pygame.MOUSEBUTTONDOWN, pygame.JOYBUTTONDOWN)
            if ev.type == pygame.KEYDOWN:
                start = pygame.key.name(ev.key) in START_KEYS
            if start:
                self.start_countdown()
                return True
        return False

    # -- drawing ---------------------------------------------------------------
    def draw(self, surface: Any) -> None:
        """The instruction page (phase "instructions") or the countdown over the game."""
        if self.phase == "instructions":
            self._draw_page(surface)
        elif self.phase in ("countdown", "go"):
            self._draw_count(surface)

    def _draw_page(self, surface: Any) -> None:
        import pygame

        p = self.palette
        w, h = surface.get_size()
        u = view_scale((w, h), self.text_scale)
        surface.fill(p.bg)
        margin = max(12, int(40 * u))
        title = self.text.fit(self.title, round(44 * u), p.text, w - 2 * margin, bold=True)
        surface.blit(title, ((w - title.get_width()) // 2, int(22 * u)))
        y = int(22 * u) + title.get_height() + int(14 * u)
        prompt_px = round(26 * u)
        prompt = "Press Space or Enter, or click, to start"
        if self.auto_start_s is not None:
            prompt += f" (starts by itself in {max(0, math.ceil(self.auto_start_s - self.t))} s)"
        prompt_img = self.text.fit(prompt, prompt_px, p.accent, w - 2 * margin)
        bottom = h - prompt_img.get_height() - int(16 * u)
        # the demonstration on the left, the words on the right (stacked when narrow)
        wide = w >= 1.4 * h
        if self.demo is not None:
            if wide:
                demo_w = int(0.42 * w)
                demo_h = min(bottom - y - int(12 * u), int(0.8 * demo_w))
                demo = pygame.Rect(margin, y, demo_w, demo_h)
                text_x, text_w = demo.right + margin, w - demo.right - 2 * margin
            else:
                demo = pygame.Rect(margin, y, w - 2 * margin, int(0.34 * (bottom - y)))
                text_x, text_w = margin, w - 2 * margin
            self._draw_demo(surface, demo)
            ty = y if wide else demo.bottom + int(12 * u)
        else:
            text_x, text_w, ty = margin, w - 2 * margin, y
        body_px = round(26 * u)
        small_px = round(20 * u)
        blocks = [(line, body_px, p.text) for line in self.lines]
        if self.controls:
            blocks.append(("How to control it", small_px, p.dim))
            blocks += [(c, small_px, p.dim) for c in self.controls]
        # shrink the words until they fit above the prompt (never below 12 px at scale 1)
        floor = 12 / 20
        for shrink in (1.0, 0.9, 0.8, 0.7, floor):
            rows = self._layout(blocks, text_w, shrink)
            height = sum(img.get_height() + gap for img, gap in rows)
            if ty + height <= bottom:
                break
        for img, gap in rows:
            if ty + img.get_height() > bottom:
                break  # the demo and prompt stay; the last words give way
            surface.blit(img, (text_x, ty))
            ty += img.get_height() + gap
        surface.blit(prompt_img, ((w - prompt_img.get_width()) // 2, bottom))

    def _layout(self, blocks, width: int, shrink: float) -> list[tuple[Any, int]]:
        rows: list[tuple[Any, int]] = []
        for text, px, colour in blocks:
            size = max(8, round(px * shrink))
            from levels.view import font

            f = font(size)

            def fits(s: str, f: Any = f) -> bool:
                return bool(f.size(s)[0] <= width)

            wrapped = wrap(text, fits)
            for k, line in enumerate(wrapped):
                img = self.text.fit(line, size, colour, width)
                rows.append((img, size // 2 if k == len(wrapped) - 1 else 0))
        return rows

    def _draw_demo(self, surface: Any, rect: Any) -> None:
        import pygame

        if rect.w < 20 or rect.h < 20:
            return
        demo = self._demo_surface
        if demo is None or demo.get_size() != rect.size:
            demo = self._demo_surface = pygame.Surface(rect.size)
        draw = self.demo
        if draw is None:
            return
        try:
            draw(demo, self.t)
        except Exception:  # a broken demonstration must not keep a game from starting
            self.demo = None
            return
        surface.blit(demo, rect)
        pygame.draw.rect(surface, self.palette.dim, rect, 1)

    def _draw_count(self, surface: Any) -> None:
        p = self.palette
        w, h = surface.get_size()
        text = "Go!" if self.phase == "go" else str(self.count())
        px = max(24, round(view_scale((w, h), self.text_scale) * 200))
        colour = p.good if self.phase == "go" else p.text
        img = self.text.render(text, px, colour, bold=True)
        shadow = self.text.render(text, px, p.bg, bold=True)
        x, y = (w - img.get_width()) // 2, (h - img.get_height()) // 2
        surface.blit(shadow, (x + 4, y + 4))
        surface.blit(img, (x, y))
