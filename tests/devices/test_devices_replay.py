"""ReplayDevice: exact playback, end of recording, looping, validation."""

from __future__ import annotations

import numpy as np
import pytest
from devtest_helpers import make_samples

from devices.base import Command, DeviceProfile, DeviceStatus, Sample
from devices.replay import ReplayDevice
from devices.safety import SafetyLimits
from game.runtime.loop import ManualClock

DT = 1.0 / 240.0


def recording(n: int = 100) -> list[Sample]:
    # times as the session produces them: k * dt, not an accumulated sum
    return [
        Sample.make(k * DT, [k, -k], [0.5, 0.5], [0.0, 1.0], extra={"k": float(k)})
        for k in range(1, n + 1)
    ]


def test_each_advance_returns_the_next_recorded_sample() -> None:
    rec = recording(500)
    dev = ReplayDevice(rec)
    dev.open()
    assert dev.read() is None and dev.status is DeviceStatus.WAITING
    out = []
    for _ in rec:
        dev.drive(np.array([100.0, 100.0]))  # ignored
        dev.advance(DT)
        out.append(dev.read())
    assert [s.extra["k"] for s in out] == [s.extra["k"] for s in rec]
    assert all(a is b for a, b in zip(out, rec, strict=True))


def test_coarser_steps_skip_and_hold() -> None:
    dev = ReplayDevice(recording(10))
    dev.open()
    dev.advance(DT)
    assert dev.read().extra["k"] == 1
    dev.advance(3 * DT)
    assert dev.read().extra["k"] == 4
    dev.advance(DT / 2)
    assert dev.read().extra["k"] == 4  # between two samples: hold the older one


def test_end_of_recording_is_stale_for_the_watchdog() -> None:
    rec = recording(20)
    dev = ReplayDevice(rec)
    clock = ManualClock()
    safety = SafetyLimits(dev, clock)
    safety.open()
    for _ in range(20):
        clock.advance(DT)
        dev.advance(DT)
        safety.read()
    assert dev.finished and not safety.stale
    for _ in range(60):  # 0.25 s past the end > stale_after_s
        clock.advance(DT)
        dev.advance(DT)
        safety.read()
    assert dev.status is DeviceStatus.STALE and safety.stale
    assert dev.read() is rec[-1]


def test_loop_keeps_time_increasing() -> None:
    rec = recording(5)
    dev = ReplayDevice(rec, loop=True)
    dev.open()
    ts = []
    for _ in range(12):
        dev.advance(DT)
        ts.append(dev.read().t)
    assert all(b > a for a, b in zip(ts, ts[1:], strict=False))
    assert np.allclose(np.diff(ts), DT)
    assert dev.read().extra["k"] == 2  # 12 = 5 + 5 + 2
    assert not dev.finished


def test_commands_are_kept_but_change_nothing() -> None:
    dev = ReplayDevice(recording(3))
    dev.open()
    cmd = Command(force=np.array([1.0, 1.0]))
    dev.command(cmd)
    assert dev.commands == 1 and dev.last_command is cmd


def test_reopen_rewinds_and_closed_reads_none() -> None:
    dev = ReplayDevice(recording(3))
    dev.open()
    dev.advance(DT)
    dev.advance(DT)
    dev.close()
    assert dev.read() is None and dev.status is DeviceStatus.CLOSED
    dev.advance(DT)  # ignored while closed
    dev.open()
    dev.advance(DT)
    assert dev.read().extra["k"] == 1


def test_validation() -> None:
    with pytest.raises(ValueError, match="at least one"):
        ReplayDevice([])
    s = make_samples(3)
    with pytest.raises(ValueError, match="must not decrease"):
        ReplayDevice([s[1], s[0]])
    with pytest.raises(ValueError, match="same number of DOF"):
        ReplayDevice([s[0], Sample.make(1.0, [0.0], [0.0], [0.0])])
    with pytest.raises(ValueError, match="profile has 3 DOF"):
        ReplayDevice(s, DeviceProfile(n_dof=3))
    dev = ReplayDevice(s)
    dev.open()
    with pytest.raises(ValueError, match="dt must be"):
        dev.advance(-1.0)
    assert dev.duration == pytest.approx(s[-1].t - s[0].t)
