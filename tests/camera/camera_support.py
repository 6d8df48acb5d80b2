"""The synthetic webcam the camera tests share (its fixtures are in this folder's conftest)."""

from __future__ import annotations

from devices.camera.intrinsics import Intrinsics

#: a webcam-like camera with some barrel distortion
CAMERA = Intrinsics(
    width=640, height=480, fx=600.0, fy=598.0, cx=321.0, cy=238.5, dist=(-0.06, 0.05, 0.0, 0.0, 0.0)
)
FPS = 30.0
NOISE = 3.0  # grey levels (a webcam in a lit room)
BLUR_PX = 0.8
