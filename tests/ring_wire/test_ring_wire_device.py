"""The simulated tools: only tool poses in the sample, wrenches applied within the profile."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from devices.base import Command, DeviceProfile, quat_to_rotvec
from levels.ring_wire.device import (
    N_DOF,
    N_TOOL_DOF,
    PER_DOF_MAX_FORCE,
    START_POSITIONS,
    RingWireDevice,
    default_profile,
)
from levels.ring_wire.hand import HandModel

DT = 1.0 / 480.0
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def device():
    dev = RingWireDevice()
    dev.open()
    yield dev
    dev.close()


def test_a_sample_holds_both_tools_and_nothing_of_the_ring(device) -> None:
    tool = device.tools[1]
    tool.q = (math.cos(0.3), 0.0, math.sin(0.3), 0.0)  # 0.6 rad about y
    device.drive(np.zeros(N_DOF))
    device.advance(DT)
    s = device.read()
    assert s.valid and s.extra == {}  # the ring is the game's, not the device's
    assert s.position.size == s.velocity.size == s.force.size == N_DOF
    right, left = s.position[:N_TOOL_DOF], s.position[N_TOOL_DOF:]
    assert right[:3].tolist() == pytest.approx(START_POSITIONS[0])
    assert left[:3].tolist() == pytest.approx(START_POSITIONS[1])
    # orientation as the platform's rotation vector: 0.6 rad about y
    assert left[3:6].tolist() == pytest.approx([0.0, 0.6, 0.0], abs=1e-12)
    assert left[3:6].tolist() == pytest.approx(quat_to_rotvec(tool.q).tolist(), abs=1e-12)
    assert right[6] == left[6] == 0.0  # jaws open


def test_the_jaws_follow_the_grip_with_their_time_constant(device) -> None:
    e = np.zeros(N_DOF)
    e[N_TOOL_DOF - 1] = 1.0  # close the right jaws
    for _ in range(round(0.06 / DT)):  # one time constant
        device.drive(e)
        device.advance(DT)
    s = device.read()
    expected = 1.0 - (math.exp(-DT / 0.06)) ** round(0.06 / DT)  # 1 − e^-1 = 0.632
    assert s.position[N_TOOL_DOF - 1] == pytest.approx(expected, rel=1e-12)
    assert s.position[2 * N_TOOL_DOF - 1] == 0.0
    assert s.velocity[N_TOOL_DOF - 1] > 0.0  # the jaw rate, 1/s


def test_assistance_wrench_moves_the_tool_against_the_hand(device) -> None:
    hand = HandModel()
    tool = device.tools[0]
    hand_p = tuple(2.0 * v for v in tool.p)  # the hand holds the tool where it is
    p0 = tool.p
    f = np.zeros(N_DOF)
    f[0] = 2.0  # N along x on the right tool
    device.command(Command(force=f))
    for _ in range(int(3.0 / DT)):
        e = np.zeros(N_DOF)
        e[:6] = hand.effort(hand_p, tool.q, tool.p, tool.q, tool.v, tool.w)
        device.drive(e)
        device.advance(DT)
    # equilibrium of the hand spring and the wrench: f/K_h = 2/1000 m = 2 mm
    assert (tool.p[0] - p0[0]) * 1000.0 == pytest.approx(2.0 / hand.k * 1000.0, abs=0.05)
    s = device.read()
    assert s.force[0] == pytest.approx(2.0)


def test_a_torque_turns_the_tool_against_the_wrist(device) -> None:
    hand = HandModel()
    tool = device.tools[1]
    f = np.zeros(N_DOF)
    f[N_TOOL_DOF + 5] = 0.03  # N·m about z on the left tool
    device.command(Command(force=f))
    for _ in range(int(3.0 / DT)):
        e = np.zeros(N_DOF)
        e[N_TOOL_DOF : N_TOOL_DOF + 6] = hand.effort(
            (2 * tool.p[0], 2 * tool.p[1], 2 * tool.p[2]), (1.0, 0.0, 0.0, 0.0),
            tool.p, tool.q, tool.v, tool.w,
        )  # fmt: skip
        device.drive(e)
        device.advance(DT)
    # τ/K_hr = 0.03/0.3 = 0.1 rad about z
    rv = device.read().position[N_TOOL_DOF + 3 : N_TOOL_DOF + 6]
    assert rv.tolist() == pytest.approx([0.0, 0.0, 0.1], abs=1e-3)


def test_device_clamps_its_per_dof_limits(device) -> None:
    f = np.zeros(N_DOF)
    f[3] = 1.0  # N·m about x, the limit is 0.03
    f[8] = -9.0  # N along y on the left tool, the limit is 4
    device.command(Command(force=f))
    device.drive(np.zeros(N_DOF))
    device.advance(DT)
    s = device.read()
    assert s.force[3] == pytest.approx(PER_DOF_MAX_FORCE[3])
    assert s.force[8] == pytest.approx(-PER_DOF_MAX_FORCE[8])
    assert device.clamped == 2
    bad = f.copy()
    bad[0] = math.nan
    device.command(Command(force=bad))
    device.advance(DT)
    assert np.all(device.read().force == 0.0)  # an unsafe command moves nothing


def test_the_device_applies_no_more_than_its_own_profile_allows() -> None:
    limits = (1.0, 1.0, 1.0, 0.01, 0.01, 0.01, 0.0) * 2
    dev = RingWireDevice(dataclasses.replace(default_profile(), max_force=limits))
    dev.open()
    f = np.zeros(N_DOF)
    f[0], f[5], f[6] = 3.0, -0.02, 0.5  # above the tightened limits; the grasp takes no force
    dev.command(Command(force=f))
    dev.advance(DT)
    s = dev.read()
    assert s.force[0] == 1.0 and s.force[5] == -0.01 and s.force[6] == 0.0
    assert dev.clamped == 3
    with pytest.raises(ValueError, match="14 DOF"):
        RingWireDevice(DeviceProfile(n_dof=6))


def test_pybullet_is_imported_by_the_level_on_its_first_good_sample() -> None:
    code = "\n".join(
        [
            "import sys",
            "from adaptation.state import AdaptState",
            "from levels.base import NO_INPUT",
            "from levels.ring_wire.config import RingWireConfig",
            "from levels.ring_wire.device import RingWireDevice",
            "from levels.ring_wire.model import RingWireLevel",
            "dev = RingWireDevice()",
            "dev.open()",
            "dev.advance(1 / 480)",
            "level = RingWireLevel(RingWireConfig())",
            "level.reset(seed=1)",
            "assert 'pybullet' not in sys.modules, 'imported too early'",
            "level.step(dev.read(), NO_INPUT, AdaptState(assistance=(0.0,)), 1 / 480)",
            "assert 'pybullet' in sys.modules",
            "assert level.ring.is_open",
            "level.close()",
            "print('ok')",
        ]
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().endswith("ok")


def test_profile_limits_are_per_dof_in_newtons_and_newton_metres() -> None:
    from devices.clock import ManualClock
    from devices.safety import SafetyLimits

    prof = default_profile()
    assert prof.per_dof("max_force") == PER_DOF_MAX_FORCE
    units = [prof.force_unit(i) for i in range(N_DOF)]
    assert units[:7] == ["N"] * 3 + ["N·m"] * 3 + ["N"] and units[7:] == units[:7]
    clock = ManualClock()
    raw = RingWireDevice()
    dev = SafetyLimits(raw, clock)
    dev.open()
    try:
        for _ in range(3):  # fresh samples first (the watchdog), a zero command to ramp from
            raw.advance(DT)
            clock.advance(DT)
            dev.read()
            dev.command(Command(force=np.zeros(N_DOF)))
        clock.advance(0.1)  # long enough for the force-rate limit to allow the full step
        raw.advance(DT)
        dev.read()
        f = np.zeros(N_DOF)
        f[0], f[3], f[7 + 2] = 10.0, -1.0, 0.5  # 10 N, −1 N·m: both above Table I's limits
        sent = dev.command(Command(force=f)).force
        assert sent[0] == 4.0 and sent[3] == -0.03 and sent[9] == 0.5  # clamped per DOF
        assert dev.counters["clamped_force"] == 1
        assert any(kind == "clamp" for kind, _ in dev.drain_events())  # and logged
    finally:
        dev.close()
