"""The session runner: one game session, one tick at a time.

A :class:`Session` wires a level, its device (behind :class:`SafetyLimits`),
the adaptation engine, an optional virtual player, an optional script and the
recorder, and advances them by one fixed step per :meth:`Session.tick`, in the
order of docs/ARCHITECTURE.md::

    effort = level.human_effort(inputs, player.act(level.observation(), dt))
    sim.drive(effort); sim.advance(dt)                 # simulated devices only
    sample = safety.read()
    result = level.step(sample, inputs, engine.state, dt)
    safety.command(level.device_command())
    engine.update(result.perf, dt)
    recorder.record(t, sample, engine.state, result)   # with a batch: every sample of it

Session time ``t`` (s) comes from a :class:`~game.runtime.loop.ManualClock` advanced by
``dt = 1/control_hz`` each tick, in the app as well as headless; the app's
fixed-step loop decides how many ticks run per frame. The safety watchdog uses
that clock for simulated devices and the injected (real) clock otherwise.

Session time keeps running while paused (so scripted resumes fire); the level,
the engine and the recorder only advance while the session is not paused.

Randomness: one seed per session, stored with it; every generator is spawned
from ``np.random.SeedSequence(seed)`` (level, player, laws, device). A
simulated device with ``reseed(rng)`` gets its own generator (sensor noise).

Stale device: when the watchdog marks the device stale the level stops
stepping, the device gets the safe command, ``device_stale`` and ``pause``
events are recorded and :attr:`Session.paused` holds a message for the
screen; when fresh data is back the session resumes by itself while
SafetyLimits ramps assistance up from zero.

State across sessions of a subject (:mod:`adaptation.persistence`): a virtual
player or a law that is :class:`~adaptation.persistence.HasPersistentState`
gets the subject's saved state back when the session is built (for a player,
keys given with ``--player virtual:key=value`` win). :meth:`Session.finish`
saves the player's state; when the session ends normally (``complete``) the
engine first calls each law's ``end_session()`` and then the laws' state is
saved. An aborted session saves no law state: it does not advance a schedule.

One session for every runner: the app, the CLI, benches, the mirror-square
sweeps and model training build a :class:`Session` from its parts
(:func:`build_session` from CLI-style options, :func:`headless_session` from
a config object); no game keeps a private runner.
"""

from __future__ import annotations

import dataclasses
import math
import os
import secrets
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from adaptation.challenge import CHALLENGE_PARAMETERS, ChallengeSettings, generic_laws
from adaptation.engine import AdaptationEngine, Law, ParamChange
from adaptation.params import ParameterError, apply_overrides
from adaptation.persistence import (
    HasPersistentState,
    LawContext,
    SubjectStateStore,
    law_state_key,
)
from adaptation.state import CHANNELS
from devices.base import Batched, Command, Drivable, Finite, HasCounters, Reseedable, SampleBatch
from devices.base import unwrap as unwrap_device
from devices.clock import Clock, ManualClock
from devices.registry import INPUT_SOURCES
from game.runtime.loop import FixedStepLoop, RealClock, validate_rates
from levels import base as levels_base
from levels.base import NO_INPUT, InputState, LevelSpec, StepResult

FRAME_HZ = 60
RENDER_SIZE = (1280, 720)
STALE_MESSAGE = "Device signal lost - paused until data is back"
PLAYER_STATE_KEY = "player/{game}"


class SessionError(ValueError):
    """The session cannot be built as asked (bad option); the message says why."""


#: the key of a virtual player's saved state (per subject and game, see SessionStore.load_state)
PLAYER_STATE = "player"
#: ``--input`` values: one source, ``all``, or several joined by ``+`` (``keyboard+gamepad``)
INPUT_CHOICES: tuple[str, ...] = (*INPUT_SOURCES, "all")


@dataclass
class SessionOptions:
    """What to run. Mirrors ``python main.py play``.

    Attributes:
        game: registry name of the level.
        device: device name (see devices.registry), "sim" = the level's simulated device.
        subject: pseudonymous subject ID; must exist in the store.
        protocol: one of the level's protocols.
        seed: session seed; None draws one (it is stored with the session).
        db: session store path; None = the per-user default.
        config_file: TOML file of level parameters.
        overrides: ``--set NAME=VALUE`` pairs (applied over the config file).
        player: ``"virtual"`` or ``"virtual:key=value,..."``; None = human input only.
        seconds: stop after this much session time, s; None = until the protocol ends.
        script: scripted playthrough (TOML, docs/scripts.md).
        record: write the session to the store.
        device_options: backend options (e.g. replay ``session=ID``).
        saved_values: parameter values saved by the settings menu; applied under
            the config file and ``--set`` (windowed runs only; headless runs
            depend on their arguments alone).
        input: which human inputs may play (``--input``): ``keyboard``,
            ``mouse``, ``gamepad``, ``all`` or several joined by ``+``; None =
            all of them (or the one a legacy ``--device keyboard|mouse|gamepad``
            names).
    """

    game: str
    device: str = "sim"
    subject: str | None = None
    protocol: str = "training"
    seed: int | None = None
    db: Path | None = None
    config_file: Path | None = None
    overrides: dict[str, str] = field(default_factory=dict)
    player: str | None = None
    seconds: float | None = None
    script: Path | None = None
    record: bool = True
    device_options: dict[str, str] = field(default_factory=dict)
    saved_values: dict[str, Any] = field(default_factory=dict)
    input: str | None = None


