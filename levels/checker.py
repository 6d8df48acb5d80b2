"""Level checker: does a :class:`~levels.base.LevelSpec` honour the level contract?

In the spirit of Gymnasium's ``check_env``: :func:`check_level` runs a spec
through short headless runs and returns one :class:`Problem` per broken
promise (an empty list when the level is clean). ``python main.py check
GAME`` prints them, one per line. The checks (``Problem.check`` names):

- ``spec``: the config, model, simulated device, channel specs and player
  can be built at all (every other check needs them), every protocol builds
  its model and laws, the control rate is a multiple of the 60 Hz frame rate,
  and the input mapping is documented;
- ``pygame``: in a fresh interpreter, importing the level and running its
  model, device and player never loads pygame (only ``view.py`` draws);
- ``determinism``: ``reset(seed)`` and the same inputs give identical
  observations, efforts, outputs, events, commands, snapshots, metrics and
  score, also on a model that had been run before and was reset again;
- ``json``: snapshots, metrics and event data are plain JSON data (numpy
  numbers and NaN are fine: the session converts those);
- ``parameters``: every row of the config table round-trips
  (value -> text -> value), honours its min/max/choices, refuses bad text
  with a one-line :class:`~levels.params.ParameterError`, and the level
  accepts its ``live`` parameters;
- ``missing-data``: missing (None) and invalid samples (NaN, flagged) never
  raise, and the command stays finite with one value per DOF;
- ``view``: the view draws snapshots on off-screen 640x360 and 1280x720
  surfaces with SDL's dummy video driver, and draws something;
- ``player``: the virtual player refuses unknown options, takes ``reset(rng)``,
  ``act`` returns a finite array with one value per DOF (NaN only for DOFs it
  never plays), deterministic under the rng seed;
- ``replay``: a short recorded headless session replayed through the replay
  device reproduces every recorded sample (and sample batch), output, error
  and adaptation state. This needs the session runner, which lives in ``game/``; the
  caller injects it (``runner=``), and without it the check is reported as
  skipped.

The checker steps a level with its own small harness (:func:`_tick`), in the
session's order (docs/ARCHITECTURE.md, "One tick"; ``game.runtime.session.Session.tick``)
but without adaptation laws, script, pauses or recorder: constant initial
adaptation channels. Like the session it drives the device only when the
innermost device is :class:`~devices.base.Drivable`, and a level with
``wants_batches`` gets ``step_batch`` with the safety gate's ``read_batch()``
instead of ``step`` with ``read()``. It is the only place here that knows
that order.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
import tempfile
import traceback
from collections.abc import Callable, Collection, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from adaptation.state import CHANNELS
from devices.base import Command, Drivable, Reseedable, Sample, SampleBatch, unwrap
from levels.base import NO_INPUT, InputState, Level, LevelSpec, StepResult
from levels.params import Parameter, ParameterError, apply_overrides

#: check names, in the order they run
CHECKS: tuple[str, ...] = (
    "spec",
    "pygame",
    "determinism",
    "json",
    "parameters",
    "missing-data",
    "view",
    "player",
    "replay",
)

SEED = 7
RUN_S = 2.0  # session time of the harness runs, s: past a start countdown, still fast
FRAME_HZ = 60  # snapshots are taken once per frame, as the session draws them
REPLAY_S = 1.0  # session time of the recorded session the replay check replays, s
VIEW_SIZES: tuple[tuple[int, int], ...] = ((640, 360), (1280, 720))
SUBPROCESS_TIMEOUT_S = 120.0

#: a held-input pattern: every input a level may map (keys, sticks, triggers, pointer)
PLAY_INPUT = InputState(
    axes={"lx": 0.6, "ly": -0.4, "rx": -0.5, "ry": 0.7, "lt": 0.3, "rt": 0.8},
    keys=frozenset({"w", "d", "up", "right", "space"}),
    pointer=(0.7, 0.3),
    buttons=frozenset({"mouse1", "a"}),
)
OTHER_INPUT = InputState(
    axes={"lx": -0.8, "ly": 0.5, "ry": -0.6},
    keys=frozenset({"s", "a", "down", "left"}),
    pointer=(0.2, 0.8),
)


@dataclass(frozen=True)
class Problem:
    """One broken promise of a level (or a check that could not run: ``skipped``).

    Attributes:
        check: the check's name (see :data:`CHECKS`).
        message: one line saying what is wrong and where.
        skipped: True when the check did not run (e.g. no session runner given).
    """

    check: str
    message: str
    skipped: bool = False

    def __str__(self) -> str:
        return f"{self.check}: {'skipped: ' if self.skipped else ''}{self.message}"


class RecordedTick(Protocol):
    """What the replay check compares per recorded tick (``game.store.Record`` has it,
    read only)."""

    @property
    def t(self) -> float: ...
    @property
    def sample(self) -> Sample | None: ...
    @property
    def adapt(self) -> Any: ...
    @property
    def error(self) -> tuple[float, ...]: ...
    @property
    def trial_outcome(self) -> float | None: ...
    @property
    def signals(self) -> Mapping[str, float]: ...
    @property
    def outputs(self) -> Mapping[str, float]: ...
    @property
    def batch(self) -> Sequence[Sample] | None:
        """Every sample of the tick's batch (a level with ``wants_batches``), else None."""
        ...


