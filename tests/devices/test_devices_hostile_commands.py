"""The safety gate under hostile commands.

Whatever a level hands to :meth:`SafetyLimits.command` - any type, shape or
dtype, huge integers in object arrays, views of buffers it keeps writing -
the gate returns (and sends) either a checked command or the safe command,
and never raises. Checked means: every field absent or a 1-D float array of
``n_dof`` finite values inside the profile's limits, the force within the
force-rate bound of the previous one, and no later write by the level can
change what was sent.
"""

from __future__ import annotations

import math

import numpy as np
from devtest_helpers import PointMassDevice
from hypothesis import given, settings
from hypothesis import strategies as st

from devices.base import Command, DeviceProfile
from devices.safety import SafetyLimits
from game.runtime.loop import ManualClock

DT = 1.0 / 300.0
PROFILE = DeviceProfile(
    n_dof=2,
    max_force=5.0,
    max_force_rate=100.0,
    damping_range=(0.0, 2.0),
    safe_damping=0.5,
    position_range=(-0.35, 1.75),
    max_stiffness=6.0,
    stale_after_s=0.05,
    resume_ramp_s=0.5,
)
FIELDS = ("force", "position", "damping", "stiffness")


class Checker:
    """A running gate on a point mass, and the invariants of everything it sent."""

    def __init__(self) -> None:
        self.dev = PointMassDevice(PROFILE)
        self.clock = ManualClock()
        self.gate = SafetyLimits(self.dev, self.clock)
        self.gate.open()
        self.prev_force = [0.0, 0.0]
        self.prev_t = self.clock.now()  # the force-rate bound runs from open()
        self.checked = 0
        self.tick()

    def tick(self) -> None:
        self.clock.advance(DT)
        self.dev.advance(DT)
        self.gate.read()

    def send(self, cmd: object) -> Command:
        self.tick()
        sent = self.gate.command(cmd)  # must not raise, whatever cmd is
        assert self.dev.commands[-1] is sent, "what is returned is what was sent"
        self.check(sent)
        return sent

    def check(self, sent: Command) -> None:
        assert isinstance(sent, Command)
        bounds = {
            "force": (-PROFILE.max_force, PROFILE.max_force),
            "position": PROFILE.position_range,
            "damping": PROFILE.damping_range,
            "stiffness": (0.0, PROFILE.max_stiffness),
        }
        for name in FIELDS:
            value = getattr(sent, name)
            if value is None:
                continue
            assert type(value) is np.ndarray and value.dtype == np.float64, name
            assert value.shape == (2,), name
            assert not value.flags.writeable, name
            lo, hi = bounds[name]
            for x in value.tolist():
                assert math.isfinite(x), (name, x)
                assert lo <= x <= hi, (name, x)
        passive = sent.force is None and sent.position is None and sent.stiffness is None
        if passive and (sent.damping is None or sent.damping.tolist() == [0.5, 0.5]):
            # the safe command, which drops the force at once by design
            self.prev_force = [0.0, 0.0]
            self.prev_t = self.clock.now()
        else:
            force = [0.0, 0.0] if sent.force is None else sent.force.tolist()
            span = self.clock.now() - self.prev_t
            bound = PROFILE.max_force_rate * span * (1 + 1e-9)
            for f, p in zip(force, self.prev_force, strict=True):
                assert abs(f - p) <= bound, (f, p)
            self.prev_force = force
        self.prev_t = self.clock.now()
        self.checked += 1


# ------------------------------------------------------------------ values
HUGE_INT = 10**400  # beyond float range


def hostile_value(rng: np.random.Generator) -> object:
    """One field value from a zoo of hostile things a buggy level could hand over.

    Half are plain arrays, often out of range, so that clamping is exercised too.
    """
    if rng.random() < 0.5:
        return rng.uniform(-50, 50, size=2)
    kind = int(rng.integers(0, 22))
    n = int(rng.integers(0, 4))
    if kind == 0:
        return None
    if kind == 1:
        return np.array([HUGE_INT * int(rng.choice([-1, 1]))] * 2, dtype=object)
    if kind == 2:
        return np.array([1.0, HUGE_INT], dtype=object)
    if kind == 3:
        return np.array([math.nan, 1.0])
    if kind == 4:
        return np.array([math.inf, -math.inf])
    if kind == 5:
        return rng.normal(0.0, 10.0 ** rng.integers(0, 300), size=n)
    if kind == 6:
        return rng.normal(0.0, 1e308, size=2)
    if kind == 7:
        return [float(x) for x in rng.normal(0, 100, size=2)]
    if kind == 8:
        return tuple(int(x) for x in rng.integers(-(2**62), 2**62, size=2))
    if kind == 9:
        return np.array([[1.0, 2.0]])
    if kind == 10:
        return np.array(1.0)
    if kind == 11:
        return "1.0"
    if kind == 12:
        return np.array(["1.0", "2.0"])
    if kind == 13:
        return np.array([1 + 2j, 3j])
    if kind == 14:
        return np.array([True, False])
    if kind == 15:
        return np.array([1, 2], dtype=np.uint64) * np.uint64(2**63)
    if kind == 16:
        return {"a": 1}
    if kind == 17:
        return np.array([object(), object()], dtype=object)
    if kind == 18:
        return np.ma.masked_array([1.0, 2.0], mask=[True, False])
    if kind == 19:
        return np.array([np.finfo(np.float32).max] * 2, dtype=np.float32) * np.float32(-1)
    if kind == 20:
        return Exploding()
    return rng.uniform(-50, 50, size=2)  # plain and often out of range


