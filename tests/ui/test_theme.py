"""Palettes, the one font family, the high-contrast setting, the menus' theme."""

from __future__ import annotations

from pathlib import Path

import pytest

from game.ui.theme import (
    HIGH_CONTRAST,
    STANDARD,
    contrast_ratio,
    gui_theme,
    palette_for,
    palette_named,
)
from levels.view import palette_colours, relative_luminance


def test_relative_luminance_and_contrast_match_the_wcag_formula() -> None:
    # hand-computed: white 1, black 0, ratio 21; sRGB 128 grey -> ((128/255+0.055)/1.055)^2.4
    assert relative_luminance((255, 255, 255)) == pytest.approx(1.0)
    assert relative_luminance((0, 0, 0)) == 0.0
    assert contrast_ratio((255, 255, 255), (0, 0, 0)) == pytest.approx(21.0)
    grey = ((128 / 255 + 0.055) / 1.055) ** 2.4
    assert relative_luminance((128, 128, 128)) == pytest.approx(grey)
    assert contrast_ratio((0, 0, 0), (128, 128, 128)) == pytest.approx((grey + 0.05) / 0.05)


def test_high_contrast_text_meets_wcag_aaa_on_every_background() -> None:
    p = HIGH_CONTRAST
    for fg in (p.text, p.dim, p.accent, p.good, p.warn, p.coin):
        for bg in (p.bg, p.panel, p.hud_bg):
            assert contrast_ratio(fg, bg) >= 7.0, (fg, bg)


def test_standard_text_is_readable() -> None:
    p = STANDARD
    for fg in (p.text, p.dim):
        for bg in (p.bg, p.panel, p.hud_bg):
            assert contrast_ratio(fg, bg) >= 4.5, (fg, bg)


def test_symmetry_states_differ_in_lightness_not_only_in_hue() -> None:
    """Colour-blind safe: "in symmetry" and "not" must differ in grey scale too.

    The old pair, orange (255, 150, 60) against green (90, 210, 120), is
    almost the same lightness (a ratio of 1.1), which is why red-green
    colour-blind subjects could not tell them apart; every palette's pair
    must be at least 1.5 apart.
    """
    assert contrast_ratio((255, 150, 60), (90, 210, 120)) < 1.2  # the old pair fails
    for p in (STANDARD, HIGH_CONTRAST):
        assert contrast_ratio(p.good, p.warn) >= 1.5, p.name
        assert p.good != p.guide  # the healthy hand is never mistaken for "in symmetry"


def test_palettes_name_every_colour_as_rgb() -> None:
    for p in (STANDARD, HIGH_CONTRAST):
        for name, rgb in palette_colours(p).items():
            assert len(rgb) == 3 and all(0 <= c <= 255 for c in rgb), name
    assert palette_named("high-contrast") is HIGH_CONTRAST
    with pytest.raises(ValueError, match="unknown palette 'neon'"):
        palette_named("neon")


@pytest.mark.parametrize(
    ("settings", "want"),
    [
        (None, STANDARD),
        ({}, STANDARD),
        ({"high_contrast": True}, HIGH_CONTRAST),
        ({"high_contrast": False}, STANDARD),
        ({"high_contrast": "yes"}, STANDARD),  # not a boolean: ignored
    ],
)
def test_the_palette_follows_the_high_contrast_setting(settings, want) -> None:
    assert palette_for(settings) is want


def test_high_contrast_is_a_known_user_setting(tmp_path: Path) -> None:
    from game.runtime.settings import SettingsError, UserSettings

    path = tmp_path / "settings.toml"
    path.write_text("[app]\nhigh_contrast = true\n", encoding="utf-8")
    assert palette_for(UserSettings.load(path)) is HIGH_CONTRAST
    settings = UserSettings.load(path)
    settings.set("high_contrast", False)
    assert palette_for(settings) is STANDARD
    with pytest.raises(SettingsError, match="high_contrast must be a bool"):
        settings.set("high_contrast", "very")
    path.write_text('[app]\nhigh_contrast = "very"\n', encoding="utf-8")
    bad = UserSettings.load(path)  # refused with a message; the look falls back to standard
    assert "high_contrast must be a bool" in bad.error and palette_for(bad) is STANDARD


def test_one_font_family_for_game_and_menus() -> None:
    """The game's font is the Noto Sans file pygame_gui draws the menus with."""
    import json

    import pygame_gui

    from game.ui.theme import THEME_JSON, font_path, ui_font

    path = font_path()
    assert path is not None and path.name == "NotoSans-Regular.ttf"
    assert path.parent == Path(pygame_gui.__file__).parent / "data"
    assert json.loads(THEME_JSON.read_text())["defaults"]["font"]["name"] == "noto_sans"
    import pygame

    pygame.font.init()
    # App.font keeps the widths its callers were laid out for (pygame's default font)
    old = pygame.font.Font(None, 30).size("Score 16.8 time left")[0]
    assert abs(ui_font(30).size("Score 16.8 time left")[0] - old) / old < 0.15


def test_the_menus_theme_is_recoloured_for_high_contrast() -> None:
    base = gui_theme(STANDARD)
    hc = gui_theme(HIGH_CONTRAST)
    assert base["defaults"]["colours"]["normal_bg"] == "#3a3f52"  # standard: unchanged
    assert hc["defaults"]["colours"]["normal_text"] == "#ffffff"
    assert hc["defaults"]["colours"]["normal_bg"] == "#141414"
    assert hc["label"]["colours"]["dark_bg"] == "#00000000"  # transparent stays transparent
    assert hc["#title"]["font"] == base["#title"]["font"]  # same family and sizes


def test_pygame_gui_takes_the_high_contrast_theme() -> None:
    import pygame
    import pygame_gui

    pygame.display.init()
    pygame.font.init()
    own_window = pygame.display.get_surface() is None
    if own_window:
        pygame.display.set_mode((320, 200))  # pygame_gui converts its images to the display
    try:
        manager = pygame_gui.UIManager((320, 200), gui_theme(HIGH_CONTRAST))
        button = pygame_gui.elements.UIButton(pygame.Rect(4, 4, 100, 30), "Go", manager=manager)
        assert tuple(button.colours["normal_bg"])[:3] == HIGH_CONTRAST.panel
        assert tuple(manager.get_theme().get_colour("normal_text"))[:3] == HIGH_CONTRAST.text
    finally:
        if own_window:
            pygame.display.quit()  # later tests open their own window
