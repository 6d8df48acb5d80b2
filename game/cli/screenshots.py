"""``python main.py screenshots``: every screen of every game as a PNG, and what does not fit.

For one window size (``--size WxH``), palette (``--high-contrast``) and text
size (``--text-size NAME``, the settings' choices) the command drives the app
off-screen (SDL's dummy video driver unless ``SDL_VIDEODRIVER`` says
otherwise) with a fresh database and settings file in a temporary folder:
per game the main menu, its settings, the subject's preset, the instruction
page, the countdown, play mid-session, pause, the therapist side panel, the
console window, the results, the history, a replay of the session and its
results; once the subject's plan. The virtual player plays. Each screen is
saved as ``DIR/<game>-<screen>.png`` (``plan.png`` and ``plan-editor.png`` once).

``DIR/problems.json`` lists what the checks found, as
``{screen, size, widget, problem}``:

- pygame_gui widgets: :func:`game.ui.layout.layout_findings` (outside the
  window, text cut, text boxes that scroll) and
  :func:`game.ui.layout.ink_findings` (the height of the glyphs a widget left
  in the captured frame: a font that did not scale);
- text drawn with pygame (views, HUD, charts): every text image rendered
  through :func:`levels.view.render_text` is followed to where it was blitted
  (:class:`levels.view.text_probe`) and checked by
  :func:`game.ui.layout.text_findings` (too small for the scale, cut by its
  box, overlapping another text);
- pygame_gui's own "Label Rect is too small" warnings.

The exit code is 0 with no problem, 1 otherwise (``make test`` runs it at
four settings).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any  # Any: pygame surfaces, scenes and widgets

from game.cli.parser import EXIT_FAILED, EXIT_OK, UsageError, frame_size

FRAME = 1.0 / 60.0
SUBJECT = "S01"
#: the screens of one game, in the order they are shot
GAME_SCREENS = (
    "menu",
    "settings",
    "presets",
    "instructions",
    "countdown",
    "play",
    "pause",
    "overlay",
    "console",
    "results",
    "history",
    "replay",
    "replay-results",
)


@dataclass(frozen=True)
class Problem:
    """One finding: on which screen, at which size, which widget or text, what is wrong."""

    screen: str
    size: str
    widget: str
    problem: str


def text_size_factor(name: str) -> float:
    """The ``ui_scale`` factor of a text-size choice (``game.ui.layout.SCALE_CHOICES``)."""
    from game.ui.layout import SCALE_CHOICES

    for label, factor in SCALE_CHOICES:
        if label == name:
            return factor
    names = ", ".join(label for label, _ in SCALE_CHOICES)
    raise UsageError(f"--text-size must be one of {names}, got {name!r}")


class Shooter:
    """Captures the app's frames (and the console window's) into PNGs and checks them."""

    def __init__(self, app: Any, out: Path, probe: Any, *, save: bool = True) -> None:
        self.app = app
        self.out = out
        self.probe = probe
        #: write the PNGs (False: only the checks, e.g. the test suite at 4K)
        self.save = save
        self.problems: list[Problem] = []
        self.shots: list[Path] = []
        w, h = app.size
        self.size_text = f"{w}x{h}"

    def _scale(self, size: tuple[int, int]) -> float:
        from game.ui.layout import ui_scale

        return ui_scale(size, self.app.ui_scale_setting)

    def _add(self, screen: str, findings: Sequence[tuple[str, str]], size: str) -> None:
        for widget, problem in findings:
            self.problems.append(Problem(screen, size, widget, problem))

    def shoot(self, screen: str) -> Any:
        """Draw the app's visible scenes into a probe surface, save it, check it."""

        from game.ui.layout import ink_findings, layout_findings, text_findings
        from game.ui.scenes import GuiScene

        app = self.app
        size = app.size
        scale = self._scale(size)
        frame = self.probe.surface(size)
        display = app.surface
        app.surface = frame
        try:
            visible = app.stack.visible()
            if not visible:
                frame.fill((0, 0, 0))
            per_scene: list[list[Any]] = []
            for scene in visible:
                before = len(self.probe.texts(frame))
                scene.draw(frame, 1.0)
                per_scene.append(self.probe.texts(frame)[before:])
            if app.notices:
                before = len(self.probe.texts(frame))
                app._draw_notices(frame)
                per_scene.append(self.probe.texts(frame)[before:])
        finally:
            app.surface = display
        self._save(frame, screen)
        for texts in per_scene:
            self._add(screen, text_findings(texts, size, scale), self.size_text)
        for scene in visible:
            if isinstance(scene, GuiScene) and scene.manager is not None:
                self._add(screen, layout_findings(scene.manager, size), self.size_text)
                self._add(screen, ink_findings(scene.manager, frame, size, scale), self.size_text)
        return frame

    def shoot_console(self, screen: str) -> None:
        """The console window's scene, drawn into a probe surface of the window's size."""

        from game.ui.layout import ink_findings, layout_findings, text_findings

        console = self.app.console
        if console is None:
            return
        scene = console.scene
        scene._ensure_ui()
        scene.update(FRAME)
        size = console.size
        frame = self.probe.surface(size)
        scene.draw(frame, 1.0)
        self._save(frame, screen)
        scale = self._scale(size)
        label = f"{size[0]}x{size[1]}"
        self._add(screen, text_findings(self.probe.texts(frame), size, scale), label)
        if scene.manager is not None:
            self._add(screen, layout_findings(scene.manager, size), label)
            self._add(screen, ink_findings(scene.manager, frame, size, scale), label)

    def _save(self, frame: Any, screen: str) -> None:
        import pygame

        path = self.out / f"{screen}.png"
        self.shots.append(path)
        if self.save:
            pygame.image.save(frame, str(path))

    @contextmanager
    def warnings_as_problems(self, screen: Callable[[], str]) -> Iterator[None]:
        """pygame_gui's "Label Rect is too small" warnings become problems of the screen
        being built when they are raised."""

        def show(
            message: Warning | str,
            category: type[Warning],
            filename: str,
            lineno: int,
            file: Any = None,
            line: str | None = None,
        ) -> None:
            text = " ".join(str(message).split())
            self.problems.append(Problem(screen(), self.size_text, "pygame_gui", text))

        with warnings.catch_warnings():
            warnings.simplefilter("always")
            warnings.showwarning = show
            yield


