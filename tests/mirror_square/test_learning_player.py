"""The mirror-square impaired player learns from what it experiences (levels/human, L1-L4)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from ms_runs import run_trial

from game.runtime.build import run_headless
from game.runtime.options import SessionOptions
from game.store import SessionStore
from levels.human.impairment import Impairment
from levels.mirror_square.config import MirrorSquareConfig
from levels.mirror_square.player import (
    STILL_HAND_ERROR_A,
    ImpairedPlayer,
    impairment_for,
    make_player,
)

DT = 1.0 / 240.0


def test_still_hand_error_is_the_mean_distance_from_a_corner_to_the_perimeter() -> None:
    """Numerically: points spread evenly over the perimeter of the square of half side 1,
    their mean distance from the corner (1, -1) is the constant (about 1.648)."""
    t = (np.arange(4000) + 0.5) / 4000 * 2.0 - 1.0  # along a side, centred samples
    one = np.ones_like(t)
    sides = [(t, -one), (one, t), (t, one), (-one, t)]
    d = np.concatenate([np.hypot(x - 1.0, y + 1.0) for x, y in sides])
    still = STILL_HAND_ERROR_A
    assert still == pytest.approx(float(d.mean()), rel=1e-5)
    assert still == pytest.approx(1.6478, abs=1e-4)


def test_impairment_maps_onto_the_shared_model() -> None:
    """i = 0.6: force limit (0.4 + 7.6·0.4²)/8 = 1.616/8 = 0.202 (cap 1.616 N), slowness
    1 + 3·0.6 = 2.8 (lag 0.05·2.8 = 0.14 s, re-aim every 0.05·(14 − 2)/3 = 0.2 s, as the
    issue-12 player's 0.05 + 0.15 i and 0.05 + 0.25 i); the stroke profile's 18° of direction
    noise is (I3) noise π/10 rad and its 6 N·s/m of spasticity (I2) with a 0.05 m/s catch."""
    body = impairment_for(0.6)
    assert isinstance(body, Impairment)
    assert body.force_limit == pytest.approx(0.202)
    assert body.slowness == pytest.approx(2.8)
    p = make_player(MirrorSquareConfig(), {"impairment": "0.6", "profile": "stroke"}).impaired
    assert p.force_cap == pytest.approx(1.616)
    assert p.lag_s == pytest.approx(0.14) and p.interval_s == pytest.approx(0.2)
    assert p.body.noise == pytest.approx(math.pi / 10) and p.body.spasticity == pytest.approx(6.0)
    assert p.body.catch_speed == pytest.approx(0.05)
    # the shared model's names as options override the derived values
    q = make_player(MirrorSquareConfig(), {"impairment": "0.6", "force_limit": "0.5"}).impaired
    assert q.force_cap == pytest.approx(4.0)
    assert make_player(MirrorSquareConfig(), {"slowness": "2"}).impaired.lag_s == pytest.approx(0.1)
    for bad, match in (
        ({"force_limit": "0"}, "force_limit"),
        ({"slowness": "0.5"}, "slowness"),
        ({"direction_noise": "150"}, "direction_noise"),
        ({"learning": "maybe"}, "learning"),
        ({"rest_h": "-1"}, "rest_h"),
        ({"b_slow": "0.5"}, "slow process"),
        ({"rest_h": "x"}, "not a number"),
    ):
        with pytest.raises(ValueError, match=match):
            make_player(MirrorSquareConfig(), bad)


def _drive(p: ImpairedPlayer, ticks: int, seed: int = 2) -> list[tuple[float, float]]:
    """The impaired player alone, the healthy hand moving at 0.2 m/s, the handle following
    the player's force through M v' = F − K v (M 0.5 kg, K 8 N·s/m)."""
    p.reset(np.random.default_rng(seed))
    x, y, vx, vy = 0.1, -0.1, 0.0, 0.0
    out = []
    for n in range(ticks):
        t = n * DT
        hx, hy = -0.1, -0.1 + 0.2 * (t % 1.0)
        fx, fy = p.force((x, y, vx, vy), (hx, hy, 0.0, 0.2), DT, 0.1, (1.6, 0.0))
        out.append((fx, fy))
        vx += DT * (fx - 8.0 * vx) / 0.5
        vy += DT * (fy - 8.0 * vy) / 0.5
        x, y = x + vx * DT, y + vy * DT
    return out


def test_a_naive_player_acts_as_the_fixed_one_until_its_first_trial_ends() -> None:
    """Learning changes nothing before a trial (1 s = 240 ticks) has been experienced; after
    it the learning player differs, the frozen one (learning=off) never learns."""
    on = ImpairedPlayer(0.6, direction_noise_deg=10.0)
    off = ImpairedPlayer(0.6, direction_noise_deg=10.0, learning=False)
    a, b = _drive(on, 720), _drive(off, 720)
    assert a[:240] == b[:240]  # the 240th tick ends the first trial
    assert a[300:] != b[300:]
    assert on.coordination.trials == 3 and off.coordination.trials == 0
    assert off.persistent_state()["learners"]["coordination"]["x_slow"] == 0.0


def test_a_longer_gap_forgets_more_as_h5_says() -> None:
    """Stored x_f = 0.1, x_s = 0.3: after h hours u = 0.1 e^(−h/0.05) + 0.3 e^(−h/70),
    0.3·0.9718 = 0.2915 after 2 h against 0.3·0.5037 = 0.1511 after 48 h."""
    stored = {
        "learners": {
            "coordination": {"x_fast": 0.1, "x_slow": 0.3, "trials": 100.0},
            "effort": {"x_fast": 0.1, "x_slow": 0.3, "trials": 100.0},
        }
    }
    got = {}
    for h in (2.0, 48.0):
        p = ImpairedPlayer(0.6, rest_h=h)
        p.restore_state(stored)
        p.reset(np.random.default_rng(0))
        p.force((0.1, -0.1, 0.0, 0.0), (-0.1, -0.1, 0.0, 0.0), DT, 0.1)
        got[h] = p.coordination.u
        assert p.effort.u == pytest.approx(got[h])
        assert got[h] == pytest.approx(0.1 * math.exp(-h / 0.05) + 0.3 * math.exp(-h / 70.0))
    assert got[2.0] == pytest.approx(0.2915, abs=1e-4)
    assert got[48.0] == pytest.approx(0.1511, abs=1e-4)
    assert got[48.0] < got[2.0]


def test_state_round_trips_through_json_and_a_damaged_one_is_refused() -> None:
    p = ImpairedPlayer(0.6)
    _drive(p, 600)
    state = json.loads(json.dumps(p.persistent_state()))
    q = ImpairedPlayer(0.6)
    q.restore_state(state)
    assert q.persistent_state() == state
    assert state["current_skill"] == pytest.approx(p.skill) and p.skill > 0.0
    with pytest.raises(ValueError, match="learner"):
        q.restore_state({"learners": {"coordination": {"x_fast": "a"}, "effort": {}}})
    with pytest.raises(ValueError, match="learners"):
        q.restore_state({"learners": {"coordination": state["learners"]["coordination"]}})
    # a state from before the learning model (no learners) leaves the player naive
    r = ImpairedPlayer(0.6)
    r.restore_state({"practice_min": 3.0})
    assert r.coordination.u == 0.0 and r.practice_min == 3.0
    # a human on the impaired side keeps the stored state as it was
    pair = make_player(MirrorSquareConfig(), {"impaired": "none"})
    pair.restore_state(state)
    assert pair.persistent_state() == state


def _trial(damping: float, seed: int = 3) -> ImpairedPlayer:
    cfg = MirrorSquareConfig(condition="unassisted", impaired_damping=damping, duration_s=60.0)
    return run_trial(cfg, player={"impairment": "0.6"}, seed=seed).session.player.impaired


def test_the_damping_it_feels_is_the_devices() -> None:
    """K̂ = Σ F·v / Σ|v|² is the device's damping up to the kinetic energy left over a 1 s
    trial (the handle's mass is 0.5 kg): within 5 % at 8 and 14 N·s/m. Felt against the
    healthy side's 8 N·s/m, 14 is resistance (g < 0)."""
    for k in (0.008, 0.014):
        p = _trial(k)
        assert p.last_trial["k_felt"] == pytest.approx(k * 1000.0, rel=0.05)
    assert p.last_trial["assistance"] < -0.5


def test_full_assistance_learns_less_than_a_moderate_challenge() -> None:
    """At the lowest damping (0.001 N·s/mm against the healthy 0.008: g ≈ 0.9) the weak hand
    keeps up, sees less error and slacks (H4); at the healthy side's damping it learns more:
    a larger coordination skill and feed-forward after the same 60 s."""
    assisted, moderate = _trial(0.001), _trial(0.008)
    assert assisted.last_trial["assistance"] > 0.8 and abs(moderate.last_trial["assistance"]) < 0.1
    assert 0.0 < assisted.skill < moderate.skill
    assert 0.0 < assisted.feedforward < moderate.feedforward


def _sessions(db: Path, n: int, seed: int = 7, rest_h: float = 0.5) -> list[dict]:
    store = SessionStore(db)
    try:
        store.add_subject("V1")
    finally:
        store.close()
    out = []
    for k in range(n):
        summary = run_headless(
            SessionOptions(
                game="mirror-square",
                subject="V1",
                db=db,
                seed=seed,  # the same healthy path every time: only the learned state differs
                overrides={"condition": "unassisted"},
                player=f"virtual:impairment=0.6,rest_h={rest_h if k else 0.0}",
                seconds=45.0,
            )
        )
        store = SessionStore(db)
        try:
            state = store.get_subject_state("V1", "player/mirror-square", None)
        finally:
            store.close()
        out.append({"metrics": summary["metrics"], "state": state})
    return out


def test_practice_lowers_its_error_and_runs_are_deterministic(tmp_path: Path) -> None:
    """Three 45 s sessions of one subject on the same seed: the learned state carries over
    (the study's path: the session store), the skill grows and the mirror error falls; a
    second subject store run the same way gives the same states and metrics."""
    runs = _sessions(tmp_path / "a.sqlite", 3)
    skills = [r["state"]["current_skill"] for r in runs]
    errors = [r["metrics"]["position_error_mm"] for r in runs]
    assert skills[0] < skills[1] < skills[2]
    assert errors[2] < errors[1] < errors[0]
    again = _sessions(tmp_path / "b.sqlite", 3)
    assert [r["state"] for r in again] == [r["state"] for r in runs]
    assert [r["metrics"]["position_error_mm"] for r in again] == errors
