"""Pause and therapist overlays over a running probe session (synthetic events)."""

from __future__ import annotations

import pygame
import pytest
from test_app_gui_support import (
    PROBE,
    RecordingHub,
    choose,
    click,
    frame,
    frames,
    key,
    make_app,
    press,
    probe_spec,
    type_into,
)

from adaptation.state import ChannelSpec
from game.runtime.options import SessionOptions
from game.runtime.session import STALE_MESSAGE
from game.ui.screens.pause import PauseOverlay
from game.ui.screens.play import PlayScene
from game.ui.screens.therapist import TherapistOverlay
from game.ui.therapist_controls import describe_channel, parse_values
from levels.base import registered

# a label too small for its text is a layout bug: the text is cut off on screen
pytestmark = pytest.mark.filterwarnings("error:Label Rect is too small")


def start_play(app, **overrides: str) -> PlayScene:
    probe_spec()
    app.store.add_subject("S01")
    options = SessionOptions(
        game=PROBE, subject="S01", db=app.db_path, seed=7, overrides=dict(overrides)
    )
    play = app.stack.push(PlayScene(options))
    frame(app)
    return play


@pytest.fixture
def app(tmp_path):
    a = make_app(tmp_path)
    yield a
    a.close()


@pytest.fixture
def play(app):
    return start_play(app, session_s="60")


def test_esc_pauses_the_game_which_still_draws(app, play) -> None:
    frames(app, 3)
    press(app, pygame.K_ESCAPE)
    pause = app.stack.top
    assert isinstance(pause, PauseOverlay)
    assert play.session.paused == "Paused"
    t = play.session.t
    frames(app, 10)
    assert play.session.t == t  # frozen: not stepped
    assert app.stack.visible() == [play, pause]  # but still drawn below
    press(app, pygame.K_ESCAPE)
    assert app.stack.top is play and play.session.paused is None
    frames(app, 2)
    assert play.session.t > t
    kinds = [kind for _t, kind, _d in play.session.events]
    assert "pause" in kinds and "resume" in kinds


def test_resume_button(app, play) -> None:
    pause = play.open_pause()
    frame(app)
    click(app, pause.el["resume"])
    assert app.stack.top is play


def test_therapist_overlay_lets_the_game_run(app, play) -> None:
    press(app, pygame.K_F2)
    assert isinstance(app.stack.top, TherapistOverlay)
    t = play.session.t
    frames(app, 5)
    assert play.session.t == pytest.approx(t + 5 * 4 / 240)
    perf = app.stack.top.el["perf"].text + app.stack.top.el["frames"].text
    assert "dropped 0" in perf and "device ok · assist 100%" in perf
    press(app, pygame.K_F2)
    assert app.stack.top is play


def test_therapist_from_the_pause_overlay_keeps_the_game_frozen(app, play) -> None:
    pause = play.open_pause()
    frame(app)
    click(app, pause.el["therapist"])
    assert isinstance(app.stack.top, TherapistOverlay)
    t = play.session.t
    frames(app, 5)
    assert play.session.t == t
    assert app.stack.visible() == [play, pause, app.stack.top]


def test_pin_a_channel_through_the_overlay(app, play) -> None:
    therapist = play.open_therapist()
    frame(app)
    row = therapist.rows["assistance"]
    type_into(app, row["entry"], "0.4")
    click(app, row["pin"])
    engine = play.session.engine
    assert engine.is_pinned("assistance") and engine.state.assistance == (0.4,)
    frames(app, 15)  # refresh the labels (every 0.2 s)
    assert "pinned by therapist" in row["driver"].text
    assert "guidance 0.4" in row["value"].text
    changes = [c for c in play.session.param_changes if c.name == "assistance"]
    assert changes[-1].new == (0.4,) and changes[-1].source == "therapist"
    assert row["unpin"].is_enabled
    click(app, row["unpin"])
    assert not engine.is_pinned("assistance")
    assert "released" in therapist.message


def test_pin_with_an_empty_field_holds_the_current_value(app, play) -> None:
    therapist = play.open_therapist()
    frame(app)
    before = play.session.engine.state.difficulty
    click(app, therapist.rows["difficulty"]["pin"])
    assert play.session.engine.is_pinned("difficulty")
    frames(app, 130)  # > 1 trial: the challenge law would move an unpinned difficulty
    assert play.session.engine.state.difficulty == before


@pytest.mark.parametrize(
    ("text", "message"),
    [("3", "outside [-1.0, 1.0]"), ("0.1, 0.2", "takes 1 value"), ("lots", "not a list")],
)
def test_out_of_range_pin_is_refused_and_the_old_value_stays(app, play, text, message) -> None:
    therapist = play.open_therapist()
    frame(app)
    row = therapist.rows["assistance"]
    type_into(app, row["entry"], text, enter=True)
    assert therapist.message_is_error and message in therapist.message
    assert "old value stays" in therapist.message
    assert not play.session.engine.is_pinned("assistance")
    assert play.session.engine.state.assistance == (0.0,)


