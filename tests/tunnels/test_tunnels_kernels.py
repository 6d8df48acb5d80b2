"""The compiled tunnels kernels against their own Python source (``py_func``).

Compilation must change nothing but speed: the same inputs give the same
floats, bit for bit (sessions record the same bytes with or without the JIT).
The physics itself is checked against the equations in test_tunnels_device.py
and test_tunnels_task_model.py.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from devices.base import Command
from levels.tunnels import kernels as K
from levels.tunnels.config import TunnelsConfig
from levels.tunnels.device import FingerExoSim
from levels.tunnels.learning import torque_task
from levels.tunnels.oscillator import TaskGenerator

DT = 1.0 / 300.0


def _device(noise: float = 0.0) -> FingerExoSim:
    dev = FingerExoSim(sensor_noise=noise)
    dev.open()
    dev.advance(DT)  # packs the constants
    return dev


def _exo_both(dev: FingerExoSim, cmd: np.ndarray, efforts: np.ndarray, noise: np.ndarray):
    st_c, st_p = dev._st.copy(), dev._st.copy()
    for (e0, e1), (z0, z1) in zip(efforts.tolist(), noise.tolist(), strict=True):
        out_c, out_p = np.empty(K.EXO_READING), np.empty(K.EXO_READING)
        ok_c = K.exo_advance(dev._c, cmd, st_c, out_c, e0, e1, z0, z1, 2)
        ok_p = K.exo_advance.py_func(dev._c, cmd, st_p, out_p, e0, e1, z0, z1, 2)
        assert ok_c == ok_p
        assert out_c.tobytes() == out_p.tobytes()
        assert st_c.tobytes() == st_p.tobytes()
    return st_c


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    has_ref=st.booleans(),
    effort=st.floats(0.0, 3.0),
    noise=st.sampled_from([0.0, 0.01]),
)
def test_exoskeleton_kernel_is_its_python_source(seed, has_ref, effort, noise):
    rng = np.random.default_rng(seed)
    dev = _device(noise)
    cmd = np.zeros(K.EXO_CMD)
    cmd[K.C_K0 : K.C_K1 + 1] = rng.uniform(0.0, 6.0, 2)
    cmd[K.C_B0 : K.C_B1 + 1] = rng.uniform(0.0, 0.1, 2)
    cmd[K.C_TA0 : K.C_TA1 + 1] = rng.uniform(-0.6, 0.6, 2)
    cmd[K.C_REF0 : K.C_REF1 + 1] = rng.uniform(-0.5, 2.0, 2)  # beyond the range: clipped
    cmd[K.C_HAS_REF] = 1.0 if has_ref else 0.0
    # large efforts drive the joints into their end stops
    _exo_both(dev, cmd, rng.normal(0.0, effort + 1e-3, (150, 2)), rng.standard_normal((150, 2)))


def test_exoskeleton_kernel_reaches_both_end_stops_like_its_source():
    dev = _device()
    cmd = np.zeros(K.EXO_CMD)
    for push in (5.0, -5.0):
        st_end = _exo_both(dev, cmd, np.full((300, 2), push), np.zeros((300, 2)))
        (lo0, hi0), (lo1, hi1) = dev.params.rom
        # e > 0 extends (loads the SEA positively): the joints pass their lower stops
        if push > 0:
            assert st_end[K.S_Q0] < lo0 and st_end[K.S_Q1] < lo1
        else:
            assert st_end[K.S_Q0] > hi0 and st_end[K.S_Q1] > hi1


def test_exoskeleton_reading_flags_out_of_range_torque_and_nan():
    dev = _device()
    out = np.empty(K.EXO_READING)
    st0 = dev._st.copy()
    big = K.exo_advance(dev._c, dev._cmd, st0.copy(), out, 0.0, 0.0, 0.0, 0.0, 2)
    assert big  # at rest, in range
    st_nan = st0.copy()
    st_nan[K.S_V0] = math.nan
    assert not K.exo_advance(dev._c, dev._cmd, st_nan, out, 0.0, 0.0, 0.0, 0.0, 2)
    c = dev._c.copy()
    c[K.X_RANGE] = 0.0
    st1 = st0.copy()
    K.exo_advance(dev._c, dev._cmd, st1, out, 0.5, 0.5, 0.0, 0.0, 2)
    assert not K.exo_advance(c, dev._cmd, st1, out, 0.5, 0.5, 0.0, 0.0, 2)


def test_device_command_packs_the_held_command():
    dev = _device()
    cmd = Command(
        force=np.array([0.1, -0.2]),
        position=np.array([0.3, 0.4]),
        damping=np.array([0.02, 0.03]),
        stiffness=np.array([1.0, 2.0]),
    )
    dev.command(cmd)
    c = dev._cmd
    assert c[K.C_HAS_REF] == 1.0
    assert c[K.C_REF0 : K.C_REF1 + 1].tolist() == [0.3, 0.4]
    assert c[K.C_K0 : K.C_K1 + 1].tolist() == [1.0, 2.0]
    assert c[K.C_B0 : K.C_B1 + 1].tolist() == [0.02, 0.03]
    assert c[K.C_TA0 : K.C_TA1 + 1].tolist() == [0.1, -0.2]
    dev.command(Command.safe())  # transparent: no target, no stiffness, safe damping
    assert c[K.C_HAS_REF] == 0.0 and c[K.C_K0] == c[K.C_K1] == 0.0
    assert c[K.C_B0] == c[K.C_B1] == dev.profile.safe_damping
    assert c[K.C_TA0] == c[K.C_TA1] == 0.0


def _generators(kappa_y: float = 0.0) -> tuple[TaskGenerator, TaskGenerator]:
    task = torque_task(TunnelsConfig()).torque
    return (
        TaskGenerator(task, mu=2.0, kappa=40.0, kappa_y=kappa_y),
        TaskGenerator(task, mu=2.0, kappa=40.0, kappa_y=kappa_y),
    )


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31), kappa_y=st.sampled_from([0.0, 3.0]))
def test_task_generator_kernels_are_their_python_source(seed, kappa_y):
    rng = np.random.default_rng(seed)
    a, b = _generators(kappa_y)
    meas = np.zeros(2)
    for i in range(400):
        if i % 100 == 0:  # the frequency and amplitude change in steps, as the laws do
            r0 = float(rng.uniform(0.2, 1.0))
            k = float(rng.uniform(1.0, 6.0))
        err = float(rng.uniform(0.0, 0.05))
        coupled = bool(rng.integers(2))
        meas[:] = rng.normal(0.0, 0.3, 2)
        if i == 250:  # a perturbation: the phase must not run backwards
            a._g[K.G_X1] *= -1.0
            b._g[K.G_X1] *= -1.0
        K.task_step(a._g, a._y, a._ym, a._f, r0, k, err, DT, meas, coupled)
        K.task_step.py_func(b._g, b._y, b._ym, b._f, r0, k, err, DT, meas, coupled)
        assert a._g.tobytes() == b._g.tobytes() and a._y.tobytes() == b._y.tobytes()
        h = float(rng.uniform(-1.0, 6.0))
        out_a, out_b = np.empty(2), np.empty(2)
        K.task_preview(a._g, a._ym, a._z, h, out_a)
        K.task_preview.py_func(b._g, b._ym, b._z, h, out_b)
        assert out_a.tobytes() == out_b.tobytes()
    assert 0.0 <= a.phase < 2.0 * math.pi


def test_preview_at_no_horizon_is_the_cycle_shape():
    """On the cycle, y_d(ϕ) = y_m + √r0·z(ϕ) (oscillator.py): the preview at 0 s is that."""
    gen, _ = _generators()
    gen.reset(r0=0.64, k=3.0, phase=1.0)
    m = gen.model
    expect = m.y_m + math.sqrt(0.64) * m.shape(1.0)
    np.testing.assert_allclose(gen.preview(0.0), expect, atol=1e-6)
    np.testing.assert_allclose(gen.preview(0.0), gen.y, rtol=0, atol=1e-15)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    in_run=st.booleans(),
    vis=st.floats(0.0, 1.0),
    gain=st.floats(-1.0, 1.0),
    lim=st.floats(0.05, 0.5),
)
def test_player_kernel_is_its_python_source(seed, in_run, vis, gain, lim):
    """The virtual player's tick, compiled and as Python, on the same inputs: the same
    floats in the state, the delay line, the trial sums and the effort, bit for bit."""
    rng = np.random.default_rng(seed)
    kv = rng.uniform(0.01, 1.0, K.P_CONST)
    kv[K.P_LIM] = lim
    kv[K.P_BREAKDOWN] = 1.0 + rng.uniform(0.0, 2.0)
    nbuf = int(rng.integers(1, 90))
    first = (np.zeros(K.P_STATE), rng.normal(0.0, 0.2, (nbuf, 4)), np.zeros(12))
    state = {"c": first, "p": tuple(a.copy() for a in first)}
    nz = rng.standard_normal(4 * 200)
    bi = 0
    for k in range(200):
        yd = rng.normal(0.0, 0.3, 2).tolist()
        y = rng.normal(0.0, 0.3, 2).tolist()
        tg = rng.normal(0.0, 0.3, 2).tolist()
        outs = {}
        for name, fn in (("c", K.player_act), ("p", K.player_act.py_func)):
            st_, buf, tr = state[name]
            out = np.empty(2)
            done = fn(
                kv, st_, buf, bi, nz, 4 * k, tr, out, yd[0], yd[1], y[0], y[1],
                vis, 1.0 - vis, tg[0], tg[1], in_run, gain, -gain, DT, 0.5,
            )  # fmt: skip
            outs[name] = (bool(done), out.tobytes())
            if done:
                tr[:] = 0.0
        assert outs["c"] == outs["p"]
        for a, b in zip(state["c"], state["p"], strict=True):
            assert a.tobytes() == b.tobytes()
        bi = (bi + 1) % nbuf


def test_player_kernel_by_hand():
    """One tick against the player's equations (P1-P5) evaluated by hand."""
    kv = np.zeros(K.P_CONST)
    kv[K.P_AN], kv[K.P_SN], kv[K.P_AA], kv[K.P_KI_DT], kv[K.P_KP] = 0.5, 1.0, 0.25, 0.1, 0.6
    kv[K.P_LIM], kv[K.P_SIGMA0], kv[K.P_SIGMA_SD] = 1.0, 0.01, 0.1
    kv[K.P_BREAKDOWN], kv[K.P_M0], kv[K.P_M1], kv[K.P_WP] = 2.0, 0.8, 0.9, 0.25
    st_ = np.array([0.05, -0.05, 0.01, 0.0, 0.2, -0.1])
    buf = np.array([[0.3, -0.2, 0.1, -0.1], [9.0, 9.0, 9.0, 9.0]])
    nz = np.array([1.0, -1.0, 0.5, -0.5])
    tr = np.zeros(12)
    out = np.empty(2)
    done = K.player_act(
        kv, st_, buf, 0, nz, 0, tr, out, 0.4, -0.3, 0.35, -0.2, 1.0, 0.5, 0.45, -0.25,
        True, 0.2, 0.0, DT, 2.0,
    )  # fmt: skip
    assert not done
    # the delay line: row 0 now holds this tick's y_d and perceived y (noise 0.01·(1−v)·z)
    assert buf[0].tolist() == [0.4, -0.3, 0.35, -0.2 + 0.01 * 0.5 * -1.0]
    # joint 0: visibility 1 -> weight 1; err = 0.3 - 0.1 = 0.2 (the delayed row)
    err = 1.0 * (0.3 - 0.1)
    integ = 0.05 + 0.1 * err
    sigma = (0.01 + 0.1 * 0.2) * 2.0
    noise = 0.01 + (-0.5 * 0.01 + 1.0 * sigma * 0.5)
    u = 0.2 + 0.25 * (0.8 * 0.45 + 0.6 * err + integ + noise - 0.2)
    assert math.isclose(out[0], u, rel_tol=0, abs_tol=1e-15)
    assert math.isclose(st_[K.PS_I0], integ, abs_tol=1e-15)
    # the trial sums of joint 0 (y_d >= 0): e = 0.4 - 0.35; own share with g = 0.2
    assert math.isclose(tr[1], 0.05, abs_tol=1e-15)
    own0 = 0.8 * 0.4 - 0.8 * (0.35 - 0.2 * 0.4)
    own1 = 1.0 * -0.3 - 1.0 * (-0.2 - 0.0)
    assert math.isclose(tr[5], own0 * own0 + own1 * own1, abs_tol=1e-15)
    assert tr[11] == 1.0 and tr[0] == DT
