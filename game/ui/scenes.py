"""Scenes and the scene stack (a pushdown automaton, Nystrom's "State" pattern).

A :class:`Scene` is one screen of the app: the main menu, a running game, the
pause overlay, the results screen. The :class:`SceneStack` holds them; only
the top scene receives input, and the fixed-step loop steps the top scene
(plus the scenes below it for as long as a scene says ``passes_update``, as
the live therapist overlay does). Drawing starts at the highest opaque scene
and goes up, so a game keeps drawing under an overlay.

The stack itself is plain Python and testable without a display. pygame and
pygame_gui are imported only inside :class:`GuiScene` methods (the base of
the menus, overlays and results), never at import time.

Screens never import each other or the app. A scene reaches the app through
:class:`Host` (``scene.app``, implemented by :class:`game.ui.app.App`) and asks
:class:`Navigation` (``app.nav``, implemented by
:class:`game.ui.navigation.Navigator`, the only code that constructs screens) to
go somewhere: the main menu, a game, its results, a subject's history or plan.
What travels between screens is plain data (:mod:`game.ui.choice`).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol  # Any: pygame surfaces, fonts and events, pygame_gui widgets

from devices.clock import Clock
from game.runtime.loop import FixedStepLoop
from game.runtime.options import SessionOptions
from game.runtime.session import Session
from game.runtime.settings import UserSettings
from game.store import SessionStore
from game.ui.choice import MenuChoice, PlanReturn
from game.ui.frame_stats import FrameStats
from game.ui.layout import Layout, scaled_theme
from game.ui.theme import palette_for
from levels.base import InputState, LevelSpec
from levels.view import STANDARD, Palette


class Playing(Protocol):
    """A running game as its overlays, the therapist console and the navigation see it
    (implemented by :class:`game.ui.screens.play.PlayScene`)."""

    @property
    def session(self) -> Session | None:
        """The game's session (None only before the scene has entered)."""
        ...

    @property
    def summary(self) -> dict[str, Any] | None:
        """The finished session's summary, None while it runs."""
        ...

    @property
    def therapist_notices(self) -> list[str]:
        """What the session told the therapist on starting (a default model in use, a
        decoder to calibrate): shown on the console, never on the subject's screen."""
        ...

    def open_therapist(self) -> Scene | None:
        """F2: raise the therapist console or push its overlay (None: the console is off)."""
        ...

    def end(self, status: str) -> None:
        """Finish the session as ``status`` and show its results."""


class Console(Protocol):
    """The therapist console's own window (``--console window``) as a game sees it
    (implemented by :class:`game.ui.screens.console.ConsoleWindow`)."""

    @property
    def scene(self) -> Scene:
        """The console's controls."""
        ...

    def attach(self, play: Playing) -> None:
        """Show this game."""

    def detach(self, play: Playing) -> None:
        """Stop showing ``play`` (when it is the game shown)."""

    def show(self) -> None:
        """Show and raise the window."""


class InputFeed(Protocol):
    """Where a game's input comes from (implemented by :class:`devices.input_hub.InputHub`).

    A hub may also have ``sources`` (the human inputs it listens to), which the
    play scene sets for the session and restores afterwards.
    """

    def handle(self, event: Any) -> None:
        """Feed one pygame event."""

    def state(self, window_size: tuple[int, int]) -> InputState:
        """The input of this instant (the pointer normalised to ``window_size`` px)."""
        ...

    def drain_events(self) -> list[tuple[str, dict[str, Any]]]:
        """What happened to the input devices since the last call (a gamepad lost, ...)."""
        ...


class Navigation(Protocol):
    """Where a screen can go. Each call builds the screen and shows it."""

    def main_menu(self, choice: MenuChoice | None = None) -> None:
        """Back to the main menu (in place of the current screen)."""

    def play(
        self,
        options: SessionOptions,
        *,
        session: Session | None = None,
        choice: MenuChoice | None = None,
        plan_next: PlanReturn | None = None,
    ) -> Session:
        """Start a game (built from ``options`` unless ``session`` is given) in place of
        the current screen; raises what the build raises or ``SessionStartError``."""
        ...

    def results(
        self,
        summary: Mapping[str, Any],
        *,
        options: SessionOptions | None = None,
        choice: MenuChoice | None = None,
        plan_next: PlanReturn | None = None,
    ) -> None:
        """The results of a finished session, in place of the current screen."""

    def plan(self, subject: str, *, choice: MenuChoice | None = None, rest_s: float = 0.0,
             replace: bool = False) -> None:  # fmt: skip
        """A subject's plan of the day: pushed over the menu, or in place of the current
        screen (``replace``, after a plan step's results)."""

    def history(self, subject: str, game: str | None = None) -> None:
        """A subject's history, pushed over the current screen."""

    def plan_editor(self, subject: str, *, choice: MenuChoice | None = None) -> None:
        """The editor of a subject's plan (games, conditions, durations, rests, days),
        pushed over the current screen."""

    def presets(self, subject: str, game: str | None = None) -> None:
        """A subject's presets and their history, pushed over the current screen."""

    def settings(self, spec: LevelSpec, subject: str | None = None) -> None:
        """A game's settings (or a subject's preset), pushed over the current screen."""

    def pause(self, play: Playing) -> GuiScene:
        """A pause overlay for the running game ``play`` (the game keeps it for reuse)."""
        ...

    def therapist(self, play: Playing) -> GuiScene:
        """A therapist's side panel for ``play`` (the game keeps it for reuse)."""
        ...


