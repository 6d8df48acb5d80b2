"""Level contract, the level registry and the virtual-player contract.

A level is a model (rules, physics hooks, score; never pygame) plus a view
(pygame drawing only) plus an optional virtual player and a simulated
device. Levels register a :class:`LevelSpec`; the app, the CLI and the
conformance tests only ever go through the registry.
"""

from __future__ import annotations

import abc
import inspect
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeAlias  # Any: level configs, JSON-like data, surfaces

import numpy as np

from adaptation.engine import Law, Performance
from adaptation.params import Parameter, table
from adaptation.persistence import LawContext, SubjectStateStore
from adaptation.state import AdaptState, ChannelSpecs
from devices.base import Command, Sample, SampleBatch, SimulatedDevice
from devices.input import NO_INPUT, InputState  # noqa: F401 (re-exported for the levels)

#: A level's config: an instance of its frozen dataclass :attr:`LevelSpec.config_cls`.
#: Its type is each game's own, so the code that serves every game (the session,
#: the menus, the store) holds it as ``Any`` and reads its fields by name.
LevelConfig: TypeAlias = Any

#: A stored session as the store lists it (``game.store.StoreTables.get_session``):
#: plain JSON-like values by column name, ``metrics`` a dict.
StoredSession: TypeAlias = Mapping[str, Any]


class SubjectStore(SubjectStateStore, Protocol):
    """What :attr:`LevelSpec.subject_config` may read and write of a subject
    (implemented by ``game.store.SessionStore``)."""

    def get_subject_state(self, subject_id: str, key: str, default: Any = None) -> Any: ...

    def set_subject_state(self, subject_id: str, key: str, value: Any) -> None: ...


@dataclass(frozen=True)
class Event:
    """Something that happened in a level: ``kind`` plus plain JSON-able data.

    Standard kinds: trial_start, trial_end, run_start, run_end, coin,
    collision, lap, pause, resume, device_stale, device_ok, protocol_end.
    """

    kind: str
    data: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, init=False)
class StepResult:
    """What one fixed step of a level produced.

    Attributes:
        perf: performance for the adaptation engine.
        events: events that happened during this step.
        outputs: named scalar outputs recorded with the sample (SI units).
        done: True once the protocol has finished (the session ends).
    """

    perf: Performance
    events: tuple[Event, ...] = ()
    outputs: Mapping[str, float] = field(default_factory=dict)
    done: bool = False

    def __init__(
        self,
        perf: Performance,
        events: tuple[Event, ...] = (),
        outputs: Mapping[str, float] | None = None,
        done: bool = False,
    ) -> None:
        # made every tick: the fields go straight into the instance dict (a third of
        # the frozen dataclass's own __init__); still frozen afterwards
        d = self.__dict__
        d["perf"] = perf
        d["events"] = events
        d["outputs"] = {} if outputs is None else outputs
        d["done"] = done


class Level(abc.ABC):
    """Model of one game. Deterministic given ``reset(seed)`` and the inputs."""

    #: registry name, e.g. "tunnels"
    name: str = ""
    #: True: the session calls :meth:`step_batch` with every sample since the last
    #: tick (e.g. EMG at 2 kHz under a 240 Hz game), each one through the safety gate
    wants_batches: bool = False

    @abc.abstractmethod
    def reset(self, seed: int | None = None) -> None:
        """Start a new session. All randomness comes from ``np.random.default_rng(seed)``."""

    @abc.abstractmethod
    def step(
        self, sample: Sample | None, inputs: InputState, adapt: AdaptState, dt: float
    ) -> StepResult:
        """Advance the rules by ``dt`` s. ``sample`` is None or invalid when data is missing."""

    def step_batch(
        self, batch: SampleBatch, inputs: InputState, adapt: AdaptState, dt: float
    ) -> StepResult:
        """Advance by ``dt`` s given every sample since the last tick, oldest first.

        The session calls this instead of :meth:`step` when :attr:`wants_batches`
        is True. The default steps on the newest sample (None for an empty
        batch); a signal game overrides it to use every sample.
        """
        return self.step(batch.latest, inputs, adapt, dt)

    @abc.abstractmethod
    def device_command(self) -> Command:
        """The command for the device after the last step (before safety limits)."""

    @abc.abstractmethod
    def human_effort(self, inputs: InputState, player: np.ndarray | None) -> np.ndarray:
        """Human effort per DOF of the simulated device, N or N·m.

        ``player`` is the virtual player's effort (NaN entries: that DOF is
        not played by it); the level maps ``inputs`` onto the other DOFs.
        """

    @abc.abstractmethod
    def observation(self) -> Mapping[str, Any]:
        """What a virtual player may see this tick (cheap, small)."""

    @abc.abstractmethod
    def snapshot(self) -> dict[str, Any]:
        """Plain data for the view and the recorder (no numpy scalars needed)."""

    @abc.abstractmethod
    def metrics(self) -> dict[str, Any]:
        """Session metrics for the results screen and the ``--json`` summary."""

    @property
    @abc.abstractmethod
    def score(self) -> float: ...

    def set_live_parameter(self, name: str, value: Any) -> None:
        """Apply a validated ``live`` parameter while the session runs.

        Levels override this for their live parameters (e.g. the healthy
        side's damping); the default refuses.
        """
        raise KeyError(f"{self.name}: parameter {name!r} cannot be changed live")

    def set_view_layout(
        self, rect: tuple[float, float, float, float], window: tuple[float, float]
    ) -> None:
        """Where the level's view is drawn: ``rect`` (x, y, w, h) inside a ``window``
        of (w, h), both in pixels.

        :attr:`InputState.pointer` is normalised to the whole window; a level
        that maps the pointer onto what its view draws (mirror-square's mouse
        spring) overrides this. The play scene calls it whenever the view's
        rectangle changes; headless runs never do (a level then assumes its
        view fills a 1280x720 window). The default ignores it.
        """
        return  # noqa: B027 - an optional hook: most levels map no pointer

    def close(self) -> None:
        """Free what the level holds beyond plain Python objects (ring-wire: its
        pybullet world). The session calls it once, when it finishes, after
        reading the metrics; :meth:`snapshot`, :meth:`metrics` and :attr:`score`
        still answer afterwards, and a later :meth:`reset` starts afresh. The
        default does nothing."""
        return  # noqa: B027 - an optional hook: most levels hold nothing to free

    @property
    def best_score(self) -> float:
        return self.score


