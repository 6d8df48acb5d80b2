"""Wire geometry, the ring's ideal pose and its errors (docs/ring-wire.md, "Geometry").

Frames and units: the *tool space* (where the wire, the ring and the tools
live) in metres, x to the subject's right, y up, z towards the subject.
Orientations are 3x3 rotation matrices here, and rotation vectors (axis times
angle, rad) at the device boundary: the platform's pose convention (position
plus rotation vector). The ring's axis is the ring body's local z.

The wire is a dense polyline with a unit tangent at every vertex; positions
and tangents between vertices are interpolated linearly in arc length ``s``
(m, 0 at the right end). :func:`default_wire` spans all three dimensions and
needs three 90° wrist rotations from each hand (module docstring of
:func:`default_wire`).

Ideal pose (the source's method): take 3 points on the ring, 120° apart on
its centre circle; find the closest wire point to each; their mean arc
length ``s*`` gives the ideal centre ``c(s*)`` on the centre line and the
ideal axis ``±t(s*)`` (the sign nearer the ring's axis: a ring is symmetric
under a half turn about a diameter). For a ring on a straight wire the mean
of the 3 projections is exactly the projection of the centre, whatever the
tilt (the in-plane offsets of 3 points 120° apart sum to zero).

Errors: translation = ``|p − c(s*)|`` (m); rotation = the angle of the
smallest rotation taking the ring's axis onto ``±t(s*)``, ``acos |a·t|`` in
[0, π/2] rad (the spin of the ring about its own axis does not matter).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from devices.base import quat_to_rotvec as base_quat_to_rotvec
from devices.base import rotvec_to_quat as base_rotvec_to_quat
from levels.ring_wire import kernels

#: ring radius used for the 3 probe points when none is given, m (centre circle)
DEFAULT_RING_RADIUS = 0.006


class Wire:
    """A wire as a dense polyline with unit tangents at the vertices.

    Args:
        points: (N, 3) vertices, m, N ≥ 2, consecutive vertices distinct.
        tangents: (N, 3) tangents at the vertices (normalised here); default:
            the direction of the adjacent segments (averaged at inner vertices).
    """

    def __init__(self, points: np.ndarray, tangents: np.ndarray | None = None) -> None:
        p = np.asarray(points, dtype=float)
        if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 2 or not np.isfinite(p).all():
            raise ValueError(f"wire points must be a finite (N >= 2, 3) array, got {p.shape}")
        seg = np.diff(p, axis=0)
        seg_len = np.linalg.norm(seg, axis=1)
        if not (seg_len > 1e-12).all():
            raise ValueError("consecutive wire points must differ")
        if tangents is None:
            d = seg / seg_len[:, None]
            t = np.vstack([d[:1], d[:-1] + d[1:], d[-1:]])
        else:
            t = np.asarray(tangents, dtype=float)
            if t.shape != p.shape:
                raise ValueError("tangents must have the shape of points")
        t = t / np.linalg.norm(t, axis=1)[:, None]
        self.points = p
        self.tangents = t
        self._a = p[:-1]
        self._d = seg
        self._l2 = seg_len * seg_len
        self.s = np.concatenate(([0.0], np.cumsum(seg_len)))
        self.length = float(self.s[-1])
        # cached for closest(): transposes, a·d, |a|², segment start arc lengths
        self._dt = np.ascontiguousarray(seg.T)
        self._at = np.ascontiguousarray(p[:-1].T)
        self._ad = np.einsum("ij,ij->i", p[:-1], seg)
        self._aa = np.einsum("ij,ij->i", p[:-1], p[:-1])
        self._s0 = self.s[:-1]
        self._seg_len = seg_len
        self._s_list = self.s.tolist()
        self._p_list = p.tolist()
        self._t_list = t.tolist()
        # for the compiled ideal pose (kernels.ideal_pose): C-ordered copies, an output
        self._pts_c = np.ascontiguousarray(p)
        self._tan_c = np.ascontiguousarray(t)
        self._s_c = np.ascontiguousarray(self.s)
        self._ideal_out = np.zeros(kernels.IDEAL_OUT)

    # -- along the wire ------------------------------------------------------
    def _locate(self, s: float) -> tuple[int, float]:
        s = min(max(float(s), 0.0), self.length)
        i = bisect.bisect_right(self._s_list, s) - 1
        i = min(max(i, 0), len(self._s_list) - 2)
        s0, s1 = self._s_list[i], self._s_list[i + 1]
        return i, (s - s0) / (s1 - s0)

    def point_tuple(self, s: float) -> tuple[float, float, float]:
        """Centre-line point at arc length ``s`` (m, clamped), as a tuple."""
        i, u = self._locate(s)
        a, b = self._p_list[i], self._p_list[i + 1]
        return (a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1]), a[2] + u * (b[2] - a[2]))

    def tangent_tuple(self, s: float) -> tuple[float, float, float]:
        """Unit tangent at arc length ``s`` towards increasing ``s``, as a tuple."""
        i, u = self._locate(s)
        a, b = self._t_list[i], self._t_list[i + 1]
        x = a[0] + u * (b[0] - a[0])
        y = a[1] + u * (b[1] - a[1])
        z = a[2] + u * (b[2] - a[2])
        n = math.sqrt(x * x + y * y + z * z)
        return (x / n, y / n, z / n)

    def point(self, s: float) -> np.ndarray:
        """Centre-line point at arc length ``s`` (m, clamped to [0, length])."""
        return np.array(self.point_tuple(s))

    def tangent(self, s: float) -> np.ndarray:
        """Unit tangent at arc length ``s``, pointing towards increasing ``s``."""
        return np.array(self.tangent_tuple(s))

    # -- closest points ------------------------------------------------------
    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Closest centre-line points to each of ``points`` ((k, 3) or (3,), m).

        Returns ``(s, q, d)``: arc lengths (k,), closest points (k, 3) and
        distances (k,) to the centre line, m. One pass over every segment:
        ``|p − a − u d|² = |p|² − 2 p·a + |a|² − 2u (p·d − a·d) + u² |d|²``
        with ``u`` the clipped projection, from two matrix products.
        """
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        pd = p @ self._dt  # (k, N-1)
        pd -= self._ad
        u = pd / self._l2
        np.clip(u, 0.0, 1.0, out=u)
        d2 = (p * p).sum(axis=1)[:, None] - 2.0 * (p @ self._at) + self._aa
        d2 -= 2.0 * u * pd
        d2 += u * u * self._l2
        idx = d2.argmin(axis=1)
        rows = np.arange(p.shape[0])
        uu = u[rows, idx]
        q = self._a[idx] + uu[:, None] * self._d[idx]
        s = self._s0[idx] + uu * self._seg_len[idx]
        return s, q, np.sqrt(np.maximum(d2[rows, idx], 0.0))

    def _seg_d2(self, i: int, px: float, py: float, pz: float) -> tuple[float, float]:
        """Squared distance from a point to segment ``i`` and the clipped parameter u."""
        ax, ay, az = self._p_list[i]
        bx, by, bz = self._p_list[i + 1]
        dx, dy, dz = bx - ax, by - ay, bz - az
        rx, ry, rz = px - ax, py - ay, pz - az
        u = (rx * dx + ry * dy + rz * dz) / (dx * dx + dy * dy + dz * dz)
        if u < 0.0:
            u = 0.0
        elif u > 1.0:
            u = 1.0
        ex, ey, ez = rx - u * dx, ry - u * dy, rz - u * dz
        return ex * ex + ey * ey + ez * ez, u

    def closest_near(
        self, points: Sequence[Sequence[float]], s_hint: float, max_distance: float
    ) -> list[float] | None:
        """Arc lengths of the closest points by a local descent from ``s_hint`` (m).

        A ring moves a few µm per tick, so last tick's arc length is a good
        start: from its segment the search steps to a neighbouring segment
        while that one is nearer (three or four segments per point). Closer
        to the centre line than its bend radius and its reach (the distance
        between pieces of the wire) the nearest point is unique, so this
        finds it; a point farther than ``max_distance`` (m) gives None (use
        :meth:`closest`).
        """
        sl = self._s_list
        last = len(sl) - 2
        i_start = min(max(bisect.bisect_right(sl, s_hint) - 1, 0), last)
        out = []
        seg = self._seg_d2
        for px, py, pz in points:
            i = i_start
            d2, u = seg(i, px, py, pz)
            step = 0  # the direction of the descent once it has started
            while True:
                moved = False
                for j in (i - 1, i + 1) if step == 0 else (i + step,):
                    if 0 <= j <= last:
                        d2n, un = seg(j, px, py, pz)
                        if d2n < d2:
                            step = j - i
                            i, d2, u = j, d2n, un
                            moved = True
                            break
                if not moved:
                    break
            if d2 > max_distance * max_distance:
                return None
            out.append(sl[i] + u * (sl[i + 1] - sl[i]))
        return out

    def distance(self, point: Sequence[float]) -> float:
        """Distance from ``point`` to the centre line, m."""
        return float(self.closest(np.asarray(point, dtype=float))[2][0])


