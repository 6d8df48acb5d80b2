"""Marker tracking over frames: poses, One Euro smoothing, and when each marker was last seen.

:class:`MarkerTracker` is plain and deterministic: it is handed frames with
their time stamps (by a capture thread, or by the session's clock for a
file played headless) and keeps, per marker id, the filtered pose and the
time it was last seen. A marker that has not been seen for longer than
``reset_after_s`` starts its filter afresh when it comes back (it jumps to
where it is instead of gliding there from where it was lost).

:func:`track` is what ``camera track`` prints: one plain dict per frame.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from devices.base import quat_to_rotvec, rotvec_to_quat
from devices.camera.capture import FrameSource
from devices.camera.filters import POSITION_PARAMS, ROTATION_PARAMS, OneEuroParams, PoseFilter
from devices.camera.intrinsics import Intrinsics, load_intrinsics
from devices.camera.markers import MarkerPose, MarkerPoseEstimator, check_marker_mm

#: a marker unseen for longer than this restarts its filter when it is back, s
RESET_AFTER_S = 0.25


@dataclass(frozen=True)
class TrackedMarker:
    """A marker's latest smoothed pose.

    Attributes:
        position_mm: centre in the camera frame (x right, y down, z forward), mm.
        quat: orientation (w, x, y, z) of R, marker frame → camera frame.
        seen_t: time (s, the frames' clock) it was last detected.
        raw: the unfiltered pose of that frame.
    """

    position_mm: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    seen_t: float
    raw: MarkerPose

    @property
    def rotvec(self) -> tuple[float, float, float]:
        r = quat_to_rotvec(self.quat)
        return float(r[0]), float(r[1]), float(r[2])


@dataclass(frozen=True)
class TrackingSnapshot:
    """What the tracker knows after a frame: its time and index and every marker seen so far."""

    t: float = -math.inf
    frame: int = -1
    markers: Mapping[int, TrackedMarker] = field(default_factory=dict)
    visible: frozenset[int] = frozenset()

    def lost_s(self, marker_id: int, now: float) -> float:
        """Seconds since ``marker_id`` was last seen (inf if never)."""
        m = self.markers.get(marker_id)
        return math.inf if m is None else max(0.0, now - m.seen_t)


class MarkerTracker:
    """Frames in, smoothed marker poses out.

    Args:
        estimator: detection and pose (:class:`MarkerPoseEstimator`).
        position: One Euro parameters of the position, mm.
        rotation: One Euro parameters of the orientation, rad.
        ids: the marker ids to track (None: every id seen).
        smooth: False gives the raw poses (``camera track`` without filtering).
    """

    def __init__(
        self,
        estimator: MarkerPoseEstimator,
        position: OneEuroParams = POSITION_PARAMS,
        rotation: OneEuroParams = ROTATION_PARAMS,
        ids: Iterable[int] | None = None,
        smooth: bool = True,
        reset_after_s: float = RESET_AFTER_S,
    ) -> None:
        self.estimator = estimator
        self.position_params = position
        self.rotation_params = rotation
        self.ids = None if ids is None else frozenset(int(i) for i in ids)
        self.smooth = smooth
        self.reset_after_s = float(reset_after_s)
        self._filters: dict[int, PoseFilter] = {}
        self._markers: dict[int, TrackedMarker] = {}
        self.snapshot = TrackingSnapshot()
        self.frames = 0

    def process(self, t: float, gray: np.ndarray, frame: int | None = None) -> TrackingSnapshot:
        """Detect, estimate and smooth in one frame taken at ``t`` s; the new snapshot."""
        for marker_id, m in self._markers.items():
            if t - m.seen_t > self.reset_after_s:
                self.estimator.forget(marker_id)  # no stale orientation settles an ambiguity
        poses = self.estimator.estimate(gray)
        visible = []
        for marker_id, pose in poses.items():
            if self.ids is not None and marker_id not in self.ids:
                continue
            visible.append(marker_id)
            q = rotvec_to_quat(pose.rotvec)
            prev = self._markers.get(marker_id)
            filt = self._filters.get(marker_id)
            if filt is None:
                filt = self._filters[marker_id] = PoseFilter(
                    self.position_params, self.rotation_params
                )
            if prev is None or t - prev.seen_t > self.reset_after_s:
                filt.reset()
            if self.smooth:
                p, q = filt(t, pose.position_mm, q)
            else:
                p = np.asarray(pose.position_mm)
            self._markers[marker_id] = TrackedMarker(
                position_mm=(float(p[0]), float(p[1]), float(p[2])),
                quat=(float(q[0]), float(q[1]), float(q[2]), float(q[3])),
                seen_t=float(t),
                raw=pose,
            )
        self.frames += 1
        self.snapshot = TrackingSnapshot(
            t=float(t),
            frame=self.frames - 1 if frame is None else int(frame),
            markers=dict(self._markers),
            visible=frozenset(visible),
        )
        return self.snapshot


def frame_record(snapshot: TrackingSnapshot, smoothed: bool = False) -> dict:
    """One line of ``camera track --json``: the markers seen in this frame.

    ``{"frame": i, "t": s, "markers": {"ID": {"position_mm": [x, y, z], "rotvec": [rx, ry, rz]}}}``:
    the marker centre in the camera frame (mm) and the rotation vector (rad)
    of marker frame → camera frame, OpenCV's ArUco axes.
    """
    markers = {}
    for marker_id in sorted(snapshot.visible):
        m = snapshot.markers[marker_id]
        if smoothed:
            pos, rv = m.position_mm, m.rotvec
        else:
            pos, rv = m.raw.position_mm, m.raw.rotvec
        markers[str(marker_id)] = {
            "position_mm": [round(v, 3) for v in pos],
            "rotvec": [round(v, 6) for v in rv],
        }
    return {"frame": snapshot.frame, "t": round(snapshot.t, 6), "markers": markers}


def track(
    source: str | int | Path,
    intrinsics: Intrinsics | str | Path,
    marker_mm: float = 40.0,
    dictionary: str = "4x4_50",
    smooth: bool = False,
    max_frames: int | None = None,
    flip: bool = False,
) -> Iterator[dict]:
    """Track every marker of ``dictionary`` in ``source``: one :func:`frame_record` per frame.

    ``intrinsics`` an :class:`Intrinsics` or the path of its JSON file;
    ``marker_mm`` the printed side (outer black edge), mm. Raw poses by
    default (``smooth`` applies the One Euro filters). Every set-up problem
    (file, JSON, dictionary, source, image size) raises one
    :class:`~devices.camera.intrinsics.CameraError` before the first record.
    A webcam runs until ``max_frames`` or until the caller stops iterating.
    """
    k = intrinsics if isinstance(intrinsics, Intrinsics) else load_intrinsics(intrinsics)
    check_marker_mm(marker_mm)
    estimator = MarkerPoseEstimator(k, marker_mm, dictionary)
    tracker = MarkerTracker(estimator, smooth=smooth)
    src = FrameSource(source, size=k.size, flip=flip).open()
    try:
        t0: float | None = None
        for frame in src:
            if t0 is None:
                estimator.check_image(frame.gray)
                t0 = frame.t if not src.is_file else 0.0
            snap = tracker.process(frame.t - t0, frame.gray, frame.index)
            yield frame_record(snap, smoothed=smooth)
            if max_frames is not None and frame.index + 1 >= max_frames:
                return
    finally:
        src.close()
