"""ArUco detection and marker pose (OpenCV's ``cv2.aruco`` and ``solvePnP``).

Frames and axes:

- **camera frame**: origin at the optical centre, x right and y down in the
  image, z forward along the optical axis (OpenCV's convention), mm;
- **marker frame** (OpenCV's ArUco convention): origin at the marker's
  centre, x towards its right edge, y towards its top edge, z out of the
  printed face (towards the camera when the marker faces it). The corners
  come in the detector's order: top-left, top-right, bottom-right,
  bottom-left, i.e. ``(-s/2, s/2, 0), (s/2, s/2, 0), (s/2, -s/2, 0),
  (-s/2, -s/2, 0)`` for a marker of side ``s`` (the outer edge of its black
  border), the order ``SOLVEPNP_IPPE_SQUARE`` expects.

A pose is the marker centre's position in the camera frame (mm) and the
rotation vector r (rad, Rodrigues) of R, which maps marker-frame vectors to
camera-frame vectors: ``p_cam = R p_marker + t``.

``SOLVEPNP_IPPE_SQUARE`` (Collins & Bartoli 2014, "Infinitesimal plane-based
pose estimation") gives the two poses a square admits; a small marker seen
nearly face on makes them nearly equally good (the tilt ambiguity). The
better one wins unless the worse one's reprojection error is within
:data:`AMBIGUITY_RATIO` of it, and then the one nearer the marker's
previous orientation wins. A pose seen more obliquely than
:data:`MAX_VIEW_ANGLE_DEG` is dropped.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from devices.camera.intrinsics import CameraError, Intrinsics

#: Gaussian kernel (px, odd; 0: none) smoothing the image the detector sees (the
#: edge fit uses the image itself): sensor noise makes the adaptive threshold
#: find thousands of specks (detection took 11 ms instead of 1.5 ms at noise
#: σ = 6 grey levels, 1.6 ms with this)
PRE_BLUR_PX = 3
#: a marker seen more obliquely than this (its face normal against the line of sight,
#: degrees) is dropped: nearly edge-on its pose is poorly determined (tens of mm in
#: depth at 80°), and holding the last good pose is better than a wrong one
MAX_VIEW_ANGLE_DEG = 75.0
#: the two IPPE solutions count as ambiguous when err2 <= AMBIGUITY_RATIO · err1 (px RMS)
AMBIGUITY_RATIO = 2.0


def _aruco():  # the cv2 module, imported on first use
    import cv2

    return cv2


def dictionary_names() -> tuple[str, ...]:
    """Names :func:`get_dictionary` accepts: ``4x4_50`` ... ``7x7_1000``, ``apriltag_36h11``."""
    cv2 = _aruco()
    names = []
    for attr in dir(cv2.aruco):
        if attr.startswith("DICT_") and attr == attr.upper():
            names.append(attr[5:].lower())
    return tuple(sorted(set(names)))


def get_dictionary(name: str):
    """The predefined ArUco dictionary called ``name`` (``"4x4_50"``, case-insensitive).

    :class:`CameraError` lists the valid names for an unknown one.
    """
    cv2 = _aruco()
    key = str(name).strip().lower().removeprefix("dict_")
    attr = f"DICT_{key.upper()}"
    if not key or not hasattr(cv2.aruco, attr):
        raise CameraError(
            f"unknown ArUco dictionary {name!r}; valid: {', '.join(dictionary_names())}"
        )
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, attr))


def detector_parameters():
    """Detector parameters: OpenCV's defaults without its corner refinement.

    ``CORNER_REFINE_SUBPIX`` pulls the corners of a square about 0.15 px
    inwards (0.3 px with a blurred image: the marker looks 0.5-1 % smaller,
    so 2-4 mm too far at 40 cm), ``CORNER_REFINE_APRILTAG`` is unbiased but
    takes about 190 ms a frame; :func:`refine_corners` fits the edges instead.
    """
    cv2 = _aruco()
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE  # refine_corners does it
    return params


def make_detector(dictionary: str):
    """A ``cv2.aruco.ArucoDetector`` for the named dictionary."""
    cv2 = _aruco()
    return cv2.aruco.ArucoDetector(get_dictionary(dictionary), detector_parameters())


EDGE_STEP_PX = 0.5  # sampling step along an edge's normal, px
EDGE_SAMPLES = 16  # profiles per edge (at most; one per 3 px of edge, at least 6)
EDGE_ITERATIONS = 2
#: a fitted corner farther than this (px, or 5 % of the side) from the contour's is not trusted
MAX_CORNER_SHIFT_PX = 2.0


def refine_corners(
    gray: np.ndarray, corners: np.ndarray, bits: int, intrinsics: Intrinsics | None = None
) -> np.ndarray:
    """Sub-pixel corners of markers by fitting straight lines to their four outer edges.

    ``corners``: (M, 4, 2) px, TL TR BR BL per marker, from the detector's
    contours; ``bits`` the marker's width in bits including its black border
    (6 for 4x4). Along each edge (its middle 70 %) the grey profile across
    the edge is sampled (bilinear, :data:`EDGE_STEP_PX`) over ± w,
    w = min(3 px, 0.4 of a bit): inside the black border and the white
    margin. The edge point on each profile is the centroid of the grey
    gradient from dark to light, which is the edge itself for any symmetric
    blur. A line through each edge's points (total least squares, weighted by
    gradient mass; points with less than 0.4 of the edge's mean mass, e.g.
    under a finger, are left out) and the intersections of neighbouring lines
    give the corners; the profiles are re-centred on the fitted lines and the
    fit repeated (:data:`EDGE_ITERATIONS`). With ``intrinsics`` the edge
    points are undistorted first (edges are straight only in the pinhole
    image) and the corners returned are *undistorted* pixel coordinates. A
    marker whose edge gives fewer than 3 points, or whose fitted corners land
    more than :data:`MAX_CORNER_SHIFT_PX` (or 5 % of its side) from the
    contour's, keeps its input corners.
    """
    import cv2

    c0 = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    m = c0.shape[0]
    und0 = _undistort(c0.reshape(-1, 2), intrinsics).reshape(m, 4, 2)
    if m == 0:
        return und0
    side = np.linalg.norm(c0 - np.roll(c0, -1, axis=1), axis=2).mean()
    w = min(3.0, 0.4 * float(side) / bits)
    offsets = np.arange(-w, w + 1e-9, EDGE_STEP_PX)
    mids = 0.5 * (offsets[1:] + offsets[:-1])
    n_along = int(min(EDGE_SAMPLES, max(6, side / 3.0)))
    u = np.linspace(0.15, 0.85, n_along)
    c = c0
    und = und0
    ok = np.ones(m, dtype=bool)
    for _ in range(EDGE_ITERATIONS):
        a = c
        b = np.roll(c, -1, axis=1)
        e = b - a
        e /= np.linalg.norm(e, axis=2, keepdims=True)
        nrm = np.stack([e[..., 1], -e[..., 0]], axis=2)  # (m, 4, 2)
        centre = c.mean(axis=1, keepdims=True)
        flip = np.einsum("mkj,mkj->mk", nrm, 0.5 * (a + b) - centre) < 0
        nrm[flip] *= -1.0  # outward: dark inside -> light outside
        base = a[:, :, None, :] + u[None, None, :, None] * (b - a)[:, :, None, :]  # (m,4,n,2)
        pts = base[:, :, :, None, :] + offsets[:, None] * nrm[:, :, None, None, :]
        mx = pts[..., 0].reshape(1, -1).astype(np.float32)
        my = pts[..., 1].reshape(1, -1).astype(np.float32)
        vals = cv2.remap(gray, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        prof = vals.reshape(m, 4, n_along, offsets.size).astype(np.float64)
        grad = np.clip(np.diff(prof, axis=3), 0.0, None)
        mass = grad.sum(axis=3)  # (m, 4, n)
        shift = np.divide((grad * mids).sum(axis=3), mass, out=np.zeros_like(mass), where=mass > 0)
        good = mass > 0.4 * mass.mean(axis=2, keepdims=True)
        wgt = np.where(good, mass, 0.0)
        ok &= (good.sum(axis=2) >= 3).all(axis=1)
        edge = base + shift[..., None] * nrm[:, :, None, :]
        edge = _undistort(edge.reshape(-1, 2), intrinsics).reshape(m, 4, n_along, 2)
        lines = _fit_lines(edge, wgt)
        new = _intersect(lines)  # (m, 4, 2), NaN where two edges are parallel
        ok &= np.isfinite(new).all(axis=(1, 2))
        # an edge fit that wandered (a finger over an edge, a reflection) keeps the contour
        moved = np.linalg.norm(np.nan_to_num(new - und0, nan=np.inf), axis=2).max(axis=1)
        ok &= moved <= max(MAX_CORNER_SHIFT_PX, 0.05 * float(side))
        und = np.where(ok[:, None, None], new, und0)
        c = und if intrinsics is None else _distort(und.reshape(-1, 2), intrinsics).reshape(m, 4, 2)
        c = np.where(ok[:, None, None], c, c0)
    return und


def _fit_lines(p: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Homogeneous lines (a, b, c), a x + b y + c = 0, fitted by weighted total least
    squares to the points ``p`` (..., n, 2) with weights ``w`` (..., n).

    The direction is the principal axis of the weighted scatter:
    θ = ½ atan2(2 s_xy, s_xx − s_yy); the normal is (−sin θ, cos θ).
    """
    ws = np.maximum(w.sum(axis=-1, keepdims=True), 1e-12)
    mean = (p * w[..., None]).sum(axis=-2) / ws
    d = p - mean[..., None, :]
    sxx = (w * d[..., 0] ** 2).sum(axis=-1)
    syy = (w * d[..., 1] ** 2).sum(axis=-1)
    sxy = (w * d[..., 0] * d[..., 1]).sum(axis=-1)
    theta = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    na, nb = -np.sin(theta), np.cos(theta)
    return np.stack([na, nb, -(na * mean[..., 0] + nb * mean[..., 1])], axis=-1)