def parse_input(text: str | None) -> tuple[str, ...] | None:
    """``"keyboard"`` -> ``("keyboard",)``, ``"all"`` -> every source; None -> None.

    Raises :class:`SessionError` naming the valid values.
    """
    if text is None:
        return None
    parts = [p.strip().lower() for p in text.split("+")]
    if "all" in parts and len(parts) == 1:
        return INPUT_SOURCES
    bad = [p for p in parts if p not in INPUT_SOURCES]
    if bad or not parts:
        raise SessionError(
            f"--input {text!r}: use one of {', '.join(INPUT_CHOICES)} "
            "(or several joined by '+', e.g. keyboard+gamepad)"
        )
    return tuple(dict.fromkeys(parts))


def parse_player(text: str | None) -> tuple[str, dict[str, str]] | None:
    """``"virtual:skill=0.3,noise=0.1"`` -> ``("virtual", {"skill": "0.3", ...})``."""
    if text is None:
        return None
    kind, _, rest = text.partition(":")
    kind = kind.strip()
    if kind != "virtual":
        raise SessionError(f"unknown player {kind!r}; the only player is 'virtual'")
    return kind, parse_options(rest, "--player virtual")


def parse_pair(text: str, what: str) -> tuple[str, str]:
    """``"name = value"`` -> ``("name", "value")`` (the value may be empty or hold commas).

    The one ``key=value`` rule of the CLI (``--set``, ``--device x:...``,
    ``--player virtual:...``), the menu's device options and scripts' tools;
    raises :class:`SessionError` (a ValueError) saying ``what`` expected it.
    """
    key, eq, value = text.partition("=")
    if not eq or not key.strip():
        raise SessionError(f"{what}: expected key=value, got {text.strip()!r}")
    return key.strip(), value.strip()


def parse_options(text: str, what: str) -> dict[str, str]:
    """``"a=1,b=x"`` -> ``{"a": "1", "b": "x"}``; empty text -> ``{}`` (see :func:`parse_pair`)."""
    return dict(parse_pair(part, what) for part in text.split(",") if part.strip())


def new_seed() -> int:
    """A fresh session seed (63 bits, so it fits an SQLite integer)."""
    return secrets.randbits(63)


def _int_seed(ss: np.random.SeedSequence) -> int:
    return int(ss.generate_state(1, np.uint64)[0])