def test_negative_assistance_is_shown_as_error_augmentation(app, play) -> None:
    therapist = play.open_therapist()
    frame(app)
    row = therapist.rows["assistance"]
    type_into(app, row["entry"], "-0.3", enter=True)
    frames(app, 15)
    assert "error augmentation 0.3" in row["value"].text
    spec = play.session.engine.specs.assistance
    assert describe_channel("assistance", (0.0,), spec) == "gain: none (0)"


def test_live_parameter_edit_validated(app, play) -> None:
    therapist = play.open_therapist()
    frame(app)
    choose(app, therapist.el["param"], "damping")
    assert therapist.param_name == "damping"
    type_into(app, therapist.el["param_entry"], "99")
    click(app, therapist.el["param_set"])
    assert therapist.message_is_error and "[0, 50] N·s/m" in therapist.message
    assert play.session.config.damping == 2.0
    type_into(app, therapist.el["param_entry"], "3.5", enter=True)
    assert not therapist.message_is_error
    assert play.session.config.damping == 3.5 and play.session.level.damping == 3.5
    frames(app, 15)
    assert "now 3.5 N·s/m" in therapist.el["param_info"].text


def test_typing_in_the_overlay_is_not_game_input(tmp_path) -> None:
    hub = RecordingHub()
    app = make_app(tmp_path, hub)
    try:
        play = start_play(app, session_s="60")
        hub.keys = frozenset({"right"})
        therapist = play.open_therapist()
        frame(app)
        assert play._frame_inputs().keys == {"right"}
        click(app, therapist.rows["assistance"]["entry"])
        assert therapist.captures_keyboard()
        frame(app)
        assert play._frame_inputs().keys == frozenset()
    finally:
        app.close()


def test_keyboard_reaches_the_level_through_the_real_input_hub(tmp_path) -> None:
    from devices.input_hub import InputHub

    app = make_app(tmp_path, InputHub())
    try:
        play = start_play(app, session_s="60", amplitude="0.0", assist_gain="0")
        frame(app, [key(pygame.K_RIGHT)])
        frames(app, 20)
        x_right = play.session.level.x
        assert x_right > 0.01
        frame(app, [key(pygame.K_RIGHT, up=True), key(pygame.K_LEFT)])
        frames(app, 60)
        assert play.session.level.x < x_right
    finally:
        app.close()


def test_stale_device_is_shown_and_explained_by_the_pause_overlay(app) -> None:
    play = start_play(app, session_s="60", dropout_start_s="0.2", dropout_s="2")
    frames(app, 30)  # 0.5 s: the watchdog has fired
    assert play.session.paused == STALE_MESSAGE
    pause = play.open_pause()
    frame(app)
    assert pause.el["reason"].text == STALE_MESSAGE
    assert "#error" in pause.el["reason"].object_ids
    pause.resume_game()
    frames(app, 150)  # data is back after 2.2 s of device time
    assert play.session.paused is None


def test_parse_values() -> None:
    spec = probe_spec().channel_specs(probe_spec().default_config()).difficulty
    assert parse_values(" 0.5 ", "difficulty", spec) == (0.5,)
    with pytest.raises(ValueError, match="takes 1 value"):
        parse_values("", "difficulty", spec)
    two = ChannelSpec(("mcp", "pip"), (-1.0, -1.0), (1.0, 1.0), (0.0, 0.0))
    assert parse_values("0.5", "assistance", two) == (0.5, 0.5)  # one value: every joint
    assert parse_values("0.5; -0.2", "assistance", two) == (0.5, -0.2)
    with pytest.raises(ValueError, match=r"takes 2 value\(s\) \(mcp, pip\), got 3"):
        parse_values("1 2 3", "assistance", two)


def test_keyboard_device_listens_to_the_keyboard_only(tmp_path) -> None:
    from devices.input_hub import InputHub

    hub = InputHub()
    app = make_app(tmp_path, hub)
    try:
        probe_spec()
        app.store.add_subject("S01")
        options = SessionOptions(
            game=PROBE,
            subject="S01",
            db=app.db_path,
            device="keyboard",
            overrides={"session_s": "60"},
        )
        play = app.stack.push(PlayScene(options))
        frame(app)
        assert hub.sources == ("keyboard",)
        motion = pygame.event.Event(
            pygame.MOUSEMOTION, pos=(1200, 360), rel=(0, 0), buttons=(0, 0, 0)
        )
        frame(app, [motion])
        assert play._frame_inputs().pointer is None  # the mouse does not play
        play.end("complete")
        assert hub.sources == ("keyboard", "mouse", "gamepad")  # restored after the game
    finally:
        app.close()


