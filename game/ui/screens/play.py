"""The running game: a :class:`~game.runtime.session.Session` stepped at the level's rate.

Each fixed step runs one ``Session.tick`` with this frame's input; with real
hardware the steps are spread over the frame (:attr:`PlayScene.paced_steps`),
with a simulated device they run in a burst. Each frame draws the level view
(interpolated with ``alpha``) and the HUD. Esc pushes the pause overlay
(which freezes the game), F2 the therapist overlay (which lets it run). When
the session is done, or quit from the pause overlay, the scene finishes the
session and switches to the results screen.
"""

from __future__ import annotations

import dataclasses
import gc
import time
from collections.abc import Sequence
from typing import Any  # Any: pygame surfaces, rects and events; a view's optional extras

from game.runtime.options import SessionOptions
from game.runtime.session import Session
from game.runtime.settings import UserSettings
from game.ui.choice import MenuChoice, PlanReturn
from game.ui.hud import Hud
from game.ui.instructions import InstructionsScene, seen_before, wants_instructions
from game.ui.layout import Layout
from game.ui.scenes import GuiScene, Scene
from game.ui.theme import STANDARD, apply_palette, apply_text_scale, palette_for
from levels.base import InputState, LevelView
from levels.view import Palette

GAMEPAD_LOST = "Gamepad lost: reconnect it, then resume"


