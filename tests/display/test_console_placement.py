"""Where the console window goes (``place_console``): pure geometry, no display needed."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from game.ui.screens.console import CONSOLE_GAP, CONSOLE_MIN_SIZE, game_display, place_console


def overlap(a, b) -> bool:
    return a[0] < b[0] + b[2] and b[0] < a[0] + a[2] and a[1] < b[1] + b[3] and b[1] < a[1] + a[3]


def inside(a, b) -> bool:
    return (
        b[0] <= a[0] and b[1] <= a[1] and a[0] + a[2] <= b[0] + b[2] and a[1] + a[3] <= b[1] + b[3]
    )


def test_a_second_monitor_gets_the_console_centred() -> None:
    # a laptop panel and a monitor to its right, as XRandR lays them out
    displays = [(0, 0, 1920, 1080), (1920, 0, 1280, 1024)]
    place = place_console(displays, (320, 180, 1280, 720))
    assert place.where == "display" and place.display == 1 and place.game_pos is None
    assert place.rect == (1920 + 0, (1024 - 800) // 2, 1280, 800)


def test_the_game_on_the_second_monitor_sends_the_console_to_the_first() -> None:
    displays = [(0, 0, 1920, 1080), (1920, 0, 2560, 1440)]
    place = place_console(displays, (2500, 300, 1280, 720))
    assert place.where == "display" and place.display == 0
    assert place.rect == ((1920 - 1280) // 2, (1080 - 800) // 2, 1280, 800)


def test_a_monitor_left_of_the_primary_counts_too() -> None:
    displays = [(0, 0, 1920, 1080), (-1280, 0, 1280, 1024)]
    place = place_console(displays, (320, 180, 1280, 720))
    assert place.display == 1 and place.rect[0] == -1280


def test_one_wide_screen_moves_the_game_aside_for_the_console() -> None:
    # 2560x1080 with the game centred (SDL's default): 608 px free each side, too few
    place = place_console([(0, 0, 2560, 1080)], (640, 180, 1280, 720))
    assert place.where == "beside" and place.game_pos is not None
    gx, gy = place.game_pos
    x, y, w, h = place.rect
    g = CONSOLE_GAP
    assert (gx, gy) == (g, 180) and x == g + 1280 + g and x + w == 2560 - g
    assert (w, h) == (2560 - 4 * g - 1280 + g, 800)


def test_room_on_one_side_keeps_the_game_where_it_is() -> None:
    place = place_console([(0, 0, 3840, 2160)], (100, 100, 1280, 720))
    assert place.where == "beside" and place.game_pos is None
    assert place.rect == (100 + 1280 + CONSOLE_GAP, 100, 1280, 800)
    left = place_console([(0, 0, 3840, 2160)], (2400, 100, 1280, 720))
    assert left.rect == (2400 - CONSOLE_GAP - 1280, 100, 1280, 800)


def test_no_room_means_no_window() -> None:
    for display in ((0, 0, 1366, 768), (0, 0, 1920, 1080), (0, 0, 1280, 720)):
        place = place_console([display], (43, 24, 1280, 720))
        assert place.where == "none" and place.rect is None and "no room" in place.reason


def test_x_screens_at_one_origin_are_not_displays_of_their_own() -> None:
    # SDL's view of two X screens: both at (0, 0); windows open on the first
    place = place_console([(0, 0, 2560, 1080), (0, 0, 1920, 1080)], (640, 180, 1280, 720))
    assert place.where == "beside" and place.display == 0


def test_a_display_the_game_spills_onto_is_not_free() -> None:
    # a 640x360 game from (0, 0) covers all of a 321x240 display and part of the one below
    displays = [(0, 240, 640, 360), (0, 0, 321, 240)]
    place = place_console(displays, (0, 0, 640, 360))
    assert place.where == "none"


def test_the_game_display_is_the_one_holding_its_centre() -> None:
    displays = [(0, 0, 1920, 1080), (1920, 0, 1920, 1080)]
    assert game_display(displays, (1800, 0, 400, 300)) == 1  # centre at x=2000
    assert game_display(displays, (-500, -500, 100, 100)) == 0  # off every display


displays_st = st.lists(
    st.tuples(
        st.integers(-4000, 4000), st.integers(-2000, 2000),
        st.integers(320, 4000), st.integers(240, 2400),
    ),
    min_size=1, max_size=3,
)  # fmt: skip


@given(displays_st, st.integers(0, 2), st.integers(640, 2000), st.integers(360, 1200),
       st.floats(0, 1), st.floats(0, 1))  # fmt: skip
def test_the_console_never_covers_the_game(displays, which, gw, gh, fx, fy) -> None:
    d = displays[which % len(displays)]
    game = (d[0] + round(fx * max(0, d[2] - gw)), d[1] + round(fy * max(0, d[3] - gh)), gw, gh)
    place = place_console(displays, game)
    if place.rect is None:
        assert place.where == "none"
        return
    moved = game if place.game_pos is None else (*place.game_pos, gw, gh)
    assert not overlap(place.rect, moved)
    assert place.rect[2] >= CONSOLE_MIN_SIZE[0] and place.rect[3] >= CONSOLE_MIN_SIZE[1]
    assert inside(place.rect, displays[place.display])
    if place.game_pos is not None:  # a moved game stays on its display
        assert inside(moved, displays[place.display])