# -- building wires -------------------------------------------------------------


def filleted_polyline(corners: Sequence[Sequence[float]], radius: float, step: float) -> Wire:
    """A wire through ``corners`` (m) with each inner corner rounded by a circular arc.

    Args:
        corners: (M, 3) corner points, M ≥ 2.
        radius: fillet radius, m (> 0); each straight piece must be long enough
            for the fillets at its two ends.
        step: arc sampling step, m (> 0): chord error ``step²/(8 radius)``.
    """
    c = np.asarray(corners, dtype=float)
    if radius <= 0 or step <= 0:
        raise ValueError("radius and step must be > 0")
    pts: list[np.ndarray] = [c[0]]
    tans: list[np.ndarray] = []
    d_prev = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    tans.append(d_prev)
    for k in range(1, len(c) - 1):
        d_in = (c[k] - c[k - 1]) / np.linalg.norm(c[k] - c[k - 1])
        d_out = (c[k + 1] - c[k]) / np.linalg.norm(c[k + 1] - c[k])
        cos_t = float(np.clip(d_in @ d_out, -1.0, 1.0))
        theta = math.acos(cos_t)  # turning angle
        if theta < 1e-9:
            continue
        back = radius * math.tan(theta / 2.0)  # corner to tangent points
        a = c[k] - back * d_in
        n = d_out - cos_t * d_in  # in-plane normal towards the centre of the arc
        n /= np.linalg.norm(n)
        centre = a + radius * n
        m = max(2, math.ceil(radius * theta / step))
        for j in range(m + 1):
            phi = theta * j / m
            # arc from a to b about centre: start vector −n, rotate towards d_in
            pts.append(centre + radius * (-math.cos(phi) * n + math.sin(phi) * d_in))
            tans.append(math.cos(phi) * d_in + math.sin(phi) * n)
    pts.append(c[-1])
    tans.append((c[-1] - c[-2]) / np.linalg.norm(c[-1] - c[-2]))
    return Wire(np.array(pts), np.array(tans))


