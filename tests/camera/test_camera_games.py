"""Ring-wire and mirror-square played headless from synthetic webcam videos of moving markers.

The videos are rendered from poses known in the games' frames
(tests/support/camera_scenes.py); the sessions are built from the same
``--input camera:...`` option as ``python main.py play``. What is checked:

- ring-wire: the ring goes along the wire as it did when the virtual player
  moved the hands itself (the video is of the player's own hand poses);
- mirror-square: both handles trace their squares (distance from the
  outline, a lap), in mirror symmetry;
- tracking loss: the hand holds its last pose, the game pauses 0.5 s after
  the marker left the picture with a plain message, and resumes 3 s after
  it is back (events ``tracking_lost``, ``pause``, ``tracking_back``, ``resume``);
- a capture error stops the session with its message; bad options are one line.
"""

from __future__ import annotations

import math
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from devices.camera import CameraError, CameraInput, CameraOptions
from devices.camera.capture import Frame
from devices.camera.intrinsics import Intrinsics
from devices.camera.synthetic import hand_in_camera, write_marker_video
from game.runtime.build import build_session, headless_session, run_session
from game.runtime.camera import CameraLink, InputStopped
from game.runtime.options import SessionError, SessionOptions
from tests.support.camera_scenes import (
    FPS,
    distance_to_square,
    mirror_square_scene,
    ring_wire_scene,
)

ROOT = Path(__file__).resolve().parents[2]
SMALL = Intrinsics(width=320, height=240, fx=300.0, fy=300.0, cx=159.5, cy=119.5)


def camera_session(game: str, option: str, seconds: float, **kw):
    opts = SessionOptions(game=game, seed=1, seconds=seconds, record=False, input=option, **kw)
    return build_session(opts, headless=True)


# ----------------------------------------------------------------- ring-wire
@pytest.fixture(scope="module")
def ring_wire_video(tmp_path_factory: pytest.TempPathFactory):
    return ring_wire_scene(tmp_path_factory.mktemp("ring_wire"), seconds=8.0)


def test_ring_wire_from_the_camera_carries_the_ring_along_the_wire(ring_wire_video) -> None:
    scene = ring_wire_video
    session = camera_session("ring-wire", scene.input_option(grip="markers"), scene.seconds - 0.2)
    level = session.level
    trace = []
    while not session.done:
        session.run(0.25)
        obs = level.observation()
        trace.append((session.t, obs["ideal_s"], obs["carrier"], tuple(obs["ring_p"])))
    session.finish()
    assert session.camera is not None and session.camera.camera.options.rot_gain == 2.0
    assert not any(kind == "tracking_lost" for _t, kind, _d in session.events)
    # the right hand closed its jaws on the ring and carried it
    carried = [row for row in trace if row[2] == 0]
    assert carried and carried[0][0] < 3.0
    # the ring went along the wire as far as the player took it itself (its own hands)
    player_s = [rec["ideal_s"] for rec in scene.truth if rec["t"] <= session.t]
    own = np.nanmax(player_s)
    s_cam = np.array([row[1] for row in trace], dtype=float)
    assert np.nanmax(s_cam) >= 0.7 * own > 0.0
    ring = np.array([row[3] for row in carried])
    assert np.linalg.norm(ring[-1] - ring[0]) > 0.015  # m: the ring itself moved


# -------------------------------------------------------------- mirror-square
@pytest.fixture(scope="module")
def mirror_square_video(tmp_path_factory: pytest.TempPathFactory):
    return mirror_square_scene(tmp_path_factory.mktemp("mirror_square"), seconds=10.0, lap_s=8.0)


def test_mirror_square_handles_trace_their_squares(mirror_square_video) -> None:
    scene = mirror_square_video
    session = camera_session("mirror-square", scene.input_option(), scene.seconds - 0.1)
    level = session.level
    a = level.a
    rows = []
    while not session.done:
        session.run(1.0 / FPS)
        obs = level.observation()
        rows.append((session.t, obs["h"][:2], obs["i"][:2]))
    summary = session.finish()
    moving = [r for r in rows if r[0] > 1.5]  # after the table marker's calibration
    for k in (1, 2):
        d_mm = np.array([distance_to_square(*r[k], a) for r in moving]) * 1000.0
        assert np.median(d_mm) < 3.0 and np.percentile(d_mm, 95) < 10.0
    # mirror symmetry: the impaired handle at the mirror image (-x, y) of the healthy one
    mirror_mm = [math.hypot(r[1][0] + r[2][0], r[1][1] - r[2][1]) * 1000.0 for r in moving]
    assert np.median(mirror_mm) < 8.0
    # each handle went round: a lap in 8 s of the 10
    assert summary["metrics"]["laps_healthy"] >= 1 and summary["metrics"]["laps_impaired"] >= 1
    # and it followed the hands: at 5.5 s the healthy hand is on the right side going down
    truth = scene.truth[round(5.5 * FPS)]["healthy"]
    at = min(rows, key=lambda r: abs(r[0] - 5.5))
    assert math.dist(at[1], truth) < 0.02


