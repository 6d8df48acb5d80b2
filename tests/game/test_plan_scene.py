"""Today's plan in the app: steps run one after another, with rests; history: report, replay."""

from __future__ import annotations

import pytest
from test_app_gui_support import PROBE, click, frame, frames, make_app, probe_spec

from game.programs.plans import DONE, PENDING, plan_from_dict, progress
from game.ui.screens.history import HistoryScene
from game.ui.screens.main_menu import MainMenu
from game.ui.screens.plan import PlanScene
from game.ui.screens.play import PlayScene
from game.ui.screens.results import ResultsScene

pytestmark = pytest.mark.filterwarnings("error:Label Rect is too small")


@pytest.fixture
def app(tmp_path):
    a = make_app(tmp_path)
    yield a
    a.close()


def assign_probe_plan(app, rest_s: float = 0.5) -> None:
    probe_spec()
    plan = plan_from_dict(
        {
            "name": "probe-plan",
            "step": [
                {"day": 1, "game": PROBE, "set": {"session_s": 0.5, "trial_s": 0.25},
                 "rest_s": rest_s},
                {"day": 1, "game": PROBE, "set": {"session_s": 0.5, "trial_s": 0.25}},
                {"day": 2, "game": PROBE, "set": {"session_s": 0.5, "trial_s": 0.25}},
            ],
        }
    )  # fmt: skip
    app.store.assign_plan("S01", plan.name, plan.to_dict())


def press_start(app) -> None:
    import pygame

    frame(app)
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_SPACE, mod=0, unicode=" "))
    frame(app)


def until(app, kind, limit: int = 600):
    for _ in range(limit):
        frame(app)
        if isinstance(app.stack.top, kind):
            frame(app)
            return app.stack.top
    raise AssertionError(f"never reached {kind.__name__}")


def test_the_plan_runs_step_by_step_with_its_rest(app) -> None:
    assign_probe_plan(app)
    menu = app.stack.push(MainMenu(games=lambda: {PROBE: probe_spec()}))
    frame(app)
    menu.add_subject("S01")
    click(app, menu.el["plan"])
    plan = app.stack.top
    assert isinstance(plan, PlanScene)
    text = "\n".join(plan.lines())
    assert "Today: plan day 1 of 2" in text and "1. " in text and "3. " not in text
    click(app, plan.el["start"])
    assert isinstance(app.stack.top, PlayScene)
    press_start(app)  # the subject reads the instructions, then starts (3-2-1 follows)
    results = until(app, ResultsScene)
    assert results.el["again"].text == "Next plan step"
    click(app, results.el["again"])
    resting = app.stack.top
    assert isinstance(resting, PlanScene) and 0.4 < resting.rest_left <= 0.5  # counting down
    assert resting.el["start"].text.startswith("Start now (rest")
    frames(app, 40)  # the rest runs out and the next step starts by itself
    assert isinstance(app.stack.top, PlayScene)
    until(app, ResultsScene)
    state = progress(app.store, "S01")
    assert [s.status for s in state.steps] == [DONE, DONE, PENDING]
    assert state.current_day == 2


def test_no_plan_offers_the_shipped_ones(app) -> None:
    app.store.add_subject("S02")
    plan = app.stack.push(PlanScene("S02"))
    frame(app)
    assert not plan.el["start"].is_enabled
    assert plan.assign("mirror-square-conditions")
    assert plan.state is not None and plan.el["start"].is_enabled
    assert "Pre-train sweep" in "\n".join(plan.lines())


def test_history_writes_the_report_and_replays_a_selected_session(app, tmp_path) -> None:
    probe_spec()
    app.store.add_subject("S01")
    from game.runtime.options import SessionOptions

    options = SessionOptions(game=PROBE, subject="S01", db=app.db_path, seed=3,
                             overrides={"session_s": "0.5", "trial_s": "0.25"})  # fmt: skip
    app.stack.push(PlayScene(options))
    first = until(app, ResultsScene)
    sid = first.summary["session_id"]
    history = app.stack.push(HistoryScene("S01"))
    frame(app)
    out = history.report()
    assert out is not None and out.exists() and not history.message_is_error
    assert "pages written" in history.message
    assert not history.replay() and "Select a session" in history.message
    click(app, history.el["list"].item_list[0]["button_element"])
    frame(app)
    assert history.selected == sid
    assert history.replay(), history.message
    play = app.stack.top
    assert isinstance(play, PlayScene) and play.session.options.device == "replay"
    until(app, ResultsScene)