class Exploding:
    """An array-like whose every conversion raises something unexpected."""

    def __array__(self, *args: object, **kwargs: object) -> np.ndarray:
        raise RuntimeError("boom")

    def __len__(self) -> int:
        raise ZeroDivisionError

    def tolist(self) -> list:
        raise MemoryError("hostile")


class NotACommand:
    """An object with command-like attributes, some of which raise on access."""

    def __init__(self, rng: np.random.Generator) -> None:
        self._force = hostile_value(rng)

    @property
    def force(self) -> object:
        return self._force

    @property
    def position(self) -> object:
        raise KeyError("position")


def hostile_command(rng: np.random.Generator) -> object:
    kind = int(rng.integers(0, 10))
    if kind == 0:
        return None
    if kind == 1:
        return 42
    if kind == 2:
        return NotACommand(rng)
    fields = {name: hostile_value(rng) for name in FIELDS if rng.random() < 0.6}
    return Command(**fields)


# ------------------------------------------------------------------- tests
def test_an_object_array_holding_an_int_beyond_float_range_gives_the_safe_command() -> None:
    c = Checker()
    sent = c.send(Command(force=np.array([HUGE_INT, 1], dtype=object)))
    assert sent.force is None and sent.position is None and sent.stiffness is None
    assert c.gate.counters["bad_shape_commands"] + c.gate.counters["nonfinite_commands"] == 1


def test_a_view_of_a_buffer_the_level_keeps_writing_cannot_change_what_was_sent() -> None:
    c = Checker()
    buffer = np.array([3.0, 3.0, 0.5, 0.5, 1.0, 1.0])
    stiffness, position, damping = buffer[0:2], buffer[2:4], buffer[4:6]
    for view in (stiffness, position, damping):
        view.flags.writeable = False  # read-only views: the level still owns the buffer
    sent = c.send(Command(position=position, damping=damping, stiffness=stiffness))
    assert sent.stiffness.tolist() == [3.0, 3.0]
    buffer[:] = [500.0, 500.0, 9.0, 9.0, 40.0, 40.0]  # written after the check
    assert sent.stiffness.tolist() == [3.0, 3.0]
    assert sent.position.tolist() == [0.5, 0.5]
    assert sent.damping.tolist() == [1.0, 1.0]
    c.check(c.dev.commands[-1])


def test_a_frozen_array_the_level_owns_is_copied_too() -> None:
    # an array that owns its data can be made writeable again by its owner
    c = Checker()
    mine = np.array([1.0, 1.0])
    mine.flags.writeable = False
    sent = c.send(Command(stiffness=mine))
    mine.flags.writeable = True
    mine[:] = 500.0
    assert sent.stiffness.tolist() == [1.0, 1.0]


def test_ints_and_lists_within_range_are_checked_not_refused() -> None:
    c = Checker()
    sent = c.send(Command(damping=[1, 2], position=(0, 1)))  # type: ignore[arg-type]
    assert sent.damping.tolist() == [1.0, 2.0] and sent.position.tolist() == [0.0, 1.0]


def test_random_hostile_commands_never_raise_and_never_leave_the_limits() -> None:
    rng = np.random.default_rng(11)
    c = Checker()
    for _ in range(100_000):
        c.send(hostile_command(rng))
    assert c.checked == 100_000
    # the zoo holds valid commands too: not everything was refused
    assert c.gate.counters["safe_commands"] < 90_000
    assert c.gate.counters["clamped_force"] > 0


number = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**400), max_value=10**400),
    st.booleans(),
    st.complex_numbers(),
    st.text(max_size=3),
    st.none(),
)
value = st.one_of(
    st.none(),
    st.lists(number, max_size=4),
    st.lists(number, max_size=4).map(lambda v: np.array(v, dtype=object)),
    st.lists(st.floats(width=64), min_size=2, max_size=2).map(np.array),
    st.lists(st.lists(st.floats(), max_size=2), max_size=2),
    number,
)


@settings(max_examples=600, deadline=None)
@given(st.lists(st.fixed_dictionaries({}, optional=dict.fromkeys(FIELDS, value)), max_size=8))
def test_hypothesis_hostile_commands_give_a_checked_or_the_safe_command(
    batches: list[dict],
) -> None:
    c = Checker()
    for fields in batches:
        c.send(Command(**fields))