def test_mirror_square_healthy_side_and_centres_are_parameters(mirror_square_video) -> None:
    """With camera_healthy=right the right hand's marker drives the healthy handle: the
    scene's right hand traces the mirror path, so the healthy handle goes that way."""
    scene = mirror_square_video
    opts = SessionOptions(
        game="mirror-square",
        seed=1,
        seconds=3.5,
        record=False,
        input=scene.input_option(),
        overrides={"camera_healthy": "right"},
    )
    session = build_session(opts, headless=True)
    session.run_to_end()
    h = session.level.observation()["h"]
    session.finish()
    # the right hand (impaired path) at 3.5 s: counter-clockwise from (a, -a), on the top
    # side heading left; the healthy handle follows it
    truth = scene.truth[round(3.4 * FPS)]["impaired"]
    assert math.dist(h[:2], truth) < 0.03


# ------------------------------------------------------------------ tracking loss
HIDE = (1.0, 2.0)


@pytest.fixture(scope="module")
def still_hands_video(tmp_path_factory: pytest.TempPathFactory):
    """Both hands held still where ring-wire's hands start; the left marker hidden
    from 1.0 to 2.0 s (a 320x240 camera: enough to track, quicker to render)."""
    from devices.camera.intrinsics import save_intrinsics

    folder = tmp_path_factory.mktemp("loss")
    frames = []
    for i in range(round(6.0 * FPS)):
        t = i / FPS
        frame = {0: hand_in_camera((0.2, 0.05, 0.0))}
        if not HIDE[0] <= t < HIDE[1]:
            frame[1] = hand_in_camera((-0.2, 0.05, 0.0))
        frames.append(frame)
    video = folder / "still.avi"
    write_marker_video(video, frames, SMALL, FPS, supersample=1)
    intr = folder / "small.json"
    save_intrinsics(SMALL, intr)
    return f"camera:source={video},intrinsics={intr}"


def test_tracking_loss_holds_the_hand_pauses_and_resumes_after_a_countdown(
    still_hands_video,
) -> None:
    session = camera_session("ring-wire", still_hands_video, 5.8)
    level = session.level
    seen = []
    while not session.done:
        session.tick()
        seen.append((session.t, session.paused, level.t, level.hands[1].p))
    session.finish()
    events = {kind: t for t, kind, _d in reversed(session.events)}  # the first of each kind
    data = {kind: d for _t, kind, d in session.events}
    last_seen = math.floor(HIDE[0] * FPS - 1e-9) / FPS  # the last frame before the loss
    assert events["tracking_lost"] == pytest.approx(last_seen + 0.5, abs=0.01)
    assert events["pause"] == events["tracking_lost"]
    assert data["tracking_lost"]["hands"] == ["left"]
    message = data["pause"]["reason"]
    assert "left hand (marker 1)" in message and "camera" in message
    assert events["tracking_back"] == pytest.approx(HIDE[1], abs=0.01)
    assert events["resume"] == pytest.approx(HIDE[1] + 3.0, abs=0.01)
    assert [d["reason"] for _t, k, d in session.events if k == "resume"] == ["tracking"]
    # before the pause: the hand out of sight holds its last pose, the game plays on
    hold = [row for row in seen if last_seen + 0.05 < row[0] < events["pause"] - 0.01]
    assert hold and all(row[3] == hold[0][3] for row in hold) and all(r[1] is None for r in hold)
    # paused: the message, then the countdown; the level does not step
    paused = [row for row in seen if events["pause"] <= row[0] < events["resume"] - 0.01]
    assert all(row[1] for row in paused)
    assert {row[2] for row in paused} == {paused[0][2]}
    countdown = [row[1] for row in paused if row[0] >= events["tracking_back"]]
    assert countdown[0] == "Tracking is back. Resuming in 3..."
    assert countdown[-1] == "Tracking is back. Resuming in 1..."
    after = [row for row in seen if row[0] > events["resume"] + 0.01]
    assert after and all(row[1] is None for row in after) and after[-1][2] > paused[0][2]


def test_grip_keys_and_the_gamepad_still_close_the_jaws(still_hands_video) -> None:
    """With ``grip=keys`` (the default) the hub's keys and buttons close each hand's
    jaws: Space or RB the right, Left Shift or LB the left; Tab (switch hands) is
    nothing for tracked hands, and the pose stays the camera's."""
    from levels.base import InputState

    session = camera_session("ring-wire", still_hands_video, 0.9)
    level = session.level
    session.run(0.3, InputState(keys=frozenset({"space"})))
    assert [h.grip for h in level.hands] == [1.0, 0.0]
    session.run(0.3, InputState(buttons=frozenset({"lb"})))
    assert [h.grip for h in level.hands] == [0.0, 1.0]
    before = level.hands[0].p
    session.run(0.2, InputState(keys=frozenset({"d", "tab"})))  # keys do not move them
    assert level.hands[0].p == pytest.approx(before, abs=1e-3)
    session.finish()


