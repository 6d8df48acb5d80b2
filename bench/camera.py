"""Camera input: detection + pose per frame, accuracy, smoothing and latency (640x480).

A synthetic video (two 40 mm hand markers moving at 30-60 cm, noise and
blur, lens distortion; ``devices.camera.synthetic``) is written losslessly,
then, in the same run:

- ``decode + grey``: reading the file's frames and converting to grey, the
  baseline every frame pays anyway;
- ``detect + pose``: ``MarkerPoseEstimator.estimate`` on the decoded frames
  (ArUco detection, edge-fitted corners, IPPE pose), wall and CPU time, with
  opencv's default thread count and with one thread;
- ``tracker``: the same plus the One Euro filters and bookkeeping
  (``MarkerTracker.process``), what the capture thread runs per frame;
- accuracy of ``track`` (raw poses) against the rendered poses;
- the One Euro filter's jitter at rest and lag in motion at its defaults;
- latency inside the process: from a frame being available to the capture
  thread to the game thread seeing its pose (``CameraInput`` playing the
  file in real time, the game side polling every millisecond);
- input-to-hand latency through a game session: a ring-wire session with
  ``--input camera:`` playing a video of the right hand's marker stepping
  5 cm sideways every second, ticked in real time in 60 Hz frames as the app
  does; from the step's frame being available to the level's right hand
  having moved half (and 90 %) of the step.

Target: detection + pose <= 5 ms per frame on 2 cores. Figures to
read, not timed tests; on a shared machine, compare the ratios.

    python bench/camera.py [--frames 240] [--seed 1]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from devices.camera.capture import FrameSource  # noqa: E402
from devices.camera.filters import POSITION_PARAMS, ROTATION_PARAMS  # noqa: E402
from devices.camera.hands import CameraInput, CameraOptions  # noqa: E402
from devices.camera.intrinsics import Intrinsics, save_intrinsics  # noqa: E402
from devices.camera.markers import (  # noqa: E402
    MarkerPoseEstimator,
    rotation_angle,
    rotvec_to_matrix,
)
from devices.camera.synthetic import (  # noqa: E402
    Renderer,
    facing_rotation,
    marker_target,
    write_video,
)
from devices.camera.tracker import MarkerTracker, track  # noqa: E402
from levels.base import NO_INPUT  # noqa: E402

CAMERA = Intrinsics(640, 480, 600.0, 598.0, 321.0, 238.5, (-0.06, 0.05, 0.0, 0.0, 0.0))
FPS = 30.0


def min_jerk(tau: float) -> float:
    tau = min(1.0, max(0.0, tau))
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)


def scene(t: float, period: float) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Marker 0: rests 1 s, reaches 200 mm in 0.7 s (peak 570 mm/s), rests, then sways
    in depth and turns; marker 1: a slow circle at 30-60 cm. (rotvec, position mm)."""
    u = t % period
    x0 = -100.0 + 200.0 * min_jerk((u - 1.0) / 0.7)
    z0 = 450.0 + 120.0 * math.sin(0.8 * max(0.0, u - 2.5))
    yaw = 0.2 + 0.6 * math.sin(1.1 * max(0.0, u - 2.5))
    m0 = (facing_rotation(yaw, 0.3, 0.1), np.array([x0, 20.0, z0]))
    m1 = (
        facing_rotation(-0.3, 0.2 * math.sin(t), 0.4 * t),
        np.array(
            [
                120.0 * math.cos(0.7 * t),
                -60.0 + 40.0 * math.sin(0.7 * t),
                450.0 + 150.0 * math.sin(0.5 * t),
            ]
        ),
    )
    return {0: m0, 1: m1}


