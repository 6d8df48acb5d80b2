"""Synthetic webcam videos of hands playing ring-wire and mirror-square (tests, benches).

Each scene is built from poses known in the game's own frames and turned into
camera-frame marker poses with the inverses of ``devices.camera.hands``
(:func:`~devices.camera.synthetic.hand_in_camera`,
:func:`~devices.camera.synthetic.on_table`), then rendered
(:func:`~devices.camera.synthetic.write_marker_video`). Marker roles are the
camera input's defaults: 0 the right hand, 1 the left, 2 and 3 their grip
markers (``grip=markers``: shown while the hand is open, covered while it
grips), 4 the table marker.

- :func:`ring_wire_scene`: the virtual player's own hand poses (position,
  orientation, grip) from a headless ring-wire session, sampled at the
  video's rate; the markers turned ``1/rot_gain`` as far as the hands.
- :func:`mirror_square_scene`: both hands tracing their squares on the table
  in mirror symmetry, seen by a camera looking down at the table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from devices.camera.intrinsics import Intrinsics, save_intrinsics
from devices.camera.synthetic import (
    DEFAULT_INTRINSICS,
    MarkerPoses,
    facing_rotation,
    hand_in_camera,
    looking_down,
    on_table,
    write_marker_video,
)

FPS = 30.0
#: a grip marker's centre relative to its hand marker's, camera frame (mm): just below it
GRIP_OFFSET_MM = np.array([0.0, 55.0, 0.0])
#: the table pose of :func:`mirror_square_scene`: 650 mm from the lens, tilted 0.8 rad
TABLE = looking_down(650.0, 0.8)
#: mirror-square's square centres in the table frame (m): the game's defaults
SQUARE_X_M = 0.15
SQUARE_Y_M = 0.16


@dataclass(frozen=True)
class Scene:
    """A rendered scene: the video, the intrinsics file and what the hands did.

    Attributes:
        video, intrinsics: the files (``--input camera:source=VIDEO,intrinsics=FILE``).
        seconds: the video's length, s.
        truth: per frame, what the scene's hands did (scene-specific dicts).
    """

    video: Path
    intrinsics: Path
    seconds: float
    truth: list[dict]

    def input_option(self, **extra: object) -> str:
        """The ``--input`` value of this scene (``camera:source=...,intrinsics=...``)."""
        parts = [f"source={self.video}", f"intrinsics={self.intrinsics}"]
        parts += [f"{k}={v}" for k, v in extra.items()]
        return "camera:" + ",".join(parts)


def _intrinsics_file(folder: Path, k: Intrinsics) -> Path:
    path = folder / "intrinsics.json"
    save_intrinsics(k, path)
    return path


def ring_wire_poses(seconds: float, seed: int = 1, fps: float = FPS) -> list[dict]:
    """The ring-wire virtual player's hand poses, ``fps`` times a second for ``seconds``:
    ``{"t", "p": [right, left] (m), "rotvec": [..] (rad), "grip": [..], "ideal_s"}``."""
    from devices.base import quat_to_rotvec
    from game.runtime.build import headless_session

    session = headless_session("ring-wire", seed=seed, player={}, seconds=seconds)
    level = session.level
    out: list[dict] = []
    try:
        steps = round(session.spec.control_hz / fps)
        while not session.done and len(out) < round(seconds * fps):
            hands = level.hands
            out.append(
                {
                    "t": session.t,
                    "p": [tuple(h.p) for h in hands],
                    "rotvec": [tuple(float(v) for v in quat_to_rotvec(h.q)) for h in hands],
                    "grip": [float(h.grip) for h in hands],
                    "ideal_s": level.observation()["ideal_s"],
                }
            )
            session.run(steps / session.spec.control_hz)
    finally:
        session.finish("complete")
    return out


def ring_wire_scene(
    folder: Path,
    seconds: float = 12.0,
    seed: int = 1,
    rot_gain: float = 2.0,
    hide: tuple[float, float] | None = None,
    k: Intrinsics = DEFAULT_INTRINSICS,
) -> Scene:
    """A video of both hands (markers 0 and 1) and their grip markers (2 and 3) doing
    what the ring-wire virtual player did; ``hide`` = (start, end) s hides the left
    hand's marker (tracking loss)."""
    poses = ring_wire_poses(seconds, seed)
    frames: list[MarkerPoses] = []
    for i, rec in enumerate(poses):
        t = i / FPS
        frame: MarkerPoses = {}
        for k_hand, (mid, gid) in enumerate(((0, 2), (1, 3))):
            rv = np.asarray(rec["rotvec"][k_hand]) / rot_gain
            m_rv, m_pos = hand_in_camera(rec["p"][k_hand], rv)
            if hide is not None and mid == 1 and hide[0] <= t < hide[1]:
                continue
            frame[mid] = (m_rv, m_pos)
            if rec["grip"][k_hand] < 0.5:  # an open hand shows its grip marker
                frame[gid] = (facing_rotation(), m_pos + GRIP_OFFSET_MM)
        frames.append(frame)
    folder.mkdir(parents=True, exist_ok=True)
    video = folder / "ring_wire.avi"
    write_marker_video(video, frames, k, FPS)
    return Scene(video, _intrinsics_file(folder, k), len(frames) / FPS, poses)


def square_path(s_m: float, a: float) -> tuple[float, float]:
    """The healthy (clockwise) path point at arc length ``s_m`` (m), its square's frame."""
    from levels.mirror_square.geometry import point_at

    return point_at(s_m, a)


def mirror_square_scene(
    folder: Path,
    seconds: float = 10.0,
    lap_s: float = 8.0,
    a: float = 0.1,
    height_mm: float = 25.0,
    k: Intrinsics = DEFAULT_INTRINSICS,
) -> Scene:
    """A video of the table marker (4) and both hands' markers (1 left = healthy, 0 right =
    impaired) held ``height_mm`` over the table, tracing their squares in mirror symmetry
    (healthy clockwise from its bottom-left corner, a lap every ``lap_s`` s), after a
    second at the start corners while the table marker is calibrated.

    ``truth``: per frame ``{"t", "healthy": (x, y), "impaired": (x, y)}`` in each
    square's frame (m)."""
    frames: list[MarkerPoses] = []
    truth: list[dict] = []
    hold_s = 1.0
    n = round(seconds * FPS)
    for i in range(n):
        t = i / FPS
        s = max(0.0, t - hold_s) / lap_s * 8.0 * a
        hx, hy = square_path(s, a)
        ix, iy = -hx, hy  # the mirror path
        frame: MarkerPoses = {4: on_table(TABLE, (0.0, 0.0))}
        frame[1] = on_table(TABLE, (hx - SQUARE_X_M, hy + SQUARE_Y_M), height_mm, 0.1 * t)
        frame[0] = on_table(TABLE, (ix + SQUARE_X_M, iy + SQUARE_Y_M), height_mm, -0.1 * t)
        frames.append(frame)
        truth.append({"t": t, "healthy": (hx, hy), "impaired": (ix, iy)})
    folder.mkdir(parents=True, exist_ok=True)
    video = folder / "mirror_square.avi"
    write_marker_video(video, frames, k, FPS)
    return Scene(video, _intrinsics_file(folder, k), n / FPS, truth)


def distance_to_square(x: float, y: float, a: float) -> float:
    """Distance (m) of (x, y) from the outline of the square of half side ``a``."""
    dx, dy = abs(x) - a, abs(y) - a
    if dx <= 0 and dy <= 0:
        return -max(dx, dy)
    return math.hypot(max(dx, 0.0), max(dy, 0.0))
