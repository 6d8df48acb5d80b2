"""Virtual player: learning from experience, persistence, and behaviour through the physics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from adaptation.state import AdaptState
from levels.base import NO_INPUT
from levels.human import LearnerParams
from levels.tunnels import SPEC
from levels.tunnels.player import TorqueTrackerPlayer, make_player

DT = 1.0 / SPEC.control_hz  # the game's control rate (300 Hz), not the physics'


def test_state_round_trip_keeps_what_was_learned():
    p = TorqueTrackerPlayer(skill=0.2)
    p.reset(np.random.default_rng(0))
    obs = {
        "yd": [0.05, 0.04],
        "y": [0.0, 0.0],
        "visibility": (1.0, 1.0),
        "in_run": True,
        "assistance": (0.0, 0.0),
        "preview": lambda h: [0.05, 0.04],
    }
    for _ in range(SPEC.control_hz * 6):  # 6 s of play = 0.1 min
        p.act(obs, DT)
    d = p.to_dict()
    assert d["practice_min"] == pytest.approx(0.1)
    assert p.trials == 3  # 6 s of run, a trial every 2 s
    # a large perceived error was experienced: the skill and amplitude models learned
    assert d["current_skill"] > 0.2
    q = TorqueTrackerPlayer.from_dict(d)
    assert q.to_dict() == d
    assert q.skill == pytest.approx(d["current_skill"])
    assert p.persistent_state() == d
    q.restore_state({"skill": 0.9, "unknown": 1})  # an old-format state: skill only
    assert q.skill0 == 0.9 and q.skill == pytest.approx(0.9)
    with pytest.raises((ValueError, KeyError)):
        q.restore_state({"learners": {"skill": {"x_fast": "x"}, "amplitude": []}})


def test_rests_teach_nothing():
    p = TorqueTrackerPlayer(skill=0.2)
    p.reset(np.random.default_rng(0))
    obs = {"yd": [0.05, 0.04], "y": [0.0, 0.0], "visibility": (1.0, 1.0), "in_run": False,
           "assistance": (0.0, 0.0), "preview": lambda h: [0.05, 0.04]}  # fmt: skip
    before = p.to_dict()["learners"]
    for _ in range(600 * 6):
        p.act(obs, DT)
    assert p.trials == 0 and p.to_dict()["learners"] == before


def test_the_gap_between_sessions_forgets():
    trained = TorqueTrackerPlayer(skill=0.2)
    trained.skill_model.x_fast, trained.skill_model.x_slow = 0.1, 0.5
    state = trained.to_dict()

    def after(hours):
        p = TorqueTrackerPlayer(skill=0.2, rest_h=hours)
        p.reset(np.random.default_rng(0))
        p.restore_state(state)
        obs = {"yd": [0.0, 0.0], "y": [0.0, 0.0], "visibility": (1.0, 1.0),
               "in_run": False, "preview": lambda h: [0.0, 0.0]}  # fmt: skip
        p.act(obs, DT)
        return p.skill

    same_day, overnight = after(5.0), after(18.0)
    assert after(0.0) == pytest.approx(0.2 + 0.8 * 0.6)  # s = s0 + (1 - s0) x (P6)
    assert same_day == pytest.approx(0.2 + 0.8 * 0.5 * math.exp(-5.0 / 70.0), rel=1e-9)
    assert overnight < same_day
    assert after(1e5) == pytest.approx(0.2)  # what the subject brought does not fade


def test_make_player_options_are_checked(config):
    p = make_player(config, {"skill": "0.7", "b_slow": "0.002", "force_limit": "0.5"})
    assert p.skill0 == 0.7 and p.params.b_slow == 0.002 and p.impairment.force_limit == 0.5
    assert p._lim == pytest.approx(0.5 * p.strength)
    with pytest.raises(ValueError, match="unknown option"):
        make_player(config, {"speed": "1"})
    with pytest.raises(ValueError, match="skill=1.5 is outside"):
        make_player(config, {"skill": "1.5"})
    with pytest.raises(ValueError, match="not a number"):
        make_player(config, {"skill": "high"})
    with pytest.raises(ValueError, match="slow process"):
        make_player(config, {"b_slow": "0.5"})


def closed_loop(config, skill, gain=0.0, seconds=12.0, seed=2):
    level = SPEC.make_model(config)
    dev = SPEC.make_device(config)
    dev.reseed(np.random.default_rng(seed))
    dev.open()
    player = make_player(config, {"skill": str(skill)})
    player.reset(np.random.default_rng(seed))
    level.reset(seed)
    st = AdaptState((1.0, level.task.k_demo), (1.0, 1.0), (gain, gain), ())
    err, eff = [], []
    for _ in range(int(seconds / DT)):
        e = level.human_effort(NO_INPUT, player.act(level.observation(), DT))
        dev.drive(e)
        dev.advance(DT)
        r = level.step(dev.read(), NO_INPUT, st, DT)
        dev.command(level.device_command())
        if r.perf.error:  # run ticks only: the rests carry no error
            err.append(r.perf.error)
            eff.append(e.tolist())
    half = len(err) // 2
    err, eff = np.array(err[half:]), np.array(eff[half:])
    closed_loop.player = player
    return np.sqrt(np.mean(err**2, axis=0)), np.mean(np.abs(eff), axis=0)


def test_more_skill_tracks_better(config):
    low, _ = closed_loop(config, 0.1)
    high, _ = closed_loop(config, 0.9)
    assert np.all(high < 0.6 * low)


def test_responds_to_assistance_through_the_physics(config):
    """Guidance lets it slack, error augmentation makes it push harder; both stay on track."""
    err0, eff0 = closed_loop(config, 0.7, gain=0.0)
    err_g, eff_g = closed_loop(config, 0.7, gain=0.8)
    err_a, eff_a = closed_loop(config, 0.7, gain=-0.5)
    assert np.all(eff_g < 0.7 * eff0)
    assert np.all(eff_a > 1.2 * eff0)
    assert max(err0.max(), err_g.max(), err_a.max()) < 0.05


def test_guidance_slacks_the_internal_model_over_a_minute(config):
    """(P6, H4): under guidance the perceived error is small and the amplitude model decays;
    error augmentation gives it more error to learn from."""
    models = {}
    for gain in (0.0, 0.8, -0.5):
        closed_loop(config, 0.7, gain=gain, seconds=60.0)
        models[gain] = list(closed_loop.player.m)
    assert all(g < f for g, f in zip(models[0.8], models[0.0], strict=True))
    assert all(a > f for a, f in zip(models[-0.5], models[0.0], strict=True))


def test_deterministic_under_a_seed(config):
    a = closed_loop(config, 0.5, seconds=2.0, seed=5)
    b = closed_loop(config, 0.5, seconds=2.0, seed=5)
    c = closed_loop(config, 0.5, seconds=2.0, seed=6)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])
    assert all(math.isfinite(v) for v in a[0])


def test_a_restored_player_starts_like_the_one_that_stored_its_state():
    """Restoring the stored state before the first tick gives exactly the player that
    stored it (its learners included), whatever options built it."""
    obs = {
        "yd": [0.05, 0.04],
        "y": [0.01, 0.0],
        "visibility": (1.0, 0.5),
        "in_run": True,
        "preview": lambda h: [0.05, 0.04],
    }
    first = TorqueTrackerPlayer(skill=0.3)
    first.reset(np.random.default_rng(1))
    for _ in range(1500):
        first.act(obs, DT)
    state = first.to_dict()
    fresh = TorqueTrackerPlayer(skill=0.3)
    fresh.reset(np.random.default_rng(4))
    fresh.restore_state(state)
    # the session runner's order: build with the options, reset, then restore the subject's
    restored = TorqueTrackerPlayer()
    restored.reset(np.random.default_rng(4))
    restored.restore_state(state)
    assert restored.m == fresh.m
    a = [fresh.act(obs, DT).tolist() for _ in range(300)]
    b = [restored.act(obs, DT).tolist() for _ in range(300)]
    assert a == b


def _trial_obs(yd, y, gain, vis):
    return {
        "yd": list(yd),
        "y": list(y),
        "visibility": (vis, vis),
        "in_run": True,
        "assistance": (gain, gain),
        "preview": lambda h: list(yd),
    }


def _one_trial(skill, yd, y, gain, vis):
    p = TorqueTrackerPlayer(skill=skill, learner=LearnerParams(effort_weight=0.0))
    p.reset(np.random.default_rng(0))
    for _ in range(round(2.0 / DT)):  # one 2 s trial (P6)
        p.act(_trial_obs(yd, y, gain, vis), DT)
    assert p.trials == 1
    return p


def test_the_skill_learns_from_the_subjects_own_share_by_hand():
    """(P6) e_own = (1 − g) y_d − (1 − g⁺)(y − g y_d), RMS over RMS y_d, then H2's reliance
    share (1 − k_fb v): the learner's first step is B·d(e_l) with d of H3."""
    yd = (0.05, 0.04)
    k_fb = LearnerParams().feedback_gain
    e_c = LearnerParams().challenge_error
    cases = [
        # unassisted: the task error; full guidance: y − y_d is the subject's own overshoot,
        # none of it its own share; half guidance halves its own error; a resistance
        # (g < 0) leaves the whole task error
        (0.0, (0.03, 0.03), 1.0),
        (1.0, (0.08, 0.06), 1.0),
        (0.5, (0.045, 0.035), 0.0),
        (-0.5, (0.02, 0.01), 0.5),
    ]
    for g, y, vis in cases:
        own = [(1 - g) * d - (1 - max(g, 0.0)) * (v - g * d) for d, v in zip(yd, y, strict=True)]
        e = math.sqrt(sum(o * o for o in own) / sum(d * d for d in yd))
        e_l = (1.0 - k_fb * vis) * e
        drive = e_l * math.exp(-0.5 * (e_l / e_c) ** 2)
        p = _one_trial(0.3, yd, y, g, vis)
        assert p.skill_model.x_slow == pytest.approx(0.004 * drive, rel=1e-9, abs=1e-15), g
        assert p.skill_model.x_fast == pytest.approx(0.03 * drive, rel=1e-9, abs=1e-15), g
    # full guidance: nothing of its own to learn however far the cursor overshoots
    assert _one_trial(0.3, yd, (0.09, 0.07), 1.0, 1.0).skill_model.u == 0.0


