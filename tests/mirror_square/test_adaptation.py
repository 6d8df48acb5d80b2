"""Adaptation wiring with the virtual pair: BLS and fixed-step against unassisted.

Short headless trials (30-40 simulated s, well under a second of CPU each).
"""

from __future__ import annotations

import math
from dataclasses import replace
from functools import cache

import numpy as np
import pytest
from ms_runs import run_trial

from adaptation.damping import DampingLaw
from adaptation.engine import Performance
from adaptation.state import AdaptState
from levels.mirror_square.config import MirrorSquareConfig
from levels.mirror_square.laws import make_laws, sweep_values

SECONDS = 40.0
PAIR = {"impairment": "0.65"}


@cache
def _trial(condition: str, seed: int = 3):
    cfg = MirrorSquareConfig(condition=condition, duration_s=SECONDS)
    return run_trial(cfg, player=PAIR, seed=seed)


def test_make_laws_per_condition() -> None:
    rng = np.random.default_rng(0)
    cfg = MirrorSquareConfig()
    assert make_laws(replace(cfg, condition="unassisted"), "training", rng) == {}
    fixed = make_laws(replace(cfg, condition="fixed-step"), "training", rng)["damping"]
    bls = make_laws(replace(cfg, condition="bls"), "training", rng)["damping"]
    assert isinstance(fixed, DampingLaw) and fixed.method == "fixed-step"
    assert isinstance(bls, DampingLaw) and bls.method == "bls" and bls.model is not None
    sweep = make_laws(replace(cfg, condition="sweep"), "training", rng)["damping"]
    assert sweep is not None


def test_both_adaptive_conditions_lower_the_mean_dissimilarity() -> None:
    base = _trial("unassisted").metrics
    for cond in ("fixed-step", "bls"):
        m = _trial(cond).metrics
        assert m["dissimilarity_mean"] < base["dissimilarity_mean"], cond
        # the weak impaired hand needs less damping to keep up
        assert m["damping_impaired"] < base["damping_impaired"], cond
    assert base["damping_impaired"] == MirrorSquareConfig().impaired_damping


def test_adjustment_delay_bls_vs_fixed_step(capsys: pytest.CaptureFixture[str]) -> None:
    cfg = MirrorSquareConfig()
    figures = {}
    for cond in ("fixed-step", "bls"):
        trial = _trial(cond)
        m = trial.metrics
        figures[cond] = (m["adjustment_delay_s"], m["damping_settle_s"], m["damping_impaired"])
        delay = m["adjustment_delay_s"]
        # physically guaranteed: within the trial, or None (no drop beyond the noise)
        assert (delay is None) == (not m["adjustment_measurable"])
        assert delay is None or 0.0 <= delay <= SECONDS
        # every window's damping change is saturated at dk_limit (eq. 4.3), so reaching the
        # final damping took at least |Δk| / dk_limit windows
        ks = [w["k_impaired"] for w in trial.level.windows]
        steps = np.abs(np.diff(ks))
        assert steps.max() <= cfg.dk_limit + 1e-12
        need = abs(ks[0] - min(ks)) / cfg.dk_limit
        first_min = int(np.argmin(ks))
        assert first_min >= math.floor(need)
        if cond == "fixed-step":
            # the fixed-step rule is a vote: at most one Δk' per window (eq. 4.2)
            assert steps.max() <= cfg.fixed_step + 1e-12
    with capsys.disabled():
        for cond, (d, settle, k) in figures.items():
            print(
                f"\n[mirror-square] {cond}, one {SECONDS:g} s trial (medians over seeds and "
                f"longer trials: bench/mirror_square.py): adjustment delay "
                f"{'none measurable' if d is None else f'{d:.1f} s'}, damping "
                f"settles {settle:.1f} s, final K_I {k:.4f} N·s/mm"
            )


def test_every_damping_change_goes_through_the_safety_wrapper() -> None:
    from devices.base import unwrap
    from game.runtime.build import headless_session

    cfg = MirrorSquareConfig(condition="bls", duration_s=SECONDS)
    session = headless_session("mirror-square", cfg, player=PAIR, seed=3)
    while not session.done:
        session.tick()
    inner = unwrap(session.device)
    assert session.device.counters["commands"] == session.ticks  # one per tick, each checked
    k_i = session.level.k_impaired
    assert k_i != cfg.impaired_damping  # the law did move it
    assert inner.damping[2:] == (k_i, k_i)
    assert inner.damping[:2] == (session.level.k_healthy,) * 2
    session.finish()
    assert session.device.counters["commands"] == session.ticks + 1  # and the final safe one


def test_determinism_under_a_seed() -> None:
    cfg = MirrorSquareConfig(condition="bls", duration_s=8.0)
    a = run_trial(cfg, player=PAIR, seed=11)
    b = run_trial(cfg, player=PAIR, seed=11)
    c = run_trial(cfg, player=PAIR, seed=12)
    assert a.level.windows == b.level.windows
    assert np.array_equal(np.frombuffer(a.level.speeds_i), np.frombuffer(b.level.speeds_i))
    assert a.metrics["dissimilarity_mean"] == b.metrics["dissimilarity_mean"]
    assert not np.array_equal(np.frombuffer(a.level.speeds_i), np.frombuffer(c.level.speeds_i))


def test_sweep_law_schedule() -> None:
    cfg = MirrorSquareConfig(condition="sweep", sweep_step=0.002, sweep_hold_s=2.0)
    sched = sweep_values(cfg)
    assert sched[0] == pytest.approx(0.001) and sched[-1] == pytest.approx(0.015)
    assert len(sched) == 8
    full = sweep_values(MirrorSquareConfig())
    assert len(full) == 71 and np.allclose(np.diff(full), 0.0002)
    law = make_laws(cfg, "training", np.random.default_rng(0))["damping"]
    state = AdaptState(damping=(0.008, 0.008))
    perf = Performance(signals={"speed_healthy": 100.0, "speed_impaired": 80.0})
    seen = []
    for _ in range(round(16.0 * 240)):
        out = law.update(state, perf, 1 / 240)
        if out:
            state = state.with_channel("damping", out["damping"])
            seen.append(out["damping"][1])
    assert seen == pytest.approx(list(sched))
    assert state.damping[0] == 0.008  # healthy untouched


def test_decay_fires_once_the_sides_match() -> None:
    """Eq. 4.4 on the game's scale: with L_th = 0.5 the decay fires in a good
    share of the windows of two sides that move alike (impairment 0 at the healthy damping;
    their median L is about 0.5 by construction of L_th) and hardly ever for a mismatched
    pair (impairment 0.6, whose L rarely falls below 1). The old L_th = 0.015 never fired
    for the mismatched pair and only in a few windows of the matched one."""

    def fired(imp: str, threshold: float) -> float:
        cfg = MirrorSquareConfig(condition="fixed-step", duration_s=30.0, threshold=threshold)
        laws = make_laws(cfg, "training", np.random.default_rng(0))
        run_trial(cfg, player={"impairment": imp}, seed=4, laws=laws)
        got = [h["decayed"] for h in laws["damping"].history if "decayed" in h]
        assert len(got) >= 25
        return float(np.mean(got))

    matched = fired("0.0", 0.5)
    assert matched > 0.25
    assert fired("0.6", 0.5) < 0.1
    assert fired("0.0", 0.015) < 0.5 * matched
    assert fired("0.6", 0.015) == 0.0
