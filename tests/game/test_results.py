"""Results screen: reached when a session ends or is ended; metrics and score history."""

from __future__ import annotations

import pygame
import pytest
from test_app_gui_support import PROBE, click, frame, frames, make_app, probe_spec

from game.programs.progress import Point
from game.runtime.options import SessionOptions
from game.store import SessionStore
from game.ui.charts import draw_series_chart
from game.ui.format import format_duration, key_metrics
from game.ui.screens.main_menu import MainMenu
from game.ui.screens.play import PlayScene
from game.ui.screens.results import ResultsScene, format_metric

# a label too small for its text is a layout bug: the text is cut off on screen
pytestmark = pytest.mark.filterwarnings("error:Label Rect is too small")


def start_play(app, seconds: str = "0.5", subject: str | None = "S01") -> PlayScene:
    probe_spec()
    if subject is not None and subject not in app.store.list_subjects():
        app.store.add_subject(subject)
    options = SessionOptions(
        game=PROBE,
        subject=subject,
        db=app.db_path,
        seed=3,
        overrides={"session_s": seconds, "trial_s": "0.25"},
    )
    play = app.stack.push(PlayScene(options))
    frame(app)
    return play


def run_until_results(app, limit: int = 600) -> ResultsScene:
    for _ in range(limit):
        frame(app)
        if isinstance(app.stack.top, ResultsScene):
            frame(app)
            return app.stack.top
    raise AssertionError("the session never ended")


@pytest.fixture
def app(tmp_path):
    a = make_app(tmp_path)
    yield a
    a.close()


def label_texts(results: ResultsScene) -> dict[str, str]:
    return dict(results.rows)


def test_a_finished_session_shows_its_results(app, tmp_path) -> None:
    play = start_play(app)
    results = run_until_results(app)
    s = results.summary
    assert s["status"] == "complete" and s["game"] == PROBE
    assert results.el["title"].text == "Session complete"
    rows = label_texts(results)
    assert rows["Duration"] == "0.5 s" and rows["Subject"] == "S01"
    assert results.rows[0][0] == "Score"  # the probe's score has no other name
    assert float(rows["Score"]) == pytest.approx(s["score"], abs=0.05)
    assert rows["Trials"] == "2"  # the level's key metrics
    assert play not in app.stack
    with SessionStore(tmp_path / "sessions.db") as store:
        assert [r[0] for r in store.scores("S01", PROBE)] == [s["session_id"]]


def test_history_chart_grows_across_sessions(app) -> None:
    start_play(app)
    first = run_until_results(app)
    assert sum(len(p) for p in first.points().values()) == 1
    assert app.last_summary == first.summary
    click(app, first.el["again"])
    assert isinstance(app.stack.top, PlayScene)
    second = run_until_results(app)
    (pts,) = second.points().values()
    assert [p.session_id for p in pts] == [
        first.summary["session_id"],
        second.summary["session_id"],
    ]
    assert all(p.in_trend for p in pts)
    assert second.summary["seed"] != first.summary["seed"]  # play again: a new seed
    assert second.chart is not None and second.chart.get_size() == second.chart_rect.size
    assert app.last_summary == second.summary  # what a windowed play --json prints


def test_end_session_from_the_pause_overlay(app, tmp_path) -> None:
    play = start_play(app, seconds="60")
    frames(app, 10)
    pause = play.open_pause()
    frame(app)
    click(app, pause.el["end"])
    results = app.stack.top
    assert isinstance(results, ResultsScene)
    assert results.summary["status"] == "aborted"
    assert results.el["title"].text == "Session ended early"
    (pts,) = results.points().values()
    assert pts[-1].kind == "aborted" and not pts[-1].in_trend  # drawn hollow, not joined
    with SessionStore(tmp_path / "sessions.db") as store:
        (row,) = store.list_sessions("S01")
        assert row["status"] == "aborted"
        assert store.scores("S01") == []


def test_main_menu_button_returns_with_the_same_choice(app) -> None:
    start_play(app)
    results = run_until_results(app)
    click(app, results.el["menu"])
    assert isinstance(app.stack.top, MainMenu)
    assert len(app.stack) == 1


def test_escape_on_results_goes_to_the_menu(app) -> None:
    start_play(app)
    run_until_results(app)
    frame(
        app,
        [pygame.event.Event(pygame.KEYDOWN, key=pygame.K_ESCAPE, mod=0, unicode="", scancode=0)],
    )
    assert isinstance(app.stack.top, MainMenu)


def test_closing_the_window_mid_session_marks_it_aborted(tmp_path) -> None:
    app = make_app(tmp_path)
    start_play(app, seconds="60")
    frames(app, 5)
    app.close()
    with SessionStore(tmp_path / "sessions.db") as store:
        (row,) = store.list_sessions()
        assert row["status"] == "aborted"


