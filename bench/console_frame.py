"""Whole-frame times with the therapist console open, on a real X server (Xvfb).

For every registered game (or ``--game NAME ...``) a child process opens the
app on its own Xvfb with one 2560x1080 screen, as ``python main.py play`` does
(the console window beside the game window), and plays a ``--seconds`` long
recorded session with the virtual player on the real clock at 60 Hz. It
prints, per game:

- ``frame``: the session's ``frame_ms`` (median and p99), which times the
  whole frame: events, fixed steps, the game's drawing and flip, the
  console's share (sampling, UI update, drawing, its flip);
- ``dropped``: frames that started more than half a period late (a 60 Hz
  display would have shown the previous picture again);
- ``cpu``: the app process's CPU time per frame (what the frame costs without
  waiting for the X server or for a core on a loaded machine);
- ``base``: a bare frame measured in the same run, before and after the
  session, on the same two windows: ``event.get`` + fill + flip of the game
  window, and every sixth frame a fill + flip of the console window; and
  the ratio of the frame's median and p99 to it.

Target: median <= 4 ms, p99 <= 8 ms, 0 dropped frames over a
60 s session of every game. Figures to read, not a timed test: this machine
is shared, so compare with the baseline of the same run.

    python bench/console_frame.py [--seconds S] [--game NAME ...] [--size WxH]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

FRAME_S = 1.0 / 60.0
BASE_FRAMES = 600


def pct(values: list[float]) -> tuple[float, float]:
    import numpy as np

    a = np.asarray(values, dtype=float)
    return float(np.median(a)), float(np.percentile(a, 99))


def baseline(app: Any, frames: int) -> list[float]:
    """Bare frames on the app's two windows, paced at 60 Hz; their times, ms."""
    import pygame

    surface, console = app.surface, app.console
    out: list[float] = []
    perf = time.perf_counter
    for i in range(frames):
        t0 = perf()
        pygame.event.get()
        surface.fill((18, 22, 30))
        pygame.display.flip()
        if console is not None and i % 6 == 0:
            console.surface.fill((18, 22, 30))
            console.window.flip()
        t1 = perf()
        out.append((t1 - t0) * 1000.0)
        time.sleep(max(0.0, FRAME_S - (perf() - t0)))
    return out


def child(game: str, seconds: float) -> None:
    """One game's session in this process (on the X display of ``$DISPLAY``)."""
    from game.runtime.options import SessionOptions
    from game.ui.app import App

    scratch = Path(tempfile.mkdtemp(prefix="console-frame-"))
    app = App(db=scratch / "s.db", settings_path=scratch / "settings.toml")
    try:
        base = baseline(app, BASE_FRAMES // 2)
        options = SessionOptions(
            game=game, subject=None, player="virtual", seconds=seconds, seed=1,
            db=scratch / "s.db",
        )  # fmt: skip
        app.start_session(options)
        play = app.stack.top
        app._last = app.clock.now()
        cpu: list[float] = []  # this process's CPU time per frame (the X server's is not in)
        while app.running and app.stack and app.stack.top is play:
            start = app.clock.now()
            c0 = time.process_time()
            app.step_frame()
            cpu.append((time.process_time() - c0) * 1000.0)
            app.wait_until(start + FRAME_S)
        dropped = app.stats.dropped
        summary = app.last_summary or {}
        base += baseline(app, BASE_FRAMES // 2)
        print(json.dumps({
            "game": game,
            "mode": app.console_mode,
            "place": None if app.console is None or app.console.place is None
            else app.console.place.reason,
            "frame_ms": summary.get("frame_ms"),
            "dropped": dropped,
            "dropped_steps": app.loop.dropped_steps if app.loop is not None else None,
            "duration_s": summary.get("duration_s"),
            "base": pct(base),
            "cpu": pct(cpu),
        }), flush=True)  # fmt: skip
    finally:
        app.close()
        shutil.rmtree(scratch, ignore_errors=True)


def run_on_xvfb(game: str, seconds: float, size: str) -> dict[str, Any]:
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        raise SystemExit("Xvfb is not installed (Debian: apt-get install xvfb)")
    n = next(n for n in range(120, 400) if not Path(f"/tmp/.X11-unix/X{n}").exists())
    server = subprocess.Popen(
        [xvfb, f":{n}", "-nolisten", "tcp", "-screen", "0", f"{size}x24"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        for _ in range(200):
            if Path(f"/tmp/.X11-unix/X{n}").exists():
                break
            time.sleep(0.05)
        env = dict(os.environ, DISPLAY=f":{n}", SDL_VIDEODRIVER="x11", SDL_AUDIODRIVER="dummy")
        res = subprocess.run(
            [sys.executable, __file__, "--child", game, "--seconds", str(seconds)],
            env=env, capture_output=True, text=True, timeout=seconds * 4 + 120,
        )  # fmt: skip
        lines = [ln for ln in res.stdout.splitlines() if ln.startswith("{")]
        if res.returncode != 0 or not lines:
            raise SystemExit(f"{game}: the child failed: {res.stderr[-800:]}")
        return dict(json.loads(lines[-1]))
    finally:
        server.terminate()
        server.wait(10)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--game", nargs="*")
    parser.add_argument("--size", default="2560x1080")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child, args.seconds)
        return
    from levels.base import registered

    games = args.game or list(registered())
    print(f"Xvfb {args.size}, console window open, {args.seconds:.0f} s per game (real time)")
    print(f"{'game':<14} {'frame med/p99 ms':>17} {'dropped':>8} {'base med/p99':>13} "
          f"{'x base':>11} {'cpu med/p99':>12}  console")  # fmt: skip
    for game in games:
        r = run_on_xvfb(game, args.seconds, args.size)
        fm = r["frame_ms"] or {}
        med, p99 = fm.get("median", float("nan")), fm.get("p99", float("nan"))
        bmed, bp99 = r["base"]
        print(
            f"{game:<14} {med:>8.2f}/{p99:<8.2f} {r['dropped']:>8d} {bmed:>6.2f}/{bp99:<6.2f} "
            f"{med / bmed:>5.1f}/{p99 / bp99:<5.1f} {r['cpu'][0]:>5.2f}/{r['cpu'][1]:<6.2f} "
            f"{r['mode']}: {r['place']} "
            f"({fm.get('frames', 0)} frames, {r['dropped_steps']} steps dropped)"
        )


if __name__ == "__main__":
    main()
