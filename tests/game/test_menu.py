"""Main menu and settings menu driven by synthetic pygame / pygame_gui events."""

from __future__ import annotations

import pygame
import pytest
from test_app_gui_support import (
    PROBE,
    app,  # noqa: F401  (fixture)
    choose,
    click,
    frame,
    frames,
    make_app,
    probe_spec,
    type_into,
)

from game.store import SessionStore
from game.ui.screens.main_menu import MainMenu, MenuError, parse_device_options, validate_subject_id
from game.ui.screens.play import PlayScene
from game.ui.screens.settings_menu import SettingsMenu
from levels.base import registered

# a label too small for its text is a layout bug: the text is cut off on screen
pytestmark = pytest.mark.filterwarnings("error:Label Rect is too small")


def probe_menu(app):  # noqa: F811
    spec = probe_spec()
    menu = app.stack.push(MainMenu(games=lambda: {PROBE: spec}))
    frame(app)
    return menu


def add_subject(app, menu, sid="S01"):  # noqa: F811
    type_into(app, menu.el["new_subject"], sid)
    click(app, menu.el["add_subject"])


@pytest.mark.parametrize("sid", ["S01", "P-0042", "ab_7", "01"])
def test_valid_subject_ids(sid: str) -> None:
    assert validate_subject_id(f"  {sid} ") == sid


@pytest.mark.parametrize(
    ("sid", "message"),
    [
        ("", "Enter a subject ID"),
        ("Anna", "looks like a name"),
        ("Anna Smith 1", "invalid subject ID: it contains spaces"),
        ("S" * 40, "invalid subject ID: it is longer than 32"),
        ("-S01", "invalid subject ID: it contains characters other"),
        ("S0;1", "invalid subject ID: it contains characters other"),
    ],
)
def test_invalid_subject_ids(sid: str, message: str) -> None:
    with pytest.raises(MenuError, match=message):
        validate_subject_id(sid)


def test_device_options_parse() -> None:
    assert parse_device_options("") == {}
    assert parse_device_options(" session=3, db = x.db ") == {"session": "3", "db": "x.db"}
    with pytest.raises(MenuError, match="key=value"):
        parse_device_options("session")


def test_empty_registry_shows_a_friendly_state(app) -> None:  # noqa: F811
    menu = app.stack.push(MainMenu(games=lambda: {}))
    frame(app)
    assert "game" not in menu.el
    assert "No games are installed yet" in menu.el["game_empty"].html_text
    assert not menu.el["start"].is_enabled and not menu.el["settings"].is_enabled
    click(app, menu.el["start"])
    assert app.stack.top is menu


def test_default_menu_offers_only_real_games(app) -> None:  # noqa: F811
    probe_spec()  # registered, but test-only
    menu = app.stack.push(MainMenu())
    frame(app)
    assert menu.games.keys() == registered().keys()
    assert PROBE not in menu.games
    assert {"tunnels", "mirror-square"} <= menu.games.keys()
    offered = {opt[1] for opt in menu.el["game"].options_list}
    assert offered == set(registered())  # what the dropdown shows, not just the dict


def test_add_subject_by_typing_and_clicking(app, tmp_path) -> None:  # noqa: F811
    menu = probe_menu(app)
    assert not menu.el["subject"].is_enabled  # nothing to choose yet
    add_subject(app, menu, "S01")
    assert menu.choice.subject == "S01"
    assert "S01 added" in menu.message and not menu.message_is_error
    assert menu.el["subject"].selected_option[1] == "S01"
    with SessionStore(tmp_path / "sessions.db") as store:
        assert store.list_subjects() == ["S01"]


def test_a_name_is_refused_and_nothing_stored(app, tmp_path) -> None:  # noqa: F811
    menu = probe_menu(app)
    type_into(app, menu.el["new_subject"], "Anna", enter=True)
    assert menu.message_is_error and "looks like a name" in menu.message
    assert menu.choice.subject is None
    with SessionStore(tmp_path / "sessions.db") as store:
        assert store.list_subjects() == []


def test_start_needs_a_subject(app) -> None:  # noqa: F811
    menu = probe_menu(app)
    click(app, menu.el["start"])
    assert app.stack.top is menu
    assert menu.message_is_error and "subject" in menu.message


def test_navigate_the_menu_and_start_a_game(app) -> None:  # noqa: F811
    menu = probe_menu(app)
    add_subject(app, menu, "S02")
    add_subject(app, menu, "S03")
    choose(app, menu.el["subject"], "S02")
    choose(app, menu.el["game"], PROBE)
    choose(app, menu.el["device"], "sim")
    choose(app, menu.el["protocol"], "evaluation")
    choose(app, menu.el["player"], "virtual")
    assert menu.choice.subject == "S02" and menu.choice.protocol == "evaluation"
    click(app, menu.el["start"])
    play = app.stack.top
    assert isinstance(play, PlayScene)
    s = play.session
    assert (s.options.subject, s.options.protocol, s.spec.name) == ("S02", "evaluation", PROBE)
    assert s.options.player == "virtual" and s.player is not None
    t0 = s.t
    frames(app, 6)
    assert s.t - t0 == pytest.approx(6 * 4 / 240)  # 240 Hz level, 4 steps per 60 Hz frame
    # the choice is remembered for the next menu
    assert app.settings.get("subject") == "S02" and app.settings.get("game") == PROBE


