"""SafetyLimits: the one gate between a level and the hardware.

Every command to a device passes :class:`SafetyLimits`. It

- clamps force/torque to ``±max_force``, damping to ``damping_range``,
  stiffness to ``[0, max_stiffness]`` and position targets to
  ``position_range`` (all from the :class:`~devices.base.DeviceProfile`,
  each per DOF: N on a translational DOF, N·m on a rotational one);
- limits the force rate: ``|f_k − f_{k−1}| ≤ max_force_rate · (t_k − t_{k−1})``
  per DOF, with ``t`` from the injected clock;
- replaces a command holding NaN/inf (or the wrong number of DOF) by the safe
  command, counted and reported;
- runs a watchdog: a sample is *fresh* when it is valid and its ``t`` advanced
  past the last fresh one; with no fresh sample for more than
  ``stale_after_s`` (injected clock) the device is *stale*: status STALE,
  every command is replaced by the safe command, and ``read()`` returns the
  last sample flagged ``valid=False``;
- after a stale spell ramps force (and stiffness) linearly with the scale
  ``s(t) = min(1, (t − t_resume) / resume_ramp_s)``, 0 → 1;
- runs a fast *sample-age* check besides the watchdog: a command computed
  while the newest fresh sample is ``fresh_periods`` (3) control periods old
  or older is replaced by the safe command (counter ``gap_safe_commands``,
  one ``sample_gap`` event per gap). No pause and no ramp: when samples come
  back, force rises from zero under the force-rate limit only. The control
  period is ``control_period_s``, by default the backend's own
  ``control_period_s`` attribute (the UDP device has one); without it only
  the watchdog runs. At 300 Hz, 3 periods are 10 ms, against 100–200 ms of
  ``stale_after_s``. A sample's age counts from when it *reached the
  machine* (``Sample.rx``, stamped by the backend's device thread, on the
  backend's receive clock) when it carries one, and from when the gate took
  it otherwise; the larger of the two counts. So a sample that waited in a
  backend's queue is as old as it really is;
- before the first fresh sample the device is *waiting*, not stale: commands
  are safe, and once ``stale_after_s`` has passed since the gate was first
  used (first read or command) :attr:`SafetyLimits.stale` turns True (the
  session pauses; event ``device_waiting``) without counting a stale episode.
  The first fresh sample ends the wait (``device_ok`` with ``ramp_s`` 0):
  there was no assistance to ramp back to;

The safe command has no force, no target and no stiffness; it keeps
``profile.safe_damping`` on every DOF when the profile sets one. A command
with no field set (``Command.safe()``) is sent as the safe command at once.
Every array the gate hands over (the checked command's fields, the safe
command's damping) is a view of immutable memory
(:func:`devices.base.immutable`): nobody can make it writeable again, so
neither a checked force nor the shared safe command can change after the fact.

Events (``drain_events()``): ``device_stale``, ``device_ok``, ``clamp``
(``field``, ``requested``, ``sent``, ``now``), ``clamp_end`` (``field``,
``commands``: how many commands the episode clamped, ``now``),
``invalid_command`` and ``sample_gap`` (``since_s``, ``periods``, ``now``;
emitted when they start), ``invalid_sample`` (``t``, ``now``) and
``invalid_sample_end`` (``count``: invalid samples in the spell, ``since_s``,
``now``): invalid samples (NaN, a sensor fault, the device's flag) form one
*spell* until :data:`SPELL_QUIET_S` pass without one, so a stream with NaN in
every other sample is one event pair, not one event per NaN run;
``device_error`` (a backend call raised; once per run of failures of that
call, ``where`` = ``read``, ``command``, ``close`` or ``events``);
``device_waiting`` (above). A backend with events of its own
(:class:`~devices.base.HasEvents`: the UDP device's ``peer_pinned``,
``robot_restart``, ``time_backward``) has them handed on by
:meth:`SafetyLimits.drain_events`, before the gate's own. ``counters`` counts
every occurrence, and carries the backend's counters too (as ``device.<name>``),
so the session's summary has both.

Clamp logging: a *clamp episode* of a field runs from the first command whose
field had to be altered to the first one that passes unaltered or lacks the
field; it opens with a ``clamp`` event and closes with ``clamp_end``. A
set-point field (``position``, ``damping``, ``stiffness``) also logs a
``clamp`` event every time the requested value changes within the episode,
so every distinct clamped set point is on record (e.g. each out-of-range
damping update of a game), while a continuous force that stays saturated
is one episode, not one event per tick.

Signal windows: :meth:`SafetyLimits.read_batch` returns a
:class:`~devices.base.SampleBatch` of every sample since the previous call
(from a :class:`~devices.base.Batched` backend: LSL, UDP, replay), each one
checked like a ``read()`` sample and fed to the watchdog; while the device is
stale every sample of the batch is flagged ``valid=False``.

Both :meth:`SafetyLimits.read` and :meth:`SafetyLimits.command` run every
control tick, so they work on Python floats. ``command`` never raises on a
command (any type, shape or dtype: the safe command when it is not ``n_dof``
finite real numbers per field) and always sends new read-only arrays of
exactly the checked values, never the caller's arrays.
"""

from __future__ import annotations

import math
from dataclasses import replace
from operator import le as _le
from typing import Any

import numpy as np

from devices.base import (
    Batched,
    Command,
    Device,
    DeviceProfile,
    DeviceStatus,
    HasCounters,
    HasEvents,
    Sample,
    SampleBatch,
    SampleBlock,
    Stamped,
    immutable,
    receive_clock,
    unwrap,
)