def test_metric_formatting() -> None:
    assert format_duration(0.5) == "0.5 s" and format_duration(75) == "1:15"
    assert format_metric(None) == "–"
    assert format_metric(True) == "yes"
    assert format_metric(3) == "3"
    assert format_metric(0.123456) == "0.1235"  # 4 significant digits without a table entry
    assert format_metric(0.003078) == "0.003078" and format_metric(12345.6) == "12346"
    assert format_metric(float("nan")) == "–"
    # a list of numbers (one per repetition) shows its mean and how many it averages
    assert format_metric([1, 2.5]) == "1.75 (mean of 2)"
    assert format_metric([4.0]) == "4" and format_metric([]) == "–"
    assert format_metric({"a": 1}) is None
    rows = key_metrics({"mean_error_nm": 0.5, "trace": [{"t": 0}], "trials": 4})
    assert rows == [("Mean error (N·m)", "0.5"), ("Trials", "4")]
    assert len(key_metrics({f"m{i}": i for i in range(30)})) == 30  # nothing is capped
    # a dict metric shows one row per element, in the declared order
    rows = key_metrics({"gain": {"mcp": 0.5, "pip": -0.25}, "laps": 3}, ("laps", "gain"))
    assert rows == [("Laps", "3"), ("Gain · MCP", "0.5"), ("Gain · PIP", "-0.25")]


@pytest.mark.parametrize("n", [0, 1, 2, 40])
def test_chart_draws_any_number_of_points(app, n: int) -> None:
    surf = pygame.Surface((600, 400))
    surf.fill((0, 0, 0))
    import datetime as dt

    t0 = dt.datetime(2026, 12, 1, 9, 0).astimezone()
    pts = [
        Point(i, t0 + dt.timedelta(hours=7 * i), float(i % 7), "complete" if i % 5 else "aborted")
        for i in range(n)
    ]
    draw_series_chart(
        surf, surf.get_rect(), {"training": pts}, app.font(20), current_id=n - 1, title="t"
    )
    # the frame is drawn, and for n > 0 the highlighted current point too
    assert surf.get_at((0, 200))[:3] != (0, 0, 0) or surf.get_at((1, 200))[:3] != (0, 0, 0)
    highlight = (250, 250, 250)
    found = any(
        surf.get_at((x, y))[:3] == highlight for x in range(0, 600, 2) for y in range(0, 400, 2)
    )
    assert found == (n > 0)


def test_no_subject_means_no_history(app) -> None:
    start_play(app, subject=None)
    results = run_until_results(app)
    assert results.sessions == []
    assert results.summary["subject"] is None


def test_session_ending_under_the_therapist_overlay_reaches_results(app) -> None:
    play = start_play(app)
    play.open_therapist()
    results = run_until_results(app)
    assert results.summary["status"] == "complete"
    assert len(app.stack) == 1  # the overlay went with the game


# -- history screen -----------------------------------------------------------------
def test_history_lists_sessions_charts_and_exports(app, tmp_path) -> None:
    from game.ui.screens.history import HistoryScene

    start_play(app)
    first = run_until_results(app)
    click(app, first.el["again"])
    second = run_until_results(app)
    click(app, second.el["menu"])
    menu = app.stack.top
    assert menu.choice.subject == "S01"
    click(app, menu.el["history"])
    history = app.stack.top
    assert isinstance(history, HistoryScene)
    lst = history.el["list"]
    lines = [item["text"] for item in lst.item_list]
    assert len(lines) == 2 and lines[0].startswith(f"#{second.summary['session_id']} ")
    assert "complete" in lines[0]  # the list is of one game: it is not named on every line
    click(app, history.el["export"])  # nothing selected yet
    assert history.message_is_error and "Select a session" in history.message
    click(app, lst.item_list[1]["button_element"])
    frame(app)  # the list turns the button press into its own selection event
    assert history.selected == first.summary["session_id"]
    click(app, history.el["export"])
    assert not history.message_is_error, history.message
    out = tmp_path / "exports" / f"session-{first.summary['session_id']}"
    assert (out / "samples.csv").exists() and (out / "session.json").exists()
    assert history.chart is not None
    frame(
        app,
        [pygame.event.Event(pygame.KEYDOWN, key=pygame.K_ESCAPE, mod=0, unicode="", scancode=0)],
    )
    assert app.stack.top is menu


