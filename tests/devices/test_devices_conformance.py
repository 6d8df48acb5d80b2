"""Device conformance, parametrized over every backend (the idea of Gymnasium's env checker).

Every device: constructor has no side effects (no socket, no thread), status
CLOSED → WAITING/OK → CLOSED, ``read()`` never blocks, samples have the
profile's DOF count and an advancing ``t``, commands are accepted, close is
idempotent (also before open), the device reopens, and behind SafetyLimits
the status goes OK → STALE (no fresh data) → OK (data back).

Sim devices of every registered level are included automatically.
"""

from __future__ import annotations

import importlib
import math
import socket
import threading
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from devtest_helpers import PointMassDevice, make_samples, wait_for

import devices.base
from devices.base import Command, Device, DeviceStatus, Sample
from devices.registry import InputDrivenDevice
from devices.replay import ReplayDevice
from devices.safety import SafetyLimits
from devices.udp import UDPDevice, encode_sample
from game.runtime.loop import ManualClock
from levels.base import registered

DT = 0.01


@dataclass
class Case:
    """How to build one backend and make it produce its next sample."""

    make: Callable[[], Device]
    feed: Callable[[Any, int], None]  # (device, k): make sample k available
    asynchronous: bool = False  # samples arrive on a device thread
    cleanup: Callable[[], None] = lambda: None


def _sim_feed(dev: Any, k: int) -> None:
    dev.drive(np.zeros(dev.profile.n_dof))
    dev.advance(DT)


def _pointmass() -> Case:
    return Case(PointMassDevice, _sim_feed)


def _replay() -> Case:
    samples = make_samples(200, DT)
    return Case(lambda: ReplayDevice(samples), _sim_feed)


def _input_driven() -> Case:
    return Case(lambda: InputDrivenDevice(PointMassDevice(), ("keyboard",)), _sim_feed)


def _safety_wrapped() -> Case:
    clock = ManualClock()

    def feed(dev: SafetyLimits, k: int) -> None:
        clock.advance(DT)
        _sim_feed(dev.inner, k)

    return Case(lambda: SafetyLimits(PointMassDevice(), clock), feed)


def _udp(queue: int = 1) -> Case:
    robot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    robot.bind(("127.0.0.1", 0))

    def feed(dev: UDPDevice, k: int) -> None:
        n = dev.profile.n_dof
        robot.sendto(encode_sample(k + 1, (k + 1) * DT, [0.0] * n, [0.0] * n, [0.0] * n),
                     dev.local_address)  # fmt: skip

    return Case(
        lambda: UDPDevice(PointMassDevice().profile, rate_hz=100.0, queue=queue),
        feed,
        True,
        robot.close,
    )


def _lsl() -> Case:
    try:
        import pylsl

        pylsl.local_clock()
    except Exception as exc:
        pytest.skip(f"liblsl cannot run here: {exc}")
    from devices.lsl import LSLDevice

    source = f"mt-conf-{uuid.uuid4().hex}"
    info = pylsl.StreamInfo("motortrain-conformance", "Force", 2, 100.0, "float32", source)
    holder = [pylsl.StreamOutlet(info)]
    if not pylsl.resolve_bypred(f"source_id='{source}'", 1, 3.0):
        pytest.skip("LSL stream discovery does not work on this host")

    def feed(dev: Any, k: int) -> None:
        holder[0].push_sample([float(k), -float(k)])

    return Case(
        lambda: LSLDevice(PointMassDevice().profile, stream_type=None, source_id=source,
                          fields=("force",)),
        feed,
        True,
        holder.clear,
    )  # fmt: skip


def _registered_levels() -> dict[str, Any]:
    """The registered games, importing every game package that is present.

    Under pytest, ``tests/levels`` (no ``__init__.py``) can shadow the real
    ``levels`` package as a namespace package, so ``levels/__init__.py``
    never runs; import the game subpackages directly in that case.
    """
    import levels

    if getattr(levels, "__file__", None) is None:
        root = Path(devices.base.__file__).resolve().parents[1] / "levels"
        for pkg in sorted(p.parent.name for p in root.glob("*/__init__.py")):
            importlib.import_module(f"levels.{pkg}")
    return registered()


def _level_sim(spec_name: str) -> Callable[[], Case]:
    def build() -> Case:
        spec = _registered_levels()[spec_name]
        return Case(lambda: spec.make_device(spec.default_config()), _sim_feed)

    return build


CASES: dict[str, Callable[[], Case]] = {
    "pointmass": _pointmass,
    "replay": _replay,
    "input-driven": _input_driven,
    "safety-wrapped": _safety_wrapped,
    "udp": _udp,
    "udp-queue4": lambda: _udp(queue=4),  # the registry's default for a 240 Hz game
    "lsl": _lsl,
}
CASES.update({f"level-sim:{name}": _level_sim(name) for name in sorted(_registered_levels())})


@pytest.fixture(params=sorted(CASES))
def case(request: pytest.FixtureRequest):
    c = CASES[request.param]()
    yield c
    c.cleanup()


