"""Compiled inner loops of ring-wire (numba; docs/ring-wire.md, "Speed").

- :func:`ring_wire_distance`: the surface distance between the ring and the
  wire as the pybullet world builds them (:mod:`levels.ring_wire.world`): the
  ring a chain of ``RING_SEGMENTS`` capsules, the wire a chain of capsules.
  For two capsules pybullet (Bullet's ``capsuleCapsuleDistance``) takes the
  closest points of their axis segments and subtracts both radii; this is the
  same computation, over every pair within reach, in one call (~2 µs against
  ~30–90 µs for ``getClosestPoints`` on the wire's compound bodies). The two
  agree to rounding (~1e-17 m, tests/ring_wire/test_ring_wire_kernels.py).
- :func:`closest_near`: the local descent of
  :meth:`levels.ring_wire.geometry.Wire.closest_near` (the closest wire
  point to each of the ring's 3 probe points, starting from last tick's arc
  length), the same operations in the same order.

Each has an explicit signature (compiled or loaded from numba's cache at
import, never mid-session), works on float arrays its caller packs, and has a
test against its own Python source (``.py_func``); ``NUMBA_DISABLE_JIT=1``
runs them as plain Python.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# -- ring-wire distance (world.py) ----------------------------------------------------


@njit(cache=True)
def _clamp(t: float, h: float) -> float:
    if t < -h:
        return -h
    if t > h:
        return h
    return t


@njit(
    "float64(float64, float64, float64, float64, float64, float64, float64, float64[:, ::1],"
    " float64[:, ::1], float64[::1], float64[:, ::1], float64[:, ::1], float64[::1],"
    " float64[:, ::1], float64, float64, float64)",
    cache=True,
)
def ring_wire_distance(
    px: float,
    py: float,
    pz: float,
    x: float,
    y: float,
    z: float,
    w: float,
    ring_c: np.ndarray,
    ring_d: np.ndarray,
    ring_h: np.ndarray,
    wire_c: np.ndarray,
    wire_d: np.ndarray,
    wire_h: np.ndarray,
    wire_box: np.ndarray,
    radii: float,
    margin: float,
    reach: float,
) -> float:
    """Smallest surface distance (m) between the ring's capsules and the wire's, at most
    ``margin`` (≤ 0: contact).

    ``px, py, pz`` the ring's position (m) and ``x, y, z, w`` its orientation (a
    quaternion in pybullet's order, not necessarily of unit length);
    ``ring_c``/``ring_d`` (k, 3) its capsules' centres (m) and unit axes in
    the ring frame, ``ring_h`` (k,) their half lengths (m); ``wire_c``/``wire_d``
    (m, 3) the wire capsules' centres and unit axes in the world, ``wire_h`` (m,)
    their half lengths and ``wire_box`` (m, 6) their axis segments' bounding boxes
    (lo, hi); ``radii`` the sum of both capsule radii (m); ``reach`` (m) the
    farthest from the ring's centre that a point within ``margin`` of a ring
    capsule's surface can lie, plus the wire's radius: a wire capsule whose box is
    farther than that from the ring's centre on some axis is skipped.

    Per pair (A a ring capsule, B a wire capsule; Bullet's segmentsClosestPoints):
    with T = c_B − c_A, the line parameter t_A = (d_A·T − (d_B·T)(d_A·d_B)) /
    (1 − (d_A·d_B)²) clamped to ±h_A, then t_B = t_A (d_A·d_B) − d_B·T clamped to
    ±h_B (and t_A again from t_B when t_B was clamped); the distance is
    |T − t_A d_A + t_B d_B| − radii.
    """
    # rotation matrix of q (Bullet's btMatrix3x3::setRotation)
    s = 2.0 / (x * x + y * y + z * z + w * w)
    xs, ys, zs = x * s, y * s, z * s
    wx, wy, wz = w * xs, w * ys, w * zs
    xx, xy, xz = x * xs, x * ys, x * zs
    yy, yz, zz = y * ys, y * zs, z * zs
    r00, r01, r02 = 1.0 - (yy + zz), xy - wz, xz + wy
    r10, r11, r12 = xy + wz, 1.0 - (xx + zz), yz - wx
    r20, r21, r22 = xz - wy, yz + wx, 1.0 - (xx + yy)
    n_ring = ring_c.shape[0]
    best = margin
    for j in range(wire_c.shape[0]):
        if (
            px < wire_box[j, 0] - reach
            or px > wire_box[j, 3] + reach
            or py < wire_box[j, 1] - reach
            or py > wire_box[j, 4] + reach
            or pz < wire_box[j, 2] - reach
            or pz > wire_box[j, 5] + reach
        ):
            continue
        bx, by, bz = wire_c[j, 0], wire_c[j, 1], wire_c[j, 2]
        ex, ey, ez = wire_d[j, 0], wire_d[j, 1], wire_d[j, 2]
        hb = wire_h[j]
        for k in range(n_ring):
            lx, ly, lz = ring_c[k, 0], ring_c[k, 1], ring_c[k, 2]
            ax = r00 * lx + r01 * ly + r02 * lz + px
            ay = r10 * lx + r11 * ly + r12 * lz + py
            az = r20 * lx + r21 * ly + r22 * lz + pz
            ux, uy, uz = ring_d[k, 0], ring_d[k, 1], ring_d[k, 2]
            dx = r00 * ux + r01 * uy + r02 * uz
            dy = r10 * ux + r11 * uy + r12 * uz
            dz = r20 * ux + r21 * uy + r22 * uz
            ha = ring_h[k]
            tx, ty, tz = bx - ax, by - ay, bz - az
            ab = dx * ex + dy * ey + dz * ez
            at = dx * tx + dy * ty + dz * tz
            bt = ex * tx + ey * ty + ez * tz
            denom = 1.0 - ab * ab
            ta = 0.0 if denom == 0.0 else _clamp((at - bt * ab) / denom, ha)
            tb = ta * ab - bt
            if tb < -hb:
                tb = -hb
                ta = _clamp(tb * ab + at, ha)
            elif tb > hb:
                tb = hb
                ta = _clamp(tb * ab + at, ha)
            vx = tx - dx * ta + ex * tb
            vy = ty - dy * ta + ey * tb
            vz = tz - dz * ta + ez * tb
            d = math.sqrt(vx * vx + vy * vy + vz * vz) - radii
            if d < best:
                best = d
    return best


# -- the ideal pose (geometry.py) ------------------------------------------------------

#: slots of :func:`ideal_pose`'s output vector
(
    I_S,  # arc length of the ideal centre, m
    I_C,  # ideal centre (3 slots), m
    _I_C1,
    _I_C2,
    I_T,  # ideal axis (3 slots)
    _I_T1,
    _I_T2,
    I_CORR,  # correction quaternion w, x, y, z (4 slots)
    _I_CORR1,
    _I_CORR2,
    _I_CORR3,
    I_ROT,  # ideal orientation w, x, y, z (4 slots)
    _I_ROT1,
    _I_ROT2,
    _I_ROT3,
    I_TERR,  # translation error, m
    I_RERR,  # rotation error, rad
    IDEAL_OUT,
) = range(18)
#: :func:`ideal_pose` results
IDEAL_OK, IDEAL_FAR, IDEAL_BAD_QUAT = 0, 1, 2


@njit("UniTuple(float64, 2)(float64[:, ::1], int64, float64, float64, float64)", cache=True)
def _seg_d2(pts: np.ndarray, i: int, px: float, py: float, pz: float) -> tuple[float, float]:
    """geometry.Wire._seg_d2: squared distance to segment ``i`` and its clipped u."""
    ax, ay, az = pts[i, 0], pts[i, 1], pts[i, 2]
    bx, by, bz = pts[i + 1, 0], pts[i + 1, 1], pts[i + 1, 2]
    dx, dy, dz = bx - ax, by - ay, bz - az
    rx, ry, rz = px - ax, py - ay, pz - az
    u = (rx * dx + ry * dy + rz * dz) / (dx * dx + dy * dy + dz * dz)
    if u < 0.0:
        u = 0.0
    elif u > 1.0:
        u = 1.0
    ex, ey, ez = rx - u * dx, ry - u * dy, rz - u * dz
    return ex * ex + ey * ey + ez * ez, u


@njit(
    "int64(float64[:, ::1], float64[:, ::1], float64[::1], float64, float64, float64, float64,"
    " float64, float64, float64, float64, float64, float64, float64[::1])",
    cache=True,
)
def ideal_pose(
    pts: np.ndarray,
    tangents: np.ndarray,
    sl: np.ndarray,
    px: float,
    py: float,
    pz: float,
    w: float,
    x: float,
    y: float,
    z: float,
    radius: float,
    s_hint: float,
    max_distance: float,
    out: np.ndarray,
) -> int:
    """:func:`levels.ring_wire.geometry.ideal_pose` for a ring at (px, py, pz) m with
    orientation (w, x, y, z) and a finite ``s_hint``, by the local descent of
    ``Wire.closest_near`` (``max_distance`` m): the same operations in the same
    order. The wire: ``pts``/``tangents`` (N, 3) its vertices and unit tangents,
    ``sl`` (N,) their arc lengths (m). Writes the :data:`I_S`.. slots of ``out``
    and returns :data:`IDEAL_OK`; :data:`IDEAL_FAR` when a probe point lies
    farther than ``max_distance`` from its local minimum (the caller takes the
    global search), :data:`IDEAL_BAD_QUAT` for a zero or non-finite quaternion."""
    # quat_normalize
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not (n > 0.0 and math.isfinite(n)):
        return IDEAL_BAD_QUAT
    w, x, y, z = w / n, x / n, y / n, z / n
    # ring_probe_points: the local x, y axes (quat_axes)
    ex0 = 1.0 - 2.0 * (y * y + z * z)
    ex1 = 2.0 * (x * y + w * z)
    ex2 = 2.0 * (x * z - w * y)
    ey0 = 2.0 * (x * y - w * z)
    ey1 = 1.0 - 2.0 * (x * x + z * z)
    ey2 = 2.0 * (y * z + w * x)
    c = -0.5 * radius
    sn = 0.8660254037844386 * radius
    probes = np.empty((3, 3))
    probes[0, 0], probes[0, 1], probes[0, 2] = (
        px + radius * ex0,
        py + radius * ex1,
        pz + radius * ex2,
    )
    probes[1, 0] = px + c * ex0 + sn * ey0
    probes[1, 1] = py + c * ex1 + sn * ey1
    probes[1, 2] = pz + c * ex2 + sn * ey2
    probes[2, 0] = px + c * ex0 - sn * ey0
    probes[2, 1] = py + c * ex1 - sn * ey1
    probes[2, 2] = pz + c * ex2 - sn * ey2
    # Wire.closest_near
    last = sl.shape[0] - 2
    i_start = min(max(int(np.searchsorted(sl, s_hint, side="right")) - 1, 0), last)
    near = np.empty(3)
    for k in range(3):
        qx, qy, qz = probes[k, 0], probes[k, 1], probes[k, 2]
        i = i_start
        d2, u = _seg_d2(pts, i, qx, qy, qz)
        step = 0
        while True:
            moved = False
            if step == 0:
                for j in (i - 1, i + 1):
                    if 0 <= j <= last:
                        d2n, un = _seg_d2(pts, j, qx, qy, qz)
                        if d2n < d2:
                            step = j - i
                            i, d2, u = j, d2n, un
                            moved = True
                            break
            else:
                j = i + step
                if 0 <= j <= last:
                    d2n, un = _seg_d2(pts, j, qx, qy, qz)
                    if d2n < d2:
                        i, d2, u = j, d2n, un
                        moved = True
            if not moved:
                break
        if d2 > max_distance * max_distance:
            return IDEAL_FAR
        near[k] = sl[i] + u * (sl[i + 1] - sl[i])
    s = (near[0] + near[1] + near[2]) / 3.0
    # Wire.point_tuple and tangent_tuple (_locate)
    length = sl[sl.shape[0] - 1]
    sc = s  # min(max(s, 0.0), length) as Python evaluates it
    if sc < 0.0:
        sc = 0.0
    if length < sc:
        sc = length
    i = min(max(int(np.searchsorted(sl, sc, side="right")) - 1, 0), sl.shape[0] - 2)
    uu = (sc - sl[i]) / (sl[i + 1] - sl[i])
    c0 = pts[i, 0] + uu * (pts[i + 1, 0] - pts[i, 0])
    c1 = pts[i, 1] + uu * (pts[i + 1, 1] - pts[i, 1])
    c2 = pts[i, 2] + uu * (pts[i + 1, 2] - pts[i, 2])
    tx = tangents[i, 0] + uu * (tangents[i + 1, 0] - tangents[i, 0])
    ty = tangents[i, 1] + uu * (tangents[i + 1, 1] - tangents[i, 1])
    tz = tangents[i, 2] + uu * (tangents[i + 1, 2] - tangents[i, 2])
    tn = math.sqrt(tx * tx + ty * ty + tz * tz)
    tx, ty, tz = tx / tn, ty / tn, tz / tn
    # the ring's axis (quat_axes, local z), the tangent signed towards it
    a0 = 2.0 * (x * z + w * y)
    a1 = 2.0 * (y * z - w * x)
    a2 = 1.0 - 2.0 * (x * x + y * y)
    dot = a0 * tx + a1 * ty + a2 * tz
    if dot < 0.0:
        tx, ty, tz, dot = -tx, -ty, -tz, -dot
    # align_quat(a, t)
    d = a0 * tx + a1 * ty + a2 * tz
    cx, cy, cz = a1 * tz - a2 * ty, a2 * tx - a0 * tz, a0 * ty - a1 * tx
    if d < -1.0 + 1e-12:
        if abs(a0) < 0.9:
            hx, hy, hz = 0.0, a2, -a1
        else:
            hx, hy, hz = -a2, 0.0, a0
        hn = math.sqrt(hx * hx + hy * hy + hz * hz)
        kw, kx, ky, kz = 0.0, hx / hn, hy / hn, hz / hn
    else:
        kw, kx, ky, kz = 1.0 + d, cx, cy, cz
        kn = math.sqrt(kw * kw + kx * kx + ky * ky + kz * kz)
        if not (kn > 0.0 and math.isfinite(kn)):
            return IDEAL_BAD_QUAT
        kw, kx, ky, kz = kw / kn, kx / kn, ky / kn, kz / kn
    # rotation = quat_normalize(quat_mul(corr, q))
    rw = kw * w - kx * x - ky * y - kz * z
    rx = kw * x + kx * w + ky * z - kz * y
    ry = kw * y - kx * z + ky * w + kz * x
    rz = kw * z + kx * y - ky * x + kz * w
    rn = math.sqrt(rw * rw + rx * rx + ry * ry + rz * rz)
    if not (rn > 0.0 and math.isfinite(rn)):
        return IDEAL_BAD_QUAT
    dx, dy, dz = px - c0, py - c1, pz - c2
    out[I_S] = s
    out[I_C], out[I_C + 1], out[I_C + 2] = c0, c1, c2
    out[I_T], out[I_T + 1], out[I_T + 2] = tx, ty, tz
    out[I_CORR], out[I_CORR + 1], out[I_CORR + 2], out[I_CORR + 3] = kw, kx, ky, kz
    out[I_ROT], out[I_ROT + 1] = rw / rn, rx / rn
    out[I_ROT + 2], out[I_ROT + 3] = ry / rn, rz / rn
    out[I_TERR] = math.sqrt(dx * dx + dy * dy + dz * dz)
    out[I_RERR] = math.acos(1.0 if dot > 1.0 else dot)  # min(dot, 1.0)
    return IDEAL_OK


# -- the view's moving parts (render3d.RigidParts) --------------------------------------


@njit(
    "int64(float64[:, :, ::1], int64[::1], float64[:, ::1], float64[:, ::1], boolean[::1],"
    " float64[:, :, ::1], float64[:, ::1], boolean[::1], float64[::1], float64[:, ::1],"
    " float64, float64, float64, float64[:, ::1], float64[::1], float64,"
    " float64[:, :, ::1], float64[::1], int32[:, ::1], int64[::1])",
    cache=True,
)
def project_parts(
    local: np.ndarray,
    part: np.ndarray,
    normal: np.ndarray,
    centre: np.ndarray,
    ok: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    visible: np.ndarray,
    eye: np.ndarray,
    rot: np.ndarray,
    width: float,
    height: float,
    f: float,
    colours: np.ndarray,
    light: np.ndarray,
    ambient: float,
    screen: np.ndarray,
    depth: np.ndarray,
    shaded: np.ndarray,
    face: np.ndarray,
) -> int:
    """Cull, project and shade the faces of rigid parts; returns how many are drawn.

    ``local`` ``(F, 4, 3)`` the faces in their part's frame (m), ``part`` ``(F,)``
    each face's part, ``normal``/``centre`` ``(F, 3)`` its unit normal and centre,
    ``ok`` faces with a normal; ``R`` ``(P, 3, 3)``, ``t`` ``(P, 3)`` each part's
    pose, ``visible`` the parts drawn; ``eye``, ``rot`` the camera
    (render3d.Camera.basis), ``f`` its focal length (px). A face is drawn when
    it faces the eye (n·(eye − c) > 0) and all four corners are more than 1 mm
    in front of the camera. Fills, for the k-th drawn face in face order,
    ``screen[k]`` its corners (px, not rounded), ``depth[k]`` the mean depth of
    its corners (m), ``shaded[k]`` its colour (Lambert with ``light`` plus
    ``ambient``, clipped to 0..255, truncated) and ``face[k]`` its index. The
    same formulas as render3d.shade_and_sort's numpy; sums of three products
    in x, y, z order (numpy's matmul may add them otherwise: screen points
    agree to ~1e-12 px, below the rounding to whole pixels but for ties).
    """
    n_faces = local.shape[0]
    k = 0
    for i in range(n_faces):
        p = part[i]
        if not (visible[p] and ok[i]):
            continue
        r = R[p]
        nx = r[0, 0] * normal[i, 0] + r[0, 1] * normal[i, 1] + r[0, 2] * normal[i, 2]
        ny = r[1, 0] * normal[i, 0] + r[1, 1] * normal[i, 1] + r[1, 2] * normal[i, 2]
        nz = r[2, 0] * normal[i, 0] + r[2, 1] * normal[i, 1] + r[2, 2] * normal[i, 2]
        cx = r[0, 0] * centre[i, 0] + r[0, 1] * centre[i, 1] + r[0, 2] * centre[i, 2] + t[p, 0]
        cy = r[1, 0] * centre[i, 0] + r[1, 1] * centre[i, 1] + r[1, 2] * centre[i, 2] + t[p, 1]
        cz = r[2, 0] * centre[i, 0] + r[2, 1] * centre[i, 1] + r[2, 2] * centre[i, 2] + t[p, 2]
        if not (nx * (eye[0] - cx) + ny * (eye[1] - cy) + nz * (eye[2] - cz) > 0.0):
            continue
        front = True
        dsum = 0.0
        for c in range(4):
            lx, ly, lz = local[i, c, 0], local[i, c, 1], local[i, c, 2]
            wx = lx * r[0, 0] + ly * r[0, 1] + lz * r[0, 2] + t[p, 0] - eye[0]
            wy = lx * r[1, 0] + ly * r[1, 1] + lz * r[1, 2] + t[p, 1] - eye[1]
            wz = lx * r[2, 0] + ly * r[2, 1] + lz * r[2, 2] + t[p, 2] - eye[2]
            qx = wx * rot[0, 0] + wy * rot[0, 1] + wz * rot[0, 2]
            qy = wx * rot[1, 0] + wy * rot[1, 1] + wz * rot[1, 2]
            d = -(wx * rot[2, 0] + wy * rot[2, 1] + wz * rot[2, 2])
            if not d > 1e-3:
                front = False
                break
            screen[k, c, 0] = 0.5 * width + f * qx / d
            screen[k, c, 1] = 0.5 * height - f * qy / d
            dsum += d
        if not front:
            continue
        depth[k] = dsum / 4.0
        lam = nx * light[0] + ny * light[1] + nz * light[2]
        lam = 0.0 if lam < 0.0 else (1.0 if lam > 1.0 else lam)
        lam = ambient + (1.0 - ambient) * lam
        for j in range(3):
            v = colours[p, j] * lam
            v = 0.0 if v < 0.0 else (255.0 if v > 255.0 else v)
            shaded[k, j] = np.int32(v)
        face[k] = i
        k += 1
    return k
