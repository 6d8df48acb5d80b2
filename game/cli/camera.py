"""``python main.py camera print|calibrate|track``: the webcam input's set-up tools.

- ``camera print --out F.pdf``: the true-size PDF of the hand and table
  markers and the ChArUco board (:func:`devices.camera.write_pdf`);
- ``camera calibrate SOURCE --out F.json``: the intrinsics from a video of the
  board (:func:`devices.camera.calibrate`), with the reprojection error;
- ``camera track SOURCE --intrinsics F.json``: one JSON object per frame,
  ``{"frame": i, "t": s, "markers": {"ID": {"position_mm": [x, y, z],
  "rotvec": [rx, ry, rz]}}}`` (:func:`devices.camera.track`).

Every set-up problem (a missing file, a bad board spec, a webcam that will
not open) is a :class:`~devices.camera.CameraError`: one line, exit 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from game.cli.parser import EXIT_OK, EXIT_USAGE, PROG, one_line


def cmd_camera(args: argparse.Namespace) -> int:
    from devices.camera import CameraError

    actions = {"print": _print, "calibrate": _calibrate, "track": _track}
    try:
        return actions[args.action](args)
    except CameraError as exc:
        print(f"{PROG}: error: {one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE


def _print(args: argparse.Namespace) -> int:
    from devices.camera import write_pdf

    path = write_pdf(args.out, args.dictionary, args.marker_mm, args.table_mm, args.board)
    print(f"wrote {path.name}: markers at {args.marker_mm:g} mm and the board {args.board}")
    print("print at 100 % (no 'fit to page') and check the 100 mm scale bar with a ruler")
    return EXIT_OK


def _calibrate(args: argparse.Namespace) -> int:
    from devices.camera import calibrate, save_intrinsics

    cal = calibrate(args.source, board=args.board, flip=args.flip)
    save_intrinsics(cal.intrinsics, args.out, rms_px=round(cal.rms_px, 4), views=cal.views)
    k = cal.intrinsics
    print(
        f"wrote {Path(args.out).name}: {k.width}x{k.height}, fx {k.fx:.1f} fy {k.fy:.1f} px, "
        f"cx {k.cx:.1f} cy {k.cy:.1f} px"
    )
    print(
        f"reprojection error {cal.rms_px:.3f} px (RMS) from {cal.views} views "
        f"in {cal.frames} frames"
    )
    return EXIT_OK


def _track(args: argparse.Namespace) -> int:
    from devices.camera import track

    records = track(
        args.source,
        args.intrinsics,
        marker_mm=args.marker_mm,
        dictionary=args.dictionary,
        smooth=args.smooth,
        max_frames=args.frames,
        flip=args.flip,
    )
    out = sys.stdout
    for rec in records:
        if args.json:
            out.write(json.dumps(rec, allow_nan=False) + "\n")
        else:
            seen = ", ".join(
                f"{mid}: ({p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f}) mm"
                for mid, m in rec["markers"].items()
                for p in (m["position_mm"],)
            )
            out.write(f"frame {rec['frame']} t {rec['t']:.3f} s: {seen or 'no marker'}\n")
        out.flush()
    return EXIT_OK
