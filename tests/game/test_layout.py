"""Every screen fits at 640×360, 900×600 and 1280×720: no widget outside the window,
no label too small for its text, no help text cut off (game.ui.layout.layout_problems)."""

from __future__ import annotations

import warnings

import pygame
import pytest
from test_app_gui_support import frame, frames, make_app

from game.runtime.options import SessionOptions
from game.ui.layout import Layout, fit_text, layout_problems, scaled_theme, ui_scale
from game.ui.screens.history import HistoryScene
from game.ui.screens.main_menu import MainMenu
from game.ui.screens.results import ResultsScene
from game.ui.screens.settings_menu import SettingsMenu
from levels.base import registered
from levels.view import STANDARD

SIZES = [(640, 360), (900, 600), (1280, 720)]
GAMES = sorted(registered())


# -- the scale itself ----------------------------------------------------------------
def test_ui_scale_follows_the_window_and_the_setting() -> None:
    assert ui_scale((1280, 720)) == 1.0
    assert ui_scale((3840, 2160)) == 3.0  # 4K
    assert ui_scale((2560, 720)) == 1.0  # the short side decides
    assert ui_scale((640, 360)) == 0.75  # clamped: text stays readable
    assert ui_scale((1280, 720), 1.5) == 1.5
    assert ui_scale((1280, 720), 9.0) == 2.0  # the setting is clamped too
    assert ui_scale((1280, 720), float("nan")) == 1.0
    assert Layout.for_window((1280, 720), 1.25).px(40) == 50


def test_scaled_theme_scales_fonts_only() -> None:
    theme = {"#title": {"font": {"name": "x", "size": "34"}, "misc": {"border_width": "1"}}}
    out = scaled_theme(theme, 1.5)
    assert out["#title"]["font"]["size"] == "51"
    assert out["#title"]["misc"]["border_width"] == "1"
    assert theme["#title"]["font"]["size"] == "34"  # the original is untouched


def test_fit_text_cuts_with_an_ellipsis() -> None:
    pygame.font.init()
    font = pygame.font.Font(None, 20)
    text = "Tunnels and coins (finger torque tracking)"
    assert fit_text(font, text, 10_000) == text
    cut = fit_text(font, text, 120)
    assert cut.endswith("…") and font.size(cut)[0] <= 120 and len(cut) < len(text)


# -- the checker finds what does not fit -------------------------------------------------
def test_the_checker_finds_a_widget_outside_and_a_label_too_small(tmp_path) -> None:
    from pygame_gui.elements import UIButton, UILabel

    app = make_app(tmp_path, size=(640, 360))
    try:
        menu = app.stack.push(MainMenu())
        frame(app)
        assert layout_problems(menu.manager, app.size) == []
        UIButton(pygame.Rect(600, 10, 100, 30), "Off screen", menu.manager)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            UILabel(pygame.Rect(10, 10, 30, 20), "A label far too long for 30 px", menu.manager)
        problems = layout_problems(menu.manager, app.size)
        assert any("Off screen" in p and "outside" in p for p in problems)
        assert any("far too long" in p and "too small" in p for p in problems)
    finally:
        app.close()