class LevelView(Protocol):
    """Draws a level snapshot. The only place a level touches pygame."""

    def draw(self, surface: Any, snapshot: Mapping[str, Any], alpha: float) -> None: ...


class Player(Protocol):
    """A virtual player: sees ``observation()``, returns effort per DOF.

    NaN entries mean "this DOF is not mine"; the level maps input devices
    onto those.
    """

    def reset(self, rng: np.random.Generator) -> None: ...

    def act(self, observation: Mapping[str, Any], dt: float) -> np.ndarray: ...


@dataclass(frozen=True)
class Metric:
    """One session metric as every screen, report, export note and ``--json`` doc names it.

    Attributes:
        name: its key in :meth:`Level.metrics` (``"score"``: the session's score).
        label: the words for it, without the unit (``"Position error"``).
        unit: its unit (``"mm"``, ``"s"``, ``"N·s/mm"``); ``""`` for a count or a pure number.
        description: one sentence: what it measures (docs, CSV notes, ``--json`` docs).
        elements: labels of a dict or list metric's elements by key
            (``{"mcp": "knuckle (MCP)"}``); a list's elements are numbered from 1.
        digits: significant digits a screen shows.
        lower, upper: the values it can take (None: unbounded); chart axes stay inside.
        per: a total over the session that charts across sessions divide by
            ``"minute"`` (of session time) or by a count metric (``"laps"``), so that
            sessions of different lengths compare.
        needs: a count metric that must be above 0 for this one to mean anything (a mean
            over repetitions needs ``"repetitions"``); otherwise the value is missing.
        live: worth a live trend on the therapist console (False for a number that does
            not change during a session, such as the session's index).
    """

    name: str
    label: str
    unit: str = ""
    description: str = ""
    elements: Mapping[str, str] = field(default_factory=dict)
    digits: int = 3
    lower: float | None = None
    upper: float | None = None
    per: str | None = None
    needs: str | None = None
    live: bool = True

    def __hash__(self) -> int:  # ``elements`` is a dict: hash by name
        return hash(self.name)

    @property
    def title(self) -> str:
        """The label with its unit: ``Position error (mm)``."""
        return f"{self.label} ({self.unit})" if self.unit else self.label


