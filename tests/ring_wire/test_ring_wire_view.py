"""Ring-wire view and 3D helper: projection, culling, painter's order, feedback colours."""

from __future__ import annotations

import math

import numpy as np
import pytest

from levels.ring_wire.render3d import Camera, box, shade_and_sort, transform
from levels.ring_wire.view import RED, YELLOW, performance_colour, ring_colour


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


def test_feedback_colours() -> None:
    assert ring_colour(5.0, False) == pytest.approx(YELLOW)
    assert ring_colour(0.0, False) == pytest.approx(RED)
    assert ring_colour(3.0, True) == pytest.approx(RED)
    mid = ring_colour(2.0, False)
    assert mid == pytest.approx((YELLOW + RED) / 2)
    g, r = performance_colour(1.0), performance_colour(0.0)
    assert g[1] > g[0] and r[0] > r[1]  # green good, red bad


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
        {"metrics": {"score": 3}},  # another shape: skipped
    ]
    rows = comparison_rows(sessions)
    assert rows[0] == ("session", ["1", "2"])
    assert rows[1] == ("mean performance", ["0.30", "0.60"])
    assert rows[2] == ("mean assistance α", ["1.00", "0.70"])
    assert rows[3] == ("α first → last", ["1.00→1.00", "0.80→0.60"])
    assert comparison_rows([]) == []


def _summary(perf, alpha, index=3) -> dict:
    return {"metrics": {"performance": perf, "assistance": alpha, "session_index": index}}


def test_results_figure_data_is_this_session_and_the_profile_across_sessions() -> None:
    from levels.ring_wire.view import results_figure_data

    sessions = [_summary([0.2, 0.3], [1.0, 1.0], 1), {"metrics": None}, _summary([0.4], [0.7], 2)]
    now = _summary([0.5, "x", 0.6], [0.5, 0.4, None], 3)
    data = results_figure_data(now, [*sessions, now])
    assert data["performance"][0] == 0.5 and math.isnan(data["performance"][1])
    assert data["assistance"][:2] == [0.5, 0.4] and math.isnan(data["assistance"][2])
    labels = [label for label, _ in data["profile"]]
    assert labels == ["1", "2", "3"] and data["profile"][0][1] == [1.0, 1.0]
    many = [_summary([0.5], [0.1], i) for i in range(1, 15)]
    assert [lab for lab, _ in results_figure_data(now, many)["profile"]][0] == "5"  # last 10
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
    green = (top[..., 1] > 150) & (top[..., 0] < 150)
    amber = (top[..., 0] > 200) & (top[..., 1] > 150) & (top[..., 2] < 120)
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
