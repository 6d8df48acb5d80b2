"""The human hand of ring-wire: a spring-damper from the intended hand pose to a tool.

The hand holds each tool through a spring-damper towards the hand's intended
pose, with translation scaled down by 2 from the hand to the tool (the
source's motion scaling)::

    f_h = K_h (p_hand / 2 − p) − B_h ṗ,    τ_h = K_hr log(q_hand q*) − B_hr ω

This is the human side of the simulated device: the level turns intended
hand poses (the virtual player's, or the human inputs') into this effort and
the simulated device integrates its tools under it (:mod:`levels.ring_wire.device`).
A real device needs none of it: a person moves its tools.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from levels.ring_wire.geometry import quat_conj, quat_mul, quat_to_rotvec_tuple

MOTION_SCALE = 2.0  # hand translation / tool translation


@dataclass(frozen=True)
class HandModel:
    """The human hand as a spring-damper on each tool (module docstring).

    Defaults: a hand of about 250 N/m holding a master arm whose motion is
    scaled by 2 is 4 × stiffer at the tool (1000 N/m); a wrist of 0.3 N·m/rad;
    dampings for a damping ratio of about 0.7 with the tool's mass and inertia.

    Attributes:
        k: translational stiffness K_h, N/m (tool space).
        b: translational damping B_h, N·s/m.
        k_r: rotational stiffness K_hr, N·m/rad.
        b_r: rotational damping B_hr, N·m·s/rad.
        scale: hand translation / tool translation (2 in the source).
    """

    k: float = 1000.0
    b: float = 14.0
    k_r: float = 0.3
    b_r: float = 0.008
    scale: float = MOTION_SCALE

    def effort(
        self,
        hand_p: Sequence[float],
        hand_q: Sequence[float],
        p: Sequence[float],
        q: Sequence[float],
        v: Sequence[float],
        w: Sequence[float],
    ) -> tuple[float, float, float, float, float, float]:
        """``(f_h in N, τ_h in N·m)`` of a hand at ``hand_p`` (m, hand space), ``hand_q``
        on a tool at ``p`` (m), ``q`` moving at ``v`` (m/s), ``w`` (rad/s)."""
        s = 1.0 / self.scale
        k, b = self.k, self.b
        fx = k * (hand_p[0] * s - p[0]) - b * v[0]
        fy = k * (hand_p[1] * s - p[1]) - b * v[1]
        fz = k * (hand_p[2] * s - p[2]) - b * v[2]
        ex, ey, ez = quat_to_rotvec_tuple(quat_mul(hand_q, quat_conj(q)))
        kr, br = self.k_r, self.b_r
        return (fx, fy, fz, kr * ex - br * w[0], kr * ey - br * w[1], kr * ez - br * w[2])