class SessionRunner(Protocol):
    """Runs real headless sessions for the replay check (``game.runtime.checking`` has one)."""

    def record_and_replay(
        self, spec: LevelSpec, *, seed: int, seconds: float, directory: Path
    ) -> tuple[Sequence[RecordedTick], Sequence[RecordedTick]]:
        """Record ``seconds`` s of ``spec`` (virtual player if any) into a store under
        ``directory``, replay that session through the replay device, and return the
        recorded ticks of both sessions, oldest first."""
        ...


class _Stop(Exception):
    """A check found its problem (or cannot go on); carries it out of a helper."""

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


def check_level(
    spec: LevelSpec,
    runner: SessionRunner | None = None,
    *,
    checks: Collection[str] | None = None,
) -> list[Problem]:
    """The problems of ``spec`` in :data:`CHECKS` order; empty when the level is clean.

    Never raises for a broken level: an exception inside a check becomes that
    check's problem (with the file and line it came from). Most checks report
    their first finding only; ``parameters`` reports every bad row.

    Args:
        spec: the level to check (registered or not).
        runner: runs real sessions for the ``replay`` check; without it that
            check is reported as skipped (``Problem.skipped``).
        checks: run only these checks (names from :data:`CHECKS`); ``spec``
            always runs, since every other check needs its parts.
    """
    wanted = set(CHECKS if checks is None else checks)
    unknown = wanted - set(CHECKS)
    if unknown:
        raise ValueError(
            f"unknown check(s) {', '.join(sorted(unknown))}; checks: {', '.join(CHECKS)}"
        )
    try:
        parts = _Parts.build(spec)
    except Exception as exc:  # noqa: BLE001 - any failure to build is the problem
        return [Problem("spec", _raised("building the level", exc))]
    problems = _guarded("spec", lambda: _check_spec(parts))
    for check in CHECKS[1:]:
        if check not in wanted:
            continue
        if check == "replay":
            if runner is None:
                problems.append(
                    Problem("replay", "no session runner given (main.py check passes one)", True)
                )
            else:
                problems.extend(_guarded(check, lambda: _check_replay(parts, runner)))
            continue
        run = _CHECK_FUNCTIONS[check]

        def checked(run: Callable[[_Parts], list[Problem] | None] = run) -> list[Problem] | None:
            return run(parts)

        problems.extend(_guarded(check, checked))
    return problems


def _guarded(check: str, run: Callable[[], list[Problem] | None]) -> list[Problem]:
    try:
        return list(run() or ())
    except _Stop as stop:
        return [Problem(check, stop.message)]
    except Exception as exc:  # noqa: BLE001 - a level's exception is the finding
        return [Problem(check, _raised("running the check", exc))]


def _raised(during: str, exc: BaseException) -> str:
    """``"ValueError: bad (levels/x/model.py:12)"``: one line, with where it came from."""
    text = " ".join(str(exc).split()) or "(no message)"
    where = ""
    frames = traceback.extract_tb(exc.__traceback__)
    if frames:
        last = frames[-1]
        where = f" ({_short_path(last.filename)}:{last.lineno})"
    return f"{during} raised {type(exc).__name__}: {text}{where}"


def _short_path(filename: str) -> str:
    parts = Path(filename).parts
    for anchor in ("levels", "devices", "adaptation", "tests", "game"):
        if anchor in parts:
            i = len(parts) - 1 - parts[::-1].index(anchor)
            return "/".join(parts[i:])
    return Path(filename).name


