"""The windowed app: display, clock, fixed-step loop, scene stack and input.

``App`` owns one resizable window (1280×720 by default; F11 toggles
fullscreen), a :class:`~game.runtime.loop.Clock` (real in the app, manual in tests),
a :class:`~game.runtime.loop.FixedStepLoop` whose rate follows the scenes being
stepped, the :class:`~game.ui.scenes.SceneStack` and the
:class:`~devices.input_hub.InputHub`, which sees every pygame event.

Nothing here touches pygame at import time: ``pygame.display.init()`` and
``pygame.font.init()`` run in :meth:`App.__init__`. Tests drive the app one
frame at a time with :meth:`App.step_frame` under ``SDL_VIDEODRIVER=dummy``.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any  # Any: pygame surfaces, fonts and events

from game.runtime.build import build_session
from game.runtime.loop import Clock, FixedStepLoop, RealClock, validate_rates
from game.runtime.options import SessionOptions
from game.runtime.session import Session
from game.runtime.settings import SettingsError, UserSettings, open_store, parse_console_mode
from game.store import SessionStore
from game.ui.choice import MenuChoice, PlanReturn
from game.ui.frame_stats import FrameStats
from game.ui.layout import SCALE_CHOICES, Layout
from game.ui.navigation import Navigator
from game.ui.scenes import InputFeed, SceneStack
from game.ui.screens.console import ConsoleWindow
from game.ui.theme import palette_for, ui_font
from levels.base import InputState

__all__ = ["App", "FrameInfo", "FrameStats", "Notice", "run_menu", "run_play"]

#: SDL's hint for how a window's pixels reach the screen (``0``: the driver's own framebuffer)
FRAMEBUFFER_HINT = "SDL_FRAMEBUFFER_ACCELERATION"
DEFAULT_SIZE = (1280, 720)
MIN_SIZE = (640, 360)
TITLE = "motortrain"


def software_framebuffer() -> bool:
    """On Linux and the BSDs, present the windows' pixels through the video driver's own
    framebuffer (X11 shared memory, Wayland shm) unless the environment says otherwise.

    SDL may otherwise present them through an OpenGL texture, which without a GPU
    is Mesa's software rasteriser: two worker threads and 9 ms of CPU for each
    flip of a 1280x720 window, against 0.1 ms through shared memory (measured
    under Xvfb). Windows and macOS keep SDL's choice (Direct3D, Metal).
    Returns True when the hint was set here.
    """
    import os
    import sys

    unix = sys.platform.startswith(("linux", "freebsd", "openbsd", "netbsd"))
    if FRAMEBUFFER_HINT in os.environ or not unix:
        return False
    os.environ[FRAMEBUFFER_HINT] = "0"
    return True


@dataclass(frozen=True)
class FrameInfo:
    """What one :meth:`App.step_frame` did: fixed steps run and the render alpha."""

    steps: int
    alpha: float
    work_ms: float


@dataclass
class Notice:
    """A short message drawn over every scene for ``remaining`` seconds."""

    text: str
    remaining: float


class App:
    """The app shell. See the module docstring.

    Args:
        size: initial window size in pixels.
        frame_hz: render rate in Hz; every scene's control rate must be an
            integer multiple of it.
        clock: time source; a :class:`~game.runtime.loop.RealClock` by default.
        input_hub: the input hub; by default ``devices.input_hub.InputHub()``.
        max_frames_behind: the loop runs at most this many frames' worth of
            fixed steps per frame (the rest is dropped, no catch-up spiral).
        db: session database path; None uses the store's default location.
        settings_path: per-user settings file; None uses the default location.
        fullscreen: start in fullscreen.
        console: the therapist console (``--console``): ``window`` (a second
            window), ``overlay`` (a side panel on F2) or ``off``; None: the
            ``console`` setting, else a window where the video driver can open
            one and the overlay otherwise.
        sleep: ``sleep(seconds)`` between frames; :func:`time.sleep` by default
            (a test with a :class:`~game.runtime.loop.ManualClock` passes ``clock.advance``).
    """

    def __init__(
        self,
        *,
        size: tuple[int, int] = DEFAULT_SIZE,
        frame_hz: int = 60,
        clock: Clock | None = None,
        input_hub: InputFeed | None = None,
        max_frames_behind: int = 5,
        db: str | Path | None = None,
        settings_path: str | Path | None = None,
        fullscreen: bool = False,
        sleep: Callable[[float], None] | None = None,
        console: str | None = None,
    ) -> None:
        import pygame

        validate_rates(frame_hz, frame_hz)
        if max_frames_behind < 1:
            raise ValueError("max_frames_behind must be >= 1")
        self.pg = pygame
        software_framebuffer()
        pygame.display.init()
        pygame.font.init()  # pygame_gui needs it before the first UIManager
        pygame.display.set_caption(TITLE)
        self.frame_hz = frame_hz
        self.max_frames_behind = max_frames_behind
        self.clock: Clock = clock or RealClock()
        self.db_path = Path(db) if db is not None else None
        self.settings_path = Path(settings_path) if settings_path is not None else None
        self._settings: UserSettings | None = None
        self._windowed_size = (max(size[0], MIN_SIZE[0]), max(size[1], MIN_SIZE[1]))
        self.fullscreen = False
        self.surface = pygame.display.set_mode(self._windowed_size, pygame.RESIZABLE)
        if input_hub is None:
            from devices.input_hub import InputHub

            input_hub = InputHub()
        self.input_hub: InputFeed = input_hub
        self.stack = SceneStack(self)
        #: builds and shows every screen (:mod:`game.ui.navigation`)
        self.nav = Navigator(self)
        self.loop: FixedStepLoop | None = None
        #: whole-frame times (game, console, both flips) and dropped frames (frame_stats)
        self.stats = FrameStats(frame_hz=frame_hz)
        #: sessions whose game was drawn in this frame (:meth:`record_game_frame`)
        self._drawn: list[Session] = []
        self._timed_session: Session | None = None
        self.running = True
        self.notices: list[Notice] = []
        #: the summary of the last session finished in this app (see PlayScene)
        self.last_summary: dict[str, Any] | None = None
        #: (subject, game) pairs whose instruction page was shown in this app run
        self.instructions_seen: set[tuple[str | None, str]] = set()
        self._fonts: dict[int, Any] = {}
        self._store: SessionStore | None = None
        self._last: float | None = None
        self._stack_changed = False
        self._timer: Callable[[], float] = time.perf_counter
        #: sleeps between frames; tests with a ManualClock pass its ``advance``
        self._sleep: Callable[[float], None] = sleep or time.sleep
        self.mouse_window: Any = None
        self.console: ConsoleWindow | None = None
        if fullscreen:  # before the console opens: it is placed beside (or away from) the game
            self.toggle_fullscreen()
        self.console_mode: str
        self.console_mode, self.console = self._open_console(console)

    def _open_console(self, asked: str | None) -> tuple[str, ConsoleWindow | None]:
        if asked is None:
            saved = self.settings.get("console")
            try:
                asked = parse_console_mode(saved) if isinstance(saved, str) else None
            except ValueError:
                asked = None
        else:
            asked = parse_console_mode(asked)
        mode, console, notice = self.nav.open_console(asked)
        if notice:
            self.notify(notice, 8.0)
        return mode, console

    # -- resources ---------------------------------------------------------
    @property
    def size(self) -> tuple[int, int]:
        return self.surface.get_size()

    def font(self, px: int) -> Any:
        """The app's font (the menus' family) as wide as pygame's default at ``px``, cached."""
        font = self._fonts.get(px)
        if font is None:
            font = self._fonts[px] = ui_font(px)
        return font

    @property
    def _size_keys(self) -> dict[int, int]:
        """Ctrl + these keys make everything larger (+1), smaller (−1) or normal (0)."""
        pg = self.pg
        return {
            pg.K_EQUALS: 1, pg.K_PLUS: 1, pg.K_KP_PLUS: 1,
            pg.K_MINUS: -1, pg.K_KP_MINUS: -1,
            pg.K_0: 0, pg.K_KP0: 0,
        }  # fmt: skip

    def step_ui_scale(self, step: int) -> float:
        """Text and widget size one choice up (``step`` 1), down (−1) or back to normal
        (0) among :data:`game.ui.layout.SCALE_CHOICES`; applied at once (each screen lays
        itself out again) and kept in the settings file. Returns the new factor."""
        factors = sorted(f for _, f in SCALE_CHOICES)
        now = self.ui_scale_setting
        if step > 0:  # the next choice above (a hand-set value between two counts too)
            new = min((f for f in factors if f > now + 1e-9), default=factors[-1])
        elif step < 0:
            new = max((f for f in factors if f < now - 1e-9), default=factors[0])
        else:
            new = 1.0
        return self.set_ui_scale(new)

    def set_ui_scale(self, factor: float) -> float:
        """Text and widget size ``factor`` (one of :data:`game.ui.layout.SCALE_CHOICES`, the
        settings menu's choice): applied at once and kept in the settings file."""
        new = float(factor)
        label = next((name for name, f in SCALE_CHOICES if f == new), f"{new:g}")
        settings = self.settings
        settings.set("ui_scale", new)
        try:
            settings.save()
            kept = ""
        except (SettingsError, OSError) as exc:
            kept = f" (not saved: {exc})"
        self.relayout()  # every screen lays itself out again at the new scale
        self.notices = [n for n in self.notices if not n.text.startswith("Text size:")]
        self.notify(f"Text size: {label} ({round(new * 100)} %); Ctrl + / Ctrl − / Ctrl 0{kept}")
        return new

    def relayout(self) -> None:
        """Every screen (and the console window) lays itself out again: after a change of
        the text size or the palette in the settings."""
        self._resized()
        if self.console is not None and self.console.scene.manager is not None:
            self.console.scene._ensure_ui()  # the therapist console's window

    @property
    def ui_scale_setting(self) -> float:
        """The user's UI size factor (``ui_scale`` in the settings; 1 = follow the window)."""
        value = self.settings.get("ui_scale", 1.0)
        return float(value) if isinstance(value, int | float) else 1.0

    @property
    def store(self) -> SessionStore:
        """The shared :class:`~game.store.SessionStore`, opened on first use."""
        if self._store is None:
            self._store = open_store(self.db_path)
        return self._store

    @property
    def settings(self) -> UserSettings:
        """The per-user :class:`~game.runtime.settings.UserSettings`, loaded on first use."""
        if self._settings is None:
            self._settings = UserSettings.load(self.settings_path)
        return self._settings

    def release_store(self) -> None:
        """Close the shared store (a session opens its own connection)."""
        if self._store is not None:
            self._store.close()
            self._store = None

    def start_session(
        self,
        options: SessionOptions,
        *,
        session: Session | None = None,
        choice: MenuChoice | None = None,
        plan_next: PlanReturn | None = None,
    ) -> Session:
        """Switch to the play scene of a session; the one way into a game (every screen
        comes through here). See :meth:`game.ui.navigation.Navigator.play`."""
        return self.nav.play(options, session=session, choice=choice, plan_next=plan_next)

    def inputs(self) -> InputState:
        """The device-independent :class:`~levels.base.InputState` of this instant."""
        return self.input_hub.state(self.size)

    def notify(self, text: str, seconds: float = 4.0) -> None:
        """Show ``text`` over every scene for ``seconds`` s of frame time."""
        self.notices.append(Notice(text, seconds))
        del self.notices[:-4]

    # -- window ------------------------------------------------------------
    def toggle_fullscreen(self) -> None:
        pg = self.pg
        try:
            if self.fullscreen:
                self.surface = pg.display.set_mode(self._windowed_size, pg.RESIZABLE)
            else:
                self._windowed_size = self.surface.get_size()
                self.surface = pg.display.set_mode((0, 0), pg.FULLSCREEN)
            self.fullscreen = not self.fullscreen
        except pg.error as exc:  # some drivers refuse; keep the window as it was
            self.surface = pg.display.set_mode(self._windowed_size, pg.RESIZABLE)
            self.fullscreen = False
            self.notify(f"fullscreen not available: {exc}")
        self._resized()

    def _on_window_size(self, size: tuple[int, int]) -> None:
        w, h = max(size[0], MIN_SIZE[0]), max(size[1], MIN_SIZE[1])
        if not self.fullscreen:
            self._windowed_size = (w, h)
        surf = self.pg.display.get_surface()
        if surf is None or surf.get_size() != (w, h):
            surf = self.pg.display.set_mode((w, h), self.pg.RESIZABLE)
        self.surface = surf
        self._resized()

    def _resized(self) -> None:
        for scene in self.stack.scenes:
            scene.resize(self.size)
        if self.console is not None:
            self.console.keep_clear(self.size)  # never over the play area

    # -- frames ------------------------------------------------------------
    def _loop_for(self, control_hz: int) -> FixedStepLoop:
        loop = self.loop
        if loop is None or loop.control_hz != control_hz:
            loop = self.loop = FixedStepLoop(control_hz, self.frame_hz, self.max_frames_behind)
        return loop

    def _filter_events(self, events: Sequence[Any]) -> list[Any]:
        """Feed the input hub and take the app-wide keys; return the scene's events."""
        pg = self.pg
        out = []
        console = self.console
        for ev in events:
            if ev.type in (pg.WINDOWENTER, pg.MOUSEMOTION):
                #: the pygame.Window under the mouse (None: the game's own window)
                self.mouse_window = getattr(ev, "window", None)
            if console is not None and console.owns(ev):
                console.handle(ev)  # the therapist's window: never game input
                continue
            self.input_hub.handle(ev)
            if ev.type == pg.QUIT or (ev.type == pg.WINDOWCLOSE and console is not None):
                # with a second window open, closing the game's window sends WINDOWCLOSE only
                self.running = False
                continue
            if ev.type == pg.KEYDOWN and ev.key == pg.K_F11:
                self.toggle_fullscreen()
                continue
            if (
                ev.type == pg.KEYDOWN
                and getattr(ev, "mod", 0) & pg.KMOD_CTRL
                and ev.key in self._size_keys
            ):
                self.step_ui_scale(self._size_keys[ev.key])
                continue
            if ev.type == pg.VIDEORESIZE:
                self._on_window_size((ev.w, ev.h))
            out.append(ev)
        for kind, data in self.input_hub.drain_events():
            self.notify(_describe_input_event(kind, data))
            for scene in self.stack.scenes:
                scene.on_input_event(kind, data)
        return out

    def step_frame(
        self,
        events: Iterable[Any] | None = None,
        elapsed: float | None = None,
        *,
        flip: bool = True,
    ) -> FrameInfo:
        """Run one frame: events, fixed steps, frame update, draw, flip.

        In a frame in which, or right after which, the scene stack changed, the
        fixed steps get at most one frame's time (a new or resumed game starts
        from where it is instead of catching up the time the change took).

        Args:
            events: this frame's pygame events; None reads ``pygame.event.get()``.
            elapsed: seconds since the last frame; None reads the clock.
            flip: present the frame (``pygame.display.flip``).
        """
        t0 = self._timer()
        if events is None:
            events = self.pg.event.get()
        now = self.clock.now()
        # a late start after a change of screen (a session being built) drops no game frame
        self.stats.start(now, count=not self._stack_changed)
        self._drawn.clear()
        if elapsed is None:
            elapsed = 0.0 if self._last is None else now - self._last
        self._last = now
        elapsed = max(0.0, float(elapsed))

        version = self.stack.version
        scene_events = self._filter_events(list(events))
        self.stack.handle(scene_events)
        # A scene change (a game starting, a pause ending) may have taken long (opening a
        # device, building a session): do not fast-forward the new scene by that time.
        changed = self._stack_changed or self.stack.version != version
        step_time = min(elapsed, 1.0 / self.frame_hz) if changed else elapsed

        steps, alpha = self._run_steps(step_time)
        if steps:
            self._session_notices()

        top = self.stack.top
        if top is not None:
            top.update(elapsed)
        self.draw(alpha)
        for notice in self.notices:
            notice.remaining -= elapsed
        self.notices = [n for n in self.notices if n.remaining > 0]
        if flip:
            self.pg.display.flip()
        if self.console is not None:
            self.console.frame(elapsed)
        if not self.stack:
            self.running = False
        self._stack_changed = self.stack.version != version
        work_ms = (self._timer() - t0) * 1000.0
        self.stats.add(work_ms)
        for session in self._drawn:  # the whole frame: game, console and both flips
            session.record_frame(work_ms)
        return FrameInfo(steps, alpha, work_ms)

    def _session_notices(self) -> None:
        """Say once what the running sessions' devices announced (``peer_pinned``: whoever
        sent first was pinned as the robot; ``stream_refused``), see
        :meth:`Session.take_notices`; the events are in the session's record already."""
        for scene in self.stack.scenes:
            session = getattr(scene, "session", None)
            if isinstance(session, Session):
                for message in session.take_notices():
                    self.notify(message, 8.0)

    def record_game_frame(self, session: Session) -> None:
        """A play scene drew ``session``'s game in this frame: the frame's whole time
        (events, steps, drawing, the console, the flips of both windows) goes into the
        session's ``frame_ms`` when the frame ends. A new session starts the frame
        statistics (and their dropped-frame count) afresh."""
        if session is not self._timed_session:
            self._timed_session = session
            self.stats.restart()
        if session not in self._drawn:
            self._drawn.append(session)

    def _run_steps(self, elapsed: float) -> tuple[int, float]:
        """Advance the fixed-step loop by ``elapsed`` s and run the steps due; (steps, alpha)."""
        rate = self.stack.control_hz()
        if rate is None:
            return 0, 1.0
        loop = self._loop_for(rate)
        steps, alpha = loop.advance(elapsed)
        stepped = self.stack.stepped()
        for i in range(steps):
            for scene in stepped:
                scene.fixed_update(loop.dt)
            if self.stack.stepped() != stepped:  # a scene ended or was replaced mid-frame
                return i + 1, alpha
        return steps, alpha

    def paced(self) -> bool:
        """True when a stepped scene asks for its fixed steps in real time (``paced_steps``).

        A game on real hardware does: a device sending at the control rate
        would otherwise be read in a burst of ``control_hz/frame_hz`` steps at
        the start of each frame, i.e. see a fresh sample only at the frame rate.
        """
        return self.stack.control_hz() is not None and any(
            getattr(scene, "paced_steps", False) for scene in self.stack.stepped()
        )

    def wait_until(self, deadline: float) -> int:
        """Sleep until ``deadline`` (clock time, s); returns the fixed steps run meanwhile.

        Without a paced scene this is one sleep. With one (see :meth:`paced`),
        the wait is cut at every control period and each fixed step runs when
        it falls due, so a 240 Hz device is read 240 times a second, evenly.
        The steps see the input state of the last frame; events wait for the
        next frame.
        """
        ran = 0
        version = self.stack.version
        if self._stack_changed:  # as in step_frame: a new scene does not catch up set-up time
            self._last = self.clock.now()
        while self.running and self.stack:
            left = deadline - self.clock.now()
            if left <= 0:
                break
            rate = self.stack.control_hz()
            if rate is None or not self.paced():
                self._sleep(left)
                break
            self._sleep(min(left, self._loop_for(rate).until_next_step()))
            now = self.clock.now()
            elapsed = 0.0 if self._last is None else max(0.0, now - self._last)
            self._last = now
            ran += self._run_steps(elapsed)[0]
        if self.stack.version != version:
            self._stack_changed = True
        return ran

    def draw(self, alpha: float) -> None:
        surface = self.surface
        visible = self.stack.visible()
        if not visible:
            surface.fill((0, 0, 0))
        for scene in visible:
            scene.draw(surface, alpha)
        if self.notices:
            self._draw_notices(surface)

    def _draw_notices(self, surface: Any) -> None:
        """The notices, newest at the bottom right, in the UI's scale; a notice wider
        than the window is wrapped at word boundaries, never cut."""
        from levels.view import render_text

        L = Layout.for_window(surface.get_size(), self.ui_scale_setting)
        try:
            palette = palette_for(self.settings)
        except Exception:  # an unreadable settings file: the standard colours
            from levels.view import STANDARD as palette
        font = self.font(L.px(22))
        pad, gap = L.px(12), L.px(8)
        width = surface.get_width() - 2 * pad - L.px(16)
        y = surface.get_height() - pad
        for notice in reversed(self.notices):
            lines = _wrap(notice.text, font, width)
            imgs = [render_text(font, line, palette.text) for line in lines]
            w = max(img.get_width() for img in imgs)
            h = sum(img.get_height() for img in imgs)
            box = self.pg.Rect(0, 0, w, h)
            box.bottomright = (surface.get_width() - pad, y)
            self.pg.draw.rect(
                surface, palette.panel, box.inflate(L.px(16), L.px(10)), border_radius=L.px(6)
            )
            self.pg.draw.rect(
                surface, palette.line, box.inflate(L.px(16), L.px(10)), 1, border_radius=L.px(6)
            )
            top = box.top
            for img in imgs:
                surface.blit(img, (box.right - img.get_width(), top))
                top += img.get_height()
            y = box.top - L.px(10) - gap

    def run(self, max_frames: int | None = None) -> None:
        """Run frames at ``frame_hz`` until the window closes or the stack empties.

        Sleeping happens between frames (:meth:`wait_until`), never inside an
        update. ``max_frames`` stops earlier (tests). The window is closed at the end.
        """
        frame_s = 1.0 / self.frame_hz
        self._last = self.clock.now()
        frames = 0
        try:
            while self.running and self.stack:
                start = self.clock.now()
                self.step_frame()
                frames += 1
                if max_frames is not None and frames >= max_frames:
                    break
                self.wait_until(start + frame_s)
        finally:
            self.close()

    def close(self) -> None:
        self.stack.clear()
        self.release_store()
        if self.console is not None:
            self.console.close()
            self.console = None
        self.pg.display.quit()