class PlayScene(Scene):
    """Play one session.

    Args:
        options: the :class:`~game.runtime.options.SessionOptions` (kept for "play again").
        session: an already built session; None builds it from ``options`` on enter.
        view: the level view; None makes it from the session's spec on enter.
        choice: the menu's selection, handed back to the menu afterwards.
        instructions: show the instruction page and the 3-2-1 first (when a person plays).
        plan_next: for a step of a plan, where its results lead (the plan screen).
    """

    name = "play"
    overlay = False

    def __init__(
        self,
        options: SessionOptions,
        *,
        session: Session | None = None,
        view: LevelView | None = None,
        choice: MenuChoice | None = None,
        instructions: bool = False,
        plan_next: PlanReturn | None = None,
    ) -> None:
        super().__init__()
        self.options = options
        self.session = session
        self.choice = choice
        self.plan_next = plan_next
        #: the level's view; besides ``draw`` it may have ``kit`` (sounds), ``status``,
        #: ``instructions`` and ``set_palette``, looked up where they are used
        self.view: LevelView | None = view
        self.hud: Hud | None = None
        self.summary: dict[str, Any] | None = None
        self._inputs: InputState | None = None
        self._inputs_frame = -1
        #: time of the last draw (level view + HUD), ms
        self.draw_ms = 0.0
        self._hub_sources: tuple[str, ...] | None = None
        self._overlays: tuple[GuiScene, GuiScene] | None = None
        self._view_cache: tuple[Any, tuple[Any, Any]] | None = None
        #: show the instruction screen and 3-2-1 first (when a person plays; see
        #: game.ui.instructions)
        self.instructions = instructions
        self.intro: InstructionsScene | None = None
        self.palette: Palette | None = None
        #: what the session told the therapist on starting (shown on the console only)
        self.therapist_notices: list[str] = []

    # -- lifecycle -------------------------------------------------------------
    @property
    def live(self) -> Session:
        """The session (built or handed over by :meth:`enter`); RuntimeError before."""
        if self.session is None:
            raise RuntimeError("the play scene has no session before it enters")
        return self.session

    def enter(self) -> None:
        if self.session is None:
            from game.runtime.build import build_session

            self.session = build_session(self.options, clock=self.app.clock)
        self.control_hz = int(self.session.spec.control_hz)
        view = self.view
        if view is None:
            try:
                view = self.view = self.session.spec.make_view(self.session.config)
            except BaseException:
                self._finish("aborted")
                raise

        self.palette = palette_for(self._settings())
        apply_palette(view, self.palette)
        apply_text_scale(view, self.app.ui_scale_setting)
        self.hud = self._make_hud(self.app.size)
        self._tell_view_layout(self.app.size)
        # recorded for every session a person plays: "play again" goes straight to the 3-2-1
        played = seen_before(self.app, self.session.options.subject, self.session.spec.name)
        if self.instructions and wants_instructions(self.session):
            kit = getattr(view, "kit", None)
            self.intro = InstructionsScene.for_view(
                self.title,
                view,
                self.session.spec.input_help,
                palette=self.palette,
                sounds=getattr(kit, "sounds", None),
                countdown_only=played,
                text_scale=self.app.ui_scale_setting,
            )
        # "no model of their own; using the default" is the therapist's business: the
        # console (window or side panel) shows it, never the subject's screen
        self.therapist_notices = list(self.session.notices)
        self._listen_to_device_sources()
        mode = self.app.console_mode
        console = self.app.console
        if mode == "window" and console is not None:
            console.attach(self)
        elif mode == "overlay":
            # build the therapist overlay now (starting a game is a slow moment anyway), so
            # that F2 does not stall the running game while its widgets are made
            self.overlays()[1].prepare(self.app)
        # the set-up objects leave the cyclic GC: its full sweeps of them were the
        # frame-time tail (docs/ring-wire.md, "Benchmarks")
        gc.collect()
        gc.freeze()

    def _settings(self) -> UserSettings | None:
        try:
            return self.app.settings
        except Exception:  # an unreadable settings file: the standard look, the game still runs
            return None

    def _make_hud(self, size: tuple[int, int]) -> Hud:
        """HUD text at the UI's scale (window size × the user's text size)."""

        L = Layout.for_window(size, self.app.ui_scale_setting)
        px = L.px(30)
        return Hud(self.app.font(px), self.app.font(round(px * 1.5)), self.palette or STANDARD)

    @property
    def replay_of(self) -> int | None:
        """The recorded session this one plays back (``--device replay``), or None."""
        if self.options.device != "replay":
            return None
        try:
            return int(self.options.device_options.get("session", ""))
        except ValueError:
            return None

    def resize(self, size: tuple[int, int]) -> None:

        if self.view is not None:  # Ctrl + / Ctrl − change the text size with a "resize"
            apply_text_scale(self.view, self.app.ui_scale_setting)
        self.hud = self._make_hud(size)
        self._view_cache = None
        self._tell_view_layout(size)

    def _tell_view_layout(self, size: tuple[int, int]) -> None:
        """The level maps the window-normalised pointer onto where its view is drawn."""
        if self.session is None or self.hud is None:
            return
        area = self.play_area(size)  # the game's part of the window (the panel may take some)
        x, y, w, h = self.hud.view_rect(area.size)
        self.session.set_view_layout((area.x + x, area.y + y, w, h), (size[0], size[1]))

    def _listen_to_device_sources(self) -> None:
        """``--input`` (or a legacy ``--device keyboard``): the hub hears only those sources."""
        hub: Any = self.app.input_hub  # ``sources`` is an optional member of a hub
        if hasattr(hub, "sources"):
            self._hub_sources = tuple(hub.sources)
            hub.sources = self.live.input_sources

    def exit(self) -> None:
        console = self.app.console if self.attached else None
        if console is not None:
            console.detach(self)
        hub: Any = self.app.input_hub if self.attached else None
        if hub is not None and self._hub_sources is not None:
            hub.sources = self._hub_sources
        # leaving without finishing (window closed, stack cleared): keep the data, mark aborted
        if self.session is not None and self.summary is None:
            self._finish("aborted")

    @property
    def _hud(self) -> Hud:
        if self.hud is None:
            raise RuntimeError("the play scene has no HUD before it enters")
        return self.hud

    @property
    def paced_steps(self) -> bool:
        """Real hardware: run each fixed step when it falls due, not in a burst per frame.

        A simulated device (physics, replay) is stepped by the session itself,
        so a burst is exact; a device sending on its own clock (UDP, LSL) would
        otherwise be read ``control_hz/60`` times within a millisecond and
        deliver fresh samples at only the 60 Hz frame rate (see App.wait_until).
        """
        return self.session is not None and not self.session.simulated

    @property
    def title(self) -> str:
        """The game's title; a replay says so first (``Replay of #12 · Ring and wire``)."""
        title = self.session.spec.title if self.session is not None else ""
        sid = self.replay_of
        return f"Replay of #{sid} · {title}" if sid is not None else title

    # -- input -----------------------------------------------------------------
    def handle(self, events: Sequence[Any]) -> None:
        import pygame

        intro = self.intro
        if intro is not None and not intro.finished and intro.handle(events):
            return
        for ev in events:
            if ev.type != pygame.KEYDOWN:
                continue
            if ev.key == pygame.K_ESCAPE:
                self.open_pause()
                return  # the overlay is on top now; later events are not the game's
            if ev.key == pygame.K_F2:
                self.open_therapist()
                return

    def on_input_event(self, kind: str, data: dict[str, Any]) -> None:
        """A gamepad lost mid-run pauses a game the subject plays with it (no crash, no score)."""
        session = self.session
        if kind != "gamepad_lost" or session is None or self.summary is not None:
            return
        sources = getattr(self.app.input_hub, "sources", ("gamepad",))
        if "gamepad" in sources and session.player is None:
            session.pause(GAMEPAD_LOST)
            self.open_pause()

    def overlays(self) -> tuple[GuiScene, GuiScene]:
        """The pause and therapist overlays of this game, made once and kept."""
        if self._overlays is None:
            self._overlays = (self.app.nav.pause(self), self.app.nav.therapist(self))
        return self._overlays

    def open_pause(self) -> Scene:
        pause = self.overlays()[0]
        return pause if pause in self.stack else self.stack.push(pause)

    def open_therapist(self) -> Scene | None:
        """F2: raise the console window, or push the side-panel overlay (``--console``).

        Returns the console's controls or the overlay; None when the console is off.
        """
        mode = self.app.console_mode
        console = self.app.console
        if mode == "window" and console is not None:
            console.show()
            return console.scene
        if mode == "off":
            self.app.notify("The therapist console is off (--console off).")
            return None
        therapist = self.overlays()[1]
        return therapist if therapist in self.stack else self.stack.push(therapist)

    def play_area(self, size: tuple[int, int]) -> Any:
        """The part of the window the game (HUD and view) gets: all of it, less any side
        panel of an overlay above (the therapist panel is laid out beside the game)."""
        import pygame

        reserved = 0
        if self.stacked and self in self.stack:
            above = self.stack.scenes[self.stack.scenes.index(self) + 1 :]
            for scene in above:
                reserved += int(scene.reserved_width(size))
        w, h = size
        return pygame.Rect(0, 0, max(1, w - reserved), h)

    def _frame_inputs(self) -> InputState:
        app = self.app
        frame = app.stats.frames
        if frame != self._inputs_frame:
            self._inputs_frame = frame
            inputs = app.inputs()
            top = self.stack.top
            if top is not None and top is not self and top.captures_keyboard():
                # the therapist is typing in the overlay: those keys are not game input
                inputs = dataclasses.replace(inputs, keys=frozenset())
            self._inputs = inputs
            return inputs
        assert self._inputs is not None  # set in an earlier call of this frame
        return self._inputs

    # -- stepping --------------------------------------------------------------
    def update(self, frame_dt: float) -> None:
        if self.intro is not None:
            self.intro.update(frame_dt)

    def fixed_update(self, dt: float) -> None:
        session = self.live
        if self.summary is not None:
            return
        if self.intro is not None and not self.intro.finished:
            return  # the instruction screen or the 3-2-1: the game has not started
        if not session.done:
            session.tick(self._frame_inputs())
        if session.done:
            if session.stopped:  # an input failed (the camera): said on screen, kept as aborted
                self.app.notify(session.stopped)
            self.end("aborted" if session.stopped else "complete")

    def _finish(self, status: str) -> dict[str, Any]:
        """Finish the session; the app keeps the summary as ``last_summary`` (``play --json``)."""
        self.summary = summary = self.live.finish(status)
        if self.attached:
            self.app.last_summary = summary
        return summary

    def end(self, status: str) -> None:
        """Finish the session and show the results (pops any overlay first)."""
        if self.summary is not None:
            return
        summary = self._finish(status)
        kit = getattr(self.view, "kit", None)
        if status == "complete" and kit is not None:
            kit.sounds.play("end")
        if self.stack.top is not self:
            self.stack.pop_to(self)
        self.app.nav.results(
            summary, options=self.options, choice=self.choice, plan_next=self.plan_next
        )

    # -- drawing ---------------------------------------------------------------
    def _surfaces(self, surface: Any) -> tuple[Any, Any]:
        """(play area, view below the HUD bar) as subsurfaces, cached per window and layout."""
        area = self.play_area(surface.get_size())
        rect = self._hud.view_rect(area.size)
        key = (id(surface), tuple(area), tuple(rect))
        cached = self._view_cache
        if cached is None or cached[0] != key:
            sub = surface.subsurface(area)
            cached = self._view_cache = (key, (sub, sub.subsurface(rect)))
            self._tell_view_layout(surface.get_size())
        return cached[1]

    def _view_surface(self, surface: Any) -> Any:
        return self._surfaces(surface)[1]

    def draw(self, surface: Any, alpha: float) -> None:
        t0 = time.perf_counter()
        session = self.live
        intro = self.intro
        if intro is not None and intro.covers_game:
            intro.draw(surface)
            self.draw_ms = (time.perf_counter() - t0) * 1000.0
            return
        snap = session.snapshot()
        area, view_surface = self._surfaces(surface)
        view = self.view
        if view is None:
            raise RuntimeError("the play scene has no view before it enters")
        view.draw(view_surface, snap, alpha)
        if intro is not None:
            intro.draw(view_surface)  # 3, 2, 1, Go! over the game's first frame
        paused = session.paused
        top = self.stack.top
        if top is not None and top is not self and top.hides_banner:
            paused = None  # the pause overlay says it itself
        status = view.status(snap) if hasattr(view, "status") else {}
        self._hud.draw(
            area,
            title=self.title,
            score=float(snap.get("score", session.score)),
            t=float(session.t),
            duration=session.end_t,
            paused=paused,
            score_text=status.get("score"),
            time_text=status.get("time"),
        )
        self.draw_ms = (time.perf_counter() - t0) * 1000.0
        self.app.record_game_frame(session)  # the app times the whole frame for frame_ms