def test_bad_device_options_are_refused(app) -> None:  # noqa: F811
    menu = probe_menu(app)
    add_subject(app, menu)
    type_into(app, menu.el["device_options"], "nonsense")
    click(app, menu.el["start"])
    assert app.stack.top is menu and "key=value" in menu.message


def test_quit_button_stops_the_app(app) -> None:  # noqa: F811
    menu = probe_menu(app)
    click(app, menu.el["quit"])
    assert not app.running


def test_menu_survives_a_resize(app) -> None:  # noqa: F811
    menu = probe_menu(app)
    add_subject(app, menu)
    frame(app, [pygame.event.Event(pygame.VIDEORESIZE, w=900, h=700, size=(900, 700))])
    assert menu.el["start"].rect.right <= 900
    assert menu.choice.subject == "S01"


# -- settings menu ----------------------------------------------------------------------
def open_settings(app):  # noqa: F811
    menu = probe_menu(app)
    click(app, menu.el["settings"])
    settings = app.stack.top
    assert isinstance(settings, SettingsMenu)
    return menu, settings


def test_settings_lists_the_parameter_table(app) -> None:  # noqa: F811
    _, settings = open_settings(app)
    assert set(settings.entries) == set(probe_spec().parameters())
    assert settings.entries["amplitude"].get_text() == "0.05"


def test_settings_refuse_out_of_range_and_keep_the_old_value(app) -> None:  # noqa: F811
    _, settings = open_settings(app)
    type_into(app, settings.entries["amplitude"], "5", enter=True)
    assert settings.message_is_error
    assert "amplitude" in settings.message and "[0, 0.2] m" in settings.message
    assert settings.entries["amplitude"].get_text() == "0.05"
    type_into(app, settings.entries["mass"], "heavy", enter=True)
    assert "not a valid float" in settings.message
    assert settings.entries["mass"].get_text() == "1"


def test_settings_save_and_the_next_session_uses_them(app) -> None:  # noqa: F811
    menu, settings = open_settings(app)
    type_into(app, settings.entries["amplitude"], "0.1", enter=True)
    assert not settings.message_is_error and "not saved yet" in settings.message
    click(app, settings.el["save"])
    assert "Saved 1 change" in settings.message
    assert "amplitude = 0.1" in app.settings.path.read_text()
    click(app, settings.el["back"])
    assert app.stack.top is menu
    add_subject(app, menu)
    click(app, menu.el["start"])
    assert app.stack.top.session.config.amplitude == pytest.approx(0.1)


def test_settings_all_or_nothing_with_cross_checks(app) -> None:  # noqa: F811
    _, settings = open_settings(app)
    settings.set_field("amplitude", "0.15")
    settings.set_field("trial_s", "10")  # longer than session_s = 4: the config refuses
    click(app, settings.el["save"])
    assert settings.message_is_error and "trial_s" in settings.message
    assert not app.settings.path.exists()
    assert app.settings.games.get(PROBE, {}) == {}


def test_corrupted_settings_file_is_reported_and_never_overwritten(tmp_path) -> None:
    bad = "this is [not toml\n"
    (tmp_path / "settings.toml").write_text(bad)
    app = make_app(tmp_path)  # noqa: F811
    try:
        menu, settings = open_settings(app)
        assert menu.message_is_error and "settings.toml" in menu.message
        type_into(app, settings.entries["amplitude"], "0.1", enter=True)
        click(app, settings.el["save"])
        assert settings.message_is_error and "not overwritten" in settings.message
        assert (tmp_path / "settings.toml").read_text() == bad
    finally:
        app.close()


def test_menu_starts_with_the_remembered_choice(tmp_path) -> None:
    first = make_app(tmp_path)
    try:
        menu = probe_menu(first)
        add_subject(first, menu, "S09")
        click(first, menu.el["start"])
        assert isinstance(first.stack.top, PlayScene)
    finally:
        first.close()
    second = make_app(tmp_path)
    try:
        menu = probe_menu(second)
        assert menu.choice.subject == "S09" and menu.choice.game == PROBE
    finally:
        second.close()


def test_a_game_whose_view_fails_is_reported_not_fatal(app, tmp_path) -> None:  # noqa: F811
    import dataclasses

    def broken_view(config):
        raise ModuleNotFoundError("No module named 'levels.broken.view'")

    from levels.base import register, unregister

    spec = register(dataclasses.replace(probe_spec(), name="broken-probe", make_view=broken_view))
    try:
        menu = app.stack.push(MainMenu(games=lambda: {spec.name: spec}))
        frame(app)
        add_subject(app, menu)
        click(app, menu.el["start"])
        assert app.stack.top is menu
        assert menu.message_is_error and "levels.broken.view" in menu.message
        with SessionStore(tmp_path / "sessions.db") as store:
            assert [r["status"] for r in store.list_sessions()] == ["aborted"]
    finally:
        unregister(spec.name)


