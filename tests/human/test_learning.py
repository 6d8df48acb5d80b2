"""The shared motor-learning model (levels/human/learning.py, H1-H5)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from levels.human import LearnerParams, MotorLearner

SMITH = LearnerParams(feedback_gain=0.0, challenge_error=100.0, effort_weight=0.0)


def test_one_trial_matches_the_two_state_equations_by_hand():
    # (H1) from x_f = x_s = 0: e = 1, d(e) = exp(-0.5 (1/100)^2) = 0.99995
    learner = MotorLearner(SMITH)
    learner.experience()
    d = math.exp(-0.5 * 1e-4)
    assert learner.x_fast == pytest.approx(0.03 * d, rel=1e-12)
    assert learner.x_slow == pytest.approx(0.004 * d, rel=1e-12)
    # second trial: e = 1 - 0.034 d
    e = 1.0 - 0.034 * d
    d2 = e * math.exp(-0.5 * (e / 100.0) ** 2)
    learner.experience()
    assert learner.x_fast == pytest.approx(0.92 * 0.03 * d + 0.03 * d2, rel=1e-12)
    assert learner.x_slow == pytest.approx(0.996 * 0.004 * d + 0.004 * d2, rel=1e-12)


@given(k=st.floats(0.05, 5.0), err=st.floats(-1.0, 1.0))
def test_two_part_trials_equal_one_trial_for_a_constant_error(k, err):
    whole, halves = MotorLearner(SMITH, initial=0.2), MotorLearner(SMITH, initial=0.2)
    whole.experience(error=err, trials=k)
    halves.experience(error=err, trials=k / 2)
    halves.experience(error=err, trials=k / 2)
    assert halves.x_fast == pytest.approx(whole.x_fast, abs=1e-12)
    assert halves.x_slow == pytest.approx(whole.x_slow, abs=1e-12)


def test_more_practice_lowers_error():
    learner = MotorLearner()
    errors = []
    for _block in range(4):
        for _ in range(100):
            trial = learner.experience()
        errors.append(trial.own_error)
    assert errors == sorted(errors, reverse=True)
    assert errors[0] < 0.7 and errors[-1] < 0.5  # from 1.0 for a naive subject


def test_full_guidance_learns_less_than_no_guidance():
    guided, free = MotorLearner(), MotorLearner()
    for _ in range(300):
        guided.experience(assistance=1.0)
        free.experience(assistance=0.0)
    assert guided.u == pytest.approx(0.0, abs=1e-12)  # nothing felt, nothing learned
    assert free.u > 0.4
    # partial guidance sits in between, and slacking lowers it further
    partial = MotorLearner()
    lazy = MotorLearner(LearnerParams(effort_weight=0.05))
    for _ in range(300):
        partial.experience(assistance=0.5)
        lazy.experience(assistance=0.5)
    assert 0.0 < lazy.u < partial.u < free.u


def test_guidance_makes_an_already_learned_model_decay_slacking():
    learner = MotorLearner(initial=0.8)
    for _ in range(200):
        learner.experience(assistance=1.0)
    assert learner.u < 0.8 * 0.996**200 + 1e-9  # retention plus the effort term (H4)


def test_no_feedback_and_no_internal_model_gives_large_errors():
    naive = MotorLearner()
    assert naive.preview(visibility=0.0).error == pytest.approx(1.0)
    # (H2) a visible display corrects k_fb of it online: performance now ...
    seen_trial = naive.preview(visibility=1.0)
    assert seen_trial.error == pytest.approx(0.85)
    # ... and the subject leaves that share to the display: it learns from 0.85 of 0.85
    assert seen_trial.learned == pytest.approx(0.85 * 0.85)
    seen, blind = MotorLearner(), MotorLearner()
    for _ in range(200):
        seen.experience(visibility=1.0)
        blind.experience(visibility=0.0)
    assert blind.u > seen.u  # the guidance hypothesis
    assert seen.preview(visibility=0.0).error > blind.preview(visibility=0.0).error


def test_a_measured_error_loses_the_reliance_share_by_hand():
    """The game's measurement already holds the online correction; the reliance share
    (1 - k_fb v) comes off it, and the breakdown (H3) follows the error made."""
    p = LearnerParams(feedback_gain=0.2, challenge_error=0.5, effort_weight=0.0)
    learner = MotorLearner(p)
    trial = learner.experience(error=0.8, visibility=0.5)
    e_l = (1.0 - 0.2 * 0.5) * 0.8  # 0.72
    assert trial.learned == pytest.approx(e_l)
    assert trial.drive == pytest.approx(e_l * math.exp(-0.5 * (e_l / 0.5) ** 2))
    assert trial.noise_scale == pytest.approx(0.8 / 0.5)  # 1 + (|e|/e_c - 1)
    assert learner.x_fast == pytest.approx(0.03 * trial.drive)
    assert learner.x_slow == pytest.approx(0.004 * trial.drive)
    # below the challenge point the same error with the display hidden teaches more
    seen, hidden = MotorLearner(), MotorLearner()
    seen.experience(error=0.4, visibility=1.0)
    hidden.experience(error=0.4, visibility=0.0)
    assert hidden.u > seen.u > 0.0


def test_a_longer_gap_forgets_more():
    def after(hours: float) -> float:
        learner = MotorLearner()
        for _ in range(300):
            learner.experience()
        learner.rest(hours)
        return learner.u

    afternoon, overnight, week = after(5.0), after(18.0), after(168.0)
    assert afternoon > overnight > week > 0.0


def test_error_augmentation_helps_up_to_the_challenge_point_then_hurts():
    def learned(gain: float) -> float:
        learner = MotorLearner()
        for _ in range(60):
            learner.experience(assistance=gain)
        return learner.u

    curve = [learned(g) for g in (0.0, -0.2, -1.0, -3.0)]
    assert curve[1] > curve[0]  # a little augmentation: more to learn from
    assert curve[3] < curve[2]  # far past e_c: learning breaks down
    assert MotorLearner().preview(assistance=-3.0).noise_scale > 1.0


def test_nan_measurement_teaches_nothing_and_state_round_trips():
    learner = MotorLearner(initial=0.3)
    learner.experience(error=float("nan"))
    assert learner.u == 0.3
    learner.experience(error=0.4)
    copy = MotorLearner()
    copy.restore(learner.to_dict())
    assert copy.to_dict() == learner.to_dict()
    with pytest.raises(ValueError):
        copy.restore({"x_fast": "nan?"})
    with pytest.raises(ValueError):
        copy.restore({"x_fast": 1e9, "x_slow": 0})


@pytest.mark.parametrize(
    "bad", [{"a_fast": 1.5}, {"b_slow": -0.1}, {"a_slow": 0.5}, {"challenge_error": 0.0}]
)
def test_bad_parameters_are_refused(bad):
    with pytest.raises(ValueError):
        LearnerParams(**bad)
