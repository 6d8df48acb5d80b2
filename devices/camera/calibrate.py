"""Camera calibration from views of a ChArUco board (``camera calibrate``).

A ChArUco board is a chessboard whose white squares hold ArUco markers:
the markers name the chessboard corners, so a partly hidden or tilted
board still gives corners with known board coordinates. Each usable view
(at least ``min_corners`` corners, and different enough from the views
already kept) adds its corners; ``cv2.calibrateCamera`` (Zhang 2000) then
fits the focal lengths, principal point and distortion that minimise the
reprojection error over all views, which it returns as an RMS in pixels.

Board spec (``--board``): ``charuco:squares=7x5,square_mm=30,marker_mm=22``
with optional ``dictionary=4x4_50`` and ``first_id=10``: the board's
markers are ids ``first_id`` onwards, so that the hand and table markers
(ids 0-4) are never taken for a board's and a board left in view is not
taken for a hand. ``squares`` counts squares across x down, ``square_mm``
is a square's side and ``marker_mm`` a board marker's side, as printed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from devices.camera.capture import FrameSource
from devices.camera.intrinsics import CameraError, Intrinsics
from devices.camera.markers import detector_parameters, get_dictionary

DEFAULT_BOARD = "charuco:squares=7x5,square_mm=30,marker_mm=22"


@dataclass(frozen=True)
class BoardSpec:
    """A ChArUco board: squares (across, down), square and marker sides (mm), dictionary, ids."""

    squares: tuple[int, int] = (7, 5)
    square_mm: float = 30.0
    marker_mm: float = 22.0
    dictionary: str = "4x4_50"
    first_id: int = 10

    def __post_init__(self) -> None:
        sx, sy = self.squares
        if not (2 <= sx <= 40 and 2 <= sy <= 40):
            raise CameraError(f"board squares={sx}x{sy}: each count must be in [2, 40]")
        if not (math.isfinite(self.square_mm) and 5.0 <= self.square_mm <= 500.0):
            raise CameraError(f"board square_mm={self.square_mm}: use 5-500 mm")
        if not (math.isfinite(self.marker_mm) and 0.0 < self.marker_mm < self.square_mm):
            raise CameraError(
                f"board marker_mm={self.marker_mm}: must be smaller than square_mm={self.square_mm}"
            )
        d = get_dictionary(self.dictionary)
        size = int(d.bytesList.shape[0])
        if self.first_id < 0 or self.first_id + self.n_markers > size:
            raise CameraError(
                f"board first_id={self.first_id}: its {self.n_markers} markers do not fit in "
                f"{self.dictionary} (ids 0-{size - 1})"
            )

    @property
    def n_markers(self) -> int:
        """Markers on the board: one on every other square, (sx·sy) // 2."""
        return self.squares[0] * self.squares[1] // 2

    @property
    def size_mm(self) -> tuple[float, float]:
        return self.squares[0] * self.square_mm, self.squares[1] * self.square_mm

    @classmethod
    def parse(cls, text: str) -> BoardSpec:
        """``charuco:squares=7x5,square_mm=30,marker_mm=22[,dictionary=..][,first_id=..]``."""
        body = text.strip()
        kind, sep, rest = body.partition(":")
        if kind.strip().lower() != "charuco":
            raise CameraError(f"board {text!r}: only charuco:key=value,... boards are supported")
        values: dict[str, Any] = {}
        for item in (p for p in rest.split(",") if p.strip()):
            key, eq, raw = item.partition("=")
            key, raw = key.strip(), raw.strip()
            if not eq:
                raise CameraError(f"board option {item.strip()!r}: use key=value")
            if key not in ("squares", "square_mm", "marker_mm", "first_id", "dictionary"):
                raise CameraError(
                    f"board option {item.strip()!r}: use squares, square_mm, marker_mm, "
                    "dictionary or first_id"
                )
            try:
                if key == "squares":
                    a, x, b = raw.lower().partition("x")
                    if not x:
                        raise ValueError
                    values[key] = (int(a), int(b))
                elif key in ("square_mm", "marker_mm"):
                    values[key] = float(raw)
                elif key == "first_id":
                    values[key] = int(raw)
                else:
                    values[key] = raw
            except ValueError:
                raise CameraError(f"board option {key}={raw!r} is not valid") from None
        return cls(**values)

    def make(self):
        """The ``cv2.aruco.CharucoBoard`` (lengths in mm)."""
        import cv2

        ids = np.arange(self.first_id, self.first_id + self.n_markers, dtype=np.int32)
        return cv2.aruco.CharucoBoard(
            self.squares,
            float(self.square_mm),
            float(self.marker_mm),
            get_dictionary(self.dictionary),
            ids,
        )


@dataclass(frozen=True)
class Calibration:
    """Result of :func:`calibrate`.

    Attributes:
        intrinsics: the fitted intrinsics.
        rms_px: RMS reprojection error over all corners of all views, px.
        views: views used; frames: frames read.
        view_errors_px: RMS reprojection error of each view, px.
    """

    intrinsics: Intrinsics
    rms_px: float
    views: int
    frames: int
    view_errors_px: tuple[float, ...] = field(default_factory=tuple)

    def to_json(self) -> dict[str, Any]:
        """The intrinsics file's object, with the calibration's figures as notes."""
        return {
            **self.intrinsics.to_dict(),
            "rms_px": round(self.rms_px, 4),
            "views": self.views,
        }


