"""Cohort draws and impairments (levels/human)."""

from __future__ import annotations

import numpy as np
import pytest

from levels.human import Cohort, Impairment, ParamDistribution, subject_seeds


def test_subject_seeds_do_not_depend_on_the_cohort_size():
    assert subject_seeds(7, 3) == subject_seeds(7, 10)[:3]
    assert len(set(subject_seeds(7, 50))) == 50
    assert subject_seeds(7, 3) != subject_seeds(8, 3)


def test_draws_follow_their_distribution_and_clip():
    rng = np.random.default_rng(1)
    logn = ParamDistribution("lognormal", 0.004, 1.5)
    draws = np.array([logn.draw(rng) for _ in range(4000)])
    assert np.median(draws) == pytest.approx(0.004, rel=0.05)
    assert np.std(np.log(draws)) == pytest.approx(np.log(1.5), rel=0.05)
    clipped = ParamDistribution("normal", 0.5, 1.0, lo=0.0, hi=1.0)
    values = [clipped.draw(rng) for _ in range(200)]
    assert min(values) == 0.0 and max(values) == 1.0


def test_cohort_draw_is_independent_of_key_order():
    a = Cohort.parse({"x": {"kind": "normal", "a": 0, "b": 1}, "y": 2.0})
    b = Cohort.parse({"y": 2.0, "x": {"kind": "normal", "a": 0, "b": 1}})
    assert a.draw(np.random.default_rng(3)) == b.draw(np.random.default_rng(3))


@pytest.mark.parametrize(
    "spec",
    [
        "text",
        {"kind": "beta", "a": 1},
        {"kind": "normal"},
        {"kind": "lognormal", "a": -1},
        {"a": 1, "colour": 2},
        {"kind": "uniform", "a": 2, "b": 1},
    ],
)
def test_bad_distributions_are_refused_with_the_parameter_named(spec):
    with pytest.raises(ValueError, match="p:"):
        ParamDistribution.parse("p", spec)


def test_impairment_terms():
    imp = Impairment(force_limit=0.5, spasticity=2.0, catch_speed=0.1, slowness=2.0)
    assert imp.limit(1.0, strength=0.3) == pytest.approx(0.15)
    assert imp.limit(-1.0, strength=0.3) == pytest.approx(-0.15)
    assert imp.resistance(0.05) == 0.0
    assert imp.resistance(0.3) == pytest.approx(-0.4)
    assert imp.resistance(-0.3) == pytest.approx(0.4)
    assert imp.time_constant(0.1) == pytest.approx(0.2)
    assert Impairment.from_dict(imp.to_dict()) == imp
    assert not Impairment().impaired and imp.impaired
    with pytest.raises(ValueError):
        Impairment(force_limit=0.0)
    with pytest.raises(ValueError):
        Impairment.from_dict({"strength": 1})


def test_calibration_subjects_are_never_a_studys_subjects():
    """A calibration cohort (levels.human.calibration_seeds) draws from a stream no shipped
    study's subject gets: subject i of group g has SeedSequence(seed, spawn_key=(g, i))."""
    import tomllib
    from pathlib import Path

    import numpy as np

    from levels.human import calibration_seeds

    cal = calibration_seeds(64)
    assert len(set(cal)) == 64 and cal == calibration_seeds(64)  # distinct, reproducible
    specs = sorted((Path(__file__).resolve().parents[2] / "assets" / "studies").glob("*.toml"))
    assert specs
    for path in specs:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
        seed = data["study"]["seed"]
        for g in range(len(data.get("groups", [])) or 1):
            for i in range(64):
                ss = np.random.SeedSequence(seed, spawn_key=(g, i))
                assert int(ss.generate_state(1, dtype=np.uint64)[0] >> 1) not in cal, path.name
