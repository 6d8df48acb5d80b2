"""``camera track`` on synthetic video from known poses: the accuracy the issue asks for.

Marker 40 mm at 30-60 cm, 640x480, noise and blur, lens distortion
(tests/camera/conftest.py): median position error <= 2 mm, median rotation
error <= 2 degrees, every frame detected. The video goes through a file and
``track`` exactly as the CLI's ``camera track`` would.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from camera_support import CAMERA

from devices.camera.markers import (
    MarkerPoseEstimator,
    marker_object_points,
    refine_corners,
    rotation_angle,
    rotvec_to_matrix,
)
from devices.camera.synthetic import Renderer, facing_rotation, marker_target
from devices.camera.tracker import track


def errors(records: list[dict], poses: list) -> tuple[np.ndarray, np.ndarray]:
    pos, rot = [], []
    for rec, (rv, p) in zip(records, poses, strict=True):
        m = rec["markers"].get("0")
        if m is None:
            continue
        pos.append(np.linalg.norm(np.asarray(m["position_mm"]) - p))
        rot.append(
            math.degrees(rotation_angle(rotvec_to_matrix(rv), rotvec_to_matrix(m["rotvec"])))
        )
    return np.array(pos), np.array(rot)


def test_track_meets_the_accuracy_figures(accuracy_video, intrinsics_file) -> None:
    path, poses = accuracy_video
    records = list(track(path, intrinsics_file, marker_mm=40.0, dictionary="4x4_50"))
    assert [r["frame"] for r in records] == list(range(len(poses)))
    assert records[1]["t"] == round(1 / 30.0, 6)  # the file's own clock
    pos, rot = errors(records, poses)
    assert len(pos) == len(poses)  # every frame detected
    assert np.median(pos) <= 2.0, np.median(pos)
    assert np.median(rot) <= 2.0, np.median(rot)
    # and no wild frames: the IPPE ambiguity was resolved every time
    assert np.percentile(pos, 90) <= 5.0
    assert rot.max() <= 5.0


def test_record_shape_and_frames(accuracy_video, intrinsics_file) -> None:
    path, poses = accuracy_video
    rec = next(iter(track(path, intrinsics_file, 40.0)))
    assert set(rec) == {"frame", "t", "markers"}
    assert set(rec["markers"]) == {"0"}
    m = rec["markers"]["0"]
    assert set(m) == {"position_mm", "rotvec"} and len(m["position_mm"]) == 3
    # x right, y down, z forward: the sign of every coordinate is the true one
    truth = poses[0][1]
    assert np.all(np.sign(m["position_mm"]) == np.sign(truth))


def test_marker_size_scales_the_distance(accuracy_video, intrinsics_file) -> None:
    """A marker declared twice its size is seen twice as far (pinhole similarity)."""
    path, _ = accuracy_video
    a = next(iter(track(path, intrinsics_file, 40.0)))["markers"]["0"]["position_mm"]
    b = next(iter(track(path, intrinsics_file, 80.0)))["markers"]["0"]["position_mm"]
    assert np.allclose(np.asarray(b), 2.0 * np.asarray(a), rtol=1e-6, atol=1e-3)


def test_edge_fit_removes_the_inward_corner_bias() -> None:
    """OpenCV's CORNER_REFINE_SUBPIX puts the corners of a blurred square ~0.2 px
    inwards (the marker looks smaller, so farther); the edge fit does not."""
    renderer = Renderer(CAMERA, seed=1)
    target = marker_target(0, 40.0)
    rng = np.random.default_rng(5)
    est = MarkerPoseEstimator(CAMERA, 40.0)
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    subpix = cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), params
    )
    obj = marker_object_points(40.0)
    ours, theirs = [], []
    for _ in range(12):
        rv = facing_rotation(rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-3, 3))
        p = np.array([rng.uniform(-60, 60), rng.uniform(-40, 40), rng.uniform(350, 550)])
        img = renderer.render([target.at(rv, p)], noise=0.0, blur_px=0.8)
        truth, _ = cv2.projectPoints(obj, rv, p, CAMERA.matrix, CAMERA.dist_coeffs)
        truth = truth.reshape(4, 2)
        und_truth = cv2.undistortPoints(
            truth.reshape(-1, 1, 2), CAMERA.matrix, CAMERA.dist_coeffs, P=CAMERA.matrix
        ).reshape(4, 2)
        ((_, c0),) = est.detect(est.smooth(img))
        fitted = refine_corners(img, c0[None], 6, CAMERA)[0]
        ours.append(_inward(fitted, und_truth))
        sc, _, _ = subpix.detectMarkers(img)
        theirs.append(_inward(sc[0].reshape(4, 2), truth))
    assert abs(np.mean(ours)) < 0.03, np.mean(ours)
    assert np.mean(theirs) > 0.1  # the bias the edge fit is there for
    assert np.mean(theirs) > 4 * abs(np.mean(ours))


def _inward(corners: np.ndarray, truth: np.ndarray) -> float:
    """Mean displacement of ``corners`` towards the marker centre, px."""
    centre = truth.mean(axis=0)
    u = (truth - centre) / np.linalg.norm(truth - centre, axis=1, keepdims=True)
    return float(-np.mean(np.sum((corners - truth) * u, axis=1)))
