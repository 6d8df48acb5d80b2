"""Video export speed: a recorded 60 s session rendered at 1280x720, 30 fps.

Per game it records a 60 s session (virtual player), then times
``game.reports.video.render_video`` on it (replay through the Session, the game's
view, the adaptation-trace panel, opencv's ``VideoWriter``), against two
baselines measured in the same run:

- ``replay only``: the same replay ticked with no drawing (the session's share);
- ``encode only``: as many blank 1280x720 frames through the same writer.

Target: the render takes less than the session's own duration
(``render / session < 1``) on 2 cores. Figures to read, not timed tests.

    python bench/video.py [--seconds 60] [--game NAME ...] [--size 1280x720] [--fps 30]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def record(db: Path, game: str, seconds: float) -> int:
    from game.runtime.build import build_session, run_session
    from game.runtime.options import SessionOptions
    from game.store import SessionStore

    with SessionStore(db) as store:
        store.add_subject("B01")
    options = SessionOptions(
        game=game, subject="B01", db=db, seed=1, player="virtual", seconds=seconds
    )
    return int(run_session(build_session(options))["session_id"])


def replay_only(db: Path, session_id: int) -> float:
    from devices.input import NO_INPUT
    from game.reports.video import replay_options
    from game.runtime.build import build_session
    from game.store import SessionStore

    with SessionStore(db) as store:
        row = store.get_session(session_id)
    t0 = time.perf_counter()
    session = build_session(replay_options(row, db))
    while not session.done:
        session.tick(NO_INPUT)
    session.finish("complete")
    return time.perf_counter() - t0


def encode_only(path: Path, frames: int, size: tuple[int, int], fps: int) -> float:
    import cv2
    import numpy as np

    w, h = size
    blank = np.zeros((h, w, 3), dtype=np.uint8)
    t0 = time.perf_counter()
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (w, h))
    for i in range(frames):
        blank[:, : (i % w)] = 40  # not one frame repeated: the encoder has work
        writer.write(blank)
    writer.release()
    return time.perf_counter() - t0


def main() -> int:
    from game.reports.video import render_video
    from levels.base import registered

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--game", action="append")
    p.add_argument("--size", default="1280x720")
    p.add_argument("--fps", type=int, default=30)
    args = p.parse_args()
    w, h = (int(v) for v in args.size.lower().split("x"))
    games = args.game or sorted(registered())
    print(f"{args.seconds:.0f} s sessions rendered at {w}x{h}, {args.fps} fps (wall seconds)")
    print(f"{'game':<16}{'frames':>8}{'render':>9}{'replay only':>13}{'encode only':>13}"
          f"{'render/session':>16}")  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        db = Path(tmp) / "bench.db"
        for game in games:
            sid = record(db, game, args.seconds)
            info = render_video(db, sid, Path(tmp) / f"{game}.mp4", size=(w, h), fps=args.fps)
            replay = replay_only(db, sid)
            encode = encode_only(Path(tmp) / "blank.mp4", info["frames"], (w, h), args.fps)
            ratio = info["wall_s"] / info["duration_s"]
            print(f"{game:<16}{info['frames']:>8}{info['wall_s']:>9.1f}{replay:>13.1f}"
                  f"{encode:>13.1f}{ratio:>16.2f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
