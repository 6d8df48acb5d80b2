"""Synthetic camera images of planar targets (ArUco markers, a ChArUco board) at known poses.

For tests and benchmarks: every output pixel's ray is traced onto each
target's plane, so the image is exact for the pinhole model *with* lens
distortion (each pixel centre is undistorted to its ray first,
:func:`undistort_normalised`), then sampled from the target's texture. A target is
a rectangle of its own plane (target frame: x right, y up, z out of the
printed face, the ArUco marker convention), ``width_mm`` × ``height_mm``
centred on the origin, with its texture's first row at the top (y = +h/2).
For a pose (R, t) (target frame → camera frame, t in mm) the plane point
(X, Y) is seen along ``H (X, Y, 1)ᵀ`` with ``H = [r₁ r₂ t]``; a ray d = (x, y, 1)
of normalised coordinates meets the plane at ``H⁻¹ d / (H⁻¹ d)₃``, in front of
the camera when ``(H⁻¹ d)₃ > 0``.

The image is rendered ``supersample`` times finer and reduced by area
averaging (:meth:`Intrinsics.scaled` keeps the pixel centres aligned), then
blurred (Gaussian, ``blur_px`` σ in output pixels) and given Gaussian noise
(``noise`` σ in grey levels) from the caller's generator, and rounded to
uint8. Targets are drawn far to near (painter's order); the back of a target
is plain grey.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from devices.camera.intrinsics import Intrinsics
from devices.camera.markers import get_dictionary, rotvec_to_matrix

BLACK = 35.0  # grey level of a printed black area under the default lighting
WHITE = 215.0  # ... of the paper


@dataclass(frozen=True)
class Target:
    """A textured rectangle at a pose.

    Attributes:
        texture: float32 reflectance in [0, 1], H×W (row 0 at the top, y = +h/2).
        width_mm, height_mm: the rectangle's size in its plane, mm.
        rotvec: rotation vector (rad) of R, target frame → camera frame.
        position_mm: the target centre in the camera frame, mm.
    """

    texture: np.ndarray
    width_mm: float
    height_mm: float
    rotvec: tuple[float, float, float] = (math.pi, 0.0, 0.0)
    position_mm: tuple[float, float, float] = (0.0, 0.0, 500.0)

    def at(self, rotvec: Sequence[float], position_mm: Sequence[float]) -> Target:
        return Target(
            self.texture,
            self.width_mm,
            self.height_mm,
            (float(rotvec[0]), float(rotvec[1]), float(rotvec[2])),
            (float(position_mm[0]), float(position_mm[1]), float(position_mm[2])),
        )


def marker_target(
    marker_id: int,
    marker_mm: float = 40.0,
    dictionary: str = "4x4_50",
    margin_mm: float | None = None,
    px_per_bit: int = 16,
) -> Target:
    """A printed marker on white card: ``marker_mm`` is the outer black edge, the card
    adds ``margin_mm`` of white on every side (default a quarter of the side)."""
    import cv2

    d = get_dictionary(dictionary)
    bits = d.markerSize + 2
    side_px = bits * px_per_bit
    img = cv2.aruco.generateImageMarker(d, int(marker_id), side_px, borderBits=1)
    margin = 0.25 * marker_mm if margin_mm is None else float(margin_mm)
    mpx = round(margin / marker_mm * side_px)
    card = np.full((side_px + 2 * mpx, side_px + 2 * mpx), 255, np.uint8)
    card[mpx : mpx + side_px, mpx : mpx + side_px] = img
    size = marker_mm * (side_px + 2 * mpx) / side_px
    return Target(card.astype(np.float32) / 255.0, size, size)


def charuco_target(board, px_per_mm: float = 4.0) -> Target:
    """A ``cv2.aruco.CharucoBoard`` (lengths in mm) printed edge to edge."""
    sx, sy = board.getChessboardSize()
    sq = float(board.getSquareLength())
    w_mm, h_mm = sx * sq, sy * sq
    img = board.generateImage((round(w_mm * px_per_mm), round(h_mm * px_per_mm)), marginSize=0)
    return Target(img.astype(np.float32) / 255.0, w_mm, h_mm)


def distort_normalised(
    x: np.ndarray, y: np.ndarray, dist: Sequence[float]
) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's lens model on normalised coordinates (``cv2.projectPoints``):
    r² = x² + y², g = 1 + k₁r² + k₂r⁴ + k₃r⁶,
    x_d = x g + 2p₁xy + p₂(r² + 2x²), y_d = y g + p₁(r² + 2y²) + 2p₂xy."""
    k1, k2, p1, p2, k3 = (float(v) for v in dist)
    r2 = x * x + y * y
    g = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    return (
        x * g + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
        y * g + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
    )


