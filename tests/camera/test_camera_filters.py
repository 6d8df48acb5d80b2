"""The One Euro filter (Casiez et al. 2012): golden values and properties."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from devices.base import quat_to_rotvec, rotvec_to_quat
from devices.camera.filters import (
    OneEuroParams,
    OneEuroRotation,
    OneEuroVector,
    slerp,
    smoothing_factor,
)

# hand-computed from the paper's equations, T_e = 0.1 s:
# alpha(1 Hz) = 1 / (1 + (1 / 2 pi) / 0.1) = 0.385869545
ALPHA_1HZ = 0.385869545


def test_smoothing_factor_golden() -> None:
    assert smoothing_factor(1.0, 0.1) == pytest.approx(ALPHA_1HZ, abs=1e-9)
    # f_c -> infinity: alpha -> 1 (no smoothing); f_c -> 0: alpha -> 0
    assert smoothing_factor(1e9, 0.1) == pytest.approx(1.0, abs=1e-8)
    assert smoothing_factor(1e-9, 0.1) == pytest.approx(0.0, abs=1e-8)


def test_beta_zero_is_a_first_order_low_pass() -> None:
    """beta = 0: X_hat_n = 1 - (1 - alpha)^n for a unit step (0.385870, 0.622844)."""
    f = OneEuroVector(OneEuroParams(min_cutoff=1.0, beta=0.0, d_cutoff=1.0))
    assert f(0.0, [0.0])[0] == 0.0  # the first sample passes
    assert f(0.1, [1.0])[0] == pytest.approx(0.385869545, abs=1e-8)
    assert f(0.2, [1.0])[0] == pytest.approx(0.622843784, abs=1e-8)


def test_speed_opens_the_cutoff_golden() -> None:
    """beta = 0.5, unit step at T_e = 0.1 s:
    dX = 10, dX_hat = alpha(1 Hz) * 10 = 3.858695, f_c = 1 + 0.5 * 3.858695 = 2.929348 Hz,
    X_hat_1 = alpha(2.929348 Hz) = 0.647957; then dX = (1 - 0.647957) / 0.1 = 3.520428,
    dX_hat = 0.385870 * 3.520428 + 0.614130 * 3.858695 = 3.728168, f_c = 2.864084 Hz,
    X_hat_2 = 0.647957 + alpha(2.864084) * 0.352043 = 0.874251."""
    f = OneEuroVector(OneEuroParams(min_cutoff=1.0, beta=0.5, d_cutoff=1.0))
    f(0.0, [0.0])
    assert f(0.1, [1.0])[0] == pytest.approx(0.647957170, abs=1e-8)
    assert f.cutoff == pytest.approx(2.929347725, abs=1e-8)
    assert f(0.2, [1.0])[0] == pytest.approx(0.874250531, abs=1e-8)
    assert f.cutoff == pytest.approx(2.864084230, abs=1e-8)


def test_vector_cutoff_is_shared_from_the_speed_norm() -> None:
    """A move along (3, 4) is filtered like a move of length 5 along one axis."""
    p = OneEuroParams(1.0, 0.5, 1.0)
    f2, f1 = OneEuroVector(p), OneEuroVector(p)
    f2(0.0, [0.0, 0.0])
    f1(0.0, [0.0])
    for k in range(1, 6):
        a = f2(0.1 * k, [3.0 * k, 4.0 * k])
        b = f1(0.1 * k, [5.0 * k])
        assert a == pytest.approx(np.array([3.0, 4.0]) * b[0] / 5.0, rel=1e-12)


@given(
    st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=30),
    st.floats(0.1, 10.0),
    st.floats(0.0, 2.0),
)
def test_output_stays_within_the_inputs(xs: list[float], fmin: float, beta: float) -> None:
    """Each step is a convex combination of the new sample and the old estimate."""
    f = OneEuroVector(OneEuroParams(fmin, beta, 1.0))
    for i, x in enumerate(xs):
        y = f(i / 30.0, [x])[0]
        assert min(xs[: i + 1]) - 1e-9 <= y <= max(xs[: i + 1]) + 1e-9


def test_a_constant_signal_is_left_alone_and_a_restart_passes_through() -> None:
    f = OneEuroVector(OneEuroParams(1.0, 0.1))
    for k in range(10):
        assert f(k / 30.0, [5.0, -2.0, 7.0]) == pytest.approx([5.0, -2.0, 7.0])
    # time not moving forward restarts: the sample passes unchanged
    assert f(0.0, [1.0, 1.0, 1.0]) == pytest.approx([1.0, 1.0, 1.0])


def test_more_beta_less_lag_on_a_ramp() -> None:
    lags = []
    for beta in (0.0, 0.01, 0.05, 0.2):
        f = OneEuroVector(OneEuroParams(1.0, beta, 1.0))
        for k in range(60):
            y = f(k / 30.0, [200.0 * k / 30.0])[0]  # 200 mm/s
        lags.append(200.0 * 59 / 30.0 - y)
    assert lags == sorted(lags, reverse=True) and lags[-1] < 0.25 * lags[0]


@given(
    st.lists(st.floats(-1.2, 1.2), min_size=2, max_size=25),
    st.floats(0.2, 5.0),
    st.floats(0.0, 3.0),
)
def test_rotation_about_one_axis_filters_like_its_angle(
    angles: list[float], fmin: float, beta: float
) -> None:
    """About a fixed axis, slerp interpolates the angle linearly and the angular speed
    is |dθ|/T_e, so the rotation filter gives exactly the scalar filter of the angle."""
    p = OneEuroParams(fmin, beta, 1.0)
    fr, fs = OneEuroRotation(p), OneEuroVector(p)
    axis = np.array([0.6, 0.0, 0.8])
    for i, a in enumerate(angles):
        t = i / 30.0
        q = fr(t, rotvec_to_quat(axis * a))
        s = fs(t, [a])[0]
        got = quat_to_rotvec(q)
        assert got == pytest.approx(axis * s, abs=1e-7)


def test_rotation_output_is_a_unit_quaternion_and_q_equals_minus_q() -> None:
    f = OneEuroRotation(OneEuroParams(1.0, 1.0))
    g = OneEuroRotation(OneEuroParams(1.0, 1.0))
    rng = np.random.default_rng(0)
    for k in range(30):
        rv = rng.normal(0, 0.8, 3)
        q = rotvec_to_quat(rv)
        a = f(k / 30.0, q)
        b = g(k / 30.0, -q)  # the same rotation
        assert np.linalg.norm(a) == pytest.approx(1.0, abs=1e-12)
        assert abs(float(np.dot(a, b))) == pytest.approx(1.0, abs=1e-9)


def test_slerp_ends_and_midpoint() -> None:
    q0 = rotvec_to_quat([0.0, 0.0, 0.0])
    q1 = rotvec_to_quat([0.0, 0.0, 1.0])
    assert slerp(q0, q1, 0.0) == pytest.approx(q0)
    assert slerp(q0, q1, 1.0) == pytest.approx(q1)
    assert quat_to_rotvec(slerp(q0, q1, 0.5)) == pytest.approx([0.0, 0.0, 0.5])
    assert quat_to_rotvec(slerp(q0, -q1, 0.5)) == pytest.approx([0.0, 0.0, 0.5])  # shortest arc


@pytest.mark.parametrize(
    "kw", [{"min_cutoff": 0.0, "beta": 0.0}, {"min_cutoff": 1.0, "beta": -1.0},
           {"min_cutoff": math.nan, "beta": 0.0}, {"min_cutoff": 1.0, "beta": 0.0, "d_cutoff": 0.0}]
)  # fmt: skip
def test_bad_parameters_are_refused(kw: dict) -> None:
    with pytest.raises(ValueError):
        OneEuroParams(**kw)