class Host(Protocol):
    """The app as a screen sees it (implemented by :class:`game.ui.app.App`).

    Read-only members are properties, so that the app may hold a more precise
    type (its :class:`~game.ui.navigation.Navigator`, its console window);
    ``running``, ``last_summary`` and ``instructions_seen`` are written by screens.
    """

    running: bool
    #: the summary of the last session finished in this app (``play --json``)
    last_summary: dict[str, Any] | None
    #: (subject, game) pairs whose instruction page was shown in this app run
    instructions_seen: set[tuple[str | None, str]]

    @property
    def db_path(self) -> Path | None: ...

    @property
    def clock(self) -> Clock: ...

    @property
    def input_hub(self) -> InputFeed: ...

    @property
    def console(self) -> Console | None: ...

    @property
    def console_mode(self) -> str: ...

    @property
    def stats(self) -> FrameStats: ...

    @property
    def loop(self) -> FixedStepLoop | None: ...

    @property
    def mouse_window(self) -> Any:
        """The ``pygame.Window`` under the mouse; None: the app's own window."""
        ...

    @property
    def nav(self) -> Navigation: ...

    @property
    def stack(self) -> SceneStack: ...

    @property
    def size(self) -> tuple[int, int]: ...

    @property
    def store(self) -> SessionStore: ...

    @property
    def settings(self) -> UserSettings: ...

    @property
    def ui_scale_setting(self) -> float: ...

    def font(self, px: int) -> Any: ...

    def set_ui_scale(self, factor: float) -> float:
        """Apply and keep the user's text size ``factor``."""
        ...

    def relayout(self) -> None:
        """Every screen lays itself out again (a text size or palette change)."""

    def inputs(self) -> InputState: ...

    def notify(self, text: str, seconds: float = 4.0) -> None: ...

    def record_game_frame(self, session: Session) -> None:
        """A play scene drew ``session``'s game this frame: the app adds the whole
        frame's time (console and both flips included) to the session's ``frame_ms``."""

    def start_session(
        self,
        options: SessionOptions,
        *,
        session: Session | None = None,
        choice: MenuChoice | None = None,
        plan_next: PlanReturn | None = None,
    ) -> Session: ...


