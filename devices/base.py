"""Device contract: samples in, commands out.

Every backend (simulated physics, UDP, LSL, gamepad, replay) implements
:class:`Device`. Units are SI throughout: positions in m or rad, velocities
in m/s or rad/s, forces in N or torques in N·m, damping in the device
profile's unit (see :class:`DeviceProfile`). A profile may declare each DOF
translational (m, N) or rotational (rad, N·m); its limits are per DOF.

Pose convention (6-DOF tools)
-----------------------------
A 6-DOF tool has the DOF order ``x, y, z, rx, ry, rz``:

- ``position``: the tool centre point's position (x, y, z) in m, then its
  orientation as a *rotation vector* r = θ·u (rad: unit axis u times angle
  θ in [0, π]), both in the device's **base frame** (right-handed, fixed to
  the device's base; the device documents its axes). The rotation R(r)
  maps tool-frame coordinates to base-frame coordinates.
- ``velocity``: linear velocity (m/s), then the angular velocity ω (rad/s)
  about the base-frame axes (not the time derivative of r).
- ``force``: the wrench on the tool, base frame: force (N), then torque (N·m).
- A command's ``force`` is a wrench in the same order and frame; its
  ``position`` a pose target in the same form.

Quaternions are unit quaternions in **(w, x, y, z)** order (scalar first),
q = (cos θ/2, u·sin θ/2); :func:`rotvec_to_quat` and :func:`quat_to_rotvec`
convert (the latter returns θ in [0, π], so q and −q give the same vector).
The UDP protocol version 2 carries tool poses as quaternions on the wire
(docs/protocols.md).
"""

from __future__ import annotations

import enum
import math
import struct
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from operator import lt as _lt
from typing import Any, Protocol, runtime_checkable  # Any: profile fields by keyword

import numpy as np

Vector = np.ndarray
_F64 = np.dtype(np.float64)


def _frozen(values: object) -> np.ndarray:
    arr = np.array(values, dtype=np.float64)
    if arr.ndim != 1:
        arr = arr.reshape(-1)
    arr.setflags(write=False)
    return arr


def _reading(values: object) -> np.ndarray:
    """``values`` as a read-only float64 vector; one that already is one is shared, not copied."""
    if (
        type(values) is np.ndarray
        and values.dtype == np.float64
        and values.ndim == 1
        and not values.flags.writeable
        and (values.flags.owndata or type(values.base) is bytes)
    ):
        return values
    return _frozen(values)


_PACKERS: dict[int, Any] = {}
_frombuffer = np.frombuffer


def immutable(values: Sequence[float]) -> np.ndarray:
    """A float64 vector of ``values`` (Python floats) over immutable memory.

    The array is a view of a ``bytes`` object, so nobody can make it writeable
    again (``arr.flags.writeable = True`` raises ValueError), unlike an array
    that owns its memory. What the safety gate hands to a device is built this
    way: a checked value cannot change after the check.
    """
    n = len(values)
    pack = _PACKERS.get(n)
    if pack is None:
        pack = struct.Struct(f"<{n}d").pack
        if n <= 64:
            _PACKERS[n] = pack
    return _frombuffer(pack(*values), _F64)  # positional dtype: the keyword costs ~0.5 µs


def receive_clock() -> float:
    """The clock of :attr:`Sample.rx`: ``time.monotonic()``, s."""
    return time.monotonic()


_ALL_VALID: dict[int, np.ndarray] = {}


def _all_valid(n: int) -> np.ndarray:
    """A read-only array of ``n`` True (shared: blocks of one size reuse it)."""
    arr = _ALL_VALID.get(n)
    if arr is None:
        arr = np.ones(n, dtype=bool)
        arr.flags.writeable = False
        if len(_ALL_VALID) < 64:
            _ALL_VALID[n] = arr
    return arr


def _total(arr: np.ndarray) -> float:
    # builtin sum over tolist() beats ndarray.sum() for the 1-8 elements of a DOF vector
    return sum(arr.tolist()) if arr.size <= 16 else float(arr.sum())


