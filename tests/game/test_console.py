"""The therapist console: a second window under SDL's dummy driver, its fallback to the
overlay, its trends, and its events kept away from the game."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pygame
import pytest
from test_app_gui_support import (
    PROBE,
    RecordingHub,
    frame,
    frames,
    make_app,
    probe_spec,
)

from adaptation.state import AdaptState, ChannelSpec, ChannelSpecs
from game.runtime.options import SessionOptions
from game.runtime.settings import parse_console_mode
from game.ui.charts import nice_limits, polyline
from game.ui.screens.console import ConsoleScene, TrendRecorder, open_console
from game.ui.screens.play import PlayScene
from game.ui.screens.therapist import TherapistOverlay


# -- pure parts ------------------------------------------------------------------------
def test_parse_console_mode() -> None:
    assert parse_console_mode(None) is None and parse_console_mode("auto") is None
    assert parse_console_mode(" Window ") == "window"
    assert parse_console_mode("off") == "off"
    with pytest.raises(ValueError, match="window, overlay, off"):
        parse_console_mode("second-screen")


def test_polyline_maps_time_and_value_to_pixels() -> None:
    # rect x=10, y=20, 101 x 51 px; t in [0, 100] s, v in [0, 10]: 1 px per s, 5 px per unit
    pts = polyline([0.0, 50.0, 100.0], [0.0, 5.0, 10.0], (10, 20, 101, 51), (0, 100), (0, 10))
    assert pts == [(10, 70), (60, 45), (110, 20)]


def test_polyline_keeps_one_point_per_column_and_drops_nan_and_old() -> None:
    t = [-5.0, 0.0, 0.1, 0.2, 50.0]
    v = [1.0, 1.0, 2.0, math.nan, 3.0]
    pts = polyline(t, v, (0, 0, 101, 11), (0, 100), (0, 10))
    # -5 s is before the window; 0 and 0.1 s share column 0 (the last one wins); NaN is out
    assert pts == [(0, 8), (50, 7)]


def test_nice_limits_pads_and_handles_flat_lines() -> None:
    assert nice_limits(0.0, 10.0) == pytest.approx((-0.8, 10.8))
    assert nice_limits(2.0, 2.0) == (1.5, 2.5)
    assert nice_limits(math.nan, 1.0) == (0.0, 1.0)


class FakeLevel:
    def __init__(self) -> None:
        self.calls = 0

    def metrics(self) -> dict:
        self.calls += 1
        return {
            "protocol": "training",
            "rms_error": {"mcp": 0.1 * self.calls, "pip": 0.2},
            "runs": self.calls,
            "flag": True,
            "hidden": 3.0,
        }


def fake_session(key_metrics=("rms_error", "runs", "protocol", "flag")) -> SimpleNamespace:
    unused = ChannelSpec((), (), (), ())
    specs = ChannelSpecs(
        difficulty=unused,
        transparency=unused,
        assistance=ChannelSpec(("mcp", "pip"), (-1.0, -1.0), (1.0, 1.0), (0.0, 0.0), "N·m"),
    )
    engine = SimpleNamespace(specs=specs, state=AdaptState(assistance=(0.0, 0.0)))
    return SimpleNamespace(
        t=0.0,
        score=0.0,
        engine=engine,
        level=FakeLevel(),
        spec=SimpleNamespace(key_metrics=key_metrics),
    )


def test_trends_sample_channels_score_and_key_metrics_at_their_periods() -> None:
    session = fake_session()
    trends = TrendRecorder(session, window_s=2.0, period_s=0.25, metrics_period_s=1.0)
    for i in range(1, 41):  # 4 s of session time in 0.1 s ticks
        session.t = i * 0.1
        session.engine.state = AdaptState(assistance=(-0.5, 0.25))
        session.score = float(i)
        trends.sample()
    groups = dict(trends.plot_groups())
    assert list(groups) == ["Assistance", "Score", "rms error", "runs"]  # strings, bools out
    mcp = groups["Assistance"][0]
    assert mcp.label == "mcp" and mcp.unit == "N·m"
    assert set(mcp.v) == {-0.5}
    # one sample per 0.25 s of session time (ticks of 0.1 s: at 0.1, 0.4, 0.7, 1.0, ...)
    assert all(b - a == pytest.approx(0.3) for a, b in zip(mcp.t, list(mcp.t)[1:], strict=False))
    assert min(mcp.t) >= 4.0 - 2.0  # older than the window: dropped
    assert [s.label for s in groups["rms error"]] == ["mcp", "pip"]  # a dict: per element
    assert session.level.calls == 4  # metrics once a second, not every tick


def test_trends_without_named_key_metrics_take_the_numeric_ones() -> None:
    session = fake_session(key_metrics=())
    trends = TrendRecorder(session)
    session.t = 0.1
    trends.sample()
    assert [name for name, _ in trends.plot_groups()] == [
        "Assistance",
        "Score",
        "rms error",
        "runs",
        "hidden",
    ]


def test_paused_time_adds_no_samples() -> None:
    session = fake_session()
    trends = TrendRecorder(session)
    session.t = 1.0
    assert trends.sample()
    assert not trends.sample()  # session time stood still (paused): nothing new


# -- the window --------------------------------------------------------------------------
def test_open_console_falls_back_to_the_overlay_when_no_second_window(tmp_path) -> None:
    app = make_app(tmp_path)

    def no_window(*args, **kwargs):
        raise pygame.error("this driver has a single window")

    try:
        mode, console, notice = open_console(app, None, make_window=no_window)
        assert (mode, console, notice) == ("overlay", None, None)  # auto: quietly
        mode, console, notice = open_console(app, "window", make_window=no_window)
        assert mode == "overlay" and console is None
        assert "single window" in notice and "overlay" in notice
        assert open_console(app, "off")[:2] == ("off", None)
    finally:
        app.close()


def test_auto_opens_a_second_window_under_the_dummy_driver(tmp_path) -> None:
    app = make_app(tmp_path, console=None)
    try:
        assert app.console_mode == "window"
        assert isinstance(app.console.window, pygame.Window)
        assert app.console.surface.get_size() == app.console.size
    finally:
        app.close()


def test_a_refused_window_makes_the_app_use_the_overlay(tmp_path, monkeypatch) -> None:
    def no_window(*args, **kwargs):
        raise pygame.error("no second window here")

    monkeypatch.setattr(pygame, "Window", no_window)
    app = make_app(tmp_path, console="window")
    try:
        assert app.console_mode == "overlay" and app.console is None
        assert any("no second window here" in n.text for n in app.notices)
        play = start_play(app)
        assert isinstance(play.open_therapist(), TherapistOverlay)
    finally:
        app.close()


def start_play(app) -> PlayScene:
    probe_spec()
    app.store.add_subject("S01")
    options = SessionOptions(
        game=PROBE, subject="S01", db=app.db_path, seed=7, overrides={"session_s": "60"}
    )
    play = app.stack.push(PlayScene(options))
    frame(app)
    return play


@pytest.fixture
def hub():
    return RecordingHub()


@pytest.fixture
def windowed(tmp_path, hub):
    app = make_app(tmp_path, hub, console="window")
    yield app
    app.close()


def test_f2_raises_the_console_and_the_game_keeps_its_whole_window(windowed) -> None:
    app = windowed
    play = start_play(app)
    console = app.console
    assert console.scene.play is play
    app.console.hide()
    frame(app, [pygame.event.Event(pygame.KEYDOWN, key=pygame.K_F2, mod=0, unicode="", scancode=0)])
    assert app.stack.top is play  # no overlay on the subject's screen
    assert not console.closed
    assert play.play_area(app.size).size == app.size


def test_console_draws_at_its_own_lower_rate(windowed) -> None:
    app = windowed
    start_play(app)
    before = app.console.frames_drawn
    frames(app, 300)  # five seconds of 60 Hz frames: 50 redraws at 10 Hz
    assert abs(app.console.frames_drawn - before - 50) <= 1  # the phase of the first one
    assert isinstance(app.console.scene, ConsoleScene)
    groups = dict(app.console.scene.trends.plot_groups())
    assert "Score" in groups and len(groups["Score"][0].t) >= 3


def console_event(console, kind, **data):
    return pygame.event.Event(kind, window=console.window, **data)


def test_console_events_never_reach_the_game(windowed, hub) -> None:
    app = windowed
    start_play(app)
    console = app.console
    hub.seen.clear()
    down = console_event(
        console, pygame.KEYDOWN, key=pygame.K_ESCAPE, mod=0, unicode="", scancode=0
    )
    frame(
        app,
        [
            down,
            console_event(console, pygame.MOUSEMOTION, pos=(5, 5), rel=(0, 0), buttons=(0, 0, 0)),
        ],
    )
    assert all(getattr(ev, "window", None) is not console.window for ev in hub.seen)
    assert isinstance(app.stack.top, PlayScene)  # Esc in the console did not pause the game


def test_closing_the_console_hides_it_closing_the_game_window_quits(windowed) -> None:
    app = windowed
    play = start_play(app)
    frame(app, [console_event(app.console, pygame.WINDOWCLOSE)])
    assert app.console.closed and app.running
    play.open_therapist()
    assert not app.console.closed
    frame(app, [pygame.event.Event(pygame.WINDOWCLOSE, window=None)])
    assert not app.running


def test_pin_and_unpin_from_the_console(windowed) -> None:
    app = windowed
    play = start_play(app)
    frames(app, 7)  # the console's UI is built on its first draw
    scene = app.console.scene
    row = scene.rows["assistance"]
    assert scene.pin("assistance", "-0.3")
    engine = play.session.engine
    assert engine.is_pinned("assistance") and engine.state.assistance == (-0.3,)
    frames(app, 12)
    assert "error augmentation 0.3" in row["value"].text
    assert "pinned by therapist" in row["driver"].text
    assert not scene.pin("assistance", "7")
    assert scene.message_is_error and "old value stays" in scene.message
    scene.unpin("assistance")
    assert not engine.is_pinned("assistance")
    changes = [c for c in play.session.param_changes if c.name == "assistance"]
    assert changes[0].source == "therapist"


def test_the_console_follows_sessions(windowed) -> None:
    app = windowed
    play = start_play(app)
    assert app.console.scene.play is play
    play.end("aborted")
    frames(app, 7)
    assert app.console.scene.play is None
    assert "No session is running" in app.console.scene.el["idle"].text


def test_console_off_has_no_therapist_ui(tmp_path) -> None:
    app = make_app(tmp_path, console="off")
    try:
        play = start_play(app)
        assert play.open_therapist() is None and app.stack.top is play
        assert any("console is off" in n.text for n in app.notices)
        pause = play.open_pause()
        frame(app)
        assert not pause.el["therapist"].is_enabled
    finally:
        app.close()


def test_cli_passes_console_to_the_app(monkeypatch, tmp_path) -> None:
    import game.ui.app
    from game import cli

    seen = {}
    monkeypatch.setattr(
        game.ui.app, "run_menu", lambda args: seen.setdefault("menu", args.console) and 0
    )
    assert cli.main(["--console", "off", "--db", str(tmp_path / "s.db")]) == 0
    assert seen["menu"] == "off"
    assert cli.main(["--console", "nonsense"]) != 0


def test_a_plotted_metric_keeps_being_sampled_when_another_appears() -> None:
    """A metric that appears later (mirror-square's dissimilarity_final after the first
    windows) never pushes an earlier one out of the plots: no plot freezes."""

    class Growing(FakeLevel):
        def metrics(self) -> dict:
            self.calls += 1
            out = {"a": 1.0 * self.calls, "c": 3.0}
            if self.calls > 1:
                out = {"a": 1.0 * self.calls, "b": 2.0, "c": 3.0}
            return out

    session = fake_session(key_metrics=("a", "b", "c"))
    session.level = Growing()
    trends = TrendRecorder(session, metrics_period_s=1.0, max_metrics=2)
    for i in range(1, 6):
        session.t = float(i)
        trends.sample()
    groups = dict(trends.plot_groups())
    assert len(groups["c"][0].v) == 5  # chosen first, sampled every time since
    assert "b" not in groups  # came later, past the cap


def test_trends_know_the_bounds_of_what_they_plot() -> None:
    session = fake_session()
    trends = TrendRecorder(session)
    session.t = 0.5
    trends.sample()
    (mcp, _pip) = dict(trends.plot_groups())["Assistance"]
    assert (mcp.lower, mcp.upper) == (-1.0, 1.0)  # the channel's own range