def _describe_input_event(kind: str, data: dict[str, Any]) -> str:
    name = data.get("name") or data.get("device") or ""
    if kind == "gamepad_lost":
        return f"Gamepad disconnected {name}".strip()
    if kind == "gamepad_added":
        return f"Gamepad connected {name}".strip()
    if "error" in data:
        return f"{kind.replace('_', ' ')}: {data['error']}"
    return f"{kind.replace('_', ' ')} {name}".strip()


# -- CLI entry points ---------------------------------------------------------
NO_DISPLAY_EXIT = 1


def display_problem() -> str | None:
    """Why no window can be seen here, or None.

    With no display SDL falls back to its ``offscreen`` (or ``dummy``) driver and
    the app would run invisibly; unless the user chose that driver
    (``SDL_VIDEODRIVER``), say so instead.
    """
    import os

    if os.environ.get("SDL_VIDEODRIVER"):
        return None  # a driver the user asked for (tests, screenshots, a headless lab PC)
    import pygame

    try:
        pygame.display.init()
        driver = pygame.display.get_driver()
    except pygame.error as exc:
        return f"no display to open a window on ({exc})"
    if driver in ("offscreen", "dummy"):
        pygame.display.quit()
        return (
            f"no display to open a window on (SDL found none and chose its {driver} driver; "
            "is DISPLAY set?); 'play GAME --headless' runs without one"
        )
    return None