@dataclass(frozen=True)
class LevelSpec:
    """Registry entry of one game.

    All factories take the level's config instance. ``make_view`` imports its
    pygame module lazily so that models stay importable without pygame.

    Attributes:
        name: CLI name, e.g. "mirror-square".
        title: menu title.
        config_cls: frozen dataclass of the level's parameters (see levels.params).
        make_model: (config, protocol) -> Level; ``protocol`` defaults to "training".
        make_view: config -> LevelView.
        make_device: config -> SimulatedDevice, the level's simulated device.
        make_player: (config, options) -> Player; ``options`` are the
            ``--player virtual:key=value`` pairs, already strings.
        channel_specs: config -> ChannelSpecs of the adaptation channels.
        make_laws: (config, protocol, rng) -> {channel: Law}. A difficulty
            channel left without a law gets the generic challenge-point law.
            A factory that also takes a ``context`` keyword gets a
            :class:`~adaptation.persistence.LawContext` (game, subject, the
            subject's stored state). Laws with ``persistent_state`` /
            ``restore_state`` need no context: the session restores them.
        subject_config: optional (config, store, subject_id) -> (config, notice):
            per-subject settings such as a learned model; ``notice`` (or None)
            is shown to the user and recorded.
        compare_sessions: optional (sessions oldest first, as store dicts with
            ``metrics``) -> table rows ``[(label, [cell...]), ...]`` whose first
            row is the header; the results screen shows it when it is not empty
            (mirror-square: the conditions side by side).
        control_hz: fixed-step rate of the model and physics, Hz.
        protocols: protocol names this level supports.
        input_help: one line per input mapping, for docs and the menu.
        key_metrics: the metric names the results screen, the progress charts
            and the report show, in this order; a dict metric shows one row per
            element (``rms_error`` -> ``rms_error mcp``, ``rms_error pip``).
        score_label: what the session's score is, in the results' words
            (tunnels: the best run's score, not the current run's).
        session_condition: optional stored session dict -> condition name; the
            progress charts draw one series per condition (default: the protocol).
        is_calibration: optional stored session dict -> True for a calibration
            run (mirror-square's pre-train sweep), which trends leave out.
        metrics: the game's table of :class:`Metric` (label, unit, description, range)
            for the score and every metric it reports; the results screen, the console,
            the report, the CSV notes and the ``--json`` docs name them from here.
    """

    name: str
    title: str
    config_cls: type
    make_model: Callable[..., Level]
    make_view: Callable[[LevelConfig], LevelView]
    make_device: Callable[[LevelConfig], SimulatedDevice]
    channel_specs: Callable[[LevelConfig], ChannelSpecs]
    make_laws: Callable[[LevelConfig, str, np.random.Generator], dict[str, Law]]
    make_player: Callable[[LevelConfig, Mapping[str, str]], Player] | None = None
    subject_config: (
        Callable[[LevelConfig, SubjectStore, str], tuple[LevelConfig, str | None]] | None
    ) = None
    compare_sessions: Callable[[Sequence[StoredSession]], list[tuple[str, list[str]]]] | None = None
    control_hz: int = 240
    protocols: tuple[str, ...] = ("training", "evaluation")
    input_help: tuple[str, ...] = ()
    test_only: bool = False
    key_metrics: tuple[str, ...] = ()
    score_label: str = "Score"
    session_condition: Callable[[StoredSession], str] | None = None
    is_calibration: Callable[[StoredSession], bool] | None = None
    metrics: tuple[Metric, ...] = ()

    def metric(self, name: str) -> Metric | None:
        """The table entry of metric ``name`` (``"score"`` included), or None."""
        for m in self.metrics:
            if m.name == name:
                return m
        return None

    def parameters(self) -> dict[str, Parameter]:
        return table(self.config_cls)

    def build_laws(
        self,
        config: LevelConfig,
        protocol: str,
        rng: np.random.Generator,
        context: LawContext | None = None,
    ) -> dict[str, Law]:
        """``make_laws``, passing ``context`` to a factory that takes one."""
        if _takes_context(self.make_laws):
            factory: Callable[..., dict[str, Law]] = self.make_laws  # it takes ``context`` too
            return factory(config, protocol, rng, context=context or LawContext(self.name))
        return self.make_laws(config, protocol, rng)

    def default_config(self) -> LevelConfig:
        return self.config_cls()


def _takes_context(factory: Callable[..., Any]) -> bool:
    try:
        params = inspect.signature(factory).parameters
    except (TypeError, ValueError):  # a builtin or C callable: the three-argument form
        return False
    return "context" in params or any(p.kind is p.VAR_KEYWORD for p in params.values())


_REGISTRY: dict[str, LevelSpec] = {}


def register(spec: LevelSpec) -> LevelSpec:
    """Add a level to the registry (idempotent for the same spec)."""
    old = _REGISTRY.get(spec.name)
    if old is not None and old is not spec:
        raise ValueError(f"level {spec.name!r} is already registered")
    _REGISTRY[spec.name] = spec
    return spec


def unregister(name: str) -> None:
    _REGISTRY.pop(name, None)


def _load_builtin() -> None:
    import levels  # noqa: F401  (levels/__init__ imports every game package)


def registered(include_test_only: bool = False) -> dict[str, LevelSpec]:
    """All registered levels by name, real games only unless asked."""
    _load_builtin()
    return {n: s for n, s in _REGISTRY.items() if include_test_only or not s.test_only}


def find(name: object) -> LevelSpec | None:
    """The spec named ``name`` (test-only levels too), or None for a game no longer installed
    (a stored session of a removed game still lists and exports)."""
    return registered(include_test_only=True).get(str(name))


def get(name: str) -> LevelSpec:
    """The spec named ``name``; the error lists the valid names."""
    levels = registered(include_test_only=True)
    if name not in levels:
        valid = ", ".join(sorted(registered())) or "(none yet)"
        raise KeyError(f"unknown game {name!r}; valid games: {valid}")
    return levels[name]
