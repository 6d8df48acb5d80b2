"""LSL streams that cannot feed the game, receive stamps, and the gate on a NaN stream.

A fake ``pylsl`` (resolve, inlet) stands in for liblsl, so the channel checks
run without a network: a stream with another EMG channel count than the
game's profile declares is refused with one line (at ``open()`` when it is
there already, else as ``LOST`` with a ``stream_refused`` event when it shows
up), and a stream whose NaN samples come in runs is one counted spell of
invalid samples in the gate's events, not one event per run.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from types import SimpleNamespace

import pytest
from devtest_helpers import wait_for

import devices.lsl as lsl_module
from devices.base import DeviceProfile, DeviceStatus
from devices.lsl import LSLDevice, check_channels
from devices.safety import SafetyLimits
from game.runtime.loop import ManualClock

EIGHT = DeviceProfile(n_dof=1, stale_after_s=0.2, emg_channels=8)


class Inlet:
    """Samples pushed by the test, pulled by the device thread."""

    def __init__(self) -> None:
        self.cond = threading.Condition()
        self.queue: list[tuple[list[float], float]] = []

    def push(self, values: list[float], ts: float) -> None:
        with self.cond:
            self.queue.append((values, ts))
            self.cond.notify_all()

    def open_stream(self, timeout: float) -> None:
        pass

    def close_stream(self) -> None:
        pass

    def pull_sample(self, timeout: float = 0.0):
        with self.cond:
            if not self.queue:
                self.cond.wait(timeout)
            return self.queue.pop(0) if self.queue else (None, None)

    def pull_chunk(self, timeout: float = 0.0, max_samples: int = 1024):
        with self.cond:
            out, self.queue = self.queue[:max_samples], self.queue[max_samples:]
        return [v for v, _ in out], [t for _, t in out]

    def time_correction(self, timeout: float = 0.0) -> float:
        return 0.0


def fake_pylsl(inlet: Inlet, channels: list[int]) -> SimpleNamespace:
    """A pylsl whose stream has ``channels[0]`` channels (a list: the test may change it;
    0: no stream at all)."""

    def resolve(pred: str, n: int, timeout: float) -> list:
        if not channels[0]:
            time.sleep(min(timeout, 0.01))
            return []
        info = SimpleNamespace(
            channel_count=lambda: channels[0], name=lambda: "armband", type=lambda: "EMG",
            nominal_srate=lambda: 200.0, source_id=lambda: "armband-1",
        )  # fmt: skip
        return [info]

    return SimpleNamespace(
        resolve_bypred=resolve,
        StreamInlet=lambda info, max_buflen=1, recover=True: inlet,
        local_clock=time.monotonic,
    )


@pytest.fixture
def lsl(monkeypatch: pytest.MonkeyPatch):
    inlet = Inlet()
    channels = [8]
    monkeypatch.setitem(sys.modules, "pylsl", fake_pylsl(inlet, channels))
    monkeypatch.setattr(lsl_module, "configure_network", lambda network="loopback": None)
    return inlet, channels


def test_check_channels_names_both_counts_in_one_line() -> None:
    assert check_channels("armband", 8, 1, (), 8) is None
    assert check_channels("armband", 10, 2, ("force",), 8) is None  # 2 force + 8 EMG
    why = check_channels("armband", 3, 1, (), 8)
    assert why == "stream 'armband' has 3 EMG channels; the game needs 8"
    why = check_channels("amp", 5, 2, ("force",), 8)
    assert why == "stream 'amp' has 3 EMG channels after the layout ('force',); the game needs 8"
    assert "needs 4" in check_channels("amp", 3, 2, ("force", "position"), None)
    assert check_channels("amp", 3, 1, (), None) is None  # no count declared: any


def test_a_3_channel_stream_for_an_8_channel_game_is_refused_at_open(lsl) -> None:
    _inlet, channels = lsl
    channels[0] = 3
    dev = LSLDevice(EIGHT, resolve_timeout_s=0.2)
    with pytest.raises(OSError) as info:
        dev.open()
    assert str(info.value) == "stream 'armband' has 3 EMG channels; the game needs 8"
    assert dev.status is DeviceStatus.CLOSED


def test_a_wrong_stream_that_appears_later_is_lost_with_one_event(lsl) -> None:
    inlet, channels = lsl
    channels[0] = 0  # nothing there when the game starts
    dev = LSLDevice(EIGHT, resolve_timeout_s=0.05)
    dev.open()  # no stream yet: nothing to refuse
    try:
        assert dev.status is DeviceStatus.WAITING
        channels[0] = 3
        wait_for(lambda: dev.status is DeviceStatus.LOST, "the refusal")
        wait_for(lambda: dev.counters["resolves"] >= 4, "more resolve attempts")
        events = dev.drain_events()
        assert events == [
            ("stream_refused", {"message": "stream 'armband' has 3 EMG channels; the game needs 8"})
        ]  # once, not once per attempt
        gate = SafetyLimits(dev, ManualClock())
        gate.read()
        assert gate.stale  # lost: held safe
    finally:
        dev.close()


def test_samples_carry_their_receive_time(lsl) -> None:
    inlet, _ = lsl
    dev = LSLDevice(EIGHT, resolve_timeout_s=0.2)
    dev.open()
    try:
        before = time.monotonic()
        inlet.push([1.0] * 8, 5.0)
        wait_for(lambda: dev.read() is not None, "the sample")
        s = dev.read()
        assert before <= s.rx <= dev.receive_clock()
    finally:
        dev.close()


def test_a_nan_stream_is_one_counted_spell_not_one_event_per_run() -> None:
    # NaN in every third sample for 0.5 s (runs of one), then clean samples
    dev = LSLDevice(EIGHT)
    clock = ManualClock()
    gate = SafetyLimits(dev, clock)
    dt = 1.0 / 200
    t = 0.0
    bad_count = 0
    for k in range(400):  # 0.5 s with NaN runs, then 1.5 s clean
        t = (k + 1) * dt
        bad = k % 3 == 0 and k < 100
        bad_count += bad
        dev._accept([[math.nan if bad else 1.0] * 8], [t], 0.0, 1, t - dt)
        clock.advance(dt)
        gate.read_batch()
    kinds = [(k, d.get("count")) for k, d in gate.drain_events()]
    assert gate.counters["invalid_samples"] == bad_count
    assert kinds == [("invalid_sample", None), ("invalid_sample_end", bad_count)]
    assert not gate.stale and gate.counters["stale_episodes"] == 0


def test_no_stale_spell_and_no_ramp_before_the_first_sample(lsl) -> None:
    # a loaded machine: the first tick comes long after open(), the stream a while later
    inlet, _ = lsl
    dev = LSLDevice(EIGHT, resolve_timeout_s=0.2)
    clock = ManualClock()
    gate = SafetyLimits(dev, clock)
    gate.open()
    try:
        clock.advance(1.0)  # the slow first tick
        gate.read_batch()
        assert not gate.stale and gate.status is DeviceStatus.WAITING
        clock.advance(0.1)
        inlet.push([1.0] * 8, 0.1)
        wait_for(lambda: gate.read_batch().samples != (), "the first sample")
        assert gate.status is DeviceStatus.OK and gate.assistance_scale == 1.0
        assert gate.counters["stale_episodes"] == 0
        assert "device_stale" not in [k for k, _ in gate.drain_events()]
    finally:
        gate.close()
