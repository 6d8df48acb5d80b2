"""Calibration quality control: a prompt the subject did not follow is asked again, and
windows that do not show what was prompted stay out of the training set.

A subject who misses a prompt (or twitches during a rest prompt) would otherwise
label rest windows as a contraction; the decoder then reads rest as that class and
the game fills with false triggers.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_game import FAST, run

from levels.emg_trigger.config import EmgTriggerConfig
from levels.emg_trigger.model import ACTIVE_RATIO, EmgTriggerLevel, _amplitude


class PromptFollower:
    """Follows every calibration prompt and cue at 60 % activation, except the prompts
    listed in ``skip`` ((class, attempt) pairs, attempts counted from 1 per class) and
    those in ``wrong`` (contracts the other muscle)."""

    def __init__(self, skip=(), wrong=()):
        self.skip, self.wrong = set(skip), set(wrong)
        self._cue, self._attempt, self._plan = None, {}, 0

    def reset(self, rng) -> None:
        pass

    def act(self, obs, dt):
        if obs["cue_id"] != self._cue:
            self._cue = obs["cue_id"]
            target = int(obs["target"])
            if obs["phase"] == "calibration" and target in (1, 2):
                n = self._attempt[target] = self._attempt.get(target, 0) + 1
                self._plan = (
                    0
                    if (target, n) in self.skip
                    else (3 - target if (target, n) in self.wrong else target)
                )
            else:
                self._plan = target
        a = np.zeros(2)
        if self._plan in (1, 2) and int(obs["target"]) != 0:
            a[self._plan - 1] = 0.6
        return a


def _calibrate(player, **changes):
    cfg = EmgTriggerConfig(**{**FAST, "cues": 3, **changes})
    n_prompts = 2 * 3 * cfg.calib_reps + 8  # room for repeats
    seconds = n_prompts * (cfg.calib_hold_s + cfg.calib_countdown_s) / 2 + 5.0
    level, _, events = run(cfg, seed=3, seconds=seconds, player=player)
    return level, events


def test_a_missed_prompt_is_asked_again_and_its_windows_are_not_trained_on():
    level, events = _calibrate(PromptFollower(skip={(2, 1)}))
    repeats = [e.data for e in events if e.kind == "calibration_repeat"]
    assert repeats == [{"t": repeats[0]["t"], "class": "extend", "rep": 1, "active": 0}]
    assert level.trained and "calibration_end" in [e.kind for e in events]
    assert level.notice is None  # the repeat's notice goes once the prompt is done
    steps = [s for s in level._calib_steps if s[0] == "hold"]
    assert steps.count(("hold", 2, 1)) == 2 and len(steps) == 3 * 2 + 1
    # the missed attempt's windows (rest-like) are out of the extend class: what is kept
    # of it is exactly its active windows
    amp, y = np.asarray(level._calib_amp), np.asarray(level._calib_y)
    active = amp >= ACTIVE_RATIO * np.median(amp[y == 0])
    _, kept_y = level._calibration_windows([])
    assert (kept_y == 2).sum() == int((active & (y == 2)).sum()) < (y == 2).sum()
    assert (kept_y == 0).sum() == int((~active & (y == 0)).sum())


def test_a_prompt_missed_every_time_is_taken_after_two_repeats():
    level, events = _calibrate(PromptFollower(skip={(1, 1), (1, 2), (1, 3)}))
    repeats = [e.data["rep"] for e in events if e.kind == "calibration_repeat"]
    assert repeats == [1, 1]  # two repeats of flex rep 1, then the calibration goes on
    assert level.trained  # flex rep 2 was followed


def test_a_wrong_muscle_prompt_is_dropped_from_the_training_set():
    level, events = _calibrate(PromptFollower(wrong={(1, 2)}))
    assert [e.data["class"] for e in events if e.kind == "calibration_prompt_dropped"] == ["flex"]
    assert level.trained
    steps = np.asarray(level._calib_step)
    y = np.asarray(level._calib_y)
    wrong_step = [i for i, s in enumerate(level._calib_steps) if s == ("hold", 1, 2)][0]
    _, kept_y = level._calibration_windows([])
    # every flex window kept comes from the followed prompt: as many as it gave (all active)
    assert 0 < (kept_y == 1).sum() <= ((y == 1) & (steps != wrong_step)).sum()


def test_calibration_quality_control_cuts_false_triggers(monkeypatch):
    """A subject who missed the first extend prompt, then plays every cue exactly: with
    the quality control the game makes fewer false triggers than with every window
    trained on (the comparison could come out either way)."""
    cfg = EmgTriggerConfig(**FAST)
    gated, _, _ = run(cfg, seed=5, seconds=90.0, player=PromptFollower(skip={(2, 1)}))
    monkeypatch.setattr(EmgTriggerLevel, "_check_prompt", lambda self, *a: None)
    monkeypatch.setattr(
        EmgTriggerLevel,
        "_calibration_windows",
        lambda self, ev: (np.vstack(self._calib_X), np.asarray(self._calib_y)),
    )
    ungated, _, _ = run(cfg, seed=5, seconds=90.0, player=PromptFollower(skip={(2, 1)}))
    g, u = gated.metrics(), ungated.metrics()
    assert g["cues"] == u["cues"] == cfg.cues
    assert g["false_triggers"] < u["false_triggers"], (g, u)
    assert g["correct"] >= u["correct"] - 1, (g, u)


@settings(max_examples=60, deadline=None)
@given(
    rows=st.integers(2, 150),
    channels=st.integers(1, 12),
    scale=st.floats(1e-3, 1e4),
    offset=st.floats(-200.0, 200.0),
    seed=st.integers(0, 2**31),
)
def test_amplitude_is_the_numpy_rms_about_the_mean_bit_for_bit(
    rows: int, channels: int, scale: float, offset: float, seed: int
) -> None:
    # the activity measure skips np.mean's Python layer: the same reductions and
    # divisions, so every calibration threshold sees the same floats as before
    x = np.random.default_rng(seed).standard_normal((rows, channels)) * scale + offset
    ref = float(np.sqrt(np.mean(np.square(x - x.mean(axis=0)))))
    assert _amplitude(x) == ref
    by_hand = math.sqrt(((x - x.sum(axis=0) / rows) ** 2).sum() / x.size)
    assert _amplitude(x) == pytest.approx(by_hand, rel=1e-12)
