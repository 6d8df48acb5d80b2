"""Simulated SEA finger exoskeleton: (D1)-(D5) and the three assistance invariants."""

from __future__ import annotations

import math

import numpy as np
import pytest

from devices.base import Command, DeviceStatus, SimulatedDevice
from devices.safety import SafetyLimits
from game.runtime.loop import ManualClock
from levels.tunnels.device import PROFILE, FingerExoParams, FingerExoSim

DT = 1.0 / 600.0
P = FingerExoParams()
REST = np.array(P.rest)
K = np.full(2, 4.0)
B = np.full(2, 0.04)


def yd_of(t: float) -> np.ndarray:
    """A task-like desired torque per joint, N·m (within what the finger can carry)."""
    return np.array([0.06 + 0.08 * math.sin(2.6 * t), 0.045 + 0.06 * math.sin(2.6 * t - 0.6)])


def simulate(gain: float, effort, seconds: float = 6.0, task=yd_of):
    """Impedance hold about the rest posture plus τ_a = gain·y_d; effort(t, y, yd) -> e."""
    dev = FingerExoSim(sensor_noise=0.0)
    dev.open()
    n = int(seconds / DT)
    ys, yds, es = np.empty((n, 2)), np.empty((n, 2)), np.empty((n, 2))
    y = np.zeros(2)
    for i in range(n):
        t = i * DT
        yd = task(t)
        e = np.asarray(effort(t, y, yd), dtype=float)
        dev.command(Command(force=gain * yd, position=REST, stiffness=K, damping=B))
        dev.drive(e)
        dev.advance(DT)
        y = dev.read().force
        ys[i], yds[i], es[i] = y, yd, e
    keep = slice(n // 3, n)
    return ys[keep], yds[keep], es[keep]


def rms(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(x * x, axis=0))


def test_is_a_simulated_device_with_a_realistic_profile():
    dev = FingerExoSim()
    assert isinstance(dev, SimulatedDevice)
    assert dev.status is DeviceStatus.CLOSED and dev.read() is None
    dev.open()
    dev.advance(DT)
    s = dev.read()
    assert s.valid and s.n_dof == 2 and s.t == pytest.approx(DT)
    assert set(s.extra) == {"motor_mcp", "motor_pip"}
    assert PROFILE.max_force <= 1.0 and PROFILE.max_stiffness <= 6.0
    lo, hi = PROFILE.position_range
    assert lo <= min(r[0] for r in P.rom) and hi >= max(r[1] for r in P.rom)


def test_measured_torque_is_the_sea_formula():
    """(D1): τ = 2·k_j·r_j·(r_m·θ_m − r_j·θ_j) from the state, exactly (no sensor noise)."""
    dev = FingerExoSim(sensor_noise=0.0)
    dev.open()
    for i in range(300):
        dev.command(Command(force=np.array([0.05, -0.02]), position=REST, stiffness=K, damping=B))
        dev.drive(np.array([0.02 * math.sin(i / 30), 0.01]))
        dev.advance(DT)
    s = dev.read()
    for j in range(2):
        want = (
            2
            * P.k_spring[j]
            * P.r_joint[j]
            * (P.r_motor[j] * s.extra[("motor_mcp", "motor_pip")[j]] - P.r_joint[j] * s.position[j])
        )
        assert s.force[j] == pytest.approx(want, rel=1e-12, abs=1e-15)


def test_gain_one_passive_finger_measured_torque_follows_yd():
    y, yd, _ = simulate(1.0, lambda t, y, yd: (0.0, 0.0))
    span = yd.max(axis=0) - yd.min(axis=0)
    assert np.all(rms(y - yd) / span < 0.05)


def test_gain_zero_only_the_subjects_own_torque_is_measured():
    def push(t, y, yd):
        return (0.05 + 0.04 * math.sin(1.3 * t), 0.03 * math.cos(0.9 * t))

    y, yd, e = simulate(0.0, push)
    a = [4.0 / (4.0 + kp) for kp in P.k_passive]  # (D5)
    assert np.all(rms(y - a * e) < 0.003)
    # no trace of y_d: the same effort under a different task gives the same reading
    y2, yd2, _ = simulate(0.0, push, task=lambda t: 2.0 * yd_of(1.7 * t))
    assert not np.allclose(yd, yd2)
    assert np.array_equal(y, y2)
    rest, _, _ = simulate(0.0, lambda t, y, yd: (0.0, 0.0))
    assert np.abs(rest).max() < 1e-6


def _tracking_effort(gain: float) -> np.ndarray:
    """A subject who tracks y_d by integral feedback on the reading; mean |effort| per joint."""
    state = np.zeros(2)

    def controller(t, y, yd):
        state[:] += 40.0 * (yd - y) * DT
        return state.copy()

    y, yd, e = simulate(gain, controller, seconds=8.0)
    assert np.all(rms(y - yd) < 0.01)  # the subject does stay on track
    return np.mean(np.abs(e), axis=0)


def test_negative_gain_makes_the_subject_produce_more_torque():
    e_aug = _tracking_effort(-0.5)
    e_none = _tracking_effort(0.0)
    e_half = _tracking_effort(0.5)
    assert np.all(e_aug > 1.3 * e_none)
    assert np.all(e_half < 0.7 * e_none)


def test_safe_command_is_transparent():
    dev = FingerExoSim(sensor_noise=0.0)
    dev.open()
    for _ in range(600):
        dev.command(Command.safe())
        dev.drive(np.array([-0.03, -0.02]))  # the subject flexes the finger freely
        dev.advance(DT)
    s = dev.read()
    assert np.abs(s.force).max() < 0.01
    assert s.position[0] > P.rest[0] + 0.05


def test_assisted_posture_stays_in_the_range_of_motion():
    dev = FingerExoSim(sensor_noise=0.0)
    dev.open()
    for _ in range(1200):
        dev.command(Command(force=np.array([0.6, -0.6]), position=REST, stiffness=K, damping=B))
        dev.drive(np.zeros(2))
        dev.advance(DT)
    s = dev.read()
    (lo0, hi0), (lo1, hi1) = P.rom
    assert s.valid
    assert lo0 - 0.05 <= s.position[0] <= hi0 + 0.05
    assert lo1 - 0.05 <= s.position[1] <= hi1 + 0.05


def test_sensor_noise_is_seeded_and_non_finite_effort_is_ignored():
    def trace(seed):
        dev = FingerExoSim(sensor_noise=0.002)
        dev.reseed(np.random.default_rng(seed))
        dev.open()
        out = []
        for _ in range(200):
            dev.drive(np.array([np.nan, np.inf]))
            dev.advance(DT)
            out.append(dev.read().force.tolist())
        return np.array(out)

    a, b, c = trace(1), trace(1), trace(2)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.isfinite(a).all() and np.abs(a).max() < 0.02


def test_through_the_safety_wrapper_commands_are_clamped():
    clock = ManualClock()
    dev = FingerExoSim(sensor_noise=0.0)
    safe = SafetyLimits(dev, clock)
    safe.open()
    for _ in range(5):
        clock.advance(DT)
        dev.advance(DT)
        safe.read()
        sent = safe.command(
            Command(force=np.array([5.0, -5.0]), position=REST, stiffness=np.full(2, 50.0))
        )
    assert np.all(np.abs(sent.force) <= PROFILE.max_force_rate * 5 * DT + 1e-12)
    assert np.all(sent.stiffness <= PROFILE.max_stiffness)


def test_feed_forward_motor_offset_is_eq_2_5():
    """(D4): with no impedance the motor leads the joint by θ_m,ff = τ_a / (2 k_j r_j r_m)."""
    from dataclasses import replace

    from adaptation.torque_tracking import feedforward_motor_position

    params = replace(P, inertia=(1e3, 1e3), coupling=0.0, motor_tau=1e-9, motor_speed=1e6)
    dev = FingerExoSim(params=params, sensor_noise=0.0)
    dev.open()
    tau_a = np.array([0.12, -0.07])
    dev.command(Command(force=tau_a, position=REST, stiffness=np.zeros(2), damping=np.zeros(2)))
    dev.drive(np.zeros(2))
    dev.advance(DT)
    for j in range(2):
        lead = dev.theta[j] - P.r_joint[j] * dev.q[j] / P.r_motor[j]
        want = feedforward_motor_position(1.0, tau_a[j], P.k_spring[j], P.r_joint[j], P.r_motor[j])
        assert lead == pytest.approx(want, rel=1e-6)
        assert dev.read().force[j] == pytest.approx(tau_a[j], rel=1e-6)


def test_gain_one_follows_the_learned_task_through_the_level(config):
    """The level's own commands at k_ff = 1 reproduce the pipeline: y ≈ y_d on a passive finger."""
    from adaptation.state import AdaptState
    from levels.base import NO_INPUT
    from levels.tunnels.model import TunnelsLevel

    level = TunnelsLevel(config)
    level.reset(0)
    dev = FingerExoSim(sensor_noise=0.0)
    dev.open()
    state = AdaptState((1.0, level.task.k_demo), (1.0, 1.0), (1.0, 1.0), ())
    err, ref = [], []
    for i in range(int(8.0 / DT)):
        dev.drive(np.zeros(2))
        dev.advance(DT)
        r = level.step(dev.read(), NO_INPUT, state, DT)
        dev.command(level.device_command())
        if i * DT > 2.0 and r.perf.error:  # in a run (the rests carry no error)
            err.append(r.perf.error)
            ref.append(list(level.yd))
    err, ref = np.array(err), np.array(ref)
    assert np.all(rms(err) / (ref.max(axis=0) - ref.min(axis=0)) < 0.05)


def test_readings_beyond_the_sensor_range_are_flagged_and_the_watchdog_pauses():
    """A torque reading beyond ±torque_valid_max is invalid at the source, so the safety
    wrapper counts it and its watchdog acts, instead of the game alone noticing it."""
    from dataclasses import replace

    from levels.tunnels.config import TunnelsConfig

    cfg = replace(TunnelsConfig(), torque_valid_max=0.1)
    clock = ManualClock()
    dev = FingerExoSim(cfg, sensor_noise=0.0)
    assert dev.sensor_range == 0.1
    safe = SafetyLimits(dev, clock)
    safe.open()
    hold = Command(position=REST, stiffness=K, damping=B)
    flags = []
    for i in range(int(0.5 / DT)):
        effort = 0.0 if i < 60 else 0.6  # a push that reads ≈ 0.56 N·m at the SEA
        clock.advance(DT)
        dev.drive(np.array([effort, 0.0]))
        dev.advance(DT)
        s = safe.read()
        flags.append(s.valid)
        safe.command(hold)
    assert all(flags[:60])
    assert abs(dev.tau[0]) > 0.1 and not dev.read().valid
    assert safe.counters["invalid_samples"] > 0
    # persisting invalid readings make the device stale (the session pauses); the safe
    # command then makes the exoskeleton transparent, which brings the reading back in range
    assert "device_stale" in [kind for kind, _ in safe.drain_events()]
