"""Signal windows: SafetyLimits.read_batch and the batching backends.

EMG at 200-2000 Hz reaches a level ticking at 240-600 Hz as a batch of
every sample since its last tick: none lost, none twice, in order, each one
validated by the safety gate. (The LSL loopback case is in test_devices_lsl.py.)
"""

from __future__ import annotations

import math
import socket
from pathlib import Path

import numpy as np
import pytest
from devtest_helpers import PointMassDevice, wait_for
from hypothesis import given, settings
from hypothesis import strategies as st

from adaptation.engine import Performance
from adaptation.state import AdaptState
from devices.base import Batched, DeviceProfile, DeviceStatus, Sample, SampleBatch
from devices.replay import Recording, ReplayDevice
from devices.safety import SafetyLimits
from devices.udp import UDPDevice, encode_sample
from game.runtime.loop import ManualClock

EMG_CHANNELS = 8


class BatchDevice:
    """A Batched backend handing over whatever the test queued."""

    def __init__(self, profile: DeviceProfile | None = None) -> None:
        self.name = "batch"
        self.profile = profile or DeviceProfile(n_dof=1, max_reading=10.0, stale_after_s=0.05)
        self.pending: list[object] = []
        self.latest: Sample | None = None
        self.status = DeviceStatus.CLOSED

    def open(self) -> None:
        self.status = DeviceStatus.OK

    def close(self) -> None:
        self.status = DeviceStatus.CLOSED

    def read(self) -> Sample | None:
        return self.latest

    def read_batch(self) -> list:
        out, self.pending = self.pending, []
        if out and isinstance(out[-1], Sample):
            self.latest = out[-1]
        return out

    def command(self, cmd: object) -> None:
        pass


def emg(t: float, k: int, valid: bool = True, force: float = 0.0) -> Sample:
    return Sample.make(t, [0.0], [0.0], [force], emg=[float(k)] * 2, valid=valid)


def opened(dev) -> tuple[SafetyLimits, ManualClock]:
    clock = ManualClock()
    gate = SafetyLimits(dev, clock)
    gate.open()
    return gate, clock


def test_sample_batch_latest_len_and_order() -> None:
    a, b = emg(0.1, 1), emg(0.2, 2)
    batch = SampleBatch((a, b))
    assert len(batch) == 2 and list(batch) == [a, b] and batch.latest is b
    assert SampleBatch((), held=a).latest is a and len(SampleBatch((), held=a)) == 0
    assert SampleBatch().latest is None


def test_every_sample_is_validated_and_fed_to_the_watchdog() -> None:
    dev = BatchDevice()
    gate, clock = opened(dev)
    assert isinstance(dev, Batched)
    dev.pending = [
        emg(0.001, 0),
        emg(0.002, 1, force=math.nan),  # NaN: invalid
        emg(0.003, 2, force=50.0),  # beyond the sensor range (10): invalid
        emg(0.004, 3, valid=False),  # flagged by the device
        "garbage",  # not a sample: dropped
        emg(0.005, 4),
    ]
    clock.advance(0.001)
    batch = gate.read_batch()
    assert [s.emg[0] for s in batch] == [0, 1, 2, 3, 4]
    assert [s.valid for s in batch] == [True, False, False, False, True]
    assert gate.counters["fresh_samples"] == 2 and gate.counters["invalid_samples"] == 4
    assert batch.latest is batch.samples[-1] and gate.status is DeviceStatus.OK
    assert [k for k, _ in gate.drain_events()] == ["invalid_sample"]  # one run of them


def test_one_fresh_sample_anywhere_in_the_batch_keeps_the_device_alive() -> None:
    dev = BatchDevice()
    gate, clock = opened(dev)
    t = 0.0
    for _ in range(20):  # 20 ticks of 40 ms: longer than stale_after_s (50 ms) in total
        clock.advance(0.04)
        t += 0.01
        dev.pending = [emg(t, 0, valid=False), emg(t + 0.001, 1), emg(t + 0.002, 2, valid=False)]
        t += 0.002
        batch = gate.read_batch()
        assert not gate.stale and [s.valid for s in batch] == [False, True, False]


def test_stale_device_flags_every_sample_and_recovers() -> None:
    dev = BatchDevice()
    gate, clock = opened(dev)
    dev.pending = [emg(0.01, 0)]
    clock.advance(0.01)
    gate.read_batch()
    clock.advance(0.1)  # past stale_after_s with nothing new
    dev.pending = [emg(0.01, 1)]  # a repeated timestamp is not fresh
    batch = gate.read_batch()
    assert gate.stale and [s.valid for s in batch] == [False]
    assert gate.read_batch().latest.valid is False  # held, flagged: read() would say the same
    assert gate.read().valid is False
    clock.advance(0.01)
    dev.pending = [emg(0.005, 2), emg(0.02, 3), emg(0.021, 4)]  # an old one, then fresh ones
    batch = gate.read_batch()
    assert not gate.stale and [s.emg[0] for s in batch] == [2, 3, 4]
    assert [s.valid for s in batch] == [False, True, True]  # taken while stale, then fresh


def test_a_backend_without_batches_gives_its_latest_sample_once() -> None:
    sim = PointMassDevice()
    gate, clock = opened(sim)
    assert not isinstance(sim, Batched)
    assert len(gate.read_batch()) == 0 and gate.read_batch().latest is None
    sim.drive(np.array([1.0, 0.0]))
    sim.advance(0.01)
    clock.advance(0.01)
    first = gate.read_batch()
    assert len(first) == 1 and first.latest is sim.read()
    again = gate.read_batch()  # nothing new: an empty batch that still holds the latest
    assert len(again) == 0 and again.latest is sim.read()


