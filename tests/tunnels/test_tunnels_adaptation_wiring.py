"""Adaptation wiring: law (1) in training, χ randomization in evaluation, pins, traces."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from adaptation.engine import AdaptationEngine
from adaptation.torque_tracking import TorqueEvaluationLaw, TorqueTrackingLaw
from devices.base import Sample
from levels.base import NO_INPUT
from levels.tunnels import SPEC, make_laws
from levels.tunnels.model import TunnelsLevel

DT = 1.0 / SPEC.control_hz  # the game's control rate (300 Hz), not the physics'


def test_laws_per_protocol(config):
    laws = make_laws(config, "training", np.random.default_rng(0))
    assert set(laws) == {"difficulty", "assistance", "transparency"}
    law = laws["difficulty"]
    assert isinstance(law, TorqueTrackingLaw)
    assert laws["assistance"] is law and laws["transparency"] is law
    assert law.params.window_s == config.window_s and law.params.kappa_r == config.kappa_r
    ev = make_laws(config, "evaluation", np.random.default_rng(0))
    assert isinstance(ev["difficulty"], TorqueEvaluationLaw)
    with pytest.raises(ValueError, match="protocols"):
        make_laws(config, "warmup", np.random.default_rng(0))


def _run(level, engine, seconds, sigma, rng):
    """Feed samples y = y_d + N(0, σ²) per joint; return the per-window channel trace."""
    trace = []
    for i in range(int(round(seconds / DT))):
        yd = level.yd
        noise = rng.normal(0.0, sigma, 2) if sigma > 0 else (0.0, 0.0)
        s = Sample.make(level.t, (0.3, 0.4), (0, 0), (yd[0] + noise[0], yd[1] + noise[1]))
        r = level.step(s, NO_INPUT, engine.state, DT)
        engine.update(r.perf, DT)
        if (i + 1) % int(round(level.cfg.window_s / DT)) == 0:
            st = engine.state
            trace.append((st.difficulty[0], st.difficulty[1], *st.transparency))
    return np.array(trace)


@pytest.fixture
def rig(config):
    cfg = dataclasses.replace(config, width0=0.5, width_min=0.5, grace_s=0.0)  # no wall ends
    level = TunnelsLevel(cfg)
    level.reset(0)
    engine = AdaptationEngine(SPEC.channel_specs(cfg), make_laws(cfg, "training", None))
    return level, engine


def test_amplitude_falls_when_rms_error_rises(rig):
    level, engine = rig
    rng = np.random.default_rng(3)
    means = []
    for sigma in (0.005, 0.02, 0.04, 0.07):
        tr = _run(level, engine, 6.0, sigma, rng)
        means.append(tr[1:].mean(axis=0))  # skip the window that straddles the change
    means = np.array(means)
    assert np.all(np.diff(means[:, 0]) < 0)  # amplitude r0
    assert np.all(np.diff(means[:, 1]) < 0)  # frequency k


def test_visibility_falls_as_the_error_falls(rig):
    level, engine = rig
    rng = np.random.default_rng(4)
    means = []
    for sigma in (0.06, 0.02, 0.008, 0.003):
        tr = _run(level, engine, 6.0, sigma, rng)
        means.append(tr[1:, 2:].mean(axis=0))
    means = np.array(means)
    assert np.all(np.diff(means, axis=0) < 0)
    assert means[-1].max() < 0.2 and means[0].min() > 0.8


def test_evaluation_draws_chi_per_trial_regardless_of_performance(config):
    cfg = dataclasses.replace(config, eval_trials=4, trial_max_s=1.0, rest_s=0.2, grace_s=0.0)
    cfg = dataclasses.replace(cfg, width0=0.5, width_min=0.5)

    def trace(sigma):
        level = TunnelsLevel(cfg, protocol="evaluation")
        level.reset(0)
        laws = make_laws(cfg, "evaluation", np.random.default_rng(11))
        engine = AdaptationEngine(SPEC.channel_specs(cfg), laws)
        _run(level, engine, 4 * 1.2 + 0.1, sigma, np.random.default_rng(1))
        return [r["adapt"] for r in level.runs]

    a, b = trace(0.001), trace(0.08)
    assert len(a) == 4
    assert a == b  # the error does not change what evaluation presents
    gains = [tuple(x["assistance"]) for x in a]
    assert len(set(gains)) == 4  # a new draw every trial


def test_window_holds_window_s_of_play_at_the_game_rate(config):
    """Eq. 2.1 at 300 Hz: a 2 s window is 600 run ticks, and rests do not count, so the
    first window closes 2 s after the first run starts (rest_s + 2 s into the session)."""
    cfg = dataclasses.replace(config, width0=0.5, width_min=0.5, grace_s=0.0)
    level = TunnelsLevel(cfg, control_hz=SPEC.control_hz)
    level.reset(0)
    law = make_laws(cfg, "training", None)["difficulty"]
    engine = AdaptationEngine(SPEC.channel_specs(cfg), {"difficulty": law})
    n_window = round(cfg.window_s * SPEC.control_hz)
    assert n_window == 600
    closed_at = None
    for i in range(int(round((cfg.rest_s + cfg.window_s + 0.5) / DT))):
        yd = level.yd
        s = Sample.make(level.t, (0.3, 0.4), (0, 0), (yd[0] + 0.02, yd[1] - 0.01))
        engine.update(level.step(s, NO_INPUT, engine.state, DT).perf, DT)
        if law.last and closed_at is None:
            closed_at = (i + 1) * DT
    assert law.last["n"] == n_window
    # ē_j = offset² for a constant offset (eq. 2.1)
    assert law.last["e_bar"] == pytest.approx((0.02**2, 0.01**2))
    # the rest (rest_s, its last tick starts the run), then 2 s of play
    assert closed_at == pytest.approx(cfg.rest_s + cfg.window_s, abs=1e-9)


def test_therapist_pin_overrides_the_law(rig):
    level, engine = rig
    engine.pin("assistance", (0.5, -0.25))
    _run(level, engine, 6.0, 0.05, np.random.default_rng(5))
    assert engine.state.assistance == (0.5, -0.25)
    assert level.gain == pytest.approx([0.5, -0.25])
    with pytest.raises(ValueError, match="outside"):
        engine.pin("assistance", (2.0, 0.0))


def test_evaluation_gain_is_resistive(config):
    """Eq. 2.7 with the source's resistive gain: χ2 stands for the error e0 + χ2·S on the
    augmentation side of eq. 2.4 (S = eval_gain_scale = 0.003 (N·m)²). By hand, with
    κ_m = 640, g_guide = 1, g_aug = 0.5 (m = 0.75, d = 0.25, ρ = 1/3):
    χ2 = 0.5: k_ff = 0.75·tanh(−640·0.003·0.5 − atanh(1/3)) + 0.25
                   = 0.75·tanh(−0.96 − 0.346574) + 0.25 = −0.397554; χ2 = 0 gives 0."""
    from adaptation.torque_tracking import mtanh
    from levels.tunnels import eval_params

    p = eval_params(config)
    assert mtanh(0.5, p) == pytest.approx(-0.397554, abs=1e-6)
    assert mtanh(0.0, p) == pytest.approx(0.0, abs=1e-12)
    # whichever direction training uses, evaluation never guides
    for cfg in (config, dataclasses.replace(config, direction="guide-when-struggling")):
        law = TorqueEvaluationLaw(eval_params(cfg), np.random.default_rng(3), n_joints=2)
        gains = []
        for _ in range(500):
            gains.extend(law.channels()["assistance"])
            law.reset()
        assert max(gains) <= 0.0 and min(gains) > -cfg.g_aug
        assert min(gains) < -0.45  # it spans the resistive range, not a constant


def test_derived_law_constants_golden(config):
    """The defaults of e0, κ_m, κ_t follow the derivation in docs/tunnels.md (D1-D3) from
    the calibration cohort (bench/tunnels_calibration.py --errors, n = 16): median window
    error 3.52·10⁻⁴ (N·m)², median sensitivity dē_j/dk_ff = −11.24·10⁻⁴ per unit gain.
    (D2) slope at e0 = κ_m·m·(1 − ρ²) = 640·0.75·8/9 = 426.67, loop gain 0.480 ≈ 1/2;
    (D3) t(e0) = 1 − exp(−3.3·600·3.5e-4) = 1 − exp(−0.693) = 0.49993 (600 ticks);
    evaluation: κ_m·eval_gain_scale = 640·0.003 = 1.92 as before, so k_ff(χ2 = 1) =
    0.75·tanh(−1.92 − atanh(1/3)) + 0.25 = −0.48405, the same resistive range."""
    from adaptation.torque_tracking import mtanh, visibility
    from levels.tunnels import eval_params, law_params

    p = law_params(config)
    assert config.e0 == 3.5e-4 and mtanh(config.e0, p) == pytest.approx(0.0, abs=1e-12)
    h = 1e-7
    slope = (mtanh(config.e0 - h, p) - mtanh(config.e0 + h, p)) / (2 * h)
    assert slope == pytest.approx(426.667, rel=1e-4)
    assert slope * 11.24e-4 == pytest.approx(0.480, abs=1e-3)
    n = round(config.window_s * SPEC.control_hz)
    assert visibility(n * config.e0, config.k_t, config.kappa_t) == pytest.approx(0.499926, 1e-5)
    assert mtanh(1.0, eval_params(config)) == pytest.approx(-0.48405, abs=1e-5)


def test_players_sit_on_both_sides_of_the_crossing_not_at_a_bound(config):
    """With e0 at the calibration cohort's median window error and a loop gain of 1/2, a
    weaker player than the median trains in error augmentation and a stronger one in
    guidance (the source's direction), neither locked at a bound; the weaker one's
    cursor stays brighter."""
    from game.runtime.build import build_session
    from game.runtime.options import SessionOptions

    def trace(skill):
        opts = SessionOptions(
            game="tunnels", player=f"virtual:skill={skill}", seconds=90.0, seed=1, record=False
        )
        session = build_session(opts)
        rows = []
        while not session.done:
            session.tick()
            if session.t > 20.0 and session.ticks % SPEC.control_hz == 0:
                st = session.engine.state
                rows.append((*st.assistance, *st.transparency))
        return np.array(rows)

    weak, strong = trace(0.2), trace(0.5)
    assert np.median(weak[:, :2]) < 0.0 < np.median(strong[:, :2])
    for tr in (weak, strong):
        assert tr[:, :2].min() > -0.9 * config.g_aug and tr[:, :2].max() < 0.9 * config.g_guide
    assert np.median(weak[:, 2:]) > np.median(strong[:, 2:])


def test_evaluation_trials_end_at_a_wall_not_at_the_cap(config):
    """The cap (trial_max_s) is a safety net. A trained player after 15 min of
    practice loses an evaluation trial to a wall (the tunnel is at its narrowest after
    (w0 − w_min)/n = 65 s), long before the cap; its outcome is survival / trial_max_s."""
    from game.runtime.build import build_session, run_session
    from game.runtime.options import SessionOptions

    opts = SessionOptions(
        game="tunnels",
        protocol="evaluation",
        seed=2,
        record=False,
        player="virtual:skill=0.86",  # the trained player (15 min of practice at 0.8)
        overrides={"eval_trials": "1"},
    )
    (trial,) = run_session(build_session(opts))["metrics"]["run_log"]
    assert trial["reason"] == "wall"
    # a long trial (the tunnel narrows for 65 s), far below the cap
    assert 20.0 < trial["survival_s"] < 0.5 * config.trial_max_s