def jsonable(value: Any) -> Any:
    """Plain JSON types for summaries (numpy scalars/arrays, tuples, paths, NaN -> None)."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | set | frozenset):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return [jsonable(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, bool | int | float | str) or value is None:
        return value
    if isinstance(value, Path):
        return str(value)
    return str(value)


@dataclass(frozen=True)
class SessionSeeds:
    """The independent random streams of one session, all from its one seed.

    ``np.random.SeedSequence(seed).spawn(4)``: the level's reset seed, then
    generators for the virtual player, the laws and the device (sensor noise).
    """

    level: int
    player: np.random.Generator
    laws: np.random.Generator
    device: np.random.Generator

    @classmethod
    def from_seed(cls, seed: int) -> SessionSeeds:
        ss_level, ss_player, ss_laws, ss_device = np.random.SeedSequence(seed).spawn(4)
        gen = np.random.Generator
        return cls(
            _int_seed(ss_level),
            gen(np.random.PCG64(ss_player)),
            gen(np.random.PCG64(ss_laws)),
            gen(np.random.PCG64(ss_device)),
        )


def _is_simulated(device: Any) -> bool:
    return isinstance(unwrap_device(device), Drivable)


def _make_device(name: str, spec: LevelSpec, config: Any, options: Mapping[str, str]) -> Any:
    from devices.registry import DeviceContext, make_device

    def load_recording(session_id: int) -> Any:  # a replay's recording, from the store
        from game.store import recording_loader

        return recording_loader(options.get("db"))(session_id)

    return make_device(name, spec, config, options, DeviceContext(load_recording=load_recording))


def _make_safety(device: Any, clock: Clock) -> Any:
    from devices.safety import SafetyLimits

    return SafetyLimits(device, clock)


class Session:
    """One running session, composed from its parts.

    :func:`build_session` translates CLI/menu options into these parts (and
    records); :func:`headless_session` builds them from a config object.

    Args:
        spec: the game.
        config: its validated config.
        device: the device, already wrapped in
            :class:`~devices.safety.SafetyLimits` (opened).
        engine: the adaptation engine with the session's laws.
        player: a virtual player, already reset, or None (human input only).
        recorder: a :class:`~game.store.SessionRecorder`, or None.
        script: a loaded script (:mod:`game.runtime.script`), or None.
        options: what was asked (protocol, ``seconds``, subject, names for the
            summary); default: the training protocol of ``spec``, unrecorded.
        seed: the session seed; the level is reset from it
            (:class:`SessionSeeds`).
        clock: session time, advanced by ``dt`` each tick; the watchdog of a
            simulated device must read this clock. Default: a new one.
        store: the subject-state store (closed by :meth:`finish`), or None.
        session_id: the recorded session's ID, or None.
        challenge, challenge_settings: the generic challenge-point law when it
            drives difficulty, and its therapist settings.
        input_sources: human inputs that may play (``--input``); default:
            what the device allows (``devices.registry.input_sources``).
        fixed_player_keys: player options given explicitly; the subject's
            saved player state does not override them.
    """

    def __init__(
        self,
        spec: LevelSpec,
        config: Any,
        device: Any,
        engine: AdaptationEngine,
        *,
        player: Any | None = None,
        recorder: Any | None = None,
        script: Any | None = None,
        options: SessionOptions | None = None,
        seed: int = 0,
        clock: ManualClock | None = None,
        store: Any | None = None,
        session_id: int | None = None,
        challenge: Law | None = None,
        challenge_settings: ChallengeSettings | None = None,
        input_sources: tuple[str, ...] | None = None,
        fixed_player_keys: Sequence[str] = (),
    ) -> None:
        if options is None:
            options = SessionOptions(game=spec.name, record=False, seed=seed)
        if clock is None:
            clock = ManualClock()
        self.options = options
        self.spec = spec
        self.config = config
        self.seed = seed
        self.device = device
        self.engine = engine
        self.player = player
        self.script = script
        self.store = store
        self.recorder = recorder
        self.session_id = session_id
        self.clock = clock
        self.dt = 1.0 / spec.control_hz
        self.steps_per_frame = validate_rates(spec.control_hz, FRAME_HZ)
        self.level = spec.make_model(config, options.protocol)
        self.t = 0.0
        self.ticks = 0
        self.samples = 0
        self.done = False
        self.status: str | None = None
        self.last_result: StepResult | None = None
        self.frame_ms: list[float] = []
        #: messages for the user from the session set-up (e.g. a model fallback)
        self.notices: list[str] = []
        #: the generic challenge-point law when it drives difficulty, and its settings
        self.challenge = challenge
        self.challenge_settings = challenge_settings or ChallengeSettings()
        if input_sources is None:
            from devices.registry import input_sources as allowed_inputs

            input_sources = allowed_inputs(device)
        #: human inputs that may play this session (the app's input hub listens to these)
        self.input_sources: tuple[str, ...] = tuple(input_sources)
        self._user_pause: str | None = None
        self._stale = False
        self._summary: dict[str, Any] | None = None
        self._changes: list[ParamChange] = []
        self._events: list[tuple[float, str, dict[str, Any]]] = []
        inner = unwrap_device(device)
        self._zero_effort = np.zeros(int(inner.profile.n_dof))
        self._sim: Drivable | None = inner if isinstance(inner, Drivable) else None
        # a simulated device with an end (a replay) finishes the session when it ends
        self._finite: Finite | None = (
            inner if self._sim is not None and isinstance(inner, Finite) else None
        )
        # a level that wants every sample since its last tick (e.g. EMG) gets a batch
        self._batched = bool(self.level.wants_batches)
        self._dev_read_batch = device.read_batch if isinstance(device, Batched) else None
        self._cursor = None
        if script is not None:
            from game.runtime.script import ScriptCursor

            self._cursor = ScriptCursor(script)
        self._end_t = options.seconds
        if script is not None and script.end is not None:
            self._end_t = script.end if self._end_t is None else min(self._end_t, script.end)
        # bound once: the tick runs hundreds of times per second
        self._dev_read = device.read
        self._drain_changes = engine.drain_changes
        # (the level's and the player's methods are looked up each tick: they may change)
        sim = self._sim
        self._hot = (
            clock.advance,
            sim.drive if sim is not None else None,
            sim.advance if sim is not None else None,
            device.read,
            device.drain_events,
            device.command,
            engine.update,
            engine.pending_changes,
        )
        self.level.reset(seed=SessionSeeds.from_seed(seed).level)
        self._event("session_start", {"seed": seed, "protocol": options.protocol})
        self._restore_subject_state(fixed_player_keys)
        self._wall_start = time.perf_counter()

    # -- state across sessions ------------------------------------------------
    @property
    def subject_store(self) -> SubjectStateStore | None:
        """Where the subject's player and law state is kept (None: not kept)."""
        if self.store is None or self.options.subject is None:
            return None
        return self.store

    def _restore_subject_state(self, fixed_player_keys: Sequence[str]) -> None:
        store = self.subject_store
        if store is None:
            return
        subject, game = self.options.subject, self.spec.name
        assert subject is not None
        player = self.player
        if isinstance(player, HasPersistentState):
            saved = store.load_state(subject, game, PLAYER_STATE)
            keep = {k: v for k, v in (saved or {}).items() if k not in fixed_player_keys}
            if keep:
                player.restore_state(keep)
        for channels, law in self.engine.laws():
            if not isinstance(law, HasPersistentState):
                continue
            saved = store.load_state(subject, game, law_state_key(channels))
            if saved is None:
                continue
            try:
                law.restore_state(saved)
            except (TypeError, ValueError) as exc:  # a damaged entry starts the law afresh
                message = f"the saved state of the {'+'.join(channels)} law is unusable ({exc})"
                self.notices.append(f"{message}; it starts afresh")
                self._event("notice", {"message": self.notices[-1]})

    def _save_subject_state(self, ended_normally: bool) -> None:
        store = self.subject_store
        if store is None:
            return
        subject, game = self.options.subject, self.spec.name
        assert subject is not None
        if isinstance(self.player, HasPersistentState):
            store.save_state(subject, game, PLAYER_STATE, jsonable(self.player.persistent_state()))
        if not ended_normally:
            return  # an aborted session does not advance a law's schedule
        self.engine.end_session()
        for channels, law in self.engine.laws():
            if isinstance(law, HasPersistentState):
                data = jsonable(law.persistent_state())
                store.save_state(subject, game, law_state_key(channels), data)

    # -- state -----------------------------------------------------------
    @property
    def paused(self) -> str | None:
        """Why the session is paused (shown on screen), or None while it runs."""
        if self._stale:
            return STALE_MESSAGE
        return self._user_pause

    @property
    def simulated(self) -> bool:
        """True when the device is stepped by the session (physics or replay)."""
        return self._sim is not None

    @property
    def control_hz(self) -> int:
        return self.spec.control_hz

    @property
    def score(self) -> float:
        return float(self.level.score)

    @property
    def end_t(self) -> float | None:
        """Session time (s) at which the session stops: ``--seconds`` or the script's
        ``end``, whichever is sooner; None when only the level's protocol ends it."""
        return self._end_t

    def snapshot(self) -> dict[str, Any]:
        """The level snapshot plus ``adapt``, ``drivers``, ``t``, ``paused``, ``score``.

        With an :attr:`end_t` it also carries ``session_left_s`` (s, >= 0), and
        a training-protocol ``remaining_s`` (the level's seconds left) is capped
        at it, so a level's "time left" never promises more than ``--seconds``.
        """
        snap = dict(self.level.snapshot())
        end = self._end_t
        if end is not None:
            left = max(0.0, end - self.t)
            snap["session_left_s"] = left
            remaining = snap.get("remaining_s")
            if snap.get("protocol", "training") == "training" and isinstance(
                remaining, int | float
            ):
                snap["remaining_s"] = min(float(remaining), left)
        snap["adapt"] = self.engine.state.as_dict()
        snap["drivers"] = {c: self.engine.driver(c) for c in CHANNELS}
        snap["t"] = self.t
        snap["paused"] = self.paused
        snap["score"] = self.score
        snap["assistance_scale"] = float(getattr(self.device, "assistance_scale", 1.0))
        return snap

    # -- recording helpers -------------------------------------------------
    def _event(self, kind: str, data: Mapping[str, Any] | None = None) -> None:
        payload = jsonable(dict(data or {}))
        self._events.append((self.t, kind, payload))
        if self.recorder is not None:
            self.recorder.event(self.t, kind, payload)

    def _log_changes(self, changes: Sequence[ParamChange]) -> None:
        t = self.t
        rec = self.recorder
        for ch in changes:
            if ch.t != t:  # engine time stops while paused (and sums its dt)
                ch = ParamChange(t, ch.name, ch.old, ch.new, ch.source)
            self._changes.append(ch)
            if rec is not None:
                rec.param_change(ch)

    @property
    def param_changes(self) -> list[ParamChange]:
        """Every change logged so far (engine, therapist, script), in session time."""
        return list(self._changes)

    @property
    def events(self) -> list[tuple[float, str, dict[str, Any]]]:
        """Every (t, kind, data) event of this session so far."""
        return list(self._events)

    # -- therapist / script actions -----------------------------------------
    def pin(self, channel: str, values: Sequence[float], source: str = "therapist") -> None:
        """Hold ``channel`` at ``values``; refuses bad channels/values (ParameterError)."""
        try:
            vals = tuple(float(v) for v in values)
            self.engine.pin(channel, vals, source)
        except KeyError as exc:
            raise ParameterError(str(exc.args[0])) from None
        except (TypeError, ValueError) as exc:
            raise ParameterError(str(exc)) from None
        self._event("pin", {"channel": channel, "values": list(vals), "source": source})
        self._log_changes(self.engine.drain_changes())

    def unpin(self, channel: str, source: str = "therapist") -> None:
        """Give ``channel`` back to its law or fixed value."""
        if channel not in CHANNELS:
            raise ParameterError(f"unknown channel {channel!r}; channels are {', '.join(CHANNELS)}")
        was = self.engine.is_pinned(channel)
        self.engine.unpin(channel)
        if was:
            self._event("unpin", {"channel": channel, "source": source})

    def live_parameters(self) -> dict[str, Any]:
        """Rows of every parameter that may change now: the level's ``live`` ones,
        plus the generic challenge law's settings when that law runs."""
        rows = {n: r for n, r in self.spec.parameters().items() if r.live}
        if self.challenge is not None:
            rows.update(CHALLENGE_PARAMETERS)
        return rows

    def parameter_value(self, name: str) -> Any:
        """The current value of a parameter of :meth:`live_parameters` (or of the config)."""
        if name in CHALLENGE_PARAMETERS:
            return getattr(self.challenge_settings, name)
        return getattr(self.config, name)

    def _set_challenge(self, name: str, raw: Any, source: str) -> Any:
        if self.challenge is None:
            raise ParameterError(f"{name}: the generic challenge law does not run in this session")
        new = apply_overrides(self.challenge_settings, {name: raw})
        value = getattr(new, name)
        old = getattr(self.challenge_settings, name)
        try:
            setattr(self.challenge, name.removeprefix("challenge_"), value)
        except ValueError as exc:
            raise ParameterError(f"{name}: {exc}") from None
        self.challenge_settings = new
        self._log_changes([ParamChange(self.t, name, (old,), (value,), source)])
        return value

    def set_parameter(self, name: str, raw: Any, source: str = "therapist") -> Any:
        """Change a ``live`` parameter now; returns the parsed value.

        Raises :class:`ParameterError` (naming the parameter and its range) and
        keeps the old value when ``raw`` is refused or the parameter is not live.
        """
        if name in CHALLENGE_PARAMETERS:
            return self._set_challenge(name, raw, source)
        rows = self.spec.parameters()
        row = rows.get(name)
        if row is None:
            known = ", ".join(sorted(rows)) or "(none)"
            raise ParameterError(f"unknown parameter {name!r}; known parameters: {known}")
        if not row.live:
            live = ", ".join(sorted(n for n, r in rows.items() if r.live)) or "(none)"
            raise ParameterError(
                f"{name} cannot be changed while a session runs; live parameters: {live}"
            )
        new_config = apply_overrides(self.config, {name: raw})
        old = getattr(self.config, name)
        value = getattr(new_config, name)
        try:
            self.level.set_live_parameter(name, value)
        except (KeyError, ValueError) as exc:
            msg = exc.args[0] if exc.args else str(exc)
            raise ParameterError(str(msg)) from None
        old_config, self.config = self.config, new_config
        self._log_changes([ParamChange(self.t, name, (old,), (value,), source)])
        self._follow_channel_start(old_config, new_config, source)
        return value

    def _follow_channel_start(self, old_config: Any, new_config: Any, source: str) -> None:
        """A live parameter that is a channel's start value moves that element now.

        E.g. mirror-square's ``healthy_damping`` is element 0 of the damping
        channel: without this the level would use the new value while the
        engine, the recording and the overlay kept the old one. A pinned
        channel stays pinned (at the new value); a fixed one is left alone.
        """
        try:
            before = self.spec.channel_specs(old_config)
            after = self.spec.channel_specs(new_config)
        except (TypeError, ValueError):  # the new value does not make valid channel specs
            return
        engine = self.engine
        for channel in CHANNELS:
            a, b = before.get(channel).initial, after.get(channel).initial
            if a == b or len(a) != len(b) or engine.driver(channel) == "fixed":
                continue
            now = engine.state.get(channel)
            values = tuple(y if x != y else v for x, y, v in zip(a, b, now, strict=True))
            pinned = engine.is_pinned(channel)
            try:
                engine.pin(channel, values, source)
            except ValueError:  # outside the channel's bounds: the level's value still applies
                continue
            if not pinned:
                engine.unpin(channel)  # back to its law, from the new value
        changes = engine.drain_changes()
        if changes:
            self._log_changes(changes)

    def pause(self, reason: str = "Paused") -> None:
        """Stop the level (time keeps running); the device gets the safe command."""
        if self._user_pause is None:
            self._user_pause = reason
            self._event("pause", {"reason": reason})
            self.device.command(Command.safe())

    def resume(self) -> None:
        """Undo :meth:`pause`; a stale device still keeps the session paused."""
        if self._user_pause is not None:
            self._user_pause = None
            self._event("resume", {})

    def set_view_layout(
        self, rect: tuple[float, float, float, float], window: tuple[float, float]
    ) -> None:
        """Where the level's view is drawn: ``rect`` (x, y, w, h) in a ``window`` (w, h), px.

        The play scene calls it when the view's rectangle changes; the level
        maps the window-normalised pointer with it (``Level.set_view_layout``).
        """
        self.level.set_view_layout(rect, window)

    def record_frame(self, ms: float) -> None:
        """Note one drawn frame's time (ms) for the summary's ``frame_ms``."""
        self.frame_ms.append(float(ms))

    def _run_action(self, act: Any) -> None:
        try:
            if act.kind == "pin":
                self.pin(act.target, act.values, source="script")
            elif act.kind == "unpin":
                self.unpin(act.target, source="script")
            elif act.kind == "set":
                self.set_parameter(act.target, act.value, source="script")
            elif act.kind == "pause":
                self.pause(act.reason)
            elif act.kind == "resume":
                self.resume()
        except ParameterError as exc:
            # checked at load; a refusal here (e.g. a level's own check) is logged, not fatal
            self._event("script_error", {"action": act.describe(), "error": str(exc)})

    # -- the tick ------------------------------------------------------------
    def tick(self, inputs: InputState = NO_INPUT) -> StepResult | None:
        """Run one fixed step of ``dt`` s; None when nothing stepped (paused or done)."""
        return self._ticks(1, inputs)

    def _ticks(self, count: int, inputs: InputState) -> StepResult | None:
        """Run up to ``count`` fixed steps, fewer when the session ends (the one tick).

        Returns the last step's result (None when it did not step). The
        device's, engine's, level's and player's per-tick callables are bound
        once per call rather than once per tick: a headless run is one call
        (:meth:`run_to_end`), and the tick's own cost is measured against the
        deleted private runner in bench/headless.py.
        """
        if self.done or count <= 0:
            return None
        (
            clock_advance,
            drive,
            advance,
            read,
            drain_events,
            command,
            update,
            pending_changes,
        ) = self._hot
        level = self.level
        observation, human_effort, step = level.observation, level.human_effort, level.step
        device_command = level.device_command
        player = self.player
        act = player.act if player is not None else None
        device = self.device
        engine = self.engine
        recorder = self.recorder
        record = recorder.record if recorder is not None else None
        cursor = self._cursor
        batched = self._batched
        finite = self._finite
        end = self._end_t
        end_at = end - 1e-9 if end is not None else math.inf
        zero_effort = self._zero_effort
        event = self._event
        dt = self.dt
        given = inputs
        # per-tick counters live in locals and are written back once (also on an
        # exception); the session time self.t is set each tick (events carry it)
        n = self.ticks
        samples = self.samples
        last = self.last_result
        state = engine.state  # refreshed after every update and script action
        # paused (by the user or a stale device): read once per call, then kept up to
        # date here, since only script actions and the gate's events change it mid-call
        paused = self._stale or self._user_pause is not None
        result: StepResult | None = None
        try:
            for _ in range(count):
                n += 1
                self.t = t = n * dt  # a product, not a sum: no drift over hours of ticks
                clock_advance(dt)
                if cursor is not None:
                    for action in cursor.due_actions(t):
                        self._run_action(action)  # may pin a channel or pause
                    state = engine.state
                    paused = self._stale or self._user_pause is not None
                    inputs = cursor.inputs(t, given)
                if drive is not None:
                    if paused:
                        drive(zero_effort)
                    else:
                        drive(human_effort(inputs, act(observation(), dt) if act else None))
                    advance(dt)
                if batched:
                    batch = self._read_batch()
                    sample = batch.latest
                else:
                    sample = read()
                events = drain_events()
                if events:
                    for kind, data in events:
                        event(kind, data)
                    # the gate announces every change of ``stale`` with an event
                    # (device_stale, device_ok): no events, no change to look for
                    if device.stale != self._stale:
                        self._stale = stale = not self._stale
                        event("pause" if stale else "resume", {"reason": STALE_MESSAGE})
                        paused = stale or self._user_pause is not None
                if paused:
                    command(_SAFE)
                    result = None
                    done = False
                else:
                    if batched:
                        result = level.step_batch(batch, inputs, state, dt)
                    else:
                        result = step(sample, inputs, state, dt)
                    command(device_command())
                    state = update(result.perf, dt)
                    if pending_changes:
                        self._log_changes(self._drain_changes())
                    if sample is not None:
                        if record is not None:
                            if batched:  # every sample of the batch: a replay gives it back
                                record(t, sample, state, result, batch)
                            else:
                                record(t, sample, state, result)
                        samples += 1
                    if result.events:
                        for ev in result.events:
                            event(ev.kind, ev.data)
                    last = result
                    done = result.done
                if t >= end_at:
                    done = True
                if finite is not None and finite.finished and not done:
                    # a replay that has played its last sample ends the run (not a
                    # "signal lost" pause)
                    done = True
                    event("replay_end", {})
                if done:
                    self.done = True
                    break
        finally:
            self.ticks = n
            self.samples = samples
            self.last_result = last
        return result

    def _read_batch(self) -> SampleBatch:
        """Every sample since the last tick, through the safety gate (oldest first).

        A device without ``read_batch`` gives a batch of its latest sample.
        """
        if self._dev_read_batch is not None:
            batch = self._dev_read_batch()
            return batch if isinstance(batch, SampleBatch) else SampleBatch(tuple(batch))
        sample = self._dev_read()
        return SampleBatch(() if sample is None else (sample,))

    def run(self, seconds: float, inputs: InputState = NO_INPUT) -> int:
        """Tick for ``seconds`` of session time (or until done); returns ticks run."""
        before = self.ticks
        self._ticks(round(seconds * self.spec.control_hz), inputs)
        return self.ticks - before

    def run_to_end(self, inputs: InputState = NO_INPUT) -> int:
        """Tick back to back until the session is done; returns ticks run.

        Only for a session that ends by itself (``--seconds``, a script's end,
        the protocol, a replay's last sample), e.g. a headless run without
        drawing or pacing.
        """
        before = self.ticks
        while not self.done:
            self._ticks(1 << 20, inputs)
        return self.ticks - before

    # -- the end -------------------------------------------------------------
    def finish(self, status: str = "complete") -> dict[str, Any]:
        """End the session (idempotent) and return the summary (the ``--json`` object)."""
        if self._summary is not None:
            return self._summary
        wall = time.perf_counter() - self._wall_start
        self.done = True
        self.status = status
        score = self.score
        duration = self.t
        metrics: dict[str, Any] = {}
        ok = False
        try:
            try:
                self.device.command(_SAFE)
            finally:
                self.device.close()
            metrics = jsonable(self.level.metrics())
            self._save_subject_state(ended_normally=status == "complete")
            ok = True
        finally:
            # whatever failed above, the recording is closed (aborted if we are unwinding)
            try:
                if self.recorder is not None:
                    self.status = status if ok else "aborted"
                    self.recorder.close(self.status, score, duration, metrics)
            finally:
                if self.store is not None:
                    self.store.close()
        summary: dict[str, Any] = {
            "game": self.spec.name,
            "session_id": self.session_id,
            "seed": self.seed,
            "status": self.status,
            "protocol": self.options.protocol,
            "device": self.options.device,
            "subject": self.options.subject,
            "duration_s": duration,
            "samples": self.samples,
            "score": score,
            "metrics": metrics,
            "adaptation": self.engine.state.as_dict(),
            "wall_s": wall,
            "realtime_factor": (duration / wall) if wall > 0 else None,
        }
        if isinstance(self.device, HasCounters) and self.device.counters:
            summary["safety"] = jsonable(dict(self.device.counters))
        if self.frame_ms:
            ms = np.asarray(self.frame_ms)
            summary["frame_ms"] = {
                "median": float(np.median(ms)),
                "p99": float(np.percentile(ms, 99)),
                "frames": int(ms.size),
            }
        self._summary = jsonable(summary)
        return self._summary


