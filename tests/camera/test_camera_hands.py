"""The camera as a human input: hands in the space and table frames, loss, grip, options."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest
from camera_support import BLUR_PX, CAMERA, FPS, NOISE

from devices.camera.hands import (
    CameraInput,
    CameraOptions,
    space_position,
    space_rotation,
)
from devices.camera.intrinsics import CameraError
from devices.camera.markers import rotation_angle, rotvec_to_matrix
from devices.camera.synthetic import (
    Renderer,
    hand_in_camera,
    looking_down,
    marker_target,
    on_table,
    write_video,
)
from devices.input import InputState
from devices.input_hub import restrict_inputs

R_UP = np.diag([1.0, -1.0, -1.0])  # a marker facing the camera upright, camera frame


def rot(axis, angle: float) -> np.ndarray:
    a = np.asarray(axis, float)
    return rotvec_to_matrix(a / np.linalg.norm(a) * angle)


# ----------------------------------------------------------------- frames
def test_space_position_hand_computed() -> None:
    # 10 cm to the image's left of the axis (the subject's right), 5 cm above it,
    # 10 cm beyond the origin (towards the subject): (+0.1, +0.05, +0.1) m
    assert space_position((-100.0, -50.0, 650.0), (0.0, 0.0, 550.0)) == pytest.approx(
        (0.1, 0.05, 0.1)
    )


@pytest.mark.parametrize(
    ("cam_axis", "space_axis"),
    [((0, -1, 0), (0, 1, 0)), ((-1, 0, 0), (1, 0, 0)), ((0, 0, 1), (0, 0, 1))],
    ids=["about up", "about the subject's right", "about towards the subject"],
)
def test_turning_the_marker_turns_the_hand_the_same_way(cam_axis, space_axis) -> None:
    """The same physical turn, written in camera axes (up = -y, subject's right = -x,
    towards the subject = +z) on the upright marker, is that turn in the space frame."""
    assert np.allclose(space_rotation(R_UP), np.eye(3))
    for angle in (0.3, -0.7, 1.2):
        r_cam = rot(cam_axis, angle) @ R_UP
        assert np.allclose(space_rotation(r_cam), rot(space_axis, angle), atol=1e-12)


# -------------------------------------------------------------- scenes
def space_path(t: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Both hands moving slowly (about 60 mm/s, 0.4 rad/s) in the space frame."""
    right = np.array([0.16 + 0.04 * math.sin(1.5 * t), 0.02 * math.cos(t), 0.03 * math.sin(t)])
    left = np.array([-0.16, 0.03 * math.sin(1.2 * t), -0.02])
    return {
        "right": (right, np.array([0.0, 0.25 * math.sin(1.5 * t), 0.1])),
        "left": (left, np.array([0.2, -0.2, 0.3 * math.sin(t)])),
    }


HIDE = (45, 75)  # frames where the left marker is hidden (1.0 s)


@pytest.fixture(scope="module")
def space_video(tmp_path_factory: pytest.TempPathFactory):
    renderer = Renderer(CAMERA, seed=3)
    rng = np.random.default_rng(11)
    targets = {"right": marker_target(0), "left": marker_target(1)}
    images = []
    for i in range(110):
        scene = []
        for hand, (p, rv) in space_path(i / FPS).items():
            if hand == "left" and HIDE[0] <= i < HIDE[1]:
                continue
            rc, pc = hand_in_camera(p, rv)
            scene.append(targets[hand].at(rc, pc))
        images.append(renderer.render(scene, rng, NOISE, BLUR_PX))
    path = tmp_path_factory.mktemp("camera") / "space.avi"
    write_video(path, images, FPS)
    return path


def session_input(path, intrinsics_file, **kw) -> CameraInput:
    opts = CameraOptions(source=str(path), intrinsics=str(intrinsics_file), paced="session", **kw)
    return CameraInput(opts).open()