def test_history_game_filter(app) -> None:
    from game.ui.format import session_line
    from game.ui.screens.history import HistoryScene

    start_play(app)
    run_until_results(app)
    history = app.stack.push(HistoryScene("S01"))
    frame(app)
    assert history.game == PROBE
    from test_app_gui_support import choose

    choose(app, history.el["game"], HistoryScene.ALL)
    assert history.game is None and len(history.shown()) == 1
    row = {
        "id": 4,
        "started_at": "2026-12-12T04:40:00Z",
        "game": "g",
        "status": "aborted",
        "score": None,
        "duration_s": 75.0,
    }
    import datetime as dt

    local = dt.datetime(2026, 12, 12, 4, 40, tzinfo=dt.UTC).astimezone().strftime("%Y-%m-%d %H:%M")
    assert session_line(row) == f"#4  {local}  g  aborted  score –  1:15"


@pytest.mark.parametrize(
    ("lo", "hi", "expected"),
    [
        (118, 188, (0, 200)),
        (0, 0, (0, 1)),
        (3.8, 3.8, (0, 4)),
        (-5, 12, (-5, 15)),
        (0, 0.37, (0, 0.4)),
        (0, 1000, (0, 1000)),
    ],
)
def test_nice_axis_range(lo, hi, expected) -> None:
    from game.ui.charts import nice_range

    got = nice_range(lo, hi)
    assert got == pytest.approx(expected)
    assert got[0] <= min(lo, 0) and got[1] >= hi


def test_mirror_square_conditions_are_compared_side_by_side(app) -> None:
    """After sessions in two conditions the results screen shows them next to each other."""
    app.store.add_subject("S05")
    summaries = []
    for condition in ("unassisted", "fixed-step"):
        options = SessionOptions(
            game="mirror-square",
            subject="S05",
            db=app.db_path,
            seed=4,
            player="virtual",
            seconds=2.5,
            overrides={"condition": condition},
        )
        app.stack.reset(PlayScene(options))
        summaries.append(run_until_results(app).summary)
    results = app.stack.top
    assert isinstance(results, ResultsScene)
    header, *rows = results.comparison
    assert header[1] == ["unassisted", "fixed-step"]
    assert rows and all(len(cells) == 2 for _label, cells in rows)
    assert results.comparison_surface is not None
    before = pygame.Surface(app.size)
    results.draw(before, 1.0)  # the cached table is blitted without error


def test_no_comparison_for_a_single_condition(app) -> None:
    start_play(app)
    results = run_until_results(app)
    assert results.comparison == [] and results.comparison_surface is None


def test_play_again_and_the_menu_go_through_app_start_session(app, monkeypatch) -> None:
    """One way into a game: the results screen and the menu both call App.start_session."""
    from game.ui.screens.main_menu import MainMenu

    calls = []
    real = app.start_session

    def counting(options, **kw):
        calls.append(options)
        return real(options, **kw)

    monkeypatch.setattr(app, "start_session", counting)
    start_play(app)
    first = run_until_results(app)
    click(app, first.el["again"])
    assert len(calls) == 1 and calls[0].seed is None  # play again: a new seed
    assert isinstance(app.stack.top, PlayScene) and app.stack.top.session is not None
    app.stack.replace(MainMenu(games=lambda: {PROBE: probe_spec()}))
    frame(app)
    menu = app.stack.top
    assert menu.start() and len(calls) == 2 and calls[1].game == PROBE
    assert isinstance(app.stack.top, PlayScene)


def test_a_game_whose_view_fails_is_not_started(app, monkeypatch) -> None:
    from game.runtime.build import SessionStartError

    spec = probe_spec()

    def broken(config):
        raise RuntimeError("no view today")

    monkeypatch.setattr(type(spec), "make_view", property(lambda self: broken), raising=False)
    options = SessionOptions(game=PROBE, seed=1, record=False)
    before = app.stack.top
    with pytest.raises(SessionStartError, match="no view today"):
        app.start_session(options)
    assert app.stack.top is before


def test_a_failed_sweep_warns_on_the_results_screen(app) -> None:
    summary = {
        "game": "mirror-square",
        "status": "complete",
        "score": 0.0,
        "duration_s": 10.0,
        "subject": None,
        "session_id": None,
        "metrics": {
            "condition": "sweep",
            "laps": 0,
            "sweep": {"windows": 2, "error": "training failed: no usable sweep windows"},
        },
    }
    results = app.stack.push(ResultsScene(summary))
    frame(app)
    assert results.el["title"].text == "Sweep failed"
    assert "no usable sweep windows" in results.el["message"].text
    assert results.el["message"].error
    ok = dict(summary, metrics={"condition": "sweep", "sweep": {"windows": 40}})
    app.stack.replace(ResultsScene(ok))
    frame(app)
    assert app.stack.top.el["title"].text == "Session complete"


