"""Virtual ring-wire player: two hands that grasp, carry, hand over and release.

The player plays both hands. Each tick it returns the intended pose of each
hand, ``[x, y, z, rx, ry, rz, grip]`` per hand (hand space, m; rotation
vector, rad; grip in [0, 1]), which the level's hand model turns into force
on the tools (:mod:`levels.ring_wire.hand`).

Plan (what an ideal player would do, from ``observation()``):

- *approach*: the right jaw goes to the ring's lowest rim point and closes;
  a grasp that misses opens and tries again;
- *carry*: a goal point advances along the wire at the player's speed
  (never more than ``LEAD_S`` ahead of the ring); the tool target is the pose
  that puts the ring on the wire's centre line at the goal with its axis
  along the tangent, keeping the grasp as it is;
- *hand-over*: at the middle the left jaw takes the rim opposite the right
  jaw; once it holds, the right lets go and goes back to its rest pose;
- *release*: at the end marker the left lets go and goes back to rest.

Human imperfections on the intended hand pose, each set by the player's
current skill s in [0, 1] (R1-R4):

- (R1) perception-action delay ``delay_s·(1 − ½ s)`` (the plan acts on what
  was seen then), times an impairment's slowness;
- (R2) limited bandwidth: a first-order low-pass at ``bandwidth_hz·(1 + s)``,
  divided by the slowness;
- (R3) motor noise: an Ornstein-Uhlenbeck process (correlation time 0.3 s) of
  ``noise_mm`` (hand translation, 1 σ) and ``noise_deg`` (wrist) at s = 0,
  shrinking to 15 % at s = 1, plus the impairment's extra noise, times the
  challenge-point breakdown of the last trial (levels/human, H3);
- (R4) gain: each plan moves the hand a share ``(0.6 + 0.4 s)·force_limit``
  of the way to its target (a weaker, less skilled hand corrects less), less
  ``slack·|f_felt| / 4 N`` while it feels the assistance pull (it lets the
  robot do the work); speed along the wire from ``V_SLOW`` (s = 0) to
  ``V_FAST`` (s = 1), divided by the slowness.

Learning (R5) comes from what the player experiences, through the shared
motor-learning model (levels/human/learning.py, H1-H5, docs/virtual-subjects.md):
every ``TRIAL_S`` of carrying the ring (a trial; the rest of a repetition
teaches nothing) the errors the ring had then,

    e = ½ (ē_t / e_t,ref + ē_r / e_r,ref)

(mean translation error in mm over Table II's worst RMSE, 2.4 mm, and mean
rotation error over its worst, 57°; 1 is a naive subject's error), update a
two-rate learner with the assistance α felt during the trial. The skill is
``s = s0 + (1 − s0)·clip(x_f + x_s, 0, 1)``: s0 is what the subject brings
(it does not fade), the learner holds what this task taught. Assistance keeps
the errors small, so less is learned from them, and the learner's effort term
slacks under α (H4). Between sessions the learner forgets over the gap
``rest_h`` hours (H5), once, when the player starts to play.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from typing import Any

import numpy as np

from levels.human.impairment import Impairment
from levels.human.learning import LearnerParams, MotorLearner
from levels.ring_wire.device import N_DOF, START_POSITIONS
from levels.ring_wire.geometry import (
    IDENTITY,
    Quat,
    Vec3,
    Wire,
    align_quat,
    quat_axes,
    quat_conj,
    quat_mul,
    quat_nlerp,
    quat_normalize,
    quat_rotate,
    quat_to_rotvec_tuple,
    rotvec_to_quat,
)
from levels.ring_wire.hand import MOTION_SCALE

V_SLOW = 0.0025  # m/s along the wire (tool space) at skill 0
V_FAST = 0.008  # m/s at skill 1
APPROACH_SPEED = 0.04  # m/s of a free jaw towards its goal
LEAD_S = 0.006  # m: the goal point stays at most this far ahead of the ring
GRASP_TOL = 0.0008  # m: close the jaws once this near the grasp point
OU_TAU_S = 0.3
PLAN_HZ = 60.0  # how often the player re-plans and updates its intended pose
STATE_KIND = "ring-wire-player"
TRIAL_S = 2.0  # s of carrying per learning trial (about one corrective movement)
LEARNER_OPTIONS = ("a_fast", "b_fast", "a_slow", "b_slow", "effort_weight", "tau_slow_h")
IMPAIRMENT_OPTIONS = ("force_limit", "noise", "slowness")


def _sub(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _norm(a: Vec3) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


class VirtualRingPlayer:
    """A two-handed virtual subject (module docstring).

    Args:
        skill: s0, the skill a new subject brings, [0, 1].
        noise_mm: hand position noise at s = 0, mm (1 σ, hand space).
        noise_deg: wrist noise at s = 0, degrees (1 σ).
        delay_s: perception-action delay at s = 0, s.
        bandwidth_hz: low-pass of the intended pose at s = 0, Hz.
        slack: how much felt assistance replaces the player's own correction, [0, 1].
        rest_h: hours since the subject's previous session (H5), >= 0.
        trans_ref_mm, rot_ref_deg: the errors that count as 1 (a naive subject's), > 0.
        learner: the two-rate parameters (drawn per subject by a study).
        impairment: force limit (R4), extra noise (R3) and slowness (R1, R2, R4);
            spasticity is left out (the hand model is a spring to an intended pose).
    """

    def __init__(
        self,
        skill: float = 0.3,
        noise_mm: float = 3.0,
        noise_deg: float = 20.0,
        delay_s: float = 0.12,
        bandwidth_hz: float = 2.0,
        slack: float = 0.5,
        rest_h: float = 0.0,
        trans_ref_mm: float = 2.4,
        rot_ref_deg: float = 57.0,
        learner: LearnerParams | None = None,
        impairment: Impairment | None = None,
    ) -> None:
        checks = {
            "skill": (skill, 0.0, 1.0),
            "noise_mm": (noise_mm, 0.0, 20.0),
            "noise_deg": (noise_deg, 0.0, 45.0),
            "delay_s": (delay_s, 0.0, 1.0),
            "bandwidth_hz": (bandwidth_hz, 0.05, 50.0),
            "slack": (slack, 0.0, 1.0),
            "rest_h": (rest_h, 0.0, 1e6),
            "trans_ref_mm": (trans_ref_mm, 0.01, 100.0),
            "rot_ref_deg": (rot_ref_deg, 0.1, 180.0),
        }
        for name, (v, lo, hi) in checks.items():
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{name} = {v!r} is out of range [{lo:g}, {hi:g}]")
        self.skill0 = float(skill)
        self.noise_mm = float(noise_mm)
        self.noise_deg = float(noise_deg)
        self.delay0_s = float(delay_s)
        self.bandwidth0_hz = float(bandwidth_hz)
        self.slack = float(slack)
        self.rest_h = float(rest_h)
        self.trans_ref_mm = float(trans_ref_mm)
        self.rot_ref_deg = float(rot_ref_deg)
        self.params = learner or LearnerParams()
        self.impairment = impairment or Impairment()
        self.learner = MotorLearner(self.params)
        self.history: list[dict[str, float]] = []
        self._rest_pending = True  # forget over rest_h once, when it starts to play
        self._breakdown = 1.0
        self._derive()
        self.reset(np.random.default_rng(0))

    def _derive(self) -> None:
        """(R1)-(R4) from the current skill s."""
        s = self.skill0 + (1.0 - self.skill0) * self.learner.skill
        imp = self.impairment
        self.skill = s
        self.delay_s = imp.time_constant(self.delay0_s * (1.0 - 0.5 * s))
        self.bandwidth_hz = self.bandwidth0_hz * (1.0 + s) / imp.slowness
        self.noise_scale = (1.0 - 0.85 * s + imp.noise) * self._breakdown
        self.gain = (0.6 + 0.4 * s) * imp.force_limit
        self._dt = -1.0  # the low-pass coefficient follows the new bandwidth

    # -- state ------------------------------------------------------------------------
    def reset(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self._goal_p: list[Vec3] = [START_POSITIONS[0], START_POSITIONS[1]]  # tool space
        self._goal_q: list[Quat] = [IDENTITY, IDENTITY]
        self._grip = [0.0, 0.0]
        self._cmd_p: list[Vec3] | None = None  # low-passed tool-space targets
        self._cmd_q: list[Quat] = [IDENTITY, IDENTITY]
        self._delay: deque = deque()
        self._noise = np.zeros(12)
        self._s_goal = math.nan
        self._miss_s = [0.0, 0.0]
        self._both_s = 0.0
        self._err_t = 0.0
        self._err_r = 0.0
        self._err_n = 0
        self._alpha_sum = 0.0
        self._trial_s = 0.0
        self._rep_t = [0.0, 0.0, 0]  # Σ errors and count over the repetition (history)
        self._last_rep = 0
        self._dt = -1.0
        self._plan_dt = -1.0
        self._every = 1
        self._tick = -1
        self._out: np.ndarray | None = None

    def persistent_state(self) -> dict:
        """The state stored with the subject, plus ``current_skill`` (s, read only)."""
        return {
            "kind": STATE_KIND,
            "skill": self.skill0,
            "current_skill": self.skill,
            "learner": self.learner.to_dict(),
            "history": list(self.history),
        }

    def restore_state(self, data: Mapping[str, Any]) -> None:
        """Continue a subject: s0 and the learner as stored (a round trip restores them).

        The learner keeps this player's parameters (a study draws them per
        subject and passes them each session). A state stored before the
        learning model (``skill`` only) keeps that skill as s0 with nothing
        learned yet. A damaged entry raises ValueError and changes nothing.
        Forgetting over ``rest_h`` happens when the player starts to play.
        """
        skill0 = self.skill0
        if "skill" in data:
            try:
                skill0 = float(data["skill"])
            except (TypeError, ValueError):
                raise ValueError(f"virtual player: stored skill {data['skill']!r}") from None
            if not (math.isfinite(skill0) and 0.0 <= skill0 <= 1.0):
                raise ValueError(f"virtual player: stored skill {skill0!r} is outside [0, 1]")
        learner = MotorLearner(self.params)
        stored = data.get("learner")
        if isinstance(stored, Mapping):
            learner.restore({**stored, "params": self.params.to_dict()})
        self.skill0, self.learner = skill0, learner
        hist = data.get("history")
        if isinstance(hist, list):
            self.history = [h for h in hist if isinstance(h, dict)]
        self._derive()

    @property
    def speed(self) -> float:
        """Speed along the wire, m/s (tool space)."""
        return (V_SLOW + (V_FAST - V_SLOW) * self.skill) / self.impairment.slowness

    # -- the plan -----------------------------------------------------------------------
    def _approach(self, k: int, target: Vec3, dt: float) -> float:
        """Move hand ``k``'s goal towards ``target`` at the approach speed; distance left, m."""
        g = self._goal_p[k]
        d = _sub(target, g)
        n = _norm(d)
        step = APPROACH_SPEED * dt
        self._goal_p[k] = target if n <= step else tuple(g[i] + d[i] * step / n for i in range(3))
        return _norm(_sub(target, obs_tool(self._obs, k)))

    def _carry(self, k: int, s_limit: float, dt: float) -> None:
        o = self._obs
        wire: Wire = o["wire"]
        s_ring = o["ideal_s"]
        if not math.isfinite(s_ring):
            return
        if not math.isfinite(self._s_goal):
            self._s_goal = s_ring
        self._s_goal = min(self._s_goal + self.speed * dt, s_ring + LEAD_S, s_limit)
        p_t, q_t = o["tool_p"][k], o["tool_q"][k]
        p_r, q_r = o["ring_p"], o["ring_q"]
        # the grasp as it is: ring relative to tool
        qc = quat_conj(q_t)
        p_off = quat_rotate(qc, _sub(p_r, p_t))
        q_off = quat_mul(qc, q_r)
        t = wire.tangent_tuple(self._s_goal)
        axis = quat_axes(q_r)[2]
        if axis[0] * t[0] + axis[1] * t[1] + axis[2] * t[2] < 0.0:
            t = (-t[0], -t[1], -t[2])
        q_ring_goal = quat_mul(align_quat(axis, t), q_r)
        q_tool_goal = quat_normalize(quat_mul(q_ring_goal, quat_conj(q_off)))
        r = quat_rotate(q_tool_goal, p_off)
        c = wire.point_tuple(self._s_goal)
        self._goal_p[k] = (c[0] - r[0], c[1] - r[1], c[2] - r[2])
        self._goal_q[k] = q_tool_goal

    def _plan(self, dt: float) -> None:
        o = self._obs
        phase, carrier, held = o["phase"], o["carrier"], o["held"]
        ring_p = o["ring_p"]
        radius = o.get("ring_radius", 0.006)
        rest = START_POSITIONS
        if phase == "approach" or (phase == "carry_right" and carrier < 0):
            if carrier == 0:
                self._grip[0] = 1.0
                self._carry(0, o["s_middle"], dt)
            else:
                self._s_goal = math.nan
                grasp_at = (ring_p[0], ring_p[1] - radius, ring_p[2])
                self._grasp(0, grasp_at, dt)
            self._release_to_rest(1, rest[1], dt)
        elif phase == "carry_right":
            self._carry(0, o["s_middle"], dt)
            if o["ideal_s"] >= o["s_middle"] - 0.002:
                right = o["tool_p"][0]
                opposite = tuple(2.0 * ring_p[i] - right[i] for i in range(3))
                self._grasp(1, opposite, dt)
            else:
                self._release_to_rest(1, rest[1], dt)
        elif phase == "handover":
            if carrier == 0:
                self._carry(0, o["s_middle"], dt)
            if held[0] and held[1]:
                self._both_s += dt
                if self._both_s > 0.3:
                    self._grip[0] = 0.0  # the left holds: let go with the right
            elif not held[1]:
                right = o["tool_p"][0]
                opposite = tuple(2.0 * ring_p[i] - right[i] for i in range(3))
                self._grasp(1, opposite, dt)
        elif phase == "carry_left":
            self._both_s = 0.0
            self._release_to_rest(0, rest[0], dt)
            self._grip[1] = 1.0
            self._carry(1, o["s_end"] + 0.005, dt)
        else:  # return, break, done: both hands open and at rest
            self._s_goal = math.nan
            self._release_to_rest(0, rest[0], dt)
            self._release_to_rest(1, rest[1], dt)

    def _grasp(self, k: int, at: Vec3, dt: float) -> None:
        left = self._approach(k, at, dt)
        if self._grip[k] > 0.5:
            self._miss_s[k] += dt
            if self._miss_s[k] > 0.4 and not self._obs["held"][k]:
                self._grip[k] = 0.0  # closed on nothing: open and try again
                self._miss_s[k] = 0.0
        elif left < GRASP_TOL:
            self._grip[k] = 1.0
            self._miss_s[k] = 0.0

    def _release_to_rest(self, k: int, rest: Vec3, dt: float) -> None:
        self._grip[k] = 0.0
        self._approach(k, rest, dt)
        self._goal_q[k] = quat_nlerp(self._goal_q[k], IDENTITY, min(1.0, dt / 0.5))

    # -- learning -------------------------------------------------------------------------
    def _learn(self, dt: float) -> None:
        """(R5): every TRIAL_S of carrying, the trial's errors update the learner."""
        o = self._obs
        carrying = o["carrier"] >= 0 and o["phase"] in ("carry_right", "handover", "carry_left")
        if carrying:
            te, re = o["trans_err_mm"], o["rot_err_deg"]
            if math.isfinite(te) and math.isfinite(re):
                self._err_t += te
                self._err_r += re
                self._err_n += 1
                self._alpha_sum += float(o.get("alpha", 0.0))
                self._trial_s += dt
                rt = self._rep_t
                rt[0] += te
                rt[1] += re
                rt[2] += 1
        rep = int(o.get("repetition", 0))
        if self._trial_s >= TRIAL_S - 1e-9 or (rep > self._last_rep and self._trial_s > 0.0):
            self._trial(min(self._trial_s / TRIAL_S, 1.0))
        if rep > self._last_rep:
            self._last_rep = rep
            rt = self._rep_t
            if rt[2]:
                self.history.append(
                    {"error_mm": rt[0] / rt[2], "error_deg": rt[1] / rt[2], "skill": self.skill}
                )
            self._rep_t = [0.0, 0.0, 0]

    def _trial(self, trials: float) -> None:
        n = self._err_n
        e = 0.5 * (self._err_t / n / self.trans_ref_mm + self._err_r / n / self.rot_ref_deg)
        alpha = min(max(self._alpha_sum / n, 0.0), 1.0)
        # no augmented display of the error: the subject sees the ring and the wire (H2's v = 0)
        trial = self.learner.experience(error=e, assistance=alpha, visibility=0.0, trials=trials)
        self._breakdown = trial.noise_scale
        self._err_t = self._err_r = self._alpha_sum = self._trial_s = 0.0
        self._err_n = 0
        self._derive()

    # -- act -----------------------------------------------------------------------------
    def act(self, observation: Mapping[str, Any], dt: float) -> np.ndarray:
        """Intended hand poses; re-planned at ``PLAN_HZ``, held in between.

        A person's corrections come at a few Hz, so planning at 60 Hz loses
        nothing and leaves the 480 Hz tick for the physics and the guidance.
        """
        if self._rest_pending:
            self._rest_pending = False
            if self.rest_h > 0.0:
                self.learner.rest(self.rest_h)  # (H5) the gap since the last session
                self._derive()
        if dt != self._plan_dt:
            self._plan_dt = dt
            self._every = max(1, round(1.0 / (PLAN_HZ * dt)))
        self._tick += 1
        if self._out is not None and self._tick % self._every:
            return self._out
        self._out = self._act(observation, dt * self._every)
        return self._out

    def _act(self, observation: Mapping[str, Any], dt: float) -> np.ndarray:
        self._obs = observation
        self._learn(dt)
        self._plan(dt)
        # perception-action delay: act on the plan made delay_s ago
        self._delay.append((tuple(self._goal_p), tuple(self._goal_q), tuple(self._grip)))
        n_delay = max(0, round(self.delay_s / dt))
        while len(self._delay) > n_delay + 1:
            self._delay.popleft()
        goal_p, goal_q, grip = self._delay[0]
        # limited bandwidth
        if dt != self._dt:
            self._dt = dt
            self._k_bw = 1.0 - math.exp(-2.0 * math.pi * self.bandwidth_hz * dt)
            self._k_ou = math.exp(-dt / OU_TAU_S)
        k = self._k_bw
        if self._cmd_p is None:
            self._cmd_p = [tuple(observation["tool_p"][i]) for i in range(2)]
            self._cmd_q = [tuple(observation["tool_q"][i]) for i in range(2)]
        felt = observation.get("felt", [(0.0,) * 6, (0.0,) * 6])
        out = np.empty(N_DOF)  # a new array per plan: the level caches by identity
        # motor noise: OU per hand (3 translation in mm, 3 rotation in deg)
        a = self._k_ou
        sd = math.sqrt(1.0 - a * a)
        self._noise = a * self._noise + sd * self.rng.standard_normal(12)
        scale = self.noise_scale
        for h in range(2):
            cp = self._cmd_p[h]
            gp = goal_p[h]
            self._cmd_p[h] = tuple(cp[i] + k * (gp[i] - cp[i]) for i in range(3))
            self._cmd_q[h] = quat_nlerp(self._cmd_q[h], goal_q[h], k)
            # slacking: felt assistance replaces part of the player's own correction
            f = felt[h]
            f_norm = math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
            own = self.gain * (1.0 - self.slack * min(1.0, f_norm / 4.0))
            tool = observation["tool_p"][h]
            target = tuple(tool[i] + own * (self._cmd_p[h][i] - tool[i]) for i in range(3))
            nz = self._noise[6 * h : 6 * h + 6]
            o = 7 * h
            for i in range(3):
                out[o + i] = MOTION_SCALE * target[i] + nz[i] * self.noise_mm * scale / 1000.0
            wobble = rotvec_to_quat(
                tuple(math.radians(nz[3 + i] * self.noise_deg * scale) for i in range(3))
            )
            rv = quat_to_rotvec_tuple(quat_mul(wobble, self._cmd_q[h]))
            out[o + 3 : o + 6] = rv
            out[o + 6] = grip[h]
        return out


