"""Ring-wire benchmarks (targets, not timed tests). Run::

    python bench/ring_wire.py [--seconds S] [--frames N] [--seed K]

Prints each figure beside a baseline measured in the same run:

- real-time factor of a recorded headless session with the virtual player
  (target ≥ 15×), beside the no-op session at the same 480 Hz (the session
  machinery alone) and the game's bare loop;
- view frame time at 1280×720, median and p99 (target p99 ≤ 8 ms), beside a
  frame that only clears the screen and draws the 2D HUD; once without
  freezing and once as the app runs now, ``gc.collect()`` then
  ``gc.freeze()`` once the session is built (game/ui/screens/play.py; without it a
  gen-2 collection of the whole heap lands in about 1 % of frames);
- one active-constraint update (eq. 2–3 with the grasp filter and the frame
  changes; target ≤ 50 µs), beside the bare eq. 2–3 function of
  ``adaptation.aan``; and the ideal-pose search (hinted, and global).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

# the project root first: bench/adaptation.py must not shadow the adaptation package
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from adaptation.aan import active_constraint  # noqa: E402
from game.runtime.build import build_session  # noqa: E402
from game.runtime.options import SessionOptions  # noqa: E402
from levels.ring_wire.constraint import ActiveConstraint  # noqa: E402
from levels.ring_wire.geometry import default_wire, frame_along, ideal_pose  # noqa: E402


def _headless_module():
    spec = importlib.util.spec_from_file_location("bench_headless", ROOT / "bench" / "headless.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def per_call_us(fn, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def bench_headless(seconds: float, seed: int) -> None:
    hb = _headless_module()
    with tempfile.TemporaryDirectory() as tmp:
        db = Path(tmp) / "bench.db"
        noop = hb.noop_spec(480).name
        wall0, sim0, ticks0 = hb.run_full(noop, seconds, db, seed)
        wall_b, sim_b, ticks_b = hb.run_bare("ring-wire", seconds, seed)
        wall, sim, ticks = hb.run_full("ring-wire", seconds, db, seed)
    rtf = sim / wall
    print(f"headless session, {seconds:g} s of session time at 480 Hz, recorded:")
    print(hb.row("no-op session (baseline)", wall0, sim0, ticks0))
    print(hb.row("ring-wire bare game loop", wall_b, sim_b, ticks_b))
    print(hb.row("ring-wire full session", wall, sim, ticks))
    verdict = "meets" if rtf >= 15.0 else "MISSES"
    print(f"  {verdict} the 15x target; ratio to the no-op session: {wall / wall0:.1f}x the time")


def bench_frames(frames: int, seed: int, freeze: bool = False) -> None:
    import gc

    import pygame

    pygame.display.init()
    pygame.font.init()
    session = build_session(
        SessionOptions(game="ring-wire", seed=seed, seconds=None, record=False, player="virtual")
    )
    view = session.spec.make_view(session.config)
    surface = pygame.Surface((1280, 720))
    session.run(6.0)  # the ring is being carried
    if freeze:  # as the play scene does: set-up objects out of the collector's way
        gc.collect()
        gc.freeze()
    full, hud = [], []
    # gen-2 collections during the frames and their length: the tail's cause, which
    # unlike the frame times does not depend on what else the machine runs
    sweeps: list[float] = []
    started: list[float] = []

    def on_gc(phase: str, info: dict) -> None:
        if info.get("generation") == 2:
            if phase == "start":
                started.append(time.perf_counter())
            elif started:
                sweeps.append((time.perf_counter() - started.pop()) * 1e3)

    gc.callbacks.append(on_gc)
    per_frame = session.steps_per_frame
    for _ in range(frames):
        for _ in range(per_frame):
            session.tick()
        snap = session.snapshot()
        t0 = time.perf_counter()
        view.draw(surface, snap, 1.0)
        t1 = time.perf_counter()
        surface.fill((20, 22, 30))
        view._hud(surface, snap, 1280, 720)
        t2 = time.perf_counter()
        full.append((t1 - t0) * 1e3)
        hud.append((t2 - t1) * 1e3)
    gc.callbacks.remove(on_gc)
    session.finish()
    if freeze:
        gc.unfreeze()
    f, h = np.array(full), np.array(hud)
    how = " (as the app runs: gc.freeze() after set-up)" if freeze else " (no gc.freeze())"
    print(f"view frame at 1280x720, {frames} frames of a carried ring{how}:")
    for label, x in (("2D HUD only (baseline)", h), ("full 3D frame", f)):
        print(f"  {label:<24} median {np.median(x):5.2f} ms  p99 {np.percentile(x, 99):5.2f} ms")
    longest = f"{max(sweeps):.1f} ms" if sweeps else "-"
    print(f"  gen-2 GC sweeps during the frames: {len(sweeps)}, longest {longest}")
    verdict = "meets" if np.percentile(f, 99) <= 8.0 else "MISSES"
    print(f"  {verdict} the p99 <= 8 ms target")


def bench_constraint(n: int) -> None:
    rng = np.random.default_rng(0)
    q = frame_along((-0.8, 0.1, 0.2))
    p = (0.01, 0.02, 0.0)
    v = tuple(rng.normal(scale=0.01, size=3).tolist())
    w = tuple(rng.normal(scale=0.1, size=3).tolist())
    pd = (0.012, 0.019, 0.001)
    qd = frame_along((-0.82, 0.12, 0.18))
    c = ActiveConstraint()
    c.grasp(p, q)
    bare = per_call_us(lambda: active_constraint(p, v, q, w, pd, qd, 0.7), n)
    full = per_call_us(lambda: c.update(p, q, v, w, pd, qd, 0.7, 1 / 480), n)
    wire = default_wire()
    s0 = 0.05
    ring_p = tuple((wire.point(s0) + [0.0, 0.0015, 0.0]).tolist())
    ring_q = frame_along(wire.tangent(s0))
    hinted = per_call_us(lambda: ideal_pose(wire, ring_p, ring_q, s_hint=s0), n)
    global_ = per_call_us(lambda: ideal_pose(wire, ring_p, ring_q), n // 4)
    print(f"active constraint, {n} updates:")
    print(f"  eq. 2-3 function alone (baseline)   {bare:6.1f} µs")
    print(f"  ActiveConstraint.update              {full:6.1f} µs  ratio {full / bare:.2f}")
    verdict = "meets" if full <= 50.0 else "MISSES"
    print(f"  {verdict} the <= 50 µs target")
    print(f"  ideal pose, hinted local search      {hinted:6.1f} µs")
    saves = global_ / hinted
    print(
        f"  ideal pose, global search            {global_:6.1f} µs  (the hint saves {saves:.1f}x)"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=120.0, help="session time, s")
    ap.add_argument("--frames", type=int, default=600, help="frames to draw")
    ap.add_argument("--calls", type=int, default=20000, help="constraint updates to time")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=1)
    except ImportError:
        pass
    bench_constraint(args.calls)
    bench_frames(args.frames, args.seed)
    bench_frames(args.frames, args.seed, freeze=True)
    bench_headless(args.seconds, args.seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