def test_results_list_every_key_metric_of_the_game(app) -> None:
    metrics = {
        "protocol": "training",
        "runs": 3,
        "rms_error": {"mcp": 0.01, "pip": 0.02},
        "gain": {"mcp": 0.5, "pip": -0.1},
        "visibility": {"mcp": 1.0, "pip": 0.4},
        "amplitude": 0.7,
    }
    summary = {"game": "tunnels", "status": "complete", "score": 16.8, "duration_s": 90.0,
               "subject": None, "session_id": None, "metrics": metrics}  # fmt: skip
    results = app.stack.push(ResultsScene(summary))
    frame(app)
    rows = dict(results.rows)
    assert rows["Best run (s + coins)"] == "16.8"  # the score says which score it is
    # the game's table names every metric, its elements and its unit
    assert rows["RMS tracking error · middle joint (PIP) (N·m)"] == "0.02"
    assert rows["Assistance gain · middle joint (PIP)"] == "-0.1"
    assert rows["Cursor visibility · middle joint (PIP)"] == "0.4"
    assert rows["Task amplitude r0"] == "0.7"


def test_a_note_is_kept_with_the_session_by_default(app, tmp_path) -> None:
    from game.store.therapy import NOTE_REMINDER

    start_play(app)
    results = run_until_results(app)
    from test_app_gui_support import type_into

    # the field itself reminds the therapist not to type identifying details
    assert NOTE_REMINDER.lower() in results.el["note"].placeholder_text
    type_into(app, results.el["note"], "tired today, stopped twice")
    click(app, results.el["save_note"])  # notes are kept by default, in the lab's database
    assert results.el["message"].text.startswith("Note saved in this lab's database")
    with SessionStore(tmp_path / "sessions.db") as store:
        assert store.note(results.summary["session_id"]) == "tired today, stopped twice"
    app.store.keep_notes = False  # the setting app.store_notes = false: refused, nothing kept
    type_into(app, results.el["note"], " again")
    click(app, results.el["save_note"])
    assert results.el["message"].text.startswith("Note not saved: notes are not stored")
    with SessionStore(tmp_path / "sessions.db") as store:
        assert store.note(results.summary["session_id"]) == "tired today, stopped twice"


# -- what the results screen says around the numbers ----------------------------------
def test_a_session_without_a_completed_repetition_says_no_data_not_zero(app) -> None:
    metrics = {"repetitions": 0, "performance": [], "mean_performance": None}
    summary = {"game": "ring-wire", "status": "complete", "score": 0.0, "duration_s": 40.0,
               "subject": None, "session_id": None, "metrics": metrics}  # fmt: skip
    results = app.stack.push(ResultsScene(summary))
    frame(app)
    assert results.el["title"].text == "Session over: no data"
    assert results.rows[0] == ("Mean performance (%)", "–")  # the headline is missing, not 0
    assert "No repetitions completed" in results.el["message"].text


def test_a_replay_is_titled_with_its_source_session(app) -> None:
    start_play(app)
    first = run_until_results(app)
    sid = first.summary["session_id"]
    options = SessionOptions(game=PROBE, device="replay", device_options={"session": str(sid)},
                             db=app.db_path, record=False)  # fmt: skip
    play = app.stack.replace(PlayScene(options))
    frame(app)
    assert play.title.startswith(f"Replay of #{sid} · ")  # marked as a replay during play
    results = run_until_results(app)
    day = first.sessions[-1]["started_at"][:10] if first.sessions else ""
    assert results.el["title"].text.startswith(f"Replay of #{sid} (S01, ")
    assert day and day[:4] in results.el["title"].text
    assert results.el["again"].text == "Replay again"


def test_the_note_field_reminds_not_to_identify_anyone(app) -> None:
    start_play(app)
    results = run_until_results(app)
    reminder = results.el["note_reminder"].text
    assert "identif" in reminder and reminder in (
        "Notes stay in this lab's database. Do not write names, dates of birth or anything "
        "else that identifies the subject.",
        "No names or identifying details in notes.",
    )


def test_a_sweep_on_too_few_samples_warns_with_its_own_block(app) -> None:
    sweep = {"windows": 8, "samples": 8, "k_star": [0.004], "model_path": "/x/y/S01.npz"}
    summary = {"game": "mirror-square", "status": "complete", "score": 10.0, "duration_s": 60.0,
               "subject": None, "session_id": None,
               "metrics": {"condition": "sweep", "sweep": sweep}}  # fmt: skip
    results = app.stack.push(ResultsScene(summary))
    frame(app)
    assert results.el["title"].text == "Sweep: warning"
    assert "only 8 samples" in results.el["message"].text and results.el["message"].error
    rows = dict(results.rows)
    assert rows["Samples trained on"] == "8" and rows["Model saved as"] == "S01.npz"
