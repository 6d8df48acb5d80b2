"""Start-up time: process start to the first drawn main-menu frame (target <= 1.5 s).

Each run starts a fresh Python subprocess that runs ``main.py`` (the CLI, the
BLAS limit, the display, fonts, session database, settings, the level
registry, the main menu) until the first frame is drawn and flipped, prints a
marker and quits. The time is measured
by this (parent) process from just before the child is spawned to the marker.
Printed next to a baseline measured in the same run: a bare interpreter that
imports nothing and prints the marker. A temporary database and settings
directory are used, so the user's own files are not touched.

    python bench/startup.py [--runs N]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 1.5
MARK = "FIRST-FRAME"

# The real entry point (main.py's environment set-up, the CLI, the BLAS limit,
# run_menu); App.step_frame is wrapped to report the first frame and then quit.
CHILD = f"""
import os, runpy, sys
sys.path.insert(0, {str(ROOT)!r})
import game.ui.app
_step = game.ui.app.App.step_frame
def step_frame(self, *args, **kwargs):
    info = _step(self, *args, **kwargs)
    if not getattr(self, "_bench_reported", False):
        self._bench_reported = True
        print({MARK!r}, flush=True)
        self.running = False
    return info
game.ui.app.App.step_frame = step_frame
sys.argv = ["main.py", "--db", sys.argv[1]]
runpy.run_path({str(ROOT / "main.py")!r}, run_name="__main__")
"""

BARE = f"print({MARK!r}, flush=True)"


def time_child(code: str, args: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-c", code, *args],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    for line in proc.stdout:
        if line.strip() == MARK:
            elapsed = time.perf_counter() - t0
            break
    else:
        _, err = proc.communicate()
        raise RuntimeError(f"the child never drew its first frame:\n{err}")
    proc.communicate(timeout=30)
    if proc.returncode:
        raise RuntimeError(f"the child exited with {proc.returncode}")
    return elapsed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="start-ups to time")
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error("--runs must be >= 1")
    env = dict(os.environ)
    env.setdefault("SDL_VIDEODRIVER", "dummy")
    env.setdefault("SDL_AUDIODRIVER", "dummy")
    env["PYGAME_HIDE_SUPPORT_PROMPT"] = "1"
    with tempfile.TemporaryDirectory() as tmp:
        db = str(Path(tmp) / "sessions.db")
        env["XDG_CONFIG_HOME"] = str(Path(tmp) / "config")  # the settings file goes here
        time_child(CHILD, [db], env)  # warm the OS file cache, create the db
        menu = [time_child(CHILD, [db], env) for _ in range(args.runs)]
        bare = [time_child(BARE, [], env) for _ in range(args.runs)]
    med, best = statistics.median(menu), min(menu)
    base = statistics.median(bare)
    verdict = "ok" if med <= TARGET_S else f"OVER the {TARGET_S} s target"
    print(
        f"start-up to the first main-menu frame, {args.runs} runs, "
        f"SDL_VIDEODRIVER={env['SDL_VIDEODRIVER']}"
    )
    print(f"  main menu : median {med:.3f} s, best {best:.3f} s ({verdict})")
    print(
        f"  bare python: median {base:.3f} s; the app adds {med - base:.3f} s ({med / base:.1f}x)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