_SAFE = Command.safe()


def load_config(spec: LevelSpec, options: SessionOptions) -> Any:
    """The level config: defaults, saved settings, the TOML file, ``--set`` (validated first)."""
    values: dict[str, Any] = dict(options.saved_values)
    if options.config_file is not None:
        from game.runtime.settings import read_config_file

        values.update(read_config_file(options.config_file, spec))
    values.update(options.overrides)
    for name in CHALLENGE_PARAMETERS:  # session settings, not the level's (see build_session)
        values.pop(name, None)
    return apply_overrides(spec.default_config(), values)


def make_engine(
    spec: LevelSpec,
    config: Any,
    protocol: str,
    rng: np.random.Generator,
    *,
    challenge_values: Mapping[str, Any] | None = None,
    context: LawContext | None = None,
    laws: Mapping[str, Law] | None = None,
) -> tuple[AdaptationEngine, Law | None, ChallengeSettings]:
    """The session's engine: the game's laws (or ``laws``), plus the generic challenge law.

    Returns ``(engine, challenge law or None, challenge settings)``. Training
    sessions give a difficulty channel no law drives the generic
    challenge-point law; evaluation sessions run without performance-based
    adaptation. ``challenge_values`` (``--set challenge_*``) are validated
    and refused (ParameterError) where that law does not run.
    """
    specs = spec.channel_specs(config)
    if laws is None:
        laws = spec.build_laws(config, protocol, rng, context)
    laws = dict(laws)
    challenge_values = dict(challenge_values or {})
    settings = apply_overrides(ChallengeSettings(), challenge_values)
    challenge = None
    if protocol != "evaluation":  # evaluation runs without performance adaptation
        with_generic = generic_laws(
            specs, laws, target=settings.challenge_target, step=settings.challenge_step
        )
        if with_generic.get("difficulty") is not laws.get("difficulty"):
            challenge = with_generic["difficulty"]
        laws = with_generic
    if challenge_values and challenge is None:
        raise ParameterError(
            f"{', '.join(challenge_values)}: the generic challenge law does not run in this "
            f"session ({spec.name} {protocol} has no difficulty channel for it or "
            "a law of its own)"
        )
    return AdaptationEngine(specs, laws), challenge, settings


