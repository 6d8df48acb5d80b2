"""LSL inlet: channel-layout conversion (no network) and a loopback outlet."""

from __future__ import annotations

import math
import uuid

import numpy as np
import pytest
from devtest_helpers import wait_for

from devices.base import Command, DeviceProfile, DeviceStatus
from devices.lsl import LSLDevice, check_fields, lsl_to_sample
from devices.safety import SafetyLimits
from game.runtime.loop import ManualClock

PROFILE = DeviceProfile(n_dof=2, stale_after_s=0.1)


# ------------------------------------------------------------ conversion


def test_emg_layout_puts_every_channel_in_emg() -> None:
    s = lsl_to_sample(2.5, [1, -2, 3, 4], 2)
    assert s.t == 2.5 and s.valid
    assert s.emg.tolist() == [1.0, -2.0, 3.0, 4.0]
    assert s.position.tolist() == [0.0, 0.0] and s.force.tolist() == [0.0, 0.0]


def test_force_then_position_layout_and_rest_emg() -> None:
    s = lsl_to_sample(1.0, [1, 2, 3, 4, 9], 2, ("force", "position"))
    assert s.force.tolist() == [1.0, 2.0]
    assert s.position.tolist() == [3.0, 4.0]
    assert s.velocity.tolist() == [0.0, 0.0]
    assert s.emg.tolist() == [9.0]


def test_nan_channel_makes_an_invalid_sample() -> None:
    assert not lsl_to_sample(1.0, [math.nan, 0.0], 2, ("force",)).valid


def test_too_few_channels_is_refused() -> None:
    with pytest.raises(ValueError, match="needs 4 channels"):
        lsl_to_sample(1.0, [1, 2, 3], 2, ("force", "position"))


@pytest.mark.parametrize("fields", [("force", "force"), ("torque",)])
def test_bad_layouts(fields: tuple[str, ...]) -> None:
    with pytest.raises(ValueError):
        check_fields(fields)


def test_constructor_does_not_touch_lsl(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "pylsl", None)  # importing it would now fail
    dev = LSLDevice(PROFILE, source_id="x")
    assert dev.status is DeviceStatus.CLOSED and dev.read() is None
    with pytest.raises(RuntimeError, match="pylsl"):
        dev.open()
    dev.close()


def test_quotes_in_selectors_are_refused() -> None:
    with pytest.raises(ValueError, match="quotes"):
        LSLDevice(PROFILE, stream_name="a' or name='b")._predicate()


# ------------------------------------------------------------ loopback


def _lsl_or_skip():
    try:
        import pylsl

        pylsl.local_clock()
        return pylsl
    except Exception as exc:  # no liblsl on this machine
        pytest.skip(f"liblsl cannot run here: {exc}")


@pytest.fixture
def outlet_factory():
    pylsl = _lsl_or_skip()

    def make(source_id: str, channels: int = 6):
        info = pylsl.StreamInfo("motortrain-test", "EMG", channels, 200.0, "float32", source_id)
        return pylsl.StreamOutlet(info)

    return pylsl, make


def _connected_device(
    pylsl, make, fields=("force",), profile: DeviceProfile = PROFILE
) -> tuple[LSLDevice, object, str]:
    source = f"mt-{uuid.uuid4().hex}"
    outlet = make(source)
    # bounded check that discovery works on this host's loopback at all
    if not pylsl.resolve_bypred(f"source_id='{source}'", 1, 3.0):
        pytest.skip("LSL stream discovery does not work on this host")
    dev = LSLDevice(profile, stream_type=None, source_id=source, fields=fields)
    dev.open()
    wait_for(lambda: dev.stream_info is not None, "inlet")
    return dev, outlet, source


def test_loopback_stream_arrives_as_samples(outlet_factory) -> None:
    pylsl, make = outlet_factory
    # a long wall-clock timeout: a loaded machine must not turn the status STALE here
    dev, outlet, _ = _connected_device(
        pylsl, make, profile=DeviceProfile(n_dof=2, stale_after_s=30)
    )
    try:
        assert dev.stream_info["channels"] == 6
        k = 0

        def pushed_and_seen() -> bool:
            nonlocal k
            k += 1
            outlet.push_sample([k, -k, 1, 2, 3, 4])
            s = dev.read()
            return s is not None and s.force[0] >= 3

        wait_for(pushed_and_seen, "samples through LSL")
        s = dev.read()
        assert s.valid and s.force[1] == -s.force[0]
        assert s.emg.tolist() == [1.0, 2.0, 3.0, 4.0]
        assert abs(s.t - pylsl.local_clock()) < 60.0  # LSL time base, corrected
        assert dev.status is DeviceStatus.OK
        batch = dev.read_batch()  # every converted sample since open, in order
        assert batch and batch[-1].emg.tolist() == [1.0, 2.0, 3.0, 4.0]
        firsts = [b.force[0] for b in batch]
        assert firsts == sorted(firsts) and firsts[-1] == s.force[0]
        dev.command(Command(force=np.zeros(2)))
        assert dev.counters["commands_dropped"] == 1
    finally:
        dev.close()
        dev.close()
    assert dev.status is DeviceStatus.CLOSED