class Scene:
    """One screen. Subclasses override the hooks they need.

    Attributes:
        control_hz: rate of :meth:`fixed_update` in Hz, an integer multiple of
            the frame rate; None: this scene has no fixed-step logic (menus,
            overlays), only the per-frame :meth:`update`.
        overlay: True when the scene below stays visible (drawn first).
        passes_update: True when the scenes below keep being stepped while
            this one is on top (a live overlay); False freezes them.
        app: the owning :class:`Host`, set by the stack on push (or by
            :meth:`GuiScene.prepare`); reading it raises :class:`RuntimeError`
            while the scene has none (see :attr:`attached`).
        stack: the :class:`SceneStack` the scene is on, set on push; reading it
            raises :class:`RuntimeError` while the scene is on no stack.
    """

    control_hz: int | None = None
    overlay: bool = False
    passes_update: bool = False
    name: str = "scene"

    def __init__(self) -> None:
        self._app: Host | None = None
        self._stack: SceneStack | None = None

    @property
    def app(self) -> Host:
        """The app this scene belongs to; RuntimeError while it has none."""
        if self._app is None:
            raise RuntimeError(f"scene {self.name!r} has no app: push it onto an app's stack")
        return self._app

    @app.setter
    def app(self, app: Host | None) -> None:
        self._app = app

    @property
    def stack(self) -> SceneStack:
        """The stack this scene is on; RuntimeError while it is on none."""
        if self._stack is None:
            raise RuntimeError(f"scene {self.name!r} is not on a scene stack")
        return self._stack

    @stack.setter
    def stack(self, stack: SceneStack | None) -> None:
        self._stack = stack

    @property
    def attached(self) -> bool:
        """True when the scene has an app (pushed onto an app's stack, or prepared)."""
        return self._app is not None

    @property
    def stacked(self) -> bool:
        """True when the scene has been pushed onto a stack."""
        return self._stack is not None

    # -- lifecycle ---------------------------------------------------------
    def enter(self) -> None:
        """Called when pushed (or when it replaces another scene)."""

    def exit(self) -> None:
        """Called when popped or replaced; release UI elements and resources."""

    def pause(self) -> None:
        """Called when another scene is pushed on top of this one."""

    def resume(self) -> None:
        """Called when the scene on top of this one was popped."""

    # -- per frame / per step --------------------------------------------
    def handle(self, events: Sequence[Any]) -> None:
        """Input events of this frame (only the top scene gets them)."""

    def fixed_update(self, dt: float) -> None:
        """One fixed step of ``dt`` s (= 1/control_hz)."""

    def update(self, frame_dt: float) -> None:
        """Once per frame for the top scene (GUI animation), ``frame_dt`` in s."""

    def draw(self, surface: Any, alpha: float) -> None:
        """Draw the scene; ``alpha`` in [0, 1] interpolates between the last two steps."""

    def resize(self, size: tuple[int, int]) -> None:
        """The window changed to ``size`` pixels (width, height)."""

    # -- what a game under this scene asks of it ------------------------------
    #: True for an overlay that says itself why the game is paused (the game's HUD
    #: then leaves out its pause banner)
    hides_banner: bool = False

    def reserved_width(self, size: tuple[int, int]) -> int:
        """Pixels at the right of a window of ``size`` that a game below leaves to this
        scene (a side panel); 0 by default."""
        return 0

    def captures_keyboard(self) -> bool:
        """True while this scene takes the keyboard (typing): a game below then gets no keys."""
        return False

    def on_input_event(self, kind: str, data: dict[str, Any]) -> None:
        """An input device event (``gamepad_lost``, ``gamepad_added``, ...), sent to every
        scene on the stack."""


class SceneStack:
    """A stack of scenes; the last element is the top."""

    def __init__(self, app: Host | None = None) -> None:
        self.app = app
        self._scenes: list[Scene] = []
        #: bumped on every push/pop/replace (the app uses it to spot a slow scene change)
        self.version = 0

    def __len__(self) -> int:
        return len(self._scenes)

    def __iter__(self) -> Iterator[Scene]:
        return iter(self._scenes)

    def __contains__(self, scene: object) -> bool:
        return scene in self._scenes

    @property
    def top(self) -> Scene | None:
        return self._scenes[-1] if self._scenes else None

    @property
    def scenes(self) -> tuple[Scene, ...]:
        return tuple(self._scenes)

    def push(self, scene: Scene) -> Scene:
        if scene in self._scenes:
            raise ValueError(f"scene {scene.name!r} is already on the stack")
        below = self.top
        if below is not None:
            below.pause()
        return self._enter(scene)

    def _enter(self, scene: Scene) -> Scene:
        scene.app = self.app
        scene.stack = self
        self._scenes.append(scene)
        self.version += 1
        scene.enter()
        return scene

    def pop(self) -> Scene:
        if not self._scenes:
            raise IndexError("pop from an empty scene stack")
        scene = self._scenes.pop()
        self.version += 1
        scene.exit()
        below = self.top
        if below is not None:
            below.resume()
        return scene

    def pop_to(self, scene: Scene) -> None:
        """Pop every scene above ``scene`` (which stays)."""
        if scene not in self._scenes:
            raise ValueError(f"scene {scene.name!r} is not on the stack")
        while self.top is not scene:
            self.pop()

    def replace(self, scene: Scene) -> Scene:
        """Swap the top scene for ``scene`` (the scene below is not resumed)."""
        if scene in self._scenes:
            raise ValueError(f"scene {scene.name!r} is already on the stack")
        if self._scenes:
            self._scenes.pop().exit()
        return self._enter(scene)

    def clear(self) -> None:
        while self._scenes:
            self.version += 1
            self._scenes.pop().exit()

    def reset(self, scene: Scene) -> Scene:
        """Empty the stack and push ``scene`` (e.g. back to the main menu)."""
        self.clear()
        return self.push(scene)

    # -- what runs this frame --------------------------------------------
    def updating(self) -> list[Scene]:
        """Scenes stepped this frame, bottom first: the top and those it lets through."""
        out: list[Scene] = []
        for scene in reversed(self._scenes):
            out.append(scene)
            if not scene.passes_update:
                break
        out.reverse()
        return out

    def stepped(self) -> list[Scene]:
        """Scenes of :meth:`updating` that have fixed-step logic (``control_hz`` set)."""
        return [s for s in self.updating() if s.control_hz is not None]

    def control_hz(self) -> int | None:
        """The fixed-step rate of this frame: the stepped scenes must agree."""
        rates = {s.control_hz for s in self.stepped() if s.control_hz is not None}
        if len(rates) > 1:
            raise ValueError(f"stepped scenes disagree on the control rate: {sorted(rates)}")
        return rates.pop() if rates else None

    def visible(self) -> list[Scene]:
        """Scenes drawn this frame, bottom first: from the highest opaque scene up."""
        out: list[Scene] = []
        for scene in reversed(self._scenes):
            out.append(scene)
            if not scene.overlay:
                break
        out.reverse()
        return out

    def handle(self, events: Iterable[Any]) -> None:
        top = self.top
        if top is not None:
            top.handle(list(events))