def test_tracking_events_are_recorded(still_hands_video, tmp_path: Path) -> None:
    from game.store import SessionStore

    db = tmp_path / "s.db"
    opts = SessionOptions(
        game="ring-wire", seed=1, seconds=2.5, db=db, input=still_hands_video, record=True
    )
    summary = run_session(build_session(opts, headless=True))
    store = SessionStore(db)
    try:
        kinds = [e.kind for e in store.read_events(summary["session_id"])]
        config = store.get_session(summary["session_id"])["config"]
    finally:
        store.close()
    assert "tracking_lost" in kinds and "tracking_back" in kinds
    # the config keeps what the camera was, not the files' names
    assert config["input"] == "camera" and config["camera"]["source"]["ext"] == ".avi"
    assert "still" not in str(config["camera"]) and str(tmp_path) not in str(config)


# ------------------------------------------------------------------ the commands
def test_track_and_print_commands(still_hands_video, tmp_path: Path) -> None:
    """``camera track --json``: one object per frame with each marker's centre (mm, camera
    frame) and rotation vector; ``camera print``: a PDF."""
    import json

    opts = dict(p.split("=", 1) for p in still_hands_video.removeprefix("camera:").split(","))
    main = [sys.executable, str(ROOT / "main.py"), "camera"]
    proc = subprocess.run(
        [*main, "track", opts["source"], "--intrinsics", opts["intrinsics"], "--json"]
        + ["--frames", "5"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    recs = [json.loads(line) for line in proc.stdout.splitlines()]
    assert [r["frame"] for r in recs] == [0, 1, 2, 3, 4]
    assert recs[1]["t"] == pytest.approx(1.0 / FPS, abs=1e-6)  # s, rounded to 1 µs
    _rv, p_right = hand_in_camera((0.2, 0.05, 0.0))
    m = recs[0]["markers"]["0"]
    assert set(m) == {"position_mm", "rotvec"} and set(recs[0]["markers"]) == {"0", "1"}
    assert np.linalg.norm(np.asarray(m["position_mm"]) - p_right) < 10.0  # 320x240 camera
    pdf = tmp_path / "markers.pdf"
    proc = subprocess.run(
        [*main, "print", "--out", str(pdf)], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert pdf.read_bytes()[:5] == b"%PDF-"


# ------------------------------------------------------------------ failures
class FailingSource:
    """A webcam that gives a few blank frames, then fails."""

    is_file = False
    name = "webcam 0"

    def __init__(self, frames: int = 3) -> None:
        self.left = frames
        self.is_open = True
        self.stop = threading.Event()

    def open(self):
        return self

    def read(self) -> Frame | None:
        if self.left <= 0:
            raise CameraError("webcam 0 stopped sending frames (was it unplugged?)")
        self.left -= 1
        return Frame(3 - self.left, 0.0, np.full((240, 320), 128, np.uint8))

    def close(self) -> None:
        self.is_open = False


def test_a_camera_error_stops_the_session_with_its_message(tmp_path: Path) -> None:
    session = headless_session("ring-wire", seconds=30.0)
    options = CameraOptions(intrinsics="unused.json")
    source = FailingSource()
    camera = CameraInput(options, intrinsics=SMALL, source=source).open()  # type: ignore[arg-type]
    session.camera = CameraLink(camera, ("right", "left"))
    with pytest.raises(InputStopped, match="webcam 0 stopped sending frames"):
        run_session(session)
    assert session.status == "aborted" and session.t < 5.0
    assert [d for _t, k, d in session.events if k == "camera_error"] == [
        {"message": "camera: webcam 0 stopped sending frames (was it unplugged?)"}
    ]
    assert not source.is_open  # closed with the session


def test_camera_options_refused_in_one_line(tmp_path: Path) -> None:
    with pytest.raises(SessionError, match="does not read tracked hands"):
        camera_session("tunnels", f"camera:source=x.avi,intrinsics={tmp_path}/k.json", 1.0)
    with pytest.raises(SessionError, match="intrinsics .*no such file"):
        camera_session("ring-wire", f"camera:source=x.avi,intrinsics={tmp_path}/k.json", 1.0)
    with pytest.raises(SessionError, match="needs intrinsics"):
        camera_session("ring-wire", "camera:source=0", 1.0)
    with pytest.raises(SessionError, match="marker_mm"):
        camera_session("ring-wire", "camera:source=0,intrinsics=k.json,marker_mm=0", 1.0)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["play", "ring-wire", "--headless", "--input", "camera:source=0"], "needs intrinsics"),
        (["play", "tunnels", "--headless", "--input", "camera:intrinsics=k.json"], "tunnels"),
        (["camera", "track", "missing.avi", "--intrinsics", "k.json"], "no such file"),
        (["camera", "print", "--out", "no/such/folder/m.pdf"], "does not exist"),
    ],
)
def test_cli_refuses_bad_camera_input_in_one_line(args, needle, tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, str(ROOT / "main.py"), *args, "--db", str(tmp_path / "x.db")]
        if args[0] == "play"
        else [sys.executable, str(ROOT / "main.py"), *args],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0]