def test_device_choice_shows_its_help_and_reaches_the_session(app) -> None:  # noqa: F811
    from devices.registry import DEVICE_HELP, DEVICE_NAMES

    menu = probe_menu(app)
    assert [o[1] for o in menu.el["device"].options_list] == list(DEVICE_NAMES)
    add_subject(app, menu)
    choose(app, menu.el["device"], "keyboard")
    assert menu.el["device_help"].html_text == DEVICE_HELP["keyboard"]
    click(app, menu.el["start"])
    assert app.stack.top.session.options.device == "keyboard"


def test_replay_without_a_session_option_is_refused(app) -> None:  # noqa: F811
    menu = probe_menu(app)
    add_subject(app, menu)
    choose(app, menu.el["device"], "replay")
    click(app, menu.el["start"])
    assert app.stack.top is menu
    assert menu.message_is_error and "session" in menu.message


def test_choice_parameters_use_a_drop_down(app) -> None:  # noqa: F811
    import dataclasses

    from game.ui.screens.settings_menu import ChoiceField
    from levels.base import LevelSpec
    from levels.params import param

    @dataclasses.dataclass(frozen=True)
    class Cfg:
        mode: str = param("a", choices=("a", "b"), help="mode")
        sound: bool = param(True, help="sound on")

    spec = dataclasses.replace(probe_spec(), name="choice-probe", config_cls=Cfg)
    assert isinstance(spec, LevelSpec)
    settings = app.stack.push(SettingsMenu(spec))
    frame(app)
    mode, sound = settings.entries["mode"], settings.entries["sound"]
    assert isinstance(mode, ChoiceField) and isinstance(sound, ChoiceField)
    assert (mode.get_text(), sound.get_text()) == ("a", "true")
    choose(app, mode.dropdown, "b")
    assert "mode = b" in settings.message
    settings.set_field("sound", "false")
    click(app, settings.el["save"])
    assert app.settings.games["choice-probe"] == {"mode": "b", "sound": False}
    click(app, settings.el["defaults"])
    assert (settings.entries["mode"].get_text(), settings.entries["sound"].get_text()) == (
        "a",
        "true",
    )


def test_enter_starts_from_the_menu(app) -> None:  # noqa: F811
    from test_app_gui_support import press

    menu = probe_menu(app)
    add_subject(app, menu)
    frame(app, [pygame.event.Event(pygame.MOUSEBUTTONDOWN, pos=(5, 5), button=1)])  # unfocus
    press(app, pygame.K_RETURN)
    assert isinstance(app.stack.top, PlayScene)


def test_a_damaged_database_is_reported_and_left_alone(tmp_path) -> None:
    junk = b"this is not a database" * 100
    (tmp_path / "sessions.db").write_bytes(junk)
    app = make_app(tmp_path)  # noqa: F811
    try:
        menu = probe_menu(app)
        assert menu.message_is_error and "Cannot read the session database" in menu.message
        add_subject(app, menu)
        assert menu.message_is_error and "Cannot add subject" in menu.message
        assert (tmp_path / "sessions.db").read_bytes() == junk
    finally:
        app.close()


def test_menu_shows_the_subjects_last_session(app) -> None:  # noqa: F811
    menu = probe_menu(app)
    add_subject(app, menu, "S01")
    assert menu.el["last"].text == "S01 has no sessions yet."
    click(app, menu.el["start"])
    play = app.stack.top
    play.end("aborted")
    frame(app)
    click(app, app.stack.top.el["menu"])
    menu = app.stack.top
    assert menu.el["last"].text.startswith("Last session of S01: #1 ")
    assert "aborted" in menu.el["last"].text


def test_settings_of_a_chosen_subject_are_their_preset(app) -> None:  # noqa: F811
    """With a subject chosen, Save keeps the values in the subject's preset (with its
    history), not in the computer's file; the subject's next session uses them."""
    menu = probe_menu(app)
    add_subject(app, menu)
    click(app, menu.el["settings"])
    settings = app.stack.top
    assert settings.subject == "S01"
    type_into(app, settings.entries["amplitude"], "0.1", enter=True)
    click(app, settings.el["save"])
    assert "preset version 1" in settings.message, settings.message
    assert not app.settings.path.exists() or "amplitude" not in app.settings.path.read_text()
    assert app.store.preset("S01", PROBE) == {"amplitude": 0.1}
    click(app, settings.el["back"])
    click(app, menu.el["start"])
    assert app.stack.top.session.config.amplitude == pytest.approx(0.1)
    assert [h["changed"] for h in app.store.preset_history("S01", PROBE)] == [
        {"amplitude": (None, 0.1)}
    ]
