"""Virtual player for tunnels: a human-like torque tracker (docs/tunnels.md, "Virtual player").

The player outputs the subject's effort e_j (N·m, device.py's convention) and
acts only through the simulated physics: what it sees is the desired torque
y_d (the tunnel, including the part ahead) and the measured torque y (the
cursor, as visible as the transparency channel lets it be).

Per joint, every tick of ``dt`` s (P1–P5):

(P1) perception: (y_d, y) reach the controller after a reaction delay τ_r;
     the cursor is seen with weight v = 0.25 + 0.75·visibility (proprioception
     keeps a quarter of the feedback when the cursor is hidden) and with
     perception noise growing as visibility falls.
(P2) feed-forward: m_j · y_d(t − τ_r + h), h = (0.5 + 0.5 s)·(τ_r + τ_a): the
     tunnel is seen late and the part ahead is anticipated, better with skill;
     m_j, the internal model of "effort per N·m shown", adapts by LMS on the
     perceived error (so guidance leads to slacking and error augmentation to
     more effort).
(P3) feedback: PI on the delayed perceived error, gains growing with skill.
(P4) motor noise: AR(1) (corner ≈ 2 Hz), σ = σ0 + c·|u| (signal dependent).
(P5) limited bandwidth: first-order muscle activation, time constant τ_a;
     output clipped to the player's strength.

Skill s in [0, 1] sets τ_r (0.30 → 0.15 s), τ_a (0.12 → 0.05 s), the noise
and the gains. It grows with practice by a power law (P6)

    s(P) = 1 − (1 − s_0) · (1 + P / P_0)^(−α),   P = practice in minutes,

evaluated at ``reset`` (skill is constant within a session, grows between
sessions). ``to_dict()/from_dict()`` (also ``persistent_state()`` /
``restore_state()`` for the session runner) carry ``skill`` (= s_0),
``practice_min``, ``alpha`` and ``p0_min``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np


def skill_after(skill0: float, practice_min: float, alpha: float = 0.5, p0_min: float = 15.0):
    """(P6): skill after ``practice_min`` minutes of practice, in [skill0, 1)."""
    return 1.0 - (1.0 - skill0) * (1.0 + max(practice_min, 0.0) / p0_min) ** (-alpha)


class TorqueTrackerPlayer:
    """The virtual player (a :class:`~levels.base.Player`), see module docstring."""

    def __init__(
        self,
        skill: float = 0.5,
        practice_min: float = 0.0,
        alpha: float = 0.5,
        p0_min: float = 15.0,
        strength: float = 0.3,
    ) -> None:
        self.skill0 = _check(skill, "skill", 0.0, 1.0)
        self.practice_min = _check(practice_min, "practice_min", 0.0, 1e7)
        self.alpha = _check(alpha, "alpha", 0.01, 5.0)
        self.p0_min = _check(p0_min, "p0_min", 0.1, 1e5)
        self.strength = _check(strength, "strength", 0.01, 5.0)
        self._rng = np.random.default_rng(0)
        self.reset(self._rng)

    # -- persistence --------------------------------------------------------
    def to_dict(self) -> dict[str, float]:
        """The state stored with the subject, plus ``current_skill`` (s of P6, read only)."""
        return {
            "skill": self.skill0,
            "practice_min": self.practice_min,
            "alpha": self.alpha,
            "p0_min": self.p0_min,
            "current_skill": self.skill,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], **kwargs: Any) -> TorqueTrackerPlayer:
        p = cls(**kwargs)
        p.restore_state(data)
        return p

    def persistent_state(self) -> dict[str, float]:
        return self.to_dict()

    def restore_state(self, data: Mapping[str, Any]) -> None:
        """Take ``skill``, ``practice_min``, ``alpha``, ``p0_min`` from ``data``; others ignored."""
        if "skill" in data:
            self.skill0 = _check(data["skill"], "skill", 0.0, 1.0)
        if "practice_min" in data:
            self.practice_min = _check(data["practice_min"], "practice_min", 0.0, 1e7)
        if "alpha" in data:
            self.alpha = _check(data["alpha"], "alpha", 0.01, 5.0)
        if "p0_min" in data:
            self.p0_min = _check(data["p0_min"], "p0_min", 0.1, 1e5)
        self._derive()
        if self._buf is None:  # restored before the first act: start from the restored skill
            self.m = [0.6 + 0.4 * self.skill] * 2

    # -- session --------------------------------------------------------------
    def _derive(self) -> None:
        s = skill_after(self.skill0, self.practice_min, self.alpha, self.p0_min)
        self.skill = s
        self.delay_s = 0.30 - 0.15 * s
        self.tau_a = 0.12 - 0.07 * s
        # the loop has the reaction delay in it: kp < 1 and ki·τ_r < 1 keep it stable
        self.kp = 0.2 + 0.4 * s
        self.ki = 1.5 + 2.5 * s
        self.sigma0 = 0.006 - 0.005 * s
        self.sigma_sd = 0.15 - 0.11 * s
        self.eta = 40.0  # internal model adapts within a few cycles
        self.anticipation = 0.5 + 0.5 * s  # even novices anticipate a rhythm partly

    def reset(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self._derive()
        self._buf: list[tuple[float, float, float, float]] | None = None
        self._bi = 0
        self._dt = 0.0
        self.m = [0.6 + 0.4 * self.skill] * 2
        self.integ = [0.0, 0.0]
        self.noise = [0.0, 0.0]
        self.u = [0.0, 0.0]
        self._nz: list[float] = []
        self._ni = 0

    def act(self, observation: Mapping[str, Any], dt: float) -> np.ndarray:
        """Effort per joint, N·m, for this tick (P1–P5)."""
        yd = observation["yd"]
        y = observation["y"]
        vis = observation["visibility"]
        vis0 = vis[0]
        vis1 = vis[1] if len(vis) > 1 else vis0
        buf = self._buf
        if buf is None or self._dt != dt:
            self._setup(dt, yd, y)
            buf = self._buf
        nz = self._nz
        ni = self._ni
        if ni + 4 > len(nz):
            nz = self._nz = self._rng.standard_normal(4096).tolist()
            ni = 0
        self._ni = ni + 4
        # (P1) perception with noise when the cursor is faint, then the delay line
        bi = self._bi
        old = buf[bi]
        buf[bi] = (
            yd[0],
            yd[1],
            y[0] + 0.01 * (1.0 - vis0) * nz[ni],
            y[1] + 0.01 * (1.0 - vis1) * nz[ni + 1],
        )
        bi += 1
        self._bi = 0 if bi == len(buf) else bi
        # (P2) the tunnel is seen τ_r late; anticipation looks ahead of that
        target = observation["preview"](self._horizon)
        lim = self.strength
        an, sn, aa, eta_dt, ki_dt, kp = self._k
        m = self.m
        integ = self.integ
        noise = self.noise
        u = self.u
        out = [0.0, 0.0]
        for j, v, g in ((0, 0.25 + 0.75 * vis0, nz[ni + 2]), (1, 0.25 + 0.75 * vis1, nz[ni + 3])):
            ydj = old[j]
            err = v * (ydj - old[2 + j])
            # (P2) internal model (LMS), (P3) PI feedback
            mj = m[j] + eta_dt * err * ydj
            mj = 2.5 if mj > 2.5 else (-0.5 if mj < -0.5 else mj)
            m[j] = mj
            ij = integ[j] + ki_dt * err
            ij = lim if ij > lim else (-lim if ij < -lim else ij)
            integ[j] = ij
            # (P4) signal-dependent AR(1) motor noise, (P5) activation low-pass
            uj = u[j]
            sigma = self.sigma0 + self.sigma_sd * (uj if uj > 0.0 else -uj)
            n = noise[j]
            n += -an * n + sn * sigma * g
            noise[j] = n
            uj += aa * (mj * target[j] + kp * err + ij + n - uj)
            uj = lim if uj > lim else (-lim if uj < -lim else uj)
            u[j] = uj
            out[j] = uj
        self.practice_min += dt / 60.0
        return np.array(out)

    def _setup(self, dt: float, yd, y) -> None:
        n = max(1, round(self.delay_s / dt))
        self._buf = [(yd[0], yd[1], y[0], y[1])] * n
        self._bi = 0
        self._dt = dt
        tau_n = 0.08  # s, motor-noise correlation time (corner ≈ 2 Hz)
        an = dt / tau_n
        self._k = (an, math.sqrt(2.0 * an), dt / self.tau_a, self.eta * dt, self.ki * dt, self.kp)
        self._horizon = self.anticipation * (self.delay_s + self.tau_a) - self.delay_s


def _check(value: Any, name: str, lo: float, hi: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"virtual player: {name}={value!r} is not a number") from None
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ValueError(f"virtual player: {name}={v:g} is outside [{lo:g}, {hi:g}]")
    return v


PLAYER_OPTIONS = ("skill", "practice_min", "alpha", "p0_min", "strength")


def make_player(config: Any, options: Mapping[str, str]) -> TorqueTrackerPlayer:
    """``--player virtual:skill=0.3,practice_min=0,alpha=0.5,p0_min=15,strength=0.3``."""
    unknown = sorted(set(options) - set(PLAYER_OPTIONS))
    if unknown:
        raise ValueError(
            f"virtual player: unknown option(s) {', '.join(unknown)}; "
            f"options: {', '.join(PLAYER_OPTIONS)}"
        )
    kwargs = {k: float(_check(v, k, -1e9, 1e9)) for k, v in options.items()}
    kwargs.setdefault("strength", float(getattr(config, "max_effort", 0.3)))
    return TorqueTrackerPlayer(**kwargs)
