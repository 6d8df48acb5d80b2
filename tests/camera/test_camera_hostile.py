"""Hostile set-ups: each one is a single CameraError with one clear line, before any output."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from camera_support import CAMERA

from devices.camera import CameraError, CameraInput, CameraOptions, calibrate, track, write_pdf
from devices.camera.intrinsics import Intrinsics, load_intrinsics, save_intrinsics
from devices.camera.markers import dictionary_names, get_dictionary
from devices.camera.synthetic import write_video


def one_line(exc: pytest.ExceptionInfo) -> str:
    msg = str(exc.value)
    assert msg and "\n" not in msg
    assert exc.value.__suppress_context__ or exc.value.__cause__ is None
    return msg


def first_record(source, intrinsics, **kw):
    return next(iter(track(source, intrinsics, **kw)))


@pytest.fixture
def blank_video(tmp_path: Path) -> Path:
    path = tmp_path / "blank.avi"
    write_video(path, [np.full((480, 640), 128, np.uint8)] * 3)
    return path


# ------------------------------------------------------------- intrinsics
def test_intrinsics_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "k.json"
    save_intrinsics(CAMERA, path, rms_px=0.21)
    assert load_intrinsics(path) == CAMERA
    assert json.loads(path.read_text())["rms_px"] == 0.21  # notes are kept, and ignored


def test_scaled_keeps_pixel_centres_aligned() -> None:
    """Twice as fine: the coarse centre 319.5 of 640 px is the fine centre 639.5 of 1280."""
    k = Intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
    f = k.scaled(2)
    assert (f.width, f.height, f.fx, f.cx, f.cy) == (1280, 960, 1200.0, 639.5, 479.5)


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ('{"width": 640,, }', "not valid JSON (line 1, column 15"),
        ("[1, 2]", "expected a JSON object"),
        ('{"width": 640}', "missing 'height', 'fx'"),
        ('{"width": 640, "height": 480, "fx": -5, "fy": 600, "cx": 320, "cy": 240, '
         '"dist": [0, 0, 0, 0, 0]}', "fx must be a focal length"),
        ('{"width": 640, "height": 480, "fx": 600, "fy": 600, "cx": 900, "cy": 240, '
         '"dist": [0, 0, 0, 0, 0]}', "cx = 900 lies outside the image"),
        ('{"width": 640, "height": 480, "fx": 600, "fy": 600, "cx": 320, "cy": 240, '
         '"dist": [0, 0, 0]}', "dist must be 5 finite numbers"),
        ('{"width": 640, "height": 480, "fx": NaN, "fy": 600, "cx": 320, "cy": 240, '
         '"dist": [0, 0, 0, 0, 0]}', "fx must be"),
        ('{"width": 640.5, "height": 480, "fx": 600, "fy": 600, "cx": 320, "cy": 240, '
         '"dist": [0, 0, 0, 0, 0]}', "width must be a whole number"),
    ],
)  # fmt: skip
def test_bad_intrinsics_files(tmp_path: Path, blank_video: Path, text: str, says: str) -> None:
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(CameraError) as exc:
        first_record(blank_video, path)
    msg = one_line(exc)
    assert says in msg and "bad.json" in msg


def test_missing_and_unreadable_intrinsics(tmp_path: Path, blank_video: Path) -> None:
    with pytest.raises(CameraError) as exc:
        first_record(blank_video, tmp_path / "nope.json")
    assert "nope.json': no such file" in one_line(exc)
    binary = tmp_path / "bin.json"
    binary.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(CameraError) as exc:
        first_record(blank_video, binary)
    assert "cannot be read" in one_line(exc)


# ------------------------------------------------------------ dictionary
def test_unknown_dictionary_lists_the_valid_ones(blank_video, intrinsics_file) -> None:
    with pytest.raises(CameraError) as exc:
        first_record(blank_video, intrinsics_file, dictionary="4x4_51")
    msg = one_line(exc)
    assert "unknown ArUco dictionary '4x4_51'" in msg and "4x4_50" in msg and "6x6_250" in msg
    assert "4x4_50" in dictionary_names() and "apriltag_36h11" in dictionary_names()
    assert get_dictionary("DICT_4X4_50").markerSize == get_dictionary("4x4_50").markerSize == 4


def test_bad_marker_size(blank_video, intrinsics_file) -> None:
    for bad in (0.0, -40.0, float("nan"), 5000.0):
        with pytest.raises(CameraError) as exc:
            first_record(blank_video, intrinsics_file, marker_mm=bad)
        assert "marker_mm" in one_line(exc)


# ----------------------------------------------------------------- videos
@pytest.mark.parametrize(
    ("content", "says"),
    [
        (None, "no such file"),
        (b"", "not a video opencv can read"),
        (b"hello, this is text\n", "not a video opencv can read"),
        ("random", "not a video opencv can read"),
        ("truncated", "video"),
        ("folder", "is a folder"),
    ],
)
def test_unreadable_videos(tmp_path, intrinsics_file, blank_video, content, says) -> None:
    path = tmp_path / "clip.avi"
    if content == "random":
        path.write_bytes(np.random.default_rng(0).bytes(20000))
    elif content == "truncated":
        path.write_bytes(blank_video.read_bytes()[:300])
    elif content == "folder":
        path.mkdir()
    elif content is not None:
        path.write_bytes(content)
    for attempt in (
        lambda: first_record(path, intrinsics_file),
        lambda: calibrate(path),
        lambda: CameraInput(
            CameraOptions(source=str(path), intrinsics=str(intrinsics_file))
        ).open(),
    ):
        with pytest.raises(CameraError) as exc:
            attempt()
        msg = one_line(exc)
        assert says in msg and "clip.avi" in msg


def test_a_video_of_another_size_than_the_intrinsics(tmp_path, intrinsics_file) -> None:
    path = tmp_path / "hd.avi"
    write_video(path, [np.full((720, 1280), 100, np.uint8)] * 2)
    with pytest.raises(CameraError) as exc:
        first_record(path, intrinsics_file)
    msg = one_line(exc)
    assert "1280x720" in msg and "640x480" in msg
    cam = CameraInput(CameraOptions(source=str(path), intrinsics=str(intrinsics_file)))
    with pytest.raises(CameraError) as exc:
        cam.open()
    assert "1280x720" in one_line(exc)


def test_a_webcam_that_is_not_there(intrinsics_file, capfd) -> None:
    with pytest.raises(CameraError) as exc:
        first_record(97, intrinsics_file)
    assert "webcam 97" in one_line(exc)
    assert capfd.readouterr().err == ""  # opencv's probing warnings are silenced


# ------------------------------------------------------------ calibration
@pytest.mark.parametrize(
    ("board", "says"),
    [
        ("chessboard:squares=7x5", "only charuco"),
        ("charuco:squares=7by5", "squares='7by5' is not valid"),
        ("charuco:squares=7x5,square_mm=30,marker_mm=35", "must be smaller than square_mm"),
        ("charuco:squares=7x5,colour=red", "'colour=red'"),
        ("charuco:squares=7x5,first_id=40", "do not fit in 4x4_50"),
        ("charuco:squares=7x5,dictionary=9x9", "unknown ArUco dictionary"),
        ("charuco:squares", "use key=value"),
    ],
)
def test_bad_board_specs(blank_video, board: str, says: str) -> None:
    with pytest.raises(CameraError) as exc:
        calibrate(blank_video, board=board)
    assert says in one_line(exc)


def test_calibration_without_a_board_in_view(blank_video) -> None:
    with pytest.raises(CameraError) as exc:
        calibrate(blank_video)
    assert "only 0 usable view(s) of the board in 3 frame(s)" in one_line(exc)


def test_pdf_into_a_missing_folder(tmp_path) -> None:
    with pytest.raises(CameraError) as exc:
        write_pdf(tmp_path / "no" / "where.pdf")
    assert "does not exist" in one_line(exc)