def render_video(path: Path, frames: int, seed: int) -> list[dict]:
    renderer = Renderer(CAMERA, seed=seed)
    rng = np.random.default_rng(seed)
    targets = {0: marker_target(0), 1: marker_target(1)}
    truth, images = [], []
    for i in range(frames):
        poses = scene(i / FPS, frames / FPS)
        truth.append(poses)
        images.append(
            renderer.render([targets[k].at(*poses[k]) for k in poses], rng, noise=3.0, blur_px=0.8)
        )
    write_video(path, images, FPS)
    return truth


def per_frame(fn, items, repeats: int = 3) -> tuple[float, float, float]:
    """(median wall ms, p90 wall ms, mean CPU ms) per item, best of ``repeats`` medians."""
    best = None
    for _ in range(repeats):
        walls = []
        c0 = time.thread_time()
        for it in items:
            w0 = time.perf_counter()
            fn(it)
            walls.append(time.perf_counter() - w0)
        cpu = (time.thread_time() - c0) / len(items)
        res = (float(np.median(walls)) * 1e3, float(np.percentile(walls, 90)) * 1e3, cpu * 1e3)
        if best is None or res[0] < best[0]:
            best = res
    assert best is not None
    return best


def decode_all(path: Path) -> list[np.ndarray]:
    with FrameSource(path) as src:
        return [f.gray for f in src]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=240)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    import cv2

    default_threads = cv2.getNumThreads()
    with tempfile.TemporaryDirectory() as tmp:
        video = Path(tmp) / "bench.avi"
        kfile = Path(tmp) / "cam.json"
        save_intrinsics(CAMERA, kfile)
        t0 = time.perf_counter()
        truth = render_video(video, args.frames, args.seed)
        print(
            f"camera bench: {args.frames} frames 640x480, two 40 mm markers at 30-60 cm, "
            f"noise 3 grey levels, blur 0.8 px (rendered in {time.perf_counter() - t0:.1f} s); "
            f"{os.cpu_count()} cores, opencv threads {default_threads}, load average "
            f"{os.getloadavg()[0]:.1f} (a shared machine: wall times stretch with the load, "
            "CPU times much less)"
        )

        # --- baseline: decode + grey
        def decode(_: object) -> None:
            f = src.read()
            if f is None:
                raise RuntimeError("video ended early")

        walls = []
        with FrameSource(video) as src:
            c0 = time.thread_time()
            for _ in range(args.frames):
                w0 = time.perf_counter()
                decode(None)
                walls.append(time.perf_counter() - w0)
            base_cpu = (time.thread_time() - c0) / args.frames * 1e3
        base = float(np.median(walls)) * 1e3
        grays = decode_all(video)
        print(
            f"  decode + grey     {base:6.2f} ms/frame median (CPU of the calling thread "
            f"{base_cpu:.2f} ms; ffmpeg decodes in threads of its own)  = 1.00x"
        )
        # --- detection + pose
        rows = []
        for threads in (default_threads, 1):
            cv2.setNumThreads(threads)
            est = MarkerPoseEstimator(CAMERA, 40.0)
            med, p90, cpu = per_frame(est.estimate, grays)
            rows.append((threads, med, p90, cpu))
            print(
                f"  detect + pose     {med:6.2f} ms/frame median, p90 {p90:.2f} "
                f"(CPU {cpu:.2f} ms), "
                f"{threads} opencv thread(s)  = {med / base:.2f}x decode   "
                f"[target <= 5 ms: wall {'met' if med <= 5.0 else 'NOT met'}, "
                f"CPU {'met' if cpu <= 5.0 else 'NOT met'}]"
            )
        cv2.setNumThreads(default_threads)
        est = MarkerPoseEstimator(CAMERA, 40.0)
        tracker = MarkerTracker(est)
        items = list(enumerate(grays))

        def step(it: tuple[int, np.ndarray]) -> None:
            tracker.process(it[0] / FPS, it[1])

        med, p90, cpu = per_frame(step, items, repeats=1)
        print(
            f"  tracker (+filter) {med:6.2f} ms/frame median, p90 {p90:.2f} (CPU {cpu:.2f} ms)"
            f"  = {med / base:.2f}x decode"
        )
        # --- accuracy of camera track
        pos, rot, seen = [], [], 0
        for rec, poses in zip(track(video, kfile, 40.0), truth, strict=True):
            for mid, (rv, p) in poses.items():
                m = rec["markers"].get(str(mid))
                if m is None:
                    continue
                seen += 1
                pos.append(np.linalg.norm(np.asarray(m["position_mm"]) - p))
                rot.append(
                    math.degrees(
                        rotation_angle(rotvec_to_matrix(rv), rotvec_to_matrix(m["rotvec"]))
                    )
                )
        n = 2 * len(truth)
        print(
            f"  camera track accuracy: median {np.median(pos):.2f} mm (p90 "
            f"{np.percentile(pos, 90):.2f}), median {np.median(rot):.2f} deg (p90 "
            f"{np.percentile(rot, 90):.2f}); detected {seen}/{n}   "
            f"[<= 2 mm and <= 2 deg: "
            f"{'met' if np.median(pos) <= 2 and np.median(rot) <= 2 else 'NOT met'}]"
        )
        filter_figures(grays, truth)
        latency(video, kfile)
        hand_latency(Path(tmp), kfile)


