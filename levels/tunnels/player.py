"""Virtual player for tunnels: a human-like torque tracker (docs/tunnels.md, "Virtual player").

The player outputs the subject's effort e_j (N·m, device.py's convention) and
acts only through the simulated physics: what it sees is the desired torque
y_d (the tunnel, including the part ahead), the measured torque y (the
cursor, as visible as the transparency channel lets it be) and the
assistance gain it feels through the exoskeleton.

Per joint, every tick of ``dt`` s (P1–P5):

(P1) perception: (y_d, y) reach the controller after a reaction delay τ_r;
     the feedback acts on the error with weight 0.25 + 0.75·visibility
     (proprioception keeps a quarter of the online correction when the
     cursor is hidden) and with perception noise growing as visibility falls.
(P2) feed-forward: m_j · y_d(t − τ_r + h), h = (0.5 + 0.5 s)·(τ_r + τ_a): the
     tunnel is seen late and the part ahead is anticipated, better with skill.
(P3) feedback: PI on the delayed perceived error, gains growing with skill.
(P4) motor noise: AR(1) (corner ≈ 2 Hz), σ = (σ0 + c·|u|)·n_b, where n_b >= 1
     is the challenge-point breakdown of the last trial (levels/human, H3).
(P5) limited bandwidth: first-order muscle activation, time constant τ_a;
     output clipped to the player's strength (times an impairment's force limit).

Learning (P6) comes from what the player experiences, through the shared
motor-learning model (levels/human/learning.py, H1–H5). Every 2 s of a run
(a trial; rests teach nothing) the errors of that trial, as they happened
(y_d − y at full size whatever the cursor's visibility: the subject knows its
error from the cursor, from its force sense and from where the walls end its
runs), update

- the internal model of each joint's amplitude, m_j = m0 + x_j with the
  prior m0 = 0.6 + 0.4·s0 and x_j a two-rate learner per joint adapting to
  the signed amplitude error Σ (y_d − y)·sgn(y_d) / Σ|y_d|: the effort. Under
  guidance the robot's torque adds to the subject's, the cursor overshoots
  and the effort falls (slacking); a resistance (g < 0) raises it;
- the skill s = s0 + (1 − s0)·clip(x_s, 0, 1) (the timing and shape of the
  movement and the feedback controller: the anticipation, the PI gains and
  the noise), x_s a two-rate learner driven by the subject's own share of
  the error, RMS e_own over RMS y_d with
  e_own = (1 − g)·y_d − (1 − g⁺)·(y − g·y_d): y − g·y_d is the torque the
  subject made itself; guidance (g > 0) takes a share g of its own error
  off it (H2), so full guidance leaves nothing to learn however much the
  unslacked effort overshoots; a resistance (g < 0) leaves the whole task
  error, the cursor falling short of a raised demand.

Both learners take the trial's mean gain g and cursor visibility v, and
learn from (1 − k_fb·v) of the error (H2's reliance): a bright cursor lets
the PI feedback correct online (P1, P3), which lowers the error during
training and leaves less to learn, and the subject leaves a share k_fb·v of
the rest to the display instead of learning it, so training with the cursor
does worse once it is hidden (the guidance hypothesis). s0 is what the
subject brings (it does not fade); what the learners hold is what this task
taught, and that is what forgets. Between
sessions the learners forget over the gap ``rest_h`` hours (H5). τ_r and τ_a
are set from s at the start of a session.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from levels.human.impairment import Impairment
from levels.human.learning import LearnerParams, MotorLearner
from levels.tunnels import kernels as K

_player_act = K.player_act

TRIAL_S = 2.0  # s of a run per learning trial (about one movement of the pattern)
_NO_GAIN = (0.0, 0.0)
PROPRIOCEPTION = 0.25  # weight of the online correction with the cursor hidden (P1)
LEARNER_OPTIONS = (
    "a_fast",
    "b_fast",
    "a_slow",
    "b_slow",
    "feedback_gain",
    "effort_weight",
    "tau_slow_h",
)
IMPAIRMENT_OPTIONS = ("force_limit", "noise", "slowness")


class TorqueTrackerPlayer:
    """The virtual player (a :class:`~levels.base.Player`), see module docstring.

    Args:
        skill: s0, the skill a new subject starts with, [0, 1].
        strength: largest effort, N·m.
        rest_h: hours since the subject's previous session (H5), >= 0.
        learner: the two-rate parameters (drawn per subject by a study).
        impairment: force limit, extra noise and slowness (levels/human/impairment.py);
            spasticity is left out: the task is isometric, the finger barely moves.
    """

    def __init__(
        self,
        skill: float = 0.5,
        strength: float = 0.3,
        rest_h: float = 0.0,
        learner: LearnerParams | None = None,
        impairment: Impairment | None = None,
    ) -> None:
        self.skill0 = _check(skill, "skill", 0.0, 1.0)
        self.strength = _check(strength, "strength", 0.01, 5.0)
        self.rest_h = _check(rest_h, "rest_h", 0.0, 1e6)
        self.params = learner or LearnerParams()
        self.impairment = impairment or Impairment()
        self.amp = [MotorLearner(self.params) for _ in range(2)]
        self.skill_model = MotorLearner(self.params)
        self.practice_min = 0.0
        self._rested = False
        self._rng = np.random.default_rng(0)
        self.reset(self._rng)

    # -- persistence --------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The state stored with the subject, plus ``current_skill`` (s, read only)."""
        return {
            "skill": self.skill0,
            "practice_min": self.practice_min,
            "current_skill": self._skill(),
            "learners": {
                "skill": self.skill_model.to_dict(),
                "amplitude": [a.to_dict() for a in self.amp],
            },
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], **kwargs: Any) -> TorqueTrackerPlayer:
        p = cls(**kwargs)
        p.restore_state(data)
        return p

    def persistent_state(self) -> dict[str, Any]:
        # a session's learning is kept with the rest it had before it (H5 applied once)
        return self.to_dict()

    def restore_state(self, data: Mapping[str, Any]) -> None:
        """Take a stored state (``learners``, ``skill``, ``practice_min``); others ignored.

        The learners keep this player's parameters (a study draws them per
        subject and passes them again each session). A state stored before
        the learning model (``skill`` and ``practice_min`` only) keeps its
        skill as s0 with nothing learned yet. A damaged entry raises ValueError.
        """
        if "skill" in data:
            self.skill0 = _check(data["skill"], "skill", 0.0, 1.0)
        if "practice_min" in data:
            self.practice_min = _check(data["practice_min"], "practice_min", 0.0, 1e7)
        learners = data.get("learners")
        if isinstance(learners, Mapping):
            self.skill_model.restore({**learners["skill"], "params": self.params.to_dict()})
            for a, d in zip(self.amp, learners["amplitude"], strict=True):
                a.restore({**d, "params": self.params.to_dict()})
        else:
            self.skill_model = MotorLearner(self.params)
            self.amp = [MotorLearner(self.params) for _ in range(2)]
        self._derive()

    # -- session --------------------------------------------------------------
    def _skill(self) -> float:
        """s = s0 + (1 − s0)·clip(x_s, 0, 1) (P6)."""
        return self.skill0 + (1.0 - self.skill0) * self.skill_model.skill

    def _amplitude(self, j: int) -> float:
        """m_j = m0 + x_j (P6), clipped to [-0.5, 2.5]."""
        m = 0.6 + 0.4 * self.skill0 + self.amp[j].u
        return 2.5 if m > 2.5 else (-0.5 if m < -0.5 else m)

    def _derive(self) -> None:
        """τ_r, τ_a from s at session start; the rest follows s during the session."""
        s = self._skill()
        self.skill = s
        self.delay_s = 0.30 - 0.15 * s
        self.tau_a = self.impairment.time_constant(0.12 - 0.07 * s)
        self._gains(s)
        self.m = [self._amplitude(0), self._amplitude(1)]
        self._lim = self.impairment.force_limit * self.strength
        self._packed = False

    def _gains(self, s: float) -> None:
        # the loop has the reaction delay in it: kp < 1 keeps it stable, and the
        # integrator only trims the slow drift of the held torque (a fast one, ki·τ_r
        # near 1, rings at the pattern's 0.5 Hz and made a visible cursor track worse
        # than a hidden one)
        self.kp = 0.3 + 0.6 * s
        self.ki = 0.15 + 0.25 * s
        self.sigma0 = 0.006 - 0.005 * s
        self.sigma_sd = 0.15 - 0.11 * s + self.impairment.noise
        self.anticipation = 0.5 + 0.5 * s  # even novices anticipate a rhythm partly

    def reset(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self._derive()
        self._buf: np.ndarray | None = None
        self._buf_n = 0
        self._bi = 0
        self._dt = 0.0
        # PI integrators, AR(1) noise and activations per joint (kernels.PS_*)
        self._st = np.zeros(K.P_STATE)
        self._kv = np.zeros(K.P_CONST)
        self._nz = np.empty(0)
        self._nz_n = 0
        self._ni = 0
        self._breakdown = 1.0
        self._packed = False
        # run time, Σ e·sgn(y_d) and Σ|y_d| per joint, Σ e_own², Σ y_d², Σ g and Σ v per
        # joint, ticks (P6)
        self._trial = np.zeros(12)
        self.trials = 0

    def _start(self) -> None:
        """First tick: forget over the gap since the last session (H5), then set up."""
        self._rested = True
        if self.rest_h > 0.0:
            for learner in (self.skill_model, *self.amp):
                learner.rest(self.rest_h)
            self._derive()

    def act(self, observation: Mapping[str, Any], dt: float) -> np.ndarray:
        """Effort per joint, N·m, for this tick (P1–P5); learning per trial (P6).

        The per-tick arithmetic is :func:`levels.tunnels.kernels.player_act`
        (compiled); this method gathers what the player sees and learns when a
        trial is complete.
        """
        if not self._rested:
            self._start()
        yd = observation["yd"]
        y = observation["y"]
        vis = observation["visibility"]
        vis0 = vis[0]
        vis1 = vis[1] if len(vis) > 1 else vis0
        if self._buf is None or self._dt != dt:
            self._setup(dt, yd, y)
        if not self._packed:
            self._pack()
        ni = self._ni
        if ni + 4 > self._nz_n:
            self._nz = self._rng.standard_normal(4096)
            self._nz_n = 4096
            ni = 0
        self._ni = ni + 4
        bi = self._bi
        self._bi = 0 if bi + 1 == self._buf_n else bi + 1
        # (P2) the tunnel is seen τ_r late; anticipation looks ahead of that
        target = observation["preview"](self._horizon)
        in_run = observation.get("in_run", True)
        if in_run:
            g0, g1 = observation.get("assistance", _NO_GAIN)
        else:
            g0 = g1 = 0.0
        out = np.empty(2)
        if _player_act(
            self._kv, self._st, self._buf, bi, self._nz, ni, self._trial, out,
            yd[0], yd[1], y[0], y[1], vis0, vis1, target[0], target[1],
            bool(in_run), g0, g1, dt, TRIAL_S,
        ):  # fmt: skip
            self._learn()
        self.practice_min += dt / 60.0
        return out

    @property
    def integ(self) -> list[float]:
        """The PI integrators per joint, N·m (P3)."""
        return self._st[K.PS_I0 : K.PS_I1 + 1].tolist()

    @property
    def noise(self) -> list[float]:
        """The AR(1) motor noise per joint, N·m (P4)."""
        return self._st[K.PS_N0 : K.PS_N1 + 1].tolist()

    @property
    def u(self) -> list[float]:
        """The activation (effort) per joint, N·m (P5)."""
        return self._st[K.PS_U0 : K.PS_U1 + 1].tolist()

    def _pack(self) -> None:
        """The constants of :func:`~levels.tunnels.kernels.player_act` (slots ``P_*``)."""
        an, sn, aa, ki_dt, kp = self._k
        kv = self._kv
        kv[K.P_AN], kv[K.P_SN], kv[K.P_AA], kv[K.P_KI_DT], kv[K.P_KP] = an, sn, aa, ki_dt, kp
        kv[K.P_LIM] = self._lim
        kv[K.P_SIGMA0] = self.sigma0
        kv[K.P_SIGMA_SD] = self.sigma_sd
        kv[K.P_BREAKDOWN] = self._breakdown
        kv[K.P_M0], kv[K.P_M1] = self.m
        kv[K.P_WP] = PROPRIOCEPTION
        self._packed = True

    def _learn(self) -> None:
        """(P6): one trial's errors update the learners (levels/human, H1–H4)."""
        tr = self._trial.tolist()
        n = tr[11]
        for j, learner in enumerate(self.amp):
            if tr[3 + j] > 1e-12:
                learner.experience(
                    error=tr[1 + j] / tr[3 + j],
                    assistance=max(-5.0, min(1.0, tr[7 + j] / n)),
                    visibility=tr[9 + j] / n,
                )
        if tr[6] > 1e-12:
            trial = self.skill_model.experience(
                error=math.sqrt(tr[5] / tr[6]),
                assistance=max(-5.0, min(1.0, 0.5 * (tr[7] + tr[8]) / n)),
                visibility=0.5 * (tr[9] + tr[10]) / n,
            )
            self._breakdown = trial.noise_scale
        s = self._skill()
        self.skill = s
        self._gains(s)
        self.m[0], self.m[1] = self._amplitude(0), self._amplitude(1)
        self._k = (*self._k[:3], self.ki * self._dt, self.kp)
        self._horizon = self.anticipation * (self.delay_s + self.tau_a) - self.delay_s
        self._trial[:] = 0.0
        self.trials += 1
        self._packed = False

    def _setup(self, dt: float, yd, y) -> None:
        n = max(1, round(self.delay_s / dt))
        self._buf = np.empty((n, 4))
        self._buf[:] = (yd[0], yd[1], y[0], y[1])
        self._buf_n = n
        self._bi = 0
        self._dt = dt
        tau_n = 0.08  # s, motor-noise correlation time (corner ≈ 2 Hz)
        an = dt / tau_n
        self._k = (an, math.sqrt(2.0 * an), dt / self.tau_a, self.ki * dt, self.kp)
        self._horizon = self.anticipation * (self.delay_s + self.tau_a) - self.delay_s
        self._packed = False


def _check(value: Any, name: str, lo: float, hi: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"virtual player: {name}={value!r} is not a number") from None
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ValueError(f"virtual player: {name}={v:g} is outside [{lo:g}, {hi:g}]")
    return v


PLAYER_OPTIONS = ("skill", "strength", "rest_h", *LEARNER_OPTIONS, *IMPAIRMENT_OPTIONS)


def make_player(config: Any, options: Mapping[str, str]) -> TorqueTrackerPlayer:
    """``--player virtual:skill=0.3,strength=0.3,rest_h=18,b_slow=0.004,force_limit=0.6,...``.

    Learner options (``a_fast``, ``b_fast``, ``a_slow``, ``b_slow``,
    ``effort_weight``, ``tau_slow_h``) and impairment options
    (``force_limit``, ``noise``, ``slowness``) are checked by their models.
    """
    unknown = sorted(set(options) - set(PLAYER_OPTIONS))
    if unknown:
        raise ValueError(
            f"virtual player: unknown option(s) {', '.join(unknown)}; "
            f"options: {', '.join(PLAYER_OPTIONS)}"
        )
    values = {k: float(_check(v, k, -1e9, 1e9)) for k, v in options.items()}
    learner = LearnerParams(**{k: values.pop(k) for k in LEARNER_OPTIONS if k in values})
    impairment = Impairment(**{k: values.pop(k) for k in IMPAIRMENT_OPTIONS if k in values})
    values.setdefault("strength", float(getattr(config, "max_effort", 0.3)))
    return TorqueTrackerPlayer(learner=learner, impairment=impairment, **values)
