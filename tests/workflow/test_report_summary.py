"""What the report says, as data: per-minute scores, no data, per-session means, trends."""

from __future__ import annotations

import math

import numpy as np
import pytest
from workflow_support import record

from game.reports.summary import (
    SCORE,
    SCORE_RATE,
    better_direction,
    format_hours,
    game_points,
    game_summary,
    session_measures,
    trend,
)
from game.reports.traces import _running_rms, session_traces
from game.store import SessionStore
from levels.base import get


def row(i: int, *, score: float, duration: float, status: str = "complete", **metrics) -> dict:
    return {"id": i, "game": "mirror-square", "status": status, "score": score,
            "duration_s": duration, "started_at": f"2026-12-0{i}T09:00:00+00:00",
            "config": {"params": {"condition": "bls"}}, "metrics": metrics}  # fmt: skip


def test_a_cumulative_score_is_compared_per_minute() -> None:
    spec = get("mirror-square")
    # the case: 1052 after 40 s, then 1605 after 60 s reads as a decline in totals
    # (1052 -> 1605 is up, but 1052 / 40 s -> 1605 / 60 s per second is what compares)
    rows = [row(1, score=1052.0, duration=40.0), row(2, score=1605.0, duration=60.0)]
    first, second = (session_measures(spec, r) for r in rows)
    assert SCORE not in first
    assert first[SCORE_RATE] == pytest.approx(1052.0 / (40.0 / 60.0))  # 1578 per minute
    assert second[SCORE_RATE] == pytest.approx(1605.0)
    t = trend(game_points(spec, rows), SCORE_RATE)
    assert (t.n, t.first, t.last) == (2, pytest.approx(1578.0), pytest.approx(1605.0))
    assert t.slope == pytest.approx(27.0) and t.verdict == "steady"  # 27 < 5 % of 1605


def test_nothing_completed_is_no_data_not_zero_and_lists_are_session_means() -> None:
    spec = get("ring-wire")
    empty = {"id": 1, "game": "ring-wire", "status": "complete", "score": 0.0,
             "duration_s": 60.0, "metrics": {"repetitions": 0, "translation_rmse_mm": [],
                                             "mean_performance": None}}  # fmt: skip
    two = {**empty, "id": 2, "score": 70.0,
           "metrics": {"repetitions": 2, "translation_rmse_mm": [4.0, 6.0]}}  # fmt: skip
    m0, m2 = session_measures(spec, empty), session_measures(spec, two)
    assert math.isnan(m0[SCORE]) and m2[SCORE] == 70.0
    assert math.isnan(m0["translation_rmse_mm"]) and m2["translation_rmse_mm"] == 5.0
    assert "mean_performance" not in m0  # the score under its metric name is not repeated


def test_trends_are_least_squares_slopes_read_by_direction() -> None:
    spec = get("mirror-square")
    rows = [row(i, score=100.0, duration=60.0, dissimilarity_mean=v)
            for i, v in enumerate((9.0, 7.0, 8.0, 5.0), start=1)]  # fmt: skip
    rows.insert(2, row(9, score=1.0, duration=5.0, status="aborted", dissimilarity_mean=0.1))
    points = game_points(spec, rows)
    assert [p.number for p in points] == [1, 2, 3, 4, 5] and points[2].kind == "aborted"
    t = trend(points, "dissimilarity_mean")
    # complete sessions 1, 2, 4, 5 with 9, 7, 8, 5: mean x 3, mean y 7.25,
    # slope = sum((x-3)(y-7.25)) / sum((x-3)^2) = (-3.5 + 0.25 + 0.75 - 4.5) / 10 = -0.7
    assert t.n == 4 and t.slope == pytest.approx(-0.7)
    assert t.verdict == "improving"  # dissimilarity: lower is better
    worse = trend(game_points(spec, rows[::-1]), "dissimilarity_mean")
    assert worse.verdict == "worsening"
    one = trend(points[:1], "dissimilarity_mean")
    assert one.verdict == "one session" and math.isnan(one.slope)
    assert trend(points, "no_such").verdict == "no data"


@pytest.mark.parametrize(
    ("name", "direction"),
    [("rms_error mcp", -1), ("translation_rmse_mm", -1), ("dissimilarity_mean", -1),
     ("time_in_symmetry_s", 1), ("coins", 1), ("sparc_impaired", 1), ("balanced_accuracy", 1),
     ("amplitude", 0), ("gain mcp", 0), ("damping_impaired", 0)],
)  # fmt: skip
def test_better_direction(name: str, direction: int) -> None:
    assert better_direction(name) == direction


def test_format_hours() -> None:
    assert [format_hours(s) for s in (0, 40, 60, 754, 3900)] == [
        "0 s", "40 s", "1 min", "13 min", "1 h 05 min",
    ]  # fmt: skip


def test_game_summary_counts_time_and_sessions() -> None:
    spec = get("mirror-square")
    rows = [row(1, score=300.0, duration=60.0), row(2, score=1.0, duration=12.0, status="aborted")]
    s = game_summary(spec, "mirror-square", rows)
    assert (s.sessions, s.complete, s.ended_early, s.seconds) == (2, 1, 1, 72.0)
    assert s.trends[0].name == SCORE_RATE and s.trends[0].verdict == "one session"


def test_running_rms_matches_the_hand_computation() -> None:
    t = np.arange(6) * 0.5  # 0, 0.5, ..., 2.5 s
    x = np.array([3.0, 4.0, np.nan, 0.0, 1.0, 1.0])
    out = _running_rms(t, x, 1.0)  # the window (t - 1, t]: this sample and the one before
    want = [3.0, math.sqrt((9 + 16) / 2), math.nan, 0.0, math.sqrt(1 / 2), 1.0]
    np.testing.assert_allclose(out, want, equal_nan=True)


def test_tunnels_traces_follow_the_source_figure(db) -> None:
    summary = record(db, "tunnels", seconds=3.0, seed=4)
    with SessionStore(db) as store:
        panels = session_traces(store, summary["session_id"], points=200)
    assert [p["title"][:3] for p in panels] == ["(a)", "(b)", "(c)", "(d)"]
    for p in panels:
        assert 150 <= len(p["t"]) <= 260
        assert all(len(v) == len(p["t"]) for v in p["lines"].values())
    rms = [v for vs in panels[0]["lines"].values() for v in vs if math.isfinite(v)]
    assert rms and min(rms) >= 0.0
    normalised = [v for vs in panels[1]["lines"].values() for v in vs]
    assert min(normalised) > 0.0 and max(normalised) <= 1.0  # of the channel's upper bound
