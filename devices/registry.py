"""Device registry: a device name (CLI ``--device``, menu) → a Device for one level.

Each device is a :class:`DeviceEntry`: its name, a one-line help, a table of
options (:class:`OptionSpec`: type, range or choices, help) and a factory.
:func:`make_device` checks ``--device NAME:key=value,...`` against the table
(one-line :class:`DeviceOptionError` naming the option and its range) and
calls the factory; nothing is opened or bound here. Built-in entries:

- ``sim`` (default): the level's simulated device; every input source plays.
- ``udp``: a real robot over UDP (docs/protocols.md).
- ``lsl``: a Lab Streaming Layer inlet.
- ``replay``: a recorded session, loaded through ``context.load_recording``
  (the session reads its store; this package never opens it).
- ``emgfile``: an sEMG recording (a session folder of the shared layout or a
  plain CSV) played at its rate (``devices.emg_replay``).
- ``keyboard`` / ``mouse`` / ``gamepad``: legacy names, kept working: the
  level's simulated device played only through that input source. The input
  source is a session option now (``--input``); :func:`legacy_input_sources`
  maps a legacy name to its sources and :func:`legacy_note` says so.

Every real backend takes its limits from the level's simulated device
profile (the model of the hardware the level was designed for); options can
never raise a limit. A new device registers itself with :func:`register_device`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from devices.base import Device, DeviceProfile, DeviceStatus, unwrap
from devices.safety import check_profile

#: the input hub's sources (``--input all``, and what a device allows by default)
INPUT_SOURCES: tuple[str, ...] = ("keyboard", "mouse", "gamepad")
LEGACY_INPUT_DEVICES: tuple[str, ...] = INPUT_SOURCES
#: the camera input (``--input camera:...``, devices.camera): it adds ``InputState.hands``
CAMERA_SOURCE = "camera"
#: the sources of a camera session: the grip keys and the gamepad still work
CAMERA_SOURCES: tuple[str, ...] = ("keyboard", "gamepad", CAMERA_SOURCE)

DEFAULT_UDP_PORT = 50500
#: the rendered frame rate the session runs its ticks in bursts of (game.runtime.session.FRAME_HZ)
DEFAULT_FRAME_HZ = 60


class DeviceOptionError(ValueError):
    """A device option was refused; the message names the option and what is valid."""


@dataclass(frozen=True)
class OptionSpec:
    """One option of a device (``--device NAME:name=value``).

    Attributes:
        name: the option key.
        type: ``int``, ``float`` or ``str``, or a parser ``str -> value``
            raising ValueError with a short reason.
        min, max: inclusive range for numbers (None: unbounded).
        choices: the allowed values (None: any).
        help: one line, with the unit and the default.
    """

    name: str
    type: type | Callable[[str], Any] = str
    min: float | None = None
    max: float | None = None
    choices: tuple[Any, ...] | None = None
    help: str = ""

    def parse(self, device: str, raw: str) -> Any:
        """``raw`` converted and checked; DeviceOptionError names option and range."""
        kind = self.type
        try:
            value = kind(raw)
        except ValueError as exc:
            if kind in (int, float, str):
                why = f"is not a {kind.__name__}"
            else:
                why = f"is not valid ({exc})" if str(exc) else "is not valid"
            msg = f"device {device!r}: option {self.name}={raw!r} {why}"
            raise DeviceOptionError(msg) from None
        if self.min is not None or self.max is not None:
            lo = -math.inf if self.min is None else self.min
            hi = math.inf if self.max is None else self.max
            if not lo <= value <= hi:  # NaN fails too
                raise DeviceOptionError(
                    f"device {device!r}: option {self.name}={raw} outside [{lo:g}, {hi:g}]"
                )
        if self.choices is not None and value not in self.choices:
            allowed = ", ".join(str(c) for c in self.choices)
            raise DeviceOptionError(
                f"device {device!r}: option {self.name}={raw!r} is not one of {allowed}"
            )
        return value


@dataclass(frozen=True)
class DeviceContext:
    """What the session hands a device factory besides the level and its config.

    Attributes:
        load_recording: ``session_id -> devices.replay.Recording``; raises
            LookupError (unknown session) or OSError (no store). None when
            the caller has no session store.
        frame_hz: rate of the session's bursts of ticks, Hz.
    """

    load_recording: Callable[[int], Any] | None = None
    frame_hz: int = DEFAULT_FRAME_HZ


#: a factory gets the level spec, its config, the parsed options and the context
Factory = Callable[[Any, Any, Mapping[str, Any], DeviceContext], Device]


@dataclass(frozen=True)
class DeviceEntry:
    """A device the registry can build.

    Attributes:
        name: the ``--device`` name.
        help: one line for the menu and ``--help``.
        options: the option table; anything else is refused.
        factory: builds the device (no side effects: the session opens it).
        input_sources: for the legacy input names, the only sources that play it.
    """

    name: str
    help: str
    options: tuple[OptionSpec, ...]
    factory: Factory
    input_sources: tuple[str, ...] = ()

    def option(self, key: str) -> OptionSpec | None:
        for spec in self.options:
            if spec.name == key:
                return spec
        return None

    def parse_options(self, options: Mapping[str, str]) -> dict[str, Any]:
        """Every option converted and range-checked; unknown keys are refused."""
        valid = [o.name for o in self.options]
        bad = sorted(set(options) - set(valid))
        if bad:
            allowed = ", ".join(valid) if valid else "none"
            raise DeviceOptionError(
                f"device {self.name!r}: unknown option(s) {', '.join(bad)}; "
                f"valid options: {allowed}"
            )
        out: dict[str, Any] = {}
        for key, raw in options.items():
            spec = self.option(key)
            assert spec is not None
            out[key] = spec.parse(self.name, str(raw))
        return out


_ENTRIES: dict[str, DeviceEntry] = {}


def register_device(entry: DeviceEntry, *, replace: bool = False) -> DeviceEntry:
    """Add ``entry`` to the registry (ValueError if the name is taken, unless ``replace``)."""
    if not entry.name or ":" in entry.name or "," in entry.name:
        raise ValueError(f"device name {entry.name!r} must be non-empty without ':' or ','")
    if entry.name in _ENTRIES and not replace:
        raise ValueError(f"device {entry.name!r} is already registered")
    names = [o.name for o in entry.options]
    if len(set(names)) != len(names):
        raise ValueError(f"device {entry.name!r}: option names repeat: {names}")
    _ENTRIES[entry.name] = entry
    return entry


def device_entries() -> tuple[DeviceEntry, ...]:
    """Every registered device, in registration order."""
    return tuple(_ENTRIES.values())


def device_entry(name: str) -> DeviceEntry:
    """The entry of ``name``; KeyError listing the valid names."""
    entry = _ENTRIES.get(name)
    if entry is None:
        raise KeyError(f"unknown device {name!r}; valid devices: {', '.join(_ENTRIES)}")
    return entry


def device_names() -> tuple[str, ...]:
    return tuple(_ENTRIES)


def device_help() -> dict[str, str]:
    return {e.name: e.help for e in _ENTRIES.values()}


def __getattr__(name: str) -> Any:
    # DEVICE_NAMES / DEVICE_HELP: read-only views of the registry for older callers
    if name == "DEVICE_NAMES":
        return device_names()
    if name == "DEVICE_HELP":
        return device_help()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def make_device(
    name: str,
    spec: Any,
    config: Any,
    options: Mapping[str, str] | None,
    context: DeviceContext | None = None,
    frame_hz: int | None = None,
) -> Device:
    """Build the device ``name`` for the level ``spec`` with ``config``.

    Nothing is opened or bound here; the session calls ``open()``.
    ``frame_hz`` (Hz, default ``context.frame_hz``) is the rate of the
    session's bursts of ticks; the UDP queue defaults to
    ``max(1, spec.control_hz // frame_hz)`` ticks per burst.

    Raises:
        KeyError: unknown device name (the message lists the valid ones).
        DeviceOptionError: an unknown or invalid option, or a recording that
            cannot be loaded.
    """
    entry = device_entry(name)
    parsed = entry.parse_options(dict(options or {}))
    ctx = context if context is not None else DeviceContext()
    if frame_hz is not None:
        ctx = dataclasses.replace(ctx, frame_hz=int(frame_hz))
    return entry.factory(spec, config, parsed, ctx)


# ------------------------------------------------------------------ input sources
class InputDrivenDevice:
    """A simulated device that only the given input sources may play.

    It delegates everything to the wrapped simulation and adds
    ``input_sources`` for the app's :class:`~devices.input_hub.InputHub`.
    """

    def __init__(self, sim: Any, sources: tuple[str, ...]) -> None:
        self.inner = sim
        self.input_sources = sources
        self.name = f"{sources[0]}" if len(sources) == 1 else getattr(sim, "name", "sim")
        self.profile: DeviceProfile = sim.profile
        # bound methods: no extra Python frame on the per-tick calls
        self.read = sim.read
        self.command = sim.command
        self.drive = sim.drive
        self.advance = sim.advance
        if hasattr(sim, "reseed"):
            self.reseed = sim.reseed

    @property
    def unwrapped(self) -> Any:
        """The innermost device (the level's simulation)."""
        return unwrap(self.inner)

    def open(self) -> None:
        self.inner.open()

    def close(self) -> None:
        self.inner.close()

    @property
    def status(self) -> DeviceStatus:
        return self.inner.status

    def __getattr__(self, name: str) -> Any:
        # anything else a level's simulation offers (e.g. its physics state for the view)
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)


def input_sources(device: Any) -> tuple[str, ...]:
    """The input sources that may play ``device`` (all of them unless it says otherwise).

    Looks through wrappers such as SafetyLimits (their ``inner`` device, down to
    ``unwrapped``).
    """
    inner = device
    for _ in range(16):
        sources = getattr(inner, "input_sources", None)
        if sources:
            return tuple(sources)
        nxt = getattr(inner, "inner", None)
        if nxt is None or nxt is inner:
            break
        inner = nxt
    return INPUT_SOURCES


def legacy_input_sources(name: str) -> tuple[str, ...] | None:
    """The input sources a legacy ``--device keyboard|mouse|gamepad`` stands for.

    None for every other device name (those leave the input option alone).
    """
    entry = _ENTRIES.get(name)
    if entry is None or not entry.input_sources:
        return None
    return entry.input_sources


def legacy_note(name: str) -> str | None:
    """A one-line note for a legacy input device name, pointing to ``--input``."""
    sources = legacy_input_sources(name)
    if sources is None:
        return None
    return (
        f"--device {name} is the simulated device played with the {'/'.join(sources)} only; "
        f"the input is a session option now: use --input {','.join(sources)}"
    )


# ------------------------------------------------------------------ option parsers
def _address(raw: str) -> tuple[str, int]:
    host, sep, port = raw.rpartition(":")
    if not sep or not host:
        raise ValueError("robot must be HOST:PORT")
    try:
        number = int(port)
    except ValueError:
        raise ValueError("robot must be HOST:PORT with a numeric port") from None
    if not 1 <= number <= 65535:
        raise ValueError(f"robot port {number} outside [1, 65535]")
    from devices.udp import check_host

    return check_host(host, "robot host"), number


def _host(raw: str) -> str:
    from devices.udp import check_host

    return check_host(raw)


def _key_file(raw: str) -> bytes:
    from devices.udp import load_key

    return load_key(raw)


def _fields(raw: str) -> tuple[str, ...]:
    from devices.lsl import check_fields

    return check_fields(tuple(f for f in raw.split("+") if f))


def _text(raw: str) -> str:
    if not raw.strip():
        raise ValueError("must not be empty")
    return raw


_WATCHDOG_OPTIONS = (
    OptionSpec(
        "stale_after",
        float,
        0.0,
        None,
        help="watchdog timeout, s; only shorter than the profile's stale_after_s",
    ),
    OptionSpec(
        "ramp",
        float,
        0.0,
        60.0,
        help="resume ramp, s; only longer than the profile's resume_ramp_s, at most 60",
    ),
)


def _safety_profile(name: str, options: Mapping[str, Any], profile: DeviceProfile) -> DeviceProfile:
    """``profile`` with the watchdog options applied; they may only make it safer.

    ``stale_after`` (s, 0 < value <= the profile's ``stale_after_s``) shortens
    the watchdog timeout; ``ramp`` (s, the profile's ``resume_ramp_s`` <=
    value <= 60) lengthens the resume ramp.
    """
    changes: dict[str, Any] = {}  # DeviceProfile fields: floats, or tuples per DOF
    if "stale_after" in options:
        value = options["stale_after"]
        limit = profile.stale_after_s
        if not value <= limit:
            raise DeviceOptionError(
                f"device {name!r}: option stale_after={value:g} outside [0, {limit:g}]"
            )
        if not value > 0:
            raise DeviceOptionError(f"device {name!r}: option stale_after must be > 0 s")
        changes["stale_after_s"] = value
    if "ramp" in options:
        value = options["ramp"]
        if not profile.resume_ramp_s <= value <= 60.0:
            raise DeviceOptionError(
                f"device {name!r}: option ramp={value:g} outside [{profile.resume_ramp_s:g}, 60]"
            )
        changes["resume_ramp_s"] = value
    if not changes:
        return profile
    tightened = dataclasses.replace(profile, **changes)
    check_profile(tightened, profile)  # never looser than the device
    return tightened


# ------------------------------------------------------------------ factories
def _make_sim(spec: Any, config: Any, options: Mapping[str, Any], ctx: DeviceContext) -> Device:
    return spec.make_device(config)


def _legacy_input_factory(source: str) -> Factory:
    def factory(spec: Any, config: Any, options: Mapping[str, Any], ctx: DeviceContext) -> Device:
        return InputDrivenDevice(spec.make_device(config), (source,))

    return factory


def _make_udp(spec: Any, config: Any, options: Mapping[str, Any], ctx: DeviceContext) -> Device:
    from devices.udp import UDPDevice

    profile = _safety_profile("udp", options, spec.make_device(config).profile)
    burst = max(1, int(spec.control_hz) // max(1, int(ctx.frame_hz)))
    try:
        return UDPDevice(
            profile,
            host=options.get("host", "127.0.0.1"),
            port=options.get("port", DEFAULT_UDP_PORT),
            robot=options.get("robot"),
            rate_hz=options.get("rate", float(spec.control_hz)),
            queue=options.get("queue", burst),
            version=options.get("version"),
            control_hz=float(spec.control_hz),
            key=options.get("key"),
        )
    except ValueError as exc:  # e.g. a bind address off loopback without robot= or key=
        raise DeviceOptionError(f"device 'udp': {exc}") from None


def _make_lsl(spec: Any, config: Any, options: Mapping[str, Any], ctx: DeviceContext) -> Device:
    from devices.lsl import LSLDevice

    profile = _safety_profile("lsl", options, spec.make_device(config).profile)
    for key in ("type", "name", "source_id"):  # refused here, not first in open()
        if "'" in str(options.get(key) or ""):
            raise DeviceOptionError(f"device 'lsl': {key} must not contain quotes")
    if not options.get("fields") and profile.emg_channels is None:
        # an EMG stream would give this game zeros for every DOF it reads
        raise DeviceOptionError(
            f"device 'lsl': {getattr(spec, 'title', 'this game')} reads no EMG; map a "
            f"stream's channels to its {profile.n_dof} DOF with fields=position[,velocity,force]"
        )
    try:
        return LSLDevice(
            profile,
            stream_type=options.get("type", "EMG" if "source_id" not in options else None),
            stream_name=options.get("name"),
            source_id=options.get("source_id"),
            fields=options.get("fields", ()),
            resolve_timeout_s=options.get("timeout", 1.0),
            network=options.get("network", "loopback"),
        )
    except ValueError as exc:
        raise DeviceOptionError(f"device 'lsl': {exc}") from None


def _make_replay(spec: Any, config: Any, options: Mapping[str, Any], ctx: DeviceContext) -> Device:
    from devices.replay import ReplayDevice

    if "session" not in options:
        raise DeviceOptionError("device 'replay': give the recorded session as session=ID")
    if ctx.load_recording is None:
        raise DeviceOptionError("device 'replay': no session store to load the recording from")
    session_id = options["session"]
    try:
        recording = ctx.load_recording(session_id)
    except (LookupError, OSError, ValueError) as exc:
        raise DeviceOptionError(f"device 'replay': {exc.args[0] if exc.args else exc}") from None
    game = getattr(spec, "name", None)
    if game is not None and recording.game and recording.game != game:
        raise DeviceOptionError(
            f"device 'replay': session {session_id} was recorded with {recording.game}, "
            f"not {game}; replay it with {recording.game}"
        )
    if not recording.samples:
        raise DeviceOptionError(f"device 'replay': session {session_id} has no recorded samples")
    profile = spec.make_device(config).profile
    return ReplayDevice(recording, profile if profile.n_dof == recording.n_dof else None)


register_device(
    DeviceEntry(
        "sim",
        "the game's simulated device, played with any input or the virtual player",
        (),
        _make_sim,
    )
)
for _source in LEGACY_INPUT_DEVICES:
    register_device(
        DeviceEntry(
            _source,
            f"the simulated device played with the {_source} only (legacy: --input {_source})",
            (),
            _legacy_input_factory(_source),
            input_sources=(_source,),
        )
    )
register_device(
    DeviceEntry(
        "udp",
        "a robot over UDP "
        "(host, port, robot=HOST:PORT, key=FILE, rate, queue, version, stale_after, ramp)",
        (
            OptionSpec("host", _host, help="local bind address, default 127.0.0.1"),
            OptionSpec("port", int, 0, 65535, help="local port, default 50500; 0 = any free port"),
            OptionSpec(
                "robot",
                _address,
                help="the robot's HOST:PORT (samples only from it); default the first sender",
            ),
            OptionSpec(
                "key",
                _key_file,
                help="a key file (hex, chmod 600): HMAC-SHA256 on every packet, both ways",
            ),
            OptionSpec("rate", float, 1, 1e4, help="command rate, Hz; default the control rate"),
            OptionSpec(
                "queue",
                int,
                1,
                1024,
                help="samples and commands kept in order; default the ticks per frame",
            ),
            OptionSpec(
                "version",
                int,
                choices=(1, 2),
                help="protocol version of the commands; default: the robot's",
            ),
            *_WATCHDOG_OPTIONS,
        ),
        _make_udp,
    )
)
register_device(
    DeviceEntry(
        "lsl",
        "a Lab Streaming Layer stream "
        "(type, name, source_id, fields, timeout, network, stale_after, ramp)",
        (
            OptionSpec("type", _text, help="LSL stream type, default EMG"),
            OptionSpec("name", _text, help="LSL stream name"),
            OptionSpec("source_id", _text, help="LSL source id (the most specific selector)"),
            OptionSpec("fields", _fields, help="channel blocks joined by +, e.g. force+position"),
            OptionSpec("timeout", float, 0.01, 60, help="s per resolve attempt, default 1"),
            OptionSpec(
                "network",
                str,
                choices=("loopback", "lab"),
                help="loopback (default: this machine only) or lab (liblsl's lsl_api.cfg)",
            ),
            *_WATCHDOG_OPTIONS,
        ),
        _make_lsl,
    )
)


def _make_emgfile(spec: Any, config: Any, options: Mapping[str, Any], ctx: DeviceContext) -> Device:
    from devices.emg_files import EmgFileError
    from devices.emg_replay import EmgFileDevice, load_emg

    if "path" not in options:
        raise DeviceOptionError("device 'emgfile': give the recording as path=DIR_OR_FILE")
    rate = options.get("rate", 200.0)
    try:
        samples, _labels = load_emg(options["path"], rate)
    except EmgFileError as exc:
        raise DeviceOptionError(f"device 'emgfile': {exc}") from None
    wanted = getattr(config, "emg_rate", None)
    if wanted is not None and abs(float(wanted) - rate) > 1e-6:
        raise DeviceOptionError(
            f"device 'emgfile': the recording is at {rate:g} Hz but the game expects "
            f"{float(wanted):g} Hz; add --set emg_rate={rate:g}"
        )
    profile = spec.make_device(config).profile
    return EmgFileDevice(
        samples, rate, profile, source=str(options["path"]), loop=bool(options.get("loop", 0))
    )


register_device(
    DeviceEntry(
        "replay",
        "a recorded session played back (session=ID, db=PATH)",
        (
            OptionSpec("session", int, 1, 2**63 - 1, help="the recorded session's id (required)"),
            OptionSpec(
                "db", _text, help="session database, default the per-user one (read by the session)"
            ),
        ),
        _make_replay,
    )
)
register_device(
    DeviceEntry(
        "emgfile",
        "an sEMG recording played at its rate (path=DIR_OR_FILE, rate, loop)",
        (
            OptionSpec("path", _text, help="a session folder (0/1/2.txt) or one CSV/.txt file"),
            OptionSpec(
                "rate", float, 1.0, 1e5, help="the recording's sample rate, Hz, default 200"
            ),
            OptionSpec("loop", int, 0, 1, help="1: start again at the end, default 0"),
        ),
        _make_emgfile,
    )
)
