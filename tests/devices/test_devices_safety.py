"""SafetyLimits: clamps, NaN handling, force rate, watchdog, resume ramp."""

from __future__ import annotations

import math

import numpy as np
import pytest
from devtest_helpers import PointMassDevice
from hypothesis import given
from hypothesis import strategies as st

from devices.base import Command, DeviceProfile, DeviceStatus, Sample
from devices.safety import SafetyLimits, check_profile, safe_command
from game.runtime.loop import ManualClock

DT = 1.0 / 600.0


def make(profile: DeviceProfile | None = None) -> tuple[SafetyLimits, PointMassDevice, ManualClock]:
    dev = PointMassDevice()
    clock = ManualClock()
    safety = SafetyLimits(dev, clock, profile)
    safety.open()
    return safety, dev, clock


def tick(safety: SafetyLimits, dev: PointMassDevice, clock: ManualClock, dt: float = DT) -> None:
    clock.advance(dt)
    dev.advance(dt)
    safety.read()


def arr(*v: float) -> np.ndarray:
    return np.array(v, dtype=float)


def frozen(*v: float) -> np.ndarray:
    a = arr(*v)
    a.flags.writeable = False
    return a


def running() -> tuple[SafetyLimits, PointMassDevice, ManualClock]:
    safety, dev, clock = make()
    tick(safety, dev, clock)
    return safety, dev, clock


# ---------------------------------------------------------------- profile


def test_default_profile_is_device_profile() -> None:
    dev = PointMassDevice()
    assert SafetyLimits(dev, ManualClock()).profile is dev.profile


@pytest.mark.parametrize(
    "change",
    [
        {"max_force": 6.0},
        {"max_force_rate": 1000.0},
        {"max_stiffness": 51.0},
        {"damping_range": (0.0, 3.0)},
        {"damping_range": (-0.1, 1.0)},
        {"position_range": (-2.0, 1.0)},
        {"stale_after_s": 1.0},
        {"resume_ramp_s": 0.1},
        {"n_dof": 3},
    ],
)
def test_profile_cannot_raise_limits(change: dict) -> None:
    dev = PointMassDevice()
    base = dev.profile
    fields = {k: getattr(base, k) for k in base.__dataclass_fields__}
    fields.update(change)
    with pytest.raises(ValueError, match="raises device limits"):
        SafetyLimits(dev, ManualClock(), DeviceProfile(**fields))


def test_a_game_cannot_swap_the_enforced_profile() -> None:
    safety, dev, clock = running()
    with pytest.raises(AttributeError):
        safety.profile = DeviceProfile(n_dof=2, max_force=1e6)  # type: ignore[misc]
    clock.advance(1.0)
    tick(safety, dev, clock)
    assert safety.command(Command(force=arr(1e6, 0.0))).force.tolist() == [5.0, 0.0]


def test_tighter_profile_is_accepted_and_used() -> None:
    dev = PointMassDevice()
    tight = DeviceProfile(
        n_dof=2, max_force=1.0, max_force_rate=100.0, damping_range=(0.1, 1.0),
        safe_damping=0.5, position_range=(-0.5, 0.5), max_stiffness=10.0,
        stale_after_s=0.05, resume_ramp_s=0.5,
    )  # fmt: skip
    check_profile(tight, dev.profile)
    clock = ManualClock()
    safety = SafetyLimits(dev, clock, tight)
    safety.open()
    tick(safety, dev, clock, 0.02)
    sent = safety.command(Command(force=arr(4.0, -4.0)))
    assert sent.force.tolist() == [1.0, -1.0]


# ------------------------------------------------------------- clamping


def test_in_range_command_passes_through_unchanged() -> None:
    safety, dev, clock = running()
    cmd = Command(force=frozen(0.1, -0.1), damping=frozen(0.3, 0.4))
    sent = safety.command(cmd)
    # the same values, in arrays the gate owns (the caller's could still change)
    assert sent.force.tolist() == [0.1, -0.1] and sent.damping.tolist() == [0.3, 0.4]
    assert sent.force is not cmd.force and sent.damping is not cmd.damping
    assert dev.commands[-1] is sent
    assert safety.drain_events() == []