def make_player(
    spec: LevelSpec,
    config: Any,
    options: Mapping[str, str],
    rng: np.random.Generator,
    what: str = "--player virtual",
) -> Any:
    """The game's virtual player with ``--player virtual:`` ``options``, reset from ``rng``.

    A refused option raises :class:`SessionError` starting with ``what``.
    """
    if spec.make_player is None:
        raise SessionError(f"{spec.name} has no virtual player")
    try:
        player = spec.make_player(config, dict(options))
    except (TypeError, ValueError) as exc:
        raise SessionError(f"{what}: {exc}") from None
    player.reset(rng)
    return player


def headless_session(
    game: str | LevelSpec,
    config: Any | None = None,
    *,
    protocol: str = "training",
    seed: int = 0,
    player: Mapping[str, str] | None = None,
    overrides: Mapping[str, Any] | None = None,
    seconds: float | None = None,
    laws: Mapping[str, Law] | None = None,
) -> Session:
    """A session of ``game``'s simulated device on session time, without the store.

    For runners that hold a config object rather than CLI options: tests,
    sweeps, model training, benches. ``overrides`` are validated
    (:func:`~adaptation.params.apply_overrides`) over ``config`` (default: the
    game's defaults); ``player`` are the ``--player virtual:`` options (``{}``:
    the default player; None: nobody plays); ``laws`` replace the game's own.
    Run it with :func:`run_session` or :meth:`Session.tick`.
    """
    spec = levels_base.get(game) if isinstance(game, str) else game
    if protocol not in spec.protocols:
        raise SessionError(f"{spec.name} has no protocol {protocol!r}")
    config = spec.default_config() if config is None else config
    if overrides:
        config = apply_overrides(config, dict(overrides))
    seeds = SessionSeeds.from_seed(seed)
    clock = ManualClock()
    device = spec.make_device(config)
    if isinstance(device, Reseedable):
        device.reseed(seeds.device)
    safety = _make_safety(device, clock)
    engine, challenge, settings = make_engine(spec, config, protocol, seeds.laws, laws=laws)
    pl = make_player(spec, config, player, seeds.player) if player is not None else None
    safety.open()
    options = SessionOptions(
        game=spec.name, protocol=protocol, seed=seed, seconds=seconds, record=False
    )
    return Session(
        spec,
        config,
        safety,
        engine,
        player=pl,
        options=options,
        seed=seed,
        clock=clock,
        challenge=challenge,
        challenge_settings=settings,
    )


