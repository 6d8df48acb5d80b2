"""Generic challenge-point law (docs/adaptation.md section 6)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from adaptation.challenge import ChallengePointLaw
from adaptation.engine import AdaptationEngine, Performance
from adaptation.state import AdaptState, ChannelSpecs


def test_step_golden():
    law = ChallengePointLaw(target=0.7, step=0.05)
    s = AdaptState(difficulty=(0.5,))
    # eq. 6.1: success: 0.5 + 0.05 * (1 - 0.7) = 0.515; failure: 0.5 + 0.05 * (0 - 0.7) = 0.465
    assert law.update(s, Performance(trial_outcome=1.0), 0.01)["difficulty"] == pytest.approx(
        (0.515,)
    )
    assert law.update(s, Performance(trial_outcome=0.0), 0.01)["difficulty"] == pytest.approx(
        (0.465,)
    )
    # graded outcome 0.9: 0.5 + 0.05 * 0.2 = 0.51
    assert law.next_difficulty(0.5, 0.9) == pytest.approx(0.51)
    # bounded: 0.99 + 0.015 -> 1.0
    assert law.next_difficulty(0.99, 1.0) == 1.0
    assert law.success_rate == pytest.approx(0.5)


def test_no_outcome_no_change_and_other_elements_kept():
    law = ChallengePointLaw(index=1, lower=0.0, upper=3.0)
    s = AdaptState(difficulty=(0.8, 2.0))
    assert law.update(s, Performance(), 0.01) == {}
    assert law.update(s, Performance(trial_outcome=math.nan), 0.01) == {}
    assert law.update(s, Performance(trial_outcome=1.0, valid=False), 0.01) == {}
    out = law.update(s, Performance(trial_outcome=1.0), 0.01)
    assert out["difficulty"] == pytest.approx((0.8, 2.015))
    with pytest.raises(ValueError, match="index"):
        ChallengePointLaw(index=3).update(s, Performance(trial_outcome=1.0), 0.01)


def test_therapist_settings_validated():
    law = ChallengePointLaw()
    law.target = 0.5
    law.step = 0.1
    assert law.next_difficulty(0.5, 1.0) == pytest.approx(0.55)
    for bad in (0.0, 1.0, math.nan, 2.0):
        with pytest.raises(ValueError):
            law.target = bad
    with pytest.raises(ValueError):
        law.step = -0.1
    assert law.target == 0.5


def test_converges_to_target_success_rate():
    # simulated player: P(success | d) = 1 - d; the target 0.7 is met at d = 0.3 (eq. 6.2)
    rng = np.random.default_rng(3)
    law = ChallengePointLaw(target=0.7, step=0.05, rate_window=1000)
    eng = AdaptationEngine(ChannelSpecs(), laws={"difficulty": law})
    ds = []
    for _ in range(3000):
        d = eng.state.difficulty[0]
        success = float(rng.random() < 1.0 - d)
        eng.update(Performance(trial_outcome=success), 0.01)
        ds.append(d)
    assert np.mean(ds[1000:]) == pytest.approx(0.3, abs=0.03)
    assert law.success_rate == pytest.approx(0.7, abs=0.04)


@given(
    st.lists(st.one_of(st.none(), st.floats(allow_nan=True, allow_infinity=True)), max_size=50),
    st.floats(0.01, 0.99),
    st.floats(0.0, 1.0),
)
def test_stays_in_bounds_never_nan(outcomes, target, step):
    law = ChallengePointLaw(target=target, step=step)
    eng = AdaptationEngine(ChannelSpecs(), laws={"difficulty": law})
    prev = eng.state.difficulty[0]
    for o in outcomes:
        d = eng.update(Performance(trial_outcome=o), 0.01).difficulty[0]
        assert math.isfinite(d) and 0.0 <= d <= 1.0
        assert abs(d - prev) <= step * max(target, 1 - target) + 1e-12
        prev = d


def test_generic_laws_fill_difficulty_only_when_free():
    from adaptation.challenge import generic_laws
    from adaptation.state import ChannelSpec

    specs = ChannelSpecs(difficulty=ChannelSpec(("level",), (1.0,), (5.0,), (2.0,)))
    laws = generic_laws(specs)
    law = laws["difficulty"]
    assert isinstance(law, ChallengePointLaw) and (law.lower, law.upper) == (1.0, 5.0)
    other = ChallengePointLaw()
    assert generic_laws(specs, {"difficulty": other})["difficulty"] is other
    assert "difficulty" not in generic_laws(specs, fixed={"difficulty": (2.0,)})