def test_writeable_arrays_are_copied_so_later_changes_never_reach_the_device() -> None:
    # the UDP thread encodes the command later: a level reusing its buffer must not be
    # able to slip an unchecked value past the gate
    safety, dev, clock = running()
    force, damping = arr(0.1, -0.1), arr(0.3, 0.4)
    sent = safety.command(Command(force=force, damping=damping))
    force[:] = 1e9
    damping[:] = -5.0
    assert dev.commands[-1] is sent
    assert sent.force.tolist() == [0.1, -0.1] and sent.damping.tolist() == [0.3, 0.4]
    assert not sent.force.flags.writeable and not sent.damping.flags.writeable
    assert safety.drain_events() == []  # nothing was clamped


def test_clamps_every_field_and_reports_once() -> None:
    safety, dev, clock = running()
    clock.advance(1.0)  # the rate limit allows 100 N now
    dev.advance(DT)
    safety.read()
    cmd = Command(
        force=arr(9.0, -0.2),
        position=arr(3.0, -3.0),
        damping=arr(5.0, -1.0),
        stiffness=arr(500.0, -5.0),
    )
    sent = safety.command(cmd)
    assert sent.force.tolist() == [5.0, -0.2]
    assert sent.position.tolist() == [1.0, -1.0]
    assert sent.damping.tolist() == [2.0, 0.0]
    assert sent.stiffness.tolist() == [50.0, 0.0]
    assert dev.commands[-1] is sent
    kinds = [(k, d["field"]) for k, d in safety.drain_events() if k == "clamp"]
    assert sorted(f for _, f in kinds) == ["damping", "force", "position", "stiffness"]
    ev = {"force": ([9.0, -0.2], [5.0, -0.2])}
    tick(safety, dev, clock)
    safety.command(cmd)
    assert safety.drain_events() == []  # still clamped: no new event
    assert safety.counters["clamped_force"] == 2
    tick(safety, dev, clock)
    safety.command(Command(force=arr(4.99, 0.0)))
    tick(safety, dev, clock)
    safety.command(cmd)
    events = [d for k, d in safety.drain_events() if k == "clamp" and d["field"] == "force"]
    assert [(d["requested"], d["sent"]) for d in events] == [ev["force"]]


def clamp_log(safety: SafetyLimits) -> list[tuple]:
    """(kind, field, requested or commands) of the clamp events since the last drain."""
    out = []
    for kind, data in safety.drain_events():
        if kind == "clamp":
            out.append((kind, data["field"], data["requested"]))
        elif kind == "clamp_end":
            out.append((kind, data["field"], data["commands"]))
    return out


def test_every_new_clamped_damping_set_point_is_logged() -> None:
    # mirror-square updates its damping once per window: each out-of-range
    # update must be on record, not only the first of an episode
    safety, dev, clock = running()
    for d in (5.0, 5.0, 7.0, 7.0, -1.0):
        tick(safety, dev, clock)
        safety.command(Command(damping=arr(d, 1.0)))
    assert clamp_log(safety) == [
        ("clamp", "damping", [5.0, 1.0]),
        ("clamp", "damping", [7.0, 1.0]),
        ("clamp", "damping", [-1.0, 1.0]),
    ]
    assert safety.counters["clamped_damping"] == 5
    tick(safety, dev, clock)
    safety.command(Command(damping=arr(1.0, 1.0)))  # back in range: the episode ends
    assert clamp_log(safety) == [("clamp_end", "damping", 5)]
    tick(safety, dev, clock)
    safety.command(Command(damping=arr(5.0, 1.0)))  # a new episode logs again
    assert clamp_log(safety) == [("clamp", "damping", [5.0, 1.0])]


def test_saturated_force_is_one_episode_and_a_dropped_field_ends_it() -> None:
    safety, dev, clock = running()
    clock.advance(1.0)  # the rate limit allows 100 N now
    for f in (9.0, 10.0, 11.0):
        tick(safety, dev, clock)
        safety.command(Command(force=arr(f, 0.0), damping=arr(5.0, 0.0)))
    log = clamp_log(safety)
    assert log == [("clamp", "force", [9.0, 0.0]), ("clamp", "damping", [5.0, 0.0])]
    clock.advance(0.1)  # room for the rate limit
    tick(safety, dev, clock)
    safety.command(Command(force=arr(4.0, 0.0)))  # force in range, damping no longer sent
    assert sorted(clamp_log(safety)) == [("clamp_end", "damping", 3), ("clamp_end", "force", 3)]


