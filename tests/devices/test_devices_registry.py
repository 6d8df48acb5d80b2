"""Device registry: names, options, input sources, replay from the session store."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from devtest_helpers import PointMassDevice, make_samples

from adaptation.engine import Performance
from adaptation.state import AdaptState
from devices.base import DeviceStatus
from devices.lsl import LSLDevice
from devices.registry import (
    DEVICE_HELP,
    DEVICE_NAMES,
    DeviceOptionError,
    InputDrivenDevice,
    input_sources,
    make_device,
)
from devices.replay import ReplayDevice
from devices.safety import SafetyLimits
from devices.udp import UDPDevice
from game.loop import ManualClock


@dataclass(frozen=True)
class FakeSpec:
    """The two LevelSpec members the registry uses."""

    control_hz: int = 600

    def make_device(self, config: object) -> PointMassDevice:
        return PointMassDevice()


SPEC = FakeSpec()


def test_names_and_help() -> None:
    assert DEVICE_NAMES == ("sim", "keyboard", "mouse", "gamepad", "udp", "lsl", "replay")
    assert set(DEVICE_HELP) == set(DEVICE_NAMES)


def test_unknown_name_lists_valid_ones() -> None:
    with pytest.raises(KeyError, match="valid devices: sim, keyboard, mouse"):
        make_device("robot", SPEC, None, {})


def test_sim_is_the_level_device_with_all_inputs() -> None:
    dev = make_device("sim", SPEC, None, {})
    assert isinstance(dev, PointMassDevice)
    assert input_sources(dev) == ("keyboard", "mouse", "gamepad")


@pytest.mark.parametrize("name", ["keyboard", "mouse", "gamepad"])
def test_input_devices_are_the_sim_played_by_one_source(name: str) -> None:
    dev = make_device(name, SPEC, None, {})
    assert isinstance(dev, InputDrivenDevice) and dev.name == name
    assert input_sources(dev) == (name,)
    assert input_sources(SafetyLimits(dev, ManualClock())) == (name,)  # through the wrapper
    dev.open()
    dev.drive(np.array([1.0, 0.0]))
    dev.advance(0.1)
    assert dev.read().velocity[0] > 0 and dev.status is DeviceStatus.OK
    assert dev.x == dev.inner.x  # other attributes reach the simulation
    dev.close()
    assert dev.status is DeviceStatus.CLOSED


def test_options_are_checked() -> None:
    with pytest.raises(DeviceOptionError, match="valid options: none"):
        make_device("sim", SPEC, None, {"port": "1"})
    with pytest.raises(DeviceOptionError, match="valid options: host, port, robot, rate, queue"):
        make_device("udp", SPEC, None, {"prot": "1"})
    with pytest.raises(DeviceOptionError, match=r"port=70000 outside \[0, 65535\]"):
        make_device("udp", SPEC, None, {"port": "70000"})
    with pytest.raises(DeviceOptionError, match="not a int"):
        make_device("udp", SPEC, None, {"port": "x"})
    with pytest.raises(DeviceOptionError, match="HOST:PORT"):
        make_device("udp", SPEC, None, {"robot": "9000"})
    with pytest.raises(DeviceOptionError, match="fields must be"):
        make_device("lsl", SPEC, None, {"fields": "force+torque"})


def test_udp_from_options_binds_nothing_until_open() -> None:
    dev = make_device("udp", SPEC, None, {"port": "0", "robot": "127.0.0.1:9999", "queue": "10"})
    assert isinstance(dev, UDPDevice) and dev.queue == 10
    assert dev.robot == ("127.0.0.1", 9999) and dev.rate_hz == 600.0
    assert dev.host == "127.0.0.1" and dev.local_address is None
    assert dev.profile == PointMassDevice().profile  # limits from the level's device
    dev.open()
    try:
        assert dev.local_address[0] == "127.0.0.1"
    finally:
        dev.close()


def test_udp_queue_defaults_to_the_ticks_of_one_frame() -> None:
    # 600 Hz control, 60 Hz frames: a burst of 10 ticks, each with its own sample
    assert make_device("udp", SPEC, None, {"port": "0"}).queue == 10
    assert make_device("udp", SPEC, None, {"port": "0"}, frame_hz=300).queue == 2
    assert make_device("udp", SPEC, None, {"port": "0", "queue": "1"}).queue == 1


def test_udp_default_frame_rate_is_the_sessions() -> None:
    session = pytest.importorskip("game.session")
    from devices.registry import DEFAULT_FRAME_HZ

    assert session.FRAME_HZ == DEFAULT_FRAME_HZ


@pytest.mark.parametrize("name", ["udp", "lsl"])
def test_watchdog_options_only_tighten_the_profile(name: str) -> None:
    base = PointMassDevice().profile  # stale_after_s 0.05 s, resume_ramp_s 0.5 s
    dev = make_device(name, SPEC, None, {"stale_after": "0.02", "ramp": "2.5"})
    assert dev.profile.stale_after_s == 0.02 and dev.profile.resume_ramp_s == 2.5
    assert dev.profile.max_force == base.max_force  # nothing else changes
    gate = SafetyLimits(dev, ManualClock())
    assert gate.profile.resume_ramp_s == 2.5  # the safety gate enforces it
    for option, value, why in [
        ("stale_after", "0.5", "outside"),  # a longer timeout than the device's
        ("stale_after", "0", "must be > 0"),
        ("stale_after", "nan", "outside"),
        ("ramp", "0.1", "outside"),  # a shorter ramp than the device's
        ("ramp", "inf", "outside"),
        ("ramp", "soon", "not a float"),
    ]:
        with pytest.raises(DeviceOptionError, match=why):
            make_device(name, SPEC, None, {option: value})
    with pytest.raises(DeviceOptionError, match="unknown option"):
        make_device("sim", SPEC, None, {"ramp": "2"})


def test_lsl_from_options() -> None:
    dev = make_device("lsl", SPEC, None, {"fields": "force+position", "timeout": "0.5"})
    assert isinstance(dev, LSLDevice)
    assert dev.fields == ("force", "position") and dev.stream_type == "EMG"
    assert dev.resolve_timeout_s == 0.5
    by_id = make_device("lsl", SPEC, None, {"source_id": "amp-1"})
    assert by_id.stream_type is None and by_id.source_id == "amp-1"


def test_replay_needs_a_session_and_a_database(tmp_path: Path) -> None:
    with pytest.raises(DeviceOptionError, match="session=ID"):
        make_device("replay", SPEC, None, {})
    with pytest.raises(DeviceOptionError, match="no session database"):
        make_device("replay", SPEC, None, {"session": "1", "db": str(tmp_path / "none.db")})


def test_replay_plays_a_recorded_session(tmp_path: Path) -> None:
    store_mod = pytest.importorskip("game.store")
    from levels.base import StepResult

    db = tmp_path / "sessions.db"
    store = store_mod.SessionStore(db)
    sid = store.start_session("S01", "test", "sim", "training", 1, {})
    recorder = store.recorder(sid)
    recorded = make_samples(50, 0.01)
    for s in recorded:
        recorder.record(s.t, s, AdaptState(), StepResult(Performance()))
    recorder.close("complete", 0.0, 0.5, {})
    empty = store.start_session("S01", "test", "sim", "training", 2, {})
    store.end_session(empty, "complete", 0.0, 0.0, {})
    store.close()

    with pytest.raises(DeviceOptionError, match="no session 999"):
        make_device("replay", SPEC, None, {"session": "999", "db": str(db)})
    with pytest.raises(DeviceOptionError, match="no recorded samples"):
        make_device("replay", SPEC, None, {"session": str(empty), "db": str(db)})
    dev = make_device("replay", SPEC, None, {"session": str(sid), "db": str(db)})
    assert isinstance(dev, ReplayDevice)
    dev.open()
    played = []
    for _ in recorded:
        dev.advance(0.01)
        played.append(dev.read())
    assert all(a.equals(b) for a, b in zip(played, recorded, strict=True))
