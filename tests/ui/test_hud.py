"""The HUD: one source of truth for score and time, and nothing overlapping at any size."""

from __future__ import annotations

import pytest

from game.ui.format import format_countdown
from game.ui.hud import Hud, short_title

SIZES = ((640, 360), (900, 600), (1280, 720))
LONG_TITLE = "Tunnels and coins (finger torque tracking)"


@pytest.fixture(scope="module")
def pg():
    import pygame

    pygame.display.init()
    pygame.font.init()
    return pygame


def make_hud(size):
    from game.ui.theme import ui_font

    px = max(20, round(size[1] * 30 / 720))  # as the play scene sizes it
    return Hud(ui_font(px), ui_font(round(px * 1.5)))


def test_countdown_rounds_up_and_never_goes_negative() -> None:
    assert format_countdown(20.0) == "0:20"
    assert format_countdown(19.97) == "0:20"  # 19.97 s left is still "0:20", not "0:19"
    assert format_countdown(60.0) == "1:00"
    assert format_countdown(0.2) == "0:01"
    assert format_countdown(0.0) == "0:00"
    assert format_countdown(-3.0) == "0:00"
    assert format_countdown(float("nan")) == "0:00"


def test_short_title_drops_the_explanation() -> None:
    assert short_title(LONG_TITLE) == "Tunnels and coins"
    assert short_title("Mirror square") == "Mirror square"


def test_time_left_counts_down_instead_of_a_clock_counting_up(pg) -> None:
    hud = make_hud((1280, 720))
    surf = pg.Surface((1280, 720))
    hud.draw(surf, title="probe", score=3.0, t=12.5, duration=60.0)
    assert hud.text._slots["time"][0] == "Time left 0:48"
    hud.draw(surf, title="probe", score=3.0, t=75.0)  # no end: the time played, labelled
    assert hud.text._slots["time"][0] == "Time 1:15"


def test_a_views_status_is_the_only_score_shown(pg) -> None:
    """The view's words replace the session number: no "Score 16.8" beside "score 0.1"."""
    hud = make_hud((1280, 720))
    surf = pg.Surface((1280, 720))
    hud.draw(
        surf,
        title=LONG_TITLE,
        score=16.8,
        t=3.0,
        duration=900.0,
        score_text="This run 0.1  ·  Coins 0  ·  Best 16.8",
        time_text="Time left 14:57",
    )
    texts = {slot: text for slot, (text, _img) in hud.text._slots.items()}
    assert texts["score"] == "This run 0.1  ·  Coins 0  ·  Best 16.8"
    assert texts["time"] == "Time left 14:57"
    assert "Score 16.8" not in texts.values()


@pytest.mark.parametrize("size", SIZES)
def test_title_score_time_and_hint_never_overlap(pg, size) -> None:
    hud = make_hud(size)
    surf = pg.Surface(size)
    hud.draw(
        surf,
        title=LONG_TITLE,
        score=0.0,
        t=0.0,
        duration=900.0,
        score_text="This run 12.3  ·  Coins 4  ·  Best 27.4",
        time_text="Time left 14:57",
    )
    placed = sorted(hud.placed.items(), key=lambda kv: kv[1][0])
    assert {"score", "time"} <= set(hud.placed)
    for (a, (xa, wa)), (b, (xb, _)) in zip(placed, placed[1:], strict=False):
        assert xa + wa <= xb, f"{a} runs into {b} at {size}"
    assert placed[0][1][0] >= 0 and placed[-1][1][0] + placed[-1][1][1] <= size[0]
    if size[0] >= 1280:
        assert "title" in hud.placed  # wide windows keep the title