def test_explicit_safe_command_closes_open_clamp_episodes() -> None:
    safety, dev, clock = running()
    safety.command(Command(damping=arr(5.0, 0.0)))
    safety.command(Command.safe())
    assert clamp_log(safety) == [("clamp", "damping", [5.0, 0.0]), ("clamp_end", "damping", 1)]


def test_force_rate_limit() -> None:
    safety, dev, clock = running()
    tick(safety, dev, clock, 0.01)  # 0.01 s since the last command -> 1 N allowed
    sent = safety.command(Command(force=arr(5.0, -5.0)))
    step = 100.0 * (0.01 + DT)  # rate x time since open
    assert sent.force.tolist() == pytest.approx([step, -step])
    tick(safety, dev, clock, 0.01)
    sent = safety.command(Command(force=arr(5.0, -5.0)))
    assert sent.force.tolist() == pytest.approx([step + 1.0, -step - 1.0])
    # "no force" in a command (here damping only) is also reached at the limited rate
    tick(safety, dev, clock, 0.01)
    sent = safety.command(Command(damping=arr(0.3, 0.3)))
    assert sent.force.tolist() == pytest.approx([step, -step])
    assert sent.damping.tolist() == [0.3, 0.3]
    assert any(k == "clamp" and d["field"] == "force_rate" for k, d in safety.drain_events())
    # the explicit safe command drops the force at once and keeps the safe damping
    tick(safety, dev, clock, 0.01)
    sent = safety.command(Command.safe())
    assert sent.force is None and sent.damping.tolist() == [0.5, 0.5]
    tick(safety, dev, clock, 0.01)
    sent = safety.command(Command(force=arr(5.0, -5.0)))
    assert sent.force.tolist() == pytest.approx([1.0, -1.0])  # rising again from 0 N


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("field", ["force", "position", "damping", "stiffness"])
def test_nonfinite_command_becomes_safe(field: str, bad: float) -> None:
    safety, dev, clock = running()
    sent = safety.command(Command(**{field: arr(0.0, bad)}))
    assert sent.damping.tolist() == [0.5, 0.5]
    assert sent.force is None and sent.position is None and sent.stiffness is None
    assert dev.commands[-1] is sent
    assert safety.counters["nonfinite_commands"] == 1
    assert [k for k, _ in safety.drain_events()] == ["invalid_command"]


def test_wrong_length_command_becomes_safe() -> None:
    safety, dev, clock = running()
    sent = safety.command(Command(force=arr(1.0, 1.0, 1.0)))
    assert sent.force is None
    assert safety.counters["bad_shape_commands"] == 1


def test_huge_finite_values_are_clamped_not_overflowed() -> None:
    safety, dev, clock = running()
    tick(safety, dev, clock, 1.0)
    sent = safety.command(Command(force=arr(1e308, 1e308), damping=arr(1e308, 1e308)))
    assert sent.force.tolist() == [5.0, 5.0]
    assert sent.damping.tolist() == [2.0, 2.0]


def test_safe_command_without_safe_damping() -> None:
    profile = DeviceProfile(n_dof=3)
    assert safe_command(profile).is_safe()


# ----------------------------------------------------- hypothesis properties

values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, 1e308, -1e308, 5.0, -5.0, math.nan, math.inf]),
)
field_values = st.one_of(st.none(), st.lists(values, min_size=2, max_size=2))
commands = st.builds(
    lambda f, p, d, k: Command(
        force=None if f is None else np.array(f),
        position=None if p is None else np.array(p),
        damping=None if d is None else np.array(d),
        stiffness=None if k is None else np.array(k),
    ),
    field_values,
    field_values,
    field_values,
    field_values,
)
steps = st.lists(
    st.tuples(commands, st.sampled_from([0.0, DT, 0.01, 0.03]), st.booleans()),
    min_size=1,
    max_size=30,
)


def within_limits(sent: Command, profile: DeviceProfile) -> None:
    for name in ("force", "position", "damping", "stiffness"):
        v = getattr(sent, name)
        if v is not None:
            assert v.shape == (profile.n_dof,)
            assert np.isfinite(v).all(), (name, v)
    if sent.force is not None:
        assert (np.abs(sent.force) <= profile.max_force).all()
    if sent.position is not None:
        lo, hi = profile.position_range
        assert ((sent.position >= lo) & (sent.position <= hi)).all()
    if sent.damping is not None:
        lo, hi = profile.damping_range
        assert ((sent.damping >= lo) & (sent.damping <= hi)).all()
    if sent.stiffness is not None:
        assert ((sent.stiffness >= 0) & (sent.stiffness <= profile.max_stiffness)).all()


