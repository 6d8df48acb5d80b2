"""The app shell under the dummy video driver, driven by a manual clock."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pygame
import pytest
from test_app_gui_support import FRAME, RecordingHub, frame, key, make_app

from game.runtime.loop import RateError
from game.ui.scenes import Scene

ROOT = Path(__file__).resolve().parents[2]


class Counter(Scene):
    """Counts fixed steps and draws; records events and resizes."""

    def __init__(self, hz: int | None = 240, *, overlay: bool = False, passes: bool = False):
        super().__init__()
        self.control_hz = hz
        self.overlay = overlay
        self.passes_update = passes
        self.steps = 0
        self.draws: list[float] = []
        self.events: list[int] = []
        self.sizes: list[tuple[int, int]] = []
        self.frame_dts: list[float] = []

    def fixed_update(self, dt: float) -> None:
        self.steps += 1

    def handle(self, events) -> None:
        self.events.extend(ev.type for ev in events)

    def update(self, frame_dt: float) -> None:
        self.frame_dts.append(frame_dt)

    def draw(self, surface, alpha: float) -> None:
        self.draws.append(alpha)

    def resize(self, size) -> None:
        self.sizes.append(size)


@pytest.fixture
def app(tmp_path):
    a = make_app(tmp_path)
    yield a
    a.close()


def test_window_is_resizable_1280x720(app) -> None:
    assert app.size == (1280, 720)
    assert app.surface.get_flags() & pygame.RESIZABLE


def test_fixed_steps_follow_the_top_scenes_rate(app) -> None:
    scene = app.stack.push(Counter(240))
    info = frame(app, elapsed=FRAME)
    assert info.steps == 4 and scene.steps == 4
    assert app.loop is not None and app.loop.control_hz == 240
    info = frame(app, elapsed=FRAME / 2)  # half a frame: 2 steps, alpha 0
    assert info.steps == 2 and info.alpha == pytest.approx(0.0, abs=1e-6)
    info = frame(app, elapsed=FRAME / 8)  # half a step
    assert info.steps == 0 and info.alpha == pytest.approx(0.5, abs=1e-6)
    assert scene.draws[-1] == pytest.approx(0.5, abs=1e-6)


def test_steps_per_frame_are_capped(app) -> None:
    scene = app.stack.push(Counter(600))
    frame(app)
    scene.steps = 0
    info = frame(app, elapsed=10.0)  # a 10 s stall
    assert info.steps == app.loop.max_steps == 10 * app.max_frames_behind
    assert scene.steps == info.steps and app.loop.dropped_steps > 0


def test_a_slow_scene_change_is_not_caught_up(app) -> None:
    class SlowStart(Counter):
        def handle(self, events) -> None:
            self.stack.push(game)  # e.g. building a session that took 0.5 s

    game = Counter(240)
    app.stack.push(SlowStart(None))
    frame(app)
    assert game.steps == 4  # at most one frame's worth in the frame of the change
    frame(app, elapsed=0.5)  # this frame's elapsed time includes the slow change
    assert game.steps == 8
    frame(app, elapsed=0.5)  # a later stall is a real stall: capped catch-up
    assert game.steps == 8 + app.loop.max_steps


def test_rates_are_validated(app) -> None:
    app.stack.push(Counter(250))  # not a multiple of 60 Hz
    with pytest.raises(RateError, match="integer multiple"):
        frame(app)


def test_pause_overlay_freezes_and_live_overlay_does_not(app) -> None:
    game = app.stack.push(Counter(240))
    frame(app)
    app.stack.push(Counter(None, overlay=True))
    frame(app)
    frame(app)
    assert game.steps == 4 and len(game.draws) == 3  # frozen, still drawn
    app.stack.pop()
    app.stack.push(Counter(None, overlay=True, passes=True))
    frame(app)
    assert game.steps == 8


def test_only_the_top_scene_gets_events_and_updates(app) -> None:
    below = app.stack.push(Counter(None))
    top = app.stack.push(Counter(None))
    frame(app, [key(pygame.K_a)], elapsed=0.02)
    assert top.events == [pygame.KEYDOWN] and below.events == []
    assert top.frame_dts == [pytest.approx(0.02)] and below.frame_dts == []
    assert below.draws == []  # an opaque scene hides the one below


def test_input_hub_sees_every_event_including_app_keys(tmp_path) -> None:
    hub = RecordingHub()
    app = make_app(tmp_path, hub)
    try:
        scene = app.stack.push(Counter(None))
        evs = [
            key(pygame.K_LEFT),
            key(pygame.K_F11),
            pygame.event.Event(pygame.JOYDEVICEADDED, device_index=0),
        ]
        frame(app, evs)
        assert hub.seen[: len(evs)] == evs
        assert pygame.KEYDOWN in scene.events and pygame.JOYDEVICEADDED in scene.events
        assert scene.events.count(pygame.KEYDOWN) == 1  # F11 is the app's
        hub.pending.append(("gamepad_lost", {"name": "pad 0"}))
        frame(app)
        assert any("Gamepad disconnected" in n.text for n in app.notices)
    finally:
        app.close()


def test_f11_toggles_fullscreen_and_back(app) -> None:
    scene = app.stack.push(Counter(None))
    frame(app, [key(pygame.K_F11)])
    assert app.fullscreen is True or app.notices  # a driver may refuse; then it says so
    if app.fullscreen:
        frame(app, [key(pygame.K_F11)])
        assert app.fullscreen is False
    assert app.size == (1280, 720)
    assert scene.sizes  # scenes were told


def test_window_resize_reaches_scenes(app) -> None:
    a = app.stack.push(Counter(None))
    frame(app, [pygame.event.Event(pygame.VIDEORESIZE, w=1000, h=600, size=(1000, 600))])
    assert app.size == (1000, 600) and a.sizes[-1] == (1000, 600)
    frame(app, [pygame.event.Event(pygame.VIDEORESIZE, w=100, h=100, size=(100, 100))])
    assert app.size == (640, 360)  # the minimum


def test_quit_event_and_empty_stack_stop_the_app(app) -> None:
    app.stack.push(Counter(None))
    frame(app)
    assert app.running
    frame(app, [pygame.event.Event(pygame.QUIT)])
    assert not app.running
    app.running = True
    app.stack.clear()
    frame(app)
    assert not app.running


def test_elapsed_comes_from_the_clock_when_not_given(app) -> None:
    scene = app.stack.push(Counter(240))
    app.step_frame([])  # first frame: no elapsed time yet
    app.clock.advance(2 * FRAME)
    info = app.step_frame([])
    assert info.steps == 8 and scene.steps == 8


def test_frame_stats_are_collected(app) -> None:
    app.stack.push(Counter(240))
    for _ in range(5):
        frame(app)
    assert app.stats.frames == 5 and app.stats.median >= 0.0


def test_run_loops_until_quit(app) -> None:
    class QuitAfter(Counter):
        def update(self, frame_dt: float) -> None:
            super().update(frame_dt)
            if len(self.frame_dts) >= 3:
                self.app.running = False

    scene = app.stack.push(QuitAfter(None))
    app.run()
    assert len(scene.frame_dts) == 3
    assert not pygame.display.get_init()  # run() closes the display


def test_nothing_opens_a_display_or_font_at_import() -> None:
    code = (
        "import json, pygame\n"
        "import game.ui.app, game.ui.scenes, game.ui.hud, game.cli, game.runtime.session\n"
        "import game.ui.screens.main_menu, game.ui.screens.settings_menu\n"
        "import game.ui.screens.pause, game.ui.screens.therapist, game.ui.navigation\n"
        "import game.ui.screens.results, game.ui.screens.play\n"
        "import levels.tunnels.view, levels.mirror_square.view\n"
        "print(json.dumps([pygame.display.get_init(), pygame.font.get_init(),\n"
        "                  pygame.display.get_surface() is None]))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
        env={"SDL_VIDEODRIVER": "dummy", "PYGAME_HIDE_SUPPORT_PROMPT": "1", "PATH": ""},
    )
    assert json.loads(out.stdout.strip().splitlines()[-1]) == [False, False, True]


def test_run_play_refuses_bad_options_before_opening_a_window(tmp_path) -> None:
    from test_app_gui_support import PROBE, probe_spec

    from game.runtime.options import SessionError, SessionOptions
    from game.ui.app import run_play

    probe_spec()
    options = SessionOptions(game=PROBE, protocol="nonsense", db=tmp_path / "s.db")
    with pytest.raises(SessionError, match="no protocol"):
        run_play(options)
    assert not pygame.display.get_init()


def test_run_menu_opens_the_menu_and_quits_on_window_close(tmp_path, monkeypatch) -> None:
    import argparse

    import game.ui.app as app_module
    from game.ui.screens.main_menu import MainMenu

    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    seen = []
    real_step = app_module.App.step_frame

    def step_frame(self, events=None, elapsed=None, **kw):
        if not seen:
            seen.append(type(self.stack.top))
            pygame.event.post(pygame.event.Event(pygame.QUIT))
        return real_step(self, events, elapsed, **kw)

    monkeypatch.setattr(app_module.App, "step_frame", step_frame)
    args = argparse.Namespace(db=tmp_path / "s.db", fullscreen=False)
    assert app_module.run_menu(args) == 0
    assert seen == [MainMenu]
    assert not pygame.display.get_init()


def test_the_app_runs_the_same_session_as_a_headless_run(tmp_path) -> None:
    """Same seed, virtual player, no input: the windowed loop records what headless does."""
    from test_app_gui_support import PROBE, probe_spec

    from devices.input_hub import InputHub
    from game.runtime.build import build_session
    from game.runtime.options import SessionOptions
    from game.store import SessionStore
    from game.ui.screens.play import PlayScene
    from levels.base import NO_INPUT

    probe_spec()
    db = tmp_path / "s.db"
    common = {
        "game": PROBE,
        "seed": 11,
        "db": db,
        "player": "virtual",
        "overrides": {"session_s": "60"},
    }
    app = make_app(tmp_path, InputHub())
    try:
        play = app.stack.push(PlayScene(SessionOptions(**common)))
        for _ in range(30):
            frame(app)
        app_ticks = play.session.ticks
        play.end("complete")
        app_id = play.summary["session_id"]
    finally:
        app.close()
    headless = build_session(SessionOptions(**common))
    for _ in range(app_ticks):
        headless.tick(NO_INPUT)
    headless_id = headless.finish("complete")["session_id"]
    with SessionStore(db) as store:
        a, b = store.read_samples(app_id), store.read_samples(headless_id)
    assert len(a) == len(b) == app_ticks
    assert all(x.equals(y) for x, y in zip(a, b, strict=True))


class Stamped(Counter):
    """Records the clock time of every fixed step."""

    def __init__(self, clock, paced: bool) -> None:
        super().__init__(240)
        self.clock = clock
        self.paced_steps = paced
        self.times: list[float] = []

    def fixed_update(self, dt: float) -> None:
        super().fixed_update(dt)
        self.times.append(self.clock.now())


@pytest.mark.parametrize("paced", [True, False])
def test_run_spreads_the_steps_of_a_paced_scene_over_the_frame(tmp_path, paced) -> None:
    """Real hardware (paced_steps): one step per 1/240 s, not a burst of 4 per 1/60 s frame."""
    from game.runtime.loop import ManualClock

    clock = ManualClock()
    app = make_app(tmp_path, clock=clock, sleep=clock.advance)
    app.pg.event.clear()
    scene = app.stack.push(Stamped(clock, paced))
    app.run(max_frames=31)
    gaps = [b - a for a, b in zip(scene.times, scene.times[1:], strict=False)]
    assert scene.steps == pytest.approx(30 * 4, abs=4)
    if paced:
        assert all(g == pytest.approx(1 / 240, abs=1e-9) for g in gaps)
    else:  # the burst the paced mode exists to avoid: 4 steps at one instant per frame
        assert sum(g == 0 for g in gaps) >= 3 * 29
    assert clock.now() == pytest.approx(30 / 60, abs=1e-9)  # frames still at 60 Hz


def test_paced_steps_do_not_catch_up_a_slow_scene_start(tmp_path) -> None:
    """A paced game pushed in a frame that took 10 ms starts from then, not 10 ms behind."""
    from game.runtime.loop import ManualClock

    clock = ManualClock()
    app = make_app(tmp_path, clock=clock, sleep=clock.advance)
    app.pg.event.clear()
    app.stack.push(Counter(None))
    app._last = clock.now()
    app.step_frame(elapsed=0.0)
    scene = Stamped(clock, True)
    app.stack.replace(scene)
    clock.advance(0.010)  # the new scene took 10 ms to set up
    app._stack_changed = True
    start = clock.now()
    ran = app.wait_until(start + 1 / 60 - 0.010)  # 6.7 ms: one step is due, not three
    assert ran == 1 and scene.times == [pytest.approx(start + 1 / 240, abs=1e-9)]
    app.close()
