"""The renderer and the lens model the tests rely on, against OpenCV's own projection."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from camera_support import CAMERA

from devices.camera.markers import marker_object_points, matrix_to_rotvec, rotvec_to_matrix
from devices.camera.synthetic import (
    BLACK,
    WHITE,
    Renderer,
    distort_normalised,
    facing_rotation,
    marker_target,
    undistort_normalised,
)


def test_distortion_matches_opencv_and_inverts() -> None:
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.5, 0.5, size=(200, 2))
    dist = (-0.12, 0.08, 0.001, -0.0005, 0.01)
    k = np.eye(3)
    pts = np.column_stack([xy, np.ones(len(xy))])
    ref, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), k, np.array(dist))
    xd, yd = distort_normalised(xy[:, 0], xy[:, 1], dist)
    assert np.allclose(np.column_stack([xd, yd]), ref.reshape(-1, 2), atol=1e-12)
    xu, yu = undistort_normalised(xd, yd, dist)
    assert np.allclose(np.column_stack([xu, yu]), xy, atol=1e-9)


def test_rodrigues_agrees_with_opencv() -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        rv = rng.normal(0.0, 1.0, 3)
        ref, _ = cv2.Rodrigues(rv)
        assert np.allclose(rotvec_to_matrix(rv), ref, atol=1e-12)
        assert np.allclose(rotvec_to_matrix(matrix_to_rotvec(ref)), ref, atol=1e-12)


def test_a_face_on_marker_has_its_edges_where_the_pinhole_puts_them() -> None:
    """40 mm at 600 mm with f = 600 px is 40 px wide, centred on (cx, cy): its left edge
    crosses half grey at cx - 20 (no blur, no noise, no distortion)."""
    from devices.camera.intrinsics import Intrinsics

    k = Intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
    img = Renderer(k).render(
        [marker_target(0, 40.0).at(facing_rotation(), (0.0, 0.0, 600.0))], noise=0.0, blur_px=0.0
    )
    row = img[239 - 17].astype(float)  # a row through the top border bit (6.7 px high)
    mid = 0.5 * (BLACK + WHITE)
    c = 290 + int(np.flatnonzero(row[290:] < mid)[0])  # first dark pixel on the white card
    crossing = c - 1 + (row[c - 1] - mid) / (row[c - 1] - row[c])
    assert crossing == pytest.approx(319.5 - 20.0, abs=0.02)


def test_rendered_corners_are_where_opencv_projects_them() -> None:
    """Dark-light transitions of a tilted marker sit on its projected outline (distorted)."""
    rv = facing_rotation(0.4, -0.3, 0.2)
    p = np.array([40.0, -30.0, 450.0])
    img = Renderer(CAMERA).render([marker_target(0, 40.0).at(rv, p)], noise=0.0, blur_px=0.0)
    corners, _ = cv2.projectPoints(
        marker_object_points(40.0), rv, p, CAMERA.matrix, CAMERA.dist_coeffs
    )
    c = corners.reshape(4, 2)
    centre = c.mean(axis=0)
    for k in range(4):
        # just inside a corner is black, just outside (diagonally) is the white card
        d = (c[k] - centre) / np.linalg.norm(c[k] - centre)
        inside = np.round(c[k] - 2.0 * d).astype(int)
        outside = np.round(c[k] + 2.0 * d).astype(int)
        assert img[inside[1], inside[0]] < 60 and img[outside[1], outside[0]] > 190


def test_view_angle_and_the_oblique_cut() -> None:
    """0 face on, the tilt itself when the marker turns on the optical axis; a marker
    turned beyond MAX_VIEW_ANGLE_DEG gives no pose."""
    import math

    from devices.camera.markers import MAX_VIEW_ANGLE_DEG, MarkerPoseEstimator, view_angle

    p = np.array([0.0, 0.0, 500.0])
    assert view_angle(rotvec_to_matrix(facing_rotation()), p) == pytest.approx(0.0, abs=1e-12)
    assert view_angle(rotvec_to_matrix(facing_rotation(0.5, 0.0, 1.0)), p) == pytest.approx(0.5)
    renderer = Renderer(CAMERA)
    est = MarkerPoseEstimator(CAMERA, 40.0)
    target = marker_target(0, 40.0)
    seen = {}
    for deg in (60.0, MAX_VIEW_ANGLE_DEG + 3.0):
        img = renderer.render(
            [target.at(facing_rotation(math.radians(deg), 0.0, 0.3), (0.0, 0.0, 350.0))],
            noise=0.0,
            blur_px=0.5,
        )
        found = [i for i, _ in est.detect(est.smooth(img))]
        seen[deg] = (found, 0 in est.estimate(img))
    # detected both times, but the oblique one gives no pose
    assert seen == {60.0: ([0], True), MAX_VIEW_ANGLE_DEG + 3.0: ([0], False)}