FAST = DeviceProfile(
    n_dof=2, max_force=5.0, max_force_rate=1e9, damping_range=(0.1, 2.0), safe_damping=0.5,
    position_range=(-1.0, 1.0), max_stiffness=50.0, stale_after_s=0.05, resume_ramp_s=0.0,
)  # fmt: skip


@given(steps, st.sampled_from(["default", "fast"]))
def test_any_command_sequence_stays_within_limits(seq: list, which: str) -> None:
    # "fast": no useful rate limit and no ramp, so the clamps alone must hold
    if which == "fast":
        dev = PointMassDevice(FAST)
        clock = ManualClock()
        safety = SafetyLimits(dev, clock)
        safety.open()
    else:
        safety, dev, clock = make()
    p = safety.profile
    prev_force = np.zeros(2)
    prev_t = clock.now()
    for cmd, dt, fresh in seq:
        clock.advance(dt)
        if fresh:
            dev.advance(DT)
        safety.read()
        n_safe = safety.counters["safe_commands"]
        sent = safety.command(cmd)
        assert dev.commands[-1] is sent
        within_limits(sent, p)
        force = np.zeros(2) if sent.force is None else sent.force
        if safety.counters["safe_commands"] == n_safe:  # limited, not replaced
            limit = p.max_force_rate * (clock.now() - prev_t) + 1e-9
            assert (np.abs(force - prev_force) <= limit).all()
        if safety.stale:
            assert sent.force is None and sent.stiffness is None and sent.position is None
        # the resume ramp bounds force while assistance comes back
        assert (np.abs(force) <= p.max_force * safety.assistance_scale + 1e-9).all()
        prev_force, prev_t = force, clock.now()


@given(st.lists(commands, min_size=1, max_size=10))
def test_stale_device_always_gets_the_safe_command(cmds: list[Command]) -> None:
    safety, dev, clock = running()
    clock.advance(0.2)  # no fresh sample for longer than stale_after_s
    safety.read()
    assert safety.stale and safety.status is DeviceStatus.STALE
    for cmd in cmds:
        clock.advance(DT)
        safety.read()  # the device repeats its old sample: not fresh
        sent = safety.command(cmd)
        assert sent.force is None and sent.position is None and sent.stiffness is None
        assert sent.damping.tolist() == [0.5, 0.5]
        assert dev.commands[-1] is sent


# ---------------------------------------------------------- watchdog/ramp


def test_watchdog_goes_stale_and_recovers_with_ramp() -> None:
    safety, dev, clock = running()
    assert safety.status is DeviceStatus.OK and not safety.stale
    safety.drain_events()
    # time passes but the sample's t does not advance
    for _ in range(30):
        clock.advance(DT)
        s = safety.read()
    assert not safety.stale  # 30/600 s = 0.05 s is not more than stale_after_s
    clock.advance(DT)
    s = safety.read()
    assert safety.stale and safety.status is DeviceStatus.STALE
    assert s is not None and not s.valid  # the level sees missing data
    assert [k for k, _ in safety.drain_events()] == ["device_stale"]
    assert safety.command(Command(force=arr(1.0, 1.0))).force is None
    assert safety.assistance_scale == 0.0
    # data is back: ramp 0 -> 1 over resume_ramp_s = 0.5 s
    tick(safety, dev, clock)
    assert not safety.stale
    assert [k for k, _ in safety.drain_events()] == ["device_ok"]
    clock.advance(0.25)
    dev.advance(0.25)
    safety.read()
    assert safety.assistance_scale == pytest.approx(0.5)
    sent = safety.command(Command(force=arr(4.0, -2.0)))
    assert sent.force.tolist() == pytest.approx([2.0, -1.0])
    clock.advance(0.3)
    dev.advance(0.3)
    safety.read()
    assert safety.assistance_scale == 1.0
    assert safety.command(Command(force=arr(4.0, -2.0))).force.tolist() == [4.0, -2.0]
    assert safety.counters["stale_episodes"] == 1