#: corner points of the default wire, m (tool space); see :func:`default_wire`
DEFAULT_CORNERS: tuple[tuple[float, float, float], ...] = (
    (0.100, 0.000, 0.000),
    (0.060, 0.000, 0.000),
    (0.060, 0.050, 0.000),
    (0.060, 0.050, 0.050),
    (-0.060, 0.050, 0.050),
    (-0.060, 0.000, 0.050),
    (-0.060, 0.000, 0.000),
    (-0.100, 0.000, 0.000),
)


def default_wire(fillet_radius: float = 0.015, step: float = 0.002) -> Wire:
    """The game's wire, 0.2 m wide in tool space (0.4 m at the hand).

    From the right end it runs along −x, turns up (+y), towards the subject
    (+z), left (−x) through the middle, down (−y), away (−z) and left (−x)
    to the left end: every turn is 90°, so each hand needs three 90° wrist
    rotations on its half, and the wire spans all three dimensions.
    """
    return filleted_polyline(DEFAULT_CORNERS, fillet_radius, step)


def straight_wire(a: Sequence[float], b: Sequence[float]) -> Wire:
    """A straight wire from ``a`` to ``b`` (m)."""
    return Wire(np.array([a, b], dtype=float))


def helix_wire(radius: float, pitch: float, turns: float, step: float = 0.0005) -> Wire:
    """A helix about z: ``(r cos φ, r sin φ, pitch φ/2π)``, φ in [0, 2π turns], m.

    Vertices every ``step`` m of arc with the exact analytic tangents.
    """
    c = pitch / (2.0 * math.pi)
    speed = math.hypot(radius, c)  # ds/dφ
    n = max(2, math.ceil(2.0 * math.pi * turns * speed / step) + 1)
    phi = np.linspace(0.0, 2.0 * math.pi * turns, n)
    pts = np.column_stack([radius * np.cos(phi), radius * np.sin(phi), c * phi])
    tans = np.column_stack([-radius * np.sin(phi), radius * np.cos(phi), np.full(n, c)])
    return Wire(pts, tans)