def obs_tool(observation: Mapping[str, Any], k: int) -> Vec3:
    return observation["tool_p"][k]


PLAYER_OPTIONS = (
    "skill",
    "noise_mm",
    "noise_deg",
    "delay_s",
    "bandwidth_hz",
    "slack",
    "rest_h",
    *LEARNER_OPTIONS,
    *IMPAIRMENT_OPTIONS,
)


def make_player(config: Any, options: Mapping[str, str]) -> VirtualRingPlayer:
    """``--player virtual:skill=0.3,noise_mm=1.5,rest_h=18,b_slow=0.004,...`` (module docstring).

    Learner options (``a_fast``, ``b_fast``, ``a_slow``, ``b_slow``,
    ``effort_weight``, ``tau_slow_h``) and impairment options (``force_limit``,
    ``noise``, ``slowness``) are checked by their models. The errors that
    count as 1 are the config's Table II worst values.
    """
    kw: dict[str, float] = {}
    for key, raw in options.items():
        if key not in PLAYER_OPTIONS:
            raise ValueError(f"unknown option {key!r}; options: {', '.join(PLAYER_OPTIONS)}")
        try:
            kw[key] = float(raw)
        except ValueError:
            raise ValueError(f"{key}: {raw!r} is not a number") from None
    learner = LearnerParams(**{k: kw.pop(k) for k in LEARNER_OPTIONS if k in kw})
    impairment = Impairment(**{k: kw.pop(k) for k in IMPAIRMENT_OPTIONS if k in kw})
    if config is not None:
        kw.setdefault("trans_ref_mm", float(config.trans_worst_mm))
        kw.setdefault("rot_ref_deg", float(config.rot_worst_deg))
    return VirtualRingPlayer(learner=learner, impairment=impairment, **kw)