def test_no_data_yet_is_waiting_not_stale_and_the_first_sample_needs_no_ramp() -> None:
    safety, dev, clock = make()
    assert safety.status is DeviceStatus.WAITING
    clock.advance(0.2)  # a slow start (e.g. a loaded machine) before the first tick
    assert safety.read() is None
    assert not safety.stale  # the wait counts from the first use, not from open()
    assert safety.command(Command(force=arr(1.0, 1.0))).force is None  # no data yet: safe
    clock.advance(0.06)
    assert safety.read() is None
    assert safety.stale and safety.status is DeviceStatus.WAITING  # paused, waiting
    events = safety.drain_events()
    assert [k for k, _ in events] == ["device_waiting"]
    assert events[0][1]["since_s"] == pytest.approx(0.06)
    assert safety.counters["stale_episodes"] == 0
    tick(safety, dev, clock)  # the first sample
    assert not safety.stale and safety.assistance_scale == 1.0  # no resume ramp
    assert [(k, d["ramp_s"]) for k, d in safety.drain_events()] == [("device_ok", 0.0)]
    assert safety.counters["stale_episodes"] == 0


def test_invalid_samples_count_and_lead_to_stale() -> None:
    class NaNDevice(PointMassDevice):
        def read(self) -> Sample | None:
            return Sample.make(self.t, [math.nan, 0.0], [0.0, 0.0], [0.0, 0.0])

    dev = NaNDevice()
    clock = ManualClock()
    safety = SafetyLimits(dev, clock)
    safety.open()
    for _ in range(40):
        clock.advance(DT)
        dev.advance(DT)
        safety.read()
    assert safety.counters["invalid_samples"] == 40
    assert safety.stale
    kinds = [k for k, _ in safety.drain_events()]
    assert kinds.count("invalid_sample") == 1 and "device_stale" in kinds


def test_directly_built_nonfinite_sample_is_invalid() -> None:
    class Raw(PointMassDevice):
        def read(self) -> Sample | None:
            z = np.zeros(2)
            return Sample(self.t, np.array([0.0, math.inf]), z, z)

    dev = Raw()
    clock = ManualClock()
    safety = SafetyLimits(dev, clock)
    safety.open()
    tick(safety, dev, clock)
    assert safety.counters["invalid_samples"] == 1 and safety.counters["fresh_samples"] == 0


def test_command_alone_runs_the_watchdog() -> None:
    safety, dev, clock = running()
    clock.advance(0.1)
    sent = safety.command(Command(force=arr(1.0, 1.0)))
    assert safety.stale and sent.force is None


def test_lost_device_is_stale_at_once() -> None:
    safety, dev, clock = running()
    from devices.base import DeviceStatus as S

    dev._status = S.LOST
    clock.advance(DT)
    safety.read()
    assert safety.stale and safety.status is S.LOST
    assert safety.command(Command(force=arr(1.0, 1.0))).force is None


def test_backend_exceptions_never_escape() -> None:
    class Broken(PointMassDevice):
        def read(self) -> Sample | None:
            raise OSError("cable pulled")

        def command(self, cmd: Command) -> None:
            raise OSError("cable pulled")

        def close(self) -> None:
            raise OSError("cable pulled")

    dev = Broken()
    clock = ManualClock()
    safety = SafetyLimits(dev, clock)
    safety.open()
    assert safety.read() is None
    clock.advance(1.0)
    assert safety.read() is None
    assert safety.command(Command(force=arr(1.0, 1.0))).force is None
    assert safety.stale  # still no sample a second after the first read: held safe
    safety.close()
    safety.close()
    assert safety.counters["device_errors"] >= 3


def test_a_backend_failing_every_tick_logs_one_error_per_run() -> None:
    class Flaky(PointMassDevice):
        broken = True

        def read(self) -> Sample | None:
            if self.broken:
                raise OSError("cable pulled")
            return super().read()

    dev = Flaky()
    clock = ManualClock()
    safety = SafetyLimits(dev, clock)
    safety.open()
    for _ in range(50):
        tick(safety, dev, clock)
    errors = [d for k, d in safety.drain_events() if k == "device_error"]
    assert [d["where"] for d in errors] == ["read"]  # not 50 rows in the session's events
    assert safety.counters["device_errors"] == 50
    dev.broken = False
    tick(safety, dev, clock)
    dev.broken = True
    tick(safety, dev, clock)  # a new run of failures is logged again
    assert [k for k, _ in safety.drain_events()].count("device_error") == 1


