"""The emg-trigger virtual player: muscle activations for the cues, with reaction
time and errors that learn from what the player experiences.

The player sees the level's observation (``target`` the class asked for now:
0 rest, 1 flex, 2 extend; ``cue_id`` which cue or prompt it is; ``outcome_id``
and ``outcome`` the last judged cue: ``correct``, ``missed``, ``false`` or
``wrong``) and returns the activations (flexor, extensor) in [0, 1]:

(V1) per new cue it draws a reaction time RT ~ N(rt(s), 0.2 rt(s)) clipped to
     [0.08, 1.5] s and, for a flex/extend cue, with probability p_miss(s) does
     nothing and with p_wrong(s) contracts the other muscle group; during a
     rest cue it makes a spurious contraction with probability p_false(s) at a
     uniform time in the cue.
(V2) the activation rises and falls with a first-order lag of τ_a = 60 ms
     (muscle activation dynamics) to a level drawn per contraction from
     U(0.45, 0.9), and is held until the cue ends.
(V3) skill s ∈ [0, 1] is :class:`levels.human.MotorLearner`'s internal model
     (docs/virtual-subjects.md): rt(s) = 0.45 − 0.2 s, p_miss = p_wrong =
     0.15 (1 − s), p_false = 0.12 (1 − s).
(V4) each judged cue is one trial: the experienced error is 1 for a miss, a
     wrong or a false trigger, and RT / hold for a correct one (late is
     nearly missed); the learner updates from it (H1–H3). Over the gap
     ``rest_h`` hours before the session it forgets (H5).

Deterministic under the rng of :meth:`reset`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from levels.human.learning import LearnerParams, MotorLearner

STATE_KIND = "emg-trigger-player"
TAU_ACTIVATION_S = 0.06
LEARNER_OPTIONS = ("a_fast", "b_fast", "a_slow", "b_slow", "effort_weight", "tau_slow_h")
PLAYER_OPTIONS = ("skill", "rest_h", *LEARNER_OPTIONS)


class VirtualEmgPlayer:
    """Module docstring. ``skill`` the initial internal model (0..1); ``rest_h`` the gap, h."""

    def __init__(
        self, skill: float = 0.5, rest_h: float = 0.0, learner: LearnerParams | None = None
    ) -> None:
        self.learner = MotorLearner(learner, initial=float(skill))
        self.rest_h = float(rest_h)
        self.reset(np.random.default_rng(0))

    def reset(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self._rested = False
        self._cue_id: int | None = None
        self._outcome_id = 0
        self._plan: tuple[float, int, float] | None = None  # (start s, class, level)
        self._age = 0.0
        self._a = [0.0, 0.0]
        self._k_dt = 0.0  # the tick length of the activation factor _k (V2)
        self._k = 0.0
        self.trials = 0

    # -- persistence ------------------------------------------------------------
    def persistent_state(self) -> dict:
        # current_skill: what the study runner reports as the subject's latent skill
        return {"kind": STATE_KIND, "learner": self.learner.to_dict(), "current_skill": self.skill}

    def restore_state(self, data: Mapping[str, Any]) -> None:
        """Continue a subject from its stored learner; a bad state is ignored."""
        if not isinstance(data, Mapping) or data.get("kind") != STATE_KIND:
            return
        try:
            self.learner.restore(data["learner"])
        except (KeyError, ValueError, TypeError):
            return

    # -- behaviour ------------------------------------------------------------
    @property
    def skill(self) -> float:
        return self.learner.skill

    def rates(self) -> dict[str, float]:
        """(V3): mean reaction time (s) and error probabilities at the current skill."""
        s = self.skill
        return {
            "rt_s": 0.45 - 0.2 * s,
            "p_miss": 0.15 * (1.0 - s),
            "p_wrong": 0.15 * (1.0 - s),
            "p_false": 0.12 * (1.0 - s),
        }

    def _new_cue(self, target: int, hold_s: float) -> None:
        r = self.rates()
        rng = self._rng
        draws = rng.random(3)
        rt = float(np.clip(r["rt_s"] * (1.0 + 0.2 * rng.standard_normal()), 0.08, 1.5))
        level = float(rng.uniform(0.45, 0.9))
        if target in (1, 2):
            if draws[0] < r["p_miss"]:
                self._plan = None
            else:
                cls = (3 - target) if draws[1] < r["p_wrong"] else target
                self._plan = (rt, cls, level)
        elif draws[2] < r["p_false"] and hold_s > 0.2:
            self._plan = (float(rng.uniform(0.0, hold_s)), int(rng.integers(1, 3)), level)
        else:
            self._plan = None

    def _learn(self, outcome: str, latency_s: float, hold_s: float) -> None:
        if outcome == "correct":
            err = min(1.0, max(0.0, latency_s / max(hold_s, 1e-3)))
        elif outcome in ("missed", "false", "wrong"):
            err = 1.0
        else:
            return
        self.learner.experience(error=err)
        self.trials += 1

    def act(self, observation: Mapping[str, Any], dt: float) -> np.ndarray:
        """Activations (flexor, extensor) in [0, 1] for this tick."""
        if not self._rested:
            self._rested = True
            if self.rest_h > 0.0:
                self.learner.rest(self.rest_h)
        target = int(observation.get("target", 0))
        cue_id = int(observation.get("cue_id", 0))
        hold = float(observation.get("hold_s", 1.0))
        outcome_id = int(observation.get("outcome_id", 0))
        if outcome_id != self._outcome_id:
            self._outcome_id = outcome_id
            self._learn(
                str(observation.get("outcome", "")),
                float(observation.get("outcome_latency_s", math.nan)),
                hold,
            )
        if cue_id != self._cue_id:
            self._cue_id = cue_id
            self._age = 0.0
            self._new_cue(target, hold)
        else:
            self._age += dt
        w0 = w1 = 0.0
        plan = self._plan
        if plan is not None and self._age >= plan[0]:
            if plan[1] == 1:
                w0 = plan[2]
            else:
                w1 = plan[2]
            if target == 0 and self._age > plan[0] + 0.4:  # a spurious twitch is short
                self._plan = None
        if dt != self._k_dt:  # the same tick length every tick: its factor once
            self._k_dt = dt
            self._k = 1.0 - math.exp(-dt / TAU_ACTIVATION_S)  # (V2)
        k = self._k
        a0, a1 = self._a
        self._a = a = [a0 + k * (w0 - a0), a1 + k * (w1 - a1)]
        return np.array(a)


def _number(key: str, raw: str, lo: float, hi: float) -> float:
    try:
        v = float(raw)
    except (TypeError, ValueError):
        raise ValueError(f"virtual player: {key}={raw!r} is not a number") from None
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ValueError(f"virtual player: {key}={v:g} is outside [{lo:g}, {hi:g}]")
    return v


def make_player(config: Any, options: Mapping[str, str]) -> VirtualEmgPlayer:
    """``--player virtual:skill=0.5,rest_h=18,b_slow=0.004,...`` (module docstring)."""
    unknown = sorted(set(options) - set(PLAYER_OPTIONS))
    if unknown:
        raise ValueError(
            f"virtual player: unknown option(s) {', '.join(unknown)}; "
            f"options: {', '.join(PLAYER_OPTIONS)}"
        )
    skill = _number("skill", options.get("skill", "0.5"), 0.0, 1.0)
    rest_h = _number("rest_h", options.get("rest_h", "0"), 0.0, 1e6)
    lp = {k: _number(k, options[k], -1e9, 1e9) for k in LEARNER_OPTIONS if k in options}
    return VirtualEmgPlayer(skill=skill, rest_h=rest_h, learner=LearnerParams(**lp))