def test_a_hidden_cursor_learns_from_the_whole_error():
    """The error is perceived at full size whatever the visibility (force sense, walls);
    only H2's reliance share depends on it: the same trial teaches more with the cursor
    hidden."""
    seen = _one_trial(0.3, (0.05, 0.04), (0.03, 0.02), 0.0, 1.0)
    hidden = _one_trial(0.3, (0.05, 0.04), (0.03, 0.02), 0.0, 0.0)
    ratio = hidden.skill_model.u / seen.skill_model.u
    assert ratio == pytest.approx(1.0 / (1.0 - LearnerParams().feedback_gain), rel=0.02)
    for a, b in zip(hidden.amp, seen.amp, strict=True):
        assert a.u > b.u > 0.0


def _frozen(config, skill, vis, seconds=40.0, seed=7):
    """RMS error of a player that does not learn (B ≈ 0), cursor visibility ``vis``."""
    level = SPEC.make_model(config)
    dev = SPEC.make_device(config)
    dev.reseed(np.random.default_rng(seed))
    dev.open()
    player = make_player(config, {"skill": str(skill), "b_fast": "1e-9", "b_slow": "1e-10"})
    player.reset(np.random.default_rng(seed))
    level.reset(seed)
    st = AdaptState((1.0, level.task.k_demo), (vis, vis), (0.0, 0.0), ())
    sq, n = 0.0, 0
    for _ in range(int(seconds / DT)):
        e = level.human_effort(NO_INPUT, player.act(level.observation(), DT))
        dev.drive(e)
        dev.advance(DT)
        r = level.step(dev.read(), NO_INPUT, st, DT)
        dev.command(level.device_command())
        if r.perf.error:
            sq += r.perf.error[0] ** 2 + r.perf.error[1] ** 2
            n += 2
    return math.sqrt(sq / n)


