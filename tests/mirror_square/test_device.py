"""Simulated bilateral device: M q̈ + K q̇ = F per handle and axis."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from devices.base import Command, DeviceStatus
from devices.safety import SafetyLimits
from game.runtime.loop import ManualClock
from levels.mirror_square.device import MirrorHandlesDevice, default_profile

DT = 1.0 / 240


def _run(dev: MirrorHandlesDevice, force: tuple[float, ...], seconds: float) -> None:
    dev.drive(np.array(force))
    for _ in range(round(seconds / DT)):
        dev.advance(DT)


def test_read_before_open_is_none_and_status() -> None:
    dev = MirrorHandlesDevice()
    assert dev.read() is None
    assert dev.status is DeviceStatus.CLOSED
    dev.open()
    assert dev.status is DeviceStatus.OK
    s = dev.read()
    assert s is not None and s.n_dof == 4 and s.valid


@pytest.mark.parametrize("k", [0.001, 0.005, 0.015])
def test_terminal_velocity_is_force_over_damping(k: float) -> None:
    # K in N·s/mm, F in N -> v = F/K in mm/s
    dev = MirrorHandlesDevice(mass_kg=0.5, damping=k, workspace_m=100.0)
    dev.open()
    _run(dev, (0.5, -0.2, 0.3, 0.0), seconds=14 * 0.5 / (k * 1000) + 0.1)
    s = dev.read()
    v_mm = s.velocity * 1000.0
    assert v_mm == pytest.approx([0.5 / k, -0.2 / k, 0.3 / k, 0.0], rel=1e-4, abs=1e-9)
    # the force reading is the hand force
    assert s.force.tolist() == pytest.approx([0.5, -0.2, 0.3, 0.0])


def test_exact_first_order_response() -> None:
    # v(t) = F/K (1 − e^{−K t / M}) exactly for a force held constant
    m, k = 0.5, 0.004
    dev = MirrorHandlesDevice(mass_kg=m, damping=k, workspace_m=100.0)
    dev.open()
    _run(dev, (1.0, 0.0, 0.0, 0.0), seconds=0.1)
    t = dev.read().t
    expected = 1.0 / (k * 1000) * (1 - math.exp(-k * 1000 * t / m))
    assert dev.read().velocity[0] == pytest.approx(expected, rel=1e-9)


def test_damping_change_takes_effect_on_one_handle_only() -> None:
    dev = MirrorHandlesDevice(mass_kg=0.5, damping=0.010, workspace_m=100.0)
    dev.open()
    _run(dev, (1.0, 0.0, 1.0, 0.0), seconds=1.0)
    v0 = dev.read().velocity * 1000
    assert v0[0] == pytest.approx(100.0, rel=1e-3) and v0[2] == pytest.approx(100.0, rel=1e-3)
    dev.command(Command(damping=np.array([0.010, 0.010, 0.002, 0.002])))
    assert dev.damping == (0.010, 0.010, 0.002, 0.002)
    _run(dev, (1.0, 0.0, 1.0, 0.0), seconds=3.0)
    v1 = dev.read().velocity * 1000
    assert v1[0] == pytest.approx(100.0, rel=1e-3)  # healthy unchanged
    assert v1[2] == pytest.approx(500.0, rel=1e-3)  # impaired: 1 N / 0.002 N·s/mm


def test_safe_command_sets_safe_damping_and_range_is_clipped() -> None:
    dev = MirrorHandlesDevice(damping=0.004)
    dev.open()
    dev.command(Command.safe())
    assert dev.damping == (default_profile().safe_damping,) * 4
    dev.command(Command(damping=np.array([0.0, 1.0, 0.005, math.nan])))
    lo, hi = dev.profile.damping_range
    assert dev.damping[:3] == (lo, hi, 0.005)


def test_handles_stop_at_the_workspace_edge() -> None:
    dev = MirrorHandlesDevice(damping=0.001, workspace_m=0.2)
    dev.open()
    _run(dev, (5.0, 0.0, -5.0, 0.0), seconds=3.0)
    s = dev.read()
    assert s.position[0] <= 0.2 + 0.01 and s.position[2] >= -0.2 - 0.01
    assert abs(s.velocity[0]) < 1e-9 and abs(s.velocity[2]) < 1e-9


def test_safety_wrapper_clamps_damping_and_logs_the_clamp() -> None:
    dev = MirrorHandlesDevice()
    base = default_profile()
    narrow = type(base)(**{**base.__dict__, "damping_range": (0.002, 0.010), "safe_damping": 0.010})
    clock = ManualClock()
    safety = SafetyLimits(dev, clock, narrow)
    safety.open()
    clock.advance(DT)
    dev.advance(DT)
    assert safety.read() is not None
    sent = safety.command(Command(damping=np.array([0.008, 0.008, 0.001, 0.001])))
    assert sent.damping.tolist() == [0.008, 0.008, 0.002, 0.002]
    assert dev.damping == (0.008, 0.008, 0.002, 0.002)
    kinds = [k for k, _ in safety.drain_events()]
    assert "clamp" in kinds
    assert safety.counters["clamped_damping"] >= 1


@given(
    f=st.floats(-5.0, 5.0),
    k=st.floats(0.001, 0.015),
    m=st.floats(0.1, 2.0),
)
def test_terminal_velocity_property(f: float, k: float, m: float) -> None:
    dev = MirrorHandlesDevice(mass_kg=m, damping=k, workspace_m=1e6)
    dev.open()
    tau = m / (k * 1000.0)
    _run(dev, (f, 0.0, 0.0, -f), seconds=40 * tau)
    v = dev.read().velocity * 1000.0
    assert v[0] == pytest.approx(f / k, rel=1e-6, abs=1e-9)
    assert v[3] == pytest.approx(-f / k, rel=1e-6, abs=1e-9)


def test_a_repeated_damping_request_after_a_safe_command_is_applied_again() -> None:
    dev = MirrorHandlesDevice(damping=0.004)
    dev.open()
    asked = Command(damping=np.array([0.008, 0.008, 0.002, 0.002]))
    dev.command(asked)
    dev.command(Command.safe())
    assert dev.damping == (default_profile().safe_damping,) * 4
    dev.command(Command(damping=np.array([0.008, 0.008, 0.002, 0.002])))
    assert dev.damping == (0.008, 0.008, 0.002, 0.002)
    dev.command(asked)  # the very command of two ticks ago: applied, not skipped
    assert dev.damping == (0.008, 0.008, 0.002, 0.002)


def test_drive_counts_non_finite_forces_as_none_and_reads_back_the_rest() -> None:
    dev = MirrorHandlesDevice()
    dev.open()
    dev.drive(np.array([1.0, math.nan, -2.0, math.inf]))
    assert dev.read().force.tolist() == [1.0, 0.0, -2.0, 0.0]
    dev.drive(np.array([0.5, 0.25, -0.5, 1.0]))
    assert dev.read().force.tolist() == [0.5, 0.25, -0.5, 1.0]
    dev.drive([1, 2, 3, 4])  # any sequence of numbers
    assert dev.read().force.tolist() == [1.0, 2.0, 3.0, 4.0]
