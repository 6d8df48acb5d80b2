"""The viscoelastic active constraint on the tool that holds the ring (docs/ring-wire.md).

The wrench is eq. 3.5–3.7 of docs/adaptation.md (the source's eq. 2–3 with
its Table I gains), computed by :func:`adaptation.aan.active_constraint`::

    f = α · sat_{f_max}( K_T (p_d − p_c) − B_T ṗ_c )                  (2)
    τ = α · sat_{τ_max}( K_R [q_c* ⊗ q_d]_rpy − B_R ω_c )             (3)

Here ``p_c, q_c`` is the pose of the tool that holds the ring and ``p_d,
q_d`` the *desired tool pose*: the pose that would put the ring on its
ideal pose (:func:`levels.ring_wire.geometry.ideal_pose`) with the grasp
held as it is. With the ring at ``p_r`` and the smallest rotation ``R_c``
taking the ring's axis onto the tangent::

    q_d = R_c ⊗ q_tool,   p_d = p* − R_c (p_r − p_tool)

At the moment of grasping the desired pose would jump from "nothing" to a
pose a few millimetres and degrees away; a first-order low-pass filter
(time constant ``filter_tau_s``) started at the tool's own pose makes the
assistance rise smoothly instead.

Stability at the loop rate (eq. 3.8): the tool is a mass ``m`` (inertia
``I``) held by the hand model's spring-damper ``(K_h, B_h)`` in parallel
with the constraint, integrated by semi-implicit Euler at ``dt``; it is
stable iff ``a = (K + K_h) dt²/m``, ``β = (B + B_h) dt/m`` satisfy
``0 < β < 2`` and ``a + 2β < 4``. :func:`stability` reports both radii at
the game's rate; at 480 Hz with I = 1e-4 kg·m² the table's B_R = 4 N·m·s/rad
gives β ≈ 83 (unstable), the source code's 0.002 gives β ≈ 0.15 (stable).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from adaptation.aan import ConstraintGains, active_constraint, is_discretely_stable
from adaptation.aan import spectral_radius as _radius
from levels.ring_wire.geometry import (
    Quat,
    Vec3,
    quat_conj,
    quat_mul,
    quat_nlerp,
    quat_normalize,
    quat_rotate,
)

#: Table I of the source, with the rotational damping of its code (docs/adaptation.md)
TABLE_I = ConstraintGains()
#: the table's printed rotational damping, unstable at any rate this platform runs
TABLE_I_PRINTED_B_R = 4.0


def desired_tool_pose(
    p_tool: Sequence[float],
    q_tool: Sequence[float],
    p_ring: Sequence[float],
    ideal_position: Sequence[float],
    correction: Sequence[float],
) -> tuple[Vec3, Quat]:
    """Tool pose that puts the held ring on its ideal pose (module docstring).

    Args:
        p_tool, q_tool: tool position (m) and orientation (quaternion w, x, y, z).
        p_ring: ring centre, m.
        ideal_position: ideal ring centre ``p*``, m.
        correction: ``R_c`` (quaternion), taking the ring's axis onto the tangent.

    Returns:
        ``(p_d in m, q_d)``.
    """
    q_d = quat_mul(correction, q_tool)
    ox, oy, oz = quat_rotate(
        correction, (p_ring[0] - p_tool[0], p_ring[1] - p_tool[1], p_ring[2] - p_tool[2])
    )
    p_d = (ideal_position[0] - ox, ideal_position[1] - oy, ideal_position[2] - oz)
    return p_d, q_d


_ZERO = (0.0, 0.0, 0.0)


class ActiveConstraint:
    """Eq. 2–3 on one tool with the grasp-time low-pass of the desired pose.

    Use: :meth:`grasp` when the tool takes the ring (starts the filter at the
    tool's pose), then :meth:`update` every control tick, :meth:`release`
    when it lets go (the wrench is zero while nothing is held). Poses are
    positions in m and unit quaternions (w, x, y, z); vectors in the world frame.

    Args:
        gains: Table I gains (default: the source code's B_R = 0.002).
        filter_tau_s: time constant of the desired-pose low-pass, s (0: off).
    """

    def __init__(self, gains: ConstraintGains | None = None, filter_tau_s: float = 0.25) -> None:
        if not (math.isfinite(filter_tau_s) and filter_tau_s >= 0.0):
            raise ValueError(f"filter_tau_s must be >= 0 s, got {filter_tau_s}")
        self.gains = gains or TABLE_I
        self.filter_tau_s = float(filter_tau_s)
        self._p: Vec3 | None = None  # filtered desired position, m
        self._q: Quat | None = None  # filtered desired orientation
        self._k_dt = -1.0
        self._k = 1.0
        self.force: Vec3 = _ZERO
        self.torque: Vec3 = _ZERO

    @property
    def engaged(self) -> bool:
        return self._p is not None

    def grasp(self, p_tool: Sequence[float], q_tool: Sequence[float]) -> None:
        """Start the desired-pose filter at the tool's current pose."""
        self._p = (float(p_tool[0]), float(p_tool[1]), float(p_tool[2]))
        self._q = quat_normalize(tuple(float(v) for v in q_tool))

    def release(self) -> None:
        self._p = self._q = None
        self.force = self.torque = _ZERO

    def update(
        self,
        p_tool: Sequence[float],
        q_tool: Sequence[float],
        v_tool: Sequence[float],
        w_tool: Sequence[float],
        p_d: Sequence[float],
        q_d: Sequence[float],
        alpha: float,
        dt: float,
    ) -> tuple[Vec3, Vec3]:
        """The wrench for this tick, world frame: ``(f in N, τ in N·m)``.

        Args:
            p_tool, q_tool: tool position (m) and orientation.
            v_tool, w_tool: tool linear (m/s) and angular (rad/s) velocity, world frame.
            p_d, q_d: desired tool pose (unfiltered; see :func:`desired_tool_pose`).
            alpha: assistance intensity in [0, 1] (clipped by eq. 3.5–3.6).
            dt: control step, s (> 0).

        Zero while not engaged; any non-finite input gives the zero wrench.
        """
        fp, fq = self._p, self._q
        if fp is None or fq is None:
            self.force = self.torque = _ZERO
            return _ZERO, _ZERO
        if not math.isfinite(sum(p_d) + sum(q_d)):
            self.force = self.torque = _ZERO
            return _ZERO, _ZERO
        if self.filter_tau_s > 0.0:
            if dt != self._k_dt:
                self._k_dt = dt
                self._k = 1.0 - math.exp(-dt / self.filter_tau_s)
            k = self._k
            fp = (
                fp[0] + k * (p_d[0] - fp[0]),
                fp[1] + k * (p_d[1] - fp[1]),
                fp[2] + k * (p_d[2] - fp[2]),
            )
            fq = quat_nlerp(fq, q_d, k)
        else:
            fp = (float(p_d[0]), float(p_d[1]), float(p_d[2]))
            fq = quat_normalize(tuple(float(v) for v in q_d))
        self._p, self._q = fp, fq
        try:
            q_c = quat_normalize(tuple(float(v) for v in q_tool))
        except ValueError:
            self.force = self.torque = _ZERO
            return _ZERO, _ZERO
        # eq. 3 takes ω in the tool frame and returns τ there
        w_local = quat_rotate(quat_conj(q_c), w_tool)
        f, tau_local = active_constraint(p_tool, v_tool, q_c, w_local, fp, fq, alpha, self.gains)
        self.force = f
        self.torque = quat_rotate(q_c, tau_local)
        return self.force, self.torque


@dataclass(frozen=True)
class Stability:
    """Spectral radii of the tool's discrete dynamics at one loop rate (eq. 3.8).

    ``translation`` and ``rotation`` are the largest |eigenvalue| (< 1 stable);
    ``stable`` is True when both are.
    """

    rate_hz: float
    translation: float
    rotation: float
    stable: bool


def stability(
    rate_hz: float,
    mass_kg: float,
    inertia: float,
    gains: ConstraintGains,
    hand_k: float = 0.0,
    hand_b: float = 0.0,
    hand_kr: float = 0.0,
    hand_br: float = 0.0,
) -> Stability:
    """Stability of the tool under the constraint plus the hand's spring-damper (eq. 3.8).

    Units: rate in Hz, mass kg, inertia kg·m², hand gains N/m, N·s/m, N·m/rad,
    N·m·s/rad. Saturation only lowers the loop gain, so the unsaturated
    linear system is the worst case for the stiffness; the damping term is
    what destabilises a light tool (β = B dt/I > 2).
    """
    dt = 1.0 / rate_hz
    kt, bt = gains.k_t + hand_k, gains.b_t + hand_b
    kr, br = gains.k_r + hand_kr, gains.b_r + hand_br
    rt = _radius(kt, bt, mass_kg, dt)
    rr = _radius(kr, br, inertia, dt)
    ok = is_discretely_stable(kt, bt, mass_kg, dt) and is_discretely_stable(kr, br, inertia, dt)
    return Stability(rate_hz, rt, rr, ok)
