"""Seams on the session side: state across sessions, batches, inputs, one build path."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from adaptation.aan import AssistanceAsNeeded, AssistanceAsNeededLaw
from adaptation.engine import AdaptationEngine, Performance
from adaptation.params import param
from adaptation.persistence import LawContext, law_state_key
from adaptation.state import AdaptState, ChannelSpec, ChannelSpecs
from devices.base import (
    Command,
    DeviceProfile,
    Drivable,
    HasCounters,
    Sample,
    SampleBatch,
    unwrap,
)
from devices.clock import ManualClock
from devices.safety import SafetyLimits
from game.runtime.build import build_session, headless_session, run_session
from game.runtime.options import SessionError, SessionOptions, parse_input
from game.runtime.session import Session
from game.store import SessionStore
from levels import base as levels_base
from levels.base import NO_INPUT, InputState, Level, LevelSpec, StepResult
from tests.support.stubs import StubDevice

# -- a test-only game: repetitions with given outcomes, assistance by AAN --------

AAN_PARAMS = {"n_reps": 4, "lam": 0.8, "m_full": 1, "s_max": 6.0, "s_min": 3.0}
PERFORMANCES = [
    [0.3, 0.5, 0.6, 0.7],
    [0.6, 0.7, 0.8, 0.8],
    [0.8, 0.9, 0.9, 1.0],
]
REP_TICKS = 6  # ticks per repetition (> 1: the level sees the α the law set for it)


@dataclass(frozen=True)
class RepsConfig:
    outcomes: str = param("0.5", help="comma-separated outcome of each repetition")


class RailDevice(StubDevice):
    """A 1-DOF simulated device: one fresh sample per ``advance``."""

    name = "rail"


class RepsLevel(Level):
    """Emits the configured outcomes, one per ``REP_TICKS`` ticks; notes the α it played under."""

    name = "seams-reps"

    def __init__(self, config: RepsConfig, protocol: str = "training") -> None:
        self.outcomes = [float(x) for x in config.outcomes.split(",")]

    def reset(self, seed: int | None = None) -> None:
        self.k = 0
        self.alphas: list[float] = []

    def step(self, sample, inputs: InputState, adapt: AdaptState, dt: float) -> StepResult:
        self.k += 1
        outcome = None
        if self.k % REP_TICKS == 0:
            self.alphas.append(adapt.assistance[0])
            outcome = self.outcomes[len(self.alphas) - 1]
        done = len(self.alphas) == len(self.outcomes)
        return StepResult(Performance(trial_outcome=outcome), done=done)

    def device_command(self) -> Command:
        return Command.safe()

    def human_effort(self, inputs: InputState, player: np.ndarray | None) -> np.ndarray:
        return np.zeros(1)

    def observation(self) -> Mapping[str, Any]:
        return {}

    def snapshot(self) -> dict[str, Any]:
        return {}

    def metrics(self) -> dict[str, Any]:
        return {"alphas": list(self.alphas)}

    @property
    def score(self) -> float:
        return 0.0


CONTEXTS: list[tuple[LawContext, dict | None]] = []


def reps_laws(config: RepsConfig, protocol: str, rng, context: LawContext) -> dict[str, Any]:
    CONTEXTS.append((context, context.load(law_state_key(("assistance",)))))
    return {"assistance": AssistanceAsNeededLaw(AssistanceAsNeeded(**AAN_PARAMS))}


def _spec(name: str, make_model=RepsLevel, make_laws=reps_laws) -> LevelSpec:
    return LevelSpec(
        name=name,
        title=name,
        config_cls=RepsConfig,
        make_model=make_model,
        make_view=lambda c: None,
        make_device=RailDevice,
        channel_specs=lambda c: ChannelSpecs(
            difficulty=ChannelSpec((), (), (), ()),
            assistance=ChannelSpec(("alpha",), (0.0,), (1.0,), (0.0,)),
        ),
        make_laws=make_laws,
        control_hz=60,
        test_only=True,
    )


REPS = _spec("seams-reps")


@pytest.fixture(autouse=True, scope="module")
def _registered():
    """In the registry only while these tests run (not a full game: the conformance
    suite, which collects every registered level, must not see it)."""
    levels_base.register(REPS)
    yield
    levels_base.unregister(REPS.name)


def reference_alphas(performances: list[list[float]], p0: float = 0.5) -> list[list[float]]:
    """eq. 3.1-3.4 written out again from docs/adaptation.md section 3 (not the library)."""
    n, lam, m = AAN_PARAMS["n_reps"], AAN_PARAMS["lam"], AAN_PARAMS["m_full"]
    s_max, s_min = AAN_PARAMS["s_max"], AAN_PARAMS["s_min"]
    means: list[float] = []  # p̄_1, p̄_2, ...

    def p_before(s: int) -> float:  # p̄_{s-1}
        return means[s - 2] if s >= 2 else p0

    def ffa(s: int) -> float:  # eq. 3.3
        if s <= m:
            return 1.0
        return 1.0 - (s - m) / (s_max - p_before(s) * (s_max - s_min) - m)

    out, latched = [], False
    for s, perfs in enumerate(performances, start=1):
        row: list[float] = []
        alpha_prev = ffa(s)
        for r in range(1, len(perfs) + 1):
            done = perfs[: r - 1]
            mean_now = sum(done) / len(done) if done else 0.0
            sigma = (n * p_before(s) + 2 * (r - 1) * mean_now) / (n + 2 * (r - 1))  # eq. 3.1
            ftd = 1.0 - lam * sigma - (1.0 - lam) * alpha_prev  # eq. 3.2
            if latched:
                alpha = 0.0
            elif s <= m:
                alpha = 1.0
            else:  # eq. 3.4
                alpha = min(max(ffa(s) - (ffa(s) - ffa(s - 1)) * (2.0 * ftd - 1.0), 0.0), 1.0)
            latched = latched or alpha == 0.0
            row.append(alpha)
            alpha_prev = alpha
        means.append(sum(perfs) / len(perfs))
        out.append(row)
    return out


def test_the_reference_schedule_is_not_trivial() -> None:
    ref = reference_alphas(PERFORMANCES)
    assert ref[0] == [1.0] * 4  # M = 1: full assistance in session 1
    assert all(0.0 < a < 1.0 for a in ref[1] + ref[2])
    assert len({round(a, 6) for a in ref[1] + ref[2]}) == 8  # it moves every repetition


@pytest.fixture
def db(tmp_path: Path) -> Path:
    path = tmp_path / "s.db"
    store = SessionStore(path)
    store.add_subject("S01")
    store.close()
    return path


def _play(db: Path, perfs: list[float], *, abort_after: int | None = None) -> dict[str, Any]:
    options = SessionOptions(
        game=REPS.name,
        subject="S01",
        db=db,
        seed=1,
        overrides={"outcomes": ",".join(f"{p:g}" for p in perfs)},
    )
    session = build_session(options)
    if abort_after is None:
        return run_session(session)
    while len(session.level.alphas) < abort_after:
        session.tick()
    return session.finish("aborted")


def _stored(db: Path) -> dict | None:
    store = SessionStore(db)
    try:
        return store.load_state("S01", REPS.name, law_state_key(("assistance",)))
    finally:
        store.close()


def test_three_stored_sessions_follow_the_reference_schedule(db: Path) -> None:
    ref = reference_alphas(PERFORMANCES)
    for s, perfs in enumerate(PERFORMANCES):
        summary = _play(db, perfs)
        assert summary["status"] == "complete"
        # the level played each repetition under the schedule's α
        assert summary["metrics"]["alphas"] == pytest.approx(ref[s], abs=1e-12)
        state = _stored(db)
        assert state is not None and state["in_session"] is False
        assert len(state["history"]) == s + 1
        for stored, expected in zip(state["history"], ref, strict=False):
            assert stored == pytest.approx(expected, abs=1e-12)
        assert state["session_means"] == pytest.approx(
            [sum(p) / len(p) for p in PERFORMANCES[: s + 1]]
        )
    # the store key is per subject and game (like the player's)
    store = SessionStore(db)
    try:
        assert f"law:assistance/{REPS.name}" in store.subject_state("S01")
    finally:
        store.close()


def test_an_aborted_session_does_not_advance_the_schedule(db: Path) -> None:
    ref = reference_alphas(PERFORMANCES)
    _play(db, PERFORMANCES[0])
    after_one = _stored(db)
    aborted = _play(db, [0.0, 0.0, 0.0, 0.0], abort_after=2)
    assert aborted["status"] == "aborted"
    assert _stored(db) == after_one  # nothing of the aborted repetitions was kept
    assert _play(db, PERFORMANCES[1])["metrics"]["alphas"] == pytest.approx(ref[1], abs=1e-12)
    assert _play(db, PERFORMANCES[2])["metrics"]["alphas"] == pytest.approx(ref[2], abs=1e-12)


def test_make_laws_gets_the_subject_context(db: Path) -> None:
    CONTEXTS.clear()
    _play(db, PERFORMANCES[0])
    _play(db, PERFORMANCES[1])
    (first, before_1), (_, before_2) = CONTEXTS
    assert (first.game, first.subject) == (REPS.name, "S01")
    assert before_1 is None  # nothing saved before session 1
    assert before_2 is not None and before_2["history"] == [[1.0] * 4]  # session 1's state
    headless_session(REPS, seed=0)
    assert CONTEXTS[-1] == (LawContext(REPS.name), None)  # anonymous: no subject, no store


def test_a_damaged_law_state_starts_afresh_with_a_notice(db: Path) -> None:
    store = SessionStore(db)
    store.save_state("S01", REPS.name, law_state_key(("assistance",)), {"format": "nonsense"})
    store.close()
    session = build_session(
        SessionOptions(game=REPS.name, subject="S01", db=db, seed=1, overrides={"outcomes": "1"})
    )
    try:
        assert any("assistance law" in n and "afresh" in n for n in session.notices)
        assert "notice" in [kind for _, kind, _ in session.events]
    finally:
        session.finish("aborted")


def test_the_engine_ends_a_law_driving_several_channels_once() -> None:
    calls = []

    class Multi:
        def update(self, state, perf, dt):
            return {}

        def reset(self):
            pass

        def end_session(self):
            calls.append(1)

    law = Multi()
    engine = AdaptationEngine(ChannelSpecs(), {"difficulty": law, "transparency": law})
    assert engine.laws() == [(("difficulty", "transparency"), law)]
    engine.end_session()
    assert calls == [1]


# -- batches ------------------------------------------------------------------


class BatchLevel(RepsLevel):
    """Keeps every sample it is given, and how it was given."""

    wants_batches = True

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.seen: list[float] = []
        self.batches: list[int] = []

    def step_batch(self, batch: SampleBatch, inputs, adapt, dt) -> StepResult:
        self.batches.append(len(batch))
        self.seen.extend(s.t for s in batch)
        return self.step(batch.latest, inputs, adapt, dt)


class LatestLevel(BatchLevel):
    wants_batches = False


class BatchedGate:
    """A safety-gate stand-in whose ``read_batch`` hands over queued samples."""

    def __init__(self, queue: list[list[float]]) -> None:
        self.queue = queue
        self.profile = DeviceProfile(n_dof=1)
        self.stale = False
        self.counters = {"reads": 0}
        self.commands = 0
        self._last: Sample | None = None

    def _pop(self) -> list[Sample]:
        times = self.queue.pop(0) if self.queue else []
        return [Sample.make(t, [t], [0.0], [0.0]) for t in times]

    def read_batch(self) -> SampleBatch:
        samples = self._pop()
        if samples:
            self._last = samples[-1]
        return SampleBatch(tuple(samples))

    def read(self) -> Sample | None:
        samples = self._pop()
        if samples:
            self._last = samples[-1]
        return self._last

    def command(self, cmd: Command) -> None:
        self.commands += 1

    def drain_events(self) -> list:
        return []

    def open(self) -> None:
        pass

    def close(self) -> None:
        pass


@pytest.mark.parametrize("level_cls", [BatchLevel, LatestLevel])
def test_a_level_that_wants_batches_gets_every_sample_in_order(level_cls) -> None:
    spec = _spec(f"seams-{level_cls.__name__.lower()}", make_model=level_cls)
    queue = [[0.001, 0.002, 0.003], [], [0.004], [0.005, 0.006]]
    gate = BatchedGate([list(q) for q in queue])
    config = RepsConfig(outcomes="1,1,1")
    engine = AdaptationEngine(spec.channel_specs(config), {})
    session = Session(spec, config, gate, engine, seed=0)
    for _ in queue:
        session.tick(NO_INPUT)
    level = session.level
    if level_cls.wants_batches:
        assert level.batches == [3, 0, 1, 2]
        assert level.seen == [t for q in queue for t in q]  # none lost, none twice
    else:  # the level's step() sees the newest sample only
        assert level.batches == []
    assert gate.commands == len(queue)


def test_a_gate_without_read_batch_gives_a_batch_of_the_latest_sample() -> None:
    spec = _spec("seams-batchlevel", make_model=BatchLevel)
    clock = ManualClock()
    safety = SafetyLimits(RailDevice(), clock)
    safety.open()
    config = RepsConfig(outcomes="1,1")
    session = Session(
        spec, config, safety, AdaptationEngine(spec.channel_specs(config), {}), clock=clock
    )
    session.run(3 / spec.control_hz)
    assert session.level.batches == [1, 1, 1]
    assert session.level.seen == pytest.approx([1 / 60, 2 / 60, 3 / 60])


# -- protocols instead of getattr -------------------------------------------------


def test_the_session_finds_the_simulation_through_every_wrapper() -> None:
    from devices.registry import InputDrivenDevice

    sim = RailDevice()
    wrapped = SafetyLimits(InputDrivenDevice(sim, ("keyboard",)), ManualClock())
    assert unwrap(wrapped) is sim and wrapped.unwrapped is sim
    assert isinstance(sim, Drivable) and isinstance(wrapped, HasCounters)
    assert not isinstance(wrapped, Drivable)  # the gate itself takes no effort


# -- one build path ---------------------------------------------------------------


def test_build_session_and_headless_session_run_the_same_session() -> None:
    a = build_session(
        SessionOptions(game="tunnels", seed=7, seconds=3.0, record=False, player="virtual")
    )
    b = headless_session("tunnels", seed=7, seconds=3.0, player={})
    sa, sb = run_session(a), run_session(b)
    assert sa["metrics"] == sb["metrics"] and sa["adaptation"] == sb["adaptation"]
    assert a.ticks == b.ticks == 3 * 300


def test_headless_session_validates_its_overrides() -> None:
    from adaptation.params import ParameterError

    with pytest.raises(ParameterError, match="duration_s"):
        headless_session("mirror-square", overrides={"duration_s": -5})


# -- --input ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "sources"),
    [
        (None, None),
        ("all", ("keyboard", "mouse", "gamepad")),
        ("keyboard", ("keyboard",)),
        ("Gamepad", ("gamepad",)),
        ("keyboard+gamepad", ("keyboard", "gamepad")),
    ],
)
def test_parse_input(text, sources) -> None:
    assert parse_input(text) == sources


@pytest.mark.parametrize("text", ["", "joystick", "all+mouse", "keyboard+"])
def test_parse_input_refuses(text) -> None:
    with pytest.raises(SessionError, match="--input"):
        parse_input(text)


def test_input_option_and_the_legacy_device_names() -> None:
    def sources(**kw) -> tuple[str, ...]:
        session = build_session(SessionOptions(game=REPS.name, record=False, seed=1, **kw))
        try:
            return session.input_sources
        finally:
            session.finish("aborted")

    assert sources() == ("keyboard", "mouse", "gamepad")
    assert sources(input="mouse") == ("mouse",)
    assert sources(device="gamepad") == ("gamepad",)  # legacy: still the sim device
    assert sources(device="gamepad", input="gamepad") == ("gamepad",)
    with pytest.raises(SessionError, match="--device sim --input mouse"):
        sources(device="keyboard", input="mouse")


# -- one subject-ID rule ------------------------------------------------------------


@given(st.text(alphabet="aS0-_ ;é9", max_size=36))
def test_menu_and_store_apply_one_subject_id_rule(text: str) -> None:
    from game.store import validate_subject_id as store_rule
    from game.ui.screens.main_menu import MenuError
    from game.ui.screens.main_menu import validate_subject_id as menu_rule

    try:
        store_ok = store_rule(text.strip()) == text.strip()
    except ValueError:
        store_ok = False
    try:
        menu_ok = menu_rule(text) == text.strip()
    except MenuError:
        menu_ok = False
    assert menu_ok == store_ok


def test_nan_outcomes_never_reach_the_schedule() -> None:
    law = AssistanceAsNeededLaw(AssistanceAsNeeded(**AAN_PARAMS))
    law.update(AdaptState(), Performance(trial_outcome=math.nan), 0.01)
    assert law.aan.current == []
    restored = AssistanceAsNeededLaw()
    restored.restore_state(law.persistent_state())
    assert restored.aan.to_dict() == law.aan.to_dict()