def _intersect(lines: np.ndarray) -> np.ndarray:
    """Corner k of each marker: where edge k−1 (into it) meets edge k (out of it)."""
    p = np.roll(lines, 1, axis=-2)
    q = lines
    hx = p[..., 1] * q[..., 2] - p[..., 2] * q[..., 1]
    hy = p[..., 2] * q[..., 0] - p[..., 0] * q[..., 2]
    z = p[..., 0] * q[..., 1] - p[..., 1] * q[..., 0]
    h = np.stack([hx, hy], axis=-1)
    bad = np.abs(z) < 1e-9
    z = np.where(bad, 1.0, z)
    out = h / z[..., None]
    out[bad] = np.nan
    return out


def _undistort(points: np.ndarray, intrinsics: Intrinsics | None) -> np.ndarray:
    """Image points (N, 2) px -> undistorted pixel coordinates of the same camera matrix."""
    if intrinsics is None or not any(intrinsics.dist) or len(points) == 0:
        return np.asarray(points, dtype=np.float64)
    import cv2

    k = intrinsics.matrix
    return cv2.undistortPoints(
        np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 1, 2),
        k,
        intrinsics.dist_coeffs,
        P=k,
    ).reshape(-1, 2)


def _distort(und: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Undistorted pixel coordinates (N, 2) back to the image (``cv2.projectPoints``)."""
    if not any(intrinsics.dist):
        return und
    import cv2

    k = intrinsics.matrix
    rays = np.column_stack(
        [(und[:, 0] - k[0, 2]) / k[0, 0], (und[:, 1] - k[1, 2]) / k[1, 1], np.ones(len(und))]
    )
    img, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), k, intrinsics.dist_coeffs)
    return img.reshape(-1, 2)


def marker_object_points(side_mm: float) -> np.ndarray:
    """The 4 corners (mm, marker frame) in the detector's order: TL, TR, BR, BL."""
    h = 0.5 * float(side_mm)
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]], dtype=np.float64)