def undistort_normalised(
    xd: np.ndarray, yd: np.ndarray, dist: Sequence[float], iterations: int = 50
) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of :func:`distort_normalised` by fixed-point iteration (OpenCV's
    scheme, run to convergence): x ← (x_d − Δx(x, y)) / g(x, y)."""
    k1, k2, p1, p2, k3 = (float(v) for v in dist)
    x, y = np.array(xd, dtype=np.float64), np.array(yd, dtype=np.float64)
    if not any((k1, k2, p1, p2, k3)):
        return x, y
    for _ in range(iterations):
        r2 = x * x + y * y
        g = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        x = (xd - dx) / g
        y = (yd - dy) / g
    return x, y


@dataclass
class Renderer:
    """Renders :class:`Target` lists for one camera.

    Args:
        intrinsics: the camera (output size, focal lengths, distortion).
        supersample: rendering resolution factor before area averaging (>= 1).
        background: callable-free background: a float32 H×W grey image in grey
            levels, or None for a smooth random one drawn once from ``seed``.
    """

    intrinsics: Intrinsics
    supersample: int = 2
    seed: int = 0
    background: np.ndarray | None = None
    _rays: np.ndarray | None = field(default=None, init=False, repr=False)
    _fine_bg: np.ndarray | None = field(default=None, init=False, repr=False)

    def rays(self) -> np.ndarray:
        """Normalised undistorted coordinates (x, y) of every fine pixel centre, (H', W', 2)."""
        if self._rays is None:
            fine = self.intrinsics.scaled(self.supersample)
            u, v = np.meshgrid(
                np.arange(fine.width, dtype=np.float64), np.arange(fine.height, dtype=np.float64)
            )
            und = np.empty((fine.height, fine.width, 2))
            und[..., 0], und[..., 1] = undistort_normalised(
                (u - fine.cx) / fine.fx, (v - fine.cy) / fine.fy, fine.dist
            )
            self._rays = und
        return self._rays

    def _background(self) -> np.ndarray:
        if self.background is None:
            import cv2

            rng = np.random.default_rng(self.seed)
            w, h = self.intrinsics.size
            coarse = rng.uniform(70.0, 160.0, size=(max(2, h // 40), max(2, w // 40)))
            bg = cv2.resize(coarse.astype(np.float32), (w, h), interpolation=cv2.INTER_CUBIC)
            self.background = np.clip(bg, 40.0, 200.0).astype(np.float32)
        return self.background

    def render(
        self,
        targets: Sequence[Target],
        rng: np.random.Generator | None = None,
        noise: float = 2.0,
        blur_px: float = 0.6,
        black: float = BLACK,
        white: float = WHITE,
    ) -> np.ndarray:
        """The uint8 grey image of ``targets`` (H×W of the intrinsics)."""
        import cv2

        s = self.supersample
        rays = self.rays()
        hf, wf = rays.shape[:2]
        if self._fine_bg is None:
            self._fine_bg = cv2.resize(self._background(), (wf, hf), interpolation=cv2.INTER_LINEAR)
        img = self._fine_bg.copy()
        fine = self.intrinsics.scaled(s)
        for tg in sorted(targets, key=lambda t: -t.position_mm[2]):
            rot = rotvec_to_matrix(tg.rotvec)
            t = np.asarray(tg.position_mm, dtype=np.float64)
            box = _image_box(tg, rot, t, fine, (wf, hf))
            if box is None:
                continue
            x0, y0, x1, y1 = box
            x = rays[y0:y1, x0:x1, 0]
            y = rays[y0:y1, x0:x1, 1]
            hmat = np.column_stack([rot[:, 0], rot[:, 1], t])
            inv = np.linalg.inv(hmat)
            a = inv[0, 0] * x + inv[0, 1] * y + inv[0, 2]
            b = inv[1, 0] * x + inv[1, 1] * y + inv[1, 2]
            c = inv[2, 0] * x + inv[2, 1] * y + inv[2, 2]
            front = c > 0
            with np.errstate(divide="ignore", invalid="ignore"):
                px = np.where(front, a / c, np.inf)
                py = np.where(front, b / c, np.inf)
            th, tw = tg.texture.shape
            col = (px + 0.5 * tg.width_mm) / tg.width_mm * tw - 0.5
            row = (0.5 * tg.height_mm - py) / tg.height_mm * th - 0.5
            inside = front & (col >= -0.5) & (col <= tw - 0.5) & (row >= -0.5) & (row <= th - 0.5)
            if not inside.any():
                continue
            sub = img[y0:y1, x0:x1]
            facing = float(rot[:, 2] @ t) < 0.0  # the printed face looks at the camera
            if facing:
                val = cv2.remap(
                    tg.texture,
                    col.astype(np.float32),
                    row.astype(np.float32),
                    cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_REPLICATE,
                )
                val = black + (white - black) * val
            else:
                val = np.full_like(sub, 0.5 * (black + white))
            img[y0:y1, x0:x1] = np.where(inside, val, sub)
        if s > 1:
            img = cv2.resize(img, self.intrinsics.size, interpolation=cv2.INTER_AREA)
        if blur_px > 0:
            img = cv2.GaussianBlur(img, (0, 0), blur_px)
        if noise > 0:
            gen = rng if rng is not None else np.random.default_rng(self.seed)
            img = img + gen.normal(0.0, noise, size=img.shape).astype(np.float32)
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def _image_box(
    tg: Target, rot: np.ndarray, t: np.ndarray, fine: Intrinsics, size: tuple[int, int]
) -> tuple[int, int, int, int] | None:
    """Pixel box (x0, y0, x1, y1) of the fine image that can show ``tg`` (its outline
    projected, with distortion, plus a margin); the whole image if part of it is behind
    the camera; None if it is entirely behind."""
    import cv2

    w, h = size
    k = 9  # points per edge: a distorted edge bows
    u = np.linspace(-0.5, 0.5, k)
    hw, hh = 0.5 * tg.width_mm, 0.5 * tg.height_mm
    outline = np.concatenate(
        [
            np.column_stack([u * tg.width_mm, np.full(k, hh)]),
            np.column_stack([u * tg.width_mm, np.full(k, -hh)]),
            np.column_stack([np.full(k, hw), u * tg.height_mm]),
            np.column_stack([np.full(k, -hw), u * tg.height_mm]),
        ]
    )
    pts = outline @ rot[:, :2].T + t
    if np.all(pts[:, 2] <= 0):
        return None
    if np.any(pts[:, 2] <= 1.0) or np.any(np.hypot(pts[:, 0], pts[:, 1]) > pts[:, 2]):
        return 0, 0, w, h  # behind, or beyond 45° off axis where the lens model may fold back
    img, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), fine.matrix, fine.dist_coeffs)
    img = img.reshape(-1, 2)
    m = 4.0
    x0 = int(max(0, math.floor(img[:, 0].min() - m)))
    y0 = int(max(0, math.floor(img[:, 1].min() - m)))
    x1 = int(min(w, math.ceil(img[:, 0].max() + m) + 1))
    y1 = int(min(h, math.ceil(img[:, 1].max() + m) + 1))
    if x0 >= x1 or y0 >= y1:
        return None
    return x0, y0, x1, y1


def facing_rotation(yaw: float = 0.0, pitch: float = 0.0, roll: float = 0.0) -> np.ndarray:
    """Rotation vector of a marker facing the camera upright, then turned.

    Facing the camera upright: marker x = camera x, marker y = −camera y,
    marker z = −camera z (R₀ = diag(1, −1, −1), a half turn about x). The
    marker is then turned about its own axes: ``roll`` about z (in its
    plane), ``pitch`` about x, ``yaw`` about y (rad): R = R₀ R_y R_x R_z.
    """
    import cv2

    r0 = np.diag([1.0, -1.0, -1.0])
    rz = rotvec_to_matrix((0.0, 0.0, roll))
    rx = rotvec_to_matrix((pitch, 0.0, 0.0))
    ry = rotvec_to_matrix((0.0, yaw, 0.0))
    rv, _ = cv2.Rodrigues(r0 @ ry @ rx @ rz)
    return rv.reshape(3)


DEFAULT_INTRINSICS = Intrinsics(
    width=640, height=480, fx=600.0, fy=600.0, cx=319.5, cy=239.5, dist=(0.0, 0.0, 0.0, 0.0, 0.0)
)


def write_video(
    path: object, images: Sequence[np.ndarray], fps: float = 30.0, codec: str = "FFV1"
) -> None:
    """Write grey images as a video (``FFV1`` is lossless: a test reads what it rendered)."""
    import cv2

    if not images:
        raise ValueError("no images to write")
    h, w = images[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*codec), float(fps), (w, h), False)
    if not writer.isOpened():
        raise RuntimeError(f"opencv cannot write {codec} video to {path}")
    try:
        for img in images:
            writer.write(img)
    finally:
        writer.release()


# ------------------------------------------------------------------ scenes
S_SPACE = np.diag([-1.0, -1.0, 1.0])  # space frame <-> camera frame (its own inverse)
S_UP = np.diag([-1.0, 1.0, -1.0])  # upright marker offset of devices.camera.hands


def hand_in_camera(
    position_m: Sequence[float],
    rotvec: Sequence[float] = (0.0, 0.0, 0.0),
    origin_mm: Sequence[float] = (0.0, 0.0, 550.0),
) -> tuple[np.ndarray, np.ndarray]:
    """Where a hand marker must be in the camera frame for a given space-frame hand pose:
    the inverse of ``devices.camera.hands`` (p_cam = S p·1000 + origin, R_cam = S R S_up).

    Returns (rotvec of marker → camera, position mm).
    """
    import cv2

    p = S_SPACE @ (np.asarray(position_m, dtype=float) * 1000.0) + np.asarray(origin_mm, float)
    r = S_SPACE @ rotvec_to_matrix(rotvec) @ S_UP
    rv, _ = cv2.Rodrigues(r)
    return rv.reshape(3), p


def looking_down(distance_mm: float = 600.0, tilt: float = 0.9) -> tuple[np.ndarray, np.ndarray]:
    """A table pose (rotvec of table → camera, position mm of its origin) for a camera
    whose optical axis meets the table origin ``distance_mm`` away, tilted ``tilt``
    rad from straight down, looking away from the subject: the table's y (away
    from the subject) points up the image and its x (subject's right) to the
    image's right."""
    import cv2

    # table axes in the camera frame: x = camera x; y and z turned about x by the tilt
    x = np.array([1.0, 0.0, 0.0])
    y = np.array([0.0, -math.cos(tilt), math.sin(tilt)])
    z = np.cross(x, y)
    r = np.column_stack([x, y, z])
    rv, _ = cv2.Rodrigues(r)
    return rv.reshape(3), np.array([0.0, 0.0, float(distance_mm)])


def on_table(
    table: tuple[np.ndarray, np.ndarray],
    xy_m: Sequence[float],
    height_mm: float = 0.0,
    spin: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """A marker lying on (or ``height_mm`` above) the table at table (x, y) m, turned
    ``spin`` rad in the table plane: (rotvec marker → camera, position mm)."""
    import cv2

    rt = rotvec_to_matrix(table[0])
    p = rt @ np.array([xy_m[0] * 1000.0, xy_m[1] * 1000.0, height_mm]) + np.asarray(table[1])
    rv, _ = cv2.Rodrigues(rt @ rotvec_to_matrix((0.0, 0.0, spin)))
    return rv.reshape(3), p


#: one frame of a scene: marker id -> (rotvec of marker -> camera, position mm, camera frame)
MarkerPoses = dict[int, tuple[Sequence[float], Sequence[float]]]


def write_marker_video(
    path: object,
    frames: Sequence[MarkerPoses],
    intrinsics: Intrinsics = DEFAULT_INTRINSICS,
    fps: float = 30.0,
    marker_mm: float = 40.0,
    sizes: dict[int, float] | None = None,
    dictionary: str = "4x4_50",
    noise: float = 2.0,
    blur_px: float = 0.6,
    seed: int = 0,
    supersample: int = 2,
) -> int:
    """Render the markers of every frame at their poses and write a lossless video.

    A marker absent from a frame's dict is out of sight in it (covered, or off
    the table). ``sizes``: marker id -> its side (mm) where it differs from
    ``marker_mm``. The frames are written as they are rendered (no list of
    images is kept). Returns the number of frames written.
    """
    import cv2

    renderer = Renderer(intrinsics, supersample=supersample, seed=seed)
    rng = np.random.default_rng(seed)
    cards: dict[int, Target] = {}
    w, h = intrinsics.size
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"FFV1"), float(fps), (w, h), False)
    if not writer.isOpened():
        raise RuntimeError(f"opencv cannot write FFV1 video to {path}")
    n = 0
    try:
        for poses in frames:
            targets = []
            for mid, (rv, pos) in poses.items():
                card = cards.get(mid)
                if card is None:
                    side = (sizes or {}).get(mid, marker_mm)
                    card = cards[mid] = marker_target(mid, side, dictionary)
                targets.append(card.at(rv, pos))
            writer.write(renderer.render(targets, rng, noise, blur_px))
            n += 1
    finally:
        writer.release()
    return n
