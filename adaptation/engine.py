"""The adaptation engine: per-channel laws, fixed values and therapist pins.

Each channel is driven by exactly one of (highest priority first):

1. a therapist pin (set and released live),
2. a fixed value,
3. a law.

A law may drive several channels (the torque-tracking law sets difficulty,
assistance and transparency from one error window); it is stepped once per
update and the engine keeps only the channels assigned to it. A law is
stepped even while all its channels are pinned or fixed, so it keeps
observing the subject (its error windows stay aligned, an assistance-as-needed
schedule records the repetitions done under a pin) and resumes from the
pinned value when released. Every output is clamped to the game's
:class:`~adaptation.state.ChannelSpecs` and every change is logged as a
:class:`ParamChange`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

from adaptation.state import CHANNELS, AdaptState, ChannelSpec, ChannelSpecs


@dataclass(frozen=True, init=False)
class Performance:
    """What a level reports to the adaptation laws each tick.

    Attributes:
        error: per-joint tracking error this tick (y - y_d), level unit (e.g. N·m).
        signals: named per-tick signals, e.g. ``speed_healthy`` in mm/s.
        trial_outcome: set only on the tick a trial or repetition ends: its
            performance or success in [0, 1].
        valid: False when the tick's sample was invalid; laws skip such ticks.
    """

    error: tuple[float, ...] = ()
    signals: Mapping[str, float] = field(default_factory=dict)
    trial_outcome: float | None = None
    valid: bool = True

    def __init__(
        self,
        error: tuple[float, ...] = (),
        signals: Mapping[str, float] | None = None,
        trial_outcome: float | None = None,
        valid: bool = True,
    ) -> None:
        # made every tick: the fields go straight into the instance dict (a third of
        # the frozen dataclass's own __init__); still frozen afterwards
        d = self.__dict__
        d["error"] = error
        d["signals"] = {} if signals is None else signals
        d["trial_outcome"] = trial_outcome
        d["valid"] = valid


@runtime_checkable
class Law(Protocol):
    """An adaptation law: pure state update, no I/O.

    ``update`` returns the new values of the channels it drives (any subset of
    :data:`~adaptation.state.CHANNELS`); channels it does not return keep
    their value. ``dt`` is the tick length in seconds.

    Optional, for state that outlives a session (see :mod:`adaptation.persistence`):
    ``persistent_state() -> dict`` and ``restore_state(data)`` (saved per
    subject and game), and ``end_session()``, called by
    :meth:`AdaptationEngine.end_session` when a session ends normally.
    """

    def update(
        self, state: AdaptState, perf: Performance, dt: float
    ) -> Mapping[str, tuple[float, ...]]: ...

    def reset(self) -> None: ...


#: AdaptationEngine's plan of an update: its laws, and per channel (channel, fixed
#: value or None, index of its law, its spec)
_Plan = tuple[
    tuple[Law, ...], tuple[tuple[str, tuple[float, ...] | None, int, ChannelSpec | None], ...]
]

#: who changed a channel: the engine (law or fixed value), the therapist, or a script
SOURCES: tuple[str, ...] = ("engine", "therapist", "script")


@dataclass(frozen=True)
class ParamChange:
    """One logged change of a channel or parameter.

    ``t`` is session time in s; ``source`` is "engine", "therapist" or "script".
    """

    t: float
    name: str
    old: tuple[float, ...]
    new: tuple[float, ...]
    source: str


class AdaptationEngine:
    """Compose laws per channel, clamp to bounds, honour therapist pins."""

    def __init__(
        self,
        specs: ChannelSpecs,
        laws: Mapping[str, Law] | None = None,
        fixed: Mapping[str, tuple[float, ...]] | None = None,
    ) -> None:
        self.specs = specs
        self._laws: dict[str, Law] = {}
        self._fixed: dict[str, tuple[float, ...]] = {}
        self._pins: dict[str, tuple[float, ...]] = {}
        # what update() does, worked out once per configuration (None: to be made)
        self._plan: _Plan | None = None
        self._fixed_pending = False
        for channel, law in (laws or {}).items():
            self.set_law(channel, law)
        for channel, values in (fixed or {}).items():
            self.set_fixed(channel, values)
        self._t = 0.0
        self._changes: list[ParamChange] = []
        self._state = self._apply_static(specs.initial_state())

    # -- configuration ---------------------------------------------------
    def _check(self, channel: str) -> None:
        if channel not in CHANNELS:
            raise KeyError(f"unknown channel {channel!r}; channels are {', '.join(CHANNELS)}")

    def _validate(self, channel: str, values: tuple[float, ...]) -> tuple[float, ...]:
        self._check(channel)
        spec = self.specs.get(channel)
        vals = tuple(float(v) for v in values)
        if len(vals) != len(spec.labels):
            raise ValueError(
                f"{channel} takes {len(spec.labels)} value(s) ({', '.join(spec.labels)}), "
                f"got {len(vals)}"
            )
        for label, v, lo, hi in zip(spec.labels, vals, spec.lower, spec.upper, strict=True):
            if not math.isfinite(v) or not lo <= v <= hi:
                raise ValueError(f"{channel}.{label} = {v} is outside [{lo}, {hi}] {spec.unit}")
        return vals

    def set_law(self, channel: str, law: Law | None) -> None:
        """Drive ``channel`` by ``law`` (None: no law); TypeError if it is not a :class:`Law`."""
        self._check(channel)
        if law is not None and not isinstance(law, Law):
            raise TypeError(f"the law for {channel} needs update() and reset(), got {law!r}")
        if law is None:
            self._laws.pop(channel, None)
        else:
            self._laws[channel] = law
        self._plan = None

    def set_fixed(self, channel: str, values: tuple[float, ...] | None) -> None:
        """Hold ``channel`` at ``values`` (checked as by :meth:`pin`) under any pin; None frees."""
        if values is None:
            self._fixed.pop(channel, None)
        else:
            self._fixed[channel] = self._validate(channel, values)
        self._plan = None

    def pin(self, channel: str, values: tuple[float, ...], source: str = "therapist") -> None:
        """Hold ``channel`` at ``values`` until :meth:`unpin`, logged with ``source``.

        Refuses (ValueError, the old value stays) values outside the channel's
        bounds, a wrong number of values and a source not in :data:`SOURCES`.
        """
        if source not in SOURCES:
            raise ValueError(f"source must be one of {', '.join(SOURCES)}, got {source!r}")
        vals = self._validate(channel, values)
        self._pins[channel] = vals
        self._plan = None
        self._set(channel, vals, source)

    def unpin(self, channel: str) -> None:
        """Release a pin: the fixed value or law drives ``channel`` from the next update on
        (a channel with neither keeps the pinned value)."""
        self._check(channel)
        self._pins.pop(channel, None)
        self._plan = None

    def is_pinned(self, channel: str) -> bool:
        return channel in self._pins

    def driver(self, channel: str) -> str:
        """'pinned', 'fixed', 'law' or 'none': what drives ``channel`` now."""
        if channel in self._pins:
            return "pinned"
        if channel in self._fixed:
            return "fixed"
        return "law" if channel in self._laws else "none"

    # -- running ---------------------------------------------------------
    @property
    def state(self) -> AdaptState:
        return self._state

    @property
    def time(self) -> float:
        return self._t

    def reset(self, state: AdaptState | None = None) -> None:
        for law in {id(law): law for law in self._laws.values()}.values():
            law.reset()
        self._t = 0.0
        self._state = self._apply_static(state or self.specs.initial_state())

    def _apply_static(self, state: AdaptState) -> AdaptState:
        for channel, values in {**self._fixed, **self._pins}.items():
            state = state.with_channel(channel, values)
        return state

    def _set(self, channel: str, values: tuple[float, ...], source: str) -> None:
        old = self._state.get(channel)
        if values != old:
            self._state = self._state.with_channel(channel, values)
            self._changes.append(ParamChange(self._t, channel, old, values, source))

    def _make_plan(self) -> _Plan:
        """The distinct laws in stepping order, and per channel (in CHANNELS order)
        what drives it: its fixed value, or the index of its law and its spec."""
        laws: list[Law] = []
        index: dict[int, int] = {}
        for each in self._laws.values():
            if id(each) not in index:
                index[id(each)] = len(laws)
                laws.append(each)
        channels: list[tuple[str, tuple[float, ...] | None, int, ChannelSpec | None]] = []
        for channel in CHANNELS:
            if channel in self._pins:
                continue
            if channel in self._fixed:
                channels.append((channel, self._fixed[channel], -1, None))
                continue
            law = self._laws.get(channel)
            if law is not None:
                channels.append((channel, None, index[id(law)], self.specs.get(channel)))
        self._plan = plan = (tuple(laws), tuple(channels))
        # the first update with this plan sets the fixed channels; until the plan is made
        # anew nothing else writes them, so later updates leave them out (see update)
        self._fixed_pending = any(fixed is not None for _, fixed, _, _ in channels)
        return plan

    def update(self, perf: Performance, dt: float) -> AdaptState:
        """Advance every law by ``dt`` s (finite, > 0) and return the clamped new state.

        Every law is stepped once, with the state before this update; then each
        channel takes its pin, its fixed value or its law's output, in that order.
        """
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be a finite positive tick length in s, got {dt}")
        self._t += dt
        state = self._state
        laws, channels = self._plan or self._make_plan()
        outputs = [each.update(state, perf, dt) for each in laws]
        isfinite = math.isfinite
        for channel, fixed, i, spec in channels:
            if fixed is not None:
                if getattr(self._state, channel) != fixed:
                    self._set(channel, fixed, "engine")
                continue
            out = outputs[i]
            if not out:  # most ticks: the law holds every channel
                continue
            values = out.get(channel)
            if values is None:
                continue
            # one sum on the fast path; huge finite values may overflow it, so recheck
            if not isfinite(sum(values)) and not all(isfinite(v) for v in values):
                continue  # a law never pushes NaN into the state; keep the old value
            assert spec is not None  # a law's channel has its spec in the plan
            self._set(channel, spec.clamp(tuple(values)), "engine")
        if self._fixed_pending:
            # the fixed values hold now; only pin, unpin, set_law and set_fixed (which drop
            # the plan) or reset (which applies them again) touch those channels
            self._fixed_pending = False
            self._plan = (laws, tuple(c for c in channels if c[1] is None))
        return self._state

    def laws(self) -> list[tuple[tuple[str, ...], Law]]:
        """Every distinct law with the channels it drives (a law may drive several)."""
        out: dict[int, tuple[list[str], Law]] = {}
        for channel in CHANNELS:
            law = self._laws.get(channel)
            if law is not None:
                out.setdefault(id(law), ([], law))[0].append(channel)
        return [(tuple(chs), law) for chs, law in out.values()]

    def end_session(self) -> None:
        """The session ended normally: every law with ``end_session()`` closes it, once.

        Not called for an aborted session, so an aborted session does not
        advance a law's schedule over sessions.
        """
        from adaptation.persistence import EndsSessions

        for _, law in self.laws():
            if isinstance(law, EndsSessions):
                law.end_session()

    @property
    def pending_changes(self) -> list[ParamChange]:
        """The changes not yet drained: a live, read-only view (the same list each time),
        so a caller ticking hundreds of times a second can test it without a call."""
        return self._changes

    def drain_changes(self) -> list[ParamChange]:
        """Return and forget the changes logged since the last call."""
        out = self._changes[:]
        self._changes.clear()  # the same list object: see pending_changes
        return out
