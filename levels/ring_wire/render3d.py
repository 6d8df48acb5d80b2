"""A small 3D pipeline for the ring-wire view: meshes, a perspective camera, painter's order.

numpy, and one compiled pass for the moving parts (no pygame): it turns quads
in world space (m) into screen polygons with a flat shade, sorted far to near,
for ``view.py`` to fill with ``pygame.draw.polygon``. Not pybullet's TinyRenderer, which managed
about 18 frames/s at 640x480 here.

- :class:`Camera`: looks at ``target`` from ``distance`` m, turned by
  ``yaw`` about the world's y (up) axis and ``pitch`` about its x axis
  (rad; the subject can orbit a little); pinhole projection with a vertical
  field of view ``fov_deg``.
- Meshes are arrays of quads, ``(n, 4, 3)`` world points with a base colour
  per quad; :func:`tube`, :func:`torus`, :func:`box` build them.
- :func:`shade_and_sort`: back faces culled, flat Lambert shading with one
  directional light plus ambient, sorted by mean depth (painter's algorithm).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from levels.ring_wire.kernels import project_parts

LIGHT = np.array([0.35, 0.8, 0.55]) / np.linalg.norm([0.35, 0.8, 0.55])
AMBIENT = 0.35


@dataclass
class Camera:
    """A perspective camera orbiting ``target`` (module docstring)."""

    target: tuple[float, float, float] = (0.0, 0.02, 0.02)
    distance: float = 0.25
    yaw: float = 0.0
    pitch: float = 0.35
    fov_deg: float = 40.0
    width: int = 1280
    height: int = 720

    def basis(self) -> tuple[np.ndarray, np.ndarray]:
        """``(eye position, 3x3 rotation world→camera)``; camera x right, y up, looks along −z."""
        cy, sy = math.cos(self.yaw), math.sin(self.yaw)
        cp, sp = math.cos(self.pitch), math.sin(self.pitch)
        # from the target towards the eye: +z turned by pitch (up) then yaw
        back = np.array([sy * cp, sp, cy * cp])
        eye = np.asarray(self.target) + self.distance * back
        right = np.array([cy, 0.0, -sy])
        up = np.cross(back, right)
        return eye, np.vstack([right, up, back])

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Screen pixels ``(..., 2)`` and depth in front of the camera ``(...)`` (m)."""
        eye, rot = self.basis()
        cam = (points - eye) @ rot.T
        depth = -cam[..., 2]
        f = 0.5 * self.height / math.tan(math.radians(self.fov_deg) / 2.0)
        z = np.maximum(depth, 1e-6)
        sx = 0.5 * self.width + f * cam[..., 0] / z
        sy = 0.5 * self.height - f * cam[..., 1] / z
        return np.stack([sx, sy], axis=-1), depth

    def eye(self) -> np.ndarray:
        return self.basis()[0]


# -- meshes --------------------------------------------------------------------------