def as_vector(values: object, n: int | None = None, name: str = "value") -> np.ndarray:
    """Return ``values`` as a read-only float64 1-D array, checking the length."""
    arr = np.array(values, dtype=np.float64).reshape(-1)
    if n is not None and arr.size != n:
        raise ValueError(f"{name} needs {n} elements, got {arr.size}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False, init=False)
class Sample:
    """One reading of a device.

    Attributes:
        t: device time of the reading, s.
        position: per degree of freedom, m or rad.
        velocity: per degree of freedom, m/s or rad/s.
        force: measured interaction force or torque per DOF, N or N·m.
        emg: optional raw EMG channels (device units, e.g. signed 8-bit Myo).
        extra: optional named scalar channels (e.g. motor angle), SI units.
        valid: False when the device flagged the reading or a value was NaN/inf.
        rx: when the reading reached this machine, s on :func:`receive_clock`
            (a backend of real hardware stamps it in its device thread, from the
            kernel's receive time where it has one); None for a reading that was
            not received (a simulation, a replay). Not device time: the safety
            gate ages a sample from ``rx`` (devices/safety.py) and ignores it
            when comparing samples (:meth:`equals`).
    """

    t: float
    position: Vector
    velocity: Vector
    force: Vector
    emg: Vector | None = None
    extra: dict[str, float] = field(default_factory=dict)
    valid: bool = True
    rx: float | None = None

    def __init__(
        self,
        t: float,
        position: Vector,
        velocity: Vector,
        force: Vector,
        emg: Vector | None = None,
        extra: dict[str, float] | None = None,
        valid: bool = True,
        rx: float | None = None,
    ) -> None:
        # a sample is made every tick: the fields go straight into the instance dict
        # (a third of the frozen dataclass's own __init__); still frozen afterwards
        d = self.__dict__
        d["t"] = t
        d["position"] = position
        d["velocity"] = velocity
        d["force"] = force
        d["emg"] = emg
        d["extra"] = {} if extra is None else extra
        d["valid"] = valid
        d["rx"] = rx

    @classmethod
    def make(
        cls,
        t: float,
        position: object,
        velocity: object,
        force: object,
        emg: object | None = None,
        extra: dict[str, float] | None = None,
        valid: bool = True,
        rx: float | None = None,
    ) -> Sample:
        """Build a sample, converting to arrays and flagging non-finite values.

        This runs every control tick, so the finiteness check is one sum: any
        NaN, inf or overflow makes the sum non-finite. ``rx``: the receive time
        (:attr:`rx`), s.
        """
        pos = _frozen(position)
        vel = _frozen(velocity)
        frc = _frozen(force)
        n = pos.size
        if vel.size != n or frc.size != n:
            raise ValueError(
                f"position, velocity and force need the same length, got "
                f"{n}, {vel.size}, {frc.size}"
            )
        total = _total(pos) + _total(vel) + _total(frc)
        em = None
        if emg is not None:
            em = _frozen(emg)
            total += _total(em)
        finite = math.isfinite(total) and math.isfinite(t)
        extra = extra if extra is not None else {}
        return cls(float(t), pos, vel, frc, em, extra, valid and finite, rx)

    @classmethod
    def emg_block(
        cls,
        times: Sequence[float],
        position: object,
        velocity: object,
        force: object,
        emg: object,
    ) -> list[Sample]:
        """One sample per row of ``emg`` (n, channels), at ``times`` (n values, s),
        all carrying the same position/velocity/force reading: the samples of
        :meth:`SampleBlock.make` (the same checks and flags as one :meth:`make`
        per row, done once per block)."""
        return SampleBlock.make(times, position, velocity, force, emg).samples()

    @property
    def n_dof(self) -> int:
        return int(self.position.size)

    def equals(self, other: Sample) -> bool:
        """Exact equality of every channel (NaN-aware), for determinism tests."""

        def same(a: Vector | None, b: Vector | None) -> bool:
            if a is None or b is None:
                return a is b
            return bool(np.array_equal(a, b, equal_nan=True))

        return (
            (self.t == other.t or (math.isnan(self.t) and math.isnan(other.t)))
            and self.valid == other.valid
            and same(self.position, other.position)
            and same(self.velocity, other.velocity)
            and same(self.force, other.force)
            and same(self.emg, other.emg)
            and self.extra == other.extra
        )


@dataclass(frozen=True, eq=False)
class SampleBlock:
    """Samples of one source that share one reading: an amplifier's packet of EMG.

    The n samples at ``times`` (s) carry the rows of ``emg`` (n, channels) and
    the same ``position``/``velocity``/``force`` reading. ``valid[i]`` is the
    flag :meth:`Sample.make` would give sample i (its time, EMG row and the
    reading all finite). Every array is read-only. A high-rate source hands
    its samples over as blocks so that the safety gate, the level and the
    recorder handle a tick's samples as arrays (the batch's per-sample view,
    :meth:`samples`, is built only when something asks for it). Build one
    with :meth:`make`.
    """

    times: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    emg: np.ndarray
    valid: np.ndarray
    #: every sample valid and the times strictly increasing (set by :meth:`make`)
    in_order: bool = False

    @classmethod
    def make(
        cls,
        times: Sequence[float] | np.ndarray,
        position: object,
        velocity: object,
        force: object,
        emg: object,
        copy: bool = True,
    ) -> SampleBlock:
        """A block of ``len(times)`` samples, with read-only copies of the inputs (an
        already read-only float64 reading vector is shared). ``copy=False`` takes
        ``times`` and ``emg`` float64 arrays as they are (a source handing over
        arrays it just made and never touches again). Raises ValueError on
        mismatched shapes."""
        pos, vel, frc = _reading(position), _reading(velocity), _reading(force)
        n = pos.size
        if vel.size != n or frc.size != n:
            raise ValueError(
                f"position, velocity and force need the same length, got "
                f"{n}, {vel.size}, {frc.size}"
            )
        if copy or not (
            type(times) is np.ndarray and type(emg) is np.ndarray and emg.dtype == np.float64
        ):
            ts = np.array(times, dtype=np.float64).reshape(-1)
            em = np.array(emg, dtype=np.float64)
        elif times.dtype is _F64 and times.ndim == 1:
            ts, em = times, emg
        else:
            ts, em = times.astype(np.float64, copy=False).reshape(-1), emg
        if em.ndim != 2 or em.shape[0] != ts.size:
            raise ValueError(f"emg needs shape ({ts.size}, channels), got {em.shape}")
        reading_ok = math.isfinite(_total(pos) + _total(vel) + _total(frc))
        tl = ts.tolist()
        # Python float sums: any NaN or inf (or an overflow) makes them non-finite, quietly
        # (numpy's sum warns on inf - inf)
        if reading_ok and math.isfinite(sum(tl) + sum(em.ravel().tolist())):  # the usual case
            valid = _all_valid(len(tl))
            ordered = all(map(_lt, tl, tl[1:]))  # strictly increasing
        else:
            valid = np.isfinite(em).all(axis=1) & np.isfinite(ts) & reading_ok
            valid.setflags(write=False)
            ordered = False
        ts.setflags(write=False)  # (setflags: a third of the cost of .flags.writeable =)
        em.setflags(write=False)
        block = object.__new__(cls)  # frozen: the fields go straight into the instance dict
        vars(block).update(
            times=ts, position=pos, velocity=vel, force=frc, emg=em, valid=valid, in_order=ordered
        )
        return block

    def __len__(self) -> int:
        return int(self.times.size)

    def __iter__(self) -> Iterator[Sample]:
        return iter(self.samples())

    def sample(self, i: int) -> Sample:
        """Sample ``i`` (negative counts from the end) as a :class:`Sample`."""
        s = object.__new__(Sample)  # frozen: the fields go straight into the instance dict
        vars(s).update(
            t=float(self.times[i]), position=self.position, velocity=self.velocity,
            force=self.force, emg=self.emg[i], extra={}, valid=bool(self.valid[i]),
        )  # fmt: skip
        return s

    def samples(self) -> list[Sample]:
        """Every sample of the block, oldest first (the EMG rows are views)."""
        new = object.__new__
        pos, vel, frc = self.position, self.velocity, self.force
        out: list[Sample] = []
        for t, row, ok in zip(self.times.tolist(), self.emg, self.valid.tolist(), strict=True):
            s = new(Sample)
            vars(s).update(
                t=t, position=pos, velocity=vel, force=frc, emg=row, extra={}, valid=ok
            )  # fmt: skip
            out.append(s)
        return out

    @classmethod
    def concat(cls, blocks: Sequence[SampleBlock]) -> SampleBlock:
        """One block of ``blocks`` in order (they must share the reading's arrays)."""
        if len(blocks) == 1:
            return blocks[0]
        first = blocks[0]
        for b in blocks[1:]:
            if not (
                b.position is first.position
                and b.velocity is first.velocity
                and b.force is first.force
            ):
                raise ValueError("blocks of different readings cannot be joined")
        ts = np.concatenate([b.times for b in blocks])
        em = np.concatenate([b.emg for b in blocks])
        valid = np.concatenate([b.valid for b in blocks])
        for a in (ts, em, valid):
            a.flags.writeable = False
        ordered = all(b.in_order for b in blocks) and bool((ts[1:] > ts[:-1]).all())
        return cls(ts, first.position, first.velocity, first.force, em, valid, ordered)


@dataclass(frozen=True, eq=False, init=False)
class Command:
    """What a level asks the hardware for. ``None`` fields mean "no request".

    Attributes:
        force: assistance force/torque per DOF, N or N·m (signed).
        position: pose or motor-position target per DOF, m or rad.
        damping: viscous damping per DOF, device-profile unit.
        stiffness: impedance stiffness per DOF about ``position``, N/m or N·m/rad.
    """

    force: Vector | None = None
    position: Vector | None = None
    damping: Vector | None = None
    stiffness: Vector | None = None

    def __init__(
        self,
        force: Vector | None = None,
        position: Vector | None = None,
        damping: Vector | None = None,
        stiffness: Vector | None = None,
    ) -> None:
        # made every tick (by the level and by the safety gate): see Sample.__init__
        d = self.__dict__
        d["force"] = force
        d["position"] = position
        d["damping"] = damping
        d["stiffness"] = stiffness

    @staticmethod
    def safe() -> Command:
        """The zero command: no force, no target, the device keeps its safe damping."""
        return Command()

    def is_safe(self) -> bool:
        return all(v is None for v in (self.force, self.position, self.damping, self.stiffness))


#: a limit: one value for every DOF, or one per DOF
Limit = float | tuple[float, ...]
#: a (min, max) range: one pair for every DOF, or one pair per DOF
Range = tuple[float, float] | tuple[tuple[float, float], ...]

TRANSLATIONAL = "translational"  # force in N, position in m, stiffness in N/m
ROTATIONAL = "rotational"  # torque in N·m, angle in rad, stiffness in N·m/rad
DOF_KINDS = (TRANSLATIONAL, ROTATIONAL)
#: the DOF order of a 6-DOF tool: x, y, z (m, N) then the rotation vector (rad, N·m)
TOOL_6DOF_KINDS = (TRANSLATIONAL,) * 3 + (ROTATIONAL,) * 3

_LIMITS = ("max_force", "max_force_rate", "max_stiffness", "max_reading")
_RANGES = ("damping_range", "position_range")


def _limit_per_dof(name: str, value: object, n: int) -> tuple[float, ...]:
    if isinstance(value, (int, float, np.integer, np.floating)):
        return (float(value),) * n
    vals = tuple(float(v) for v in np.asarray(value, dtype=np.float64).reshape(-1))
    if len(vals) != n:
        raise ValueError(f"{name} needs 1 or {n} values (one per DOF), got {len(vals)}")
    return vals


def _range_per_dof(name: str, value: object, n: int) -> tuple[tuple[float, float], ...]:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape == (2,):
        return ((float(arr[0]), float(arr[1])),) * n
    if arr.shape != (n, 2):
        raise ValueError(f"{name} needs one (min, max) pair or {n} pairs (one per DOF)")
    return tuple((float(lo), float(hi)) for lo, hi in arr)


def _hashable(value: object) -> object:
    # lists and arrays given per DOF become tuples, so that a profile stays hashable
    if isinstance(value, (list, tuple, np.ndarray)):
        return tuple(_hashable(v) for v in value)
    if isinstance(value, (np.integer, np.floating)):
        return float(value)
    return value


@dataclass(frozen=True)
class DeviceProfile:
    """Hard limits of one device. They come from the device, never from a game.

    Every limit and range is either one value for every DOF (a scalar, or one
    ``(min, max)`` pair) or one value per DOF (a tuple of ``n_dof`` values or
    pairs), so that a 6-DOF tool has N limits on x, y, z and N·m limits on
    its rotation (:meth:`six_dof`). :meth:`per_dof` gives any of them per DOF.

    Attributes:
        n_dof: number of degrees of freedom.
        max_force: |force| limit, N (translational DOF) or N·m (rotational).
        max_force_rate: |d force/dt| limit, N/s or N·m/s.
        damping_range: (min, max) damping, device unit.
        damping_unit: human-readable unit of damping (e.g. "N·s/mm").
        safe_damping: damping commanded by the safe state (within the range);
            one value or one per DOF; None: the device's own.
        position_range: (min, max) position target, m or rad.
        max_stiffness: impedance stiffness limit, N/m or N·m/rad.
        stale_after_s: watchdog timeout: no fresh valid sample for this long is stale.
        resume_ramp_s: assistance ramps from 0 to 1 over this time after a stale spell.
        max_reading: |force| readings beyond this, N or N·m, are sensor faults:
            the safety wrapper marks such samples invalid (inf: no check).
        dof_kinds: per DOF ``"translational"`` (N, m) or ``"rotational"``
            (N·m, rad); empty: not declared (units "N or N·m").
        emg_channels: EMG channels per sample the device delivers (the 8 of a
            Myo armband); None: not declared. An EMG source of another channel
            count is refused (the LSL inlet checks the stream against it).
    """

    n_dof: int
    max_force: Limit = 5.0
    max_force_rate: Limit = 200.0
    damping_range: Range = (0.0, 1.0)
    damping_unit: str = "N·s/m"
    safe_damping: Limit | None = None
    position_range: Range = (-math.inf, math.inf)
    max_stiffness: Limit = 1000.0
    stale_after_s: float = 0.2
    resume_ramp_s: float = 1.0
    max_reading: Limit = math.inf
    dof_kinds: tuple[str, ...] = ()
    emg_channels: int | None = None

    def __post_init__(self) -> None:
        for name in (*_LIMITS, *_RANGES, "safe_damping", "dof_kinds"):
            object.__setattr__(self, name, _hashable(getattr(self, name)))
        if not (isinstance(self.n_dof, (int, np.integer)) and self.n_dof >= 1):
            raise ValueError(f"inconsistent device profile: n_dof must be >= 1, got {self.n_dof}")
        n = int(self.n_dof)
        per = self._expand()
        if not (
            all(f >= 0 for f in per["max_force"])
            and all(r > 0 for r in per["max_force_rate"])
            and all(lo <= hi for lo, hi in per["damping_range"])
        ):
            raise ValueError(f"inconsistent device profile: {self}")
        if not all(lo <= hi for lo, hi in per["position_range"]):
            raise ValueError("position_range needs min <= max on every DOF")
        if not all(k >= 0 for k in per["max_stiffness"]):
            raise ValueError("max_stiffness must be >= 0 on every DOF")
        if "safe_damping" in per and not all(
            lo <= d <= hi
            for d, (lo, hi) in zip(per["safe_damping"], per["damping_range"], strict=True)
        ):
            raise ValueError("safe_damping must lie within damping_range")
        if not all(m > 0 for m in per["max_reading"]):
            raise ValueError("max_reading must be > 0 (inf: no check)")
        if self.stale_after_s <= 0 or self.resume_ramp_s < 0:
            raise ValueError("stale_after_s must be > 0 and resume_ramp_s >= 0")
        if self.dof_kinds and (
            len(self.dof_kinds) != n or any(k not in DOF_KINDS for k in self.dof_kinds)
        ):
            raise ValueError(
                f"dof_kinds needs {n} entries out of {DOF_KINDS}, got {self.dof_kinds}"
            )
        if self.emg_channels is not None and not (
            isinstance(self.emg_channels, (int, np.integer))
            and not isinstance(self.emg_channels, bool)
            and 1 <= self.emg_channels <= 1024
        ):
            raise ValueError(
                f"emg_channels must be an integer in [1, 1024], got {self.emg_channels!r}"
            )

    @classmethod
    def six_dof(
        cls,
        max_force: float,
        max_torque: float,
        max_force_rate: float,
        max_torque_rate: float,
        *,
        workspace: tuple[float, float] = (-math.inf, math.inf),
        rotation_range: tuple[float, float] = (-math.pi, math.pi),
        max_linear_stiffness: float = 1000.0,
        max_angular_stiffness: float = 10.0,
        max_force_reading: float = math.inf,
        max_torque_reading: float = math.inf,
        **others: Any,
    ) -> DeviceProfile:
        """A 6-DOF tool in the pose convention below: x, y, z in m and N, then the
        rotation vector in rad and N·m. Other fields (damping, watchdog) as keywords."""

        def split(trans: object, rot: object) -> tuple:
            return (trans,) * 3 + (rot,) * 3

        return cls(
            n_dof=6,
            max_force=split(max_force, max_torque),
            max_force_rate=split(max_force_rate, max_torque_rate),
            position_range=split(tuple(workspace), tuple(rotation_range)),
            max_stiffness=split(max_linear_stiffness, max_angular_stiffness),
            max_reading=split(max_force_reading, max_torque_reading),
            dof_kinds=TOOL_6DOF_KINDS,
            **others,
        )

    def per_dof(self, name: str) -> tuple:
        """A limit as one value per DOF, or a range as one (min, max) pair per DOF.

        ``name`` is a field: ``max_force``, ``max_force_rate``, ``max_stiffness``,
        ``max_reading``, ``damping_range``, ``position_range`` or
        ``safe_damping`` (empty tuple when the profile sets none).
        """
        if name == "safe_damping" and self.safe_damping is None:
            return ()
        if name in _LIMITS or name == "safe_damping":
            return _limit_per_dof(name, getattr(self, name), self.n_dof)
        if name in _RANGES:
            return _range_per_dof(name, getattr(self, name), self.n_dof)
        raise KeyError(f"{name!r} is not a per-DOF limit of DeviceProfile")

    def _expand(self) -> dict[str, tuple]:
        # computed on demand (not stored): the dataclass keeps only its fields
        per = {name: self.per_dof(name) for name in (*_LIMITS, *_RANGES)}
        if self.safe_damping is not None:
            per["safe_damping"] = self.per_dof("safe_damping")
        return per

    def force_unit(self, dof: int) -> str:
        """Unit of force on DOF ``dof``: "N", "N·m", or "N or N·m" when not declared."""
        if not self.dof_kinds:
            return "N or N·m"
        return "N" if self.dof_kinds[dof] == TRANSLATIONAL else "N·m"


class DeviceStatus(enum.Enum):
    CLOSED = "closed"
    OK = "ok"
    WAITING = "waiting"  # open, no sample yet
    STALE = "stale"  # watchdog: samples stopped or turned invalid
    LOST = "lost"  # the backend reported the device gone


@runtime_checkable
class Device(Protocol):
    """A device backend. Constructors have no side effects; ``open()`` binds.

    ``name`` and ``profile`` are read only here (an attribute or a property both do).
    """

    @property
    def name(self) -> str: ...

    @property
    def profile(self) -> DeviceProfile: ...

    def open(self) -> None: ...

    def read(self) -> Sample | None:
        """Latest sample, non-blocking; None when nothing has arrived yet."""
        ...

    def command(self, cmd: Command) -> object:
        """Send ``cmd``. What it returns is the backend's own (the safety gate returns
        the command it let through); callers of the protocol ignore it."""
        ...

    def close(self) -> None: ...

    @property
    def status(self) -> DeviceStatus: ...


@runtime_checkable
class SimulatedDevice(Device, Protocol):
    """A device whose physics the game loop steps.

    ``drive`` sets the human effort (force or torque per DOF) that acts until
    the next call; ``advance`` integrates the physics by ``dt`` seconds.
    """

    def drive(self, effort: Vector) -> None: ...

    def advance(self, dt: float) -> None: ...


# ----------------------------------------------------------------- capabilities
# What the session may ask of a device beyond the Device contract. Each is a
# small runtime-checkable protocol, checked on the innermost device
# (:func:`unwrap`), never found by ``getattr`` on a wrapper.


@runtime_checkable
class Drivable(Protocol):
    """A simulated device that takes human effort (physics stepped by the session).

    ``drive`` sets the human effort (force or torque per DOF, N or N·m) that
    acts until the next call; ``advance`` integrates by ``dt`` seconds.
    """

    def drive(self, effort: np.ndarray) -> None: ...

    def advance(self, dt: float) -> None: ...


@runtime_checkable
class Finite(Protocol):
    """A device whose data ends (a replay): ``finished`` turns True at the end."""

    @property
    def finished(self) -> bool: ...


@runtime_checkable
class Reseedable(Protocol):
    """A device with randomness (sensor noise, disturbances) drawn from an injected generator."""

    def reseed(self, rng: np.random.Generator) -> None: ...


@runtime_checkable
class HasCounters(Protocol):
    """A device that counts what happened (packets, drops, errors) by name."""

    counters: Mapping[str, int]


@runtime_checkable
class HasEvents(Protocol):
    """A backend with events of its own for the session (a pinned peer, a restart).

    ``drain_events`` returns ``(kind, data)`` pairs since the last call, oldest
    first, and never blocks; ``data`` is plain JSON-able values. The safety gate
    hands them on with its own (:meth:`devices.safety.SafetyLimits.drain_events`).
    """

    def drain_events(self) -> list[tuple[str, dict]]: ...


@runtime_checkable
class Stamped(Protocol):
    """A backend whose samples carry :attr:`Sample.rx` on a clock of its own.

    ``receive_clock()`` is that clock now, s (default :func:`receive_clock`); the
    safety gate ages the newest sample as ``receive_clock() - sample.rx``.
    """

    def receive_clock(self) -> float: ...


@runtime_checkable
class Batched(Protocol):
    """A backend that can hand over every sample since the last call, oldest first.

    ``read_batch`` never blocks and returns an empty list when nothing new
    arrived; a source of many samples per tick may return them as one
    :class:`SampleBlock`. A consumer uses either ``read`` (latest) or ``read_batch``
    (everything), not both: they may share one bounded buffer.
    """

    def read_batch(self) -> list[Sample] | SampleBlock: ...


def unwrap(device: Device) -> Device:
    """The innermost device behind any wrappers (follows ``.unwrapped``, which only
    wrappers have).

    A device that is not a wrapper is returned as it is.
    """
    inner = device
    for _ in range(16):  # wrappers do not nest deeper; a cycle must not hang
        nxt = getattr(inner, "unwrapped", None)
        if nxt is None or nxt is inner:
            return inner
        inner = nxt
    raise ValueError(f"wrapper chain of {type(device).__name__} does not end")


class SampleBatch:
    """Every sample since the level's last tick, oldest first (a signal window).

    Attributes:
        samples: the new samples in arrival order, each already validated by
            the safety gate (``valid=False`` where a sample was flagged, held
            non-finite values or out-of-range readings, or the device was stale).
        held: what :meth:`~devices.safety.SafetyLimits.read` would return at
            this tick when ``samples`` is empty: the last sample, flagged
            invalid while the device is stale; None before the first sample.
        block: the same samples as one :class:`SampleBlock` when the source
            handed them over as one (None otherwise). A level that reads
            ``block`` sees arrays; ``samples`` is then built from it on first use.

    ``latest`` is therefore exactly what ``read()`` gives a level that does
    not ask for batches, so ``Level.step(batch.latest, ...)`` behaves as before.
    Read-only.
    """

    __slots__ = ("_samples", "_held", "_block", "_latest")

    def __init__(
        self,
        samples: Sequence[Sample] = (),
        held: Sample | None = None,
        block: SampleBlock | None = None,
    ) -> None:
        if block is not None and samples:
            raise ValueError("a batch is either samples or a block, not both")
        self._samples: tuple[Sample, ...] | None = tuple(samples) if block is None else None
        self._held = held
        self._block = block
        self._latest: Sample | None = None

    @property
    def samples(self) -> tuple[Sample, ...]:
        if self._samples is None:
            assert self._block is not None
            out = self._block.samples()
            if out and self._latest is not None:
                out[-1] = self._latest  # the one object ``latest`` already gave out
            self._samples = tuple(out)
        return self._samples

    @property
    def held(self) -> Sample | None:
        return self._held

    @property
    def block(self) -> SampleBlock | None:
        return self._block

    @property
    def latest(self) -> Sample | None:
        """The newest sample of the batch, else the held one (None before any sample)."""
        if self._samples is not None:
            return self._samples[-1] if self._samples else self._held
        assert self._block is not None
        if not len(self._block):
            return self._held
        if self._latest is None:
            self._latest = self._block.sample(-1)
        return self._latest

    def __len__(self) -> int:
        return len(self._samples) if self._samples is not None else len(self._block or ())

    def __iter__(self) -> Iterator[Sample]:
        return iter(self.samples)

    def __repr__(self) -> str:
        return f"SampleBatch({len(self)} samples, block={self._block is not None})"


# ----------------------------------------------------------------- poses
# Pose convention: module docstring. Quaternions are (w, x, y, z).

_SMALL_ANGLE = 1e-6  # rad: below this, series expansions avoid 0/0


def rotvec_to_quat(rotvec: object) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of the rotation vector r = θ·u (rad).

    q = (cos(θ/2), u·sin(θ/2)); for θ → 0, sin(θ/2)/θ → 1/2 − θ²/48 (series).
    """
    r = np.asarray(rotvec, dtype=np.float64).reshape(-1)
    if r.size != 3:
        raise ValueError(f"a rotation vector has 3 values, got {r.size}")
    theta = float(math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]))
    # sin(θ/2)/θ, by its series near 0
    k = 0.5 - theta * theta / 48.0 if theta < _SMALL_ANGLE else math.sin(0.5 * theta) / theta
    return np.array([math.cos(0.5 * theta), k * r[0], k * r[1], k * r[2]])


def quat_normalize(quat: object) -> np.ndarray:
    """``quat`` scaled to unit norm; ValueError for a zero or non-finite quaternion."""
    q = np.asarray(quat, dtype=np.float64).reshape(-1)
    if q.size != 4:
        raise ValueError(f"a quaternion has 4 values (w, x, y, z), got {q.size}")
    norm = float(np.linalg.norm(q))
    if not (math.isfinite(norm) and norm > 1e-12):
        raise ValueError(f"quaternion {q.tolist()} has no direction")
    return q / norm


def quat_to_rotvec(quat: object) -> np.ndarray:
    """Rotation vector (rad, angle in [0, π]) of the quaternion (w, x, y, z).

    The quaternion is normalised first; q and −q give the same vector.
    θ = 2·atan2(|v|, w) with w >= 0, r = v·θ/|v|; for |v| → 0, θ/|v| → 2/w.
    """
    q = quat_normalize(quat)
    if q[0] < 0:
        q = -q  # the hemisphere with w >= 0: θ in [0, π]
    w = float(q[0])
    v = q[1:]
    s = float(math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]))
    if s < _SMALL_ANGLE:
        # θ ≈ 2s/w (1 − s²/(3w²)): the series of 2·atan2(s, w)/s
        scale = 2.0 / w * (1.0 - s * s / (3.0 * w * w))
    else:
        scale = 2.0 * math.atan2(s, w) / s
    return v * scale


def quat_multiply(a: object, b: object) -> np.ndarray:
    """Hamilton product a ⊗ b of two quaternions (w, x, y, z): rotate by b, then by a."""
    aw, ax, ay, az = np.asarray(a, dtype=np.float64).reshape(4)
    bw, bx, by, bz = np.asarray(b, dtype=np.float64).reshape(4)
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quat_conjugate(quat: object) -> np.ndarray:
    """(w, −x, −y, −z): the inverse rotation of a unit quaternion."""
    q = np.asarray(quat, dtype=np.float64).reshape(4)
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_rotate(quat: object, vector: object) -> np.ndarray:
    """``vector`` (3 values) rotated by the unit quaternion: q ⊗ (0, v) ⊗ q*."""
    v = np.asarray(vector, dtype=np.float64).reshape(3)
    q = np.asarray(quat, dtype=np.float64).reshape(4)
    p = quat_multiply(quat_multiply(q, np.array([0.0, v[0], v[1], v[2]])), quat_conjugate(q))
    return p[1:]


def pose_to_wire(pose: object) -> np.ndarray:
    """A 6-value pose (x, y, z, rotation vector) as 7 values (x, y, z, w, qx, qy, qz)."""
    p = np.asarray(pose, dtype=np.float64).reshape(-1)
    if p.size != 6:
        raise ValueError(f"a pose has 6 values (x, y, z, rx, ry, rz), got {p.size}")
    return np.concatenate([p[:3], rotvec_to_quat(p[3:])])


def pose_from_wire(values: object) -> np.ndarray:
    """7 values (x, y, z, w, qx, qy, qz) as a 6-value pose (x, y, z, rotation vector)."""
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if v.size != 7:
        raise ValueError(f"a pose with a quaternion has 7 values, got {v.size}")
    return np.concatenate([v[:3], quat_to_rotvec(v[3:])])
