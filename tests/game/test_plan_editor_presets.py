"""The plan editor, the week view of the plan, and the presets screen."""

from __future__ import annotations

import datetime as dt

import pytest
from test_app_gui_support import click, frame, make_app

from game.programs import plans
from game.programs.plans import load_plan, progress, week_view
from game.programs.presets import save_subject_preset
from game.ui.layout import layout_problems
from game.ui.screens.main_menu import MainMenu
from game.ui.screens.plan import PlanScene
from game.ui.screens.plan_editor import PlanEditorScene, step_text
from game.ui.screens.presets import PresetsScene, history_lines
from game.ui.screens.settings_menu import SettingsMenu
from levels.base import get

pytestmark = pytest.mark.filterwarnings("error:Label Rect is too small")
SIZES = [(640, 360), (900, 600), (1280, 720)]


@pytest.fixture
def app(tmp_path):
    a = make_app(tmp_path)
    a.store.add_subject("S01")
    yield a
    a.close()


def one_session(app, status: str = "complete") -> int:
    sid = app.store.start_session("S01", "mirror-square", "sim", "training", 1, {"params": {}})
    app.store.end_session(sid, status, score=1.0, duration_s=1.0)
    return sid


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_the_screens_fit(tmp_path, size) -> None:
    app = make_app(tmp_path, size=size)
    try:
        app.store.add_subject("S01")
        plan = load_plan("mirror-square-conditions")
        app.store.assign_plan("S01", plan.name, plan.to_dict())
        save_subject_preset(app.store, "S01", get("tunnels"), {"width0": "0.2"})
        for scene in (PlanScene("S01"), PlanEditorScene("S01"), PresetsScene("S01", "tunnels")):
            app.stack.push(scene)
            frame(app)
            assert layout_problems(scene.manager, app.size) == [], type(scene).__name__
            if isinstance(scene, PlanScene) and size[1] >= 600:  # room for the week view
                assert scene.week_rect is not None and app.surface.get_rect().contains(
                    scene.week_rect
                )
            app.stack.pop()
    finally:
        app.close()


def test_the_editor_edits_checks_and_assigns_a_plan(app) -> None:
    editor = app.stack.push(PlanEditorScene("S01"))
    frame(app)
    assert editor.steps == []  # no plan yet: an empty one
    assert editor.start_from("mirror-square-conditions") and len(editor.steps) == 5
    editor.select(2)
    assert editor.edit(duration="10", rest="60")
    assert editor.steps[2]["duration_s"] == 600.0 and editor.steps[2]["rest_s"] == 60.0
    before = [dict(s) for s in editor.steps]
    # refused changes say why and leave the plan as it was
    for bad, words in (({"day": "1"}, None), ({"day": "x"}, "invalid literal"),
                       ({"settings": "condition=magic"}, "condition"),
                       ({"settings": "no_such=1"}, "unknown parameter"),
                       ({"duration": "-5"}, "positive")):  # fmt: skip
        editor.select(4)
        ok = editor.edit(**bad)
        if words is None:  # day 3 -> 1 after day 3: days never go back
            assert not ok and "days never go back" in editor.message
        else:
            assert not ok and words in editor.message, editor.message
        assert editor.steps == before
    assert editor.add_step() and len(editor.steps) == 6 and editor.selected == 5
    assert editor.remove_step() and len(editor.steps) == 5
    editor.select(4)
    assert not editor.move(1)  # already last
    assert editor.save()
    assigned = progress(app.store, "S01")
    assert assigned is not None and assigned.plan.steps[2].duration_s == 600.0
    assert "Saved and assigned to S01" in editor.message


def test_a_revised_plan_keeps_what_was_done_of_its_unchanged_steps(app) -> None:
    plan = load_plan("mirror-square-conditions")
    aid = app.store.assign_plan("S01", plan.name, plan.to_dict())
    app.store.start_plan_step(aid, 0, one_session(app))
    app.store.start_plan_step(aid, 1, one_session(app))
    editor = app.stack.push(PlanEditorScene("S01"))
    frame(app)
    assert editor.started_from == "(current plan)" and len(editor.steps) == 5
    editor.select(1)
    assert editor.edit(rest="10")  # step 2 changes: only step 1 is carried over
    assert editor.save() and "the first 1 step(s) keep what was done" in editor.message
    state = progress(app.store, "S01")
    assert [s.status for s in state.steps][:2] == ["done", "pending"]