@pytest.mark.parametrize("skill", [0.2, 0.6])
def test_a_visible_cursor_helps_now_by_about_the_share_h2_says(config, skill):
    """Learning frozen: the cursor lowers the error (online correction, P1/P3), by a share
    of the order of H2's k_fb (the share the learner then leaves to the display)."""
    seen, hidden = _frozen(config, skill, 1.0), _frozen(config, skill, 0.0)
    share = 1.0 - seen / hidden
    assert 0.5 * LearnerParams().feedback_gain < share < 2.0 * LearnerParams().feedback_gain


def test_training_with_the_cursor_does_worse_once_it_is_hidden(config):
    """The guidance hypothesis through the physics: the same subject trained 3 min with
    the cursor visible tracks better while training, learns less, and tracks worse on
    a test without it the next day than when trained without it."""
    train, test = {}, {}
    for vis in (1.0, 0.0):
        closed_loop_vis(config, None, vis, 180.0, seed=3)
        train[vis] = closed_loop_vis.rms
        state = closed_loop_vis.player.persistent_state()
        closed_loop_vis(config, state, 0.0, 40.0, seed=4, rest_h=24.0)
        test[vis] = closed_loop_vis.rms
    assert train[1.0] < train[0.0]  # feedback helps performance during training
    assert test[1.0] > test[0.0]  # and breeds reliance