# -- rotations --------------------------------------------------------------------
# Quaternions are (w, x, y, z) tuples of floats, unit norm; rotation vectors are
# axis times angle in rad: the platform's pose convention, whose conversions are
# devices.base.rotvec_to_quat / quat_to_rotvec (used here for arrays and
# matrices). The tick runs six conversions per control step (tool and ring
# poses in and out of the Sample); for those, rotvec_to_quat and
# quat_to_rotvec_tuple are scalar mirrors of devices.base's (same formulas,
# same hemisphere w >= 0): 0.4 and 0.8 µs against 5 and 11 µs for the numpy
# versions on a 3-vector, measured under load. tests/ring_wire checks they
# agree with devices.base to 1e-12.

Quat = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]
IDENTITY: Quat = (1.0, 0.0, 0.0, 0.0)


def quat_mul(a: Sequence[float], b: Sequence[float]) -> Quat:
    """Hamilton product ``a ⊗ b`` (apply b, then a)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_conj(q: Sequence[float]) -> Quat:
    return (q[0], -q[1], -q[2], -q[3])


def quat_normalize(q: Sequence[float]) -> Quat:
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not (n > 0.0 and math.isfinite(n)):
        raise ValueError("quaternion must be finite and non-zero")
    return (w / n, x / n, y / n, z / n)


def quat_rotate(q: Sequence[float], v: Sequence[float]) -> Vec3:
    """``R(q) v`` for a unit quaternion ``q``."""
    w, x, y, z = q
    vx, vy, vz = v
    # t = 2 q_vec × v;  v' = v + w t + q_vec × t
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (
        vx + w * tx + (y * tz - z * ty),
        vy + w * ty + (z * tx - x * tz),
        vz + w * tz + (x * ty - y * tx),
    )


def quat_axes(q: Sequence[float]) -> tuple[Vec3, Vec3, Vec3]:
    """The local x, y, z axes of ``q`` in the world (the columns of ``R(q)``)."""
    w, x, y, z = q
    return (
        (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)),
        (2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + w * x)),
        (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)),
    )


def quat_to_matrix(q: Sequence[float]) -> np.ndarray:
    ex, ey, ez = quat_axes(q)
    return np.column_stack([ex, ey, ez])


def quat_nlerp(a: Sequence[float], b: Sequence[float], k: float) -> Quat:
    """Normalised linear interpolation from ``a`` (k = 0) to ``b`` (k = 1), shorter arc."""
    dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
    sgn = 1.0 if dot >= 0.0 else -1.0
    return quat_normalize(tuple(a[i] + k * (sgn * b[i] - a[i]) for i in range(4)))


def rotvec_to_quat(rv: Sequence[float]) -> Quat:
    """Unit quaternion (w, x, y, z) of a rotation vector (rad); the scalar mirror of
    ``devices.base.rotvec_to_quat`` for the tick (see the note above)."""
    x, y, z = rv
    th2 = x * x + y * y + z * z
    if th2 < 1e-24:
        return quat_normalize((1.0, 0.5 * x, 0.5 * y, 0.5 * z))
    th = math.sqrt(th2)
    s = math.sin(0.5 * th) / th
    return (math.cos(0.5 * th), x * s, y * s, z * s)


def quat_to_rotvec(q: Sequence[float]) -> np.ndarray:
    """Rotation vector (rad, angle in [0, π]) of a quaternion (w, x, y, z): the platform's."""
    return base_quat_to_rotvec(q)