def calibrate(
    source: str | int | Path,
    board: str | BoardSpec = DEFAULT_BOARD,
    max_views: int = 40,
    min_corners: int = 12,
    min_views: int = 6,
    max_frames: int | None = None,
    fix_k3: bool = True,
    min_shift: float = 0.04,
    on_view: Callable[[int, int, int], None] | None = None,
    flip: bool = False,
    size: tuple[int, int] | None = (640, 480),
) -> Calibration:
    """Calibrate the camera seen in ``source`` (a video file or webcam) from a ChArUco board.

    Args:
        source: webcam index or video file of the board shown at many
            positions and tilts (tilt matters: face-on views alone cannot
            separate the focal length from the distance).
        board: a :class:`BoardSpec` or its text (:data:`DEFAULT_BOARD`).
        max_views: stop collecting after this many views.
        min_corners: corners a view needs to be used.
        min_views: fewer usable views is an error.
        max_frames: frames to read at most (a webcam: the time budget).
        fix_k3: keep k3 = 0 (a webcam lens rarely needs it, and a few views
            cannot pin it down).
        min_shift: a view is kept only if its corners moved by at least this
            fraction of the image diagonal (mean over shared corners) from
            every view kept so far.
        on_view: called as ``on_view(frame_index, corners, views_kept)`` for
            each frame with a board (progress for a live preview).
        flip: mirror frames left-right (as ``CameraOptions.flip``).
        size: (width, height) to ask a webcam for, px: the resolution the
            intrinsics are for (a video file is what it is).

    Returns:
        the :class:`Calibration`; :class:`CameraError` for a bad board spec,
        a bad source or too few usable views.
    """
    import cv2

    spec = board if isinstance(board, BoardSpec) else BoardSpec.parse(board)
    cb = spec.make()
    detector = cv2.aruco.CharucoDetector(cb)
    detector.setDetectorParameters(detector_parameters())
    objs: list[np.ndarray] = []
    imgs: list[np.ndarray] = []
    kept: list[dict[int, np.ndarray]] = []
    image_size: tuple[int, int] | None = None
    frames = 0
    with FrameSource(source, size=size, flip=flip) as src:
        for frame in src:
            frames += 1
            gray = frame.gray
            if image_size is None:
                image_size = (gray.shape[1], gray.shape[0])
            diag = math.hypot(*image_size)
            cc, ci, _, _ = detector.detectBoard(gray)
            n = 0 if ci is None else len(ci)
            if n >= min_corners:
                pts = {int(i): p.reshape(2) for i, p in zip(ci.reshape(-1), cc, strict=True)}
                if _is_new(pts, kept, min_shift * diag):
                    obj, img = cb.matchImagePoints(cc, ci)
                    if obj is not None and len(obj) >= min_corners and not _collinear(obj):
                        objs.append(obj.reshape(-1, 3).astype(np.float32))
                        imgs.append(img.reshape(-1, 2).astype(np.float32))
                        kept.append(pts)
            if on_view is not None and n:
                on_view(frame.index, n, len(kept))
            if len(kept) >= max_views or (max_frames is not None and frames >= max_frames):
                break
    if len(kept) < min_views:
        raise CameraError(
            f"{src.name}: only {len(kept)} usable view(s) of the board in {frames} frame(s), "
            f"need {min_views}: show the whole board, tilted, at several places in the picture"
        )
    assert image_size is not None
    flags = cv2.CALIB_FIX_K3 if fix_k3 else 0
    rms, k, dist, rvecs, tvecs = cv2.calibrateCamera(
        objs, imgs, image_size, None, None, flags=flags
    )
    errors = []
    for obj, img, rv, tv in zip(objs, imgs, rvecs, tvecs, strict=True):
        proj, _ = cv2.projectPoints(obj, rv, tv, k, dist)
        errors.append(float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1)))))
    d = np.asarray(dist, dtype=float).reshape(-1)
    d5 = [float(v) for v in (list(d[:5]) + [0.0] * 5)[:5]]
    intr = Intrinsics(
        width=image_size[0],
        height=image_size[1],
        fx=float(k[0, 0]),
        fy=float(k[1, 1]),
        cx=float(k[0, 2]),
        cy=float(k[1, 2]),
        dist=tuple(d5),  # type: ignore[arg-type]
    )
    return Calibration(intr, float(rms), len(kept), frames, tuple(errors))


def _is_new(pts: dict[int, np.ndarray], kept: list[dict[int, np.ndarray]], shift: float) -> bool:
    for old in kept:
        common = pts.keys() & old.keys()
        if len(common) < 0.5 * min(len(pts), len(old)):
            continue  # mostly different corners: a different view
        d = np.mean([np.linalg.norm(pts[i] - old[i]) for i in common])
        if d < shift:
            return False
    return True


def _collinear(obj: np.ndarray) -> bool:
    """All corners on one line of the board (no use for calibration)."""
    p = obj.reshape(-1, 3)[:, :2]
    d = p - p.mean(axis=0)
    return bool(np.linalg.matrix_rank(d, tol=1e-6) < 2)
