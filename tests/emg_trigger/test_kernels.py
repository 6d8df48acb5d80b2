"""The compiled kernels against their own Python source, and the block sample factory.

``py_func`` is the function numba compiled; running both on the same inputs shows
that compilation changes nothing but speed (the physics itself is checked against
hand-worked equations in test_joint_controllers.py and test_emg_simulator.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from adaptation.state import AdaptState
from devices.base import Sample
from devices.emg_kernels import mix_samples
from devices.emg_sim import EmgSimulator, EmgSubject
from levels.emg_trigger.controller import make_controller
from levels.emg_trigger.joint import ExoArm
from levels.emg_trigger.kernels import afsmc_step, joint_step


def test_joint_kernel_matches_its_python_source():
    joint = ExoArm().joints[1]
    rng = np.random.default_rng(1)
    st_c = np.array([0.3 * 100, 2.0, 0.29, 0.02])
    st_p = st_c.copy()
    for _ in range(200):
        tau = float(rng.uniform(-30.0, 30.0))
        ok_c = joint_step(joint._p, joint._amps, joint._phases, st_c, tau, 0.1, 1 / 2400, 4)
        ok_p = joint_step.py_func(joint._p, joint._amps, joint._phases, st_p, tau, 0.1, 1 / 2400, 4)
        assert ok_c and ok_p
    np.testing.assert_allclose(st_c, st_p, rtol=1e-12, atol=1e-15)


def test_joint_kernel_reports_divergence_and_keeps_the_state():
    joint = ExoArm().joints[0]
    st0 = np.array([0.0, 0.0, 0.0, 0.0])
    st1 = st0.copy()
    assert not joint_step(joint._p, joint._amps, joint._phases, st1, math.inf, 0.0, 1e-4, 2)
    np.testing.assert_array_equal(st1, st0)


def test_afsmc_kernel_matches_its_python_source():
    a = make_controller("adaptive", "elbow")
    b = make_controller("adaptive", "elbow")
    rng = np.random.default_rng(2)
    for _ in range(300):
        q, dq, qd, dqd, ddqd = rng.normal(0.0, [0.3, 1.0, 0.3, 1.0, 2.0])
        u_a = a.command(q, dq, qd, dqd, ddqd, 1 / 300)
        u_b = afsmc_step.py_func(
            b._c, b._cq, b._cd, b._theta_f, b._theta_g, b._xi, b._out, q, dq, qd, dqd, ddqd,
            1 / 300,
        )  # fmt: skip
        assert u_a == pytest.approx(u_b, rel=1e-12, abs=1e-12)
    np.testing.assert_allclose(a.theta_f, b.theta_f, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.theta_g, b.theta_g, rtol=1e-12)
    assert a.delta == pytest.approx(b.delta, rel=1e-12)


def test_kernels_take_int_arguments_without_compiling_again():
    c = make_controller("adaptive", "wrist")
    before = len(afsmc_step.signatures)
    c.command(0, 0, 0, 0, 0, 1)  # ints: converted by the explicit signature
    assert len(afsmc_step.signatures) == before == 1


def test_emg_mixing_kernel_matches_its_python_source():
    sim = EmgSimulator(EmgSubject(0.5, 3.6), 1000.0, np.random.default_rng(3))
    sim.generate((0.2, 0.1), 10)  # fills the noise block
    acts = np.ascontiguousarray(np.random.default_rng(4).uniform(0.0, 1.0, (40, 2)))
    fat_c, fat_p = np.array([0.2, 0.6]), np.array([0.2, 0.6])
    out_c, out_p = np.empty((40, 8)), np.empty((40, 8))
    args = (sim._mix_params, sim._channels, sim._blk, 10, acts)
    mix_samples(*args, fat_c, 10, out_c)
    mix_samples.py_func(*args, fat_p, 10, out_p)
    np.testing.assert_allclose(out_c, out_p, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fat_c, fat_p, rtol=1e-12)


finite = st.floats(-1e3, 1e3)
value = st.one_of(finite, st.just(math.nan), st.just(math.inf), st.just(-math.inf))


@settings(max_examples=200, deadline=None)
@given(
    st.integers(1, 6).flatmap(
        lambda n: st.tuples(
            st.lists(st.one_of(finite, st.just(math.nan)), min_size=n, max_size=n),
            st.lists(st.lists(value, min_size=3, max_size=3), min_size=n, max_size=n),
            st.lists(value, min_size=2, max_size=2),
        )
    )
)
def test_emg_block_equals_one_make_per_row(case):
    times, rows, reading = case
    pos = np.array(reading)
    block = Sample.emg_block(times, pos, np.zeros(2), np.zeros(2), np.array(rows))
    one_by_one = [
        Sample.make(t, pos, np.zeros(2), np.zeros(2), emg=row)
        for t, row in zip(times, rows, strict=True)
    ]
    assert len(block) == len(one_by_one)
    for a, b in zip(block, one_by_one, strict=True):
        assert a.equals(b)
        assert not a.emg.flags.writeable and not a.position.flags.writeable


def test_emg_block_copies_its_input_and_checks_shapes():
    rows = np.ones((2, 8))
    pos = np.zeros(2)
    block = Sample.emg_block([0.1, 0.2], pos, pos, pos, rows)
    rows[:] = 5.0
    pos[:] = 7.0
    assert block[0].emg[0] == 1.0 and block[1].position[0] == 0.0
    with pytest.raises(ValueError, match="emg needs shape"):
        Sample.emg_block([0.1], pos, pos, pos, rows)
    with pytest.raises(ValueError, match="same length"):
        Sample.emg_block([0.1, 0.2], pos, np.zeros(3), pos, rows)


def test_a_gain_change_keeps_what_the_afsmc_learnt():
    c = make_controller("adaptive", "elbow")
    rng = np.random.default_rng(5)
    for _ in range(200):
        c.command(*rng.normal(0.0, [0.3, 1.0, 0.3, 1.0, 2.0]), 1 / 300)
    theta_f, theta_g, delta = c.theta_f, c.theta_g, c.delta
    assert np.abs(theta_f).max() > 0.0
    c.retune(k=30.0)
    assert c.config.k == 30.0 and c._c[c._c.size - 1] == c.config.basis.dq_width
    np.testing.assert_array_equal(c.theta_f, theta_f)
    np.testing.assert_array_equal(c.theta_g, theta_g)
    assert c.delta == delta
    c.retune(nominal_inertia=0.3)  # a new initial gain: the learnt weights no longer apply
    assert np.all(c.theta_f == 0.0) and np.allclose(c.theta_g, 1.0 / 0.3)


def test_the_level_retunes_its_controllers_in_place_on_a_gain_change():
    from levels.emg_trigger.config import EmgTriggerConfig
    from levels.emg_trigger.model import EmgTriggerLevel

    level = EmgTriggerLevel(EmgTriggerConfig())
    before = level.controllers
    level._build_controllers(1.3)
    assert level.controllers[0] is before[0] and level.controllers[1] is before[1]
    assert level.controllers[1].config.k == pytest.approx(20.0 * 1.3)
    assert level.controllers[0].config.k == pytest.approx(30.0 * 1.3)
    level.reset(1)  # a new session starts from fresh controllers
    assert level.controllers[0] is not before[0]


def test_ring_check_matches_the_ring_it_keeps():
    from levels.emg_trigger.kernels import ring_check

    rng = np.random.default_rng(6)
    ring = np.zeros((50, 3))
    mirror: list[np.ndarray] = []
    at = 0
    spread, sat = np.zeros(3), np.zeros(3)
    for n in (7, 1, 50, 60, 13):  # shorter than, equal to and longer than the ring
        x = np.ascontiguousarray(rng.normal(0.0, 60.0, (n, 3)))
        at = ring_check(ring, at, x, 100.0, spread, sat)
        mirror.extend(x)
        last = np.array(([np.zeros(3)] * 50 + mirror)[-50:])  # the ring starts at zeros
        assert sorted(map(tuple, ring)) == sorted(map(tuple, last))
        np.testing.assert_array_equal(spread, last.max(axis=0) - last.min(axis=0))
        np.testing.assert_array_equal(sat, (np.abs(last) >= 100.0).mean(axis=0))


def test_the_level_gives_the_same_session_from_blocks_as_from_their_samples():
    from devices.base import SampleBatch
    from levels.base import NO_INPUT
    from levels.emg_trigger.config import CONTROL_HZ, EmgTriggerConfig
    from levels.emg_trigger.device import EmgSimDevice
    from levels.emg_trigger.model import EmgTriggerLevel
    from levels.emg_trigger.player import VirtualEmgPlayer

    def session(as_block: bool):
        cfg = EmgTriggerConfig(calib_reps=1, calib_hold_s=2.0, calib_countdown_s=1.0, cues=3)
        level, dev, player = EmgTriggerLevel(cfg), EmgSimDevice(cfg.emg_rate, seed=3), None
        level.reset(3)
        dev.reseed(np.random.default_rng(3))
        dev.open()
        player = VirtualEmgPlayer(skill=0.9)
        player.reset(np.random.default_rng(4))
        adapt = AdaptState((0.0,), (), (cfg.amplitude, cfg.gain_scale), ())
        out = []
        for _ in range(int(25 * CONTROL_HZ)):
            dev.drive(level.human_effort(NO_INPUT, player.act(level.observation(), 1 / CONTROL_HZ)))
            dev.advance(1 / CONTROL_HZ)
            got = dev.read_batch()
            if as_block and len(got):
                batch = SampleBatch(block=got)
            else:
                samples = tuple(got)
                batch = SampleBatch(samples, samples[-1] if samples else None)
            r = level.step_batch(batch, NO_INPUT, adapt, 1 / CONTROL_HZ)
            out.append((dict(r.outputs), [e.kind for e in r.events]))
        return out, level.metrics()

    assert session(True) == session(False)


@pytest.mark.parametrize("kind", ["adaptive", "pd"])
def test_the_joint_loop_is_controller_then_joint_step_per_control_step(kind):
    """joint_loop == per step: the desired cosine motion, controller.command, the
    torque saturated, joint.step; and the tracking sum over the running movement."""
    from levels.emg_trigger.controller import CosineTrajectory

    arm_a, arm_b = ExoArm(), ExoArm()
    ctrl_a, ctrl_b = make_controller(kind, "elbow"), make_controller(kind, "elbow")
    traj = CosineTrajectory(0.35, 2.0)
    traj.start(1, 0.01)
    acc = np.zeros(2)
    ja, jb = arm_a.joints[1], arm_b.joints[1]
    h, t0, n = 1 / 600, 0.0, 5
    for tick in range(400):  # past the movement's end (π s)
        t = t0 + tick * n * h
        ja.control_loop(ctrl_a, n, h, t, traj.params(), acc)
        for i in range(n):
            q_d, dq_d, ddq_d = traj.sample(t + i * h)
            u = ctrl_b.command(jb.q, jb.dq, q_d, dq_d, ddq_d, h)
            jb.step(u, h)
    assert ja.q == pytest.approx(jb.q, abs=1e-12) and ja.dq == pytest.approx(jb.dq, abs=1e-10)
    assert acc[1] == pytest.approx(math.pi / h, abs=2)  # steps while it ran (2π/ω = π s)
    assert 0.0 < acc[0] / acc[1] < 1e-4
    if kind == "adaptive":
        np.testing.assert_allclose(ctrl_a.theta_f, ctrl_b.theta_f, atol=1e-9)


def test_the_joint_loop_off_gives_no_torque_and_a_diverging_joint_raises():
    arm = ExoArm()
    j = arm.joints[0]
    ctrl = make_controller("adaptive", "wrist")
    u = j.control_loop(ctrl, 5, 1 / 600, 0.0, np.array([0.0, 1.0, 0.3, 2.0]), np.zeros(2), off=True)
    assert u == 0.0 and j.state().applied_torque == 0.0
    j._st[:] = np.nan  # a state gone bad: the loop refuses it, the joint raises
    with pytest.raises(FloatingPointError):
        j.control_loop(ctrl, 5, 1 / 600, 0.0, np.array([0.0, 1.0, 0.3, 2.0]), np.zeros(2))
