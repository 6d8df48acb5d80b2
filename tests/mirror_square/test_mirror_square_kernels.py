"""The compiled mirror-square kernels against their own Python source (``py_func``).

Compilation must change nothing but speed: the same inputs give the same
floats, bit for bit. The physics and the game rules are checked against the
equations in test_device.py and test_model.py; here also the compiled path
geometry against geometry.py and the handles' end stops.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from levels.mirror_square import geometry
from levels.mirror_square import kernels as K
from levels.mirror_square.device import MirrorHandlesDevice

DT = 1.0 / 240
coord = st.floats(-0.3, 0.3, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(x=coord, y=coord, a=st.floats(0.025, 0.2))
def test_compiled_progress_is_geometry_progress(x, y, a):
    assert K.progress(x, y, a) == geometry.progress(x, y, a)
    assert K.progress.py_func(x, y, a) == geometry.progress(x, y, a)


@settings(max_examples=300, deadline=None)
@given(ds=st.floats(-2.0, 2.0, allow_nan=False), length=st.floats(0.2, 1.6))
def test_compiled_wrap_delta_is_geometry_wrap_delta(ds, length):
    assert K.wrap_delta(ds, length) == geometry.wrap_delta(ds, length)


def test_progress_on_the_square_is_the_arc_length():
    """Points of the clockwise path at arc length s give back s (geometry.point_at)."""
    a = 0.1
    for s in np.linspace(0.0, 8 * a, 41)[:-1]:
        x, y = geometry.point_at(float(s), a)
        assert K.progress(x, y, a) == np.float64(s) or abs(K.progress(x, y, a) - s) < 1e-12


def _both(fn, *arrays_then_scalars, n_arrays: int):
    a = [np.array(v, dtype=float) for v in arrays_then_scalars[:n_arrays]]
    b = [v.copy() for v in a]
    rest = arrays_then_scalars[n_arrays:]
    ra = fn(*a, *rest)
    rb = fn.py_func(*b, *rest)
    assert ra == rb
    for x, y in zip(a, b, strict=True):
        assert x.tobytes() == y.tobytes()
    return a, ra


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**31), push=st.floats(0.0, 20.0))
def test_handles_kernel_is_its_python_source(seed, push):
    rng = np.random.default_rng(seed)
    k = rng.uniform(1.0, 15.0, 4)  # N·s/m
    decay = np.exp(-k * DT / 0.5)
    gain = (1.0 - decay) / k
    st_ = np.concatenate((rng.uniform(-0.2, 0.2, 4), rng.normal(0.0, 0.2, 4)))
    for _ in range(100):
        force = rng.normal(0.0, push + 0.1, 4)  # strong pushes reach the end stops
        (_, _, _, st_), _ = _both(K.handles_advance, decay, gain, force, st_, 0.2, DT, n_arrays=4)
        assert np.all(np.abs(st_[:4]) <= 0.2)
        out = np.empty(12)
        (_, _, out), ok = _both(K.handles_reading, st_, force, out, n_arrays=3)
        assert ok and out[:8].tolist() == st_.tolist() and out[8:].tolist() == force.tolist()


def test_handles_turn_negative_zero_into_zero_as_the_free_body_step_did():
    st_ = np.array([-0.0, 0.0, 0.0, 0.0, -0.0, -0.0, 0.0, 0.0])
    K.handles_advance(np.ones(4), np.zeros(4), np.zeros(4), st_, 0.2, DT)
    assert all(math.copysign(1.0, v) == 1.0 for v in st_.tolist())


def test_handle_at_the_end_stop_stays_there_with_no_outward_velocity():
    dev = MirrorHandlesDevice(damping=0.001, workspace_m=0.2, start=(0.19, 0.0, -0.19, 0.0))
    dev.open()
    dev.drive(np.array([5.0, 0.0, -5.0, 0.0]))
    for _ in range(240):
        dev.advance(DT)
    s = dev.read()
    assert s.position.tolist()[0] == 0.2 and s.position.tolist()[2] == -0.2
    assert s.velocity.tolist()[0] == 0.0 and s.velocity.tolist()[2] == 0.0
    dev.drive(np.array([-5.0, 0.0, 5.0, 0.0]))  # pulling back leaves the stop at once
    dev.advance(DT)
    assert dev.read().position[0] < 0.2 and dev.read().position[2] > -0.2


def test_reading_flags_a_non_finite_force():
    out = np.empty(12)
    assert not K.handles_reading(np.zeros(8), np.array([0.0, math.inf, 0.0, 0.0]), out)
    assert not K.handles_reading(np.array([math.nan] + [0.0] * 7), np.zeros(4), out)


def _features_state(a: float = 0.1, lp: bool = True) -> np.ndarray:
    m = np.zeros(K.FEATURES)
    m[K.F_A], m[K.F_TOL] = a, 10.0
    m[K.F_LP_ON], m[K.F_LP_A] = (1.0 if lp else 0.0), 1.0 - math.exp(-2 * math.pi * 8.0 * DT)
    m[K.F_S_H] = geometry.progress(-a, -a, a)
    m[K.F_S_I] = geometry.progress(-a, -a, a)
    return m


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31), lp=st.booleans())
def test_features_kernel_is_its_python_source(seed, lp):
    rng = np.random.default_rng(seed)
    m = _features_state(lp=lp)
    s = 0.0
    for _ in range(600):
        s += float(rng.uniform(0.0, 0.004))  # round the square, with noise around the path
        hx, hy = geometry.point_at(s, 0.1)
        ix, iy = geometry.point_at(s + float(rng.normal(0.0, 0.01)), 0.1)
        v_f = (*rng.normal(0.0, 0.1, 4).tolist(), *rng.normal(0.0, 2.0, 4).tolist())
        (m,), _ = _both(K.features_step, m, hx, hy, -ix, iy, *v_f, DT, n_arrays=1)
    assert m[K.F_STROKE_H] >= 4  # the run passed corners: strokes and laps were counted


def test_features_by_hand():
    """Speeds ‖v‖·1000 mm/s, mirror error ‖(−x_I − x_H, y_I − y_H)‖ mm, force difference."""
    m = _features_state(lp=False)
    K.features_step(m, 0.01, 0.02, -0.013, 0.026, 0.03, 0.04, 0.0, 0.05, 3.0, 4.0, 0.0, 1.0, DT)
    assert m[K.F_SPEED_H] == 50.0 and m[K.F_SPEED_I] == 50.0
    assert m[K.F_ERR] == math.sqrt((0.013 - 0.01) ** 2 + (0.026 - 0.02) ** 2) * 1000.0
    assert m[K.F_SUM_FDIFF] == 4.0
    assert m[K.F_IN_SYM] == 1.0 and m[K.F_TIS] == DT


def test_a_lap_of_both_hands_sets_its_bits_once():
    a = 0.1
    m = _features_state(a, lp=False)
    seen = 0
    laps = 0
    for s in np.linspace(0.0, 8 * a + 0.01, 801)[1:]:
        hx, hy = geometry.point_at(float(s), a)
        bits = K.features_step(m, hx, hy, -hx, hy, 0, 0, 0, 0, 0, 0, 0, 0, DT)
        seen |= bits
        laps += bool(bits & K.NEW_LAP_H)
    assert laps == 1 and m[K.F_LAPS_H] == m[K.F_LAPS_I] == 1 and m[K.F_STROKE_H] == 4
    assert seen == K.NEW_STROKE_H | K.NEW_STROKE_I | K.NEW_LAP_H | K.NEW_LAP_I
