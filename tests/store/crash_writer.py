"""Writer subprocess for the crash test: records ticks until it is killed.

Usage: ``python crash_writer.py DB_PATH MAX_ROWS``. Prints ``ready SESSION_ID``
once the session exists, then ``committed ROWS COMMITS`` after every commit.
It stops by itself after 120 s so an orphan never runs for long.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the project root
sys.path.insert(0, str(Path(__file__).resolve().parent))

from storetest_helpers import tick_row  # noqa: E402

from game.store import SessionRecorder, SessionStore  # noqa: E402


def main() -> int:
    db, max_rows = Path(sys.argv[1]), int(sys.argv[2])
    store = SessionStore(db)
    sid = store.start_session("S01", "crash-test", "sim", "training", 7, {"max_rows": max_rows})
    rec = SessionRecorder(store, sid, max_rows=max_rows, max_interval_s=0.05)
    print(f"ready {sid}", flush=True)
    deadline = time.monotonic() + 120.0
    commits = 0
    i = 0
    while time.monotonic() < deadline:
        rec.record(*tick_row(i))
        if i % 97 == 0:
            rec.event(i * (1 / 600), "coin", {"i": i})
        i += 1
        if rec.commits != commits:
            commits = rec.commits
            print(f"committed {rec.rows_committed} {commits}", flush=True)
    rec.close("complete")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
