"""hypothesis over every law: NaN, inf, empty and out-of-range inputs never reach the state."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from adaptation.aan import AssistanceAsNeeded, AssistanceAsNeededLaw
from adaptation.bls import BroadLearningSystem
from adaptation.challenge import ChallengePointLaw
from adaptation.damping import DampingLaw, DampingParams, FeatureNormalizer
from adaptation.engine import AdaptationEngine, Performance
from adaptation.state import ChannelSpec, ChannelSpecs
from adaptation.torque_tracking import TorqueEvaluationLaw, TorqueTrackingLaw, TorqueTrackingParams

wild = st.floats(allow_nan=True, allow_infinity=True)
maybe = st.one_of(st.none(), wild)

SPECS = ChannelSpecs(
    difficulty=ChannelSpec(("r0", "k"), (0.0, 0.0), (1.0, 3.0), (1.0, 3.0)),
    transparency=ChannelSpec(("mcp", "pip"), (0.0, 0.0), (1.0, 1.0), (1.0, 1.0)),
    assistance=ChannelSpec(("mcp", "pip"), (-1.0, -1.0), (1.0, 1.0), (0.0, 0.0)),
    damping=ChannelSpec(("h", "i"), (0.001, 0.001), (0.015, 0.015), (0.004, 0.005)),
)


@pytest.fixture(scope="module")
def damping_model():
    rng = np.random.default_rng(0)
    f = np.abs(rng.normal(100, 30, (80, 3)))
    norm = FeatureNormalizer().fit(f)
    x = rng.normal(size=(80, 3))
    model = BroadLearningSystem(3, 5, 20, seed=1).fit(x, 0.002 * np.tanh(x[:, 0]))
    return model, norm


def _finite_state(eng: AdaptationEngine) -> None:
    for values in eng.state.as_dict().values():
        assert all(math.isfinite(v) for v in values)


ticks = st.lists(st.tuples(wild, wild, maybe, st.booleans(), wild, wild), min_size=0, max_size=80)


def _perf(e0, e1, outcome, valid, h, i) -> Performance:
    return Performance(
        error=(e0, e1),
        signals={"speed_healthy": h, "speed_impaired": i},
        trial_outcome=outcome,
        valid=valid,
    )


@given(ticks)
def test_all_laws_together_never_nan(damping_model, rows):
    model, norm = damping_model
    tt = TorqueTrackingLaw(TorqueTrackingParams(window_s=0.05))
    damp = DampingLaw(DampingParams(window_s=0.05, num_substeps=2), model=model, normalizer=norm)
    eng = AdaptationEngine(
        SPECS,
        laws={"difficulty": tt, "transparency": tt, "assistance": tt, "damping": damp},
    )
    for row in rows:
        eng.update(_perf(*row), 0.01)
        _finite_state(eng)
    for entry in damp.history:
        for key in ("dissimilarity", "dk_raw", "dk", "k_to"):
            if key in entry:
                assert math.isfinite(entry[key])


@given(ticks, st.integers(0, 2**32 - 1))
def test_evaluation_aan_challenge_never_nan(rows, seed):
    ev = TorqueEvaluationLaw(TorqueTrackingParams(), np.random.default_rng(seed))
    aan = AssistanceAsNeededLaw(AssistanceAsNeeded(m_full=0), n_channels=2)
    cp = ChallengePointLaw(index=0)
    for laws in (
        {"difficulty": ev, "transparency": ev, "assistance": ev},
        {"assistance": aan, "difficulty": cp},
    ):
        eng = AdaptationEngine(SPECS, laws=laws)
        for row in rows:
            eng.update(_perf(*row), 0.01)
            _finite_state(eng)
    assert all(0.0 <= a <= 1.0 for a in aan.aan.current_alphas)


@given(st.lists(st.tuples(wild, wild), max_size=20))
def test_damping_law_empty_signals(rows):
    # perf without the speed signals (or with garbage) never moves the damping
    law = DampingLaw(DampingParams(window_s=0.03, method="fixed-step"))
    eng = AdaptationEngine(SPECS, laws={"damping": law})
    for h, _ in rows:
        eng.update(Performance(signals={"speed_healthy": h}), 0.01)
    assert eng.state.damping == (0.004, 0.005)