# ------------------------------------------------------------ replay


def recording(rate_hz: float, seconds: float) -> Recording:
    n = int(round(rate_hz * seconds))
    rng = np.random.default_rng(3)
    samples = tuple(
        Sample.make(
            (k + 1) / rate_hz, [0.0], [0.0], [0.0], emg=[float(k)] + list(rng.normal(size=3))
        )
        for k in range(n)
    )
    return Recording(samples, game="emg-probe")


def play(rec: Recording, tick_hz: float) -> tuple[list[Sample], list[int]]:
    dev = ReplayDevice(rec, DeviceProfile(n_dof=1, stale_after_s=0.5))
    clock = ManualClock()
    gate = SafetyLimits(dev, clock)
    gate.open()
    dt = 1.0 / tick_hz
    got: list[Sample] = []
    sizes = []
    for _ in range(int(rec.samples[-1].t * tick_hz) + 10):
        clock.advance(dt)
        dev.advance(dt)
        batch = gate.read_batch()
        got.extend(batch)
        sizes.append(len(batch))
        if dev.finished:
            break
    return got, sizes


@pytest.mark.parametrize("tick_hz", [240.0, 300.0, 600.0])
def test_replayed_2khz_emg_loses_no_sample(tick_hz: float) -> None:
    rec = recording(2000.0, 1.0)
    got, sizes = play(rec, tick_hz)
    assert [s.emg[0] for s in got] == list(range(2000))  # every sample once, in order
    assert all(a.equals(b) for a, b in zip(got, rec.samples, strict=True))
    # the first tick lands on the first sample; then 2000/tick_hz per tick (8 or 9 at 240 Hz)
    ratio = 2000.0 / tick_hz
    assert sizes[0] == 1 and set(sizes[1:-1]) <= {math.floor(ratio), math.ceil(ratio)}


@settings(max_examples=25, deadline=None)
@given(st.floats(200.0, 2000.0), st.floats(240.0, 600.0))
def test_replay_batches_cover_any_rate_pair(rate_hz: float, tick_hz: float) -> None:
    rec = recording(rate_hz, 0.3)
    got, _ = play(rec, tick_hz)
    assert [int(s.emg[0]) for s in got] == list(range(len(rec.samples)))


def test_a_stored_recording_replays_every_sample(tmp_path: Path) -> None:
    import game.store as store_mod
    from levels.base import StepResult

    store = store_mod.SessionStore(tmp_path / "sessions.db")
    sid = store.start_session("S01", "emg-probe", "lsl", "training", 1, {"control_hz": 240})
    rec = recording(2000.0, 0.5)
    recorder = store.recorder(sid)
    for s in rec.samples:
        recorder.record(s.t, s, AdaptState(), StepResult(Performance()))
    recorder.close("complete", 0.0, 0.5, {})
    loaded = store.load_recording(sid)
    store.close()
    assert (loaded.game, loaded.session_id, loaded.device, loaded.control_hz) == (
        "emg-probe",
        sid,
        "lsl",
        240.0,
    )
    got, _ = play(loaded, 240.0)
    assert all(a.equals(b) for a, b in zip(got, rec.samples, strict=True))


# ------------------------------------------------------------ UDP


def test_udp_batches_hand_over_every_packet_in_order() -> None:
    dev = UDPDevice(DeviceProfile(n_dof=1, stale_after_s=30.0), port=0, rate_hz=100.0, queue=1)
    dev.open()
    robot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    robot.bind(("127.0.0.1", 0))
    gate = SafetyLimits(dev, ManualClock())
    gate.open()
    got: list[Sample] = []
    try:
        seq = 0
        for _burst in range(20):  # bursts the thread takes in before the next one is sent
            for _ in range(10):
                seq += 1
                packet = encode_sample(seq, seq / 2000.0, [0.0], [0.0], [0.0], emg=[float(seq)])
                robot.sendto(packet, dev.local_address)
            wait_for(lambda: dev.counters["accepted"] == seq, "the burst")  # noqa: B023
            gate._clock.advance(1 / 240)
            got.extend(gate.read_batch())
        assert [int(s.emg[0]) for s in got] == list(range(1, 201))
        assert all(s.valid for s in got) and dev.counters["dropped"] == 0
        assert gate.counters["fresh_samples"] == 200
    finally:
        robot.close()
        gate.close()


def test_block_samples_sharing_one_reading_are_each_still_checked() -> None:
    dev = BatchDevice()
    gate, clock = opened(dev)
    rows = np.ones((3, EMG_CHANNELS))
    # a good block: every sample passes, the time stamp of each one is still looked at
    dev.pending = Sample.emg_block([0.01, math.nan, 0.03], [0.0], [0.0], [0.0], rows)
    dev.pending[1] = Sample(math.nan, *(dev.pending[0].position,) * 3, rows[1])  # same arrays
    clock.advance(0.001)
    batch = gate.read_batch()
    assert [s.valid for s in batch] == [True, False, True]
    # a reading over the sensor range shared by a whole block fails every sample
    dev.pending = Sample.emg_block([0.04, 0.05], [0.0], [0.0], [11.0], rows[:2])
    clock.advance(0.001)
    assert [s.valid for s in gate.read_batch()] == [False, False]
    # the next batch shares nothing with the last pass: a new bad reading is caught
    good = Sample.emg_block([0.06], [0.0], [0.0], [0.0], rows[:1])[0]
    dev.pending = [good, Sample(0.07, good.position, good.velocity, np.array([math.inf]), rows[0])]
    clock.advance(0.001)
    assert [s.valid for s in gate.read_batch()] == [True, False]