def test_two_joint_channels_are_labelled_per_joint() -> None:
    from adaptation.state import ChannelSpec

    spec = ChannelSpec(("mcp", "pip"), (-2.0, -2.0), (2.0, 2.0), (0.0, 0.0), unit="N·m/rad")
    text = describe_channel("assistance", (0.5, -1.25), spec)
    assert text == "mcp: guidance 0.5 N·m/rad, pip: error augmentation 1.25 N·m/rad"
    assert parse_values("0.5; -1", "assistance", spec) == (0.5, -1.0)
    damping = ChannelSpec(
        ("healthy", "impaired"), (0.001,) * 2, (0.015,) * 2, (0.008,) * 2, unit="N·s/mm"
    )
    assert describe_channel("damping", (0.008, 0.01), damping) == (
        "healthy 0.008 N·s/mm, impaired 0.01 N·s/mm"
    )


def test_overlay_survives_a_resize_and_still_pins(app, play) -> None:
    therapist = play.open_therapist()
    frame(app)
    frame(app, [pygame.event.Event(pygame.VIDEORESIZE, w=900, h=600, size=(900, 600))])
    assert therapist.el["panel"].rect.right <= 900
    row = therapist.rows["assistance"]
    type_into(app, row["entry"], "0.2")
    click(app, row["pin"])
    assert play.session.engine.state.assistance == (0.2,)


def test_gamepad_plugged_and_lost_mid_session_never_crashes(tmp_path) -> None:
    from devices.input_hub import InputHub

    app = make_app(tmp_path, InputHub())
    try:
        play = start_play(app, session_s="60")
        t = play.session.t
        frame(app, [pygame.event.Event(pygame.JOYDEVICEADDED, device_index=7)])  # no such pad
        frame(app, [pygame.event.Event(pygame.JOYDEVICEREMOVED, instance_id=42)])
        frames(app, 3)
        assert app.stack.top is play and play.session.t > t
    finally:
        app.close()


def test_gamepad_lost_mid_run_pauses_with_a_message_and_resumes(app, play) -> None:
    from game.ui.screens.play import GAMEPAD_LOST

    frames(app, 2)
    app.input_hub.pending.append(("gamepad_lost", {"name": "pad 0"}))
    frame(app)
    assert isinstance(app.stack.top, PauseOverlay)
    assert play.session.paused == GAMEPAD_LOST
    t = play.session.t
    frames(app, 5)
    assert play.session.t == t  # no steps, so nothing scored while the pad is gone
    press(app, pygame.K_ESCAPE)
    assert app.stack.top is play and play.session.paused is None
    kinds = [(kind, d.get("reason")) for _t, kind, d in play.session.events]
    assert ("pause", GAMEPAD_LOST) in kinds


def test_gamepad_lost_does_not_pause_a_virtual_player(app) -> None:
    probe_spec()
    app.store.add_subject("S01")
    options = SessionOptions(game=PROBE, subject="S01", db=app.db_path, seed=7, player="virtual")
    play = app.stack.push(PlayScene(options))
    frame(app)
    app.input_hub.pending.append(("gamepad_lost", {"name": "pad 0"}))
    frame(app)
    assert app.stack.top is play and play.session.paused is None


def _text_colours(surface, rect) -> set[tuple[int, int, int]]:
    out = set()
    for x in range(rect.left, rect.right, 2):
        for y in range(rect.top, rect.bottom, 2):
            c = tuple(surface.get_at((x, y)))[:3]
            if sum(c) > 400:  # bright text pixels only
                out.add(c)
    return out


def test_message_colour_follows_success_after_a_refusal(app, play) -> None:
    therapist = play.open_therapist()
    frame(app)
    therapist.set_parameter("damping", "99")
    frame(app)
    box = therapist.el["message"].box.rect
    assert any(r > g + 60 for r, g, _b in _text_colours(app.surface, box))  # red
    therapist.set_parameter("damping", "3")
    frame(app)
    colours = _text_colours(app.surface, box)
    assert colours and all(g > r for r, g, _b in colours)  # green, no red left


