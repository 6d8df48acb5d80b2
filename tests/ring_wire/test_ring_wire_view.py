"""Ring-wire view and 3D helper: projection, culling, painter's order, feedback colours."""

from __future__ import annotations

import math

import numpy as np
import pytest

from levels.ring_wire.render3d import Camera, box, shade_and_sort, transform
from levels.ring_wire.view import CLOSE, FAR, TOUCH, performance_colour, ring_colour
from levels.view import HIGH_CONTRAST, relative_luminance


def test_projection_of_the_target_is_the_screen_centre() -> None:
    cam = Camera(target=(0.0, 0.0, 0.0), distance=1.0, yaw=0.0, pitch=0.0, width=800, height=600)
    (x, y), depth = cam.project(np.array([0.0, 0.0, 0.0]))
    assert (x, y) == pytest.approx((400.0, 300.0)) and depth == pytest.approx(1.0)
    # 0.1 m to the right at 1 m: f·0.1 px right of centre, f = 300 / tan(20°)
    (x, _), _ = cam.project(np.array([0.1, 0.0, 0.0]))
    assert x == pytest.approx(400.0 + 0.1 * 300.0 / math.tan(math.radians(20.0)))
    # up is up on the screen (smaller y)
    (_, y), _ = cam.project(np.array([0.0, 0.1, 0.0]))
    assert y < 300.0


def test_a_box_shows_at_most_three_faces_far_to_near() -> None:
    cam = Camera(target=(0.0, 0.0, 0.0), distance=1.0, yaw=0.5, pitch=0.4)
    q = box((0.1, 0.1, 0.1))
    polys, cols = shade_and_sort(q, np.full((6, 3), 200.0), cam)
    assert len(polys) == 3  # back faces culled
    assert all(len(p) == 4 for p in polys)
    # two boxes, one behind the other: the far one is drawn first
    far = transform(q, np.eye(3), (0.0, 0.0, -0.5))
    both = np.concatenate([q, far])
    colours = np.vstack([np.full((6, 3), 255.0), np.full((6, 3), 10.0)])
    _, order_cols = shade_and_sort(both, colours, cam)
    dark = [i for i, c in enumerate(order_cols) if max(c) < 20]
    bright = [i for i, c in enumerate(order_cols) if max(c) > 60]
    assert max(dark) < min(bright)


def test_feedback_colours_differ_in_lightness_not_only_in_hue() -> None:
    assert ring_colour(5.0, False) == pytest.approx(FAR)  # free play left: sky blue
    assert ring_colour(0.0, False) == pytest.approx(CLOSE)  # at the wire: yellow
    assert ring_colour(3.0, True) == pytest.approx(TOUCH)  # touching: vermillion
    assert ring_colour(2.0, False) == pytest.approx((FAR + CLOSE) / 2)
    lum = [relative_luminance(tuple(int(c) for c in col)) for col in (FAR, CLOSE, TOUCH)]
    assert min(abs(a - b) for a, b in ((lum[0], lum[2]), (lum[1], lum[2]))) > 0.15
    hc = ring_colour(0.0, True, HIGH_CONTRAST)
    assert tuple(hc) == HIGH_CONTRAST.warn  # the palette's colours, high contrast too
    # performance: dark (0) to light (1), monotonic in luminance (viridis)
    steps = [relative_luminance(performance_colour(p / 10)) for p in range(11)]
    assert all(b > a for a, b in zip(steps, steps[1:], strict=False))


def test_break_and_done_screens_draw(pygame_surface) -> None:
    from levels.ring_wire.config import RingWireConfig
    from levels.ring_wire.model import RingWireLevel
    from levels.ring_wire.view import RingWireView

    level = RingWireLevel(RingWireConfig())
    view = RingWireView()
    snap = level.snapshot()
    for phase in ("break", "done", "approach"):
        snap = dict(snap, phase=phase, recording=phase == "approach")
        pygame_surface.fill((0, 0, 0))
        view.draw(pygame_surface, snap, 1.0)
        import pygame

        pixels = pygame.surfarray.array3d(pygame_surface)
        assert len(np.unique(pixels.reshape(-1, 3), axis=0)) > 10


