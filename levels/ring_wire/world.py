"""The pybullet world of ring-wire: wire, ring and gripper jaws (DIRECT, no GUI).

Bodies (tool space, m; y up, gravity −y):

- the wire: capsules along the wire's centre line (straight pieces one
  capsule each, bends a capsule every ``bend_step`` m), in several static
  compound bodies of at most 16 capsules each, because
  ``createCollisionShapeArray`` in pybullet 3.2.x silently keeps only 16
  children;
- the ring: a torus of ``RING_SEGMENTS`` capsules in one compound shape
  (12 ≤ 16 children, checked), mass ``ring_mass``; the ring's axis is its
  local z;
- one box per tool: the gripper jaws, static bodies moved to the tool's pose.

No visual shapes are created (the game draws its own 3D view; pybullet
3.2.x also crashes in ``createVisualShapeArray`` with more than 16 colours).

The ring is free (a dynamic body under gravity with low friction against
the wire, so a ring let go on a slope slides away) or held: then it is moved
rigidly with its tool and the simulation is not stepped for it. Ring–wire
distance and contact come from ``getClosestPoints`` between the ring and the
wire (surface distance, m; ≤ 0 is contact).

pybullet is imported in :meth:`World.open`, not at module import. A world
that is garbage-collected while open disconnects its pybullet client, so an
owner that never calls :meth:`World.close` does not leak one.
"""

from __future__ import annotations

import contextlib
import math
import weakref
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from levels.ring_wire import kernels
from levels.ring_wire.geometry import Quat, Vec3, Wire, align_quat, quat_normalize

RING_SEGMENTS = 12
MAX_COMPOUND_CHILDREN = 16  # pybullet 3.2.x keeps only this many in createCollisionShapeArray


def _xyzw(q: Sequence[float]) -> tuple[float, float, float, float]:
    return (q[1], q[2], q[3], q[0])


def _wxyz(q: Sequence[float]) -> Quat:
    return (q[3], q[0], q[1], q[2])


def _disconnect(pb: Any, cid: int) -> None:
    with contextlib.suppress(Exception):  # already gone (e.g. at interpreter exit)
        pb.disconnect(physicsClientId=cid)


def capsule_chain(wire: Wire, bend_step: float = 0.004) -> list[tuple[Vec3, Vec3]]:
    """Capsule end points along the wire, about one per ``bend_step`` m.

    On bends a vertex is kept when the next one would be farther than
    ``bend_step`` along the wire from the last kept one; a vertex that starts
    or ends a segment at least that long is kept (a straight piece stays one
    capsule).
    """
    s = wire.s
    n = len(s)
    keep = [0]
    for i in range(1, n - 1):
        long_before = s[i] - s[i - 1] >= bend_step
        long_after = s[i + 1] - s[i] >= bend_step
        # keep i when going on to i + 1 would make the capsule longer than bend_step
        if long_before or long_after or s[i + 1] - s[keep[-1]] > bend_step + 1e-12:
            keep.append(i)
    keep.append(n - 1)
    pts = wire.points.tolist()
    return [(tuple(pts[a]), tuple(pts[b])) for a, b in zip(keep[:-1], keep[1:], strict=True)]