def build_session(options: SessionOptions, *, clock: Clock | None = None) -> Session:
    """Translate ``options`` into a :class:`Session` (and start recording it).

    Raises SessionError/KeyError/ParameterError with a one-line message.
    ``clock`` is the wall clock for the watchdog of real devices (default
    :class:`RealClock`); simulated devices always run on session time.
    """
    spec = levels_base.get(options.game)  # KeyError lists the valid games
    if options.protocol not in spec.protocols:
        raise SessionError(
            f"{spec.name} has no protocol {options.protocol!r}; "
            f"protocols: {', '.join(spec.protocols)}"
        )
    if options.seconds is not None and not (math.isfinite(options.seconds) and options.seconds > 0):
        raise SessionError(f"--seconds must be a positive number, got {options.seconds!r}")
    player_opts = parse_player(options.player)
    if player_opts is not None and spec.make_player is None:
        raise SessionError(f"{spec.name} has no virtual player")
    sources = parse_input(options.input)
    if sources is not None and options.device in INPUT_SOURCES and sources != (options.device,):
        raise SessionError(
            f"--device {options.device} plays with the {options.device} only; for other "
            f"inputs use --device sim --input {options.input}"
        )
    config = load_config(spec, options)
    script = None
    if options.script is not None:
        from game.runtime.script import load_script

        script = load_script(options.script)
        script.check_against(spec, config)

    seed = new_seed() if options.seed is None else int(options.seed)
    if seed < 0:
        raise SessionError(f"--seed must be >= 0, got {seed}")
    seeds = SessionSeeds.from_seed(seed)

    store = None
    if options.record or (options.subject is not None and player_opts is not None):
        from game.store import SessionStore, default_db_path

        store = SessionStore(Path(options.db) if options.db is not None else default_db_path())
    safety = None
    session_id = None
    try:
        if (
            options.subject is not None
            and store is not None
            and not store.has_subject(options.subject)
        ):
            raise SessionError(
                f"unknown subject {options.subject!r}; add it with "
                f"'python main.py subjects add {options.subject}'"
            )
        notice = None
        if spec.subject_config is not None and store is not None and options.subject is not None:
            config, notice = spec.subject_config(config, store, options.subject)
        session_clock = ManualClock()
        device_options = dict(options.device_options)
        if options.device == "replay" and options.db is not None:
            device_options.setdefault("db", str(options.db))  # replay from the --db file
        device = _make_device(options.device, spec, config, device_options)
        simulated = _is_simulated(device)
        if player_opts is not None and (not simulated or options.device == "replay"):
            who = "the recording" if options.device == "replay" else "the person at the device"
            raise SessionError(
                f"--player virtual plays a simulated device; with --device {options.device} "
                f"{who} plays (leave out --player)"
            )
        if isinstance(device, Reseedable):
            device.reseed(seeds.device)
        safety = _make_safety(device, session_clock if simulated else (clock or RealClock()))
        challenge_values = {k: v for k, v in options.overrides.items() if k in CHALLENGE_PARAMETERS}
        engine, challenge, challenge_settings = make_engine(
            spec,
            config,
            options.protocol,
            seeds.laws,
            challenge_values=challenge_values,
            context=LawContext(spec.name, options.subject, store),
        )
        player = None
        if player_opts is not None:
            player = make_player(
                spec, config, player_opts[1], seeds.player, what=f"--player {options.player}"
            )
        try:
            safety.open()  # before the session row: a device that cannot open records nothing
        except OSError as exc:  # a port in use, an address not on this machine: say which device
            raise OSError(f"device {options.device!r} cannot be opened: {exc}") from exc
        recorder = None
        if options.record:
            assert store is not None
            from game.store.privacy import file_reference

            stored_config = {
                "params": jsonable(dataclasses.asdict(config)),
                "overrides": dict(options.overrides),
                "saved_values": jsonable(dict(options.saved_values)),
                # name and content hash, never the path (game/store/privacy.py)
                "config_file": file_reference(options.config_file),
                "player": options.player,
                "script": file_reference(options.script),
                "seconds": options.seconds,
                "device_options": dict(options.device_options),
                "control_hz": spec.control_hz,
            }
            if options.input is not None:
                stored_config["input"] = options.input
            if challenge is not None:
                stored_config["challenge"] = dataclasses.asdict(challenge_settings)
            session_id = store.start_session(
                options.subject, spec.name, options.device, options.protocol, seed, stored_config
            )
            from game.store import SessionRecorder

            recorder = SessionRecorder(store, session_id)
        session = Session(
            spec,
            config,
            safety,
            engine,
            player=player,
            recorder=recorder,
            script=script,
            options=options,
            seed=seed,
            clock=session_clock,
            store=store,
            session_id=session_id,
            challenge=challenge,
            challenge_settings=challenge_settings,
            input_sources=sources,
            fixed_player_keys=tuple(player_opts[1]) if player_opts is not None else (),
        )
        if notice:
            session.notices.append(notice)
            session._event("notice", {"message": notice})
    except BaseException:
        _undo_build(store, session_id, safety)
        raise
    return session