_INF = math.inf
# the enum's members as module constants: ``DeviceStatus.LOST`` is a class attribute
# look-up through the enum's metaclass, read on every tick by read() and command()
_LOST = DeviceStatus.LOST
_CLOSED = DeviceStatus.CLOSED
# continuous fields: one clamp event per episode (set points log each new value)
_FORCE_FIELDS = frozenset(("force", "force_rate"))

COUNTER_NAMES: tuple[str, ...] = (
    "reads",
    "fresh_samples",
    "invalid_samples",
    "commands",
    "safe_commands",
    "stale_episodes",
    "nonfinite_commands",
    "bad_shape_commands",
    "clamped_force",
    "clamped_force_rate",
    "clamped_damping",
    "clamped_stiffness",
    "clamped_position",
    "device_errors",
    "gap_safe_commands",
)
#: a command is computed from a sample at most this many control periods old
FRESH_PERIODS = 3
#: a spell of invalid samples ends after this long without one, s (gate clock)
SPELL_QUIET_S = 1.0


def check_profile(profile: DeviceProfile, device_profile: DeviceProfile) -> None:
    """Refuse a profile that loosens any limit of the device's own profile, on any DOF.

    Raises:
        ValueError: naming the limit, when ``profile`` has another ``n_dof`` or
            other DOF kinds, a higher force, force-rate, stiffness or sensor
            limit, a wider damping or position range (on any DOF), a longer
            watchdog timeout or a shorter resume ramp.
    """
    d = device_profile
    p = profile
    if p.n_dof != d.n_dof:
        raise ValueError(
            f"safety profile raises device limits: n_dof {p.n_dof} != device n_dof {d.n_dof}"
        )
    problems = []
    if p.dof_kinds and d.dof_kinds and p.dof_kinds != d.dof_kinds:
        problems.append(f"dof_kinds {p.dof_kinds} != device {d.dof_kinds}")
    for name, limit in (
        ("max_force", "device limit"),
        ("max_force_rate", "device limit"),
        ("max_stiffness", "device limit"),
        ("max_reading", "device sensor range"),
    ):
        mine, theirs = p.per_dof(name), d.per_dof(name)
        if any(a > b for a, b in zip(mine, theirs, strict=True)):
            problems.append(f"{name} {getattr(p, name)} > {limit} {getattr(d, name)}")
    for name in ("damping_range", "position_range"):
        mine, theirs = p.per_dof(name), d.per_dof(name)
        if any(a[0] < b[0] or a[1] > b[1] for a, b in zip(mine, theirs, strict=True)):
            problems.append(f"{name} {getattr(p, name)} exceeds device range {getattr(d, name)}")
    if p.stale_after_s > d.stale_after_s:
        problems.append(f"stale_after_s {p.stale_after_s} > device timeout {d.stale_after_s}")
    if p.resume_ramp_s < d.resume_ramp_s:
        problems.append(f"resume_ramp_s {p.resume_ramp_s} < device ramp {d.resume_ramp_s}")
    if problems:
        raise ValueError("safety profile raises device limits: " + "; ".join(problems))


def safe_command(profile: DeviceProfile) -> Command:
    """The safe command of a profile: nothing but ``safe_damping`` (if set) on every DOF."""
    if profile.safe_damping is None:
        return Command.safe()
    return Command(damping=immutable(profile.per_dof("safe_damping")))


def _uniform(values: tuple[float, ...]) -> float | None:
    """The common value when every DOF has the same one (the fast path), else None."""
    first = values[0]
    return first if all(v == first for v in values) else None


_F64 = np.dtype(np.float64)
# element types an object array may hold: real numbers only (no bool, str, complex)
_REAL_TYPES = (int, float, np.integer, np.floating)


def _vector(value: object) -> np.ndarray | None:
    """``value`` as a new 1-D float64 array, or None when it is not a vector of real numbers.

    Integers beyond float range, strings, complex numbers, booleans, nested
    sequences and objects whose conversion raises give None (never an exception).
    """
    try:
        arr = value if type(value) is np.ndarray else np.asarray(value)
        if arr.ndim != 1:
            return None
        kind = arr.dtype.kind
        if kind == "O":
            items = arr.tolist()
            if not all(isinstance(x, _REAL_TYPES) and not isinstance(x, bool) for x in items):
                return None
            return np.array(items, dtype=np.float64)  # OverflowError for a huge int
        if kind in "iuf":
            return np.array(arr, dtype=np.float64)  # always a copy the gate owns
    except Exception:  # any conversion failure of a hostile object: not a vector
        return None
    return None


def _normalise(cmd: object) -> Command | None:
    """``cmd`` with every field as a 1-D float array, or None when that is impossible."""
    out = {}
    for name in ("force", "position", "damping", "stiffness"):
        try:
            value = getattr(cmd, name, None)
        except Exception:  # a property that raises: not a command
            return None
        if value is None:
            out[name] = None
            continue
        arr = _vector(value)
        if arr is None:
            return None
        arr.flags.writeable = False
        out[name] = arr
    if not isinstance(cmd, Command) and all(v is None for v in out.values()):
        return None  # not a command at all (e.g. None from a level bug)
    return Command(**out)


def _bytes_backed(arr: np.ndarray) -> bool:
    """True for a read-only array over ``bytes`` (:func:`devices.base.immutable`): nobody
    can make it writeable again, so its values are those it had when it was checked."""
    return type(arr.base) is bytes and not arr.flags.writeable


def _plain(value: object) -> bool:
    """True for a field the fast path can read: None or a 1-D float64 ndarray."""
    return value is None or (type(value) is np.ndarray and value.dtype == _F64)