THEME_PATH = Path(__file__).with_name("theme.json")
_BASE_THEME: dict[str, Any] | None = None


def base_theme() -> dict[str, Any]:
    """The app's pygame_gui theme (``theme.json``) at scale 1, read once."""
    global _BASE_THEME
    if _BASE_THEME is None:
        import json

        _BASE_THEME = json.loads(THEME_PATH.read_text()) if THEME_PATH.exists() else {}
    return _BASE_THEME


_THEMES: dict[tuple[str, float], dict[str, Any]] = {}


def themed(palette: Palette, scale: float) -> dict[str, Any]:
    """The pygame_gui theme for ``palette`` at UI ``scale`` (colours and fonts), made once."""
    key = (palette.name, scale)
    theme = _THEMES.get(key)
    if theme is None:
        from game.ui.theme import gui_theme

        theme = _THEMES[key] = scaled_theme(gui_theme(palette, base_theme()), scale)
    return theme


class GuiScene(Scene):
    """A scene whose widgets are pygame_gui elements in its own ``UIManager``.

    Subclasses build their elements in :meth:`build` (called on enter and
    after every resize) and react to events in :meth:`on_event`, which gets
    every event the UI did not consume (including pygame_gui's own
    ``UI_BUTTON_PRESSED`` and friends).
    """

    #: fill the window with the palette's background before drawing (overlays never do)
    fills_background: bool = True
    #: keep the built UI when popped, so that pushing the scene again is instant
    keep_ui: bool = False

    def __init__(self) -> None:
        super().__init__()
        self.manager: Any = None
        self._ui_size: tuple[int, int] | None = None
        self._ui_scale: float | None = None
        #: lengths for the current window (``layout.px(v)``), set before :meth:`build`
        self.layout: Layout = Layout((1280, 720), 1.0)
        #: the scene's widgets by name; ``el["message"]`` (a MessageArea) shows :meth:`say`
        self.el: dict[str, Any] = {}
        self.message = ""
        self.message_is_error = False
        #: the user's palette (standard or high contrast), set before :meth:`build`
        self.palette: Palette = STANDARD

    @property
    def background(self) -> tuple[int, int, int]:
        """The window's background colour: the palette's."""
        return self.palette.bg

    def user_palette(self) -> Palette:
        """The palette the user's settings ask for (high contrast or standard)."""

        try:
            return palette_for(self.app.settings)
        except Exception:  # an unreadable settings file: the standard look
            return STANDARD

    def say(self, text: str, *, error: bool = False) -> None:
        """Show ``text`` in the scene's message area (red when ``error``), now or once built."""
        self.message, self.message_is_error = text, error
        area = self.el.get("message")
        if area is not None:
            area.show(text, error)

    def prepare(self, app: Host) -> None:
        """Build the UI before the first push (pygame_gui elements take tens of ms)."""
        self.app = app
        self._ensure_ui()

    def _ensure_ui(self) -> bool:
        """Create or resize the UI for the window; True when it was (re)built."""
        import pygame
        import pygame_gui

        size = self.ui_size()
        layout = Layout.for_window(size, self.app.ui_scale_setting)
        palette = self.user_palette()
        same_look = self._ui_scale == layout.scale and palette == self.palette
        if self.manager is not None and self._ui_size == size and same_look:
            return False
        self.layout = layout
        if self.manager is None or not same_look:
            if self.manager is not None:
                self.manager.clear_and_reset()
            self.palette = palette
            # the theme's fonts follow the UI scale, its colours the palette: a new manager
            self.manager = pygame_gui.UIManager(size, themed(palette, layout.scale))
            manager = self.manager

            def mouse_here() -> None:
                # pygame.mouse.get_pos() is relative to the window under the mouse: only
                # this scene's own window may hover its widgets
                manager.mouse_position = (
                    manager.calculate_scaled_mouse_position(pygame.mouse.get_pos())
                    if self.mouse_is_here()
                    else (-(10**6), -(10**6))
                )

            manager._update_mouse_position = mouse_here
        else:
            self.manager.set_window_resolution(size)
            self.manager.clear_and_reset()
        self._ui_size = size
        self._ui_scale = layout.scale
        self.build()
        return True

    def mouse_is_here(self) -> bool:
        """True while the mouse is over this scene's window (the app's main window)."""
        return not self.attached or self.app.mouse_window is None

    def ui_size(self) -> tuple[int, int]:
        """The size of the surface this scene's UI lives on (the app window by default)."""
        return self.app.size

    def text_width(self, text: str, object_id: str | None = None, kind: str = "label") -> int:
        """Width in px of ``text`` in the theme font of a ``kind`` widget with ``object_id``."""
        ids = ([object_id] if object_id else []) + [kind]
        font = self.manager.get_theme().get_font(ids)
        return int(font.get_rect(text).width) if text else 0

    def text_box_height(self, html: str, width: int, object_id: str | None = None) -> int:
        """Height in px a wrapped ``UITextBox`` of ``width`` needs to show ``html`` whole."""
        import pygame
        from pygame_gui.elements import UITextBox

        box = UITextBox(html, pygame.Rect(-10000, 0, width, -1), self.manager, object_id=object_id)
        height = int(box.rect.height)
        box.kill()
        return height

    def line_height(self, object_id: str | None = None, kind: str = "label") -> int:
        ids = ([object_id] if object_id else []) + [kind]
        return int(self.manager.get_theme().get_font(ids).get_rect("Ag").height)

    def enter(self) -> None:
        if not self._ensure_ui():
            self.reenter()

    def reenter(self) -> None:
        """Pushed again with its kept UI (``keep_ui``): bring the widgets up to date."""

    def exit(self) -> None:
        if self.manager is None:
            return
        if self.keep_ui:
            self.manager.set_focus_set(None)  # no text field keeps the keyboard
        else:
            self.manager.clear_and_reset()
            self.manager = None
            self._ui_size = None

    def build(self) -> None:
        """Create the scene's UI elements for the current window size."""

    def rebuild(self) -> None:
        self.manager.clear_and_reset()
        self.build()

    def resize(self, size: tuple[int, int]) -> None:
        if self.manager is not None:
            self._ensure_ui()

    def handle(self, events: Sequence[Any]) -> None:
        for ev in events:
            if self.manager is None or not self.stacked or self.stack.top is not self:
                return  # an event before this one closed or covered the scene
            if not self.manager.process_events(ev):
                self.on_event(ev)

    def on_event(self, event: Any) -> None:
        """An event the UI did not consume."""

    def update(self, frame_dt: float) -> None:
        self.manager.update(frame_dt)

    def draw(self, surface: Any, alpha: float) -> None:
        if self.fills_background and not self.overlay:
            surface.fill(self.background)
        self.draw_content(surface, alpha)
        self.manager.draw_ui(surface)

    def draw_content(self, surface: Any, alpha: float) -> None:
        """Drawing under the widgets (charts, dimming); nothing by default."""

    def text_focused(self) -> bool:
        """True while a text entry of this scene has keyboard focus."""
        import pygame_gui

        focus = self.manager.get_focus_set() if self.manager is not None else None
        if not focus:
            return False
        return any(isinstance(el, pygame_gui.elements.UITextEntryLine) for el in focus)


def escape_html(text: str) -> str:
    """Escape text for pygame_gui's HTML-like text boxes."""
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


class MessageArea:
    """A wrapped status line (green) or error (red) in a pygame_gui text box."""

    def __init__(
        self, rect: Any, manager: Any, container: Any = None, text: str = "", error: bool = False
    ) -> None:
        from pygame_gui.elements import UITextBox

        self.text = text
        self.error = error
        self.box = UITextBox(
            escape_html(text) or " ",
            rect,
            manager,
            container=container,
            object_id="#error" if error else "#message",
        )

    def show(self, text: str, error: bool = False) -> None:
        if text == self.text and error == self.error:
            return
        colour_changed = error != self.error
        self.text, self.error = text, error
        if colour_changed:  # the theme colour is taken when the text is laid out
            self.box.change_object_id("#error" if error else "#message")
        self.box.set_text(escape_html(text) or " ")