def _undo_build(store: Any | None, session_id: int | None, safety: Any | None) -> None:
    """Release what a failed :func:`build_session` had opened (best effort, then re-raise)."""
    try:
        if safety is not None:
            safety.close()
        if store is not None and session_id is not None:
            store.end_session(session_id, "aborted")
    except Exception:  # the original error matters more
        pass
    finally:
        if store is not None:
            store.close()


def run_headless(options: SessionOptions, *, render: bool = False) -> dict[str, Any]:
    """Build and run a whole session headless (see :func:`run_session`); return the summary."""
    return run_session(build_session(options), render=render)


def run_session(
    session: Session,
    *,
    render: bool = False,
    wall_clock: Clock | None = None,
    sleep: Callable[[float], None] = time.sleep,
    on_frame: Callable[[Any, int], None] | None = None,
) -> dict[str, Any]:
    """Tick ``session`` headless until it is done, then finish it; return the summary.

    A simulated device (the level's physics, a replay) runs on the manual
    clock as fast as the CPU allows, with no sleeping. Real hardware cannot be
    hurried: then the ticks follow ``wall_clock`` (default :class:`RealClock`)
    through the same fixed-step loop as the app, one tick per control period
    (``sleep`` until the next one is due), so a device sending at the control
    rate is read once per fresh sample rather than in bursts per frame.

    With ``render`` every frame (every ``control_hz/60`` ticks) is drawn to an
    off-screen 1280x720 surface by the level's view and timed for the
    summary's ``frame_ms``. ``on_frame(surface, index)`` then sees every drawn
    frame (e.g. to write a video with ``cv2.VideoWriter`` from
    ``pygame.surfarray.array3d``); its time is not counted in ``frame_ms``.
    An exception or Ctrl-C ends the session as
    ``aborted`` (the data recorded so far is kept) and propagates.
    """
    surface = view = None
    status = "aborted"
    try:
        if render:
            os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
            if "pygame" not in sys.modules:
                os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # off-screen only: no window
            import pygame

            pygame.display.init()
            pygame.font.init()
            surface = pygame.Surface(RENDER_SIZE)
            view = session.spec.make_view(session.config)
        per_frame = session.steps_per_frame
        perf = time.perf_counter
        paced = not session.simulated
        if paced:
            clock = wall_clock or RealClock()
            loop = FixedStepLoop(session.control_hz, FRAME_HZ)
            last = clock.now()
        undrawn = 0  # ticks since the last drawn frame
        if not paced and view is None:
            # nothing between frames (no drawing, no pacing): the ticks back to back
            session.run_to_end(NO_INPUT)
        while not session.done:
            steps = per_frame
            if paced:
                now = clock.now()
                steps, _ = loop.advance(now - last)
                last = now
            before = session.ticks
            session._ticks(steps, NO_INPUT)
            undrawn += session.ticks - before
            if view is not None and undrawn and (undrawn >= per_frame or session.done):
                undrawn = 0
                t0 = perf()
                view.draw(surface, session.snapshot(), 1.0)
                session.record_frame((perf() - t0) * 1000.0)
                if on_frame is not None:
                    on_frame(surface, len(session.frame_ms) - 1)
            if paced and not session.done:
                # one tick per control period (not a burst per frame): the device's
                # fresh samples are read at its own rate
                sleep(max(0.0, loop.until_next_step() - (clock.now() - last)))
        status = "complete"
    finally:
        summary = session.finish(status)
    return summary


__all__ = [
    "CHALLENGE_PARAMETERS",
    "ChallengeSettings",
    "SessionSeeds",
    "headless_session",
    "make_engine",
    "make_player",
    "parse_input",
    "parse_pair",
    "SessionError",
    "SessionOptions",
    "Session",
    "build_session",
    "run_headless",
    "run_session",
    "parse_player",
    "parse_options",
    "jsonable",
]