def quat_to_rotvec_tuple(q: Sequence[float]) -> Vec3:
    """Rotation vector (rad, angle in [0, π]) of a unit quaternion; the scalar mirror of
    ``devices.base.quat_to_rotvec`` for the tick (see the note above)."""
    w, x, y, z = q
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    sn = math.sqrt(x * x + y * y + z * z)
    if sn < 1e-12:
        return (2.0 * x, 2.0 * y, 2.0 * z)
    k = 2.0 * math.atan2(sn, w) / sn
    return (x * k, y * k, z * k)


def rotvec_to_matrix(rv: Sequence[float]) -> np.ndarray:
    """Rotation matrix of a rotation vector (rad), by the platform's conversion."""
    return quat_to_matrix(tuple(base_rotvec_to_quat(rv).tolist()))


def matrix_to_quat(m: np.ndarray) -> Quat:
    """Unit quaternion (w, x, y, z), w ≥ 0, of a rotation matrix (Shepperd's method)."""
    r = np.asarray(m, dtype=float).tolist()
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = (0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s)
    elif r00 > r11 and r00 > r22:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        q = ((r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s)
    elif r11 > r22:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
        q = ((r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
        q = ((r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s)
    q = quat_normalize(q)
    return q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])


def matrix_to_rotvec(m: np.ndarray) -> np.ndarray:
    """Rotation vector (rad, angle in [0, π]) of a rotation matrix."""
    return quat_to_rotvec(matrix_to_quat(m))


def align_quat(a: Sequence[float], b: Sequence[float]) -> Quat:
    """The smallest rotation taking unit vector ``a`` onto unit vector ``b``.

    ``q ∝ (1 + a·b, a × b)``; for opposite vectors a half turn about an axis
    perpendicular to ``a``.
    """
    ax, ay, az = a
    bx, by, bz = b
    d = ax * bx + ay * by + az * bz
    cx, cy, cz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    if d < -1.0 + 1e-12:
        # half turn about the axis perpendicular to a nearest to x or y
        px, py, pz = (0.0, az, -ay) if abs(ax) < 0.9 else (-az, 0.0, ax)
        n = math.sqrt(px * px + py * py + pz * pz)
        return (0.0, px / n, py / n, pz / n)
    return quat_normalize((1.0 + d, cx, cy, cz))


def align_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (matrix) taking unit vector ``a`` onto unit vector ``b``."""
    return quat_to_matrix(align_quat(tuple(float(v) for v in a), tuple(float(v) for v in b)))


# -- the ideal pose ------------------------------------------------------------------


@dataclass(frozen=True, init=False)
class IdealPose:
    """Where the ring should be.

    Attributes:
        s: arc length of the ideal centre, m.
        position: ideal centre on the centre line, m.
        axis: ideal ring axis, the wire tangent signed towards the ring's axis.
        correction: the smallest rotation taking the ring's axis onto ``axis``
            (quaternion, world frame).
        rotation: ideal orientation, ``correction ⊗ q_ring`` (quaternion).
        translation_error: ``|p − position|``, m.
        rotation_error: angle between the ring's axis and ``axis``, rad in [0, π/2].
    """

    s: float
    position: Vec3
    axis: Vec3
    correction: Quat
    rotation: Quat
    translation_error: float
    rotation_error: float

    def __init__(
        self,
        s: float,
        position: Vec3,
        axis: Vec3,
        correction: Quat,
        rotation: Quat,
        translation_error: float,
        rotation_error: float,
    ) -> None:
        # made every tick the ring is carried: the fields go straight into the
        # instance dict (a third of the frozen dataclass's own __init__)
        d = self.__dict__
        d["s"] = s
        d["position"] = position
        d["axis"] = axis
        d["correction"] = correction
        d["rotation"] = rotation
        d["translation_error"] = translation_error
        d["rotation_error"] = rotation_error


def ring_probe_points(
    position: Sequence[float], q: Sequence[float], radius: float
) -> tuple[Vec3, Vec3, Vec3]:
    """3 points on the ring's centre circle, 120° apart, m."""
    ex, ey, _ = quat_axes(q)
    px, py, pz = position
    c, s = -0.5 * radius, 0.8660254037844386 * radius  # cos, sin of 120°
    return (
        (px + radius * ex[0], py + radius * ex[1], pz + radius * ex[2]),
        (px + c * ex[0] + s * ey[0], py + c * ex[1] + s * ey[1], pz + c * ex[2] + s * ey[2]),
        (px + c * ex[0] - s * ey[0], py + c * ex[1] - s * ey[1], pz + c * ex[2] - s * ey[2]),
    )


def ideal_pose(
    wire: Wire,
    position: Sequence[float],
    q_ring: Sequence[float],
    ring_radius: float = DEFAULT_RING_RADIUS,
    s_hint: float | None = None,
) -> IdealPose:
    """Ideal ring pose for a ring at ``position`` (m) with orientation ``q_ring`` (w, x, y, z).

    Mean arc length of the closest wire points to 3 ring points (module
    docstring), the centre line there, the tangent signed towards the ring's
    axis (local z), and the translation and rotation errors. ``s_hint`` (m):
    the last known arc length, to search only near it (same result). With a
    hint the whole computation runs compiled (:func:`levels.ring_wire.kernels.ideal_pose`,
    the same operations as below); without one, or when a probe point is far from
    where the hint leads, as below.
    """
    if s_hint is not None and math.isfinite(s_hint):
        w, x, y, z = q_ring
        out = wire._ideal_out
        status = kernels.ideal_pose(
            wire._pts_c, wire._tan_c, wire._s_c,
            float(position[0]), float(position[1]), float(position[2]),
            float(w), float(x), float(y), float(z),
            float(ring_radius), float(s_hint), float(ring_radius) + 0.006, out,
        )  # fmt: skip
        if status == kernels.IDEAL_OK:
            v = out.tolist()
            return IdealPose(
                v[0], (v[1], v[2], v[3]), (v[4], v[5], v[6]), (v[7], v[8], v[9], v[10]),
                (v[11], v[12], v[13], v[14]), v[15], v[16],
            )  # fmt: skip
    return ideal_pose_py(wire, position, q_ring, ring_radius, s_hint)


def ideal_pose_py(
    wire: Wire,
    position: Sequence[float],
    q_ring: Sequence[float],
    ring_radius: float = DEFAULT_RING_RADIUS,
    s_hint: float | None = None,
) -> IdealPose:
    """:func:`ideal_pose` in plain Python: the reference of its compiled path, and the
    path without a hint."""
    px, py, pz = (float(v) for v in position)
    q = quat_normalize(tuple(float(v) for v in q_ring))
    probes = ring_probe_points((px, py, pz), q, ring_radius)
    near = None
    if s_hint is not None and math.isfinite(s_hint):
        near = wire.closest_near(probes, s_hint, ring_radius + 0.006)
    if near is not None:
        s = (near[0] + near[1] + near[2]) / 3.0
    else:
        s_probe, _, _ = wire.closest(np.array(probes))
        s = float(s_probe.sum()) / 3.0
    c = wire.point_tuple(s)
    tx, ty, tz = wire.tangent_tuple(s)
    a = quat_axes(q)[2]
    dot = a[0] * tx + a[1] * ty + a[2] * tz
    if dot < 0.0:
        tx, ty, tz, dot = -tx, -ty, -tz, -dot
    corr = align_quat(a, (tx, ty, tz))
    dx, dy, dz = px - c[0], py - c[1], pz - c[2]
    return IdealPose(
        s=s,
        position=c,
        axis=(tx, ty, tz),
        correction=corr,
        rotation=quat_normalize(quat_mul(corr, q)),
        translation_error=math.sqrt(dx * dx + dy * dy + dz * dz),
        rotation_error=math.acos(min(dot, 1.0)),
    )


def frame_along(t: Sequence[float]) -> Quat:
    """An orientation whose local z is the unit vector ``t`` (a ring on the wire)."""
    z = np.asarray(t, dtype=float)
    z = z / np.linalg.norm(z)
    helper = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return matrix_to_quat(np.column_stack([x, y, z]))