def filter_figures(grays: list[np.ndarray], truth: list[dict]) -> None:
    """Jitter at rest (first second) and error during the reach (1.0-1.9 s) of marker 0."""
    est = MarkerPoseEstimator(CAMERA, 40.0)
    raw_t = MarkerTracker(est, smooth=False, ids=[0])
    est2 = MarkerPoseEstimator(CAMERA, 40.0)
    smooth_t = MarkerTracker(est2, ids=[0])
    raw, smooth, true, ts = [], [], [], []
    for i, g in enumerate(grays):
        t = i / FPS
        a = raw_t.process(t, g)
        b = smooth_t.process(t, g)
        if 0 in a.visible:
            raw.append(a.markers[0].position_mm)
            smooth.append(b.markers[0].position_mm)
            true.append(truth[i][0][1])
            ts.append(t)
    raw_a, sm_a, tr_a, ts_a = (np.asarray(v) for v in (raw, smooth, true, ts))
    rest = ts_a < 0.95
    move = (ts_a > 1.0) & (ts_a < 1.9)
    jr = np.linalg.norm(raw_a[rest] - raw_a[rest].mean(axis=0), axis=1)
    js = np.linalg.norm(sm_a[rest] - sm_a[rest].mean(axis=0), axis=1)
    lag = np.linalg.norm(sm_a[move] - tr_a[move], axis=1)
    speed = 200.0 * 1.875 / 0.7  # peak of a 200 mm minimum-jerk reach in 0.7 s, mm/s
    pp, rp = POSITION_PARAMS, ROTATION_PARAMS
    print(
        f"  One Euro (position f_min {pp.min_cutoff:g} Hz, beta {pp.beta:g} /mm, f_d "
        f"{pp.d_cutoff:g} Hz; rotation {rp.min_cutoff:g} Hz, {rp.beta:g} /rad, "
        f"{rp.d_cutoff:g} Hz): "
        f"jitter at rest RMS {np.sqrt(np.mean(jr**2)):.3f} -> {np.sqrt(np.mean(js**2)):.3f} mm; "
        f"reach at up to {speed:.0f} mm/s: error RMS {np.sqrt(np.mean(lag**2)):.2f} mm, "
        f"max {lag.max():.2f} mm (= {lag.max() / speed * 1e3:.0f} ms behind at peak speed)"
    )


