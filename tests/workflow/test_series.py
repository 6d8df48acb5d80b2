"""Progress series: one per condition, dated, aborted and calibration sessions out of trends."""

from __future__ import annotations

import datetime as dt
import math

from game.programs.progress import (
    ABORTED,
    CALIBRATION,
    COMPLETE,
    chart_measures,
    local_time,
    series,
    trend,
)
from levels.base import registered


def row(i, status="complete", condition="bls", score=10.0, day=1, **metrics):
    return {
        "id": i,
        "game": "mirror-square",
        "status": status,
        "score": score,
        "protocol": "training",
        "started_at": f"2026-12-{day:02d}T09:00:00.000+00:00",
        "config": {"params": {"condition": condition}},
        "metrics": {"condition": condition, **metrics},
    }


SPEC = registered()["mirror-square"]


def test_each_condition_is_its_own_series_and_trends_exclude_aborted_and_calibration() -> None:
    sessions = [
        row(1, condition="sweep", score=0.0, day=1),
        row(2, condition="unassisted", score=100.0, day=2),
        row(3, condition="bls", score=200.0, day=3),
        row(4, status="aborted", condition="bls", score=5.0, day=4),
        row(5, condition="bls", score=260.0, day=5),
        row(6, condition="unassisted", score=140.0, day=6),
    ]
    lines = series(sessions, SPEC, "score")
    assert list(lines) == [CALIBRATION, "training/unassisted", "training/bls"]
    bls = lines["training/bls"]
    assert [p.session_id for p in bls] == [3, 4, 5]  # the aborted one is shown ...
    assert [p.kind for p in bls] == [COMPLETE, ABORTED, COMPLETE]
    assert [p.session_id for p in trend(bls)] == [3, 5]  # ... but never joined
    assert trend(lines[CALIBRATION]) == []
    assert [p.value for p in trend(lines["training/unassisted"])] == [100.0, 140.0]


def test_points_are_dated_in_local_time() -> None:
    (p,) = series([row(1, day=15)], SPEC)["training/bls"]
    utc = dt.datetime(2026, 12, 15, 9, 0, tzinfo=dt.UTC)
    assert p.when == utc and p.when.utcoffset() == utc.astimezone().utcoffset()
    assert local_time("garbage") is None and local_time(None) is None


def test_a_measure_a_session_lacks_is_nan_not_zero() -> None:
    sessions = [row(1, dissimilarity_mean=4.0), row(2)]
    pts = series(sessions, SPEC, "dissimilarity_mean")["training/bls"]
    assert pts[0].value == 4.0 and math.isnan(pts[1].value)
    assert [p.session_id for p in trend(pts)] == [1]


def test_chart_measures_follow_the_declared_key_metrics() -> None:
    sessions = [row(1, laps=3, dissimilarity_mean=4.0), row(2, status="aborted", sparc_healthy=-1)]
    # score first, then the numeric key metrics complete sessions produced, in declared order
    assert chart_measures(SPEC, sessions) == ["score", "laps", "dissimilarity_mean"]


def test_tunnels_series_split_protocols() -> None:
    spec = registered()["tunnels"]
    sessions = [
        {"id": 1, "status": "complete", "protocol": "evaluation", "score": 40.0,
         "config": {"params": {"direction": "augment-when-struggling"}}, "metrics": {}},
        {"id": 2, "status": "complete", "protocol": "training", "score": 20.0,
         "config": {"params": {"direction": "augment-when-struggling"}}, "metrics": {}},
    ]  # fmt: skip
    assert list(series(sessions, spec)) == ["evaluation", "training/augment-when-struggling"]
