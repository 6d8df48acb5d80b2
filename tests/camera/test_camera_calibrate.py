"""Calibration from synthetic ChArUco views recovers the camera they were rendered with."""

from __future__ import annotations

import numpy as np
import pytest

from devices.camera.calibrate import DEFAULT_BOARD, BoardSpec, calibrate
from devices.camera.intrinsics import Intrinsics, load_intrinsics, save_intrinsics
from devices.camera.synthetic import Renderer, charuco_target, facing_rotation, write_video

#: the camera to recover: off-centre principal point, unequal focal lengths, barrel
#: distortion with a little tangential
TRUE = Intrinsics(
    width=640,
    height=480,
    fx=615.0,
    fy=610.0,
    cx=324.0,
    cy=236.0,
    dist=(-0.12, 0.08, 0.001, -0.0005, 0.0),
)


@pytest.fixture(scope="module")
def board_video(tmp_path_factory: pytest.TempPathFactory):
    """24 views of the default board at 38-65 cm, tilted up to ±35°, noise and blur."""
    rng = np.random.default_rng(5)
    renderer = Renderer(TRUE, seed=2)
    target = charuco_target(BoardSpec.parse(DEFAULT_BOARD).make())
    images = []
    for _ in range(24):
        z = rng.uniform(380.0, 650.0)
        rv = facing_rotation(rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(-0.4, 0.4))
        p = (rng.uniform(-0.15, 0.15) * z, rng.uniform(-0.12, 0.12) * z, z)
        images.append(renderer.render([target.at(rv, p)], rng, noise=3.0, blur_px=0.8))
    path = tmp_path_factory.mktemp("calib") / "board.avi"
    write_video(path, images)
    return path


def test_calibration_recovers_the_intrinsics(board_video, tmp_path) -> None:
    cal = calibrate(board_video)
    k = cal.intrinsics
    assert (k.width, k.height) == (640, 480)
    assert k.fx == pytest.approx(TRUE.fx, rel=0.01) and k.fy == pytest.approx(TRUE.fy, rel=0.01)
    assert abs(k.cx - TRUE.cx) < 3.0 and abs(k.cy - TRUE.cy) < 3.0
    assert k.dist[0] == pytest.approx(TRUE.dist[0], abs=0.03)
    assert k.dist[4] == 0.0  # k3 held at zero
    assert cal.rms_px < 0.3 and cal.views >= 10 and cal.frames == 24
    assert len(cal.view_errors_px) == cal.views and max(cal.view_errors_px) < 0.6
    # where it matters: the fitted model projects like the true one across the picture
    u, v = np.meshgrid(np.linspace(64, 576, 7), np.linspace(48, 432, 5))  # the inner 80 %
    pts = np.stack([u.ravel(), v.ravel()], axis=1)
    assert _reprojection_gap(pts, TRUE, k) < 1.0  # px
    # the file the CLI writes reads back as these intrinsics
    out = tmp_path / "cam.json"
    save_intrinsics(k, out, **{key: v for key, v in cal.to_json().items() if key == "rms_px"})
    assert load_intrinsics(out) == k


def _reprojection_gap(pixels: np.ndarray, a: Intrinsics, b: Intrinsics) -> float:
    """Max pixel distance between where camera ``a``'s rays through ``pixels`` (at 50 cm)
    land under camera ``b``."""
    import cv2

    und = cv2.undistortPoints(pixels.reshape(-1, 1, 2), a.matrix, a.dist_coeffs).reshape(-1, 2)
    pts3 = np.column_stack([und * 500.0, np.full(len(und), 500.0)])
    proj, _ = cv2.projectPoints(pts3, np.zeros(3), np.zeros(3), b.matrix, b.dist_coeffs)
    return float(np.max(np.linalg.norm(proj.reshape(-1, 2) - pixels, axis=1)))


def test_board_spec_defaults_and_parsing() -> None:
    spec = BoardSpec.parse("charuco:squares=7x5,square_mm=30,marker_mm=22")
    assert spec == BoardSpec() and spec.n_markers == 17 and spec.size_mm == (210.0, 150.0)
    board = spec.make()
    assert list(board.getIds().ravel()) == list(range(10, 27))  # clear of the hand markers
    other = BoardSpec.parse("charuco: squares = 5x4 , square_mm=40, marker_mm=30, first_id=0")
    assert other.squares == (5, 4) and other.first_id == 0


def test_the_calibrate_command_writes_the_intrinsics_and_prints_the_error(
    board_video, tmp_path
) -> None:
    """``python main.py camera calibrate SOURCE --out F.json``: the issue's JSON keys,
    the reprojection error printed, exit 0."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    out = tmp_path / "cam.json"
    proc = subprocess.run(
        [sys.executable, str(root / "main.py"), "camera", "calibrate", str(board_video)]
        + ["--board", DEFAULT_BOARD, "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text(encoding="utf-8"))
    assert {"width", "height", "fx", "fy", "cx", "cy", "dist"} <= set(data)
    assert len(data["dist"]) == 5 and data["views"] >= 10
    assert data["fx"] == pytest.approx(TRUE.fx, rel=0.01)
    assert f"reprojection error {data['rms_px']:.3f} px" in proc.stdout