@dataclass(frozen=True)
class MarkerPose:
    """One marker in one frame.

    Attributes:
        id: the marker's dictionary index.
        position_mm: marker centre in the camera frame (x right, y down, z forward), mm.
        rotvec: rotation vector (rad) of R (marker frame → camera frame).
        reprojection_px: RMS reprojection error of the chosen solution, px.
        corners: the 4 refined corners, TL, TR, BR, BL, in undistorted pixel
            coordinates (the pinhole image of the same camera matrix).
        ambiguous: True when both IPPE solutions fitted about as well.
    """

    id: int
    position_mm: tuple[float, float, float]
    rotvec: tuple[float, float, float]
    reprojection_px: float
    corners: tuple[tuple[float, float], ...]
    ambiguous: bool = False

    @property
    def rotation(self) -> np.ndarray:
        return rotvec_to_matrix(self.rotvec)


def rotvec_to_matrix(rotvec: object) -> np.ndarray:
    """R = exp([r]×) (Rodrigues' formula) of a rotation vector (rad)."""
    r = np.asarray(rotvec, dtype=np.float64).reshape(3)
    theta = float(np.linalg.norm(r))
    if theta < 1e-12:
        return np.eye(3)
    k = r / theta
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(theta) * kx + (1.0 - math.cos(theta)) * (kx @ kx)