def latency(video: Path, kfile: Path) -> None:
    """Frame available to the capture thread -> its pose visible to a polling game thread."""
    cam = CameraInput(CameraOptions(source=str(video), intrinsics=str(kfile))).open()
    seen = -1
    delays = []
    try:
        while not cam.status().ended:
            snap = cam.snapshot()
            if snap.frame != seen and snap.frame >= 0:
                delays.append(time.monotonic() - snap.t)
                seen = snap.frame
            time.sleep(0.001)
    finally:
        cam.close()
    d = np.asarray(delays) * 1e3
    frame_ms = 1000.0 / 60.0
    print(
        f"  in-process latency, frame to game thread: median {np.median(d):.1f} ms, p90 "
        f"{np.percentile(d, 90):.1f} ms over {len(d)} frames (polled every 1 ms)"
    )
    print(
        "  input-to-hand latency, stated: camera exposure + transfer (not measurable here: a "
        "30 fps UVC webcam delivers a frame one to three frame periods, 33-100 ms, after "
        f"exposure) + frame to game thread (above) + the next game frame (up to {frame_ms:.1f} "
        "ms at 60 Hz, half on average) + display (one refresh, 16.7 ms) + the One Euro lag "
        "(above; about 1/(2 pi f_c): 160 ms at rest, 14 ms at 200 mm/s)"
    )


def hand_latency(folder: Path, kfile: Path, steps: int = 6, hold_s: float = 1.0) -> None:
    """A marker's step in the video -> the ring-wire level's hand, through the session."""
    from devices.camera.synthetic import hand_in_camera, write_marker_video
    from game.runtime.build import build_session
    from game.runtime.options import SessionOptions

    a, b = (0.18, 0.05, 0.0), (0.23, 0.05, 0.0)
    frames = []
    per = round(hold_s * FPS)
    for i in range(steps * per):
        right = a if (i // per) % 2 == 0 else b
        frames.append({0: hand_in_camera(right), 1: hand_in_camera((-0.2, 0.05, 0.0))})
    video = folder / "steps.avi"
    write_marker_video(video, frames, CAMERA, FPS)
    opts = SessionOptions(
        game="ring-wire",
        seed=1,
        record=False,
        seconds=steps * hold_s + 5.0,
        input=f"camera:source={video},intrinsics={kfile}",  # paced=thread: a webcam's pace
    )
    session = build_session(opts)
    cam = session.camera.camera  # type: ignore[union-attr]
    level = session.level
    frame_t: dict[int, float] = {}
    trace: list[tuple[float, float]] = []
    start = time.monotonic()
    n = 0
    try:
        while not session.done and not cam.status().ended:
            n += 1
            due = start + n / 60.0
            time.sleep(max(0.0, due - time.monotonic()))
            session._ticks(session.steps_per_frame, NO_INPUT)
            snap = cam.snapshot()
            frame_t.setdefault(snap.frame, snap.t)
            trace.append((time.monotonic(), level.hands[0].p[0]))
    finally:
        session.finish("complete")
    half, ninety = [], []
    t = np.array([x for x, _ in trace])
    x = np.array([v for _, v in trace])
    for k in range(1, steps):
        j = k * per  # the step's frame
        if j not in frame_t:
            continue
        t0 = frame_t[j]  # when the capture thread had the frame (its due time, monotonic)
        x0, x1 = (a[0], b[0]) if k % 2 else (b[0], a[0])
        u = (x - x0) / (x1 - x0)
        after = t >= t0
        for frac, out in ((0.5, half), (0.9, ninety)):
            hit = np.nonzero(after & (u >= frac))[0]
            if hit.size:
                out.append(t[hit[0]] - t0)
    h, q = np.asarray(half) * 1e3, np.asarray(ninety) * 1e3
    print(
        f"  input-to-hand latency through a session (ring-wire, 60 Hz frames, {len(h)} steps of "
        f"5 cm): frame available -> the level's hand half-way median {np.median(h):.0f} ms "
        f"(max {h.max():.0f}), 90 % median {np.median(q):.0f} ms (max {q.max():.0f}); add the "
        "webcam's own 33-100 ms and one display refresh (16.7 ms)"
    )


if __name__ == "__main__":
    main()
