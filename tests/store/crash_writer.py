"""Writer subprocess for the crash test: records ticks until it is killed.

Usage: ``python crash_writer.py DB_PATH MAX_ROWS [stall]``. Prints ``ready
SESSION_ID`` once the session exists, then ``committed ROWS COMMITS`` after
every commit. With ``stall``, after three commits it builds one big batch,
shrinks SQLite's page cache so the uncommitted pages spill into the WAL file,
and stops inside that transaction (printing ``mid``) to be killed there. It
stops by itself after 120 s so an orphan never runs for long.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the project root
sys.path.insert(0, str(Path(__file__).resolve().parent))

from storetest_helpers import tick_row  # noqa: E402

from game.store import SessionRecorder, SessionStore  # noqa: E402


def arm_stall(store: SessionStore, rec: SessionRecorder) -> None:
    conn = store.conn
    conn.execute("PRAGMA cache_size = 4")  # pages: uncommitted data must go to the WAL
    rec.max_rows, rec.max_interval_s = 5000, 1e9
    calls = 0

    def progress() -> int:
        nonlocal calls
        if conn.in_transaction:
            calls += 1
            if calls == 100:  # about halfway through the 5000-row INSERT
                print("mid", flush=True)
                time.sleep(120)
        return 0

    conn.set_progress_handler(progress, 1000)


def main() -> int:
    db, max_rows = Path(sys.argv[1]), int(sys.argv[2])
    stall = len(sys.argv) > 3 and sys.argv[3] == "stall"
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
            if stall and commits == 3:
                arm_stall(store, rec)
    rec.close("complete")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
