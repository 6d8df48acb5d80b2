"""The camera as a human input: markers held in the hands → ``InputState.hands``.

``--input camera:source=0,intrinsics=cam.json,marker_mm=40,dictionary=4x4_50``
(:meth:`CameraOptions.parse`). Marker roles (defaults): 0 the right hand,
1 the left hand, 2 and 3 their grip markers (``grip=markers``), 4 the table
marker lying flat on the table (mirror-square).

Frames (docs/camera.md, "Frames and axes"):

- **camera frame** (OpenCV): x right and y down in the image, z forward, mm.
- **space frame** (``HandPose.position``/``rotvec``; ring-wire's tool space):
  x to the subject's right, y up, z towards the subject, m, from ``origin_mm``
  (a point of the camera frame, default 55 cm in front of the lens). The
  camera looks at the subject (on top of the screen, not mirrored), so
  ``p_space = S (p_cam − origin) / 1000`` with S = diag(−1, −1, 1) (a half
  turn about the optical axis). The hand's orientation is taken relative
  to the marker facing the camera upright (R_up = diag(1, −1, −1) in the
  camera frame): ``R_hand = S R_cam S_up`` with S_up = (S R_up)ᵀ =
  diag(−1, 1, −1), so an upright marker gives the identity and turning it
  by Q (space frame) gives Q.
- **table frame** (``HandPose.on_table``): the table marker's own axes (x
  to its right edge, y to its top edge, z up out of the table); printed
  "top edge away from you", that is x to the subject's right and y away
  from the subject, mirror-square's handle axes. A hand marker's centre p
  projects onto the table plane as the (x, y) of ``R_tᵀ (p − t_t)`` (m).
  The table marker's pose is the mean of its first ``table_frames``
  detections, then fixed (a hand may cover it); seen again for
  :data:`TABLE_MOVED_FRAMES` frames in a row more than
  :data:`TABLE_MOVED_MM` away (the camera was bumped), it is calibrated again.

Capture runs in its own thread (:meth:`CameraInput.open`): the thread
grabs, detects, estimates and filters; the game thread only takes the
newest snapshot under a lock (:meth:`CameraInput.merge`). For a video file
in a headless run, ``paced=session`` instead decodes the frames up to the
session's time on the caller's thread (:meth:`CameraInput.poll`), so the
same file gives the same session.

Tracking loss: a hand keeps its last pose and reports ``lost_s``;
:class:`TrackingGate` turns that into the game's pause (after
:data:`PAUSE_AFTER_S`) and resume countdown (:data:`RESUME_COUNTDOWN_S`).
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from devices.base import quat_to_rotvec, rotvec_to_quat
from devices.camera.capture import Frame, FrameSource, parse_source
from devices.camera.filters import POSITION_PARAMS, ROTATION_PARAMS, OneEuroParams
from devices.camera.intrinsics import CameraError, Intrinsics, load_intrinsics
from devices.camera.markers import (
    MarkerPoseEstimator,
    check_marker_mm,
    get_dictionary,
    matrix_to_rotvec,
    rotvec_to_matrix,
)
from devices.camera.tracker import MarkerTracker, TrackedMarker, TrackingSnapshot
from devices.input import HandPose, InputState

#: the game pauses once a hand it needs has been lost this long, s
PAUSE_AFTER_S = 0.5
#: ... and resumes this long after every hand it needs is back, s
RESUME_COUNTDOWN_S = 3.0
#: a grip marker must stay covered (or shown) this long before the grip changes, s
GRIP_HOLD_S = 0.15
#: a hand counts as visible only in a frame at most this old, s (a camera that stops
#: sending frames loses every hand)
STALE_FRAME_S = 0.2
#: the calibrated table marker counts as moved beyond this distance, mm ...
TABLE_MOVED_MM = 15.0
#: ... seen this many frames in a row
TABLE_MOVED_FRAMES = 15

S_CAM_TO_SPACE = np.diag([-1.0, -1.0, 1.0])
S_UPRIGHT = np.diag([-1.0, 1.0, -1.0])
HANDS = ("right", "left")
#: keys and buttons closing each hand's grip with ``grip=keys``
GRIP_KEYS = {"right": ("space",), "left": ("left shift",)}
GRIP_BUTTONS = {"right": ("rb", "mouse3"), "left": ("lb", "mouse1")}
GRIP_TRIGGERS = {"right": "rt", "left": "lt"}


def _floats(text: str, n: int, name: str) -> tuple[float, ...]:
    parts = [p for p in text.replace("/", " ").replace(";", " ").split() if p]
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise CameraError(f"camera option {name}={text!r}: expected {n} numbers") from None
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise CameraError(f"camera option {name}={text!r}: expected {n} finite numbers")
    return vals


@dataclass(frozen=True)
class CameraOptions:
    """Options of the camera input (``--input camera:key=value,...``).

    Attributes:
        source: webcam index (``0``) or video file.
        intrinsics: path of the intrinsics JSON (``camera calibrate``).
        marker_mm: printed side of the hand and grip markers (outer black edge), mm.
        dictionary: ArUco dictionary name (``4x4_50``).
        right, left: marker ids of the right and left hand.
        table: marker id of the table marker; ``table_mm`` its side (mm,
            default ``marker_mm``).
        grip: ``keys`` (space / left shift, gamepad rb / lb or the triggers)
            or ``markers`` (a hand's grip closes while its grip marker,
            ``grip_right`` / ``grip_left``, is covered).
        origin_mm: the space frame's origin in the camera frame, mm (x y z).
        rot_gain: the hand's rotation is the marker's, from upright and facing
            the camera, times this (the same axis, the angle scaled): a flat
            marker is seen only up to about 60° from facing the camera, while
            ring-wire's wire asks for 90° turns of the wrist (2: a 45° turn of
            the marker is a 90° turn of the tool).
        table_frames: detections of the table marker averaged into its pose.
        pos_min_cutoff, pos_beta, pos_d_cutoff: One Euro filter of the
            position (Hz, Hz per mm/s, Hz).
        rot_min_cutoff, rot_beta, rot_d_cutoff: ... of the orientation
            (Hz, Hz per rad/s, Hz).
        paced: ``thread`` (capture thread; webcams, windowed play) or
            ``session`` (a file decoded by the session's clock, headless).
        flip: mirror frames left-right (a webcam whose driver mirrors).
    """

    source: str = "0"
    intrinsics: str = ""
    marker_mm: float = 40.0
    dictionary: str = "4x4_50"
    right: int = 0
    left: int = 1
    table: int = 4
    table_mm: float | None = None
    grip: str = "keys"
    grip_right: int = 2
    grip_left: int = 3
    origin_mm: tuple[float, float, float] = (0.0, 0.0, 550.0)
    rot_gain: float = 1.0
    table_frames: int = 15
    pos_min_cutoff: float = POSITION_PARAMS.min_cutoff
    pos_beta: float = POSITION_PARAMS.beta
    pos_d_cutoff: float = POSITION_PARAMS.d_cutoff
    rot_min_cutoff: float = ROTATION_PARAMS.min_cutoff
    rot_beta: float = ROTATION_PARAMS.beta
    rot_d_cutoff: float = ROTATION_PARAMS.d_cutoff
    paced: str = "thread"
    flip: bool = False

    def __post_init__(self) -> None:
        check_marker_mm(self.marker_mm)
        if self.table_mm is not None:
            check_marker_mm(self.table_mm)
        if self.grip not in ("keys", "markers"):
            raise CameraError(f"camera option grip={self.grip!r}: use keys or markers")
        if self.paced not in ("thread", "session"):
            raise CameraError(f"camera option paced={self.paced!r}: use thread or session")
        d = get_dictionary(self.dictionary)
        size = int(d.bytesList.shape[0])
        roles = {"right": self.right, "left": self.left, "table": self.table}
        if self.grip == "markers":
            roles |= {"grip_right": self.grip_right, "grip_left": self.grip_left}
        for name, mid in roles.items():
            if not 0 <= mid < size:
                raise CameraError(
                    f"camera option {name}={mid}: dictionary {self.dictionary} has ids 0-{size - 1}"
                )
        ids = list(roles.values())
        if len(set(ids)) != len(ids):
            raise CameraError(f"camera options give one marker two roles: {roles}")
        if not (math.isfinite(self.rot_gain) and 0.1 <= self.rot_gain <= 4.0):
            raise CameraError(f"camera option rot_gain={self.rot_gain}: use 0.1-4")
        if not 1 <= self.table_frames <= 1000:
            raise CameraError(f"camera option table_frames={self.table_frames}: use 1-1000")
        if not (self.origin_mm[2] > 0 and all(math.isfinite(v) for v in self.origin_mm)):
            raise CameraError(f"camera option origin_mm={self.origin_mm}: z must be > 0 mm")
        try:
            self.position_params()
            self.rotation_params()
        except ValueError as exc:
            raise CameraError(f"camera filter: {exc}") from None
        parse_source(self.source)

    def position_params(self) -> OneEuroParams:
        return OneEuroParams(self.pos_min_cutoff, self.pos_beta, self.pos_d_cutoff)

    def rotation_params(self) -> OneEuroParams:
        return OneEuroParams(self.rot_min_cutoff, self.rot_beta, self.rot_d_cutoff)

    @classmethod
    def parse(cls, text: str) -> CameraOptions:
        """Options from ``key=value,...`` (a leading ``camera:`` is allowed).

        Every problem is one :class:`CameraError` naming the option.
        """
        body = text.strip()
        if body.startswith("camera"):
            body = body[len("camera") :].lstrip(":")
        fields = {f.name: f for f in dataclasses.fields(cls)}
        values: dict[str, Any] = {}
        for item in (p for p in body.split(",") if p.strip()):
            key, sep, raw = item.partition("=")
            key, raw = key.strip(), raw.strip()
            if not sep or key not in fields:
                valid = ", ".join(fields)
                raise CameraError(
                    f"camera option {item.strip()!r}: use key=value with key in {valid}"
                )
            values[key] = _convert(key, raw)
        if "intrinsics" not in values:
            raise CameraError(
                "camera input needs intrinsics=FILE.json (python main.py camera calibrate)"
            )
        return cls(**values)


def _convert(key: str, raw: str) -> Any:
    ints = {"right", "left", "table", "grip_right", "grip_left", "table_frames"}
    floats = {
        "marker_mm",
        "rot_gain",
        "table_mm",
        "pos_min_cutoff",
        "pos_beta",
        "pos_d_cutoff",
        "rot_min_cutoff",
        "rot_beta",
        "rot_d_cutoff",
    }
    try:
        if key in ints:
            return int(raw)
        if key in floats:
            v = float(raw)
            if not math.isfinite(v):
                raise ValueError
            return v
    except ValueError:
        kind = "a whole number" if key in ints else "a number"
        raise CameraError(f"camera option {key}={raw!r} is not {kind}") from None
    if key == "origin_mm":
        return _floats(raw, 3, key)
    if key == "flip":
        if raw.lower() not in ("0", "1", "true", "false", "yes", "no"):
            raise CameraError(f"camera option flip={raw!r}: use 0 or 1")
        return raw.lower() in ("1", "true", "yes")
    return raw


# ---------------------------------------------------------------- frames
def space_position(
    p_cam_mm: Iterable[float], origin_mm: Iterable[float]
) -> tuple[float, float, float]:
    """Camera-frame point (mm) → space frame (m): S (p − origin) / 1000, S = diag(−1, −1, 1)."""
    p = (np.asarray(tuple(p_cam_mm), float) - np.asarray(tuple(origin_mm), float)) / 1000.0
    q = S_CAM_TO_SPACE @ p
    return float(q[0]), float(q[1]), float(q[2])


def space_rotation(r_cam: np.ndarray) -> np.ndarray:
    """Marker rotation (marker → camera) → the hand's rotation in the space frame: S R S_up."""
    return S_CAM_TO_SPACE @ r_cam @ S_UPRIGHT


def quat_to_matrix(q: Iterable[float]) -> np.ndarray:
    return rotvec_to_matrix(quat_to_rotvec(tuple(q)))


@dataclass(frozen=True)
class TablePose:
    """The table marker's pose: R (table → camera) and its centre t (mm, camera frame)."""

    rotation: np.ndarray
    position_mm: np.ndarray

    def project(self, p_cam_mm: Iterable[float]) -> tuple[float, float]:
        """(x, y) in m of a camera-frame point in the table frame: R_tᵀ (p − t_t) / 1000."""
        d = self.rotation.T @ (np.asarray(tuple(p_cam_mm), float) - self.position_mm)
        return float(d[0]) / 1000.0, float(d[1]) / 1000.0


def mean_pose(markers: list[TrackedMarker]) -> TablePose:
    """Mean position and mean orientation (the principal eigenvector of Σ q qᵀ,
    Markley et al. 2007) of raw detections."""
    pos = np.mean([m.raw.position_mm for m in markers], axis=0)
    qs = np.array([rotvec_to_quat(m.raw.rotvec) for m in markers])
    vals, vecs = np.linalg.eigh(qs.T @ qs)
    q = vecs[:, int(np.argmax(vals))]
    return TablePose(quat_to_matrix(q), pos)


# ----------------------------------------------------------------- gate
@dataclass(frozen=True)
class GateState:
    """What the game should do about tracking: ``playing``, ``paused`` or ``countdown``.

    Attributes:
        state: the state.
        message: a plain sentence for the subject ("" while playing).
        countdown_s: seconds left of the resume countdown (0 otherwise).
        lost: names of the hands lost for at least :data:`PAUSE_AFTER_S`.
    """

    state: str = "playing"
    message: str = ""
    countdown_s: float = 0.0
    lost: tuple[str, ...] = ()

    @property
    def paused(self) -> bool:
        return self.state != "playing"


class TrackingGate:
    """Pause after a needed hand has been lost :data:`PAUSE_AFTER_S`; resume after a countdown.

    Driven by the session's time (``dt`` per tick), so a headless run is
    deterministic. A hand lost again during the countdown pauses again.

    Args:
        needed: the hands the game needs (``("right", "left")``).
        pause_after_s, countdown_s: the two delays, s.
        labels: a name for each hand in the messages (e.g. "right hand (marker 0)").
    """

    def __init__(
        self,
        needed: Iterable[str] = HANDS,
        pause_after_s: float = PAUSE_AFTER_S,
        countdown_s: float = RESUME_COUNTDOWN_S,
        labels: Mapping[str, str] | None = None,
    ) -> None:
        self.needed = tuple(needed)
        self.pause_after_s = float(pause_after_s)
        self.countdown_s = float(countdown_s)
        self.labels = dict(labels or {})
        self.state = GateState()

    def update(self, lost_s: Mapping[str, float], dt: float) -> GateState:
        """The state after a tick of ``dt`` s, given each hand's seconds since last seen."""
        lost = tuple(h for h in self.needed if lost_s.get(h, math.inf) >= self.pause_after_s)
        gone = tuple(h for h in self.needed if lost_s.get(h, math.inf) > 0.0)
        st = self.state
        if lost:
            names = " and ".join(self.labels.get(h, f"{h} hand") for h in lost)
            msg = f"The camera cannot see your {names}. Hold the marker up to the camera."
            self.state = GateState("paused", msg, 0.0, lost)
        elif st.state == "paused":
            if not gone:
                self.state = GateState(
                    "countdown", _countdown_message(self.countdown_s), self.countdown_s
                )
        elif st.state == "countdown":
            left = st.countdown_s - dt
            if left <= 0.0:
                self.state = GateState()
            else:
                self.state = GateState("countdown", _countdown_message(left), left)
        return self.state


def _countdown_message(left: float) -> str:
    return f"Tracking is back. Resuming in {max(1, math.ceil(left - 1e-9))}..."


# ---------------------------------------------------------------- input
@dataclass(frozen=True)
class CameraStatus:
    """The camera input's health, for the status line and the therapist.

    Attributes:
        frames: frames processed; fps: their rate over the last second (Hz).
        lost_s: per hand, seconds since it was last seen (inf: never).
        table_ready: the table marker is calibrated.
        error: the capture thread's error ("" if none); ended: the file ended.
        process_ms: mean detection + pose + filter time per frame, ms.
    """

    frames: int
    fps: float
    lost_s: Mapping[str, float]
    table_ready: bool
    error: str = ""
    ended: bool = False
    process_ms: float = 0.0


class CameraInput:
    """Hands from a webcam (or a video file) for the levels, through ``InputState.hands``.

    Construct with :class:`CameraOptions`; nothing is opened until
    :meth:`open`. Use :meth:`merge` once per tick to add the hands to the
    input hub's state; ``paced=session`` needs :meth:`poll` with the
    session's time before it.

    Args:
        options: the options.
        intrinsics: already loaded intrinsics (default: read ``options.intrinsics``).
        source: a frame source to use instead of opening ``options.source``
            (tests inject one).
    """

    def __init__(
        self,
        options: CameraOptions,
        intrinsics: Intrinsics | None = None,
        source: FrameSource | None = None,
    ) -> None:
        self.options = options
        self._intrinsics = intrinsics
        self._source = source
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._snapshot = TrackingSnapshot()
        self._tracker: MarkerTracker | None = None
        self._table: TablePose | None = None
        self._table_seen: list[TrackedMarker] = []
        self._table_moved = 0
        # hand -> (covered, when the grip marker last changed between shown and covered)
        self._grip: dict[str, tuple[bool, float]] = {}
        self._grip_state = {"right": False, "left": False}
        self._grip_seen = {"right": False, "left": False}
        self._error = ""
        self._ended = False
        self._t0: float | None = None
        self._pending: Frame | None = None
        self._times: list[float] = []
        self._busy_s = 0.0
        self._pose_cache: tuple[tuple, dict] | None = None  # hand poses of the newest snapshot

    # ---------------------------------------------------------- lifecycle
    @property
    def ids(self) -> dict[str, int]:
        o = self.options
        ids = {"right": o.right, "left": o.left, "table": o.table}
        if o.grip == "markers":
            ids |= {"grip_right": o.grip_right, "grip_left": o.grip_left}
        return ids

    def open(self) -> CameraInput:
        """Load the intrinsics, open the source (one :class:`CameraError` if anything is
        wrong) and, with ``paced=thread``, start the capture thread."""
        o = self.options
        if self._intrinsics is None and not o.intrinsics:
            raise CameraError(
                "camera input needs intrinsics=FILE.json (python main.py camera calibrate)"
            )
        k = self._intrinsics or load_intrinsics(o.intrinsics)
        self._intrinsics = k
        sizes = {o.table: o.table_mm} if o.table_mm is not None else None
        est = MarkerPoseEstimator(k, o.marker_mm, o.dictionary, sizes=sizes)
        self._tracker = MarkerTracker(
            est, o.position_params(), o.rotation_params(), ids=self.ids.values()
        )
        src = self._source or FrameSource(o.source, size=k.size, flip=o.flip)
        if not src.is_open:
            src.open()
        self._source = src
        if o.paced == "session" and not src.is_file:
            src.close()
            raise CameraError("camera option paced=session needs a video file, not a webcam")
        first = src.read()
        if first is None:
            src.close()
            raise CameraError(f"{src.name}: gives no frames")
        try:
            est.check_image(first.gray)
        except CameraError:
            src.close()
            raise
        self._pending = first
        if o.paced == "thread":
            self._thread = threading.Thread(target=self._run, name="camera-capture", daemon=True)
            self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._source is not None:
            self._source.close()

    def __enter__(self) -> CameraInput:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------ capture
    def _run(self) -> None:
        src = self._source
        assert src is not None
        start = time.monotonic()
        try:
            while not self._stop.is_set():
                frame = self._pending or src.read()
                self._pending = None
                if frame is None:
                    self._ended = True
                    return
                if src.is_file:  # play a file at its own rate; stamp frames on this clock
                    due = start + frame.t
                    wait = due - time.monotonic()
                    if wait > 0 and self._stop.wait(wait):
                        return
                    frame = Frame(frame.index, time.monotonic(), frame.gray)
                self._process(frame)
        except CameraError as exc:
            self._error = str(exc)
        except Exception as exc:  # a driver error must not kill the game: report it
            self._error = f"camera capture stopped: {exc.__class__.__name__}: {exc}"

    def poll(self, t: float) -> int:
        """``paced=session``: process every frame of the file up to session time ``t`` s
        (frame i is at t = i / fps); returns the number processed. No-op with a thread."""
        if self.options.paced != "session" or self._source is None:
            return 0
        n = 0
        while not self._ended:
            frame = self._pending or self._source.read()
            self._pending = None
            if frame is None:
                self._ended = True
                break
            if frame.t > t + 1e-9:
                self._pending = frame
                break
            self._process(frame)
            n += 1
        return n

    def _process(self, frame: Frame) -> None:
        tracker = self._tracker
        assert tracker is not None
        c0 = time.thread_time()
        snap = tracker.process(frame.t, frame.gray, frame.index)
        self._update_table(snap)
        self._update_grips(snap)
        busy = time.thread_time() - c0
        with self._lock:
            self._snapshot = snap
            self._busy_s += busy
            self._times.append(frame.t)
            if len(self._times) > 120:
                del self._times[:-120]

    def _update_table(self, snap: TrackingSnapshot) -> None:
        tid = self.options.table
        if tid not in snap.visible:
            return
        m = snap.markers[tid]
        if self._table is None:
            self._table_seen.append(m)
            if len(self._table_seen) >= self.options.table_frames:
                self._table = mean_pose(self._table_seen)
                self._table_seen = []
            return
        d = float(np.linalg.norm(np.asarray(m.raw.position_mm) - self._table.position_mm))
        self._table_moved = self._table_moved + 1 if d > TABLE_MOVED_MM else 0
        if self._table_moved >= TABLE_MOVED_FRAMES:
            self.recalibrate_table()

    def recalibrate_table(self) -> None:
        """Forget the table marker's pose: the next ``table_frames`` detections set it again."""
        self._table = None
        self._table_seen = []
        self._table_moved = 0

    def _update_grips(self, snap: TrackingSnapshot) -> None:
        o = self.options
        if o.grip != "markers":
            return
        for hand, gid in (("right", o.grip_right), ("left", o.grip_left)):
            shown = gid in snap.visible
            if shown:
                self._grip_seen[hand] = True
            if not self._grip_seen[hand]:
                continue
            covered = not shown
            last = self._grip.get(hand)
            if last is None or last[0] != covered:
                last = self._grip[hand] = (covered, snap.t)
            if snap.t - last[1] >= GRIP_HOLD_S - 1e-9:
                self._grip_state[hand] = covered

    # -------------------------------------------------------------- state
    def now(self, t: float | None = None) -> float:
        """The time the hands are judged at: ``t`` (session) or the capture clock."""
        if self.options.paced == "session":
            return float(t) if t is not None else self._snapshot.t
        return time.monotonic()

    def snapshot(self) -> TrackingSnapshot:
        with self._lock:
            return self._snapshot

    @property
    def table(self) -> TablePose | None:
        return self._table

    def hands(
        self, inputs: InputState | None = None, t: float | None = None
    ) -> dict[str, HandPose]:
        """Each hand seen so far, in the space and table frames, with its grip and loss time."""
        snap = self.snapshot()
        now = self.now(t)
        o = self.options
        table = self._table
        key = (snap.frame, snap.t, id(table))
        if self._pose_cache is None or self._pose_cache[0] != key:
            poses = {}
            for hand, mid in (("right", o.right), ("left", o.left)):
                m = snap.markers.get(mid)
                if m is None:
                    continue
                rv = matrix_to_rotvec(space_rotation(quat_to_matrix(m.quat))) * o.rot_gain
                poses[hand] = (
                    mid,
                    m.seen_t,
                    space_position(m.position_mm, o.origin_mm),
                    (float(rv[0]), float(rv[1]), float(rv[2])),
                    None if table is None else table.project(m.position_mm),
                )
            self._pose_cache = (key, poses)
        out: dict[str, HandPose] = {}
        fresh = now - snap.t <= STALE_FRAME_S
        for hand, (mid, seen_t, position, rotvec, table_xy) in self._pose_cache[1].items():
            visible = fresh and mid in snap.visible
            out[hand] = HandPose(
                position=position,
                rotvec=rotvec,
                grip=self._grip_value(hand, inputs),
                on_table=table_xy,
                visible=visible,
                lost_s=0.0 if visible else max(0.0, now - seen_t),
            )
        return out

    def _grip_value(self, hand: str, inputs: InputState | None) -> float:
        if self.options.grip == "markers":
            return 1.0 if self._grip_state[hand] else 0.0
        if inputs is None:
            return 0.0
        closed = (
            any(k in inputs.keys for k in GRIP_KEYS[hand])
            or any(b in inputs.buttons for b in GRIP_BUTTONS[hand])
            or inputs.axis(GRIP_TRIGGERS[hand]) > 0.5
        )
        return 1.0 if closed else 0.0

    def lost_s(self, t: float | None = None) -> dict[str, float]:
        """Seconds since each hand was last seen (inf if never), at ``t`` / the capture clock."""
        snap = self.snapshot()
        now = self.now(t)
        o = self.options
        out = {}
        fresh = now - snap.t <= STALE_FRAME_S
        for hand, mid in (("right", o.right), ("left", o.left)):
            out[hand] = 0.0 if fresh and mid in snap.visible else snap.lost_s(mid, now)
        return out

    def merge(self, inputs: InputState, t: float | None = None) -> InputState:
        """``inputs`` with the camera's hands added (``paced=session``: at session time ``t``)."""
        return dataclasses.replace(inputs, hands=self.hands(inputs, t))

    def status(self, t: float | None = None) -> CameraStatus:
        with self._lock:
            times = list(self._times)
            frames = self._tracker.frames if self._tracker is not None else 0
            busy = self._busy_s
        fps = 0.0
        if len(times) >= 2 and times[-1] > times[0]:
            recent = [x for x in times if x >= times[-1] - 1.0]
            if len(recent) >= 2 and recent[-1] > recent[0]:
                fps = (len(recent) - 1) / (recent[-1] - recent[0])
        return CameraStatus(
            frames=frames,
            fps=fps,
            lost_s=self.lost_s(t),
            table_ready=self._table is not None,
            error=self._error,
            ended=self._ended,
            process_ms=1000.0 * busy / frames if frames else 0.0,
        )

    def labels(self) -> dict[str, str]:
        """Names of the hands for :class:`TrackingGate` messages."""
        o = self.options
        return {"right": f"right hand (marker {o.right})", "left": f"left hand (marker {o.left})"}


def open_camera_input(text: str, **kwargs: Any) -> CameraInput:
    """``CameraInput(CameraOptions.parse(text)).open()``: the ``--input camera:...`` string."""
    return CameraInput(CameraOptions.parse(text), **kwargs).open()


__all__ = [
    "PAUSE_AFTER_S",
    "RESUME_COUNTDOWN_S",
    "CameraInput",
    "CameraOptions",
    "CameraStatus",
    "GateState",
    "TablePose",
    "TrackingGate",
    "open_camera_input",
    "space_position",
    "space_rotation",
]