@pytest.fixture
def pygame_surface():
    import pygame

    pygame.display.init()
    pygame.font.init()
    return pygame.Surface((1280, 720))


def test_assistance_profile_table_across_sessions() -> None:
    from levels.ring_wire.view import comparison_rows

    sessions = [
        {"metrics": {"performance": [0.2, 0.4], "assistance": [1.0, 1.0], "repetitions": 2}},
        {"metrics": {"performance": [0.5, 0.7], "assistance": [0.8, 0.6], "repetitions": 2}},
        {"metrics": {"performance": [], "assistance": [], "repetitions": 0}},  # no data: out
        {"metrics": {"score": 3}},  # another shape: skipped
    ]
    rows = comparison_rows(sessions)
    assert rows[0] == ("session", ["1", "2"])
    assert rows[1] == ("mean performance", ["0.30", "0.60"])
    assert rows[2] == ("mean assistance α", ["1.00", "0.70"])
    assert rows[3] == ("α first, last", ["1.00, 1.00", "0.80, 0.60"])  # glyphs the font has
    assert comparison_rows([]) == []


def _summary(perf, alpha, index=3) -> dict:
    return {"metrics": {"performance": perf, "assistance": alpha, "session_index": index}}


def test_results_figure_data_is_this_session_and_one_point_per_session() -> None:
    from levels.ring_wire.view import results_figure_data

    sessions = [_summary([0.2, 0.3], [1.0, 1.0], 1), {"metrics": None}, _summary([0.4], [0.7], 2)]
    now = _summary([0.5, "x", 0.6], [0.5, 0.4, None], 3)
    data = results_figure_data(now, [*sessions, now])
    assert data["performance"][0] == 0.5 and math.isnan(data["performance"][1])
    assert data["assistance"][:2] == [0.5, 0.4] and math.isnan(data["assistance"][2])
    labels = [label for label, _p, _a in data["sessions"]]
    assert labels == ["1", "2", "3"]  # by number among the sessions with data
    # per session: the mean performance and mean α of its repetitions (hand-computed)
    assert data["sessions"][0][1:] == pytest.approx((0.25, 1.0))
    assert data["sessions"][2][1:] == pytest.approx((0.55, 0.45))
    # a session without a completed repetition has no data: NaN, never 0
    empty = {"metrics": {"performance": [], "assistance": [], "session_index": 4}}
    (_label, p, a) = results_figure_data(now, [empty])["sessions"][0]
    assert math.isnan(p) and math.isnan(a)
    many = [_summary([0.5], [0.1], i) for i in range(1, 15)]
    assert results_figure_data(now, many)["sessions"][0][0] == "5"  # the last 10 of 14
    assert results_figure_data({"metrics": {}}, []) is None


def test_results_figures_draw_alpha_dotted_over_the_performance_line() -> None:
    import pygame

    from levels.ring_wire.view import RingWireView

    pygame.font.init()
    font = pygame.font.Font(None, 18)
    surf = pygame.Surface((600, 400))
    view = RingWireView()
    now = _summary([0.9, 0.9, 0.9, 0.9], [0.1, 0.1, 0.1, 0.1])
    assert view.draw_results(surf, surf.get_rect(), now, [now], font)
    top = pygame.surfarray.array3d(surf)[:, :200]
    # performance in the palette's sky blue, α in its orange
    green = (top[..., 2] > 200) & (top[..., 0] < 120)
    amber = (top[..., 0] > 200) & (top[..., 1] > 130) & (top[..., 2] < 60)
    assert green.any() and amber.any()
    # the performance line at 0.9 lies above the α line at 0.1 (screen y grows downwards)
    assert np.nonzero(green)[1].mean() < np.nonzero(amber)[1].mean()
    # dotted: along the α line's row, lit and dark runs alternate
    row = np.bincount(np.nonzero(amber)[1]).argmax()
    lit = amber[:, row]
    xs = np.nonzero(lit)[0]
    assert (np.diff(xs) > 1).sum() >= 10
    blank = pygame.Surface((600, 400))
    assert not view.draw_results(blank, blank.get_rect(), {"metrics": {}}, [], font)