def matrix_to_rotvec(matrix: np.ndarray) -> np.ndarray:
    """The rotation vector (rad, angle in [0, π]) of a 3x3 rotation matrix."""
    cv2 = _aruco()
    rv, _ = cv2.Rodrigues(np.asarray(matrix, dtype=np.float64))
    return rv.reshape(3)


def rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (rad) of the rotation taking R_a to R_b: acos((tr(R_a^T R_b) − 1)/2)."""
    c = (float(np.trace(a.T @ b)) - 1.0) * 0.5
    return math.acos(max(-1.0, min(1.0, c)))


class MarkerPoseEstimator:
    """Detect the markers of one dictionary in a grey image and estimate their poses.

    Args:
        intrinsics: the camera's intrinsics (the image must have their size).
        marker_mm: printed side of every marker (outer black edge), mm, > 0;
            ``sizes`` overrides it per marker id.
        dictionary: an ArUco dictionary name (:func:`get_dictionary`).
        sizes: optional {marker id: side in mm} (a table marker printed larger).
    """

    def __init__(
        self,
        intrinsics: Intrinsics,
        marker_mm: float,
        dictionary: str = "4x4_50",
        sizes: Mapping[int, float] | None = None,
    ) -> None:
        check_marker_mm(marker_mm)
        for s in (sizes or {}).values():
            check_marker_mm(s)
        self.intrinsics = intrinsics
        self.marker_mm = float(marker_mm)
        self.sizes = {int(k): float(v) for k, v in (sizes or {}).items()}
        self.dictionary = dictionary
        self._detector = make_detector(dictionary)
        self._K = intrinsics.matrix
        self._bits = int(get_dictionary(dictionary).markerSize) + 2
        self._objects: dict[float, np.ndarray] = {}
        self._previous: dict[int, np.ndarray] = {}  # id -> last chosen rotation matrix

    def _object_points(self, marker_id: int) -> np.ndarray:
        side = self.sizes.get(marker_id, self.marker_mm)
        obj = self._objects.get(side)
        if obj is None:
            obj = self._objects[side] = marker_object_points(side)
        return obj

    def smooth(self, gray: np.ndarray) -> np.ndarray:
        """``gray`` under the :data:`PRE_BLUR_PX` Gaussian (what the detector sees)."""
        if not PRE_BLUR_PX:
            return gray
        import cv2

        return cv2.GaussianBlur(gray, (PRE_BLUR_PX, PRE_BLUR_PX), 0)

    def detect(self, gray: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """(id, 4x2 corners px) of every marker found in ``gray`` (uint8, H×W; give it
        :meth:`smooth`'s image)."""
        corners, ids, _ = self._detector.detectMarkers(gray)
        if ids is None:
            return []
        return [(int(i), c.reshape(4, 2)) for i, c in zip(ids.reshape(-1), corners, strict=True)]

    def check_image(self, gray: np.ndarray) -> None:
        h, w = gray.shape[:2]
        if (w, h) != self.intrinsics.size:
            raise CameraError(
                f"the video is {w}x{h} but the intrinsics are for "
                f"{self.intrinsics.width}x{self.intrinsics.height}: calibrate this camera "
                "at this resolution"
            )

    def estimate(self, gray: np.ndarray) -> dict[int, MarkerPose]:
        """Poses of the markers in ``gray`` by id (a repeated id: the first one found)."""
        self.check_image(gray)
        out: dict[int, MarkerPose] = {}
        found = self.detect(self.smooth(gray))
        if not found:
            return out
        refined = refine_corners(gray, np.stack([c for _, c in found]), self._bits, self.intrinsics)
        for (marker_id, _), corners in zip(found, refined, strict=True):
            if marker_id in out:
                continue
            pose = self.pose(marker_id, corners)
            if pose is not None:
                out[marker_id] = pose
        return out

    def pose(self, marker_id: int, corners: np.ndarray) -> MarkerPose | None:
        """Pose of one marker from its 4 *undistorted* corners (px, TL TR BR BL).

        None if solvePnP fails or gives a non-finite pose or one behind the camera.
        """
        cv2 = _aruco()
        img = np.ascontiguousarray(corners, dtype=np.float64).reshape(4, 1, 2)
        obj = self._object_points(marker_id)
        try:
            n, rvecs, tvecs, errs = cv2.solvePnPGeneric(
                obj, img, self._K, None, flags=cv2.SOLVEPNP_IPPE_SQUARE
            )
        except cv2.error:
            return None
        if not n:
            return None
        errs = np.asarray(errs, dtype=float).reshape(-1)
        choice = 0
        ambiguous = False
        if n > 1:
            best = int(np.argmin(errs))
            other = 1 - best
            choice = best
            ambiguous = bool(errs[other] <= AMBIGUITY_RATIO * max(errs[best], 1e-9))
            prev = self._previous.get(marker_id)
            if ambiguous and prev is not None:
                a0 = rotation_angle(prev, rotvec_to_matrix(rvecs[best]))
                a1 = rotation_angle(prev, rotvec_to_matrix(rvecs[other]))
                if a1 < a0:
                    choice = other
        rv = np.asarray(rvecs[choice], dtype=float).reshape(3)
        tv = np.asarray(tvecs[choice], dtype=float).reshape(3)
        if not (np.all(np.isfinite(rv)) and np.all(np.isfinite(tv)) and tv[2] > 0):
            return None
        r = rotvec_to_matrix(rv)
        if view_angle(r, tv) > math.radians(MAX_VIEW_ANGLE_DEG):
            return None
        self._previous[marker_id] = r
        return MarkerPose(
            id=marker_id,
            position_mm=(float(tv[0]), float(tv[1]), float(tv[2])),
            rotvec=(float(rv[0]), float(rv[1]), float(rv[2])),
            reprojection_px=float(errs[choice]),
            corners=tuple((float(x), float(y)) for x, y in corners.reshape(4, 2)),
            ambiguous=ambiguous,
        )

    def forget(self, marker_id: int | None = None) -> None:
        """Drop the orientation memory (all markers, or one) used to resolve ambiguity."""
        if marker_id is None:
            self._previous.clear()
        else:
            self._previous.pop(marker_id, None)


def view_angle(rotation: np.ndarray, position: np.ndarray) -> float:
    """Angle (rad) between a marker's face normal (its z axis) and the direction from
    the marker to the camera: 0 face on, π/2 edge on."""
    n = rotation[:, 2]
    to_cam = -np.asarray(position, dtype=float)
    c = float(n @ to_cam) / max(float(np.linalg.norm(to_cam)), 1e-12)
    return math.acos(max(-1.0, min(1.0, c)))


def check_marker_mm(value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and 2.0 <= v <= 1000.0):
        raise CameraError(
            f"marker_mm must be the printed marker side in mm in [2, 1000], got {value!r}"
        )
    return v