def closed_loop_vis(config, state, vis, seconds, seed, rest_h=0.0):
    level = SPEC.make_model(config)
    dev = SPEC.make_device(config)
    dev.reseed(np.random.default_rng(seed))
    dev.open()
    player = make_player(config, {"skill": "0.35", "rest_h": str(rest_h)})
    player.reset(np.random.default_rng(seed))
    if state is not None:
        player.restore_state(state)
    level.reset(seed)
    st = AdaptState((1.0, level.task.k_demo), (vis, vis), (0.0, 0.0), ())
    sq, n = 0.0, 0
    for _ in range(int(seconds / DT)):
        e = level.human_effort(NO_INPUT, player.act(level.observation(), DT))
        dev.drive(e)
        dev.advance(DT)
        r = level.step(dev.read(), NO_INPUT, st, DT)
        dev.command(level.device_command())
        if r.perf.error:
            sq += r.perf.error[0] ** 2 + r.perf.error[1] ** 2
            n += 2
    closed_loop_vis.player = player
    closed_loop_vis.rms = math.sqrt(sq / n)


def test_full_guidance_learns_no_skill_and_slacks_the_effort(config):
    """(P6, H2, H4) through the physics: under full guidance the cursor overshoots (the
    effort has not slacked yet), yet the skill learns nothing of it; the effort falls.
    Half guidance learns less skill than none."""
    skills, efforts = {}, {}
    for gain in (0.0, 0.5, 1.0):
        closed_loop(config, 0.35, gain=gain, seconds=60.0)
        p = closed_loop.player
        skills[gain] = p.skill
        efforts[gain] = p.m
    assert skills[1.0] == pytest.approx(0.35)
    assert skills[1.0] < skills[0.5] < skills[0.0]
    m0 = 0.6 + 0.4 * 0.35
    assert all(m < m0 for m in efforts[1.0])