class World:
    """The physics of ring-wire (module docstring). Construction has no side effects.

    Args:
        wire: the wire's centre line.
        wire_radius, ring_radius, ring_tube: m; the ring's free play about the
            wire is ``ring_radius − ring_tube − wire_radius``.
        ring_mass: kg.
        friction: ring–wire Coulomb friction coefficient (low: the ring slides).
        jaw_half: half extents of a gripper box, m.
        contact_margin: distances are measured up to this, m (beyond: reported as it).
    """

    def __init__(
        self,
        wire: Wire,
        *,
        wire_radius: float = 0.001,
        ring_radius: float = 0.006,
        ring_tube: float = 0.001,
        ring_mass: float = 0.005,
        friction: float = 0.05,
        jaw_half: Sequence[float] = (0.0015, 0.0015, 0.004),
        contact_margin: float = 0.006,
    ) -> None:
        if not ring_radius - ring_tube > wire_radius > 0:
            raise ValueError("the ring's hole must be wider than the wire")
        self.wire = wire
        self.wire_radius = float(wire_radius)
        self.ring_radius = float(ring_radius)
        self.ring_tube = float(ring_tube)
        self.ring_mass = float(ring_mass)
        self.friction = float(friction)
        self.jaw_half = tuple(float(v) for v in jaw_half)
        self.contact_margin = float(contact_margin)
        self._pb: Any = None
        self._cid = -1
        self._disconnect: Callable[[], Any] | None = None
        self.wire_id = self.ring_id = -1
        self.wire_ids: list[int] = []
        self._wire_boxes: list[tuple[tuple[float, ...], tuple[float, ...]]] = []
        self.jaw_ids: list[int] = []
        self.n_wire_links = 0
        self._capsules()

    def _capsules(self) -> None:
        """The capsules of the ring (ring frame) and of the wire (world), as arrays for
        :func:`levels.ring_wire.kernels.ring_wire_distance`: centres, unit axes, half
        lengths (m), and each wire capsule's axis-segment bounding box."""
        n = RING_SEGMENTS
        r = self.ring_radius
        phi = 2.0 * np.pi * (np.arange(n) + 0.5) / n
        self._ring_c = np.ascontiguousarray(
            np.column_stack([r * np.cos(phi), r * np.sin(phi), np.zeros(n)])
        )
        self._ring_d = np.ascontiguousarray(
            np.column_stack([-np.sin(phi), np.cos(phi), np.zeros(n)])
        )
        self._ring_h = np.full(n, r * math.sin(math.pi / n))  # half the chord
        chain = capsule_chain(self.wire)
        a = np.array([ab[0] for ab in chain])
        b = np.array([ab[1] for ab in chain])
        length = np.linalg.norm(b - a, axis=1)
        self._wire_c = np.ascontiguousarray((a + b) / 2.0)
        self._wire_d = np.ascontiguousarray((b - a) / length[:, None])
        self._wire_h = np.ascontiguousarray(length / 2.0)
        self._wire_box = np.ascontiguousarray(np.hstack([np.minimum(a, b), np.maximum(a, b)]))
        # the farthest a point within contact_margin of the ring can be from its centre,
        # beyond a wire capsule's axis: a capsule end's radius, the tube, the wire, the margin
        self._reach = (
            math.hypot(r, float(self._ring_h[0]))
            + self.ring_tube
            + self.wire_radius
            + self.contact_margin
        )

    # -- life cycle -------------------------------------------------------------
    @property
    def is_open(self) -> bool:
        return self._pb is not None

    def open(self) -> None:
        pb = _import_pybullet()

        self._pb = pb
        with _quiet():  # the banner is printed when the first client connects
            self._cid = pb.connect(pb.DIRECT)
        c = self._cid
        # disconnects on close(), or when the world is collected while open
        self._disconnect = weakref.finalize(self, _disconnect, pb, c)
        pb.setGravity(0.0, -9.81, 0.0, physicsClientId=c)
        pb.setPhysicsEngineParameter(numSolverIterations=20, physicsClientId=c)
        self._build_wire(pb, c)
        self._build_ring(pb, c)
        self.jaw_ids = []
        for _ in range(2):
            shape = pb.createCollisionShape(
                pb.GEOM_BOX, halfExtents=self.jaw_half, physicsClientId=c
            )
            self.jaw_ids.append(
                pb.createMultiBody(0.0, shape, -1, (0.0, 0.5, 0.0), physicsClientId=c)
            )
        # jaws never push anything: they only report where they touch the ring
        for jid in self.jaw_ids:
            pb.setCollisionFilterGroupMask(jid, -1, 0, 0, physicsClientId=c)

    def close(self) -> None:
        if self._pb is not None:
            try:
                if self._disconnect is not None:
                    self._disconnect()
            finally:
                self._pb = None
                self._disconnect = None

    def _build_wire(self, pb: Any, c: int) -> None:
        """Static compound bodies of at most 16 capsules each (the 3.2.x child limit).

        One multibody with a link per capsule would also work, but stepping a
        37-link multibody cost 6x more than a few static compound bodies.
        """
        chain = capsule_chain(self.wire)
        self.n_wire_links = len(chain)
        self.wire_ids = []
        self._wire_boxes = []
        rad = self.wire_radius
        for k in range(0, len(chain), MAX_COMPOUND_CHILDREN):
            part = chain[k : k + MAX_COMPOUND_CHILDREN]
            positions, orientations, lengths = [], [], []
            for a, b in part:
                av, bv = np.array(a), np.array(b)
                length = float(np.linalg.norm(bv - av))
                d = tuple(((bv - av) / length).tolist())
                positions.append(tuple(((av + bv) / 2.0).tolist()))
                orientations.append(_xyzw(align_quat((0.0, 0.0, 1.0), d)))
                lengths.append(length)
            shape = pb.createCollisionShapeArray(
                [pb.GEOM_CAPSULE] * len(part),
                radii=[rad] * len(part),
                lengths=lengths,
                collisionFramePositions=positions,
                collisionFrameOrientations=orientations,
                physicsClientId=c,
            )
            body = pb.createMultiBody(0.0, shape, -1, (0.0, 0.0, 0.0), physicsClientId=c)
            pb.changeDynamics(body, -1, lateralFriction=self.friction, physicsClientId=c)
            self.wire_ids.append(body)
            ends = np.array([e for ab in part for e in ab])
            self._wire_boxes.append(
                (tuple((ends.min(axis=0) - rad).tolist()), tuple((ends.max(axis=0) + rad).tolist()))
            )
        self.wire_id = self.wire_ids[0]

    def _build_ring(self, pb: Any, c: int) -> None:
        n = RING_SEGMENTS
        if n > MAX_COMPOUND_CHILDREN:
            raise ValueError(f"a compound shape keeps at most {MAX_COMPOUND_CHILDREN} children")
        r = self.ring_radius
        chord = 2.0 * r * math.sin(math.pi / n)
        positions, orientations = [], []
        for k in range(n):
            phi = 2.0 * math.pi * (k + 0.5) / n
            positions.append((r * math.cos(phi), r * math.sin(phi), 0.0))
            tangent = (-math.sin(phi), math.cos(phi), 0.0)
            orientations.append(_xyzw(align_quat((0.0, 0.0, 1.0), tangent)))
        shape = pb.createCollisionShapeArray(
            [pb.GEOM_CAPSULE] * n,
            radii=[self.ring_tube] * n,
            lengths=[chord] * n,
            collisionFramePositions=positions,
            collisionFrameOrientations=orientations,
            physicsClientId=c,
        )
        self.ring_id = pb.createMultiBody(
            self.ring_mass, shape, -1, (0.0, 0.0, 0.0), physicsClientId=c
        )
        pb.changeDynamics(
            self.ring_id,
            -1,
            lateralFriction=self.friction,
            # some air drag: a ring let go settles instead of swinging on the wire for ever
            linearDamping=0.5,
            angularDamping=0.9,
            physicsClientId=c,
        )

    # -- poses ------------------------------------------------------------------
    def _need(self) -> Any:
        if self._pb is None:
            raise RuntimeError("open() the world first")
        return self._pb

    def set_jaw(self, i: int, p: Sequence[float], q: Sequence[float]) -> None:
        """Move tool ``i``'s gripper box to position ``p`` (m), orientation ``q`` (w, x, y, z)."""
        self._need().resetBasePositionAndOrientation(
            self.jaw_ids[i], p, _xyzw(q), physicsClientId=self._cid
        )

    def place_ring(
        self,
        p: Sequence[float],
        q: Sequence[float],
        v: Sequence[float] = (0.0, 0.0, 0.0),
        w: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> None:
        """Put the ring at ``p`` (m), ``q`` with velocity ``v`` (m/s), ``w`` (rad/s)."""
        pb = self._need()
        pb.resetBasePositionAndOrientation(self.ring_id, p, _xyzw(q), physicsClientId=self._cid)
        pb.resetBaseVelocity(self.ring_id, v, w, physicsClientId=self._cid)

    def ring_pose(self) -> tuple[Vec3, Quat]:
        pos, orn = self._need().getBasePositionAndOrientation(
            self.ring_id, physicsClientId=self._cid
        )
        return (pos[0], pos[1], pos[2]), quat_normalize(_wxyz(orn))

    def ring_velocity(self) -> tuple[Vec3, Vec3]:
        v, w = self._need().getBaseVelocity(self.ring_id, physicsClientId=self._cid)
        return (v[0], v[1], v[2]), (w[0], w[1], w[2])

    def step(self, dt: float) -> None:
        """Advance the free ring's dynamics by ``dt`` s."""
        pb = self._need()
        pb.setTimeStep(dt, physicsClientId=self._cid)
        pb.stepSimulation(physicsClientId=self._cid)

    # -- queries ----------------------------------------------------------------
    def ring_wire_distance(self) -> float:
        """Surface distance ring–wire, m (≤ 0: contact; ``contact_margin`` when farther),
        for the ring where pybullet has it.

        The capsule pairs' distances of pybullet's own query (Bullet's
        ``capsuleCapsuleDistance``), computed by
        :func:`levels.ring_wire.kernels.ring_wire_distance` (~2 µs against ~30–90 µs
        for :meth:`ring_wire_distance_pybullet`, to rounding the same figure).
        """
        pb = self._need()
        (px, py, pz), (x, y, z, w) = pb.getBasePositionAndOrientation(
            self.ring_id, physicsClientId=self._cid
        )
        return kernels.ring_wire_distance(
            px, py, pz, x, y, z, w,
            self._ring_c, self._ring_d, self._ring_h,
            self._wire_c, self._wire_d, self._wire_h, self._wire_box,
            self.ring_tube + self.wire_radius,
            self.contact_margin,
            self._reach,
        )  # fmt: skip

    def ring_wire_distance_pybullet(self) -> float:
        """:meth:`ring_wire_distance` by pybullet's ``getClosestPoints`` (the reference).

        Only the wire bodies whose bounding box comes within the ring's reach
        are asked (a pybullet query per body costs about 8 µs).
        """
        pb = self._need()
        pos, _ = pb.getBasePositionAndOrientation(self.ring_id, physicsClientId=self._cid)
        reach = self.ring_radius + self.ring_tube + self.contact_margin
        best = self.contact_margin
        for body, (lo, hi) in zip(self.wire_ids, self._wire_boxes, strict=True):
            if any(pos[k] < lo[k] - reach or pos[k] > hi[k] + reach for k in range(3)):
                continue
            pts = pb.getClosestPoints(
                self.ring_id, body, self.contact_margin, physicsClientId=self._cid
            )
            for pt in pts:
                if pt[8] < best:
                    best = pt[8]
        return best

    def jaw_ring_distance(self, i: int, margin: float = 0.003) -> float:
        """Surface distance between tool ``i``'s jaws and the ring, m (``margin`` when farther)."""
        pts = self._need().getClosestPoints(
            self.jaw_ids[i], self.ring_id, margin, physicsClientId=self._cid
        )
        if not pts:
            return margin
        return min(p[8] for p in pts)


@contextlib.contextmanager
def _quiet() -> Any:
    """stdout and stderr of this process (the file descriptors: pybullet's C code writes
    there) sent to the null device meanwhile."""
    import os
    import sys

    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in saved:
            os.close(fd)


def _import_pybullet() -> Any:
    """pybullet, imported without its banner ("pybullet build time: ..."): the user's
    terminal (and ``play --json``'s one JSON object) stay clean."""
    with _quiet():
        import pybullet
    return pybullet
