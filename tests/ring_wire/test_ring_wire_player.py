"""Virtual ring-wire player: plays a repetition, deterministic, error-driven learning."""

from __future__ import annotations

import math

import numpy as np
import pytest

from game.runtime.build import build_session
from game.runtime.options import SessionOptions
from levels.human.learning import LearnerParams
from levels.ring_wire.player import TRIAL_S, VirtualRingPlayer, make_player


def _obs(phase: str, rep: int, te: float, re: float, alpha: float = 0.0) -> dict:
    return {
        "phase": phase,
        "carrier": 0,
        "repetition": rep,
        "trans_err_mm": te,
        "rot_err_deg": re,
        "alpha": alpha,
    }


def _carry(p: VirtualRingPlayer, te: float, re: float, alpha: float = 0.0, n: int = 1) -> None:
    """``n`` trials (TRIAL_S each) of carrying with constant errors, at the 60 Hz plan rate."""
    dt = 1.0 / 60.0
    for _ in range(n * round(TRIAL_S / dt)):
        p._obs = _obs("carry_right", 0, te, re, alpha)
        p._learn(dt)


def _one_trial(te: float, re: float, alpha: float = 0.0) -> VirtualRingPlayer:
    p = VirtualRingPlayer(skill=0.3)
    _carry(p, te, re, alpha)
    return p


def test_a_trial_of_carrying_updates_the_shared_learner_by_hand() -> None:
    p = _one_trial(2.4, 28.5)  # e = ½(2.4/2.4 + 28.5/57) = 0.75
    e = 0.75
    lp = LearnerParams()
    d = e * math.exp(-0.5 * (e / lp.challenge_error) ** 2)  # (H3)
    assert p.learner.x_fast == pytest.approx(lp.b_fast * d)  # (H1) from 0, one trial
    assert p.learner.x_slow == pytest.approx(lp.b_slow * d)
    assert p.skill == pytest.approx(0.3 + 0.7 * (lp.b_fast + lp.b_slow) * d)


def test_learning_is_driven_by_the_errors_and_slacks_under_assistance() -> None:
    big = _one_trial(2.4, 40.0).learner.u
    small = _one_trial(0.6, 10.0).learner.u  # what the assistance leaves
    assert 0.0 < small < big
    # the same errors felt under full assistance: the effort term decays the model (H4)
    free, helped = VirtualRingPlayer(), VirtualRingPlayer()
    _carry(free, 1.0, 20.0, 0.0, n=30)
    _carry(helped, 1.0, 20.0, 1.0, n=30)
    assert 0.0 < helped.learner.u < free.learner.u


def test_errors_outside_carrying_teach_nothing() -> None:
    p = VirtualRingPlayer(skill=0.3)
    for phase in ("approach", "return", "break"):
        for _ in range(200):
            p._obs = {**_obs(phase, 0, 2.0, 30.0), "carrier": -1}
            p._learn(1.0 / 60.0)
    assert p.learner.u == 0.0 and p.skill == 0.3


def _play_obs() -> dict:
    from levels.ring_wire.config import RingWireConfig
    from levels.ring_wire.model import RingWireLevel

    level = RingWireLevel(RingWireConfig())
    level.reset(seed=0)
    return dict(level.observation())


def test_state_round_trip_and_forgetting_over_the_gap() -> None:
    p = _one_trial(2.4, 57.0)
    xf, xs = p.learner.x_fast, p.learner.x_slow
    q = VirtualRingPlayer(skill=0.3, rest_h=18.0)
    q.restore_state(p.persistent_state())
    assert q.persistent_state()["learner"] == p.persistent_state()["learner"]  # exact
    assert q.skill == p.skill
    q.act(_play_obs(), 1.0 / 480.0)  # forgetting happens once, when it starts to play
    lp = LearnerParams()
    assert q.learner.x_fast == pytest.approx(xf * math.exp(-18.0 / lp.tau_fast_h))  # (H5)
    assert q.learner.x_slow == pytest.approx(xs * math.exp(-18.0 / lp.tau_slow_h))
    after = q.learner.u
    q.act(_play_obs(), 1.0 / 480.0)
    assert q.learner.u == after
    with pytest.raises(ValueError):
        q.restore_state({"skill": "garbage"})
    with pytest.raises(ValueError):
        q.restore_state({"skill": 0.3, "learner": {"x_fast": "x"}})
    assert q.learner.u == after  # a damaged entry changes nothing


def test_longer_gaps_forget_more() -> None:
    left = []
    for gap in (4.0, 16.0):  # morning to afternoon, afternoon to the next morning
        q = VirtualRingPlayer(rest_h=gap)
        q.restore_state(_one_trial(2.4, 57.0).persistent_state())
        q.act(_play_obs(), 1.0 / 480.0)
        left.append(q.learner.u)
    assert left[1] < left[0]


def test_options_are_checked() -> None:
    assert make_player(None, {"skill": "0.7"}).skill == 0.7
    with pytest.raises(ValueError, match="unknown option"):
        make_player(None, {"skil": "0.7"})
    with pytest.raises(ValueError, match="out of range"):
        make_player(None, {"skill": "2"})
    with pytest.raises(ValueError, match="b_slow"):
        make_player(None, {"b_slow": "2"})
    with pytest.raises(ValueError, match="slowness"):
        make_player(None, {"slowness": "0.5"})
    slow = make_player(None, {"slowness": "2", "force_limit": "0.5"})
    assert slow.speed == pytest.approx(make_player(None, {}).speed / 2)
    assert slow.gain == pytest.approx(make_player(None, {}).gain / 2)


def _session(seed: int, seconds: float, player: str):
    return build_session(
        SessionOptions(game="ring-wire", seed=seed, seconds=seconds, record=False, player=player)
    )


def test_player_is_deterministic_under_a_seed() -> None:
    outs = []
    for _ in range(2):
        s = _session(9, 3.0, "virtual")
        trace = []
        for _ in range(int(3.0 * 480)):
            s.tick()
            trace.append(s.level.tool_p[0])
        s.finish()
        outs.append(np.array(trace))
    assert np.array_equal(outs[0], outs[1])
    assert np.ptp(outs[0][:, 0]) > 0.005  # it moved


def test_skilled_player_grasps_carries_hands_over_and_releases() -> None:
    s = _session(3, 90.0, "virtual:skill=1,noise_mm=1,noise_deg=3")
    phases = []
    while not s.done and not s.level.results:
        s.tick()
        if not phases or phases[-1] != s.level.phase:
            phases.append(s.level.phase)
    s.finish()
    assert phases[:5] == ["approach", "carry_right", "handover", "carry_left", "return"]
    res = s.level.results[0]
    assert 30.0 < res["completion_time_s"] < 90.0
    assert res["translation_rmse_mm"] < 2.4 and 0.0 < res["performance"] <= 1.0