def test_close_sends_safe_command_once() -> None:
    safety, dev, clock = running()
    safety.command(Command(force=arr(0.01, 0.0)))
    n = len(dev.commands)
    safety.close()
    assert len(dev.commands) == n + 1 and dev.commands[-1].force is None
    safety.close()
    assert len(dev.commands) == n + 1
    assert safety.status is DeviceStatus.CLOSED


def test_inner_is_reachable_for_simulation() -> None:
    safety, dev, clock = make()
    assert safety.inner is dev


def test_sequences_are_accepted_and_odd_shapes_refused() -> None:
    safety, dev, clock = running()
    sent = safety.command(Command(force=[0.001, -0.001]))  # a list, not an array
    assert isinstance(sent.force, np.ndarray) and sent.force.tolist() == [0.001, -0.001]
    assert dev.commands[-1] is sent
    for odd in (
        Command(force=np.zeros((2, 1))),
        Command(force=np.float64(1.0)),
        Command(damping=["a", "b"]),
        None,
        "stop",
    ):
        sent = safety.command(odd)  # type: ignore[arg-type]
        assert sent.force is None and sent.damping.tolist() == [0.5, 0.5]
    assert safety.counters["bad_shape_commands"] == 5
    assert safety.counters["commands"] == 6


def test_events_are_strict_json_even_for_nan_input() -> None:
    import json

    class NaNTime(PointMassDevice):
        def read(self) -> Sample | None:
            z = [0.0, 0.0]
            return Sample.make(math.nan if self.t > 0.02 else self.t, z, z, z)

    dev = NaNTime()
    clock = ManualClock()
    safety = SafetyLimits(dev, clock)
    safety.open()
    for k in range(60):
        clock.advance(DT)
        dev.advance(DT)
        safety.read()
        safety.command(Command(force=arr(math.nan if k % 2 else 1e9, 0.0)))
    events = safety.drain_events()
    kinds = {k for k, _ in events}
    assert {"invalid_sample", "invalid_command", "clamp", "device_stale"} <= kinds
    json.dumps(events, allow_nan=False)  # the recorder stores them as JSON


def test_wrong_samples_reach_the_level_flagged_invalid() -> None:
    class Liar(PointMassDevice):
        mode = "nan"

        def read(self) -> object:
            z = np.zeros(2)
            if self.mode == "nan":
                return Sample(self.t, np.array([math.nan, 0.0]), z, z)  # valid=True, yet NaN
            if self.mode == "dof":
                return Sample.make(self.t, [0.0] * 3, [0.0] * 3, [0.0] * 3)
            return object()  # not a sample at all

    for mode in ("nan", "dof", "junk"):
        dev = Liar()
        dev.mode = mode
        clock = ManualClock()
        safety = SafetyLimits(dev, clock)
        safety.open()
        tick(safety, dev, clock)
        got = safety.read()
        assert got is None or not got.valid, mode
        # a new (bad) object on every read: each one is counted
        assert safety.counters["invalid_samples"] == 2 and safety.status is DeviceStatus.WAITING


def test_fresh_samples_from_a_lost_backend_do_not_end_the_stale_spell() -> None:
    class Lost(PointMassDevice):
        lost = False

        @property
        def status(self) -> DeviceStatus:
            return DeviceStatus.LOST if self.lost else self._status

    dev = Lost()
    clock = ManualClock()
    safety = SafetyLimits(dev, clock)
    safety.open()
    tick(safety, dev, clock)
    dev.lost = True  # the backend reports the device gone, yet samples keep coming
    for _ in range(5):
        tick(safety, dev, clock)
    assert safety.stale and safety.counters["stale_episodes"] == 1


# ------------------------------------------------- remembered set points