def _say_no_display() -> int | None:
    import sys

    problem = display_problem()
    if problem is None:
        return None
    print(f"main.py: {problem}", file=sys.stderr)
    return NO_DISPLAY_EXIT


def run_menu(args: argparse.Namespace) -> int:
    """``python main.py``: open the window with the main menu. Returns the exit code."""
    refused = _say_no_display()
    if refused is not None:
        return refused
    app = App(
        db=getattr(args, "db", None),
        fullscreen=bool(getattr(args, "fullscreen", False)),
        console=getattr(args, "console", None),
    )
    if not app.fullscreen and app.settings.get("fullscreen") is True:
        app.toggle_fullscreen()
    app.nav.main_menu()
    app.run()
    return 0


def run_play(
    options: SessionOptions,
    report: Callable[[dict[str, Any]], None] | None = None,
    console: str | None = None,
) -> int:
    """``python main.py play GAME`` with a window: the game, then its results screen.

    The session is built before the window opens, so a bad option fails with
    its message (the CLI prints it) and no window flashes up. ``report`` gets
    the summary of the last session played (``play --json``) once the window
    has closed.
    """
    refused = _say_no_display()
    if refused is not None:
        return refused
    clock = RealClock()
    session = build_session(options, clock=clock)
    try:
        app = App(clock=clock, db=options.db, console=console)
        app.start_session(options, session=session)
    except BaseException:
        session.finish("aborted")
        raise
    app.run()
    if report is not None and app.last_summary is not None:
        report(app.last_summary)  # the last session: "Play again" may have started more
    return 0


def _wrap(text: str, font: Any, width: int) -> list[str]:
    """``text`` in lines no wider than ``width`` px in ``font`` (a word longer than a
    line gets a line of its own)."""
    lines: list[str] = []
    line = ""
    for word in text.split():
        candidate = f"{line} {word}" if line else word
        if line and font.size(candidate)[0] > width:
            lines.append(line)
            line = word
        else:
            line = candidate
    lines.append(line)
    return lines
