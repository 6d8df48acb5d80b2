"""Golden values and properties of adaptation.performance (docs/adaptation.md section 1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from adaptation.performance import (
    SteadyHandBounds,
    dissimilarity,
    kinematic_features,
    normalized_metric,
    repetition_performance,
    sparc,
)

floats_any = st.floats(allow_nan=True, allow_infinity=True, width=64)


def test_kinematic_features_golden():
    # eq. 1.1: |v| = 0,1,3,1,0,2,2,0,0.1,0.2,0.1  (sum 9.4, n = 11)
    # mean = 9.4 / 11 = 0.854545...; interior maxima: 3 (i=2), plateau 2,2 (once), 0.2 (i=9)
    # max peak = max|v| = 3; counted peaks > 0.1·3 = 0.3: {3, 2} -> 2
    v = np.array([0, 1, 3, 1, 0, 2, 2, 0, 0.1, 0.2, 0.1])
    mean, peak, n = kinematic_features(v, 100.0)
    assert mean == pytest.approx(9.4 / 11)
    assert peak == 3.0
    assert n == 2


def test_kinematic_features_signed_and_monotonic():
    # signed velocity is taken as |v|; eq. 1.1 for -1,-2,-1: mean 4/3, one peak of 2
    assert kinematic_features(np.array([-1.0, -2.0, -1.0]), 10.0) == (
        pytest.approx(4 / 3),
        2.0,
        1,
    )
    # a monotonic ramp has no interior maximum: peak = max |v| = 3 (at the edge), no peaks
    assert kinematic_features(np.array([1.0, 2.0, 3.0]), 10.0) == (2.0, 3.0, 0)
    # a rising plateau is not a peak: 1,2,2,3 -> none interior
    assert kinematic_features(np.array([1.0, 2.0, 2.0, 3.0]), 10.0)[2] == 0


def test_kinematic_features_two_bumps():
    fs = 240.0
    t = np.arange(0, 1, 1 / fs)
    v = 100 * np.sin(2 * np.pi * 2 * t) ** 2  # four half-waves of sin(4πt)... peaks at 4 places
    mean, peak, n = kinematic_features(v, fs)
    assert mean == pytest.approx(50.0, rel=1e-3)
    assert peak == pytest.approx(100.0, rel=1e-3)
    assert n == 4


@pytest.mark.parametrize("bad", [[], [1.0, math.nan], [math.inf, 1.0, 2.0]])
def test_kinematic_features_bad(bad):
    with pytest.raises(ValueError):
        kinematic_features(np.array(bad), 100.0)


def test_kinematic_features_bad_fs():
    with pytest.raises(ValueError):
        kinematic_features(np.ones(3), 0.0)
    with pytest.raises(ValueError):
        kinematic_features(np.ones(3), math.nan)


def test_dissimilarity_golden():
    # eq. 1.2: (1-0)^2 + (2-4)^2 + (-1-(-1))^2 = 1 + 4 + 0 = 5
    assert dissimilarity([1.0, 2.0, -1.0], [0.0, 4.0, -1.0]) == 5.0
    assert dissimilarity([0.3], [0.3]) == 0.0


def test_dissimilarity_bad():
    with pytest.raises(ValueError):
        dissimilarity([1.0, 2.0], [1.0])
    with pytest.raises(ValueError):
        dissimilarity([], [])
    with pytest.raises(ValueError):
        dissimilarity([math.nan], [1.0])
    # (1.4e154)^2 overflows: not normalized features, a clear error rather than inf
    with pytest.raises(ValueError, match="overflows"):
        dissimilarity([0.0, 0.0], [1.4e154, 1.4e154])


def test_sparc_golden():
    # issue golden value: t = arange(-1, 1, 0.01), v = exp(-5 t^2), fs = 100 Hz
    t = np.arange(-1, 1, 0.01)
    assert sparc(np.exp(-5 * t**2), 100.0) == pytest.approx(-1.41403, abs=5e-6)


def test_sparc_scale_free_and_ordering():
    t = np.arange(-1, 1, 0.01)
    v = np.exp(-5 * t**2)
    assert sparc(7.5 * v, 100.0) == pytest.approx(sparc(v, 100.0))
    # a jerky (two-bump) profile is less smooth than one bump
    jerky = v + 0.8 * np.exp(-40 * (t - 0.5) ** 2)
    assert sparc(jerky, 100.0) < sparc(v, 100.0)


def test_sparc_constant_and_bad():
    # a band holding only the 0 Hz bin (fc below the bin spacing) has arc length 0
    assert sparc(np.ones(50), 100.0, fc=0.01) == 0.0
    # zero padding turns a constant into a box: finite and not smooth
    assert -10.0 < sparc(np.ones(50), 100.0) < -1.0
    with pytest.raises(ValueError):
        sparc(np.zeros(10), 100.0)
    with pytest.raises(ValueError):
        sparc(np.array([]), 100.0)
    with pytest.raises(ValueError):
        sparc(np.array([1.0, math.nan]), 100.0)
    with pytest.raises(ValueError):
        sparc(np.ones(5), 100.0, amp_th=0.0)


def test_sparc_fc_above_nyquist_uses_full_spectrum():
    t = np.arange(-1, 1, 0.01)
    v = np.exp(-5 * t**2)
    assert math.isfinite(sparc(v, 100.0, fc=80.0))


def test_normalized_metric_golden():
    # eq. 1.4: x* = sat(0, (2.4 - 1.7)/(2.4 - 1.0), 1) = 0.7/1.4 = 0.5
    assert normalized_metric(1.7, 1.0, 2.4) == pytest.approx(0.5)
    assert normalized_metric(0.5, 1.0, 2.4) == 1.0  # better than best saturates
    assert normalized_metric(3.0, 1.0, 2.4) == 0.0
    # larger-is-better: best 10, worst 0, x = 2.5 -> (0 - 2.5)/(0 - 10) = 0.25
    assert normalized_metric(2.5, 10.0, 0.0) == pytest.approx(0.25)
    assert normalized_metric(math.inf, 1.0, 2.4) == 0.0
    assert normalized_metric(-math.inf, 1.0, 2.4) == 1.0
    assert normalized_metric(math.inf, 10.0, 0.0) == 1.0


def test_normalized_metric_bad():
    with pytest.raises(ValueError):
        normalized_metric(math.nan, 1.0, 2.0)
    with pytest.raises(ValueError):
        normalized_metric(1.0, 2.0, 2.0)
    with pytest.raises(ValueError):
        normalized_metric(1.0, math.inf, 2.0)


def test_repetition_performance_golden():
    # eq. 1.5 with the default bounds:
    #   translation (2.4 - 1.7)/(2.4 - 1.0) = 0.5
    #   rotation    (57 - 38.5)/(57 - 20)   = 18.5/37 = 0.5
    #   time        (121 - 54)/(121 - 54)   = 1.0  (x = 54 s, the best)
    #   mean = (0.5 + 0.5 + 1.0)/3 = 2/3
    assert repetition_performance(1.7, 38.5, 54.0) == pytest.approx(2 / 3)
    b = SteadyHandBounds()
    assert b.rotation_rmse == (20.0, 57.0)  # smaller is better


@given(st.lists(floats_any, max_size=30), st.floats(allow_nan=True, allow_infinity=True))
def test_kinematic_features_never_nan(values, fs):
    try:
        mean, peak, n = kinematic_features(np.array(values, dtype=float), fs)
    except ValueError:
        return
    assert math.isfinite(mean) and math.isfinite(peak) and n >= 0
    assert 0 <= mean <= peak * (1 + 1e-12)
    assert n <= len(values)


@given(st.lists(floats_any, min_size=0, max_size=64))
def test_sparc_never_nan(values):
    try:
        s = sparc(np.array(values), 100.0)
    except ValueError:
        return
    assert math.isfinite(s) and s <= 0.0


@given(st.lists(st.floats(0.0, 1.7e308), min_size=1, max_size=64))
def test_sparc_of_any_nonnegative_speed_is_finite(values):
    # a speed (|v| ≥ 0) has its largest spectral component at 0 Hz, inside the band:
    # SPARC raises only for an all-zero profile
    v = np.array(values)
    if not v.any():
        with pytest.raises(ValueError, match="zero"):
            sparc(v, 100.0)
        return
    s = sparc(v, 100.0)
    assert math.isfinite(s) and s <= 0.0


def test_sparc_signed_velocity_above_fc_is_a_clear_error():
    # a signed 30 Hz oscillation has no magnitude >= 0.05 up to fc = 10 Hz; this used to be
    # an IndexError from an empty band
    v = np.sin(2 * np.pi * 30 * np.arange(100) / 100)
    with pytest.raises(ValueError, match="signed velocity"):
        sparc(v, 100.0)
    with pytest.raises(ValueError, match="amp_th"):
        sparc(np.array([1.0, -1.0] * 20), 100.0)


def test_huge_speeds_do_not_overflow():
    # SPARC is scale free and the features scale linearly, up to the float limit
    t = np.arange(-1, 1, 0.01)
    v = np.exp(-5 * t**2)
    assert sparc(1e308 * v, 100.0) == pytest.approx(-1.41403, abs=5e-6)
    mean, peak, n = kinematic_features(np.full(8, 1e308), 100.0)
    assert (mean, peak, n) == (1e308, 1e308, 0)
    m1, p1, n1 = kinematic_features(1e300 * v, 100.0)
    m0, p0, n0 = kinematic_features(v, 100.0)
    assert m1 == pytest.approx(1e300 * m0) and p1 == pytest.approx(1e300 * p0) and n1 == n0


@given(floats_any, floats_any, floats_any)
def test_normalized_metric_in_unit_interval(x, best, worst):
    try:
        v = normalized_metric(x, best, worst)
    except ValueError:
        return
    assert 0.0 <= v <= 1.0


def _sparc_full_fft(v: np.ndarray, fs: float, padlevel=4, fc=10.0, amp_th=0.05) -> float:
    # eq. 1.3 written out with the full two-sided spectrum, as in the paper's listing
    nfft = int(2 ** (np.ceil(np.log2(len(v))) + padlevel))
    f = np.arange(0, fs, fs / nfft)
    mag = np.abs(np.fft.fft(v, nfft))
    mag = mag / mag.max()
    sel = f <= fc
    f, mag = f[sel], mag[sel]
    idx = np.nonzero(mag >= amp_th)[0]
    f, mag = f[idx[0] : idx[-1] + 1], mag[idx[0] : idx[-1] + 1]
    return -float(np.sum(np.sqrt((np.diff(f) / (f[-1] - f[0])) ** 2 + np.diff(mag) ** 2)))


def test_sparc_matches_two_sided_listing():
    rng = np.random.default_rng(2)
    for n in (37, 100, 240):
        v = np.abs(np.cumsum(rng.normal(size=n))) + 0.1
        assert sparc(v, 100.0) == pytest.approx(_sparc_full_fft(v, 100.0), rel=1e-12)
        assert sparc(v, 240.0, padlevel=2, fc=5.0, amp_th=0.1) == pytest.approx(
            _sparc_full_fft(v, 240.0, 2, 5.0, 0.1), rel=1e-12
        )
