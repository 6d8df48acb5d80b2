"""The shipped mirror-square study: its design, and a null adjustment delay in its statistics."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from game.study.report import run_statistic
from game.study.runner import flat_metric, plan_tasks
from game.study.spec import load_spec

SPEC = Path(__file__).resolve().parents[2] / "assets" / "studies" / "mirror_square.toml"
CONDITIONS = ("unassisted", "fixed-step", "bls")
LEVELS = ("0.5", "0.6", "0.7")


def test_groups_are_condition_by_impairment_level() -> None:
    spec = load_spec(SPEC)
    assert spec.game == "mirror-square"
    got = {(g.params["condition"], g.player["impairment"]) for g in spec.groups}
    assert got == {(c, lv) for c in CONDITIONS for lv in LEVELS}
    assert {"dissimilarity_mean", "adjustment_delay_s"} <= set(spec.session_outcomes)
    tests = {s.name: s for s in spec.statistics}
    for lv in LEVELS:
        st = tests[f"dissimilarity-{lv}"]
        assert st.test == "kruskal" and set(st.groups) == {f"{c}-{lv}" for c in CONDITIONS}
    # every session gets the gap since the previous one: 0, 4.75 h (same day), 18.75 h
    assert spec.gaps_h() == pytest.approx([0.0, 4.75, 18.75])
    tasks = plan_tasks(spec, 2, 0.2)
    assert len(tasks) == 18 and all(t.player["profile"] == "stroke" for t in tasks)


def test_a_null_delay_is_nan_and_left_out_of_the_statistics() -> None:
    """``adjustment_delay_s`` is None when L never drops beyond its noise: the study's
    outcome is NaN and the tests count only the finite values."""
    assert math.isnan(flat_metric({"adjustment_delay_s": None}, "adjustment_delay_s"))
    assert flat_metric({"adjustment_delay_s": 4.0}, "adjustment_delay_s") == 4.0
    spec = load_spec(SPEC)
    st = next(s for s in spec.statistics if s.name == "bls-vs-fixed-delay-0.6")
    values = {
        ("fixed-step-0.6", 0): {"adjustment_delay_s@s1": 12.0},
        ("fixed-step-0.6", 1): {"adjustment_delay_s@s1": math.nan},
        ("fixed-step-0.6", 2): {"adjustment_delay_s@s1": 20.0},
        ("bls-0.6", 0): {"adjustment_delay_s@s1": 5.0},
        ("bls-0.6", 1): {"adjustment_delay_s@s1": 6.0},
        ("bls-0.6", 2): {"adjustment_delay_s@s1": math.nan},
    }
    (row,) = run_statistic(st, spec, values, np.random.default_rng(0))
    assert row["n"] == 4  # two finite values per group
    assert row["estimate"] == pytest.approx(5.5 - 16.0)  # median(bls) − median(fixed-step)
    assert math.isfinite(row["p"])


def test_kruskal_per_level_drops_nan_and_reports_the_pairwise_u() -> None:
    """Kruskal–Wallis over the three conditions of one level: a group left with one finite
    value cannot be tested (n/a, not a crash); the pairwise Mann–Whitney rows carry their
    U: fixed-step (5, 6) against unassisted (13, 14) has no pair where it is larger, U = 0;
    the bls NaN is dropped (n = 3)."""
    spec = load_spec(SPEC)
    st = next(s for s in spec.statistics if s.name == "dissimilarity-0.6")
    col = "dissimilarity_mean@s1"
    values = {
        ("unassisted-0.6", 0): {col: 14.0},
        ("unassisted-0.6", 1): {col: 13.0},
        ("fixed-step-0.6", 0): {col: 5.0},
        ("fixed-step-0.6", 1): {col: 6.0},
        ("bls-0.6", 0): {col: 4.0},
        ("bls-0.6", 1): {col: math.nan},
    }
    main, *pairs = run_statistic(st, spec, values, np.random.default_rng(0))
    assert main["n"] == 5 and math.isnan(main["p"])
    first = pairs[0]
    assert first["what"].strip() == "fixed-step-0.6 vs unassisted-0.6 (Holm)"
    assert first["statistic"] == 0.0 and first["n"] == 4
    assert [p["n"] for p in pairs[1:]] == [3, 3]
