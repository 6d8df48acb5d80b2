"""Frame times at 1280x720 under the SDL dummy driver: per level, and the app shell's overhead.

Per registered level (a :class:`~game.ui.screens.play.PlayScene` in a real
:class:`~game.ui.app.App`, virtual player, nothing recorded) it prints the median
and p99 of

- ``draw``: the level view plus the HUD (what the level costs to draw);
- ``render``: draw plus ``display.flip``, the frame's rendering, next to a
  bare ``event.get`` + ``fill`` + ``flip`` baseline measured in the same run,
  interleaved frame by frame. Target: render median <= 2 ms
  and p99 <= 5 ms for every game;
- ``frame``: the whole frame (events, the frame's fixed steps with the
  virtual player and physics, draw, flip); the steps are the simulation's
  cost, not the view's. The same frames are also timed in CPU time of the
  thread (``time.thread_time``): on a loaded machine the wall-clock p99 is the
  scheduler's (waits for a core), the CPU-time p99 the frame's own work (a
  garbage collection included); the collections that ran during the measured
  frames are counted, with the longest.

Each case runs ``--repeat`` times; the figures are the medians over the runs
(of each run's median and p99), so one scheduler stall does not decide them.

Then the app shell's own per-frame overhead: an app whose only scene draws
the HUD over a plain fill (loop, scene stack, input hub, HUD, flip) against
the same baseline. Target: overhead <= 1 ms median. Figures to read,
not timed tests; this machine shows isolated scheduler stalls, so look at
medians first.

    python bench/frame.py [--frames N] [--repeat R] [--game NAME ...] [--include-test-only]
        [--orbit]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import argparse  # noqa: E402
import gc  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

FRAME = 1.0 / 60.0


def stats(ms: list[float]) -> tuple[float, float]:
    a = np.asarray(ms)
    return float(np.median(a)), float(np.percentile(a, 99))


def make_app() -> Any:
    from devices.input_hub import InputHub
    from game.runtime.loop import ManualClock
    from game.ui.app import App

    return App(clock=ManualClock(), input_hub=InputHub(), console="off")  # the game alone


def orbiting(session: Any, rate: float = 0.5) -> None:
    """Make ``session``'s snapshots carry a camera turning at ``rate`` rad/s of session
    time (a held orbit key: ring-wire's Z/C), so that every frame draws a new view."""
    snapshot = session.snapshot

    def turning() -> dict[str, Any]:
        snap = snapshot()
        snap["camera"] = [rate * float(session.t), 0.0]
        return snap

    session.snapshot = turning


def bench_level(name: str, n_frames: int, orbit: bool = False) -> dict[str, float]:
    import pygame

    from game.runtime.build import build_session
    from game.runtime.options import SessionOptions
    from game.ui.screens.play import PlayScene
    from levels.base import get

    spec = get(name)
    options = SessionOptions(
        game=name,
        record=False,
        seed=1,
        player="virtual" if spec.make_player is not None else None,
        seconds=n_frames * FRAME + 3600.0,
    )
    app = make_app()
    try:
        session = build_session(options, clock=app.clock)
        if orbit:
            orbiting(session)
        play = app.stack.push(PlayScene(options, session=session))
        surface = app.surface
        flip = pygame.display.flip
        get_events = pygame.event.get
        for _ in range(30):  # warm-up: fonts, caches
            app.step_frame([], FRAME)
        draw_ms: list[float] = []
        render_ms: list[float] = []
        base_ms: list[float] = []
        frame_ms: list[float] = []
        cpu_ms: list[float] = []
        render_cpu_ms: list[float] = []
        perf = time.perf_counter
        cpu = time.thread_time
        pauses = GcPauses()
        gc.callbacks.append(pauses)
        for _ in range(n_frames):
            if app.stack.top is not play:
                break  # the protocol ended early
            c0 = cpu()
            t0 = perf()
            app.step_frame([], FRAME)
            t1 = perf()
            cpu_ms.append((cpu() - c0) * 1000.0)
            frame_ms.append((t1 - t0) * 1000.0)
            draw_ms.append(play.draw_ms)
            # the rendering alone (no steps): the same frame drawn again and flipped
            c2 = cpu()
            t2 = perf()
            play.draw(surface, 1.0)
            flip()
            t3 = perf()
            render_cpu_ms.append((cpu() - c2) * 1000.0)
            get_events()
            surface.fill((18, 22, 30))
            flip()
            t4 = perf()
            render_ms.append((t3 - t2) * 1000.0)
            base_ms.append((t4 - t3) * 1000.0)
    finally:
        if pauses in gc.callbacks:
            gc.callbacks.remove(pauses)
        app.close()
    c_med, c_p99 = stats(cpu_ms)
    rc_med, rc_p99 = stats(render_cpu_ms)
    d_med, d_p99 = stats(draw_ms)
    r_med, r_p99 = stats(render_ms)
    b_med, b_p99 = stats(base_ms)
    f_med, f_p99 = stats(frame_ms)
    return {
        "frames": len(frame_ms),
        "control_hz": spec.control_hz,
        "draw_median": d_med,
        "draw_p99": d_p99,
        "render_median": r_med,
        "render_p99": r_p99,
        "base_median": b_med,
        "base_p99": b_p99,
        "frame_median": f_med,
        "frame_p99": f_p99,
        "cpu_median": c_med,
        "cpu_p99": c_p99,
        "render_cpu_median": rc_med,
        "render_cpu_p99": rc_p99,
        "gc_collections": float(pauses.count),
        "gc_gen2": float(pauses.gen2),
        "gc_longest_ms": pauses.longest_ms,
    }


class GcPauses:
    """A ``gc.callbacks`` entry: how many collections ran, of generation 2, the longest (ms)."""

    def __init__(self) -> None:
        self.count = 0
        self.gen2 = 0
        self.longest_ms = 0.0
        self._t0 = 0.0

    def __call__(self, phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            self._t0 = time.perf_counter()
            return
        self.count += 1
        self.gen2 += info.get("generation") == 2
        self.longest_ms = max(self.longest_ms, (time.perf_counter() - self._t0) * 1000.0)


def repeated(fn: Any, repeat: int, *args: Any) -> dict[str, float]:
    """``fn(*args)`` run ``repeat`` times: the median of each figure over the runs."""
    runs = [fn(*args) for _ in range(repeat)]
    return {k: float(np.median([r[k] for r in runs])) for k in runs[0]}


def bench_shell(n_frames: int) -> dict[str, float]:
    """The app shell with a HUD-only scene against a bare fill + flip, interleaved."""
    import pygame

    from game.ui.hud import Hud
    from game.ui.scenes import Scene

    class HudOnly(Scene):
        name = "hud-only"
        control_hz = 60

        def enter(self) -> None:
            self.hud = Hud(self.app.font(30), self.app.font(46))
            self.t = 0.0

        def fixed_update(self, dt: float) -> None:
            self.t += dt

        def draw(self, surface: Any, alpha: float) -> None:
            surface.fill((18, 22, 30))
            self.hud.draw(surface, title="empty scene", score=12.0, t=self.t, duration=900.0)

    app = make_app()
    try:
        app.stack.push(HudOnly())
        surface = app.surface
        perf = time.perf_counter
        flip = pygame.display.flip
        for _ in range(60):
            app.step_frame([], FRAME)
            surface.fill((18, 22, 30))
            flip()
        shell, base = [], []
        get_events = pygame.event.get
        for _ in range(n_frames):
            t0 = perf()
            get_events()
            surface.fill((18, 22, 30))
            flip()
            t1 = perf()
            app.step_frame(None, FRAME)  # reads the event queue itself, like the real loop
            t2 = perf()
            base.append((t1 - t0) * 1000.0)
            shell.append((t2 - t1) * 1000.0)
    finally:
        app.close()
    s_med, s_p99 = stats(shell)
    b_med, b_p99 = stats(base)
    over = [s - b for s, b in zip(shell, base, strict=True)]
    o_med, o_p99 = stats(over)
    return {
        "shell_median": s_med,
        "shell_p99": s_p99,
        "base_median": b_med,
        "base_p99": b_p99,
        "overhead_median": o_med,
        "overhead_p99": o_p99,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=600, help="measured frames per case")
    parser.add_argument("--repeat", type=int, default=3, help="runs per case (medians over them)")
    parser.add_argument("--game", action="append", help="only this level (repeatable)")
    parser.add_argument(
        "--include-test-only", action="store_true", help="also the test-only levels"
    )
    parser.add_argument(
        "--orbit",
        action="store_true",
        help="also each level with its camera turning (a held orbit key): ring-wire redraws"
        " its static scene every frame then",
    )
    args = parser.parse_args(argv)
    if args.frames < 10:
        parser.error("--frames must be >= 10")
    if args.repeat < 1:
        parser.error("--repeat must be >= 1")
    if args.include_test_only:
        sys.path.insert(0, str(ROOT / "tests" / "conformance"))
        import probe_level  # noqa: F401  (registers the test-only probe level)
    from levels.base import registered

    names = args.game or sorted(registered(include_test_only=args.include_test_only))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"frame times at 1280x720, SDL_VIDEODRIVER={os.environ['SDL_VIDEODRIVER']}, "
        f"{args.frames} frames per case, medians of {args.repeat} runs, "
        f"{os.cpu_count()} CPUs, load average {load:.1f} at the start"
    )
    if not names:
        print("no levels registered (use --include-test-only for the probe level)")
    cases = [(name, False) for name in names]
    if args.orbit:
        cases += [(name, True) for name in names]
    for name, orbit in cases:
        try:
            r = repeated(bench_level, args.repeat, name, args.frames, orbit)
        except Exception as exc:  # one broken level must not hide the others' figures
            print(f"{name:>20}: cannot run: {type(exc).__name__}: {exc}")
            continue
        if orbit:
            print(f"{name:>20}   with the camera turning (0.5 rad/s):")
        ok = r["render_median"] <= 2.0 and r["render_p99"] <= 5.0
        times_base = r["render_median"] / max(r["base_median"], 1e-9)
        print(
            f"{name:>20} @{r['control_hz']:>4.0f} Hz: draw (view+HUD) median "
            f"{r['draw_median']:6.2f} ms p99 {r['draw_p99']:6.2f} ms"
        )
        print(
            f"{'':>20}   render (draw+flip) median {r['render_median']:6.2f} ms p99 "
            f"{r['render_p99']:6.2f} ms | baseline fill+flip median {r['base_median']:6.2f} ms"
            f" p99 {r['base_p99']:6.2f} ms | {times_base:.1f}x"
            f" ({'ok' if ok else 'OVER'} the 2 ms / 5 ms target)"
        )
        print(
            f"{'':>20}   frame (steps+draw+flip) median {r['frame_median']:6.2f} ms"
            f" p99 {r['frame_p99']:6.2f} ms ({r['frames']:.0f} frames)"
        )
        print(
            f"{'':>20}   in CPU time of the thread (no waits for a core on a loaded machine):"
            f" render median {r['render_cpu_median']:6.2f} ms p99 {r['render_cpu_p99']:6.2f} ms,"
            f" frame median {r['cpu_median']:6.2f} ms p99 {r['cpu_p99']:6.2f} ms"
        )
        print(
            f"{'':>20}   gc during the frames: {r['gc_collections']:.0f} collections"
            f" ({r['gc_gen2']:.0f} of generation 2), longest {r['gc_longest_ms']:.2f} ms"
        )
    s = repeated(bench_shell, args.repeat, args.frames)
    print(
        f"{'app shell':>20}: frame median {s['shell_median']:6.3f} ms p99 {s['shell_p99']:6.3f} ms"
        f" | baseline events+fill+flip median {s['base_median']:6.3f} ms"
        f" p99 {s['base_p99']:6.3f} ms"
    )
    ratio = s["shell_median"] / s["base_median"] if s["base_median"] > 0 else float("inf")
    verdict = "ok" if s["overhead_median"] <= 1.0 else "OVER the 1 ms target"
    print(
        f"{'shell overhead':>20}: median {s['overhead_median']:6.3f} ms, p99 "
        f"{s['overhead_p99']:6.3f} ms, {ratio:.2f}x the baseline ({verdict})"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