@pytest.mark.parametrize("game", sorted(registered()))
def test_every_real_game_plays_in_the_app_with_overlays(tmp_path, game) -> None:
    """Menu -> game -> therapist overlay (pin each channel at its value) -> pause -> results."""
    from game.ui.screens.main_menu import MainMenu
    from game.ui.screens.results import ResultsScene

    app = make_app(tmp_path)
    try:
        menu = app.stack.push(MainMenu())
        frame(app)
        menu.add_subject("S01")
        menu.choose_game(game)
        if "virtual" in [o[1] for o in menu.el["player"].options_list]:
            choose(app, menu.el["player"], "virtual")
        assert menu.start(), menu.message
        play = app.stack.top
        frames(app, 20)
        therapist = play.open_therapist()
        frames(app, 5)
        engine = play.session.engine
        for channel in therapist.rows:
            assert therapist.pin(channel, ""), therapist.message
            assert engine.is_pinned(channel)
        frames(app, 5)
        for channel in therapist.rows:  # every channel can be given back, too
            therapist.unpin(channel)
            assert not engine.is_pinned(channel) and "released" in therapist.message
        if "assistance" in therapist.rows and min(engine.specs.assistance.lower) < 0:
            lower = ", ".join(str(v) for v in engine.specs.assistance.lower)
            assert therapist.pin("assistance", lower), therapist.message
            frames(app, 15)
            assert "error augmentation" in therapist.rows["assistance"]["value"].text
            therapist.unpin("assistance")
        for name in therapist.live_parameters():  # each live parameter, through the widgets
            choose(app, therapist.el["param"], name)
            current = play.session.parameter_value(name)  # a challenge-law setting too
            type_into(app, therapist.el["param_entry"], str(current), enter=True)
            assert not therapist.message_is_error, therapist.message
            assert play.session.param_changes[-1].name == name, therapist.message
        frames(app, 5)
        therapist.close()
        pause = play.open_pause()
        frame(app)
        pause.end_session()
        frame(app)
        assert isinstance(app.stack.top, ResultsScene)
    finally:
        app.close()


def test_hud_bar_sits_above_the_level_view(app, play) -> None:
    from game.ui.hud import HUD_BG

    frame(app)
    bar = play.hud.bar_height
    assert play._view_surface(app.surface).get_size() == (1280, 720 - bar)
    assert tuple(app.surface.get_at((640, 2)))[:3] == HUD_BG
    assert tuple(app.surface.get_at((3, bar + 3)))[:3] == (18, 22, 30)  # the probe view's fill
    frame(app, [pygame.event.Event(pygame.VIDEORESIZE, w=1000, h=600, size=(1000, 600))])
    frame(app)
    small = play.hud.bar_height
    assert small < bar  # the HUD text follows the window height
    assert play._view_surface(app.surface).get_size() == (1000, 600 - small)


def test_therapist_overlay_shows_a_stale_device_and_the_ramp(app) -> None:
    play = start_play(app, session_s="60", dropout_start_s="0.2", dropout_s="0.5")
    therapist = play.open_therapist()
    frames(app, 30)  # 0.5 s
    assert "device STALE" in therapist.el["perf"].text
    frames(app, 26)  # data back at 0.75 s; labels refresh every 0.2 s; the 0.5 s ramp runs
    text = therapist.el["perf"].text
    assert "device ok" in text and "assist 100%" not in text


def test_pause_overlay_follows_the_device_state(app) -> None:
    play = start_play(app, session_s="60", dropout_start_s="0.3", dropout_s="5")
    pause = play.open_pause()
    frame(app)
    assert pause.el["reason"].text == "The device holds its safe state."
    pause.resume_game()
    therapist = play.open_therapist()  # the game runs on under it until the device drops out
    frames(app, 30)
    therapist.close()
    pause = play.open_pause()
    frame(app)
    assert pause.el["reason"].text == STALE_MESSAGE


def test_overlays_are_built_once_and_reused(app, play) -> None:
    therapist = play.open_therapist()
    frame(app)
    pin_button = therapist.rows["assistance"]["pin"]
    type_into(app, therapist.rows["assistance"]["entry"], "9", enter=True)
    assert therapist.message_is_error
    assert therapist.captures_keyboard()
    press(app, pygame.K_F2)
    assert app.stack.top is play
    assert not therapist.captures_keyboard()  # closing drops the keyboard focus
    again = play.open_therapist()
    frame(app)
    assert again is therapist and again.rows["assistance"]["pin"] is pin_button
    assert again.message == "" and again.rows["assistance"]["entry"].get_text() == ""
    again.close()
    pause = play.open_pause()
    frame(app)
    click(app, pause.el["therapist"])
    assert app.stack.top is therapist
    # a resize while the overlay was closed is caught up when it opens again
    therapist.close()
    pause.resume_game()
    frame(app, [pygame.event.Event(pygame.VIDEORESIZE, w=900, h=600, size=(900, 600))])
    play.open_therapist()
    frame(app)
    assert therapist.el["panel"].rect.right <= 900


def test_hud_time_shows_the_session_end_of_a_script(app, tmp_path) -> None:
    """The HUD's "time left" counts down to the sooner of --seconds and the script's end."""
    script = tmp_path / "end.toml"
    script.write_text("end = 20\n", encoding="utf-8")
    probe_spec()
    options = SessionOptions(game=PROBE, db=app.db_path, seed=7, script=script, record=False)
    play = app.stack.push(PlayScene(options))
    frames(app, 2)
    assert play.hud.text._slots["time"][0] == "Time left 0:20"
