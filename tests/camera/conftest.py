"""Shared synthetic scenes for the camera tests: rendered once per test session."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from camera_support import BLUR_PX, CAMERA, FPS, NOISE

from devices.camera.intrinsics import save_intrinsics
from devices.camera.synthetic import Renderer, facing_rotation, marker_target, write_video


@pytest.fixture(scope="session")
def intrinsics_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("camera") / "intrinsics.json"
    save_intrinsics(CAMERA, path)
    return path


def random_poses(rng: np.random.Generator, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` marker poses at 30-60 cm, inside the picture, tilted up to ±35° and spun
    freely: (rotvec marker → camera, position mm)."""
    out = []
    for _ in range(n):
        z = rng.uniform(300.0, 600.0)
        x = rng.uniform(-0.22, 0.22) * z
        y = rng.uniform(-0.17, 0.17) * z
        rv = facing_rotation(
            rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(-math.pi, math.pi)
        )
        out.append((rv, np.array([x, y, z])))
    return out


@pytest.fixture(scope="session")
def accuracy_video(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list]:
    """90 frames of marker 0 (40 mm) at a random pose each, with noise and blur:
    the video file and the true poses frame by frame."""
    rng = np.random.default_rng(2024)
    renderer = Renderer(CAMERA, seed=7)
    target = marker_target(0, 40.0)
    poses = random_poses(rng, 90)
    images = [renderer.render([target.at(rv, p)], rng, NOISE, BLUR_PX) for rv, p in poses]
    path = tmp_path_factory.mktemp("camera") / "accuracy.avi"
    write_video(path, images, FPS)
    return path, poses
