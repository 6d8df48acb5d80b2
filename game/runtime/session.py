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

import math
import time
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any  # Any: parameter values, JSON-like summaries

import numpy as np

from adaptation.challenge import CHALLENGE_PARAMETERS, ChallengeSettings
from adaptation.engine import AdaptationEngine, Law, ParamChange
from adaptation.params import Parameter, ParameterError, apply_overrides
from adaptation.persistence import (
    HasPersistentState,
    SubjectStateStore,
    law_state_key,
)
from adaptation.state import CHANNELS
from devices.base import (
    Batched,
    Command,
    DeviceStatus,
    Drivable,
    Finite,
    HasCounters,
    SampleBatch,
)
from devices.base import unwrap as unwrap_device
from devices.clock import ManualClock
from game.runtime.loop import validate_rates
from game.runtime.options import (
    FRAME_HZ,
    PLAYER_STATE,
    SessionOptions,
    SessionSeeds,
    jsonable,
)
from levels.base import NO_INPUT, InputState, LevelConfig, LevelSpec, Player, StepResult

if TYPE_CHECKING:  # imported where they are used, when they are
    from devices.safety import SafetyLimits
    from game.runtime.camera import CameraLink
    from game.runtime.script import Action, Script, ScriptCursor
    from game.store import SessionRecorder, SessionStore

STALE_MESSAGE = "Device signal lost - paused until data is back"
#: the pause message before the device's first sample (status WAITING): nothing was lost yet
WAITING_MESSAGE = "Waiting for the device - paused until its first data arrive"
#: device events whose ``message`` is said once on screen (and stays in the events):
#: the UDP device pinned the first sender as the robot; LSL refused a stream
NOTICE_EVENTS = ("peer_pinned", "stream_refused")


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
        camera: the camera input (``--input camera:...``, :mod:`game.runtime.camera`),
            opened; it adds the hands to every tick's inputs, pauses the game
            while a hand is out of sight, and is closed by :meth:`finish`.
    """

    def __init__(
        self,
        spec: LevelSpec,
        config: LevelConfig,
        device: SafetyLimits,
        engine: AdaptationEngine,
        *,
        player: Player | None = None,
        recorder: SessionRecorder | None = None,
        script: Script | None = None,
        options: SessionOptions | None = None,
        seed: int = 0,
        clock: ManualClock | None = None,
        store: SessionStore | None = None,
        session_id: int | None = None,
        challenge: Law | None = None,
        challenge_settings: ChallengeSettings | None = None,
        input_sources: tuple[str, ...] | None = None,
        fixed_player_keys: Sequence[str] = (),
        camera: CameraLink | None = None,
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
        self.camera = camera
        #: why a human input holds the game (a hand out of the camera's sight), or None
        self.input_pause: str | None = None
        #: why the session was stopped by a failed input (:meth:`stop`), or None
        self.stopped: str | None = None
        self._stale = False
        self._summary: dict[str, Any] | None = None
        self._changes: list[ParamChange] = []
        self._events: list[tuple[float, str, dict[str, Any]]] = []
        self._notice_cursor = 0  # take_notices: events already looked at
        self._noticed: set[str] = set()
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
        self._cursor: ScriptCursor | None = None
        if script is not None:
            from game.runtime.script import ScriptCursor

            self._cursor = ScriptCursor(script)
        self._end_t = options.seconds
        if script is not None and script.end is not None:
            self._end_t = script.end if self._end_t is None else min(self._end_t, script.end)
        # the gate's own pending events, when it says whether a drain can be skipped
        # (nothing queued and no backend to poll): None to drain every tick
        from devices.safety import SafetyLimits

        self._event_queue: list[tuple[str, dict[str, Any]]] | None = (
            device.event_queue
            if isinstance(device, SafetyLimits) and not device.polls_backend
            else None
        )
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
            if self.device.status is DeviceStatus.WAITING:
                return WAITING_MESSAGE  # no first sample yet: nothing was lost
            return STALE_MESSAGE
        return self._user_pause or self.input_pause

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
        snap["assistance_scale"] = float(self.device.assistance_scale)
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

    def take_notices(self) -> list[str]:
        """Messages of the device events (:data:`NOTICE_EVENTS`) since the last call, each
        text once per session: for the screen (``App.notify``) or the terminal. The
        events themselves are recorded as they come."""
        start = self._notice_cursor
        events = self._events
        self._notice_cursor = len(events)
        out: list[str] = []
        for _t, kind, data in events[start:]:
            message = data.get("message") if kind in NOTICE_EVENTS else None
            if isinstance(message, str) and message and message not in self._noticed:
                self._noticed.add(message)
                out.append(message)
        return out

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

    def live_parameters(self) -> dict[str, Parameter]:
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

    def _follow_channel_start(
        self, old_config: LevelConfig, new_config: LevelConfig, source: str
    ) -> None:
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

    def stop(self, message: str | None, kind: str) -> None:
        """End the session now because an input ended (``message`` None: the event ``kind``
        only, e.g. a video file's end) or failed (``message`` in :attr:`stopped`)."""
        self._event(kind, {"message": message} if message else {})
        if message:
            self.stopped = message
        self.done = True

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

    def _run_action(self, act: Action) -> None:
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
        if self.camera is not None and not self.camera.inside:
            return self.camera.ticks(self, count, inputs)  # one tick at a time, with the hands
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
        queue = self._event_queue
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
        paused = self._stale or self._user_pause is not None or self.input_pause is not None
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
                    paused = self._stale or self._user_pause is not None or bool(self.input_pause)
                    inputs = cursor.inputs(t, given)
                if drive is not None:
                    if paused:
                        drive(zero_effort)
                    else:
                        drive(human_effort(inputs, act(observation(), dt) if act else None))
                    advance(dt)  # type: ignore[misc]  # bound whenever drive is (self._hot)
                if batched:
                    batch = self._read_batch()
                    sample = batch.latest
                else:
                    sample = read()
                events = drain_events() if queue is None or queue else None
                if events:
                    for kind, data in events:
                        event(kind, data)
                    # the gate announces every change of ``stale`` with an event
                    # (device_stale, device_ok): no events, no change to look for
                    if device.stale != self._stale:
                        self._stale = stale = not self._stale
                        event("pause" if stale else "resume", {"reason": STALE_MESSAGE})
                        paused = stale or self._user_pause is not None or bool(self.input_pause)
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
                try:
                    self.device.close()
                finally:
                    if self.camera is not None:
                        self.camera.close()  # its capture thread stops with the session
                    # what closing said (a spell of invalid samples ended, a backend's
                    # last events) is the session's too, recorded before the recorder closes
                    self._record_closing_events()
            metrics = jsonable(self.level.metrics())
            self.level.close()  # frees what the level holds (ring-wire's pybullet world)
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

    def _record_closing_events(self) -> None:
        """Record the events the device gives after :meth:`finish` closed it."""
        try:
            events = self.device.drain_events()
        except Exception:  # a closed backend's failure: nothing more to record
            return
        for kind, data in events:
            try:
                self._event(kind, data)
            except Exception:  # one odd event must not keep the session from closing
                continue


_SAFE = Command.safe()


__all__ = ["NOTICE_EVENTS", "STALE_MESSAGE", "WAITING_MESSAGE", "Session"]
