"""The grammar of ``python main.py camera print|calibrate|track`` (commands: game.cli.camera).

Kept apart from the commands so that the parser imports nothing of theirs
(no opencv, no numpy while the command line is read).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path


def _marker_mm(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a size in mm, got {text!r}") from None
    if not (math.isfinite(v) and 2.0 <= v <= 1000.0):  # devices.camera.markers.check_marker_mm
        raise argparse.ArgumentTypeError(f"must be the printed side in mm in [2, 1000], got {text}")
    return v


def _frames(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {v}")
    return v


#: devices.camera.DEFAULT_BOARD, written out so that building the parser loads no numpy
DEFAULT_BOARD = "charuco:squares=7x5,square_mm=30,marker_mm=22"


def add_camera_parser(sub: argparse._SubParsersAction, parser_class: type) -> None:
    """The ``camera`` command and its three actions (docs/cli.md, docs/camera.md)."""
    cam = sub.add_parser("camera", help="webcam markers: print, calibrate, track")
    csub = cam.add_subparsers(dest="action", metavar="ACTION", parser_class=parser_class)
    csub.required = True
    pr = csub.add_parser("print", help="a true-size PDF of the markers and the ChArUco board")
    pr.add_argument("--out", type=Path, required=True, metavar="FILE.pdf")
    pr.add_argument("--marker-mm", type=_marker_mm, default=40.0, help="hand marker side, mm")
    pr.add_argument("--table-mm", type=_marker_mm, default=None, help="table marker side, mm")
    pr.add_argument("--dictionary", default="4x4_50", help="ArUco dictionary (default 4x4_50)")
    pr.add_argument("--board", default=DEFAULT_BOARD, metavar="SPEC", help="ChArUco board")
    cal = csub.add_parser("calibrate", help="intrinsics from a video of the ChArUco board")
    cal.add_argument("source", metavar="SOURCE", help="webcam index (0) or video file")
    cal.add_argument("--board", default=DEFAULT_BOARD, metavar="SPEC", help="ChArUco board")
    cal.add_argument("--out", type=Path, required=True, metavar="FILE.json")
    cal.add_argument("--flip", action="store_true", help="mirror frames (a mirroring driver)")
    tr = csub.add_parser("track", help="marker poses, one line (or JSON object) per frame")
    tr.add_argument("source", metavar="SOURCE", help="webcam index (0) or video file")
    tr.add_argument("--intrinsics", type=Path, required=True, metavar="FILE.json")
    tr.add_argument("--marker-mm", type=_marker_mm, default=40.0, help="marker side, mm")
    tr.add_argument("--dictionary", default="4x4_50", help="ArUco dictionary (default 4x4_50)")
    tr.add_argument("--json", action="store_true", help="one JSON object per frame")
    tr.add_argument("--smooth", action="store_true", help="One Euro filtered poses")
    tr.add_argument("--frames", type=_frames, metavar="N", help="stop after N frames")
    tr.add_argument("--flip", action="store_true", help="mirror frames (a mirroring driver)")