def _next_sample(dev: Any, case: Case, k: int, after: float | None) -> Sample:
    """Feed sample k and return the first sample read whose t is later than ``after``."""
    got: list[Sample] = []

    def seen() -> bool:
        if case.asynchronous:
            case.feed(dev, k)
        s = dev.read()
        if s is not None and (after is None or s.t > after):
            got.append(s)
            return True
        return False

    if not case.asynchronous:
        case.feed(dev, k)
        assert seen(), "a simulated device must have a new sample right after advance()"
    else:
        wait_for(seen, "a sample from the device thread")
    return got[0]


def _nonblocking_read(dev: Any) -> Sample | None:
    out: list[Any] = []
    worker = threading.Thread(target=lambda: out.append(dev.read()), daemon=True)
    worker.start()
    worker.join(5.0)
    assert not worker.is_alive(), "read() blocked"
    return out[0]


def test_constructor_has_no_side_effects(case: Case, monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("a device constructor must not open sockets or start threads")

    monkeypatch.setattr(socket, "socket", refuse)
    monkeypatch.setattr(threading.Thread, "start", refuse)
    dev = case.make()
    monkeypatch.undo()
    assert dev.status is DeviceStatus.CLOSED
    assert isinstance(dev, Device)
    assert dev.profile.n_dof >= 1 and isinstance(dev.name, str)
    dev.close()  # closing a never-opened device is harmless
    dev.close()
    assert dev.status is DeviceStatus.CLOSED


def test_protocol_life_cycle(case: Case) -> None:
    dev = case.make()
    n = dev.profile.n_dof
    dev.open()
    try:
        assert dev.status in (DeviceStatus.WAITING, DeviceStatus.OK)
        first = _nonblocking_read(dev)
        assert first is None or isinstance(first, Sample)
        s1 = _next_sample(dev, case, 0, None if first is None else first.t)
        s2 = _next_sample(dev, case, 1, s1.t)
        for s in (s1, s2):
            assert s.n_dof == n and s.velocity.size == n and s.force.size == n
            assert np.isfinite(s.t)
        assert s2.t > s1.t
        assert dev.status is DeviceStatus.OK
        assert isinstance(_nonblocking_read(dev), Sample)
        dev.command(Command.safe())
        dev.command(Command(force=np.zeros(n)))
        lo, hi = dev.profile.damping_range
        dev.command(Command(damping=np.full(n, lo)))
    finally:
        dev.close()
    assert dev.status is DeviceStatus.CLOSED
    dev.close()  # idempotent
    assert dev.status is DeviceStatus.CLOSED
    _nonblocking_read(dev)  # after close: no exception
    dev.command(Command.safe())


def test_reopen_after_close(case: Case) -> None:
    dev = case.make()
    dev.open()
    dev.close()
    dev.open()
    try:
        _next_sample(dev, case, 5, None)
    finally:
        dev.close()


def test_status_transitions_behind_safety(case: Case) -> None:
    dev = case.make()
    if isinstance(dev, SafetyLimits):
        dev = dev.inner
        case = Case(lambda: dev, _sim_feed)
    clock = ManualClock()
    safety = SafetyLimits(dev, clock)
    assert safety.status is DeviceStatus.CLOSED
    safety.open()
    try:
        assert safety.status is DeviceStatus.WAITING
        last = None
        for k in range(3):
            s = _next_sample(dev, case, k, last)
            last = s.t
            clock.advance(DT)
            got = safety.read()
            assert got is not None and got.valid
        assert safety.status is DeviceStatus.OK
        # no fresh data for longer than the watchdog timeout
        clock.advance(dev.profile.stale_after_s * 1.5)
        safety.read()
        assert safety.status is DeviceStatus.STALE
        sent = safety.command(Command(force=np.full(dev.profile.n_dof, 1.0)))
        assert sent.force is None and sent.position is None
        # data is back
        s = _next_sample(dev, case, 10, last)
        clock.advance(DT)
        safety.read()
        assert safety.status is DeviceStatus.OK
        assert safety.assistance_scale <= 1.0
        kinds = [k for k, _ in safety.drain_events()]
        assert "device_stale" in kinds and "device_ok" in kinds
    finally:
        safety.close()
    assert safety.status is DeviceStatus.CLOSED


@pytest.mark.parametrize("spec_name", sorted(_registered_levels()))
def test_no_game_parameter_changes_the_device_limits(spec_name: str) -> None:
    # real backends take their limits from the game's simulated device: every
    # parameter of the game's table, at either end of its range, leaves them alone
    from levels.params import ParameterError, apply_overrides

    spec = _registered_levels()[spec_name]
    base = spec.default_config()
    profile = spec.make_device(base).profile
    tried = 0
    for name, row in spec.parameters().items():
        if row.type not in (int, float):
            continue
        for end in (row.min, row.max):
            if end is None or not math.isfinite(end):
                continue
            try:
                config = apply_overrides(base, {name: end})
            except ParameterError:  # an end the config's own cross-checks refuse
                continue
            assert spec.make_device(config).profile == profile, (name, end)
            tried += 1
    assert tried > 0
