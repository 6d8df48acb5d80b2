"""Virtual players and the recorded-trajectory replay for mirror-square.

All players return hand forces in N per DOF ``[H_x, H_y, I_x, I_y]`` (NaN:
"not mine", the level maps a human input there). They read the level's
``observation()``: ``t`` (s), ``a`` (half side, m), ``h`` and ``i``: the
healthy and impaired handle states ``(x, y, vx, vy)`` in m and m/s.

- :class:`HealthyPlayer`: strong and smooth. A target runs clockwise around
  the square with a minimum-jerk profile along each side (one bell-shaped
  speed peak per side, mean speed ``2a / side_time_s``); the hand tracks it
  with a PD force capped at ``force_cap`` and the target waits while the
  hand lags (a person waits for their hand).
- :class:`ImpairedPlayer`: force-limited, slower and jerkier, driven by the
  impairment ``i`` in [0, 1]. It tries to mirror the healthy hand it sees,
  with a reaction lag, updating its aim intermittently (submovements) and
  with a tremor force; its force cap falls with ``i``. Optional impairments
  that a lower damping cannot undo: spasticity (velocity-dependent
  resistance of the arm itself), a noisy movement direction (reduced
  coordination) and a speed limit of its own (slowness independent of load);
  ``profile="stroke"`` derives all three from ``i``. Its impairment is the shared
  model's (I1)-(I4) (:func:`impairment_for`), and it learns (levels/human/learning.py):
  per 1 s trial the mirror error it sees and the damping it feels update a
  coordination learner (anticipation of the mirrored target, direction noise)
  and an effort learner (feed-forward against the felt damping); a low
  damping assists and it slacks, and it forgets over ``rest_h`` between sessions.
- :class:`ReplayPlayer`: a strong hand that follows a recorded trajectory
  (CSV, see :func:`load_trajectory`), as the source replayed a strong
  subject's recording on the healthy side.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from levels.human.impairment import Impairment
from levels.human.learning import LearnerParams, MotorLearner
from levels.mirror_square.geometry import direction_at, min_jerk, point_at

NAN = float("nan")
ASSETS = Path(__file__).resolve().parents[2] / "assets" / "mirror_square"
DEFAULT_TRAJECTORY = ASSETS / "healthy_trajectory.csv"
TRAJECTORY_HEADER = ("t_s", "x_mm", "y_mm")
MIN_TRAJECTORY_S = 2.0
MIN_TRAJECTORY_ROWS = 20
MAX_TRAJECTORY_MM = 200.0  # the simulated handles' workspace, ± mm about the square's centre
MIN_TRAJECTORY_EXTENT_MM = 10.0  # less is a file in m, or a hand that did not move


def _cap(fx: float, fy: float, cap: float) -> tuple[float, float]:
    n = math.sqrt(fx * fx + fy * fy)
    if n > cap > 0.0:
        s = cap / n
        return fx * s, fy * s
    if cap <= 0.0:
        return 0.0, 0.0
    return fx, fy


class _Tremor:
    """2-D first-order low-pass Gaussian noise (AR(1)), std ``sigma`` N, corner ``fc`` Hz."""

    def __init__(self, sigma: float, fc: float) -> None:
        self.sigma, self.fc = sigma, fc
        self.x = self.y = 0.0
        self._rng: np.random.Generator | None = None
        self._buf: list[float] = []
        self._k = 0
        self._dt = -1.0
        self._a = self._b = 0.0

    def reset(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self.x = self.y = 0.0
        self._buf = []
        self._k = 0

    def __call__(self, dt: float) -> tuple[float, float]:
        if self.sigma <= 0.0 or self._rng is None:
            return 0.0, 0.0
        if dt != self._dt:
            self._dt = dt
            self._a = math.exp(-2.0 * math.pi * self.fc * dt)
            self._b = self.sigma * math.sqrt(1.0 - self._a * self._a)
        if self._k + 2 > len(self._buf):  # draw in blocks: cheap per tick, same stream
            self._buf = self._rng.standard_normal(4096).tolist()
            self._k = 0
        buf = self._buf
        self.x = self._a * self.x + self._b * buf[self._k]
        self.y = self._a * self.y + self._b * buf[self._k + 1]
        self._k += 2
        return self.x, self.y


class HealthyPlayer:
    """Strong, smooth hand on the healthy handle (see the module docstring).

    Args:
        side_time_s: mean time per side of the square at full pace, s.
        force_cap: maximal hand force, N.
        kp: tracking stiffness, N/m. kd: tracking damping, N·s/m.
        tremor_n: std of the (small) physiological tremor force, N.
        variability: relative std of each side's duration (people are not
            metronomes), drawn per side from the injected rng, clipped to ±2σ.
    """

    def __init__(
        self,
        side_time_s: float = 1.0,
        force_cap: float = 6.0,
        kp: float = 150.0,
        kd: float = 15.0,
        tremor_n: float = 0.01,
        variability: float = 0.08,
    ) -> None:
        if not side_time_s > 0:
            raise ValueError("side_time_s must be > 0")
        if not 0.0 <= variability < 0.5:
            raise ValueError("variability must be in [0, 0.5)")
        self.side_time_s, self.force_cap, self.kp, self.kd = side_time_s, force_cap, kp, kd
        self.variability = variability
        self.tremor = _Tremor(tremor_n, 8.0)
        self.phase = 0.0  # sides done, fractional
        self._side = -1
        self._rng: np.random.Generator | None = None
        self._t_side = side_time_s

    def reset(self, rng: np.random.Generator) -> None:
        self.phase = 0.0
        self._side = -1
        self._rng = rng
        self._t_side = self.side_time_s
        self.tremor.reset(rng)

    def _side_time(self) -> float:
        n = math.floor(self.phase)
        if n != self._side:
            self._side = n
            z = 0.0
            if self._rng is not None and self.variability > 0.0:
                z = min(max(float(self._rng.standard_normal()), -2.0), 2.0)
            self._t_side = self.side_time_s * (1.0 + self.variability * z)
        return self._t_side

    def target(self, a: float) -> tuple[float, float, float, float]:
        """Target position (m) and velocity (m/s) at the current phase."""
        t_side = self._side_time()
        n = math.floor(self.phase)
        p, dp = min_jerk(self.phase - n)
        s = (n + p) * 2.0 * a
        x, y = point_at(s, a)
        ux, uy = direction_at(s, a)
        v = dp * 2.0 * a / t_side
        return x, y, ux * v, uy * v

    def force(self, state: tuple[float, ...], a: float, dt: float) -> tuple[float, float]:
        x, y, vx, vy = state
        # self.target(a), inline (the same operations): it runs every tick
        phase = self.phase
        n = math.floor(phase)
        t_side = self._t_side if n == self._side else self._side_time()
        tau = phase - n
        t2 = tau * tau
        p = t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2)  # geometry.min_jerk
        dp = 30.0 * t2 * (1.0 - tau) ** 2
        s = (n + p) * 2.0 * a
        tx, ty = point_at(s, a)
        ux, uy = direction_at(s, a)
        v = dp * 2.0 * a / t_side
        tvx, tvy = ux * v, uy * v
        lag = math.hypot(tx - x, ty - y)
        # the target waits while the hand lags 15..45 mm behind
        rate = min(1.0, max(0.0, (0.045 - lag) / 0.03))
        self.phase += rate * dt / self._t_side
        nx, ny = self.tremor(dt)
        fx = self.kp * (tx - x) + self.kd * (tvx - vx) + nx
        fy = self.kp * (ty - y) + self.kd * (tvy - vy) + ny
        return _cap(fx, fy, self.force_cap)


#: spasticity acts above this hand speed, m/s (a stretch-reflex threshold)
SPASTIC_THRESHOLD = 0.05
#: the force an unimpaired hand can push with, N (the cap at impairment 0): (I1)'s strength
STRENGTH_N = 8.0
#: an unimpaired hand's reaction lag and re-aim interval, s: (I4) multiplies them
LAG0_S = 0.05
#: s of play per learning trial: about one side of the square at the healthy pace
TRIAL_S = 1.0
#: share of the coordination deficit (direction noise) practice can recover, at skill 1
DIRECTION_RECOVERY = 0.5
#: the mean mirror error of a hand that never leaves its start corner, in half sides a:
#: (2·1 + 2·(√8 + 2 asinh 1)/2)/4 (mean distance from a corner to the square's perimeter);
#: the learner's error 1 ("nothing of the task done")
STILL_HAND_ERROR_A = (2.0 + math.sqrt(8.0) + 2.0 * math.asinh(1.0)) / 4.0
LEARNER_OPTIONS = ("a_fast", "b_fast", "a_slow", "b_slow", "effort_weight", "tau_slow_h")


def impairment_for(impairment: float, **extra: float) -> Impairment:
    """The shared model's (I1)-(I4) for impairment ``i`` (docs/mirror-square.md, mapping).

    (I1) force_limit ``(0.4 + 7.6 (1 − i)²) / 8`` of the 8 N unimpaired strength;
    (I2) spasticity N·s/m above the 0.05 m/s catch speed; (I3) noise: the direction
    noise in rad (a push turned by θ puts a share sin θ ≈ θ of it off its aim);
    (I4) slowness ``1 + 3 i``: the reaction lag ``0.05·slowness`` s. ``extra`` holds
    ``spasticity`` (N·s/m), ``direction_noise_deg``, ``force_limit``, ``slowness``, which
    override the values derived from ``i``.
    """
    i = float(impairment)
    noise_deg = float(extra.get("direction_noise_deg", 0.0))
    if not (math.isfinite(noise_deg) and 0.0 <= noise_deg <= math.degrees(2.0)):
        raise ValueError(
            f"direction_noise must be in [0, {math.degrees(2.0):.1f}] deg, got {noise_deg}"
        )
    spasticity = float(extra.get("spasticity", 0.0))
    if not (math.isfinite(spasticity) and 0.0 <= spasticity <= 100.0):
        raise ValueError(f"spasticity must be in [0, 100], got {spasticity}")
    return Impairment(
        force_limit=float(extra.get("force_limit", (0.4 + 7.6 * (1.0 - i) ** 2) / STRENGTH_N)),
        spasticity=spasticity,
        catch_speed=SPASTIC_THRESHOLD,
        noise=math.radians(noise_deg),
        slowness=float(extra.get("slowness", 1.0 + 3.0 * i)),
    )


class ImpairedPlayer:
    """Force-limited, slower and jerkier hand that mirrors the healthy one, and learns.

    Args:
        impairment: 0 (as strong as the healthy hand) .. 1 (barely moves).
        kp, kd: tracking stiffness (N/m) and damping (N·s/m) of its aim.
        spasticity: velocity-dependent resistance of the arm, N·s/m (≥ 0): a force
            ``−b (|v| − 0.05 m/s) v̂`` above 0.05 m/s, added after the strength cap
            (the arm resists whatever the device's damping); (I2).
        direction_noise_deg: reduced coordination: each submovement's force is turned
            by an angle drawn from N(0, σ²), σ in degrees, [0, 114.6] (2 rad); (I3).
        max_speed_mm_s: slowness independent of load: the hand's set point moves
            towards its aim at most this fast, mm/s (0: no limit).
        force_limit, slowness: (I1), (I4) instead of the values derived from ``i``.
        rest_h: hours since the subject's previous session (H5), >= 0.
        learner: two-rate parameters of its learners (a study draws them per subject).
        learning: False freezes the learners (the issue-12 player, for sweeps that must
            reproduce the shipped default model).
        reference_damping: N·s/m, the damping it compares the impaired side's against
            when the healthy hand's own force is not known (a human on that side).

    Derived from the impairment (:func:`impairment_for`, documented for reports): force
    cap ``8·force_limit`` N, reaction lag ``0.05·slowness`` s (``0.05 + 0.15 i``), aim
    updated every ``0.05 (5·slowness − 2)/3`` s (``0.05 + 0.25 i``, ±30 % jitter). Each
    update starts a submovement whose force follows the envelope ``(1 − d) + d sin²(π τ)``
    over the interval (τ in [0, 1], pulse depth ``d = 0.6 i``: stop-and-go). Tremor std
    ``0.03 i`` N, 4 Hz low-pass.

    Learning (levels/human/learning.py, H1-H5), per trial of 1 s of play:

    (L1) what it experiences: the mirror error it sees, ``e_C = mean ‖mirror(p_H) − p_I‖
         / (1.648 a)`` (1: as far off as a hand that stayed in its corner), its
         along-track part ``e_E = mean (mirror(p_H) − p_I)·v̂_H / (1.648 a)`` (signed:
         behind > 0, ahead < 0), and the damping it feels, ``K̂ = Σ F·v / Σ |v|²`` (the
         power its push loses per squared speed, N·s/m) for each hand. The impaired
         side's damping against the healthy side's is the robot's gain
         ``g = 1 − K̂_I / K̂_H``: a lower damping assists (g > 0: slacking, H4), a higher
         one resists (g < 0: more error, up to the challenge point, H3).
    (L2) coordination: a learner driven by e_C; its skill s = clip(u_C, 0, 1) makes the
         hand anticipate the mirrored target over its reaction lag (aim ahead by
         ``s·lag·v_H``) and recovers a share ``0.5 s`` of its direction noise.
    (L3) effort: a learner driven by e_E holds the share u_E of the felt damping's load
         it pushes against in advance, ``F_ff = u_E K̂_I v_aim`` (feed-forward against a
         viscous field, the paradigm of Smith et al. 2006), before the strength cap.
    (L4) the challenge-point breakdown of the last trial (H3) scales tremor and
         direction noise; between sessions both learners forget over ``rest_h`` (H5).
    The impairment itself (what the subject brings) does not fade.
    """

    def __init__(
        self,
        impairment: float = 0.6,
        kp: float = 150.0,
        kd: float = 10.0,
        *,
        spasticity: float = 0.0,
        direction_noise_deg: float = 0.0,
        max_speed_mm_s: float = 0.0,
        force_limit: float | None = None,
        slowness: float | None = None,
        rest_h: float = 0.0,
        learner: LearnerParams | None = None,
        learning: bool = True,
        reference_damping: float = 8.0,
    ) -> None:
        if not 0.0 <= impairment <= 1.0:
            raise ValueError(f"impairment must be in [0, 1], got {impairment}")
        if not (math.isfinite(max_speed_mm_s) and 0.0 <= max_speed_mm_s <= 10000.0):
            raise ValueError(f"max_speed must be in [0, 10000], got {max_speed_mm_s}")
        if not (math.isfinite(rest_h) and 0.0 <= rest_h <= 1e6):
            raise ValueError(f"rest_h must be in [0, 1e6] hours, got {rest_h}")
        if not (math.isfinite(reference_damping) and reference_damping > 0.0):
            raise ValueError(f"reference_damping must be > 0, got {reference_damping}")
        extra: dict[str, float] = {
            "spasticity": spasticity,
            "direction_noise_deg": direction_noise_deg,
        }
        if force_limit is not None:
            extra["force_limit"] = force_limit
        if slowness is not None:
            extra["slowness"] = slowness
        self.body = impairment_for(impairment, **extra)
        self.impairment = impairment
        self.spasticity = self.body.spasticity
        self.direction_noise = self.body.noise  # rad
        self.max_speed = float(max_speed_mm_s) / 1000.0  # m/s
        i = impairment
        self.force_cap = self.body.force_limit * STRENGTH_N
        self.lag_s = self.body.time_constant(LAG0_S)
        self.interval_s = LAG0_S * (5.0 * self.body.slowness - 2.0) / 3.0
        self.depth = 0.6 * i
        self.kp, self.kd = kp, kd
        self.tremor = _Tremor(0.03 * i, 4.0)
        self.rest_h = float(rest_h)
        self.learning = bool(learning)
        self.reference_damping = float(reference_damping)
        self.params = learner or LearnerParams()
        self.coordination = MotorLearner(self.params)
        self.effort = MotorLearner(self.params)
        self.practice_min = 0.0
        self._rested = False
        self.reset(None)  # no rng yet: no jitter, no tremor until the session's reset

    # -- learned state ------------------------------------------------------
    @property
    def skill(self) -> float:
        """s of (L2): the coordination learned, [0, 1]."""
        return self.coordination.skill

    @property
    def feedforward(self) -> float:
        """u_E of (L3): share of the felt damping's load pushed against in advance, [0, 1.5]."""
        u = self.effort.u
        return 0.0 if u < 0.0 else (1.5 if u > 1.5 else u)

    def persistent_state(self) -> dict[str, Any]:
        """Stored with the subject: the learners, practice; ``current_skill`` (read only)."""
        return {
            "practice_min": self.practice_min,
            "current_skill": self.skill,
            "current_feedforward": self.feedforward,
            "learners": {
                "coordination": self.coordination.to_dict(),
                "effort": self.effort.to_dict(),
            },
        }

    def restore_state(self, data: Mapping[str, Any]) -> None:
        """Take a stored state; the learners keep this player's parameters (a study passes
        them every session). A state without learners (before this model) starts naive;
        a damaged entry raises ValueError."""
        if "practice_min" in data:
            v = data["practice_min"]
            if not (isinstance(v, int | float) and math.isfinite(v) and 0.0 <= v <= 1e7):
                raise ValueError(f"impaired player: practice_min={v!r} is not valid")
            self.practice_min = float(v)
        learners = data.get("learners")
        if isinstance(learners, Mapping):
            params = self.params.to_dict()
            try:
                self.coordination.restore({**learners["coordination"], "params": params})
                self.effort.restore({**learners["effort"], "params": params})
            except (KeyError, TypeError) as exc:
                raise ValueError(f"impaired player: bad stored learners ({exc})") from None

    # -- session --------------------------------------------------------------
    def reset(self, rng: np.random.Generator | None) -> None:
        self._rng = rng
        self.tremor.reset(rng)  # type: ignore[arg-type]
        self._hist: list[tuple[float, float, float, float]] = []
        self._head = 0
        self._t = 0.0
        self._next = 0.0
        self._start = 0.0
        self._aim = (NAN, NAN)
        self._aim_v = (0.0, 0.0)
        self._turn = (1.0, 0.0)  # cos, sin of the submovement's direction error
        self._set = (NAN, NAN)  # speed-limited set point, m
        self._breakdown = 1.0
        self._k_felt = NAN  # N·s/m, impaired side, last trial
        self._trial = [0.0] * 8
        self.trials = 0
        self.last_trial: dict[str, float] = {}

    def _start_session(self) -> None:
        """First tick: forget over the gap since the previous session (H5)."""
        self._rested = True
        if self.rest_h > 0.0:
            self.coordination.rest(self.rest_h)
            self.effort.rest(self.rest_h)

    def force(
        self,
        state: tuple[float, ...],
        healthy: tuple[float, ...],
        dt: float,
        a: float = NAN,
        healthy_force: tuple[float, float] | None = None,
    ) -> tuple[float, float]:
        """Hand force (N) for this tick. ``a``: half side (m), for the learning error;
        ``healthy_force``: the healthy hand's force (N), for the damping it feels there."""
        if not self._rested:
            self._start_session()
        x, y, vx, vy = state
        mvx, mvy = (-healthy[2], healthy[3]) if len(healthy) >= 4 else (0.0, 0.0)
        n = max(1, int(round(self.lag_s / dt)))
        seen = (-healthy[0], healthy[1], mvx, mvy)
        if len(self._hist) < n:  # ring buffer of the (mirrored) healthy states seen
            self._hist = [seen] * n
            self._head = 0
        delayed = self._hist[self._head]
        self._hist[self._head] = seen
        self._head = (self._head + 1) % n
        self._t += dt
        s = self.coordination.skill
        if self._t >= self._next or self._aim[0] != self._aim[0]:
            # (L2) anticipation: aim where the mirrored target will be after the lag
            lead = s * self.lag_s
            self._aim = (delayed[0] + lead * delayed[2], delayed[1] + lead * delayed[3])
            self._aim_v = (delayed[2], delayed[3])
            jitter = 1.0 + 0.3 * (2.0 * float(self._rng.random()) - 1.0) if self._rng else 1.0
            self._start = self._t
            self._next = self._t + self.interval_s * jitter
            sigma = self.direction_noise * (1.0 - DIRECTION_RECOVERY * s) * self._breakdown
            if sigma > 0.0 and self._rng is not None:
                turn = sigma * float(self._rng.standard_normal())
                self._turn = (math.cos(turn), math.sin(turn))
        ax, ay = self._aim
        if self.max_speed > 0.0:
            # slowness of its own: the set point chases the aim at most max_speed
            sx, sy = self._set
            if sx != sx:
                sx, sy = x, y
            dx, dy = ax - sx, ay - sy
            step = self.max_speed * dt
            dist = math.hypot(dx, dy)
            if dist > step:
                dx, dy = dx * step / dist, dy * step / dist
            sx, sy = sx + dx, sy + dy
            self._set = (sx, sy)
            ax, ay = sx, sy
        nx, ny = self.tremor(dt)
        nx, ny = nx * self._breakdown, ny * self._breakdown
        fx = self.kp * (ax - x) - self.kd * vx
        fy = self.kp * (ay - y) - self.kd * vy
        uff = self.effort.u
        if uff > 0.0 and self._k_felt == self._k_felt:
            # (L3) feed-forward against the damping it feels on its planned motion
            kff = min(uff, 1.5) * self._k_felt
            fx += kff * self._aim_v[0]
            fy += kff * self._aim_v[1]
        c, sn_t = self._turn
        if sn_t != 0.0:  # reduced coordination: the push points off its aim
            fx, fy = c * fx - sn_t * fy, sn_t * fx + c * fy
        fx, fy = _cap(fx, fy, self.force_cap)  # (I1)
        # submovement force pulse: the hand pushes, eases off, pushes again
        tau = (self._t - self._start) / max(self._next - self._start, 1e-9)
        sn = math.sin(math.pi * tau)
        g = 1.0 - self.depth + self.depth * sn * sn
        fx, fy = fx * g + nx, fy * g + ny
        if self.spasticity > 0.0:  # (I2) the arm resists its own speed
            speed = math.hypot(vx, vy)
            r = self.body.resistance(speed)
            if r != 0.0:
                fx += r * vx / speed
                fy += r * vy / speed
        if self.learning and a == a:
            self._observe(x, y, vx, vy, healthy, fx, fy, healthy_force, a, dt)
        self.practice_min += dt / 60.0
        return fx, fy

    def _observe(
        self,
        x: float,
        y: float,
        vx: float,
        vy: float,
        healthy: tuple[float, ...],
        fx: float,
        fy: float,
        healthy_force: tuple[float, float] | None,
        a: float,
        dt: float,
    ) -> None:
        """(L1): accumulate one tick of the trial; learn at its end."""
        tr = self._trial
        ex, ey = -healthy[0] - x, healthy[1] - y  # what it sees: mirrored target - own hand
        tr[0] += dt
        tr[1] += math.sqrt(ex * ex + ey * ey) * dt
        if len(healthy) >= 4:
            mvx, mvy = -healthy[2], healthy[3]
            sp = math.sqrt(mvx * mvx + mvy * mvy)
            if sp > 1e-6:
                tr[2] += (ex * mvx + ey * mvy) / sp * dt
        tr[3] += (fx * vx + fy * vy) * dt
        tr[4] += (vx * vx + vy * vy) * dt
        if healthy_force is not None and len(healthy) >= 4:
            hvx, hvy = healthy[2], healthy[3]
            tr[5] += (healthy_force[0] * hvx + healthy_force[1] * hvy) * dt
            tr[6] += (hvx * hvx + hvy * hvy) * dt
        if tr[0] >= TRIAL_S - 1e-9:
            self._learn(a)

    def _learn(self, a: float) -> None:
        """(L1)-(L4): one trial updates the coordination and effort learners."""
        tr = self._trial
        scale = STILL_HAND_ERROR_A * a * tr[0]
        e_c = tr[1] / scale
        e_e = tr[2] / scale
        if tr[4] > 1e-6:  # it moved: the damping it felt (N·s/m)
            self._k_felt = max(0.0, tr[3] / tr[4])
        k_ref = tr[5] / tr[6] if tr[6] > 1e-6 else self.reference_damping
        g = 0.0
        if self._k_felt == self._k_felt and k_ref > 1e-3:
            g = max(-5.0, min(1.0, 1.0 - self._k_felt / k_ref))
        if math.isfinite(e_c) and math.isfinite(e_e):
            # no augmented display of the error: the hands and the square are the task (H2's v = 0)
            trial = self.coordination.experience(error=e_c, assistance=g, visibility=0.0)
            self.effort.experience(error=e_e, assistance=g, visibility=0.0)
            self._breakdown = trial.noise_scale
        self.last_trial = {"error": e_c, "lag_error": e_e, "assistance": g, "k_felt": self._k_felt}
        self._trial = [0.0] * 8
        self.trials += 1


class TrajectoryError(ValueError):
    """A recorded trajectory file is missing, malformed or too short (names the file)."""


@dataclass(frozen=True)
class Trajectory:
    """A recorded healthy-handle path: times (s) and positions (m), healthy frame."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    source: str = ""

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])


def load_trajectory(path: str | Path) -> Trajectory:
    """Read a CSV with header ``t_s,x_mm,y_mm`` (s, mm; healthy frame).

    Raises :class:`TrajectoryError` naming the file when it is missing,
    unreadable, lacks the header, holds a non-numeric or non-finite value, has
    non-increasing times, lasts less than 2 s / 20 rows, leaves the ±200 mm
    workspace, or spans less than 10 mm (positions written in m, say).
    """
    p = Path(path)
    try:
        with p.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise TrajectoryError(f"trajectory file {p}: cannot be read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise TrajectoryError(f"trajectory file {p}: not a text CSV file") from None
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if not rows:
        raise TrajectoryError(f"trajectory file {p}: empty")
    header = tuple(c.strip() for c in rows[0])
    if header[:3] != TRAJECTORY_HEADER:
        raise TrajectoryError(
            f"trajectory file {p}: header must be {','.join(TRAJECTORY_HEADER)}, "
            f"got {','.join(header)}"
        )
    data = []
    for n, row in enumerate(rows[1:], start=2):
        try:
            vals = [float(c) for c in row[:3]]
        except ValueError:
            raise TrajectoryError(f"trajectory file {p}, line {n}: non-numeric value") from None
        if len(vals) < 3 or not all(math.isfinite(v) for v in vals):
            raise TrajectoryError(f"trajectory file {p}, line {n}: needs 3 finite numbers")
        data.append(vals)
    arr = np.array(data, dtype=float).reshape(-1, 3)
    if arr.shape[0] < MIN_TRAJECTORY_ROWS or arr[-1, 0] - arr[0, 0] < MIN_TRAJECTORY_S:
        dur = float(arr[-1, 0] - arr[0, 0]) if arr.shape[0] else 0.0
        raise TrajectoryError(
            f"trajectory file {p}: too short ({arr.shape[0]} rows, {dur:.2f} s); "
            f"needs at least {MIN_TRAJECTORY_ROWS} rows and {MIN_TRAJECTORY_S:g} s"
        )
    if not bool(np.all(np.diff(arr[:, 0]) > 0)):
        raise TrajectoryError(f"trajectory file {p}: times must strictly increase")
    reach = float(np.abs(arr[:, 1:]).max())
    if reach > MAX_TRAJECTORY_MM:
        raise TrajectoryError(
            f"trajectory file {p}: positions reach {reach:.0f} mm, beyond the handle's "
            f"±{MAX_TRAJECTORY_MM:g} mm workspace"
        )
    extent = float(np.ptp(arr[:, 1:], axis=0).max())
    if extent < MIN_TRAJECTORY_EXTENT_MM:
        raise TrajectoryError(
            f"trajectory file {p}: the path spans only {extent:.2f} mm "
            f"(at least {MIN_TRAJECTORY_EXTENT_MM:g} mm); are the positions in mm?"
        )
    return Trajectory(arr[:, 0] - arr[0, 0], arr[:, 1] / 1000.0, arr[:, 2] / 1000.0, str(p))


def save_trajectory(path: str | Path, t: np.ndarray, x_m: np.ndarray, y_m: np.ndarray) -> None:
    """Write a trajectory CSV (``t_s,x_mm,y_mm``) readable by :func:`load_trajectory`."""
    with Path(path).open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(TRAJECTORY_HEADER)
        for ti, xi, yi in zip(t, x_m, y_m, strict=True):
            w.writerow((f"{ti:.4f}", f"{xi * 1000.0:.3f}", f"{yi * 1000.0:.3f}"))


class ReplayPlayer:
    """A strong hand following a recorded trajectory, looped (PD, capped force)."""

    def __init__(
        self, trajectory: Trajectory, force_cap: float = 6.0, kp: float = 300.0, kd: float = 30.0
    ) -> None:
        self.traj = trajectory
        self._t = trajectory.t.tolist()
        self._x = trajectory.x.tolist()
        self._y = trajectory.y.tolist()
        self.force_cap, self.kp, self.kd = force_cap, kp, kd
        self._time = 0.0
        self._k = 0

    def reset(self, rng: np.random.Generator) -> None:  # noqa: ARG002 - deterministic replay
        self._time = 0.0
        self._k = 0

    def target(self) -> tuple[float, float, float, float]:
        t, xs, ys = self._t, self._x, self._y
        tt = self._time % t[-1]
        k = self._k if t[self._k] <= tt else 0
        while k + 2 < len(t) and t[k + 1] <= tt:
            k += 1
        self._k = k
        h = t[k + 1] - t[k]
        u = (tt - t[k]) / h
        vx, vy = (xs[k + 1] - xs[k]) / h, (ys[k + 1] - ys[k]) / h
        return xs[k] + u * (xs[k + 1] - xs[k]), ys[k] + u * (ys[k + 1] - ys[k]), vx, vy

    def force(self, state: tuple[float, ...], dt: float) -> tuple[float, float]:
        x, y, vx, vy = state
        tx, ty, tvx, tvy = self.target()
        self._time += dt
        fx = self.kp * (tx - x) + self.kd * (tvx - vx)
        fy = self.kp * (ty - y) + self.kd * (tvy - vy)
        return _cap(fx, fy, self.force_cap)


class VirtualPair:
    """The ``Player`` of mirror-square: a healthy source and an impaired source.

    Either side may be None (NaN output: a human input drives that handle).
    """

    def __init__(
        self,
        healthy: HealthyPlayer | ReplayPlayer | None,
        impaired: ImpairedPlayer | None,
    ) -> None:
        self.healthy, self.impaired = healthy, impaired

    def reset(self, rng: np.random.Generator) -> None:
        # one child stream per side: adding a side never shifts the other's draws
        rh, ri = rng.spawn(2)
        if self.healthy is not None:
            self.healthy.reset(rh)
        if self.impaired is not None:
            self.impaired.reset(ri)

    def act(self, observation: Mapping[str, Any], dt: float) -> np.ndarray:
        h, i, a = observation["h"], observation["i"], observation["a"]
        hx = hy = ix = iy = NAN
        if isinstance(self.healthy, HealthyPlayer):
            hx, hy = self.healthy.force(h, a, dt)
        elif self.healthy is not None:
            hx, hy = self.healthy.force(h, dt)
        if self.impaired is not None:
            felt = (hx, hy) if self.healthy is not None else None
            ix, iy = self.impaired.force(i, h, dt, a, felt)
        return np.array((hx, hy, ix, iy))

    # the impaired side's learned state is the subject's (the healthy side does not learn)
    def persistent_state(self) -> dict[str, Any]:
        if self.impaired is None:  # a human played that side: keep what was stored
            return dict(getattr(self, "_carried", {}))
        return self.impaired.persistent_state()

    def restore_state(self, data: Mapping[str, Any]) -> None:
        self._carried = dict(data)
        if self.impaired is not None:
            self.impaired.restore_state(data)


def _float_option(options: Mapping[str, str], key: str, default: float) -> float:
    raw = options.get(key)
    if raw is None:
        return default
    try:
        return float(raw)
    except ValueError:
        raise ValueError(f"--player option {key}={raw!r} is not a number") from None


PLAYER_OPTIONS = (
    "healthy=virtual|replay|none",
    "impaired=virtual|none",
    "impairment=0..1",
    "side_time=s",
    "healthy_cap=N",
    "profile=force|stroke",
    "spasticity=N·s/m",
    "direction_noise=deg",
    "max_speed=mm/s",
    "force_limit=0..1",
    "slowness=1..10",
    "rest_h=h",
    "learning=on|off",
    *(f"{k}=x" for k in LEARNER_OPTIONS),
)


def stroke_profile(impairment: float) -> dict[str, float]:
    """The impairments a stroke-affected arm adds to weakness, scaled with ``i``:
    spasticity 10·i N·s/m, direction noise 30°·i, speed limit 400·(1 − 0.6 i) mm/s."""
    i = float(impairment)
    return {
        "spasticity": 10.0 * i,
        "direction_noise_deg": 30.0 * i,
        "max_speed_mm_s": 400.0 * (1.0 - 0.6 * i),
    }


def make_player(config: Any, options: Mapping[str, str]) -> VirtualPair:
    """Build the virtual pair from ``--player virtual:key=value`` options.

    Keys: ``healthy`` (virtual | replay | none), ``impaired`` (virtual | none),
    ``impairment`` in [0, 1], ``side_time`` (s per side), ``healthy_cap`` (N),
    ``profile`` (``force``: weakness only, the default; ``stroke``: plus the
    :func:`stroke_profile` impairments), and ``spasticity`` (N·s/m),
    ``direction_noise`` (deg), ``max_speed`` (mm/s, 0: none), which override
    the profile; ``force_limit`` (I1) and ``slowness`` (I4) override the values
    derived from the impairment. Learning: ``rest_h`` (hours since the previous
    session, H5), ``learning`` (on | off), the learner's ``a_fast``, ``b_fast``,
    ``a_slow``, ``b_slow``, ``effort_weight``, ``tau_slow_h`` (checked by
    :class:`~levels.human.learning.LearnerParams`). ``replay`` reads
    ``config.trajectory_file`` (or the shipped recording).
    """
    known = {
        "healthy",
        "impaired",
        "impairment",
        "side_time",
        "healthy_cap",
        "skill",
        "profile",
        "spasticity",
        "direction_noise",
        "max_speed",
        "force_limit",
        "slowness",
        "rest_h",
        "learning",
        *LEARNER_OPTIONS,
    }
    unknown = sorted(set(options) - known)
    if unknown:
        raise ValueError(
            f"unknown --player option(s) {', '.join(unknown)}; valid: {', '.join(PLAYER_OPTIONS)}"
        )
    h_kind = options.get("healthy", "virtual")
    i_kind = options.get("impaired", "virtual")
    if h_kind not in ("virtual", "replay", "none"):
        raise ValueError(f"--player healthy={h_kind!r}: use virtual, replay or none")
    if i_kind not in ("virtual", "none"):
        raise ValueError(f"--player impaired={i_kind!r}: use virtual or none")
    impairment = _float_option(options, "impairment", 0.6)
    if "skill" in options:  # the generic "virtual:skill=..." spelling: skill = 1 - impairment
        impairment = 1.0 - _float_option(options, "skill", 0.4)
    if not 0.0 <= impairment <= 1.0:
        raise ValueError(f"--player impairment={impairment:g} is outside [0, 1]")
    cap = _float_option(options, "healthy_cap", 6.0)
    healthy: HealthyPlayer | ReplayPlayer | None = None
    if h_kind == "virtual":
        healthy = HealthyPlayer(side_time_s=_float_option(options, "side_time", 1.0), force_cap=cap)
    elif h_kind == "replay":
        path = getattr(config, "trajectory_file", "") or DEFAULT_TRAJECTORY
        healthy = ReplayPlayer(load_trajectory(path), force_cap=cap)
    profile = options.get("profile", "force")
    if profile not in ("force", "stroke"):
        raise ValueError(f"--player profile={profile!r}: use force or stroke")
    extra = stroke_profile(impairment) if profile == "stroke" else {}
    for key, arg in (
        ("spasticity", "spasticity"),
        ("direction_noise", "direction_noise_deg"),
        ("max_speed", "max_speed_mm_s"),
    ):
        if key in options:
            extra[arg] = _float_option(options, key, 0.0)
    for key in ("force_limit", "slowness"):
        if key in options:
            extra[key] = _float_option(options, key, 1.0)
    learning = options.get("learning", "on")
    if learning not in ("on", "off"):
        raise ValueError(f"--player learning={learning!r}: use on or off")
    rest_h = _float_option(options, "rest_h", 0.0)
    learner = LearnerParams(
        **{k: _float_option(options, k, 0.0) for k in LEARNER_OPTIONS if k in options}
    )
    impaired = None
    if i_kind == "virtual":
        impaired = ImpairedPlayer(
            impairment,
            **extra,
            rest_h=rest_h,
            learner=learner,
            learning=learning == "on",
            reference_damping=float(getattr(config, "healthy_damping", 0.008)) * 1000.0,
        )
    return VirtualPair(healthy, impaired)
