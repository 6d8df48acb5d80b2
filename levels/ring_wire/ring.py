"""The ring on the wire: grasp and hand-over rules, the carried and the free ring, resets.

This is the game's physics, run by the level on the tool poses any device
reports (the simulated tools of :mod:`levels.ring_wire.device`, or a real
pair of tools). Each tick :meth:`RingPhysics.update` takes both tools' state
from the sample (position in m, orientation as a unit quaternion (w, x, y,
z), linear velocity in m/s, angular velocity in rad/s about the tool-space
axes, jaw closure in [0, 1]) and moves the ring:

- **Grasp.** A jaw whose closure crosses ``GRASP_CLOSED`` while its box
  touches the ring takes the ring (rigidly, at the relative pose of that
  moment); a jaw that closes on nothing must open again. Below
  ``GRASP_OPEN`` it lets go.
- **Hand-over.** When both tools hold the ring, the one that took it first
  carries it until it lets go; then the other carries it.
- **Carried ring**: ``p = p_tool + R(q_tool) p_off``, ``q = q_tool ⊗ q_off``,
  its velocity ``v_tool + ω × R(q_tool) p_off``; pybullet is not stepped
  for it. A ring let go carries on with the velocity it had in the jaws.
- **Free ring**: simulated by pybullet (gravity, low friction against the
  wire, :mod:`levels.ring_wire.world`); once it has lain still for
  ``REST_AFTER_S`` it is no longer stepped (the jaws push nothing, so only a
  grasp can move it again).
- **Resets.** A free ring that fell off the wire, or that lies at rest on
  the last ``END_ZONE_S`` of the wire (a finished repetition), is put back
  at the start after ``RESET_AFTER_S`` (``ring_resets``), as an attendant
  would re-thread it.

Ring–wire distance: the surface distance (m, ≤ 0 is contact, capped at the
world's ``contact_margin``) from ``getClosestPoints``; while the ring is held
it is asked only when the ring can have moved half the last measured
distance (:meth:`RingPhysics._held_distance`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from levels.ring_wire.geometry import (
    IDENTITY,
    Quat,
    Vec3,
    Wire,
    frame_along,
    quat_conj,
    quat_mul,
    quat_normalize,
    quat_rotate,
)
from levels.ring_wire.world import World

GRASP_CLOSED = 0.7  # closure at which the jaws take what they touch
GRASP_OPEN = 0.4  # closure below which they let go
RESET_AFTER_S = 1.0
END_ZONE_S = 0.03  # m of wire at the left end where a resting ring is re-threaded
REST_AFTER_S = 0.25  # a free ring still for this long is at rest: no more stepping
REST_SPEED = 0.002  # m/s
REST_SPIN = 0.05  # rad/s
START_S = 0.008  # m of wire from the right end: where the ring starts


def ring_start_pose(wire: Wire, world: World, s: float = START_S) -> tuple[Vec3, Quat]:
    """The ring at rest on the wire at arc length ``s`` (m): hanging, axis along the tangent."""
    c = wire.point_tuple(s)
    sag = world.ring_radius - world.ring_tube - world.wire_radius
    return (c[0], c[1] - sag, c[2]), frame_along(wire.tangent_tuple(s))


class RingPhysics:
    """The ring, the wire and the two jaws (module docstring). Construction opens nothing.

    Args:
        wire: the wire.
        world: the pybullet world (built from ``wire`` by default); opened by :meth:`start`.
        start_s: arc length of the ring's start, m.

    State after each :meth:`update` (tool space): ``ring_p`` (m), ``ring_q``
    (w, x, y, z), ``distance`` (m), ``holding`` (per tool, right then left),
    ``carrier`` (−1 none, 0 right, 1 left), ``ring_resets``.
    """

    def __init__(self, wire: Wire, world: World | None = None, start_s: float = START_S) -> None:
        self.wire = wire
        self.world = world or World(wire)
        self.start_s = float(start_s)
        self._clear()

    def _clear(self) -> None:
        self.holding = [False, False]
        self.offsets: list[tuple[Vec3, Quat] | None] = [None, None]
        self.carrier = -1
        self._was_closed = [False, False]
        self.ring_p: Vec3 = (0.0, 0.0, 0.0)
        self.ring_q: Quat = IDENTITY
        self.ring_v: Vec3 = (0.0, 0.0, 0.0)
        self.ring_w: Vec3 = (0.0, 0.0, 0.0)
        self.distance = math.inf
        self.ring_resets = 0
        self._lost_s = 0.0
        self._resting_s = 0.0
        self._moved = 0.0  # m: the held ring's motion bound since the last distance query
        self._measured = 0.0  # m: the distance then

    # -- life cycle -------------------------------------------------------------
    @property
    def is_open(self) -> bool:
        return self.world.is_open

    def start(self, tool_p: Sequence[Vec3], tool_q: Sequence[Quat]) -> None:
        """Open the world (pybullet is imported here) if needed and put the ring at the start.

        Nothing is held; the jaws are placed at the tools' poses ``tool_p``
        (m), ``tool_q``.
        """
        self._clear()
        if not self.world.is_open:
            self.world.open()
        self._put_ring_at_start()
        for i in range(2):
            self.world.set_jaw(i, tool_p[i], tool_q[i])
        self.distance = self.world.ring_wire_distance()

    def close(self) -> None:
        """Close the pybullet world (a later :meth:`start` opens a new one)."""
        self.world.close()

    def _put_ring_at_start(self) -> None:
        p, q = ring_start_pose(self.wire, self.world, self.start_s)
        self.world.place_ring(p, q)
        self.ring_p, self.ring_q = p, q

    @property
    def contact(self) -> bool:
        return self.distance <= 0.0

    # -- one tick -----------------------------------------------------------------
    def update(
        self,
        tool_p: Sequence[Vec3],
        tool_q: Sequence[Quat],
        tool_v: Sequence[Vec3],
        tool_w: Sequence[Vec3],
        tool_g: Sequence[float],
        dt: float,
    ) -> None:
        """Grasps, the ring's motion and resets for one tick of ``dt`` s, from the tools'
        state now (per tool, right then left: m, unit quaternion, m/s, rad/s, closure)."""
        if not dt > 0:
            return
        self._grasps(tool_p, tool_q, tool_w, tool_g)
        k = self.carrier
        if k >= 0:
            prev_p, prev_q = self.ring_p, self.ring_q
            p_t, q_t = tool_p[k], tool_q[k]
            off = self.offsets[k]
            assert off is not None
            p_off, q_off = off
            r = quat_rotate(q_t, p_off)
            self.ring_p = (p_t[0] + r[0], p_t[1] + r[1], p_t[2] + r[2])
            self.ring_q = quat_normalize(quat_mul(q_t, q_off))
            v, w = tool_v[k], tool_w[k]
            self.ring_v = (
                v[0] + w[1] * r[2] - w[2] * r[1],
                v[1] + w[2] * r[0] - w[0] * r[2],
                v[2] + w[0] * r[1] - w[1] * r[0],
            )
            self.ring_w = (w[0], w[1], w[2])
            self._held_distance(prev_p, prev_q)
        elif self._resting_s < REST_AFTER_S:
            # a free ring: pybullet moves it; once it has lain still for a while
            # nothing but a grasp can move it again (the jaws push nothing)
            world = self.world
            world.step(dt)
            self.ring_p, self.ring_q = world.ring_pose()
            v, w = world.ring_velocity()
            still = max(map(abs, v)) < REST_SPEED and max(map(abs, w)) < REST_SPIN
            self._resting_s = self._resting_s + dt if still else 0.0
            self.distance = world.ring_wire_distance()
            self._moved = 0.0
        self._check_lost(dt)

    def _held_distance(self, prev_p: Vec3, prev_q: Quat) -> None:
        """Ring–wire distance of the held ring, asking pybullet only when it can have changed.

        No point of the ring moved farther than ``|Δp| + θ r_out`` this tick
        (Δp the centre's step, θ the angle turned, r_out the ring's outer
        radius). While that motion summed since the last query is below half
        the distance then measured, the ring cannot have reached the wire and
        the figure is kept, as a lower bound (the measured distance minus the
        motion). Contact is exact; a distance far from the wire lags a little.
        """
        r_out = self.world.ring_radius + self.world.ring_tube
        p, q = self.ring_p, self.ring_q
        dx, dy, dz = p[0] - prev_p[0], p[1] - prev_p[1], p[2] - prev_p[2]
        dot = abs(q[0] * prev_q[0] + q[1] * prev_q[1] + q[2] * prev_q[2] + q[3] * prev_q[3])
        angle = 2.0 * math.acos(min(dot, 1.0))
        self._moved += math.sqrt(dx * dx + dy * dy + dz * dz) + angle * r_out
        d = self._measured
        if d <= 0.001 or self._moved >= 0.5 * d:
            # pybullet only needs the held ring where it is when it is asked
            self.world.place_ring(p, q, self.ring_v, self.ring_w)
            self._measured = self.world.ring_wire_distance()
            self._moved = 0.0
            self.distance = self._measured
        else:
            self.distance = d - self._moved

    def _grasps(
        self,
        tool_p: Sequence[Vec3],
        tool_q: Sequence[Quat],
        tool_w: Sequence[Vec3],
        tool_g: Sequence[float],
    ) -> None:
        for i in range(2):
            g = tool_g[i]
            closed = g >= GRASP_CLOSED
            if self.holding[i] and g < GRASP_OPEN:
                self._release(i, tool_w[i])
            elif (
                closed
                and not self._was_closed[i]
                and not self.holding[i]
                and self._jaw_touches(i, tool_p[i], tool_q[i])
            ):
                self._take(i, tool_p[i], tool_q[i])  # the jaws closed now and touch the ring
            self._was_closed[i] = closed if not self.holding[i] else True
            if g < GRASP_OPEN:
                self._was_closed[i] = False

    def _jaw_touches(self, i: int, p: Vec3, q: Quat) -> bool:
        self.world.set_jaw(i, p, q)  # the jaws are placed only when they close
        return self.world.jaw_ring_distance(i) <= 0.0

    def _take(self, i: int, p: Vec3, q: Quat) -> None:
        qc = quat_conj(q)
        d = (self.ring_p[0] - p[0], self.ring_p[1] - p[1], self.ring_p[2] - p[2])
        self.offsets[i] = (quat_rotate(qc, d), quat_normalize(quat_mul(qc, self.ring_q)))
        self.holding[i] = True
        self._resting_s = 0.0
        if self.carrier < 0:
            self.carrier = i

    def _release(self, i: int, w: Vec3) -> None:
        self.holding[i] = False
        self.offsets[i] = None
        if self.carrier == i:
            other = 1 - i
            if self.holding[other]:
                self.carrier = other  # the hand-over
            else:
                self.carrier = -1
                # let go: the ring carries on with the velocity it had in the jaws
                self.world.place_ring(self.ring_p, self.ring_q, self.ring_v, w)

    def _check_lost(self, dt: float) -> None:
        """Put a free ring back at the start after a while when it fell off the wire or
        lies at rest at the left end (a finished repetition: the attendant re-threads it)."""
        at_end = False
        if self.carrier < 0 and self._resting_s >= REST_AFTER_S:
            s, _, _ = self.wire.closest(self.ring_p)
            at_end = float(s[0]) >= self.wire.length - END_ZONE_S
        if self.carrier < 0 and (self.distance >= self.world.contact_margin or at_end):
            self._lost_s += dt
            if self._lost_s >= RESET_AFTER_S:
                self._lost_s = 0.0
                self.ring_resets += 1
                self._put_ring_at_start()
                self._resting_s = 0.0
                self.distance = self.world.ring_wire_distance()
        else:
            self._lost_s = 0.0