class SafetyLimits:
    """Wrap a device so that every command stays within its profile (itself a Device).

    Args:
        device: the wrapped backend.
        clock: the session clock (``now()`` in s); the watchdog and the force
            rate limit use it, never the wall clock.
        profile: limits to enforce, default ``device.profile``; it may only
            tighten the device's limits (see :func:`check_profile`).
        control_period_s: the game's control period, s (> 0), for the
            sample-age check; default the innermost backend's
            ``control_period_s`` attribute, if any (else the check is off).
        fresh_periods: sample age, in control periods (>= 1), from which a
            command is replaced by the safe command.
    """

    def __init__(
        self,
        device: Device,
        clock: Any,
        profile: DeviceProfile | None = None,
        control_period_s: float | None = None,
        fresh_periods: int = FRESH_PERIODS,
    ) -> None:
        if profile is None:
            profile = device.profile
        else:
            check_profile(profile, device.profile)
        self._dev = device
        self._batched = isinstance(device, Batched)  # else read_batch() falls back to read()
        self._clock = clock
        self._profile = profile
        self.name = getattr(device, "name", type(device).__name__)
        p = profile
        self._n = p.n_dof
        # per-DOF limits; the scalar is set when every DOF shares one (the fast path)
        self._fmax_dof = p.per_dof("max_force")
        self._fmax = _uniform(self._fmax_dof)
        self._rate_dof = p.per_dof("max_force_rate")
        self._rate = _uniform(self._rate_dof)
        self._drange_dof = p.per_dof("damping_range")
        self._drange = _uniform(self._drange_dof)
        self._prange_dof = p.per_dof("position_range")
        self._prange = _uniform(self._prange_dof)
        self._kmax_dof = p.per_dof("max_stiffness")
        self._kmax = _uniform(self._kmax_dof)
        self._stale_after = float(p.stale_after_s)
        self._reading_dof = p.per_dof("max_reading")
        self._max_reading = _uniform(self._reading_dof)
        self._check_reading = any(m < _INF for m in self._reading_dof)
        self._ramp_s = float(p.resume_ramp_s)
        if control_period_s is None:
            control_period_s = getattr(unwrap(device), "control_period_s", None)
        if control_period_s is not None and not (
            isinstance(control_period_s, (int, float)) and 0 < control_period_s < _INF
        ):
            raise ValueError(f"control_period_s must be > 0 s, got {control_period_s!r}")
        if not (isinstance(fresh_periods, int) and fresh_periods >= 1):
            raise ValueError(f"fresh_periods must be an integer >= 1, got {fresh_periods!r}")
        self.control_period_s = None if control_period_s is None else float(control_period_s)
        # the age limit, shaved by a part per million so that k ticks of dt count as k·dt
        self._max_age = (
            None
            if control_period_s is None
            else fresh_periods * float(control_period_s) * (1.0 - 1e-6)
        )
        self._fresh_periods = fresh_periods
        self._safe = safe_command(p)
        # the rare counters by name; the three counted every tick are ints (``counters``
        # builds the dict on demand)
        self._counters: dict[str, int] = dict.fromkeys(COUNTER_NAMES, 0)
        self._n_reads = 0
        self._n_fresh = 0
        self._n_commands = 0
        inner = unwrap(device)
        self._inner_counters = inner if isinstance(inner, HasCounters) else None
        self._inner_events = inner.drain_events if isinstance(inner, HasEvents) else None
        # the clock of the backend's receive stamps (Sample.rx)
        self._rx_now = inner.receive_clock if isinstance(inner, Stamped) else receive_clock
        # the last array the gate sent per field, with its values (see _owned)
        self._sent_arrays: dict[str, tuple[list[float], np.ndarray]] = {}
        # per set-point field (position, damping, stiffness): the last checked request
        # and what the gate made of it, (values, clamped values, their array, clamped?,
        # the request's array when its values cannot change, else None); a request of
        # the same values skips the checks and the clamp (see _command)
        self._memo: dict[
            str, tuple[list[float], list[float], np.ndarray, bool, np.ndarray | None]
        ] = {}
        self._events: list[tuple[str, dict]] = []
        # field -> [commands clamped in this episode, last requested value logged]
        self._clamping: dict[str, list] = {}
        self._failing: set[str] = set()  # backend calls raising since their last success
        self._opened = False
        self._reset_watchdog(None)

    # ------------------------------------------------------------------ state
    def _reset_watchdog(self, now: float | None) -> None:
        self._started: float | None = now  # open (or first use): the force-rate limit's start
        self._first_use: float | None = None  # first read or command: the wait for data
        self._waiting = False  # no sample yet for stale_after_s since the first use
        self._seen = False  # a sample came (valid or not)
        self._last_fresh_now: float | None = None
        self._fresh_rx: float | None = None  # receive stamp of the newest fresh sample
        self._last_t = -_INF
        self._latest: Sample | None = None
        self._raw: object = None  # the backend's last sample object (identity check)
        self._stale = False
        self._ever_fresh = False
        self._resume_at: float | None = None  # start of the current resume ramp
        self._scale = 1.0
        self._prev_force: list[float] = [0.0] * self._n
        self._prev_cmd_now: float | None = None
        self._spell: list[float] | None = None  # invalid samples: [count, first, last now]
        self._bad_cmd_run = False
        self._gap = False  # the newest sample is too old to compute a command from

    @property
    def profile(self) -> DeviceProfile:
        """The enforced limits (read-only: fixed at construction, never raised by a game)."""
        return self._profile

    @property
    def inner(self) -> Device:
        """The device wrapped directly (which may itself be a wrapper); see :attr:`unwrapped`."""
        return self._dev

    @property
    def unwrapped(self) -> Device:
        """The innermost device behind this gate and any other wrapper.

        Capabilities (``Drivable``, ``Finite``, ``Reseedable``: devices.base)
        are checked on it; commands must still go through the gate.
        """
        return unwrap(self._dev)

    @property
    def stale(self) -> bool:
        """True while the watchdog holds the device in the safe state: stale, or
        still waiting for its first sample ``stale_after_s`` after the first use."""
        return self._stale or self._waiting

    @property
    def counters(self) -> dict[str, int]:
        """A snapshot of the gate's counters (:data:`COUNTER_NAMES`) and, when the
        backend counts too (:class:`~devices.base.HasCounters`), the backend's as
        ``device.<name>`` (e.g. ``device.backward_time`` of the UDP device)."""
        out = dict(self._counters)
        out["reads"] = self._n_reads
        out["fresh_samples"] = self._n_fresh
        out["commands"] = self._n_commands
        inner = self._inner_counters
        if inner is not None:
            try:
                theirs = dict(inner.counters)
            except Exception:  # a backend's odd counters never break the summary
                theirs = {}
            for name, value in theirs.items():
                out[f"device.{name}"] = value
        return out

    @property
    def assistance_scale(self) -> float:
        """Resume-ramp factor applied to force and stiffness, 0..1."""
        return self._scale

    @property
    def status(self) -> DeviceStatus:
        inner = self._dev.status
        if inner is _CLOSED or inner is _LOST:
            return inner
        if self._stale:
            return DeviceStatus.STALE
        if not self._ever_fresh:
            return DeviceStatus.WAITING
        return DeviceStatus.OK

    def drain_events(self) -> list[tuple[str, dict]]:
        """Events since the last call as ``(kind, data)``: the backend's own
        (:class:`~devices.base.HasEvents`) first, then the gate's, each oldest first."""
        own = self._events  # one list for the gate's life: see event_queue
        events = own[:]
        own.clear()
        pull = self._inner_events
        if pull is not None:
            try:
                theirs = pull()
            except Exception as exc:
                self._error("events", exc)
                events.extend(own)
                own.clear()
                return events
            if theirs:
                return [*theirs, *events]
        return events

    @property
    def event_queue(self) -> list[tuple[str, dict]]:
        """The gate's own events not drained yet: a live view, read only (the same list
        for the gate's life), so a caller ticking hundreds of times a second can skip
        :meth:`drain_events` while it is empty and :attr:`polls_backend` is False."""
        return self._events

    @property
    def polls_backend(self) -> bool:
        """True when :meth:`drain_events` also asks the backend for its own events
        (:class:`~devices.base.HasEvents`): then only a call tells whether there are any."""
        return self._inner_events is not None

    # -------------------------------------------------------------- lifecycle
    def open(self) -> None:
        self._dev.open()
        self._opened = True
        self._clamping.clear()
        self._failing.clear()
        self._reset_watchdog(self._clock.now())

    def close(self) -> None:
        """Send the safe command once, then close the backend (idempotent).

        An open spell of invalid samples is closed (``invalid_sample_end``)."""
        if self._spell is not None:
            self._end_spell(self._clock.now())
        if self._opened:
            self._opened = False
            try:
                self._dev.command(self._safe)
            except Exception as exc:  # the backend may already be gone
                self._error("command", exc)
        try:
            self._dev.close()
        except Exception as exc:
            self._error("close", exc)

    def _error(self, where: str, exc: BaseException) -> None:
        self._counters["device_errors"] += 1
        # one event per run of failures of one call (a dead backend raises every tick)
        if where not in self._failing:
            self._failing.add(where)
            self._events.append(("device_error", {"where": where, "error": repr(exc)}))

    # ------------------------------------------------------------- watchdog
    def _go_stale(self, now: float, reason: str) -> None:
        self._stale = True
        self._waiting = False
        self._scale = 0.0
        self._resume_at = None
        self._prev_force = [0.0] * self._n
        self._counters["stale_episodes"] += 1
        last = self._last_fresh_now
        self._events.append(
            (
                "device_stale",
                {
                    "reason": reason,
                    "since_s": None if last is None else now - last,
                    "stale_after_s": self._stale_after,
                },
            )
        )

    def _check_timeout(self, now: float) -> None:
        # (read and command skip the call while the newest fresh sample is recent and
        # the backend is not lost: keep that test in step with this one)
        last = self._last_fresh_now
        if last is not None:
            if now - last > self._stale_after:
                self._go_stale(now, "timeout")
                return
        else:
            first = self._first_use
            if first is None:
                self._first_use = first = now
            if now - first <= self._stale_after:
                pass
            elif self._seen:  # samples came, but not one of them valid
                self._go_stale(now, "no valid data")
                return
            elif not self._waiting:
                # no sample yet: the session waits (paused), but nothing went stale
                self._waiting = True
                self._events.append(
                    ("device_waiting", {"since_s": now - first, "stale_after_s": self._stale_after})
                )
        if self._dev.status is _LOST:
            self._go_stale(now, "lost")

    def read(self) -> Sample | None:
        """Latest sample of the device; feeds the watchdog.

        Returns None before the first sample; while stale, the last sample
        with ``valid=False`` so that the level treats the data as missing.
        """
        self._n_reads += 1
        try:
            s = self._dev.read()
        except Exception as exc:
            self._error("read", exc)
            s = None
        else:
            if self._failing:
                self._failing.discard("read")
        now = self._clock.now()
        if self._started is None:
            self._started = now
        if s is not None and s is not self._raw:
            self._raw = s
            if not (type(s) is Sample and self._take_fresh(s, now)):
                self._take(s, now)
        if not self._stale:
            last = self._last_fresh_now
            if (
                last is None
                or now - last > self._stale_after
                or self._dev.status is _LOST
            ):
                self._check_timeout(now)
        if self._resume_at is not None:
            self._update_ramp(now)
        if self._stale and self._latest is not None:
            return self._latest if not self._latest.valid else replace(self._latest, valid=False)
        return self._latest

    def read_batch(self) -> SampleBatch:
        """Every sample since the previous call, oldest first, each validated.

        Each sample passes the same checks as in :meth:`read` (shape, NaN/inf,
        sensor range, the device's own flag) and feeds the watchdog, so a
        fresh sample anywhere in the batch counts. A sample comes out with
        ``valid=False`` when it failed a check, arrived while the device was
        stale, or the device is stale at the end of the batch. A backend that
        is not :class:`~devices.base.Batched` gives its one latest sample
        when it is new (an empty batch otherwise). ``batch.latest`` is what
        :meth:`read` would have returned.
        """
        self._n_reads += 1
        dev = self._dev
        try:
            if self._batched:
                raw = dev.read_batch()
            else:
                one = dev.read()
                raw = [one] if one is not None and one is not self._raw else []
        except Exception as exc:
            self._error("read", exc)
            raw = []
        else:
            if self._failing:
                self._failing.discard("read")
        now = self._clock.now()
        if self._started is None:
            self._started = now
        if type(raw) is SampleBlock:
            batch = self._take_block(raw, now)
            if batch is not None:
                return batch
            try:
                raw = raw.samples()  # anything unusual: every sample on its own, below
            except Exception as exc:  # not a block at all (mismatched arrays): nothing of it
                self._error("read", exc)
                raw = []
        taken: list[Sample] = []
        flags: list[bool] = []  # stale right after the sample was taken
        for s in raw:
            if s is None:
                continue
            before = self._latest
            self._raw = s
            self._take(s, now)
            if self._latest is None:  # not a sample at all: dropped from the batch
                self._latest = before
                continue
            taken.append(self._latest)
            flags.append(self._stale)
        if not self._stale:
            self._check_timeout(now)
        if self._resume_at is not None:
            self._update_ramp(now)
        if self._stale:
            flags = [True] * len(taken)
        out = tuple(
            replace(x, valid=False) if stale and x.valid else x
            for x, stale in zip(taken, flags, strict=True)
        )
        latest = self._latest
        if self._stale and latest is not None and latest.valid:
            latest = replace(latest, valid=False)
        if out:
            latest = out[-1]
        return SampleBatch(out, latest)

    def _take_block(self, block: SampleBlock, now: float) -> SampleBatch | None:
        """The fast path of :meth:`read_batch` for a block whose samples all pass: the
        same checks and watchdog updates as one :meth:`_take` per sample (the shared
        reading is checked once, the time stamps together). None when any sample
        fails a check, a time stamp is not newer than the last, or the device is or
        becomes stale: the caller then takes the samples one by one."""
        n = len(block)
        if n == 0:
            return None
        ts = block.times
        try:
            # in_order: SampleBlock.make found every sample valid and the times increasing
            ok = (
                block.in_order is True
                and ts.shape == (n,)
                and block.emg.ndim == 2
                and block.emg.shape[0] == n
                and block.valid.shape == (n,)
                and not ts.flags.writeable
                and not block.emg.flags.writeable
                and not block.position.flags.writeable
                and not block.velocity.flags.writeable
                and not block.force.flags.writeable
                and float(ts[0]) > self._last_t
                and self._reading_ok(block.position, block.velocity, block.force)
            )
        except (AttributeError, TypeError, ValueError):
            return None
        if not ok or self._stale or self._waiting:
            return None
        last = float(ts[-1])
        if not math.isfinite(last):
            return None
        self._fresh(last, now, n, None)
        batch = SampleBatch(block=block)
        self._latest = self._raw = batch.latest
        self._check_timeout(now)
        if self._resume_at is not None:
            self._update_ramp(now)
        if self._stale:  # e.g. the backend reports itself lost: nothing of it is valid
            out = tuple(replace(x, valid=False) for x in block.samples())
            self._latest = out[-1]
            return SampleBatch(out, out[-1])
        return batch

    def _reading_ok(self, position: Any, velocity: Any, force: Any) -> bool:
        """A reading of the device's DOF count, finite, its force within the sensor range."""
        ok = position.size == self._n and math.isfinite(
            sum(position.tolist()) + sum(velocity.tolist()) + sum(force.tolist())
        )
        if ok and self._check_reading:
            mr = self._max_reading
            if mr is not None:
                return max(map(abs, force.tolist())) <= mr
            f = force.tolist()
            if len(f) != len(self._reading_dof):
                raise ValueError("force has the wrong number of DOF")
            return all(map(_le, map(abs, f), self._reading_dof))
        return ok

    def _fresh(self, t: float, now: float, count: int, rx: Any) -> None:
        """``count`` valid samples up to device time ``t`` s arrived (the newest
        received at ``rx``, the backend's receive clock, or None): feed the watchdog."""
        self._last_t = t
        self._last_fresh_now = now
        if rx is not None and not (type(rx) is float and rx == rx):
            rx = -_INF  # a stamp that is not a time: as old as can be (never fresh force)
        self._fresh_rx = rx
        self._n_fresh += count
        self._ever_fresh = True
        spell = self._spell
        if spell is not None and now - spell[2] >= SPELL_QUIET_S:
            self._end_spell(now)

    def _end_spell(self, now: float) -> None:
        spell = self._spell
        assert spell is not None
        self._spell = None
        data = {"count": int(spell[0]), "since_s": spell[2] - spell[1], "now": now}
        self._events.append(("invalid_sample_end", data))

    def _take_fresh(self, s: Sample, now: float) -> bool:
        """:meth:`_take`'s usual case on its own: a new valid reading of ``n_dof`` finite
        values, its force within a sensor range shared by every DOF, while no spell of
        invalid samples, wait or stale spell runs; fed to the watchdog. False (nothing
        done) for anything else, which :meth:`_take` then checks in full."""
        try:
            t = s.t
            if not (
                type(t) is float
                and t > self._last_t
                and s.valid is True
                and self._spell is None
                and not self._waiting
                and not self._stale
                and self._max_reading is not None
                and s.position.size == self._n
            ):
                return False
            force = s.force.tolist()
            if not math.isfinite(
                t + sum(s.position.tolist()) + sum(s.velocity.tolist()) + sum(force)
            ) or (self._check_reading and max(map(abs, force)) > self._max_reading):
                return False
        except (AttributeError, TypeError, ValueError):
            return False
        self._latest = s
        self._seen = True
        self._last_t = t
        self._last_fresh_now = now
        rx = s.rx
        if rx is not None and not (type(rx) is float and rx == rx):
            rx = -_INF  # not a time: as old as can be (as in _fresh)
        self._fresh_rx = rx
        self._n_fresh += 1
        self._ever_fresh = True
        return True

    def _take(self, s: Any, now: float) -> None:
        """Check one new sample from the backend; sets ``_latest`` and feeds the watchdog."""
        self._latest = s
        self._seen = True
        try:
            t = s.t
            if type(s) is Sample and type(t) is float and t > self._last_t and s.valid is True:
                # the usual case, inline: a new valid reading that passes _reading_ok
                # (the same checks), fed to the watchdog as _fresh does
                pos = s.position
                force = s.force.tolist()
                if (
                    pos.size == self._n
                    and math.isfinite(t + sum(pos.tolist()) + sum(s.velocity.tolist()) + sum(force))
                    and (
                        not self._check_reading
                        or (
                            max(map(abs, force)) <= self._max_reading
                            if self._max_reading is not None
                            else len(force) == len(self._reading_dof)
                            and all(map(_le, map(abs, force), self._reading_dof))
                        )
                    )
                    and self._spell is None
                    and not self._waiting
                    and not self._stale
                ):
                    self._last_t = t
                    self._last_fresh_now = now
                    rx = s.rx
                    if rx is not None and not (type(rx) is float and rx == rx):
                        rx = -_INF  # not a time: as old as can be (as in _fresh)
                    self._fresh_rx = rx
                    self._n_fresh += 1
                    self._ever_fresh = True
                    return
            ok = math.isfinite(s.t) and self._reading_ok(s.position, s.velocity, s.force)
        except (AttributeError, TypeError, ValueError):
            ok = False
        valid = getattr(s, "valid", False) is True
        if not ok or not valid:
            if not isinstance(s, Sample):
                self._latest = None  # not a sample at all
            elif valid:  # flagged valid but is not: the level must not use it
                self._latest = replace(s, valid=False)
            self._counters["invalid_samples"] += 1
            spell = self._spell
            if spell is None:  # a new spell of invalid samples: one event until it ends
                self._spell = [1, now, now]
                t = getattr(s, "t", None)
                t = float(t) if isinstance(t, (int, float)) and math.isfinite(t) else None
                self._events.append(("invalid_sample", {"t": t, "now": now}))
            else:
                spell[0] += 1
                spell[2] = now
        elif s.t > self._last_t:
            self._fresh(s.t, now, 1, getattr(s, "rx", None))
            if self._waiting:  # the first sample: nothing to ramp back to
                self._waiting = False
                self._events.append(("device_ok", {"t": s.t, "ramp_s": 0.0}))
            if self._stale and self._dev.status is not _LOST:
                self._stale = False
                self._resume_at = now
                self._events.append(("device_ok", {"t": s.t, "ramp_s": self._ramp_s}))

    def _update_ramp(self, now: float) -> None:
        if self._ramp_s <= 0.0:
            self._scale = 1.0
        else:
            self._scale = min(1.0, max(0.0, (now - self._resume_at) / self._ramp_s))
        if self._scale >= 1.0:
            self._resume_at = None

    # -------------------------------------------------------------- command
    def _owned(self, field_name: str, values: list[float]) -> np.ndarray:
        """A read-only array the gate made holding ``values``.

        The one made for the same values last time is reused: positions,
        damping and stiffness rarely change between ticks, and an array the
        gate made and never handed out writeable cannot have changed since.
        """
        last = self._sent_arrays.get(field_name)
        if last is not None and last[0] == values:
            return last[1]
        arr = immutable(values)
        self._sent_arrays[field_name] = (values, arr)
        return arr

    def _send(self, cmd: Command) -> Command:
        try:
            self._dev.command(cmd)
        except Exception as exc:
            self._error("command", exc)
        else:
            if self._failing:
                self._failing.discard("command")
        return cmd

    def _send_safe(self, now: float) -> Command:
        self._counters["safe_commands"] += 1
        self._prev_force = [0.0] * self._n
        self._prev_cmd_now = now
        return self._send(self._safe)

    def _bad_command(self, now: float, counter: str, detail: str) -> Command:
        self._counters[counter] += 1
        if not self._bad_cmd_run:
            self._bad_cmd_run = True
            self._events.append(("invalid_command", {"reason": detail, "now": now}))
        return self._send_safe(now)

    def _clamped(
        self, field_name: str, requested: list[float], sent: list[float], now: float
    ) -> None:
        self._counters["clamped_" + field_name] += 1
        episode = self._clamping.get(field_name)
        if episode is None:
            self._clamping[field_name] = [1, requested]
        else:
            episode[0] += 1
            if field_name in _FORCE_FIELDS or episode[1] == requested:
                return
            episode[1] = requested  # a new set point, clamped as well
        self._events.append(
            ("clamp", {"field": field_name, "requested": requested, "sent": sent, "now": now})
        )

    def _unclamped(self, field_name: str, now: float) -> None:
        episode = self._clamping.pop(field_name)
        self._events.append(
            ("clamp_end", {"field": field_name, "commands": episode[0], "now": now})
        )

    def command(self, cmd: Command) -> Command:
        """Clamp ``cmd`` to the profile, send it, and return what was sent.

        Never raises on the command: anything that is not a command of
        ``n_dof`` finite real numbers per field (any type, shape or dtype,
        integers beyond float range, attributes that raise) is replaced by
        the safe command. What is sent is always arrays the gate made, so a
        later write to the level's buffers cannot change it.
        """
        try:
            return self._command(cmd)
        except Exception as exc:  # a hostile object defeated the checks below: refuse it
            return self._bad_command(
                self._clock.now(), "bad_shape_commands", f"unusable command ({type(exc).__name__})"
            )

    def _command(self, cmd: Command) -> Command:
        self._n_commands += 1
        now = self._clock.now()
        if self._started is None:
            self._started = now
        if not self._stale:
            last = self._last_fresh_now
            if (
                last is None
                or now - last > self._stale_after
                or self._dev.status is _LOST
            ):
                self._check_timeout(now)
        if self._stale or not self._ever_fresh:
            return self._send_safe(now)
        max_age = self._max_age
        if max_age is not None:
            age = now - self._last_fresh_now
            rx = self._fresh_rx
            if rx is not None:  # its age since it reached the machine, if that is more
                wire = self._rx_now() - rx
                if wire > age:
                    age = wire
            if age >= max_age:
                # the robot stopped streaming a few periods ago: no force from a frozen
                # sample, long before the watchdog's stale timeout
                self._counters["gap_safe_commands"] += 1
                if not self._gap:
                    self._gap = True
                    periods = age / self.control_period_s
                    self._events.append(
                        ("sample_gap", {"since_s": age, "periods": periods, "now": now})
                    )
                return self._send_safe(now)
            self._gap = False
        if self._resume_at is not None:
            self._update_ramp(now)
        n = self._n
        memo = self._memo
        # the memo entries that match this request (None: checked and clamped below)
        pos_m = damp_m = stiff_m = None
        try:
            if type(cmd) is not Command:
                raise TypeError("not a Command")
            force_a, position_a = cmd.force, cmd.position
            damping_a, stiffness_a = cmd.damping, cmd.stiffness
            nd = np.ndarray
            if not (
                (force_a is None or (type(force_a) is nd and force_a.dtype == _F64))
                and (position_a is None or (type(position_a) is nd and position_a.dtype == _F64))
                and (damping_a is None or (type(damping_a) is nd and damping_a.dtype == _F64))
                and (stiffness_a is None or (type(stiffness_a) is nd and stiffness_a.dtype == _F64))
            ):  # each field None or a float64 ndarray (what _plain tests), inline
                raise TypeError("not plain float64 fields")
            force = None if force_a is None else force_a.tolist()
            # a set point equal to the last one checked is known good: its checks and
            # clamp are not done again (a NaN never matches: NaN != NaN). The very array
            # checked last time, when it is a view of bytes (devices.base.immutable: its
            # values cannot change), is known without reading it (memo entry [4])
            position = damping = stiffness = None
            if position_a is not None:
                pos_m = memo.get("position")
                if pos_m is not None and position_a is pos_m[4]:
                    position = pos_m[0]
                else:
                    position = position_a.tolist()
                    if pos_m is not None and pos_m[0] != position:
                        pos_m = None
            if damping_a is not None:
                damp_m = memo.get("damping")
                if damp_m is not None and damping_a is damp_m[4]:
                    damping = damp_m[0]
                else:
                    damping = damping_a.tolist()
                    if damp_m is not None and damp_m[0] != damping:
                        damp_m = None
            if stiffness_a is not None:
                stiff_m = memo.get("stiffness")
                if stiff_m is not None and stiffness_a is stiff_m[4]:
                    stiffness = stiff_m[0]
                else:
                    stiffness = stiffness_a.tolist()
                    if stiff_m is not None and stiff_m[0] != stiffness:
                        stiff_m = None
            isfinite = math.isfinite
            if force is not None:
                if len(force) != n:
                    return self._bad_command(
                        now, "bad_shape_commands", f"expected {n} values, got {len(force)}"
                    )
                # one sum on the fast path; huge finite values may overflow it, so recheck
                if not isfinite(sum(force)) and not all(map(isfinite, force)):
                    return self._bad_command(now, "nonfinite_commands", "NaN or inf in command")
            if (
                (position is not None and pos_m is None)
                or (damping is not None and damp_m is None)
                or (stiffness is not None and stiff_m is None)
            ):
                for vals, known in ((position, pos_m), (damping, damp_m), (stiffness, stiff_m)):
                    if vals is not None and known is None:
                        if len(vals) != n:
                            return self._bad_command(
                                now, "bad_shape_commands", f"expected {n} values, got {len(vals)}"
                            )
                        if not isfinite(sum(vals)) and not all(map(isfinite, vals)):
                            return self._bad_command(
                                now, "nonfinite_commands", "NaN or inf in command"
                            )
        except (AttributeError, TypeError, ValueError):
            # lists, tuples, ints or odd arrays: normalise once (into plain arrays), or refuse
            normalised = _normalise(cmd)
            if normalised is None:
                return self._bad_command(
                    now, "bad_shape_commands", "fields must be 1-D sequences of real numbers"
                )
            self._n_commands -= 1
            return self._command(normalised)
        self._bad_cmd_run = False
        if force is None and position is None and damping is None and stiffness is None:
            # an explicit safe command (pause, end of trial) is honoured at once
            for name in list(self._clamping):
                self._unclamped(name, now)
            return self._send_safe(now)

        clamping = self._clamping
        if force is not None:
            fmax = self._fmax
            if fmax is not None:
                out = [fmax if f > fmax else (-fmax if f < -fmax else f) for f in force]
            elif n == 2:  # per-DOF limits of two DOF, unrolled
                m0, m1 = self._fmax_dof
                f0, f1 = force
                out = [
                    m0 if f0 > m0 else (-m0 if f0 < -m0 else f0),
                    m1 if f1 > m1 else (-m1 if f1 < -m1 else f1),
                ]
            else:
                out = [
                    m if f > m else (-m if f < -m else f)
                    for f, m in zip(force, self._fmax_dof, strict=True)
                ]
            if out != force:
                self._clamped("force", force, out, now)
            elif "force" in clamping:
                self._unclamped("force", now)
            scale = self._scale
            if scale < 1.0:
                out = [f * scale for f in out]
        else:
            out = [0.0] * n
        # force rate limit against what was last sent
        prev_now = self._prev_cmd_now if self._prev_cmd_now is not None else self._started
        span = now - prev_now
        rate = self._rate
        prev = self._prev_force
        limited = False
        if n == 2:  # the loops below, unrolled for two DOF
            r0, r1 = (rate, rate) if rate is not None else self._rate_dof
            p0, p1 = prev
            dfmax = r0 * span
            d = out[0] - p0
            if d > dfmax:
                out[0] = p0 + dfmax
                limited = True
            elif d < -dfmax:
                out[0] = p0 - dfmax
                limited = True
            dfmax = r1 * span
            d = out[1] - p1
            if d > dfmax:
                out[1] = p1 + dfmax
                limited = True
            elif d < -dfmax:
                out[1] = p1 - dfmax
                limited = True
        elif rate is not None:
            dfmax = rate * span
            for i in range(n):
                d = out[i] - prev[i]
                if d > dfmax:
                    out[i] = prev[i] + dfmax
                    limited = True
                elif d < -dfmax:
                    out[i] = prev[i] - dfmax
                    limited = True
        else:
            rates = self._rate_dof
            for i in range(n):
                dfmax = rates[i] * span
                d = out[i] - prev[i]
                if d > dfmax:
                    out[i] = prev[i] + dfmax
                    limited = True
                elif d < -dfmax:
                    out[i] = prev[i] - dfmax
                    limited = True
        if limited:
            if force is None:
                force = [0.0] * n  # ramping down to "no force" still needs a force field
            self._clamped("force_rate", force, list(out), now)
        elif "force_rate" in clamping:
            self._unclamped("force_rate", now)
        self._prev_force = out
        self._prev_cmd_now = now

        owned = self._owned
        pos_arr = damp_arr = stiff_arr = None
        if position is not None:
            if pos_m is None:
                rng = self._prange
                if rng is not None:
                    lo, hi = rng
                    pos_out = [hi if x > hi else (lo if x < lo else x) for x in position]
                else:
                    pos_out = [
                        b[1] if x > b[1] else (b[0] if x < b[0] else x)
                        for x, b in zip(position, self._prange_dof, strict=True)
                    ]
                pos_m = memo["position"] = (
                    position,
                    pos_out,
                    owned("position", pos_out),
                    pos_out != position,
                    position_a if _bytes_backed(position_a) else None,
                )
            pos_arr = pos_m[2]
            if pos_m[3]:
                self._clamped("position", position, list(pos_m[1]), now)
            elif "position" in clamping:
                self._unclamped("position", now)
        if damping is not None:
            if damp_m is None:
                rng = self._drange
                if rng is not None:
                    lo, hi = rng
                    d_out = [hi if x > hi else (lo if x < lo else x) for x in damping]
                else:
                    d_out = [
                        b[1] if x > b[1] else (b[0] if x < b[0] else x)
                        for x, b in zip(damping, self._drange_dof, strict=True)
                    ]
                damp_m = memo["damping"] = (
                    damping,
                    d_out,
                    owned("damping", d_out),
                    d_out != damping,
                    damping_a if _bytes_backed(damping_a) else None,
                )
            damp_arr = damp_m[2]
            if damp_m[3]:
                self._clamped("damping", damping, list(damp_m[1]), now)
            elif "damping" in clamping:
                self._unclamped("damping", now)
        if stiffness is not None:
            if stiff_m is None:
                kmax = self._kmax
                if kmax is not None:
                    k_out = [kmax if k > kmax else (0.0 if k < 0.0 else k) for k in stiffness]
                else:
                    k_out = [
                        m if k > m else (0.0 if k < 0.0 else k)
                        for k, m in zip(stiffness, self._kmax_dof, strict=True)
                    ]
                stiff_m = memo["stiffness"] = (
                    stiffness,
                    k_out,
                    owned("stiffness", k_out),
                    k_out != stiffness,
                    stiffness_a if _bytes_backed(stiffness_a) else None,
                )
            if stiff_m[3]:
                self._clamped("stiffness", stiffness, list(stiff_m[1]), now)
            elif "stiffness" in clamping:
                self._unclamped("stiffness", now)
            if self._scale < 1.0:
                stiff_arr = owned("stiffness", [k * self._scale for k in stiff_m[1]])
            else:
                stiff_arr = stiff_m[2]
        if clamping:  # a field the level stopped sending is no longer clamped
            for name, value in (
                ("force", force_a), ("position", position_a), ("damping", damping_a),
                ("stiffness", stiffness_a),
            ):  # fmt: skip
                if value is None and name in clamping:
                    self._unclamped(name, now)
        # always arrays the gate made: a read-only view of a buffer the level still
        # writes (or an array it can make writeable again) must not reach the device
        sent = Command(
            owned("force", out) if (force_a is not None or limited) else None,
            pos_arr,
            damp_arr,
            stiff_arr,
        )
        return self._send(sent)