def test_a_repeated_set_point_is_sent_as_before_and_a_changed_one_is_checked_again() -> None:
    # the gate remembers the last checked position/damping/stiffness request: the same
    # values skip the checks, anything else (a NaN, a buffer written in place) is
    # checked as on the first tick
    safety, dev, clock = running()
    damping = arr(0.5, 0.5)
    first = safety.command(Command(damping=damping))
    tick(safety, dev, clock)
    again = safety.command(Command(damping=arr(0.5, 0.5)))
    assert again.damping is first.damping  # the same checked array, reused
    damping[:] = (5.0, 0.5)  # the level's buffer, written in place
    tick(safety, dev, clock)
    sent = safety.command(Command(damping=damping))
    assert sent.damping.tolist() == [2.0, 0.5] and safety.counters["clamped_damping"] == 1
    tick(safety, dev, clock)
    safe_before = safety.counters["safe_commands"]
    safety.command(Command(damping=arr(0.5, float("nan"))))
    assert safety.counters["nonfinite_commands"] == 1
    assert safety.counters["safe_commands"] == safe_before + 1  # the safe command went
    tick(safety, dev, clock)
    sent = safety.command(Command(damping=arr(5.0, 0.5)))  # the clamped one again
    assert sent.damping.tolist() == [2.0, 0.5] and safety.counters["clamped_damping"] == 2
    log = clamp_log(safety)
    # the invalid command in between did not end the clamp episode, so one event
    assert log == [("clamp", "damping", [5.0, 0.5])]


def test_a_remembered_stiffness_still_follows_the_resume_ramp() -> None:
    safety, dev, clock = running()
    cmd = Command(position=arr(0.0, 0.0), stiffness=arr(20.0, 20.0))
    assert safety.command(cmd).stiffness.tolist() == [20.0, 20.0]
    clock.advance(1.0)  # silent: stale
    safety.read()
    assert safety.stale
    tick(safety, dev, clock)  # data back: the ramp starts
    seen = []
    for _ in range(3):
        tick(safety, dev, clock)
        seen.append(safety.command(cmd).stiffness.tolist()[0])
    scale = safety.assistance_scale
    assert 0.0 < seen[0] < seen[1] < seen[2] == pytest.approx(20.0 * scale)


# ---------------------------------------------------------------- short paths


@given(
    forces=st.lists(
        st.tuples(st.floats(-20.0, 20.0), st.floats(-20.0, 20.0)), min_size=1, max_size=30
    ),
    limits=st.tuples(st.floats(0.5, 5.0), st.floats(0.5, 5.0)),
    rates=st.tuples(st.floats(1.0, 100.0), st.floats(1.0, 100.0)),
)
def test_two_dof_force_with_per_dof_limits_is_clamped_then_rate_limited(
    forces, limits, rates
) -> None:
    """Each DOF of a two-DOF device: clamped to its own ±max_force, then moved at most
    max_force_rate·dt from what was sent last (the unrolled two-DOF path)."""
    from dataclasses import replace

    dev = PointMassDevice()
    profile = replace(dev.profile, max_force=limits, max_force_rate=rates)  # tighter only
    clock = ManualClock()
    safety = SafetyLimits(dev, clock, profile)
    safety.open()
    prev = [0.0, 0.0]
    last_now = clock.now()  # the rate limit counts from the gate's opening
    tick(safety, dev, clock)
    for f in forces:
        tick(safety, dev, clock)
        span = clock.now() - last_now
        want = []
        for i in range(2):
            c = min(max(f[i], -limits[i]), limits[i])
            step = rates[i] * span
            want.append(min(max(c, prev[i] - step), prev[i] + step))
        sent = safety.command(Command(force=arr(*f)))
        assert sent.force is not None
        assert sent.force.tolist() == pytest.approx(want, rel=0, abs=1e-12)
        prev, last_now = sent.force.tolist(), clock.now()


def test_a_set_point_over_bytes_is_known_by_identity_and_a_writeable_one_is_read_again() -> None:
    """The gate skips re-reading only an array whose values cannot change (a view of
    bytes, devices.base.immutable); an array that was writeable is read every time."""
    from devices.base import immutable

    safety, dev, clock = running()
    fixed = immutable([1.5, 0.5])
    for _ in range(3):
        tick(safety, dev, clock)
        assert safety.command(Command(damping=fixed)).damping.tolist() == [1.5, 0.5]
    plain = frozen(1.5, 0.5)
    tick(safety, dev, clock)
    safety.command(Command(damping=plain))
    plain.flags.writeable = True  # the level writes its buffer again
    plain[0] = 9.0  # beyond the range: clamped to 2.0
    tick(safety, dev, clock)
    assert safety.command(Command(damping=plain)).damping.tolist() == [2.0, 0.5]
    assert safety.counters["clamped_damping"] == 1
