"""A webcam as a 6-DOF input: ArUco markers held in the hands (docs/camera.md).

Modules (each imports opencv only inside its functions):

- :mod:`~devices.camera.intrinsics`: the camera model and its JSON file; :class:`CameraError`;
- :mod:`~devices.camera.markers`: ArUco detection, edge-fitted corners, pose by ``solvePnP``;
- :mod:`~devices.camera.filters`: the One Euro filter for positions and orientations;
- :mod:`~devices.camera.capture`: webcam / video-file frame sources;
- :mod:`~devices.camera.tracker`: poses over frames, and :func:`track` (``camera track``);
- :mod:`~devices.camera.hands`: :class:`CameraInput` (``--input camera:...``), the
  tracking-loss :class:`TrackingGate`;
- :mod:`~devices.camera.calibrate`: :func:`calibrate` from ChArUco views (``camera calibrate``);
- :mod:`~devices.camera.printout`: the true-size PDF of markers and board (``camera print``);
- :mod:`~devices.camera.synthetic`: rendered views of markers at known poses (tests, bench).
"""

from __future__ import annotations

from devices.camera.calibrate import DEFAULT_BOARD, BoardSpec, Calibration, calibrate
from devices.camera.hands import (
    PAUSE_AFTER_S,
    RESUME_COUNTDOWN_S,
    CameraInput,
    CameraOptions,
    CameraStatus,
    GateState,
    TrackingGate,
    open_camera_input,
)
from devices.camera.intrinsics import CameraError, Intrinsics, load_intrinsics, save_intrinsics
from devices.camera.printout import write_pdf
from devices.camera.tracker import track

__all__ = [
    "DEFAULT_BOARD",
    "PAUSE_AFTER_S",
    "RESUME_COUNTDOWN_S",
    "BoardSpec",
    "Calibration",
    "CameraError",
    "CameraInput",
    "CameraOptions",
    "CameraStatus",
    "GateState",
    "Intrinsics",
    "TrackingGate",
    "calibrate",
    "load_intrinsics",
    "open_camera_input",
    "save_intrinsics",
    "track",
    "write_pdf",
]
