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
    DeviceContext,
    DeviceEntry,
    DeviceOptionError,
    InputDrivenDevice,
    OptionSpec,
    device_entries,
    device_entry,
    input_sources,
    legacy_input_sources,
    legacy_note,
    make_device,
    register_device,
)
from devices.replay import Recording, ReplayDevice
from devices.safety import SafetyLimits
from devices.udp import UDPDevice
from game.runtime.loop import ManualClock


@dataclass(frozen=True)
class FakeSpec:
    """The two LevelSpec members the registry uses."""

    control_hz: int = 600

    def make_device(self, config: object) -> PointMassDevice:
        return PointMassDevice()


SPEC = FakeSpec()


def test_names_and_help() -> None:
    assert DEVICE_NAMES == (
        "sim",
        "keyboard",
        "mouse",
        "gamepad",
        "udp",
        "lsl",
        "replay",
        "emgfile",
    )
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
    with pytest.raises(
        DeviceOptionError, match="valid options: host, port, robot, key, rate, queue"
    ):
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
    from devices.registry import DEFAULT_FRAME_HZ
    from game.runtime.options import FRAME_HZ

    assert FRAME_HZ == DEFAULT_FRAME_HZ


@pytest.mark.parametrize("name", ["udp", "lsl"])
def test_watchdog_options_only_tighten_the_profile(name: str) -> None:
    base = PointMassDevice().profile  # stale_after_s 0.05 s, resume_ramp_s 0.5 s
    layout = {"fields": "position"} if name == "lsl" else {}  # it reads no EMG
    dev = make_device(name, SPEC, None, {"stale_after": "0.02", "ramp": "2.5", **layout})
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
            make_device(name, SPEC, None, {option: value, **layout})
    with pytest.raises(DeviceOptionError, match="unknown option"):
        make_device("sim", SPEC, None, {"ramp": "2"})


def test_lsl_from_options() -> None:
    dev = make_device("lsl", SPEC, None, {"fields": "force+position", "timeout": "0.5"})
    assert isinstance(dev, LSLDevice)
    assert dev.fields == ("force", "position") and dev.stream_type == "EMG"
    assert dev.resolve_timeout_s == 0.5
    by_id = make_device("lsl", SPEC, None, {"source_id": "amp-1", "fields": "position"})
    assert by_id.stream_type is None and by_id.source_id == "amp-1"
    # a device without EMG channels would read an EMG stream as zeros for every DOF
    with pytest.raises(DeviceOptionError, match="reads no EMG.*fields=position"):
        make_device("lsl", SPEC, None, {"type": "EMG"})


def _store_context(db: Path) -> DeviceContext:
    import game.store as store_mod
    return DeviceContext(load_recording=store_mod.recording_loader(db))


def test_replay_needs_a_session_and_a_database(tmp_path: Path) -> None:
    ctx = _store_context(tmp_path / "none.db")
    with pytest.raises(DeviceOptionError, match="session=ID"):
        make_device("replay", SPEC, None, {}, ctx)
    with pytest.raises(DeviceOptionError, match="no session database"):
        make_device("replay", SPEC, None, {"session": "1"}, ctx)
    with pytest.raises(DeviceOptionError, match="no session store"):
        make_device("replay", SPEC, None, {"session": "1"})  # nothing to load it from


def test_replay_plays_a_recorded_session(tmp_path: Path) -> None:
    import game.store as store_mod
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

    ctx = _store_context(db)
    with pytest.raises(DeviceOptionError, match="no session 999"):
        make_device("replay", SPEC, None, {"session": "999"}, ctx)
    with pytest.raises(DeviceOptionError, match="no recorded samples"):
        make_device("replay", SPEC, None, {"session": str(empty)}, ctx)
    dev = make_device("replay", SPEC, None, {"session": str(sid)}, ctx)
    assert isinstance(dev, ReplayDevice)
    assert dev.recording.game == "test" and dev.recording.session_id == sid
    dev.open()
    played = []
    for _ in recorded:
        dev.advance(0.01)
        played.append(dev.read())
    assert all(a.equals(b) for a, b in zip(played, recorded, strict=True))


def test_replay_refuses_another_games_recording() -> None:
    recording = Recording(tuple(make_samples(5, 0.01)), game="tunnels", session_id=7)
    ctx = DeviceContext(load_recording=lambda sid: recording)

    @dataclass(frozen=True)
    class NamedSpec(FakeSpec):
        name: str = "mirror-square"

    with pytest.raises(DeviceOptionError, match="recorded with tunnels, not mirror-square"):
        make_device("replay", NamedSpec(), None, {"session": "7"}, ctx)
    dev = make_device("replay", SPEC, None, {"session": "7"}, ctx)  # a spec without a name
    assert dev.recording is recording


def test_entries_carry_help_and_typed_option_tables() -> None:
    names = [e.name for e in device_entries()]
    assert names == list(DEVICE_NAMES)
    udp = device_entry("udp")
    port = udp.option("port")
    assert port is not None and port.type is int and (port.min, port.max) == (0, 65535)
    assert all(o.help for e in device_entries() for o in e.options)
    assert udp.parse_options({"port": "0", "rate": "250"}) == {"port": 0, "rate": 250.0}
    with pytest.raises(KeyError, match="valid devices"):
        device_entry("robot")


def test_a_registered_device_is_built_with_its_options() -> None:
    built = []

    def factory(spec, config, options, ctx):
        built.append((options, ctx.frame_hz))
        return PointMassDevice()

    entry = DeviceEntry(
        "probe-dev",
        "a test device",
        (
            OptionSpec("gain", float, 0.0, 2.0, help="gain"),
            OptionSpec("mode", str, choices=("a", "b"), help="mode"),
        ),
        factory,
    )
    register_device(entry)
    try:
        with pytest.raises(ValueError, match="already registered"):
            register_device(entry)
        from devices.registry import device_help, device_names

        assert "probe-dev" in device_names() and device_help()["probe-dev"] == "a test device"
        make_device("probe-dev", SPEC, None, {"gain": "1.5", "mode": "b"}, frame_hz=120)
        assert built == [({"gain": 1.5, "mode": "b"}, 120)]
        with pytest.raises(DeviceOptionError, match=r"gain=3 outside \[0, 2\]"):
            make_device("probe-dev", SPEC, None, {"gain": "3"})
        with pytest.raises(DeviceOptionError, match="mode='c' is not one of a, b"):
            make_device("probe-dev", SPEC, None, {"mode": "c"})
    finally:
        from devices import registry

        registry._ENTRIES.pop("probe-dev")


def test_legacy_input_names_map_to_input_sources() -> None:
    for name in ("keyboard", "mouse", "gamepad"):
        assert legacy_input_sources(name) == (name,)
        note = legacy_note(name)
        assert note is not None and f"--input {name}" in note
    for name in ("sim", "udp", "lsl", "replay", "nonsense"):
        assert legacy_input_sources(name) is None and legacy_note(name) is None


def test_wrappers_expose_the_innermost_device() -> None:
    from devices.base import Drivable, Reseedable, unwrap

    sim = PointMassDevice()
    dev = make_device("keyboard", SPEC, None, {})
    gate = SafetyLimits(dev, ManualClock())
    assert dev.unwrapped is gate.unwrapped is unwrap(gate) is unwrap(dev) is dev.inner
    assert unwrap(sim) is sim
    assert isinstance(unwrap(gate), Drivable) and not isinstance(object(), Drivable)
    assert isinstance(sim, Reseedable) is hasattr(sim, "reseed")
