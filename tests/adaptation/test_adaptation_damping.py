"""Damping adaptation for mirror training (docs/adaptation.md section 4)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from adaptation.bls import BroadLearningSystem
from adaptation.damping import (
    DampingLaw,
    DampingParams,
    DampingSweepLaw,
    FeatureNormalizer,
    build_training_set,
    fixed_step_delta,
    least_dissimilarity_damping,
    log_interpolation,
    normalize_pair,
    saturate,
    speeds_to_windows,
    sweep_schedule,
    train_damping_model,
)
from adaptation.engine import AdaptationEngine, Performance
from adaptation.state import AdaptState, ChannelSpec, ChannelSpecs

SPECS = ChannelSpecs(
    damping=ChannelSpec(
        ("healthy", "impaired"), (0.001, 0.001), (0.015, 0.015), (0.004, 0.005), "N·s/mm"
    )
)


def perf(h: float, i: float, valid: bool = True) -> Performance:
    return Performance(signals={"speed_healthy": h, "speed_impaired": i}, valid=valid)


def test_fixed_step_golden():
    # eq. 4.2, a vote: 0.0005 * sign(sign(1-0) + sign(3-2) + sign(5-4)) = 0.0005 * sign(3)
    # = 0.0005, one step, not 3 (the source's sign is -1 or +1)
    assert fixed_step_delta([1, 3, 5], [0, 2, 4], 0.0005) == pytest.approx(0.0005)
    # 0.0005 * sign(+1 - 1 - 1) = -0.0005: the majority decides
    assert fixed_step_delta([1, 1, 3], [0, 2, 5], 0.0005) == pytest.approx(-0.0005)
    # 0.0005 * sign(+1 + 0 - 1) = 0: a tie gives no step
    assert fixed_step_delta([1, 2, 3], [0, 2, 5], 0.0005) == 0.0
    with pytest.raises(ValueError):
        fixed_step_delta([1, 2], [1], 0.1)


def test_saturate_golden():
    # eq. 4.3 with limit 0.003
    assert saturate(0.005, 0.003) == 0.003
    assert saturate(-0.01, 0.003) == -0.003
    assert saturate(0.001, 0.003) == 0.001
    assert saturate(math.inf, 0.003) == 0.003
    with pytest.raises(ValueError):
        saturate(math.nan, 0.003)


def test_log_interpolation_golden():
    # eq. 4.5, k_i = 0.005, dk = 0.003, num = 5, c = 1000:
    #   e^5 = 148.4131591, e^8 = 2980.9579870, stride = (2980.9579870 - 148.4131591)/5 = 566.5089656
    #   j = 1: ln(148.4131591 + 566.5089656)/1000 = ln(714.9221247)/1000 = 0.006572174
    #   j = 5: ln(2980.9579870)/1000 = 0.008
    out = log_interpolation(0.005, 0.003, 5)
    assert out[0] == pytest.approx(0.00657217362, rel=1e-9)
    assert out[-1] == 0.008
    ki, dk, c = 0.005, 0.003, 1000.0
    stride = (math.exp(c * (ki + dk)) - math.exp(c * ki)) / 5
    direct = [math.log(math.exp(c * ki) + j * stride) / c for j in range(1, 6)]
    np.testing.assert_allclose(out, direct, rtol=1e-12)
    # a falling step: k_i = 0.008, dk = -0.003, num = 3: stride = (e^5 - e^8)/3 = -944.1816093
    #   j = 1: ln(2980.9579870 - 944.1816093)/1000 = ln(2036.7763777)/1000 = 0.0076191236
    down = log_interpolation(0.008, -0.003, 3)
    assert down[0] == pytest.approx(0.0076191236, rel=1e-8)
    assert down[-1] == pytest.approx(0.005)
    assert np.all(np.diff(down) < 0)
    np.testing.assert_array_equal(log_interpolation(0.004, 0.0, 4), [0.004] * 4)
    # huge c * dk does not overflow
    assert np.isfinite(log_interpolation(0.0, 1.0, 4, c=1000.0)).all()


def test_log_interpolation_bad():
    with pytest.raises(ValueError):
        log_interpolation(math.nan, 0.001, 3)
    with pytest.raises(ValueError):
        log_interpolation(0.001, 0.001, 0)


def test_sweep_schedule_golden():
    # eq. 4.9: (0.015 - 0.001)/0.0002 + 1 = 71 steps of 5 s
    s = sweep_schedule()
    assert s.shape == (71, 2)
    assert tuple(s[0]) == (0.0, 0.001)
    assert tuple(s[1]) == (5.0, 0.0012)
    assert tuple(s[-1]) == (350.0, 0.015)


def test_a_sweep_too_long_for_memory_is_refused_not_allocated():
    # (1 - 0) / 1e-9 + 1 = 10⁹ steps: 16 GB of rows, refused before any is made
    with pytest.raises(ValueError, match="at most 10000"):
        sweep_schedule(0.0, 1.0, 1e-9)
    # the largest allowed: (0.9999 - 0) / 1e-4 + 1 = 10⁴ steps
    assert sweep_schedule(0.0, 0.9999, 1e-4).shape == (10_000, 2)


def test_build_training_set_golden():
    # eq. 4.10: X = X^H - X^I, y = k* - k^I
    x, y = build_training_set([[1, 2, 3], [0, 0, 0]], [[0, 1, 1], [1, 1, 1]], [0.002, 0.01], 0.006)
    np.testing.assert_array_equal(x, [[1, 1, 2], [-1, -1, -1]])
    np.testing.assert_allclose(y, [0.004, -0.004])
    with pytest.raises(ValueError):
        build_training_set([[1, 2, 3]], [[1, 2, 3]], [0.1, 0.2], 0.1)


def test_least_dissimilarity_damping_golden():
    # mean L per level: 0.002 -> (3+1)/2 = 2, 0.004 -> (0.5+0.7)/2 = 0.6, 0.006 -> 0.9
    k = [0.002, 0.002, 0.004, 0.004, 0.006]
    assert least_dissimilarity_damping([3, 1, 0.5, 0.7, 0.9], k) == 0.004


def test_feature_normalizer():
    rng = np.random.default_rng(0)
    f = np.column_stack(
        [rng.gamma(2.0, 30.0, 300), rng.gamma(3.0, 60.0, 300), rng.integers(0, 5, 300)]
    )
    norm = FeatureNormalizer().fit(f)
    z = norm.transform(f)
    np.testing.assert_allclose(z.mean(axis=0), 0.0, atol=1e-9)
    np.testing.assert_allclose(z.std(axis=0), 1.0, atol=1e-9)
    # eq. 4.7 by hand for one value of feature 0
    u = f[5, 0] + 1.0 - f[:, 0].min()
    lam = norm.lam[0]
    b = (u**lam - 1) / lam
    assert z[5, 0] == pytest.approx((b - norm.mean[0]) / norm.std[0])
    again = FeatureNormalizer.from_dict(norm.to_dict())
    np.testing.assert_array_equal(again.transform(f[:3]), norm.transform(f[:3]))
    # single vectors and out-of-fit-range values stay finite
    assert norm.transform(f[0]).shape == (3,)
    assert np.isfinite(norm.transform([-1e6, 1e12, 0.0])).all()
    with pytest.raises(ValueError):
        norm.transform([1.0, math.nan, 0.0])
    with pytest.raises(ValueError):
        FeatureNormalizer.from_dict({"offset": [1.0], "lam": [1.0, 2.0], "mean": [0], "std": [1]})
    with pytest.raises(ValueError):
        FeatureNormalizer.from_dict({"offset": [1.0]})
    with pytest.raises(ValueError):
        FeatureNormalizer.from_dict({"offset": [1.0], "lam": [1.0], "mean": [0.0], "std": [0.0]})
    with pytest.raises(RuntimeError):
        FeatureNormalizer().transform([1.0, 2.0, 3.0])
    # features spanning the float range overflow the shift: refused, not a NaN mean that
    # would fail to load from a saved bundle later
    huge = np.column_stack([np.r_[1e308, -1e308, np.zeros(8)], np.arange(10.0), np.ones(10)])
    bad = FeatureNormalizer()
    with pytest.raises(ValueError, match="too large"):
        bad.fit(huge)
    assert not bad.fitted
    # constant columns do not divide by zero
    const = FeatureNormalizer().fit(np.ones((10, 3)))
    np.testing.assert_array_equal(const.transform(np.ones(3)), 0.0)


def test_normalize_pair_relative_golden():
    # eq. 4.8: scale = max(|H|, |I|) per feature = (1.6, 4, 1)
    xh, xi = normalize_pair((0.8, 2.0, 1), (1.6, 4.0, 1), None)
    np.testing.assert_allclose(xh, [0.5, 0.5, 1.0])
    np.testing.assert_allclose(xi, [1.0, 1.0, 1.0])


def _window(law_or_engine, healthy, impaired, state=None, dt=0.01):
    outs = []
    for h, i in zip(healthy, impaired, strict=True):
        if isinstance(law_or_engine, AdaptationEngine):
            outs.append(law_or_engine.update(perf(h, i), dt))
        else:
            outs.append(law_or_engine.update(state, perf(h, i), dt))
    return outs


def test_damping_law_fixed_step_golden():
    # window 0.05 s at dt 0.01 s = 5 ticks; healthy 0,1,2,1,0 -> (0.8, 2, 1);
    # impaired 0,2,4,2,0 -> (1.6, 4, 1)  (eq. 1.1)
    # relative features (eq. 4.8): xh = (0.5, 0.5, 1), xi = (1, 1, 1)
    # L = 0.25 + 0.25 + 0 = 0.5 (eq. 1.2), not below L_th = 0.5: no decay
    # dk = 0.0005 * sign(1 + 1 + 0) = 0.0005 (eq. 4.2), |dk| <= 0.003 (eq. 4.3)
    # sub-steps (eq. 4.5) from 0.005: stride = (e^5.5 - e^5)/5 = 19.2557546
    #   j=1: ln(148.4131591 + 19.2557546)/1000 = 0.0051219913 ... j=5: 0.0055
    p = DampingParams(window_s=0.05, method="fixed-step", num_substeps=5)
    law = DampingLaw(p)
    eng = AdaptationEngine(SPECS, laws={"damping": law})
    # the first sub-step lands on the decision tick, one more per tick after it
    outs = _window(eng, [0, 1, 2, 1, 0], [0, 2, 4, 2, 0])
    assert all(s.damping == (0.004, 0.005) for s in outs[:4])
    assert law.last_dissimilarity == pytest.approx(0.5)
    entry = law.history[-1]
    assert entry["dk"] == pytest.approx(0.0005) and not entry["decayed"]
    assert entry["features_healthy"] == (pytest.approx(0.8), 2.0, 1)
    outs = outs[4:] + _window(eng, [0, 1, 2, 1, 0], [0, 1, 2, 1, 0])
    got = [s.damping[1] for s in outs]
    np.testing.assert_allclose(
        got, [0.0051219912833, 0.0052307056927, 0.0053287516253, 0.0054180370929, 0.0055, 0.0055]
    )
    assert all(s.damping[0] == 0.004 for s in outs)  # healthy untouched
    # second window had identical sides: L = 0 < 0.5, dk = 0 * decay = 0
    assert law.history[-1]["dissimilarity"] == 0.0
    assert law.history[-1]["dk"] == 0.0
    changes = eng.drain_changes()
    assert len(changes) == 5 and all(c.name == "damping" for c in changes)


def test_damping_law_decay_golden():
    # impaired 1 % faster: xh = (0.990099, 0.990099, 1), xi = (1, 1, 1)
    # L = 2 * 0.00990099^2 = 1.96059e-4 < 0.5 -> dk = 0.0005 * sign(2) * 0.001 = 5e-7 (eq. 4.4)
    p = DampingParams(window_s=0.05, method="fixed-step", num_substeps=1)
    law = DampingLaw(p)
    state = AdaptState(damping=(0.004, 0.005))
    _window(law, [0, 1, 2, 1, 0], [0, 1.01, 2.02, 1.01, 0], state)
    e = law.history[-1]
    assert e["dissimilarity"] == pytest.approx(2 * (1 - 1 / 1.01) ** 2)
    assert e["dk"] == pytest.approx(5e-7) and e["decayed"]


def test_damping_law_bls_saturates_and_clamps():
    # a model predicting a constant +0.01 step: saturated to 0.003 (eq. 4.3), then clamped
    rng = np.random.default_rng(1)
    x = rng.normal(size=(50, 3))
    model = BroadLearningSystem(2, 4, 10, seed=0).fit(x, np.full(50, 0.01))
    # relative features xh = (2/3, 2/3, 1), xi = (1, 1, 1): L = 2/9 = 0.222 (eq. 1.2), above
    # the L_th = 0.1 set here, so no decay (eq. 4.4)
    law = DampingLaw(DampingParams(window_s=0.05, num_substeps=1, threshold=0.1), model=model)
    assert law.method == "bls"
    state = AdaptState(damping=(0.004, 0.014))
    outs = _window(law, [0, 1, 2, 1, 0], [0, 3, 2, 1, 0], state)
    e = law.history[-1]
    assert e["dk_raw"] == pytest.approx(0.01, rel=1e-3)
    assert e["k_to"] == 0.015  # 0.014 + 0.003 clamped to k_max
    assert outs[-1] == {"damping": (0.004, 0.015)}  # num = 1: applied at once


def test_damping_law_without_model_falls_back():
    law = DampingLaw(DampingParams())
    assert law.method == "fixed-step"
    with pytest.raises(ValueError):
        DampingLaw(DampingParams(), model=BroadLearningSystem())


def test_damping_law_none_and_skips():
    law = DampingLaw(DampingParams(window_s=0.05, method="none"))
    state = AdaptState(damping=(0.004, 0.005))
    outs = _window(law, [0, 1, 2, 1, 0], [0, 9, 2, 9, 0], state)
    assert all(o == {} for o in outs)
    assert law.history[-1]["dk"] == 0.0
    # a window of invalid samples is skipped and logged
    for _ in range(5):
        assert law.update(state, perf(1.0, 1.0, valid=False), 0.01) == {}
    assert law.history[-1]["skipped"]
    with pytest.raises(ValueError, match="healthy, impaired"):
        law.update(AdaptState(damping=(0.004,)), perf(1, 1), 0.01)


speeds = st.floats(allow_nan=True, allow_infinity=True, width=32)


_RNG = np.random.default_rng(8)
_X = _RNG.normal(size=(60, 3))
# a learned step model that asks for big steps (±0.01 N·s/mm) either way
_BIG_STEPS = BroadLearningSystem(2, 4, 10, seed=0).fit(_X, 0.01 * np.sign(_X[:, 0]))


@given(
    st.lists(st.tuples(speeds, speeds, st.booleans()), min_size=0, max_size=60),
    st.sampled_from(["fixed-step", "none", "bls"]),
    st.floats(0.001, 0.015),
)
def test_damping_stays_in_range(ticks, method, k0):
    p = DampingParams(window_s=0.04, method=method, fixed_step=0.003, num_substeps=3)
    law = DampingLaw(p, model=_BIG_STEPS if method == "bls" else None)
    # the law's own clamp (eq. 4.6), not only the engine's: check its planned values too
    specs = ChannelSpecs(
        damping=ChannelSpec(("h", "i"), (0.001, 0.001), (0.015, 0.015), (0.004, k0))
    )
    eng = AdaptationEngine(specs, laws={"damping": law})
    for h, i, ok in ticks:
        st_ = eng.update(perf(h, i, ok), 0.01)
        assert all(math.isfinite(v) and 0.001 <= v <= 0.015 for v in st_.damping)
    for e in law.history:
        if "dissimilarity" in e:
            assert math.isfinite(e["dissimilarity"]) and math.isfinite(e["dk"])
            assert 0.001 <= e["k_to"] <= 0.015 and abs(e["dk"]) <= 0.003 + 1e-15
    assert all(0.001 <= k <= 0.015 for _, k in law._plan)


def _bump(fs: float, n: int) -> np.ndarray:
    t = np.arange(n) / fs
    return np.sin(np.pi * t / t[-1]) ** 2


def test_sweep_train_and_closed_loop_converges():
    # synthetic plant: impaired speed amplitude falls with its damping, A(k) = 150 - 8000 k mm/s;
    # healthy amplitude 100 mm/s -> the sides match at k* = 50/8000 = 0.00625 N·s/mm
    fs, dt = 100.0, 0.01
    rng = np.random.default_rng(4)
    sched = sweep_schedule(0.001, 0.015, 0.0005, hold_s=1.0)
    sweep = DampingSweepLaw(sched, window_s=0.3)
    state = AdaptState(damping=(0.004, 0.001))
    shape = _bump(fs, 30)
    i = 0
    while not sweep.done:
        k = state.damping[1]
        h = 100 * shape[i % 30] + rng.normal(0, 0.5)
        m = (150 - 8000 * k) * shape[i % 30] + rng.normal(0, 0.5)
        out = sweep.update(state, perf(abs(h), abs(m)), dt)
        if out:
            state = state.with_channel("damping", out["damping"])
        i += 1
    fh, fi, k = sweep.arrays()
    assert len(k) == 3 * len(sched)  # 3 full 0.3 s windows per 1 s hold
    trained = train_damping_model(fh, fi, k, seed=0)
    assert trained.k_star == pytest.approx(0.00625, abs=0.0006)
    law = DampingLaw(
        DampingParams(window_s=0.3, num_substeps=3),
        model=trained.model,
        normalizer=trained.normalizer,
    )
    for k_start in (0.0015, 0.013):
        state = AdaptState(damping=(0.004, k_start))
        for j in range(30 * 20):
            k = state.damping[1]
            h = 100 * shape[j % 30]
            m = (150 - 8000 * k) * shape[j % 30]
            out = law.update(state, perf(h, m), dt)
            if out:
                state = state.with_channel("damping", out["damping"])
        assert state.damping[1] == pytest.approx(0.00625, abs=0.0012)


def test_sweep_law_schedule_and_validation():
    sched = np.array([[0.0, 0.002], [0.2, 0.004]])
    law = DampingSweepLaw(sched, window_s=0.05)
    state = AdaptState(damping=(0.004, 0.001))
    outs = []
    for j in range(45):
        outs.append(law.update(state, perf(1.0 + (j % 3), 2.0), 0.01))
        if outs[-1]:
            state = state.with_channel("damping", outs[-1]["damping"])
    assert outs[0] == {"damping": (0.004, 0.002)}
    assert outs[20] == {"damping": (0.004, 0.004)}
    assert law.done
    fh, fi, k = law.arrays()
    np.testing.assert_array_equal(k, [0.002] * 3 + [0.004] * 3)
    with pytest.raises(ValueError):
        DampingSweepLaw(np.array([[1.0, 0.002], [0.5, 0.004]]))


def test_sweep_labels_the_damping_the_handle_really_had():
    # a therapist pin during the sweep: windows are labelled with the pinned damping, and
    # the window the pin cut into is dropped (it used to be labelled with the schedule's k)
    sched = np.array([[0.0, 0.002], [0.4, 0.004]])
    law = DampingSweepLaw(sched, window_s=0.05)
    eng = AdaptationEngine(SPECS, laws={"damping": law})
    for j in range(80):
        if j == 12:
            eng.pin("damping", (0.004, 0.01))
        if j == 30:
            eng.unpin("damping")
        eng.update(perf(1.0 + (j % 3), 2.0), 0.01)
    _, _, k = law.arrays()
    # hold 1 (ticks 0-39, k = 0.002 from tick 1): windows 1-5, 6-10 at 0.002; the pin at
    # tick 12 cuts 11-15, so 12-16, 17-21, 22-26 at 0.01; the unpin at tick 30 cuts 27-31
    # and the law restores 0.002 from tick 31: 31-35 (36-39 is cut by the next hold).
    # hold 2 (ticks 40-79, 0.004 from tick 41): 7 windows.
    np.testing.assert_array_equal(k, [0.002] * 2 + [0.01] * 3 + [0.002] + [0.004] * 7)
    assert eng.state.damping == (0.004, 0.004)


def test_speeds_to_windows():
    w = speeds_to_windows([0, 1, 2, 1, 0, 0, 2, 4, 2, 0, 7], 100.0, 0.05)
    assert len(w) == 2
    assert w[1] == (pytest.approx(1.6), 4.0, 1)


@given(st.floats(0.0, 0.02), st.floats(-0.02, 0.02), st.integers(1, 50))
def test_log_interpolation_monotonic_between_ends(k_i, dk, num):
    out = log_interpolation(k_i, dk, num)
    assert out.shape == (num,)
    assert out[-1] == pytest.approx(k_i + dk, abs=1e-15)
    lo, hi = min(k_i, k_i + dk), max(k_i, k_i + dk)
    assert np.all(out >= lo - 1e-15) and np.all(out <= hi + 1e-15)
    d = np.diff(np.concatenate([[k_i], out]))
    assert np.all(d * np.sign(dk) >= -1e-15)