def frames(app: Any, n: int, elapsed: float = FRAME) -> None:
    import pygame

    for _ in range(n):
        app.step_frame(pygame.event.get(), elapsed, flip=False)


def play_for(app: Any, seconds: float, until: Callable[[], bool] | None = None) -> None:
    """Run ``seconds`` of frames (fast: each frame runs several frames' worth of steps)."""
    import pygame

    step = 0.25  # s of session time per drawn frame (the app allows this many steps)
    left = seconds
    while left > 1e-9:
        if until is not None and until():
            return
        dt = min(step, left)
        app.step_frame(pygame.event.get(), dt, flip=False)
        left -= dt


def _session_options(game: str, db: Path, seconds: float, seed: int) -> Any:
    from game.runtime.options import SessionOptions

    return SessionOptions(
        game=game, subject=SUBJECT, db=db, seed=seed, player="virtual", seconds=seconds
    )


def run(
    size: tuple[int, int],
    out: Path,
    *,
    high_contrast: bool = False,
    text_size: str = "normal",
    games: Sequence[str] = (),
    seconds: float = 6.0,
    history: int = 1,
    seed: int = 7,
    save: bool = True,
) -> list[Problem]:
    """Shoot every screen (module docstring) into ``out``; returns the problems found."""
    from levels.base import get, registered

    factor = text_size_factor(text_size)
    out.mkdir(parents=True, exist_ok=True)
    for old in [
        out / "plan.png",
        out / "plan-editor.png",
        *(out / f"{g}-{s}.png" for g in registered() for s in GAME_SCREENS),
    ]:
        old.unlink(missing_ok=True)  # the shots of an earlier run, never anything else
    names = list(games) or sorted(registered())
    for name in names:
        get(name)  # an unknown game: the error lists the valid names
    with tempfile.TemporaryDirectory(prefix="motortrain-screens-") as tmp:
        root = Path(tmp)
        db = root / "sessions.db"
        settings = root / "settings.toml"
        settings.write_text(
            "[app]\n"
            f"high_contrast = {'true' if high_contrast else 'false'}\n"
            f"ui_scale = {factor!r}\n",
            encoding="utf-8",
        )
        _earlier_sessions(db, names, history, seconds, seed)
        return _shoot_all(size, out, db, settings, names, seconds, seed, save)


