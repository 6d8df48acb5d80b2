"""Level conformance suite, parametrized over every registered level (test-only ones too).

Every level must reset deterministically, step through the session runner,
snapshot, draw to an off-screen 1280x720 surface, record, and replay: two runs
with the same seed/config give identical recordings, and replaying a
recording through the replay device reproduces the level's outputs. Each case
runs a few simulated seconds only.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import probe_level  # noqa: F401  (registers the test-only level)
import pytest

from adaptation.engine import Performance
from devices.base import Command, Sample
from game.runtime.build import build_session, run_session
from game.runtime.options import SessionOptions, jsonable
from game.store import SessionStore
from levels import base as levels_base
from levels.base import NO_INPUT, InputState, StepResult

SPECS = levels_base.registered(include_test_only=True)
NAMES = sorted(SPECS)
SECONDS = 2.0


def _options(name: str, db: Path | None, **kw: object) -> SessionOptions:
    spec = SPECS[name]
    base: dict[str, object] = {
        "game": name,
        "seed": 1234,
        "seconds": SECONDS,
        "db": db,
        "record": db is not None,
        "player": "virtual" if spec.make_player is not None else None,
    }
    base.update(kw)
    return SessionOptions(**base)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def pygame_display():
    import pygame

    pygame.display.init()
    pygame.font.init()
    yield pygame


def test_probe_level_is_test_only() -> None:
    assert probe_level.NAME in levels_base.registered(include_test_only=True)
    assert probe_level.NAME not in levels_base.registered()
    with pytest.raises(KeyError, match="valid games"):
        levels_base.get("no-such-game")


@pytest.mark.parametrize("name", NAMES)
def test_spec_tables_and_rates(name: str) -> None:
    spec = SPECS[name]
    assert spec.control_hz > 0 and spec.control_hz % 60 == 0, "control rate must be k * 60 Hz"
    assert spec.protocols and "training" in spec.protocols
    config = spec.default_config()
    assert dataclasses.is_dataclass(config)
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(config, next(iter(spec.parameters()), "x"), None)
    for row in spec.parameters().values():
        row.check(row.default)  # every default lies within its own range
        assert row.help, f"{name}.{row.name} needs a help text"
    assert spec.title and spec.input_help, "document the input mapping (LevelSpec.input_help)"
    initial = spec.channel_specs(config).initial_state()
    assert set(initial.as_dict()) == {"difficulty", "transparency", "assistance", "damping"}


@pytest.mark.parametrize("name", NAMES)
def test_reset_is_deterministic_and_snapshot_plain(name: str) -> None:
    spec = SPECS[name]
    level = spec.make_model(spec.default_config())
    level.reset(seed=7)
    first = json.dumps(jsonable(level.snapshot()), sort_keys=True)
    obs = level.observation()
    assert isinstance(obs, Mapping)
    level.reset(seed=7)
    assert json.dumps(jsonable(level.snapshot()), sort_keys=True) == first
    snap = level.snapshot()
    assert isinstance(snap, dict) and all(isinstance(k, str) for k in snap)
    json.dumps(jsonable(level.metrics()))
    assert math.isfinite(float(level.score))


@pytest.mark.parametrize("name", NAMES)
def test_step_contract_and_missing_data(name: str) -> None:
    spec = SPECS[name]
    session = build_session(_options(name, None))
    n_dof = session.device.profile.n_dof
    stepped = 0
    for _ in range(spec.control_hz // 2):
        result = session.tick(NO_INPUT)
        if result is None:
            continue
        stepped += 1
        assert isinstance(result, StepResult)
        assert isinstance(result.perf, Performance)
        assert all(isinstance(float(v), float) for v in result.outputs.values())
        assert isinstance(session.level.device_command(), Command)
    assert stepped > 0
    level = session.level
    effort = np.asarray(level.human_effort(InputState(keys=frozenset({"right"})), None))
    assert effort.shape == (n_dof,) and np.isfinite(effort).all()
    state = session.engine.state
    # data missing or invalid: the level must carry on and hand back a valid command
    for sample in (None, _invalid_sample(n_dof, session.t)):
        result = level.step(sample, NO_INPUT, state, session.dt)
        assert isinstance(result, StepResult)
        assert isinstance(level.device_command(), Command)
    session.finish()


PLAY_INPUT = InputState(
    axes={"lx": 0.6, "ly": 0.6, "rx": 0.6, "ry": 0.6},
    keys=frozenset({"w", "d", "up", "right"}),
    pointer=(0.8, 0.2),
    buttons=frozenset({"mouse1"}),
)


@pytest.mark.parametrize("name", NAMES)
def test_human_input_reaches_the_effort(name: str) -> None:
    spec = SPECS[name]
    config = spec.default_config()
    idle, played = spec.make_model(config), spec.make_model(config)
    idle.reset(seed=3)
    played.reset(seed=3)
    for _ in range(spec.control_hz // 4):  # held inputs may ramp the effort up
        e_idle = np.asarray(idle.human_effort(NO_INPUT, None), dtype=float)
        e_played = np.asarray(played.human_effort(PLAY_INPUT, None), dtype=float)
    assert np.isfinite(e_played).all() and np.isfinite(e_idle).all()
    assert not np.array_equal(e_idle, e_played), "sticks, keys and pointer change nothing"


def _invalid_sample(n: int, t: float) -> Sample:
    nan = [math.nan] * n
    return Sample.make(t, nan, nan, nan)


@pytest.mark.parametrize("name", NAMES)
def test_draws_off_screen(name: str, pygame_display) -> None:
    pygame = pygame_display
    spec = SPECS[name]
    surface = pygame.Surface((1280, 720))
    session = build_session(_options(name, None, seconds=0.5))
    view = spec.make_view(session.config)
    view.draw(surface, session.snapshot(), 0.0)
    summary = run_session(session, render=True)
    assert summary["frame_ms"]["frames"] == round(0.5 * 60)
    assert summary["frame_ms"]["p99"] >= summary["frame_ms"]["median"] >= 0.0
    for alpha in (0.0, 0.5, 1.0):
        surface.fill((0, 0, 0))
        view.draw(surface, session.snapshot(), alpha)
    colours = pygame.surfarray.array3d(surface).reshape(-1, 3)
    assert len(np.unique(colours, axis=0)) > 1, "the view drew nothing"


@pytest.mark.parametrize("name", NAMES)
def test_record_and_replay_deterministic(name: str, tmp_path: Path) -> None:
    db = tmp_path / "sessions.db"
    a = run_session(build_session(_options(name, db)))
    b = run_session(build_session(_options(name, db)))
    assert a["samples"] > 0 and a["samples"] == b["samples"]
    assert a["duration_s"] == pytest.approx(SECONDS)
    store = SessionStore(db)
    try:
        assert store.first_difference(a["session_id"], b["session_id"]) is None
        assert store.session_digest(a["session_id"]) == store.session_digest(b["session_id"])
        samples = store.read_samples(a["session_id"])
        assert len(samples) == a["samples"]
        assert all(s.valid for s in samples)
    finally:
        store.close()


@pytest.mark.parametrize("name", NAMES)
def test_replay_device_reproduces_outputs(name: str, tmp_path: Path) -> None:
    db = tmp_path / "sessions.db"
    recorded = run_session(build_session(_options(name, db)))
    replayed = run_session(
        build_session(
            _options(
                name,
                db,
                player=None,
                device="replay",
                device_options={"session": str(recorded["session_id"]), "db": str(db)},
            )
        )
    )
    store = SessionStore(db)
    try:
        ra = store.read_records(recorded["session_id"])
        rb = store.read_records(replayed["session_id"])
    finally:
        store.close()
    assert len(rb) == len(ra) > 0
    for x, y in zip(ra, rb, strict=True):
        assert x.sample is not None and y.sample is not None and x.sample.equals(y.sample)
        assert x.adapt == y.adapt, f"t={x.t}: adaptation differs on replay"
        assert np.array_equal(np.array(x.error), np.array(y.error), equal_nan=True)
        assert x.outputs.keys() == y.outputs.keys()
        for key in x.outputs:
            assert np.array_equal(x.outputs[key], y.outputs[key], equal_nan=True), key
    assert replayed["score"] == recorded["score"]


@pytest.mark.parametrize("name", NAMES)
def test_pinned_extremes_step_cleanly_and_are_recorded(name: str, tmp_path: Path) -> None:
    db = tmp_path / "sessions.db"
    session = build_session(_options(name, db, seconds=1.5))
    specs = session.engine.specs
    used = [
        c for c in ("difficulty", "transparency", "assistance", "damping") if specs.get(c).labels
    ]
    session.run(0.25)
    for bound in ("lower", "upper"):
        for channel in used:
            session.pin(channel, getattr(specs.get(channel), bound))
        for _ in range(spec_ticks(session, 0.5)):
            result = session.tick()
            if result is not None:
                assert all(math.isfinite(float(v)) for v in result.outputs.values())
    summary = run_session(session)
    assert summary["status"] == "complete"
    store = SessionStore(db)
    try:
        pinned = {c.name for c in store.read_param_changes(summary["session_id"])}
        pinned_sources = {c.source for c in store.read_param_changes(summary["session_id"])}
    finally:
        store.close()
    assert "therapist" in pinned_sources
    assert pinned & set(used)


def spec_ticks(session, seconds: float) -> int:
    return round(seconds * session.control_hz)


@pytest.mark.parametrize("name", NAMES)
def test_live_parameters_are_accepted_while_running(name: str) -> None:
    """Every parameter the table marks ``live`` can be changed by the therapist mid-session."""
    spec = SPECS[name]
    live = [row for row in spec.parameters().values() if row.live]
    session = build_session(_options(name, None, seconds=1.0))
    session.run(0.25)
    refused = []
    for row in live:
        try:
            session.set_parameter(row.name, row.default)
        except Exception as exc:  # noqa: BLE001 - collect every refusal for one message
            refused.append(f"{row.name}: {exc}")
    session.run(0.25)
    session.finish()
    assert not refused, "live parameters refused by the level: " + "; ".join(refused)


def test_models_never_import_pygame() -> None:
    """Every real game's model, device, player and laws run a session without pygame loaded.

    A fresh interpreter (this one has pygame loaded by other tests) imports
    every game package and ticks a short headless session of each.
    """
    import subprocess
    import sys

    root = Path(levels_base.__file__).resolve().parents[1]
    code = "\n".join(
        [
            "import importlib, pathlib, sys",
            "from levels import base",
            "for init in sorted(pathlib.Path(base.__file__).parent.glob('*/__init__.py')):",
            "    importlib.import_module(f'levels.{init.parent.name}')",
            "from game.runtime.build import build_session",
            "from game.runtime.options import SessionOptions",
            "for name, spec in sorted(base.registered().items()):",
            "    player = 'virtual' if spec.make_player else None",
            "    s = build_session(SessionOptions(game=name, seed=1, seconds=0.2, record=False,",
            "                                     player=player))",
            "    s.run(0.2)",
            "    s.finish()",
            "    print(name, s.ticks)",
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('pygame', 'pygame_gui')))",
        ]
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    ran = {line.split()[0] for line in lines[:-1]}
    assert ran == set(levels_base.registered()) and ran, lines
    assert lines[-1] == "[]", f"pygame loaded without a view: {lines[-1]}"