# -- every screen at every size ----------------------------------------------------------
@pytest.fixture(params=SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def app(request, tmp_path):
    a = make_app(tmp_path, size=request.param)
    a.store.add_subject("S01")
    yield a
    a.close()


def assert_fits(scene, size) -> None:
    problems = layout_problems(scene.manager, size)
    assert problems == [], "\n".join(problems)


@pytest.mark.filterwarnings("error:Label Rect is too small")
@pytest.mark.parametrize("game", GAMES)
@pytest.mark.parametrize("device", ["sim", "udp", "lsl"])
def test_main_menu_fits(app, game, device) -> None:
    menu = app.stack.push(MainMenu())
    frame(app)
    menu.choose_game(game)
    menu.choose_device(device)
    frame(app)
    assert_fits(menu, app.size)
    for key in ("start", "settings", "history", "quit"):  # the button row is never cut off
        assert app.surface.get_rect().contains(menu.el[key].rect)
    assert menu.el["title"].rect.left >= 0


@pytest.mark.filterwarnings("error:Label Rect is too small")
@pytest.mark.parametrize("game", GAMES)
def test_settings_menu_fits(app, game) -> None:
    settings = app.stack.push(SettingsMenu(registered()[game]))
    frame(app)
    assert_fits(settings, app.size)


def play_session(app, game: str, seconds: float = 3.0):
    options = SessionOptions(
        game=game, subject="S01", db=app.db_path, seed=5, player="virtual", seconds=60.0
    )
    app.start_session(options)
    frames(app, round(seconds * 60))
    return app.stack.top


@pytest.mark.filterwarnings("error:Label Rect is too small")
@pytest.mark.parametrize("game", GAMES)
def test_pause_overlay_and_results_fit(app, game) -> None:
    play = play_session(app, game)
    pause = play.open_pause()
    frame(app)
    assert_fits(pause, app.size)
    pause.end_session()
    frame(app)
    results = app.stack.top
    assert isinstance(results, ResultsScene)
    assert_fits(results, app.size)
    for key in ("again", "menu", "quit"):
        assert app.surface.get_rect().contains(results.el[key].rect)
    history = app.stack.push(HistoryScene("S01", game))
    frame(app)
    assert_fits(history, app.size)


@pytest.mark.filterwarnings("error:Label Rect is too small")
@pytest.mark.parametrize("game", GAMES)
def test_therapist_overlay_fits_beside_the_game(app, game) -> None:
    play = play_session(app, game)
    therapist = play.open_therapist()
    # the widest values: every channel pinned at its lower bound (negative assistance
    # reads "error augmentation")
    for channel in therapist.used_channels():
        spec = therapist.specs.get(channel)
        therapist.session.pin(channel, spec.lower)
    frames(app, 15)
    assert_fits(therapist, app.size)
    # the game is laid out beside the panel, never under it
    panel = therapist.el["panel"].rect
    area = play.play_area(app.size)
    assert area.right <= panel.left
    assert area.width >= app.size[0] // 2
    therapist.set_collapsed(True)
    frame(app)
    assert_fits(therapist, app.size)
    assert play.play_area(app.size).right <= therapist.el["panel"].rect.left
    assert play.play_area(app.size).width > area.width  # the game got the width back


@pytest.mark.filterwarnings("error:Label Rect is too small")
@pytest.mark.parametrize("game", GAMES)
def test_console_window_fits(tmp_path, game) -> None:
    app = make_app(tmp_path, console="window")
    try:
        assert app.console_mode == "window"
        app.store.add_subject("S01")
        play = play_session(app, game, seconds=1.0)
        for channel in play.session.engine.specs.__dataclass_fields__:
            spec = play.session.engine.specs.get(channel)
            if spec.labels:
                play.session.pin(channel, spec.lower)
        for size in SIZES:
            app.console.window.size = size
            frames(app, 12)
            assert app.console.size == size
            assert_fits(app.console.scene, size)
    finally:
        app.close()


def test_hud_title_never_runs_into_the_score() -> None:
    from game.ui.hud import Hud

    pygame.font.init()
    for width in (320, 380, 640, 900):
        hud = Hud(pygame.font.Font(None, 24), pygame.font.Font(None, 36))
        surface = pygame.Surface((width, 200))
        hud.draw(
            surface,
            title="Tunnels and coins (finger torque tracking)",
            score=123.4,
            t=75.0,
            duration=120.0,
        )
        rects = hud.last_rects
        title, score, clock = rects["title"], rects["score"], rects["time"]
        assert title.right <= score.left - 8, width
        assert score.right <= clock.left - 8, width
        assert clock.right <= width


def _ctrl(k: int):
    return pygame.event.Event(pygame.KEYDOWN, key=k, mod=pygame.KMOD_LCTRL, unicode="", scancode=0)


def test_ctrl_plus_minus_zero_change_the_text_size_live_and_keep_it(tmp_path) -> None:
    from game.runtime.settings import UserSettings

    app = make_app(tmp_path, size=(1280, 720))
    try:
        menu = app.stack.push(MainMenu())
        frame(app)
        assert menu.layout.scale == 1.0
        seen = []
        for k in (pygame.K_EQUALS, pygame.K_KP_PLUS, pygame.K_PLUS, pygame.K_MINUS, pygame.K_0):
            frame(app, [_ctrl(k)])
            frame(app)
            seen.append((app.ui_scale_setting, menu.layout.scale))
            assert_fits(menu, app.size)
        # up to large, huge, huge again (the largest), down to large, back to normal
        assert seen == [(1.25, 1.25), (1.5, 1.5), (1.5, 1.5), (1.25, 1.25), (1.0, 1.0)]
        assert any("Text size: normal (100 %)" in n.text for n in app.notices)
        saved = UserSettings.load(tmp_path / "settings.toml")
        assert saved.get("ui_scale") == 1.0
        frame(app, [_ctrl(pygame.K_MINUS)])
        assert UserSettings.load(tmp_path / "settings.toml").get("ui_scale") == 0.85
        # without Ctrl the keys are the scene's
        frame(app, [pygame.event.Event(pygame.KEYDOWN, key=pygame.K_MINUS, mod=0, unicode="-",
                                       scancode=0)])  # fmt: skip
        assert app.ui_scale_setting == 0.85
    finally:
        app.close()


def test_a_text_size_change_says_when_the_settings_file_cannot_be_written(tmp_path) -> None:
    (tmp_path / "settings.toml").write_text("[app\nbroken", encoding="utf-8")
    app = make_app(tmp_path, size=(900, 600))
    try:
        app.stack.push(MainMenu())
        frame(app)
        frame(app, [_ctrl(pygame.K_EQUALS)])
        assert app.ui_scale_setting == 1.25  # applied for this run
        assert any("not saved" in n.text for n in app.notices)
        assert (tmp_path / "settings.toml").read_text(encoding="utf-8") == "[app\nbroken"
    finally:
        app.close()


def test_a_long_notice_wraps_inside_a_small_window(tmp_path) -> None:
    from game.ui.app import _wrap

    app = make_app(tmp_path, size=(640, 360))
    try:
        text = "subject S01 has no EMG decoder yet: the session starts with calibration " * 3
        font = app.font(18)
        lines = _wrap(text, font, 300)
        assert " ".join(lines) == " ".join(text.split())
        assert len(lines) > 1 and all(font.size(line)[0] <= 300 for line in lines)
        assert _wrap("averyveryverylongwordwithoutspaces", font, 20) == [
            "averyveryverylongwordwithoutspaces"
        ]
        app.stack.push(MainMenu())
        app.notify(text)
        frame(app)  # drawn without error; the wrapped box stays on screen
        surf = app.surface
        assert surf.get_at((8, surf.get_height() - 30))[:3] != STANDARD.panel  # left margin kept
    finally:
        app.close()