def test_lost_stream_goes_stale_and_never_raises(outlet_factory) -> None:
    pylsl, make = outlet_factory
    dev, outlet, _ = _connected_device(pylsl, make)
    outlets = [outlet]
    del outlet
    clock = ManualClock()
    safety = SafetyLimits(dev, clock)
    try:
        k = 0

        def fresh() -> bool:
            nonlocal k
            k += 1
            outlets[0].push_sample([k, k, 0, 0, 0, 0])
            clock.advance(0.01)
            safety.read()
            return safety.status is DeviceStatus.OK

        wait_for(fresh, "fresh samples")
        outlets.clear()  # the amplifier is switched off: the outlet is destroyed
        for _ in range(30):
            clock.advance(0.01)
            safety.read()
        assert safety.stale
        assert safety.command(Command(force=np.ones(2))).force is None
        wait_for(lambda: dev.status is DeviceStatus.STALE, "device-side stale")
    finally:
        safety.close()


def test_stream_started_after_the_game_is_picked_up(outlet_factory) -> None:
    pylsl, make = outlet_factory
    source = f"mt-late-{uuid.uuid4().hex}"
    dev = LSLDevice(PROFILE, stream_type=None, source_id=source, resolve_timeout_s=0.2)
    dev.open()
    try:
        wait_for(lambda: dev.counters["resolves"] >= 2, "resolve attempts without a stream")
        assert dev.read() is None and dev.status is DeviceStatus.WAITING
        outlet = make(source, channels=3)  # the amplifier is switched on mid-session
        if not pylsl.resolve_bypred(f"source_id='{source}'", 1, 3.0):
            pytest.skip("LSL stream discovery does not work on this host")

        def seen() -> bool:
            outlet.push_sample([1.0, 2.0, 3.0])
            return dev.read() is not None

        wait_for(seen, "samples from the late stream")
        assert dev.read().emg.tolist() == [1.0, 2.0, 3.0]
    finally:
        dev.close()


def test_stream_with_too_few_channels_is_reported(outlet_factory) -> None:
    pylsl, make = outlet_factory
    source = f"mt-narrow-{uuid.uuid4().hex}"
    outlet = make(source, channels=1)
    if not pylsl.resolve_bypred(f"source_id='{source}'", 1, 3.0):
        pytest.skip("LSL stream discovery does not work on this host")
    dev = LSLDevice(PROFILE, stream_type=None, source_id=source, fields=("force",),
                    resolve_timeout_s=1.0)  # fmt: skip
    try:
        with pytest.raises(OSError, match="needs 2") as info:
            dev.open()  # the stream is there: refused at once, in one line
        assert "\n" not in str(info.value)
        outlet.push_sample([1.0])
        assert dev.read() is None and dev.status is DeviceStatus.CLOSED
    finally:
        dev.close()


# ------------------------------------------------------------ 2 kHz EMG, every sample


@pytest.mark.parametrize("tick_hz", [240.0, 600.0])
def test_2khz_emg_reaches_a_slower_game_without_loss(outlet_factory, tick_hz: float) -> None:
    """A 2 kHz, 8-channel EMG outlet over loopback; the game reads batches at ``tick_hz``.

    Channel 0 carries the sample index: the batches, joined, must be 0..N-1
    exactly (none lost, none twice, in order) with increasing timestamps.
    """
    import threading
    import time

    pylsl = _lsl_or_skip()
    rate, n_samples = 2000.0, 2000
    source = f"mt-emg-{uuid.uuid4().hex}"
    info = pylsl.StreamInfo("motortrain-emg", "EMG", 8, rate, "float32", source)
    outlet = pylsl.StreamOutlet(info)
    if not pylsl.resolve_bypred(f"source_id='{source}'", 1, 3.0):
        pytest.skip("LSL stream discovery does not work on this host")
    profile = DeviceProfile(n_dof=1, stale_after_s=30.0)  # a loaded machine must not go stale
    dev = LSLDevice(profile, stream_type=None, source_id=source)
    dev.open()
    clock = ManualClock()
    gate = SafetyLimits(dev, clock)
    gate.open()
    try:
        wait_for(lambda: dev.stream_info is not None, "inlet")

        def warmed_up() -> bool:  # the inlet's data connection is up once a sample arrives
            outlet.push_sample([-1.0] * 8)
            time.sleep(0.01)
            return bool(dev.read_batch())

        wait_for(warmed_up, "the first sample")
        time.sleep(0.05)
        dev.read_batch()  # drop the warm-up samples
        t0 = pylsl.local_clock()

        def stream() -> None:  # real time: 2 kHz in 5 ms chunks
            start = time.monotonic()
            for k in range(n_samples):
                outlet.push_sample([float(k)] + [0.5] * 7, t0 + k / rate)
                if k % 10 == 9:
                    time.sleep(max(0.0, start + (k + 1) / rate - time.monotonic()))

        pusher = threading.Thread(target=stream, daemon=True)
        pusher.start()
        got = []
        dt = 1.0 / tick_hz

        def tick() -> bool:
            clock.advance(dt)
            batch = gate.read_batch()
            got.extend(s for s in batch if s.emg[0] >= 0)
            time.sleep(dt)
            return len(got) >= n_samples

        wait_for(tick, "every sample", timeout=30.0)
        pusher.join(timeout=5.0)
        assert [int(s.emg[0]) for s in got] == list(range(n_samples))
        assert all(s.valid for s in got) and dev.counters["dropped"] == 0
        times = [s.t for s in got]
        assert all(b > a for a, b in zip(times, times[1:], strict=False))
        assert gate.counters["fresh_samples"] >= n_samples
    finally:
        gate.close()