def _earlier_sessions(db: Path, names: Sequence[str], n: int, seconds: float, seed: int) -> None:
    """``n`` headless sessions per game before the shots, so history and charts have data."""
    from game.runtime.build import run_headless
    from game.store import SessionStore

    store = SessionStore(db)
    try:
        store.add_subject(SUBJECT)
    finally:
        store.close()
    for k in range(n):
        for name in names:
            run_headless(_session_options(name, db, seconds * (1 + k), seed + 100 + k))


def _shoot_all(
    size: tuple[int, int],
    out: Path,
    db: Path,
    settings: Path,
    names: Sequence[str],
    seconds: float,
    seed: int,
    save: bool = True,
) -> list[Problem]:
    from game.runtime.loop import ManualClock
    from game.ui.app import App
    from levels.view import text_probe

    with text_probe() as probe:
        app = App(
            size=size,
            clock=ManualClock(),
            db=db,
            settings_path=settings,
            console="window",
            max_frames_behind=30,
        )
        shooter = Shooter(app, out, probe, save=save)
        current = ["start"]
        try:
            with shooter.warnings_as_problems(lambda: current[0]):
                _shoot_plan(app, shooter, current, db)
                for i, name in enumerate(names):
                    _shoot_game(app, shooter, name, db, seconds, seed + i, current)
        finally:
            app.close()
    return shooter.problems


def _shoot_plan(app: Any, shooter: Shooter, current: list[str], db: Path) -> None:
    """The plan screen with the first shipped plan assigned (its week view), and the
    plan editor on it."""
    from game.programs.plans import load_plan, shipped_plans
    from game.store import SessionStore
    from game.ui.choice import MenuChoice

    shipped = shipped_plans()
    if shipped:
        plan = load_plan(next(iter(shipped.values())))
        store = SessionStore(db)
        try:
            store.assign_plan(SUBJECT, plan.name, plan.to_dict())
        finally:
            store.close()
    current[0] = "plan"
    app.nav.main_menu(MenuChoice(subject=SUBJECT))
    frames(app, 2)
    app.nav.plan(SUBJECT, choice=MenuChoice(subject=SUBJECT))
    frames(app, 2)
    shooter.shoot("plan")
    current[0] = "plan-editor"
    app.nav.plan_editor(SUBJECT, choice=MenuChoice(subject=SUBJECT))
    frames(app, 2)
    shooter.shoot("plan-editor")