def test_the_plan_screen_opens_the_editor_and_reloads_after_it(app) -> None:
    screen = app.stack.push(PlanScene("S01"))
    frame(app)
    click(app, screen.el["edit"])
    editor = app.stack.top
    assert isinstance(editor, PlanEditorScene)
    editor.start_from("tunnels-pre-train-post")
    assert editor.save()
    click(app, editor.el["back"])
    assert app.stack.top is screen
    frame(app)
    assert screen.state is not None and screen.state.plan.name == "tunnels-pre-train-post"
    assert len(screen.week_rows()) == 1 and len(screen.week_rows()[0]) == 5


def test_step_text() -> None:
    step = {"day": 2, "game": "tunnels", "protocol": "training", "set": {"amplitude": 0.4},
            "duration_s": 900.0, "rest_s": 120.0}  # fmt: skip
    assert step_text(0, step) == "1. Day 2 · tunnels training (amplitude=0.4) · 15:00 · rest 2:00"


def test_presets_show_the_history_and_edit_marks_the_subject(app) -> None:
    spec = get("tunnels")
    save_subject_preset(app.store, "S01", spec, {"width0": "0.2"}, source="settings menu")
    save_subject_preset(app.store, "S01", spec, {"width0": "0.1"}, source="cli")
    menu = app.stack.push(MainMenu())
    frame(app)
    menu.choose_subject("S01")
    menu.choose_game("tunnels")
    frame(app)
    click(app, menu.el["presets"])
    presets = app.stack.top
    assert isinstance(presets, PresetsScene) and presets.game == "tunnels"
    lines = history_lines(presets.history)
    assert lines[0].startswith("v2 · ") and lines[0].endswith("cli · width0 0.2 to 0.1")
    assert lines[1].endswith("settings menu · width0 default to 0.2")
    assert presets.current_lines()[0].startswith("width0 = 0.1 N·m (default 0.08 N·m)")
    click(app, presets.el["edit"])
    settings = app.stack.top
    assert isinstance(settings, SettingsMenu) and settings.subject == "S01"
    assert settings.el["title"].text == "Preset of S01 · Tunnels and coins (finger torque tracking)"
    assert "editing the preset of S01" in settings.el["hint"].html_text


def test_presets_of_a_subject_without_any() -> None:
    assert history_lines([]) == []


# -- the week view (plain data) ---------------------------------------------------------------
def test_week_view_reads_adherence_per_day(app) -> None:
    plan = plans.plan_from_dict({"name": "w", "step": [
        {"day": 1, "game": "mirror-square"}, {"day": 2, "game": "mirror-square"},
        {"day": 4, "game": "mirror-square"}, {"day": 9, "game": "mirror-square"}]})  # fmt: skip
    aid = app.store.assign_plan("S01", plan.name, plan.to_dict())
    app.store.start_plan_step(aid, 0, one_session(app))
    app.store.start_plan_step(aid, 1, one_session(app, "aborted"))
    state = progress(app.store, "S01")
    weeks = week_view(state)
    assert [w.number for w in weeks] == [1, 2] and [len(w.days) for w in weeks] == [7, 2]
    start = state.scheduled_date(1)
    day = {d.day: d for w in weeks for d in w.days}
    assert day[3].adherence(start) == "rest"
    assert day[1].adherence(start) == "done"  # done today, its own date
    assert day[1].adherence(start - dt.timedelta(days=1)) == "done"
    assert day[2].adherence(start + dt.timedelta(days=2)) == "missed"  # interrupted, date past
    assert day[2].adherence(start + dt.timedelta(days=1)) == "today"
    assert day[4].adherence(start) == "upcoming"
    late = plans.PlanDay(1, start - dt.timedelta(days=2), day[1].steps)
    assert late.adherence(start) == "done late"


def test_a_plan_file_round_trips(tmp_path) -> None:
    for name in plans.shipped_plans():
        plan = load_plan(name)
        path = tmp_path / f"{name}.toml"
        path.write_text(plans.plan_to_toml(plan), encoding="utf-8")
        assert load_plan(path) == plan