def test_hands_follow_the_markers_in_the_space_frame(space_video, intrinsics_file) -> None:
    cam = session_input(space_video, intrinsics_file)
    dt = 1.0 / 240.0
    errs, rot_errs = [], []
    try:
        for k in range(round(1.4 / dt)):
            t = k * dt
            cam.poll(t)
            hands = cam.merge(InputState(), t).hands
            if k % 8 or not hands:
                continue
            frame_t = math.floor(t * FPS + 1e-9) / FPS  # the newest frame's time
            for name, (p, rv) in space_path(frame_t).items():
                if name == "left" and frame_t >= HIDE[0] / FPS:
                    continue
                h = hands[name]
                errs.append(np.linalg.norm(np.asarray(h.position) - p) * 1000.0)
                rot_errs.append(
                    math.degrees(rotation_angle(rotvec_to_matrix(rv), rotvec_to_matrix(h.rotvec)))
                )
    finally:
        cam.close()
    # smoothed and a little behind a moving hand, still within a few mm and degrees
    assert np.median(errs) < 3.0, np.median(errs)
    assert np.median(rot_errs) < 3.0, np.median(rot_errs)


def test_a_hidden_marker_holds_its_pose_and_counts_the_time(space_video, intrinsics_file):
    cam = session_input(space_video, intrinsics_file)
    last_seen = (HIDE[0] - 1) / FPS
    try:
        cam.poll(last_seen)
        held = cam.hands(t=last_seen)["left"]
        assert held.visible and held.lost_s == 0.0
        for after in (0.1, 0.4, 0.9):
            t = last_seen + after
            cam.poll(t)
            h = cam.hands(t=t)["left"]
            assert not h.visible
            assert h.lost_s == pytest.approx(after, abs=1e-9)
            assert h.position == held.position and h.rotvec == held.rotvec
            assert cam.lost_s(t)["left"] == pytest.approx(after, abs=1e-9)
            assert cam.lost_s(t)["right"] == 0.0
        t = HIDE[1] / FPS
        cam.poll(t)
        back = cam.hands(t=t)["left"]
        assert back.visible and back.lost_s == 0.0
        p, _ = space_path(t)["left"]
        # the filter restarted: it jumps to the marker instead of gliding from the old pose
        assert np.linalg.norm(np.asarray(back.position) - p) * 1000.0 < 2.0
    finally:
        cam.close()


def test_the_same_file_gives_the_same_hands(space_video, intrinsics_file) -> None:
    runs = []
    for _ in range(2):
        cam = session_input(space_video, intrinsics_file)
        out = []
        for k in range(40):
            t = k / 20.0
            cam.poll(t)
            out.append(cam.hands(t=t))
        cam.close()
        runs.append(out)
    assert runs[0] == runs[1]


def test_grip_from_keys_buttons_and_triggers(space_video, intrinsics_file) -> None:
    cam = session_input(space_video, intrinsics_file)
    try:
        cam.poll(0.0)
        assert {h.grip for h in cam.merge(InputState(), 0.0).hands.values()} == {0.0}
        both = cam.merge(InputState(keys=frozenset({"space"}), buttons=frozenset({"lb"})), 0.0)
        assert both.hands["right"].grip == 1.0 and both.hands["left"].grip == 1.0
        trig = cam.merge(InputState(axes={"rt": 0.8, "lt": 0.3}), 0.0).hands
        assert trig["right"].grip == 1.0 and trig["left"].grip == 0.0
        # merge adds the hands and keeps everything else
        base = InputState(axes={"lx": 0.5}, keys=frozenset({"w"}), pointer=(0.2, 0.3))
        merged = cam.merge(base, 0.0)
        assert dataclasses.replace(merged, hands={}) == base
    finally:
        cam.close()


