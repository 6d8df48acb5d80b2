"""The safety gate's sample-age check.

A command computed from a sample 3 control periods old is replaced by the
safe command, long before the watchdog's stale timeout (100–200 ms). A short
gap gives zero force without a pause, and force comes back under the
force-rate limit only (no resume ramp); a long gap still goes stale.

The stand-in robot test kills a ``python -m devices.udp_robot`` process
(SIGKILL) mid-session and counts control periods, on the gate's clock, from
the tick that read the last sample to the first safe command. Network: one
loopback socket pair, bounded in time.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from devtest_helpers import PointMassDevice

from devices.base import Command, DeviceProfile
from devices.safety import FRESH_PERIODS, SafetyLimits
from devices.udp import UDPDevice
from game.runtime.loop import ManualClock

ROOT = Path(__file__).resolve().parents[2]
PROFILE = DeviceProfile(
    n_dof=2,
    max_force=5.0,
    max_force_rate=240.0,  # N/s: 1 N per period at 240 Hz
    damping_range=(0.0, 2.0),
    safe_damping=0.5,
    position_range=(-1.0, 1.0),
    max_stiffness=50.0,
    stale_after_s=0.1,
    resume_ramp_s=0.5,
)
PUSH = Command(force=np.array([2.0, -2.0]))


def is_safe(cmd: Command) -> bool:
    return cmd.force is None and cmd.position is None and cmd.stiffness is None


def gate_on_point_mass(hz: float) -> tuple[SafetyLimits, PointMassDevice, ManualClock]:
    dev = PointMassDevice(PROFILE)
    clock = ManualClock()
    gate = SafetyLimits(dev, clock, control_period_s=1.0 / hz)
    gate.open()
    return gate, dev, clock


def run_tick(gate: SafetyLimits, dev: PointMassDevice, clock: ManualClock, dt: float,
             fresh: bool) -> Command:  # fmt: skip
    clock.advance(dt)
    if fresh:
        dev.advance(dt)  # a new sample
    gate.read()
    return gate.command(PUSH)


@pytest.mark.parametrize("hz", [240.0, 300.0])
def test_a_short_gap_gives_zero_force_then_force_comes_back_under_the_rate_limit(
    hz: float,
) -> None:
    dt = 1.0 / hz
    gate, dev, clock = gate_on_point_mass(hz)
    for _ in range(60):
        sent = run_tick(gate, dev, clock, dt, fresh=True)
    assert sent.force.tolist() == [2.0, -2.0]
    # the robot goes quiet for 6 periods (25 ms at 240 Hz: well inside stale_after_s)
    gap = [run_tick(gate, dev, clock, dt, fresh=False) for _ in range(6)]
    first_safe = next(k for k, c in enumerate(gap, start=1) if is_safe(c))
    assert first_safe == FRESH_PERIODS  # periods from the last sample
    assert all(is_safe(c) for c in gap[first_safe - 1 :])
    assert not gate.stale and gate.assistance_scale == 1.0  # no pause
    kinds = [k for k, _ in gate.drain_events()]
    assert kinds.count("sample_gap") == 1 and "device_stale" not in kinds
    # samples again: force rises from zero by max_force_rate·dt per period, no ramp
    step = PROFILE.max_force_rate * dt
    back = [run_tick(gate, dev, clock, dt, fresh=True).force[0] for _ in range(4)]
    expected = [min(2.0, step * k) for k in range(1, 5)]
    np.testing.assert_allclose(back, expected, rtol=1e-9)
    assert gate.counters["gap_safe_commands"] == 6 - FRESH_PERIODS + 1
    assert gate.counters["stale_episodes"] == 0


def test_a_long_gap_still_goes_stale_and_pauses() -> None:
    hz = 240.0
    dt = 1.0 / hz
    gate, dev, clock = gate_on_point_mass(hz)
    for _ in range(30):
        run_tick(gate, dev, clock, dt, fresh=True)
    gap = [run_tick(gate, dev, clock, dt, fresh=False) for _ in range(30)]
    assert all(is_safe(c) for c in gap[FRESH_PERIODS - 1 :])
    assert gate.stale
    kinds = [k for k, _ in gate.drain_events()]
    assert "sample_gap" in kinds and "device_stale" in kinds
    run_tick(gate, dev, clock, dt, fresh=True)
    assert not gate.stale and gate.assistance_scale < 1.0  # the resume ramp after a pause


def test_without_a_control_period_only_the_watchdog_runs() -> None:
    dev = PointMassDevice(PROFILE)
    clock = ManualClock()
    gate = SafetyLimits(dev, clock)
    gate.open()
    dt = 1.0 / 240
    for _ in range(10):
        run_tick(gate, dev, clock, dt, fresh=True)
    gap = [run_tick(gate, dev, clock, dt, fresh=False) for _ in range(10)]
    assert not any(is_safe(c) for c in gap)  # 42 ms < stale_after_s
    with pytest.raises(ValueError, match="control_period_s"):
        SafetyLimits(dev, clock, control_period_s=0.0)


def test_the_udp_device_gives_the_gate_the_game_control_period() -> None:
    dev = UDPDevice(PROFILE, rate_hz=500.0, control_hz=300.0)
    assert dev.control_period_s == pytest.approx(1 / 300)
    gate = SafetyLimits(dev, ManualClock())
    assert gate.control_period_s == pytest.approx(1 / 300)


def _start_robot(game_port: int, hz: float) -> tuple[subprocess.Popen, tuple[str, int]]:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "devices.udp_robot", "--game", f"127.0.0.1:{game_port}",
         "--dof", "2", "--rate", str(hz), "--push", "0"],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    line = proc.stdout.readline()
    match = re.search(r"\('([\d.]+)', (\d+)\)", line)
    if match is None:
        proc.kill()
        proc.wait(5)
        pytest.fail(f"the stand-in robot did not start: {line!r}")
    return proc, (match.group(1), int(match.group(2)))


@pytest.mark.parametrize("hz", [240.0, 300.0])
def test_a_killed_stand_in_robot_gets_the_safe_command_within_3_periods(hz: float) -> None:
    dt = 1.0 / hz
    profile = DeviceProfile(
        n_dof=2, max_force=5.0, max_force_rate=1e4, damping_range=(0.0, 2.0),
        safe_damping=0.5, position_range=(-1.0, 1.0), stale_after_s=0.2, resume_ramp_s=0.5,
    )  # fmt: skip
    dev = UDPDevice(profile, port=0, rate_hz=hz, control_hz=hz, queue=1)
    clock = ManualClock()
    gate = SafetyLimits(dev, clock)
    gate.open()
    proc, robot_address = _start_robot(dev.local_address[1], hz)
    try:
        # the session: one tick per fresh sample (lockstep on the robot's stream)
        deadline = time.monotonic() + 20.0
        while gate.counters["fresh_samples"] < 60:
            assert time.monotonic() < deadline, "the robot's samples did not arrive"
            seen = dev.counters["accepted"]
            while dev.counters["accepted"] == seen and time.monotonic() < deadline:
                time.sleep(0.0005)
            clock.advance(dt)
            gate.read_batch()
            assert not is_safe(gate.command(PUSH))
        assert dev.peer == robot_address  # pinned to the robot's own port
        proc.send_signal(signal.SIGKILL)  # mid-session, no goodbye
        proc.wait(5)
        time.sleep(0.05)  # let the last datagrams in flight land
        last_fresh_tick = tick = 0
        first_safe_tick = None
        while first_safe_tick is None and tick < 200:
            tick += 1
            before = gate.counters["fresh_samples"]
            clock.advance(dt)
            gate.read_batch()
            if gate.counters["fresh_samples"] > before:
                last_fresh_tick = tick
            if is_safe(gate.command(PUSH)):
                first_safe_tick = tick
        assert first_safe_tick is not None
        periods = first_safe_tick - last_fresh_tick
        assert periods <= 3, f"{periods} periods from the last sample to the safe command"
        assert not gate.stale  # the short check, not the 200 ms watchdog
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
        gate.close()