def _shoot_game(
    app: Any, shooter: Shooter, game: str, db: Path, seconds: float, seed: int, current: list[str]
) -> None:
    from game.ui.choice import MenuChoice
    from game.ui.instructions import InstructionsScene
    from levels.base import get

    spec = get(game)

    def shot(screen: str) -> None:
        current[0] = f"{game}-{screen}"
        shooter.shoot(current[0])

    choice = MenuChoice(subject=SUBJECT, game=game, player="virtual")
    current[0] = f"{game}-menu"
    app.stack.clear()
    app.nav.main_menu(choice)
    frames(app, 2)
    shot("menu")
    current[0] = f"{game}-settings"
    app.nav.settings(spec)
    frames(app, 2)
    shot("settings")
    app.stack.pop()
    current[0] = f"{game}-presets"
    app.nav.settings(spec, subject=SUBJECT)
    frames(app, 2)
    shot("presets")
    app.stack.pop()
    frames(app, 1)

    current[0] = f"{game}-instructions"
    options = _session_options(game, db, seconds, seed)
    app.start_session(options, choice=choice)
    play = app.stack.top
    kit = getattr(play.view, "kit", None)
    play.intro = InstructionsScene.for_view(
        play.title,
        play.view,
        spec.input_help,
        palette=play.palette,
        sounds=getattr(kit, "sounds", None),
        text_scale=app.ui_scale_setting,
    )
    frames(app, 2)
    shot("instructions")
    play.intro.start_countdown()
    frames(app, 30)
    shot("countdown")
    play.intro = None
    play_for(app, seconds / 2)
    frames(app, 2)
    shot("play")
    current[0] = f"{game}-pause"
    pause = play.open_pause()
    frames(app, 2)
    shot("pause")
    pause.resume_game()
    frames(app, 1)
    current[0] = f"{game}-overlay"
    overlay = play.overlays()[1]
    app.stack.push(overlay)
    frames(app, 15)
    shot("overlay")
    app.stack.pop()
    frames(app, 1)
    current[0] = f"{game}-console"
    if app.console is not None:
        app.console.show()
        frames(app, 12)
        shooter.shoot_console(current[0])
    current[0] = f"{game}-results"
    play_for(app, seconds, until=lambda: app.stack.top is not play)
    if app.stack.top is play:
        play.end("complete")
    frames(app, 2)
    shot("results")
    results = app.stack.top
    sid = results.summary.get("session_id")

    current[0] = f"{game}-history"
    app.nav.history(SUBJECT, game)
    frames(app, 2)
    shot("history")
    history = app.stack.top
    current[0] = f"{game}-replay"
    if sid is not None:
        history.selected = int(sid)
        if history.replay():
            replay = app.stack.top
            frames(app, 2)
            play_for(app, seconds / 2)
            shot("replay")
            current[0] = f"{game}-replay-results"
            play_for(app, 2 * seconds, until=lambda: app.stack.top is not replay)
            if app.stack.top is replay:
                replay.end("complete")
            frames(app, 2)
            shot("replay-results")
        else:
            shooter.problems.append(
                Problem(
                    current[0], shooter.size_text, "history", f"replay failed: {history.message}"
                )
            )
    app.stack.clear()


def cmd_screenshots(args: argparse.Namespace) -> int:
    """``screenshots --size WxH [--high-contrast] [--text-size NAME] --out DIR``."""
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
    size = frame_size(args.size)
    if size[0] < 640 or size[1] < 360:
        raise UsageError(
            f"--size must be at least 640x360 (the app's smallest window), got {args.size!r}"
        )
    out = Path(args.out)
    try:
        problems = run(
            size,
            out,
            high_contrast=args.high_contrast,
            text_size=args.text_size,
            games=args.game or (),
            seconds=args.seconds,
            history=args.history,
            seed=args.seed,
            save=not args.check_only,
        )
    except KeyError as exc:
        raise UsageError(str(exc.args[0]) if exc.args else str(exc)) from None
    (out / "problems.json").write_text(
        json.dumps([asdict(p) for p in problems], indent=1, ensure_ascii=False) + "\n",
        encoding="utf-8",
    )
    shots = len(list(out.glob("*.png")))
    where = f"{shots} screens in {out}" if not args.check_only else "screens checked"
    print(f"{where}; {len(problems)} problem(s) in {out / 'problems.json'}")
    for p in problems[:20]:
        print(f"  {p.screen}: {p.widget} {p.problem}", file=sys.stderr)
    if len(problems) > 20:
        print(f"  ... and {len(problems) - 20} more", file=sys.stderr)
    return EXIT_OK if not problems else EXIT_FAILED