# ---------------------------------------------------------------- the harness
@dataclass
class _Parts:
    """What the checks build from a spec (default config, one DOF count, one dt)."""

    spec: LevelSpec
    config: Any
    n_dof: int
    dt: float
    adapt: Any

    @classmethod
    def build(cls, spec: LevelSpec) -> _Parts:
        config = spec.default_config()
        if not spec.control_hz > 0:
            raise ValueError(f"control_hz must be > 0, got {spec.control_hz!r}")
        adapt = spec.channel_specs(config).initial_state()
        device = spec.make_device(config)
        n_dof = int(device.profile.n_dof)
        level = spec.make_model(config, "training")
        if not isinstance(level, Level):
            raise TypeError(f"make_model returned {type(level).__name__}, not a levels.base.Level")
        if spec.make_player is not None:
            spec.make_player(config, {})
        return cls(spec, config, n_dof, 1.0 / spec.control_hz, adapt)

    @property
    def ticks(self) -> int:
        return max(1, round(RUN_S * self.spec.control_hz))

    def frame_due(self, tick: int) -> bool:
        """True on the ticks (1-based) after which the session would draw a frame."""
        return tick % max(1, self.spec.control_hz // FRAME_HZ) == 0 or tick == self.ticks

    def model(self, seed: int = SEED) -> Level:
        level = self.spec.make_model(self.config, "training")
        level.reset(seed=seed)
        return level

    def player(self, seed: int = SEED) -> Any | None:
        if self.spec.make_player is None:
            return None
        player = self.spec.make_player(self.config, {})
        player.reset(np.random.default_rng([seed, 1]))
        return player

    def device(self, seed: int = SEED) -> Any:
        """The simulated device behind the safety gate, opened, on session time."""
        from devices.safety import SafetyLimits

        sim = self.spec.make_device(self.config)
        if isinstance(sim, Reseedable):
            sim.reseed(np.random.default_rng([seed, 2]))
        clock = _TickClock()
        gate = SafetyLimits(sim, clock)
        gate.open()
        inner = unwrap(gate)  # as the session: the innermost device is driven, if it can be
        return _Rig(inner if isinstance(inner, Drivable) else None, gate, clock)


class _TickClock:
    """Session time for the safety gate's watchdog: advanced by the harness, s."""

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t


@dataclass
class _Rig:
    """The device of a harness run: ``sim`` is None when the device cannot be driven."""

    sim: Drivable | None
    gate: Any
    clock: _TickClock

    def close(self) -> None:
        self.gate.close()


@dataclass
class _Tick:
    """Everything one harness tick produced, for comparisons (plain data)."""

    observation: Any
    action: Any
    effort: Any
    result: StepResult
    command: Command
    sample: Sample | None
    #: what ``step_batch`` got (a level with ``wants_batches``), else None
    batch: SampleBatch | None = None


def _inputs_at(i: int, control_hz: int) -> InputState:
    """A fixed input schedule: idle, then held inputs, then other inputs, every 0.2 s."""
    phase = (i * 5 // max(control_hz, 1)) % 3
    return (NO_INPUT, PLAY_INPUT, OTHER_INPUT)[phase]


def _tick(
    parts: _Parts,
    level: Level,
    rig: _Rig,
    player: Any | None,
    inputs: InputState,
    sample_override: Callable[[Sample | None], Sample | None] | None = None,
) -> _Tick:
    """One fixed step in the session's order (docs/ARCHITECTURE.md, "One tick").

    ``sample_override`` replaces what the device delivered (missing-data
    check); for a level with ``wants_batches`` the batch becomes that one
    sample (an empty batch for None).
    """
    dt = parts.dt
    rig.clock.t += dt
    obs = level.observation()
    action = None
    if player is not None:
        action = np.array(player.act(obs, dt), dtype=float, copy=True)
    # the session asks for the effort only to drive a Drivable device; the checks compare it
    effort = np.asarray(level.human_effort(inputs, action), dtype=float)
    if rig.sim is not None:
        rig.sim.drive(effort)
        rig.sim.advance(dt)
    batch = None
    if level.wants_batches:
        batch = rig.gate.read_batch()
        if sample_override is not None:
            bad = sample_override(batch.latest)
            batch = SampleBatch(() if bad is None else (bad,))
        sample = batch.latest
    else:
        sample = rig.gate.read()
        if sample_override is not None:
            sample = sample_override(sample)
    rig.gate.drain_events()  # as the session does each tick (it records them)
    if batch is None:
        result = level.step(sample, inputs, parts.adapt, dt)
        what = "step()"
    else:
        result = level.step_batch(batch, inputs, parts.adapt, dt)
        what = "step_batch()"
    if not isinstance(result, StepResult):
        raise _Stop(f"{what} returned {type(result).__name__}, not a StepResult")
    command = level.device_command()
    rig.gate.command(command)
    return _Tick(obs, action, effort, result, command, sample, batch)


def _run(parts: _Parts, level: Level, rig: _Rig, player: Any | None, ticks: int) -> Iterator[_Tick]:
    for i in range(ticks):
        yield _tick(parts, level, rig, player, _inputs_at(i, parts.spec.control_hz))


# -------------------------------------------------------------- plain data
def _plain(value: Any) -> Any:
    """A comparable plain form: numpy -> lists, tuples -> lists, NaN -> "NaN"."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and math.isnan(value):
        return "NaN"
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, set | frozenset):
        return sorted(repr(v) for v in value)
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return f"<{type(value).__qualname__}>"  # an object (e.g. a callable): only its type compares


def _difference(a: Any, b: Any, path: str = "") -> str | None:
    """Where two plain values first differ, e.g. ``['x'][2]: 0.1 != 0.2``; None if equal."""
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            extra = sorted(set(a) ^ set(b))
            return f"{path or 'keys'}: keys differ ({', '.join(map(repr, extra[:4]))})"
        for k in a:
            why = _difference(a[k], b[k], f"{path}[{k!r}]")
            if why:
                return why
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{path}: length {len(a)} != {len(b)}"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            why = _difference(x, y, f"{path}[{i}]")
            if why:
                return why
        return None
    if type(a) is not type(b) or a != b:
        return f"{path}: {_short(a)} != {_short(b)}"
    return None


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _json_problem(value: Any, path: str) -> str | None:
    """Why ``value`` is not plain JSON data (numpy numbers and NaN allowed), or None."""
    if value is None or isinstance(value, bool | str):
        return None
    if isinstance(value, int | float | np.integer | np.floating | np.bool_):
        return None
    if isinstance(value, Mapping):
        for k, v in value.items():
            if not isinstance(k, str):
                return f"{path} has a key {_short(k)} that is not a string"
            why = _json_problem(v, f"{path}[{k!r}]")
            if why:
                return why
        return None
    if isinstance(value, list | tuple):
        for i, v in enumerate(value):
            why = _json_problem(v, f"{path}[{i}]")
            if why:
                return why
        return None
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "biuf":
            return None
        return f"{path} is an array of {value.dtype}, not of numbers"
    return f"{path} is an object of type {type(value).__name__}, not JSON data"


def _check_command(command: Any, n_dof: int, when: str) -> str | None:
    """Why a level's command is unsafe (not a Command, wrong length, NaN/inf), or None."""
    if not isinstance(command, Command):
        return f"device_command() {when} returned {type(command).__name__}, not a Command"
    for name in ("force", "position", "damping", "stiffness"):
        value = getattr(command, name)
        if value is None:
            continue
        arr = np.asarray(value, dtype=float)
        if arr.shape != (n_dof,):
            return (
                f"device_command() {when}: {name} has shape {arr.shape}, the device has {n_dof} DOF"
            )
        if not np.isfinite(arr).all():
            return f"device_command() {when}: {name} is not finite ({_short(arr.tolist())})"
    return None


def _check_outputs(result: StepResult, when: str) -> str | None:
    for key, value in result.outputs.items():
        if not isinstance(key, str):
            return f"step() {when}: output name {_short(key)} is not a string"
        try:
            float(value)
        except (TypeError, ValueError):
            return f"step() {when}: output {key!r} = {_short(value)} is not a number"
    return None


# ------------------------------------------------------------------ checks
def _check_spec(parts: _Parts) -> list[Problem]:
    """The registry entry itself: rates, protocols, documented inputs, every protocol builds."""
    spec = parts.spec
    problems: list[Problem] = []
    if spec.control_hz % FRAME_HZ:
        problems.append(
            Problem("spec", f"control_hz {spec.control_hz} is not a multiple of {FRAME_HZ} Hz")
        )
    if "training" not in spec.protocols:
        problems.append(Problem("spec", f"protocols {spec.protocols!r} lack 'training'"))
    if not spec.title or not spec.input_help:
        problems.append(Problem("spec", "title and input_help (the input mapping) must be set"))
    for protocol in spec.protocols:
        try:
            spec.make_model(parts.config, protocol)
            spec.make_laws(parts.config, protocol, np.random.default_rng(SEED))
        except Exception as exc:  # noqa: BLE001 - a protocol that cannot be built is the finding
            problems.append(Problem("spec", _raised(f"building protocol {protocol!r}", exc)))
    return problems


def _check_pygame(parts: _Parts) -> list[Problem]:
    """Import the level and run model, device and player in a fresh interpreter."""
    spec = parts.spec
    names: dict[str, tuple[str, str]] = {}
    for label, obj in (
        ("config_cls", spec.config_cls),
        ("make_model", spec.make_model),
        ("make_device", spec.make_device),
        ("channel_specs", spec.channel_specs),
        ("make_player", spec.make_player),
    ):
        if obj is None:
            continue
        module, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", "")
        if not module or module == "__main__" or "<" in qualname:
            return [
                Problem(
                    "pygame",
                    f"{label} ({qualname or obj!r}) cannot be imported by name in a fresh "
                    "interpreter",
                    True,
                )
            ]
        names[label] = (module, qualname)
    root = Path(__file__).resolve().parents[1]
    path = [os.path.abspath(p) for p in sys.path if p]  # the same modules, from any cwd
    payload = json.dumps({"names": names, "path": path, "ticks": 30})
    env = dict(os.environ)
    env.update(SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy", OPENBLAS_NUM_THREADS="1")
    env.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYGAME_HIDE_SUPPORT_PROMPT="1")
    code = (
        "import json, sys; a = json.loads(sys.argv[1]); sys.path[:0] = a['path']; "
        "from levels.checker import _isolated_run; _isolated_run(a)"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, payload],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=SUBPROCESS_TIMEOUT_S,
    )
    lines = proc.stdout.strip().splitlines()
    if proc.returncode != 0 or not lines:
        err = proc.stderr.strip().splitlines()
        return [Problem("pygame", "the fresh interpreter failed: " + (err[-1] if err else "?"))]
    report = json.loads(lines[-1])
    if report.get("error"):
        return [Problem("pygame", "in a fresh interpreter, " + report["error"])]
    if report.get("loaded"):
        packages = sorted({m.split(".")[0] for m in report["loaded"]})
        return [
            Problem(
                "pygame",
                f"{' and '.join(packages)} loaded while {report['stage']} "
                "(only view.py may import pygame, lazily)",
            )
        ]
    return []


def _isolated_run(args: Mapping[str, Any]) -> None:
    """The fresh interpreter's side of the pygame check; prints one JSON line."""
    import importlib

    def loaded() -> list[str]:
        return sorted(m for m in sys.modules if m.split(".")[0] in ("pygame", "pygame_gui"))

    report: dict[str, Any] = {"loaded": [], "stage": "", "error": None}
    stage = "importing the level"
    try:
        found: dict[str, Any] = {}
        for label, (module, qualname) in args["names"].items():
            obj: Any = importlib.import_module(module)
            for part in qualname.split("."):
                obj = getattr(obj, part)
            found[label] = obj
        report["loaded"] = loaded()
        if not report["loaded"]:
            stage = "running the model, device and player"
            spec = LevelSpec(
                name="isolated",
                title="isolated",
                config_cls=found["config_cls"],
                make_model=found["make_model"],
                make_view=lambda config: None,  # type: ignore[arg-type,return-value]  # never drawn
                make_device=found["make_device"],
                channel_specs=found["channel_specs"],
                make_laws=lambda config, protocol, rng: {},
                make_player=found.get("make_player"),
            )
            parts = _Parts.build(spec)
            level, rig, player = parts.model(), parts.device(), parts.player()
            for _ in _run(parts, level, rig, player, int(args["ticks"])):
                pass
            level.snapshot()
            level.metrics()
            rig.close()
            report["loaded"] = loaded()
        report["stage"] = stage
    except Exception as exc:  # noqa: BLE001 - reported to the parent
        report["error"] = _raised(stage, exc)
    print(json.dumps(report))


def _check_determinism(parts: _Parts) -> list[Problem]:
    """Fresh model vs. a model run (other seed, other inputs) and reset: same trace?"""
    fresh = parts.model()
    reused = parts.model(seed=SEED + 1)
    rig = parts.device(SEED + 1)
    for _ in _run(parts, reused, rig, parts.player(SEED + 1), parts.ticks // 2):
        pass
    rig.close()
    reused.reset(seed=SEED)
    why = _lockstep(parts, fresh, reused)
    if why is None:
        return []
    # tell a reset that forgets state apart from randomness outside the seed
    again = _lockstep(parts, parts.model(), parts.model())
    if again is None:
        return [
            Problem(
                "determinism",
                f"a model run before and reset(seed={SEED}) differs from a fresh one: {why} "
                "(reset must restore every state)",
            )
        ]
    return [
        Problem("determinism", f"two runs with seed {SEED} and the same inputs differ: {again}")
    ]


def _lockstep(parts: _Parts, a: Level, b: Level) -> str | None:
    """Step two models side by side with their own device and player; first difference."""
    why = _difference(_plain(a.snapshot()), _plain(b.snapshot()))
    if why:
        return f"after reset: snapshot{why}"
    rig_a, rig_b = parts.device(), parts.device()
    player_a, player_b = parts.player(), parts.player()
    try:
        for i in range(parts.ticks):
            inputs = _inputs_at(i, parts.spec.control_hz)
            ta = _tick(parts, a, rig_a, player_a, inputs)
            tb = _tick(parts, b, rig_b, player_b, inputs)
            at = f"tick {i + 1} (t={(i + 1) * parts.dt:.4f} s)"
            for what, x, y in (
                ("observation", ta.observation, tb.observation),
                ("player action", ta.action, tb.action),
                ("human_effort", ta.effort, tb.effort),
                ("sample", ta.sample, tb.sample),
                ("sample batch", ta.batch, tb.batch),
                ("outputs", ta.result.outputs, tb.result.outputs),
                ("perf", ta.result.perf, tb.result.perf),
                ("events", ta.result.events, tb.result.events),
                ("done", ta.result.done, tb.result.done),
                ("device_command", ta.command, tb.command),
            ):
                why = _difference(_plain(x), _plain(y))
                if why:
                    return f"{at}: {what}{why}"
            if parts.frame_due(i + 1) or ta.result.done:
                why = _difference(_plain(a.snapshot()), _plain(b.snapshot()))
                if why:
                    return f"{at}: snapshot{why}"
            if ta.result.done:
                break
        for what, x, y in (
            ("metrics", a.metrics(), b.metrics()),
            ("score", a.score, b.score),
        ):
            why = _difference(_plain(x), _plain(y))
            if why:
                return f"at the end: {what}{why}"
    finally:
        rig_a.close()
        rig_b.close()
    return None


def _check_json(parts: _Parts) -> list[Problem]:
    level = parts.model()
    why = _json_problem(level.snapshot(), "snapshot()") or _json_problem(
        level.metrics(), "metrics()"
    )
    if why:
        return [Problem("json", f"after reset: {why}")]
    rig = parts.device()
    try:
        for i, tick in enumerate(_run(parts, level, rig, parts.player(), parts.ticks)):
            at = f"tick {i + 1}"
            why = None
            if parts.frame_due(i + 1) or tick.result.done:
                why = _json_problem(level.snapshot(), "snapshot()")
            for ev in tick.result.events:
                why = why or _json_problem(dict(ev.data), f"event {ev.kind!r} data")
            if why:
                return [Problem("json", f"{at}: {why}")]
            if tick.result.done:
                break
    finally:
        rig.close()
    why = _json_problem(level.metrics(), "metrics()")
    score = level.score
    if why is None and not isinstance(score, int | float | np.integer | np.floating):
        why = f"score is a {type(score).__name__}, not a number"
    elif why is None and not math.isfinite(float(score)):
        why = f"score is {score!r}, not finite"
    return [Problem("json", f"at the end: {why}")] if why else []


def _as_text(row: Parameter, value: Any) -> str:
    """How a user would type ``value`` (CLI ``--set``, menus): exact for floats."""
    if row.type is bool:
        return "true" if value else "false"
    if row.type is float:
        return repr(float(value))
    return str(value)


def _bad_texts(row: Parameter) -> list[str]:
    """Text every row of this type must refuse, and text just outside its range."""
    if row.choices:
        return ["no-such-choice", ""]
    if row.type is str:
        return []  # free text (e.g. a file path): any text is a value
    if row.type is bool:
        return ["maybe", "2", ""]
    bad = ["abc", ""]
    if row.type is int:
        bad.append("1.5")
        if row.min is not None:
            bad.append(str(math.ceil(row.min) - 1))
        if row.max is not None:
            bad.append(str(math.floor(row.max) + 1))
    elif row.type is float:
        bad += ["nan", "inf", "-inf"]
        if row.min is not None and math.isfinite(row.min):
            bad.append(repr(math.nextafter(row.min, -math.inf)))
        if row.max is not None and math.isfinite(row.max):
            bad.append(repr(math.nextafter(row.max, math.inf)))
    return bad


def _good_values(row: Parameter) -> list[Any]:
    values = [row.default]
    if row.choices:
        values += list(row.choices)
    elif row.type is bool:
        values += [True, False]
    elif row.type in (int, float):
        for bound in (row.min, row.max):
            if bound is not None and math.isfinite(bound):
                values.append(row.type(math.ceil(bound) if row.type is int else bound))
    return values


def _check_parameters(parts: _Parts) -> list[Problem]:
    spec, config = parts.spec, parts.config
    rows = spec.parameters()
    problems: list[Problem] = []

    def add(message: str) -> None:
        problems.append(Problem("parameters", message))

    for name, row in rows.items():
        if not row.help:
            add(f"{name} has no help text")
        if row.min is not None and row.max is not None and row.min > row.max:
            add(f"{name}: min {row.min:g} > max {row.max:g}")
            continue
        try:
            row.check(row.default)
        except ParameterError as exc:
            add(f"{name}: the default is refused by its own row ({exc})")
            continue
        if getattr(config, name, None) != row.default:
            add(f"{name}: the config's default {getattr(config, name, None)!r} != {row.default!r}")
        for value in _good_values(row):
            text = _as_text(row, value)
            try:
                back = row.parse(text)
            except ParameterError as exc:
                add(f"{name}: {text!r} (within its range) is refused: {exc}")
                break
            if back != value or type(back) is not row.type:
                add(f"{name}: {value!r} -> {text!r} -> {back!r} does not round-trip")
                break
        for text in _bad_texts(row):
            try:
                accepted = row.parse(text)
            except ParameterError as exc:
                msg = str(exc)
                if "\n" in msg or name not in msg:
                    add(f"{name}: the refusal of {text!r} is not one line naming it: {msg!r}")
                    break
                continue
            except Exception as exc:  # noqa: BLE001 - only ParameterError is a refusal
                add(f"{name}: {text!r} raised {type(exc).__name__}, not ParameterError")
                break
            add(f"{name}: {text!r} is accepted (as {accepted!r}); expected {row.describe_range()}")
            break
    if problems:
        return problems  # a bad row: the whole-table checks below would only repeat it
    # the whole table through the config: the defaults as text give the default config
    try:
        texts = {name: _as_text(row, row.default) for name, row in rows.items()}
        rebuilt = apply_overrides(config, texts)
        if rebuilt != config:
            add("the defaults written as text do not rebuild the default config")
    except ParameterError as exc:
        add(f"the defaults written as text are refused: {exc}")
    try:
        apply_overrides(config, {"no_such_parameter_xyz": "1"})
        add("an unknown parameter name is accepted")
    except ParameterError:
        pass
    live = [row for row in rows.values() if row.live]
    if live:
        level = parts.model()
        for row in live:
            try:
                level.set_live_parameter(row.name, row.default)
            except Exception as exc:  # noqa: BLE001 - a refusal of a live parameter is the finding
                add(f"{row.name} is marked live but the level refuses it: {_raised('', exc)}")
    return problems


def _invalid_samples(template: Sample | None, n_dof: int, t: float) -> list[tuple[str, Any]]:
    nan = np.full(n_dof, math.nan)
    cases: list[tuple[str, Any]] = [
        ("no sample (None)", None),
        ("an all-NaN sample", Sample.make(t, nan, nan, nan)),
    ]
    if template is not None:
        cases += [
            ("a sample flagged invalid", dataclasses.replace(template, t=t, valid=False)),
            (
                "a sample with NaN position",
                dataclasses.replace(template, t=t, position=nan, valid=False),
            ),
            (
                "a sample with inf force",
                dataclasses.replace(template, t=t, force=np.full(n_dof, math.inf), valid=False),
            ),
        ]
        if template.emg is not None:
            emg = np.full(template.emg.shape, math.nan)
            cases.append(
                ("a sample with NaN EMG", dataclasses.replace(template, emg=emg, valid=False))
            )
        if template.extra:
            extra = {k: math.nan for k in template.extra}
            cases.append(
                (
                    "a sample with NaN extras",
                    dataclasses.replace(template, extra=extra, valid=False),
                )
            )
    return cases


def _check_missing_data(parts: _Parts) -> list[Problem]:
    """Mid-run, feed missing and invalid samples, then valid ones again."""
    level, rig, player = parts.model(), parts.device(), parts.player()
    n = parts.n_dof
    try:
        last: Sample | None = None
        warmup = parts.ticks  # the whole run: past a level's start phase (e.g. a countdown)
        for tick in _run(parts, level, rig, player, warmup):
            last = tick.sample or last
            if tick.result.done:
                return []  # the protocol ended in the warm-up: nothing left to step
        at = 0
        for label, bad in _invalid_samples(last, n, (warmup + 1) * parts.dt):
            for _ in range(3):  # a few ticks in a row: a level may only notice the second
                at += 1
                when = f"after {label}"

                def corrupt(_s: Any, b: Any = bad) -> Any:
                    return b

                try:
                    tick = _tick(parts, level, rig, player, PLAY_INPUT, corrupt)
                except _Stop as stop:
                    raise _Stop(f"{when}: {stop.message}") from None
                except Exception as exc:  # noqa: BLE001
                    raise _Stop(_raised(f"step() {when}", exc)) from None
                level.snapshot()  # must not raise (its JSON form is the json check's)
                why = _check_command(tick.command, n, when) or _check_outputs(tick.result, when)
                if why:
                    return [Problem("missing-data", why)]
        nan_action = np.full(n, math.nan)
        for inputs in (NO_INPUT, PLAY_INPUT):
            effort = np.asarray(level.human_effort(inputs, nan_action), dtype=float)
            if effort.shape != (n,) or not np.isfinite(effort).all():
                return [
                    Problem(
                        "missing-data",
                        f"human_effort() with an all-NaN player action ('not mine') gave "
                        f"{_short(effort.tolist())}, not {n} finite values",
                    )
                ]
        for i in range(parts.ticks // 4):  # and data is back
            try:
                tick = _tick(parts, level, rig, player, _inputs_at(i, parts.spec.control_hz))
            except Exception as exc:  # noqa: BLE001
                raise _Stop(_raised("step() once valid data was back", exc)) from None
            why = _check_command(tick.command, n, "once valid data was back")
            if why:
                return [Problem("missing-data", why)]
            if not np.isfinite(tick.effort).all():
                return [Problem("missing-data", "human_effort() is not finite once data was back")]
    finally:
        rig.close()
    return []


def _check_view(parts: _Parts) -> list[Problem]:
    """Draw snapshots headless (SDL dummy driver) at 640x360 and 1280x720."""
    if "pygame" not in sys.modules:
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError:
        return [Problem("view", "pygame is not installed", True)]
    pygame.display.init()
    pygame.font.init()
    level, rig, player = parts.model(), parts.device(), parts.player()
    snapshots: list[tuple[str, dict[str, Any]]] = [("after reset", level.snapshot())]
    ticks = 0
    try:
        for tick in _run(parts, level, rig, player, parts.ticks):
            ticks += 1
            if tick.result.done:
                break
    finally:
        rig.close()
    snapshots.append(("mid-run", level.snapshot()))
    framed = _session_framed(parts, level, "Paused", ticks * parts.dt)
    snapshots.append(("mid-run, as the session frames it", framed))
    for size in VIEW_SIZES:
        view = parts.spec.make_view(parts.config)
        surface = pygame.Surface(size)
        for label, snap in snapshots:
            for alpha in (0.0, 0.5, 1.0):
                surface.fill((0, 0, 0))
                try:
                    view.draw(surface, snap, alpha)
                except Exception as exc:  # noqa: BLE001
                    where = f"draw() at {size[0]}x{size[1]} {label}"
                    return [Problem("view", _raised(where, exc))]
            pixels = pygame.surfarray.array2d(surface)  # mapped colours, one int per pixel
            if not (pixels != pixels[0, 0]).any():
                return [Problem("view", f"draw() at {size[0]}x{size[1]} {label} drew nothing")]
    return []


def _session_framed(
    parts: _Parts, level: Level, paused: str | None, t: float, left_s: float = 1.0
) -> dict[str, Any]:
    """The level snapshot as ``game.runtime.session.Session.snapshot`` frames it for the view.

    The session adds ``adapt``, ``drivers``, ``t`` (session time, s),
    ``paused``, ``score``, ``assistance_scale`` and, for a session with an
    end (``--seconds``), ``session_left_s``, capping a training protocol's
    ``remaining_s`` at it; here the session ends ``left_s`` s from now. This
    is the one place the checker knows that list.
    """
    snap = dict(level.snapshot())
    snap["session_left_s"] = left_s
    remaining = snap.get("remaining_s")
    if snap.get("protocol", "training") == "training" and isinstance(remaining, int | float):
        snap["remaining_s"] = min(float(remaining), left_s)
    snap["adapt"] = parts.adapt.as_dict()
    snap["drivers"] = {c: "fixed" for c in CHANNELS}  # no laws in the harness
    snap["t"] = float(t)
    snap["paused"] = paused
    snap["score"] = float(level.score)
    snap["assistance_scale"] = 1.0
    return snap


def _check_player(parts: _Parts) -> list[Problem]:
    spec = parts.spec
    if spec.make_player is None:
        return []
    n = parts.n_dof
    try:
        spec.make_player(parts.config, {"no_such_option_xyz": "1"})
    except (TypeError, ValueError):
        pass
    else:
        return [Problem("player", "make_player accepts an unknown option (no_such_option_xyz)")]
    level, rig = parts.model(), parts.device()
    player_a, player_b = parts.player(), parts.player()
    assert player_a is not None and player_b is not None  # the game has make_player
    mask: np.ndarray | None = None
    try:
        for i in range(parts.ticks):
            obs = level.observation()
            if not isinstance(obs, Mapping):
                return [
                    Problem("player", f"observation() is a {type(obs).__name__}, not a Mapping")
                ]
            raw_a = player_a.act(obs, parts.dt)
            raw_b = player_b.act(obs, parts.dt)
            at = f"tick {i + 1}"
            try:
                a = np.array(raw_a, dtype=float, copy=True)
            except (TypeError, ValueError):
                return [Problem("player", f"act() at {at} returned {_short(raw_a)}, not numbers")]
            if a.shape != (n,):
                return [
                    Problem(
                        "player",
                        f"act() at {at} returned shape {a.shape}; the device has {n} DOF",
                    )
                ]
            if np.isinf(a).any():
                return [Problem("player", f"act() at {at} returned inf: {_short(a.tolist())}")]
            nan = np.isnan(a)
            if mask is None:
                mask = nan
            elif not np.array_equal(mask, nan):
                return [
                    Problem(
                        "player",
                        f"act() at {at}: NaN ('not mine') on DOFs {np.flatnonzero(nan).tolist()}"
                        f", at tick 1 on {np.flatnonzero(mask).tolist()}: a DOF is the player's "
                        "or not",
                    )
                ]
            b = np.asarray(raw_b, dtype=float)
            if not np.array_equal(a, b, equal_nan=True):
                return [
                    Problem(
                        "player",
                        f"two players reset with the same rng differ at {at}: "
                        f"{_short(a.tolist())} != {_short(b.tolist())}",
                    )
                ]
            # step the level with the action already taken (the player acts once per tick)
            _tick(parts, level, rig, _Fixed(a), _inputs_at(i, spec.control_hz))
    finally:
        rig.close()
    saver = getattr(player_a, "persistent_state", None)
    restore = getattr(player_a, "restore_state", None)
    if callable(saver):
        state = saver()
        why = _json_problem(state, "persistent_state()")
        if why is None and not isinstance(state, Mapping):
            why = f"persistent_state() is a {type(state).__name__}, not a dict"
        if why:
            return [Problem("player", why)]
        if callable(restore):
            # through JSON, as the store keeps it; derived entries may change once, then settle
            once = parts.player()
            assert once is not None  # the game has make_player
            once.restore_state(json.loads(json.dumps(_plain(state))))
            first = once.persistent_state()
            twice = parts.player()
            assert twice is not None
            twice.restore_state(json.loads(json.dumps(_plain(first))))
            why = _difference(_plain(twice.persistent_state()), _plain(first))
            if why:
                return [
                    Problem(
                        "player",
                        f"restore_state(persistent_state()) does not restore it: state{why}",
                    )
                ]
    return []


class _Fixed:
    """A player that returns an action decided beforehand (the player check's own)."""

    def __init__(self, action: np.ndarray) -> None:
        self.action = action

    def act(self, observation: Mapping[str, Any], dt: float) -> np.ndarray:
        return self.action


def _check_replay(parts: _Parts, runner: SessionRunner) -> list[Problem]:
    with tempfile.TemporaryDirectory(prefix="level-check-") as tmp:
        recorded, replayed = runner.record_and_replay(
            parts.spec, seed=SEED, seconds=REPLAY_S, directory=Path(tmp)
        )
    if not recorded:
        return [Problem("replay", "the recorded session has no samples")]
    if len(replayed) != len(recorded):
        return [
            Problem(
                "replay",
                f"the replay recorded {len(replayed)} ticks, the session {len(recorded)}",
            )
        ]
    for x, y in zip(recorded, replayed, strict=True):
        at = f"t={x.t:.4f} s"
        if (x.sample is None) != (y.sample is None) or (
            x.sample is not None and y.sample is not None and not x.sample.equals(y.sample)
        ):
            return [Problem("replay", f"{at}: the replayed sample differs from the recorded one")]
        xb, yb = x.batch, y.batch
        if (xb is None) != (yb is None) or (
            xb is not None
            and yb is not None
            and (len(xb) != len(yb) or not all(a.equals(b) for a, b in zip(xb, yb, strict=True)))
        ):
            return [
                Problem("replay", f"{at}: the replayed sample batch differs from the recorded one")
            ]
        for what, a, b in (
            ("outputs", x.outputs, y.outputs),
            ("error", x.error, y.error),
            ("trial outcome", x.trial_outcome, y.trial_outcome),
            ("signals", x.signals, y.signals),
            ("adaptation state", x.adapt, y.adapt),
        ):
            why = _difference(_plain(a), _plain(b))
            if why:
                return [Problem("replay", f"{at}: {what}{why} on replay")]
    return []


_CHECK_FUNCTIONS: dict[str, Callable[[_Parts], list[Problem]]] = {
    "pygame": _check_pygame,
    "determinism": _check_determinism,
    "json": _check_json,
    "parameters": _check_parameters,
    "missing-data": _check_missing_data,
    "view": _check_view,
    "player": _check_player,
}

__all__ = ["CHECKS", "Problem", "SessionRunner", "RecordedTick", "check_level"]