def test_restrict_inputs_keeps_hands_only_for_the_camera() -> None:
    from devices.input import HandPose

    full = InputState(keys=frozenset({"a"}), hands={"right": HandPose((0.0, 0.0, 0.0))})
    assert restrict_inputs(full, ("keyboard", "mouse", "gamepad", "camera")) is full
    assert restrict_inputs(full, ("keyboard", "mouse", "gamepad")).hands == {}
    assert restrict_inputs(full, ("camera",)).hands == full.hands
    assert restrict_inputs(full, ("camera",)).keys == frozenset()
    assert restrict_inputs(InputState(), ("keyboard", "mouse", "gamepad")) == InputState()


# ------------------------------------------------------------------ table
TABLE = looking_down(620.0, 0.75)
SQUARE_HALF = 0.06  # m
CENTRES = {"right": (0.1, 0.1), "left": (-0.1, 0.1)}


def square_point(s: float, a: float) -> tuple[float, float]:
    """Arc length s (m) along a square of half side a, from (-a, -a) up, right, down, left."""
    side = 2 * a
    s %= 4 * side
    n, u = int(s // side), s % side
    return [(-a, -a + u), (-a + u, a), (a, a - u), (a - u, -a)][n]


def table_truth(t: float) -> dict[str, tuple[float, float]]:
    """The right hand goes round its square clockwise, the left one its mirror image."""
    s = 0.16 * t  # m/s along the path
    x, y = square_point(s, SQUARE_HALF)
    return {
        "right": (CENTRES["right"][0] + x, CENTRES["right"][1] + y),
        "left": (CENTRES["left"][0] - x, CENTRES["left"][1] + y),
    }


@pytest.fixture(scope="module")
def table_video(tmp_path_factory: pytest.TempPathFactory):
    renderer = Renderer(CAMERA, seed=4)
    rng = np.random.default_rng(12)
    table = marker_target(4)
    hands = {"right": marker_target(0), "left": marker_target(1)}
    grips = {"right": marker_target(2)}
    images = []
    n = round(3.0 * FPS)  # one lap: 8 a / 0.16 m/s = 3 s
    for i in range(n):
        t = i / FPS
        scene = [table.at(*on_table(TABLE, (0.0, 0.0)))]
        for name, xy in table_truth(t).items():
            scene.append(hands[name].at(*on_table(TABLE, xy, height_mm=40.0, spin=0.3)))
        if i < 40 or i >= 60:  # the right grip marker, covered from frame 40 to 59
            scene.append(grips["right"].at(*on_table(TABLE, (0.25, -0.05))))
        images.append(renderer.render(scene, rng, NOISE, BLUR_PX))
    path = tmp_path_factory.mktemp("camera") / "table.avi"
    write_video(path, images, FPS)
    return path, n


def test_hands_on_the_table_trace_their_squares(table_video, intrinsics_file) -> None:
    path, n = table_video
    cam = session_input(path, intrinsics_file, table_frames=10)
    errs = []
    sides = {"right": set(), "left": set()}
    try:
        for i in range(n):
            t = i / FPS
            cam.poll(t)
            hands = cam.hands(t=t)
            if i < 9:
                assert hands["right"].on_table is None  # table not calibrated yet
                continue
            assert cam.status(t).table_ready
            truth = table_truth(t)
            for name, h in hands.items():
                assert h.on_table is not None
                errs.append(np.hypot(*(np.asarray(h.on_table) - truth[name])) * 1000.0)
                cx, cy = CENTRES[name]
                x, y = h.on_table[0] - cx, h.on_table[1] - cy
                sides[name].add(int(np.argmax([-x, y, x, -y])))  # which side it is on
    finally:
        cam.close()
    assert np.median(errs) < 3.0, np.median(errs)  # smoothed, moving at 160 mm/s
    assert sides == {"right": {0, 1, 2, 3}, "left": {0, 1, 2, 3}}


def test_grip_from_a_covered_marker(table_video, intrinsics_file) -> None:
    path, _ = table_video
    cam = session_input(path, intrinsics_file, grip="markers")
    grips = {}
    try:
        for i in range(80):
            t = i / FPS
            cam.poll(t)
            grips[i] = cam.hands(t=t)
    finally:
        cam.close()
    hold = round(0.15 * FPS)  # GRIP_HOLD_S in frames
    assert grips[39]["right"].grip == 0.0
    assert grips[40 + hold - 1]["right"].grip == 0.0  # covered, not yet long enough
    assert grips[40 + hold + 1]["right"].grip == 1.0
    assert grips[60 + hold + 1]["right"].grip == 0.0  # shown again
    # the left grip marker was never seen: its grip stays open
    assert {g["left"].grip for g in grips.values()} == {0.0}


# --------------------------------------------------------------- threaded
def test_the_capture_thread_plays_a_file_and_stops(space_video, intrinsics_file) -> None:
    opts = CameraOptions(source=str(space_video), intrinsics=str(intrinsics_file))
    cam = CameraInput(opts).open()
    try:
        deadline = time.monotonic() + 60.0
        while not cam.status().ended and time.monotonic() < deadline:
            time.sleep(0.05)
        st = cam.status()
        assert st.ended and st.error == "" and st.frames == 110
        assert set(cam.hands()) == {"right", "left"}
        assert st.process_ms > 0.0
    finally:
        cam.close()
    assert cam._thread is None


# ----------------------------------------------------------------- options
def test_options_parse_the_input_string() -> None:
    o = CameraOptions.parse(
        "camera:source=0,intrinsics=cam.json,marker_mm=35,dictionary=5x5_100,"
        "grip=markers,origin_mm=0/0/600,flip=1,pos_beta=0.1"
    )
    assert o.source == "0" and o.intrinsics == "cam.json" and o.marker_mm == 35.0
    assert o.dictionary == "5x5_100" and o.grip == "markers" and o.flip
    assert o.origin_mm == (0.0, 0.0, 600.0) and o.position_params().beta == 0.1


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("source=0", "needs intrinsics="),
        ("source=0,intrinsics=a.json,colour=red", "'colour=red'"),
        ("source=0,intrinsics=a.json,marker_mm=big", "marker_mm='big' is not a number"),
        ("source=0,intrinsics=a.json,marker_mm=0.5", "marker_mm"),
        ("source=0,intrinsics=a.json,dictionary=4x4_51", "unknown ArUco dictionary '4x4_51'"),
        ("source=0,intrinsics=a.json,right=60", "right=60"),
        ("source=0,intrinsics=a.json,left=0", "two roles"),
        ("source=0,intrinsics=a.json,grip=foot", "grip='foot'"),
        ("source=0,intrinsics=a.json,origin_mm=1/2", "expected 3"),
        ("source=0,intrinsics=a.json,pos_min_cutoff=0", "camera filter"),
        ("source=123,intrinsics=a.json", "webcam index"),
    ],
)
def test_bad_options_give_one_clear_line(text: str, says: str) -> None:
    with pytest.raises(CameraError) as err:
        CameraOptions.parse(text)
    assert says in str(err.value) and "\n" not in str(err.value)


def test_session_pacing_needs_a_file(intrinsics_file) -> None:
    opts = CameraOptions(source="0", intrinsics=str(intrinsics_file), paced="session")

    class FakeWebcam:
        is_open = True
        is_file = False
        name = "webcam 0"

        def close(self) -> None:
            self.closed = True

    fake = FakeWebcam()
    with pytest.raises(CameraError, match="needs a video file"):
        CameraInput(opts, source=fake).open()  # type: ignore[arg-type]
    assert fake.closed


def test_rot_gain_scales_the_turn_and_nothing_else(space_video, intrinsics_file) -> None:
    one = session_input(space_video, intrinsics_file)
    two = session_input(space_video, intrinsics_file, rot_gain=2.0)
    try:
        for t in (0.0, 0.5, 1.0):
            one.poll(t)
            two.poll(t)
            a, b = one.hands(t=t)["right"], two.hands(t=t)["right"]
            assert b.position == a.position
            assert np.allclose(b.rotvec, 2.0 * np.asarray(a.rotvec), atol=1e-12)
    finally:
        one.close()
        two.close()
