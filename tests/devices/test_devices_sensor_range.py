"""DeviceProfile.max_reading: a finite reading beyond the sensor's range is a fault."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from devtest_helpers import PointMassDevice

from devices.base import Command, DeviceProfile, Sample
from devices.safety import SafetyLimits
from game.runtime.loop import ManualClock

DT = 0.01


class Spiking(PointMassDevice):
    """Reads a force of ``spike`` N on DOF 1 from ``start`` s on."""

    def __init__(self, profile: DeviceProfile, spike: float, start: float) -> None:
        super().__init__(profile)
        self.spike = spike
        self.start = start

    def read(self) -> Sample | None:
        force = [0.0, self.spike if self.t >= self.start else 0.5]
        return Sample.make(self.t, self.x, self.v, force)


def profile(max_reading: float) -> DeviceProfile:
    return dataclasses.replace(PointMassDevice().profile, max_reading=max_reading)


def run(safety: SafetyLimits, dev: PointMassDevice, clock: ManualClock, n: int) -> list[Sample]:
    out = []
    for _ in range(n):
        clock.advance(DT)
        dev.advance(DT)
        s = safety.read()
        assert s is not None
        out.append(s)
    return out


def test_readings_beyond_the_sensor_range_are_invalid_and_go_stale() -> None:
    dev = Spiking(profile(10.0), spike=-25.0, start=0.1)
    clock = ManualClock()
    safety = SafetyLimits(dev, clock)
    safety.open()
    samples = run(safety, dev, clock, 20)
    assert all(s.valid for s in samples[:9])  # 0.5 N is within ±10 N
    assert not any(s.valid for s in samples[10:])  # -25 N is a sensor fault
    assert safety.counters["invalid_samples"] >= 10
    assert safety.stale  # persisting faults trip the watchdog: the safe command follows
    sent = safety.command(Command(force=np.array([1.0, 1.0])))
    assert sent.force is None or not sent.force.any()  # stale: the safe command is sent
    kinds = [k for k, _ in safety.drain_events()]
    assert "invalid_sample" in kinds and "device_stale" in kinds


def test_a_reading_at_the_range_is_still_valid() -> None:
    dev = Spiking(profile(10.0), spike=10.0, start=0.0)
    clock = ManualClock()
    safety = SafetyLimits(dev, clock)
    safety.open()
    assert all(s.valid for s in run(safety, dev, clock, 5))


def test_no_range_means_no_check() -> None:
    dev = Spiking(profile(float("inf")), spike=1e9, start=0.0)
    clock = ManualClock()
    safety = SafetyLimits(dev, clock)
    safety.open()
    assert all(s.valid for s in run(safety, dev, clock, 5))


def test_the_game_cannot_widen_the_sensor_range() -> None:
    dev = PointMassDevice(profile(10.0))
    with pytest.raises(ValueError, match="max_reading"):
        SafetyLimits(dev, ManualClock(), profile(20.0))
    SafetyLimits(dev, ManualClock(), profile(5.0))  # narrowing is allowed


def test_max_reading_must_be_positive() -> None:
    with pytest.raises(ValueError, match="max_reading"):
        profile(0.0)