def _frames_along(points: np.ndarray, tangents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit normals per vertex, carried along the curve without twisting."""
    n = len(points)
    t0 = tangents[0]
    helper = np.array([0.0, 1.0, 0.0]) if abs(t0[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(t0, helper)
    u /= np.linalg.norm(u)
    us = np.empty((n, 3))
    for i in range(n):
        t = tangents[i]
        u = u - (u @ t) * t  # parallel transport: remove the new tangent's component
        u /= np.linalg.norm(u)
        us[i] = u
    vs = np.cross(tangents, us)
    return us, vs


def tube(points: np.ndarray, tangents: np.ndarray, radius: float, sides: int = 6) -> np.ndarray:
    """Quads of a tube of ``radius`` m around a polyline: ``((n−1)·sides, 4, 3)``."""
    p = np.asarray(points, dtype=float)
    t = np.asarray(tangents, dtype=float)
    us, vs = _frames_along(p, t)
    ang = 2.0 * math.pi * np.arange(sides) / sides
    ring = (
        p[:, None, :]
        + radius * np.cos(ang)[None, :, None] * us[:, None, :]
        + radius * np.sin(ang)[None, :, None] * vs[:, None, :]
    )  # (n, sides, 3)
    a = ring[:-1]
    b = ring[1:]
    a2 = np.roll(a, -1, axis=1)
    b2 = np.roll(b, -1, axis=1)
    quads = np.stack([a, a2, b2, b], axis=2)  # outward with this winding
    return quads.reshape(-1, 4, 3)


def torus(major: float, minor: float, n_major: int = 16, n_minor: int = 6) -> np.ndarray:
    """Quads of a torus about the local z axis (local frame, m): ``(n_major·n_minor, 4, 3)``."""
    u = 2.0 * math.pi * np.arange(n_major) / n_major
    v = 2.0 * math.pi * np.arange(n_minor) / n_minor
    cu, su = np.cos(u)[:, None], np.sin(u)[:, None]
    cv, sv = np.cos(v)[None, :], np.sin(v)[None, :]
    r = major + minor * cv
    shape = (n_major, n_minor)
    pts = np.stack([r * cu, r * su, np.broadcast_to(minor * sv, shape)], axis=-1)
    a = pts
    b = np.roll(pts, -1, axis=0)
    quads = np.stack([a, b, np.roll(b, -1, axis=1), np.roll(a, -1, axis=1)], axis=2)
    return quads.reshape(-1, 4, 3)


def box(half: Sequence[float]) -> np.ndarray:
    """Quads of a box with half extents ``half`` (local frame, m): ``(6, 4, 3)``, outward."""
    hx, hy, hz = half
    c = np.array(
        [[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    )
    faces = [
        (0, 1, 3, 2),  # −x
        (4, 6, 7, 5),  # +x
        (0, 4, 5, 1),  # −y
        (2, 3, 7, 6),  # +y
        (0, 2, 6, 4),  # −z
        (1, 5, 7, 3),  # +z
    ]
    return np.array([[c[i] for i in f] for f in faces])


def transform(quads: np.ndarray, rotation: np.ndarray, position: Sequence[float]) -> np.ndarray:
    """Quads moved from a local frame: ``R x + p``."""
    return quads @ np.asarray(rotation).T + np.asarray(position)


# -- shading and order -------------------------------------------------------------------


def shade_and_sort(
    quads: np.ndarray, colours: np.ndarray, camera: Camera, *, with_depth: bool = False
) -> Any:
    """Screen polygons and their shaded colours, far to near, back faces dropped.

    Args:
        quads: ``(n, 4, 3)`` world points, m, wound counter-clockwise seen
            from outside.
        colours: ``(n, 3)`` base colours, 0..255.
        with_depth: also return each polygon's mean depth (m), for merging two
            sorted sets (the view's static layer and its moving parts).

    Returns:
        ``(polygons, colours)`` (plus ``depths`` with ``with_depth``): lists of 4
        ``(x, y)`` pixel tuples, of RGB tuples and of floats.
    """
    if len(quads) == 0:
        return ([], [], []) if with_depth else ([], [])
    e1 = quads[:, 2] - quads[:, 0]
    e2 = quads[:, 3] - quads[:, 1]
    normal = np.cross(e1, e2)
    length = np.sqrt(np.einsum("ij,ij->i", normal, normal))
    ok = length > 1e-15
    normal[ok] /= length[ok, None]
    centre = quads.mean(axis=1)
    eye = camera.eye()
    facing = np.einsum("ij,ij->i", normal, eye - centre) > 0.0
    keep = facing & ok
    q = quads[keep]
    n = normal[keep]
    c = colours[keep]
    screen, depth = camera.project(q)
    front = (depth > 1e-3).all(axis=1)
    screen, depth, n, c = screen[front], depth[front], n[front], c[front]
    mean_depth = depth.mean(axis=1)
    order = np.argsort(-mean_depth, kind="stable")
    light = AMBIENT + (1.0 - AMBIENT) * np.clip(n @ LIGHT, 0.0, 1.0)
    shaded = np.clip(c * light[:, None], 0, 255).astype(np.int32)
    polys = np.round(screen[order]).astype(np.int32).tolist()
    cols = [tuple(col) for col in shaded[order].tolist()]
    if with_depth:
        return polys, cols, mean_depth[order].tolist()
    return polys, cols


class RigidParts:
    """Meshes that move as rigid bodies (the ring, the tools), shaded and sorted per frame
    in one batch: local normals and centres are computed once and turned with each
    part's rotation, so a frame costs a few array operations, not one per part.

    Args:
        parts: each part's quads ``(n_k, 4, 3)`` in its local frame (m).
    """

    def __init__(self, parts: Sequence[np.ndarray]) -> None:
        self.local = np.concatenate([np.asarray(p, dtype=float) for p in parts])
        self.part = np.concatenate([np.full(len(p), k) for k, p in enumerate(parts)])
        e1 = self.local[:, 2] - self.local[:, 0]
        e2 = self.local[:, 3] - self.local[:, 1]
        normal = np.cross(e1, e2)
        length = np.linalg.norm(normal, axis=1)
        self.ok = length > 1e-15
        normal[self.ok] /= length[self.ok, None]
        self.normal = normal
        self.centre = self.local.mean(axis=1)
        self.n_parts = len(parts)
        # the compiled pass's buffers (levels.ring_wire.kernels.project_parts)
        n = len(self.local)
        self._part64 = np.ascontiguousarray(self.part, dtype=np.int64)
        self._R = np.zeros((self.n_parts, 3, 3))
        self._t = np.zeros((self.n_parts, 3))
        self._visible = np.zeros(self.n_parts, dtype=bool)
        self._screen = np.zeros((n, 4, 2))
        self._depth = np.zeros(n)
        self._shaded = np.zeros((n, 3), dtype=np.int32)
        self._face = np.zeros(n, dtype=np.int64)
        #: the polygons of the last :meth:`shade_and_sort` as an ``(n, 4, 2)`` int32 array
        self.last_polygons = np.zeros((0, 4, 2), dtype=np.int32)

    def shade_and_sort(
        self,
        poses: Sequence[tuple[np.ndarray, Sequence[float]] | None],
        colours: np.ndarray,
        camera: Camera,
    ) -> tuple[list[Any], list[Any], list[float]]:
        """``(polygons, colours, depths)`` far to near (see :func:`shade_and_sort`) of the
        parts at ``poses`` (``(R, p)`` per part, None: not drawn), ``colours`` ``(P, 3)``
        each part's base colour."""
        R, t, visible = self._R, self._t, self._visible
        visible[:] = False
        for k, pose in enumerate(poses):
            if pose is not None:
                rot, pos = pose
                R[k] = rot
                t[k] = pos
                visible[k] = True
        if not visible.any():
            self.last_polygons = np.zeros((0, 4, 2), dtype=np.int32)
            return [], [], []
        eye, rot = camera.basis()
        f = 0.5 * camera.height / math.tan(math.radians(camera.fov_deg) / 2.0)
        n = project_parts(
            self.local, self._part64, self.normal, self.centre, self.ok, R, t, visible,
            eye, rot, float(camera.width), float(camera.height), f,
            np.ascontiguousarray(colours, dtype=float), LIGHT, AMBIENT,
            self._screen, self._depth, self._shaded, self._face,
        )  # fmt: skip
        if n == 0:
            self.last_polygons = np.zeros((0, 4, 2), dtype=np.int32)
            return [], [], []
        depth = self._depth[:n]
        order = np.argsort(-depth, kind="stable")
        pixels = np.round(self._screen[:n][order]).astype(np.int32)
        self.last_polygons = pixels
        polys = pixels.tolist()
        cols = [tuple(c) for c in self._shaded[:n][order].tolist()]
        return polys, cols, depth[order].tolist()

    def shade_and_sort_numpy(
        self,
        poses: Sequence[tuple[np.ndarray, Sequence[float]] | None],
        colours: np.ndarray,
        camera: Camera,
    ) -> tuple[list[Any], list[Any], list[float]]:
        """:meth:`shade_and_sort` in numpy: the reference the compiled pass is tested
        against (tests/ring_wire), and what it replaced (~0.5 ms a frame against ~0.1)."""
        shown = [k for k, pose in enumerate(poses) if pose is not None]
        if not shown:
            return [], [], []
        R = np.zeros((self.n_parts, 3, 3))
        t = np.zeros((self.n_parts, 3))
        for k in shown:
            rot, pos = poses[k]  # type: ignore[misc]  # None was left out above
            R[k] = rot
            t[k] = pos
        visible = np.zeros(self.n_parts, dtype=bool)
        visible[shown] = True
        sel = visible[self.part] & self.ok
        part = self.part[sel]
        Rq = R[part]
        normal = np.matmul(Rq, self.normal[sel][:, :, None])[:, :, 0]
        centre = np.matmul(Rq, self.centre[sel][:, :, None])[:, :, 0] + t[part]
        eye, rot = camera.basis()
        facing = np.einsum("ij,ij->i", normal, eye - centre) > 0.0
        idx = np.flatnonzero(facing)
        if not len(idx):
            return [], [], []
        Rf = Rq[idx]
        world = np.matmul(self.local[sel][idx], Rf.transpose(0, 2, 1)) + t[part[idx]][:, None, :]
        cam = (world - eye) @ rot.T
        depth = -cam[..., 2]
        front = (depth > 1e-3).all(axis=1)
        cam, depth = cam[front], depth[front]
        n = normal[idx][front]
        f = 0.5 * camera.height / math.tan(math.radians(camera.fov_deg) / 2.0)
        sx = 0.5 * camera.width + f * cam[..., 0] / depth
        sy = 0.5 * camera.height - f * cam[..., 1] / depth
        mean_depth = depth.mean(axis=1)
        order = np.argsort(-mean_depth, kind="stable")
        light = AMBIENT + (1.0 - AMBIENT) * np.clip(n @ LIGHT, 0.0, 1.0)
        base = np.asarray(colours, dtype=float)[part[idx][front]]
        shaded = np.clip(base * light[:, None], 0, 255).astype(np.int32)
        screen = np.stack([sx, sy], axis=-1)
        polys = np.round(screen[order]).astype(np.int32).tolist()
        cols = [tuple(c) for c in shaded[order].tolist()]
        return polys, cols, mean_depth[order].tolist()
