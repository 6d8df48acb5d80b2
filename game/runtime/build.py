"""Building a session from its options, and running one headless.

:func:`build_session` translates CLI or menu options into the parts of a
:class:`~game.runtime.session.Session` (level, device behind SafetyLimits,
engine, player, recorder, script) and opens the store; :func:`headless_session`
builds them from a config object, unrecorded. :func:`run_session` ticks a
session to its end headless (as fast as the CPU allows on a simulated device,
paced by the wall clock on real hardware).
"""

from __future__ import annotations

import dataclasses
import math
import os
import socket
import sys
import time
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any  # Any: parameter values, pygame surfaces

import numpy as np

from adaptation.challenge import CHALLENGE_PARAMETERS, ChallengeSettings, generic_laws
from adaptation.engine import AdaptationEngine, Law
from adaptation.params import ParameterError, apply_overrides
from adaptation.persistence import (
    LawContext,
)
from devices.base import Device, Drivable, Reseedable
from devices.base import unwrap as unwrap_device
from devices.clock import Clock, ManualClock
from devices.registry import INPUT_SOURCES
from game.runtime.loop import FixedStepLoop, RealClock
from game.runtime.options import (
    FRAME_HZ,
    SessionError,
    SessionOptions,
    SessionSeeds,
    camera_input,
    jsonable,
    new_seed,
    parse_input,
    parse_player,
)
from game.runtime.session import Session
from levels import base as levels_base
from levels.base import NO_INPUT, LevelConfig, LevelSpec, Player

if TYPE_CHECKING:  # imported where they are used
    from devices.replay import Recording
    from devices.safety import SafetyLimits
    from game.store import SessionStore


class SessionStartError(RuntimeError):
    """A built session could not be shown (its game's view failed); the message says why."""


RENDER_SIZE = (1280, 720)


def _is_simulated(device: Device) -> bool:
    return isinstance(unwrap_device(device), Drivable)


def _make_device(
    name: str, spec: LevelSpec, config: LevelConfig, options: Mapping[str, str]
) -> Device:
    from devices.registry import DeviceContext, make_device

    def load_recording(session_id: int) -> Recording:  # a replay's recording, from the store
        from game.store import recording_loader

        return recording_loader(options.get("db"))(session_id)

    return make_device(name, spec, config, options, DeviceContext(load_recording=load_recording))


def _make_safety(device: Device, clock: Clock) -> SafetyLimits:
    from devices.safety import SafetyLimits

    return SafetyLimits(device, clock)


def load_config(spec: LevelSpec, options: SessionOptions) -> LevelConfig:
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
    config: LevelConfig,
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
    config: LevelConfig,
    options: Mapping[str, str],
    rng: np.random.Generator,
    what: str = "--player virtual",
) -> Player:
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
    config: LevelConfig | None = None,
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


def build_session(
    options: SessionOptions, *, clock: Clock | None = None, headless: bool = False
) -> Session:
    """Translate ``options`` into a :class:`Session` (and start recording it).

    Raises SessionError/KeyError/ParameterError with a one-line message.
    ``clock`` is the wall clock for the watchdog of real devices (default
    :class:`RealClock`); simulated devices always run on session time.
    ``headless``: the session runs without a window (:func:`run_session`), so
    a camera input from a video file is decoded on the session's clock.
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
    camera_text = camera_input(options.input)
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
        from game.runtime.settings import open_store

        store = open_store(options.db)
    safety = None
    session_id = None
    camera = None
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
            refused = _refused_by_device(exc, safety)
            if refused is not None:  # what the options named cannot serve: a usage error
                raise SessionError(f"device {options.device!r}: {refused}") from None
            raise OSError(f"device {options.device!r} cannot be opened: {exc}") from exc
        if camera_text is not None:
            from game.runtime.camera import camera_link

            camera = camera_link(spec.name, camera_text, headless=headless)
        recorder = None
        if options.record:
            assert store is not None
            from game.store.privacy import file_reference, scrub_device_options

            stored_config = {
                "params": jsonable(dataclasses.asdict(config)),
                "overrides": dict(options.overrides),
                "saved_values": jsonable(dict(options.saved_values)),
                # extension and content hash, never the path or the file's name, which
                # can carry a person's name (game/store/privacy.py)
                "config_file": file_reference(options.config_file),
                "player": options.player,
                "script": file_reference(options.script),
                "seconds": options.seconds,
                # no robot address or host name, no key file
                "device_options": scrub_device_options(options.device_options),
                "control_hz": spec.control_hz,
            }
            if camera is not None:  # without the files' names (game/store/privacy.py)
                stored_config["input"] = "camera"
                stored_config["camera"] = camera.describe
            elif options.input is not None:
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
            camera=camera,
        )
        if notice:
            session.notices.append(notice)
            session._event("notice", {"message": notice})
    except BaseException:
        if camera is not None:
            camera.close()
        _undo_build(store, session_id, safety)
        raise
    return session


def _refused_by_device(exc: OSError, safety: SafetyLimits) -> str | None:
    """Why opening failed, when the device options named something that cannot serve
    this session (a usage error, exit 2), else None (the run failed: exit 1).

    Two cases: a ``robot=`` host name that does not resolve (the device's OSError
    comes from :class:`socket.gaierror`), and a stream the device refused (an LSL
    stream with another channel count than the game needs: the device's
    ``stream_refused`` event). A port in use or an address not on this machine
    stays a failure of the run.
    """
    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        if isinstance(e, socket.gaierror):
            return str(exc)
        e = e.__cause__ or e.__context__
    try:
        events = safety.drain_events()
    except Exception:  # the gate counts a backend's failure; nothing more to learn here
        return None
    for kind, data in events:
        if kind == "stream_refused":
            return str(data.get("message") or exc)
    return None


def _undo_build(
    store: SessionStore | None, session_id: int | None, safety: SafetyLimits | None
) -> None:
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
    return run_session(build_session(options, headless=True), render=render)


def run_session(
    session: Session,
    *,
    render: bool = False,
    wall_clock: Clock | None = None,
    sleep: Callable[[float], None] = time.sleep,
    on_frame: Callable[[Any, int], None] | None = None,
    on_notice: Callable[[str], None] | None = None,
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
    ``on_notice(message)`` hears, once each, what the device announced for
    the person running it (:meth:`Session.take_notices`: e.g. "whoever sends
    first is pinned as the robot"), as it happens; the app shows the same on
    screen. An exception or Ctrl-C (or SIGTERM, which the CLI raises as one)
    ends the session as ``aborted`` (the data recorded so far is kept) and
    propagates.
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
        # real hardware, or a webcam: the ticks follow the wall clock
        paced = not session.simulated or (session.camera is not None and session.camera.realtime)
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
            if on_notice is not None:
                for message in session.take_notices():
                    on_notice(message)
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
        status = "aborted" if session.stopped else "complete"
    finally:
        summary = session.finish(status)
        if on_notice is not None:
            for message in session.take_notices():  # what closing the device said
                on_notice(message)
    if session.stopped:  # an input failed mid-run (the camera): the run failed, with its reason
        from game.runtime.camera import InputStopped

        raise InputStopped(session.stopped)
    return summary
