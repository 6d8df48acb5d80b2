"""A lean headless runner for mirror-square (training scripts, tests, bench).

It runs the one-tick order of docs/ARCHITECTURE.md with the level's simulated
device behind :class:`devices.safety.SafetyLimits` and the adaptation engine,
on a manual clock, without the session store. ``game.session`` runs the same
level with recording; this runner exists so that the pre-train sweeps of the
default-model script and the tests do not need a database.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from adaptation.engine import AdaptationEngine, Law
from game.loop import ManualClock
from levels.base import NO_INPUT
from levels.mirror_square import SPEC
from levels.mirror_square.config import MirrorSquareConfig


@dataclass
class Trial:
    """Everything a headless trial leaves behind."""

    config: MirrorSquareConfig
    level: Any
    engine: AdaptationEngine
    device: Any
    ticks: int = 0
    events: list[tuple[float, str, dict[str, Any]]] = field(default_factory=list)
    metrics: dict[str, Any] = field(default_factory=dict)


def build_trial(
    config: MirrorSquareConfig,
    *,
    player: Mapping[str, str] | None = None,
    seed: int = 0,
    laws: Mapping[str, Law] | None = None,
) -> tuple[Trial, Any, ManualClock]:
    """Set up a trial (device opened, level reset); returns (trial, player, clock)."""
    from devices.safety import SafetyLimits

    ss_level, ss_player, ss_laws = np.random.SeedSequence(seed).spawn(3)
    clock = ManualClock()
    device = SafetyLimits(SPEC.make_device(config), clock)
    device.open()
    rng_laws = np.random.Generator(np.random.PCG64(ss_laws))
    engine = AdaptationEngine(
        SPEC.channel_specs(config),
        dict(laws) if laws is not None else SPEC.make_laws(config, "training", rng_laws),
    )
    pl = SPEC.make_player(config, dict(player or {})) if player is not None else None
    if pl is not None:
        pl.reset(np.random.Generator(np.random.PCG64(ss_player)))
    level = SPEC.make_model(config)
    level.reset(seed=int(ss_level.generate_state(1, np.uint64)[0]))
    return Trial(config, level, engine, device), pl, clock


def run_trial(
    config: MirrorSquareConfig,
    *,
    player: Mapping[str, str] | None = None,
    seed: int = 0,
    seconds: float | None = None,
    laws: Mapping[str, Law] | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> Trial:
    """Run one trial headless to its end (or ``seconds``); returns the :class:`Trial`.

    ``player`` are the ``--player virtual:`` options (``{}``: the default pair).
    """
    if overrides:
        config = replace(config, **dict(overrides))
    trial, pl, clock = build_trial(config, player=player, seed=seed, laws=laws)
    level, engine, safety = trial.level, trial.engine, trial.device
    sim = safety.inner
    dt = 1.0 / SPEC.control_hz
    n = int(round((seconds if seconds is not None else level.duration) * SPEC.control_hz))
    obs, act, effort = level.observation, (pl.act if pl else None), level.human_effort
    drive, advance, read, step = sim.drive, sim.advance, safety.read, level.step
    command, dcmd, update = safety.command, level.device_command, engine.update
    events = trial.events
    for k in range(1, n + 1):
        clock.advance(dt)
        drive(effort(NO_INPUT, act(obs(), dt) if act else None))
        advance(dt)
        sample = read()
        res = step(sample, NO_INPUT, engine.state, dt)
        command(dcmd())
        update(res.perf, dt)
        if res.events:
            t = k * dt
            events.extend((t, e.kind, dict(e.data)) for e in res.events)
        trial.ticks = k
        if res.done:
            break
    events.extend((trial.ticks * dt, kind, data) for kind, data in safety.drain_events())
    trial.metrics = level.metrics()
    return trial
