"""Recorder throughput against a bare ``executemany`` baseline, measured in the same run.

Prints per-call cost of ``SessionRecorder.record`` (buffering only), the cost
per row of the whole recorder (buffering + batched commits, headless
settings), and the same rows inserted by a bare ``executemany`` of
pre-packed tuples into the same table, with ratios; then the latency of one
commit at real-time rates (the stall a frame sees), and the file size per
row with the adaptation state held and changing every tick. Targets: ``record`` about
3 µs or less; the recorder within a small factor of the bare insert.

Run: ``python bench/store.py [ROWS]``.
"""

from __future__ import annotations

import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from adaptation.engine import Performance  # noqa: E402
from adaptation.state import AdaptState  # noqa: E402
from devices.base import Sample  # noqa: E402
from game.store import SessionRecorder, SessionStore  # noqa: E402
from levels.base import StepResult  # noqa: E402


def tick_inputs(n: int) -> list[tuple[float, Sample, AdaptState, StepResult]]:
    """A tunnels-like tick: 2 DOF, 4 channels of 2, error per joint, 3 outputs."""
    adapt = AdaptState((0.5, 1.0), (1.0, 0.8), (0.2, -0.1), ())
    out = []
    for i in range(n):
        t = i / 600
        s = Sample.make(t, [0.1 * i, 0.2], [0.0, 1.0], [0.5, 0.25])
        r = StepResult(
            Performance(error=(0.01, -0.02), signals={"speed": 1.0}),
            outputs={"target": 0.1, "cursor": 0.2, "score": float(i)},
        )
        out.append((t, s, adapt, r))
    return out


def best_of(fn: Callable[[], float], repeats: int = 3) -> float:
    best = float("inf")
    for _ in range(repeats):
        best = min(best, fn())
    return best


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 60_000
    ticks = tick_inputs(n)
    tmp = Path(tempfile.mkdtemp(prefix="bench-store-"))
    runs = iter(range(1000))

    def session() -> tuple[SessionStore, int]:
        store = SessionStore(tmp / f"run{next(runs)}.db")
        return store, store.start_session("B01", "bench", "sim", "training", 1, {})

    def record_only() -> float:
        store, sid = session()
        rec = SessionRecorder(store, sid, max_rows=10**9, max_interval_s=1e9)
        t0 = time.perf_counter()
        for tick in ticks:
            rec.record(*tick)
        dt = time.perf_counter() - t0
        rows = list(rec._samples)  # reused by the baseline below
        rec.close()
        store.close()
        record_only.rows = rows  # type: ignore[attr-defined]
        record_only.sql = rec._insert_sample  # type: ignore[attr-defined]
        return dt

    def recorder_full() -> float:
        store, sid = session()
        rec = SessionRecorder(store, sid)  # defaults: 0.05 s / 2000 rows
        t0 = time.perf_counter()
        for tick in ticks:
            rec.record(*tick)
        rec.flush()
        dt = time.perf_counter() - t0
        rec.close()
        store.close()
        return dt

    def bare_executemany() -> float:
        store, sid = session()
        conn = store.conn
        rows = record_only.rows  # type: ignore[attr-defined]
        sql = record_only.sql  # type: ignore[attr-defined]
        assert sid == 1  # each run has its own file, so the captured rows fit
        t0 = time.perf_counter()
        for k in range(0, len(rows), 2000):
            conn.execute("BEGIN IMMEDIATE")
            conn.executemany(sql, rows[k : k + 2000])
            conn.execute("COMMIT")
        dt = time.perf_counter() - t0
        store.close()
        return dt

    def realtime_flushes() -> list[float]:
        """Commit latency at real-time rates: 30-row batches (600 Hz, 0.05 s), WAL checkpoints
        included; this is the stall a frame sees when its tick triggers a commit."""
        store, sid = session()
        rec = SessionRecorder(store, sid, max_rows=30, max_interval_s=1e9)
        lat = []
        for k in range(0, len(ticks), 30):
            for tick in ticks[k : k + 29]:
                rec.record(*tick)
            t0 = time.perf_counter()
            for tick in ticks[k + 29 : k + 30]:
                rec.record(*tick)  # the 30th row commits
            lat.append(time.perf_counter() - t0)
        rec.close()
        store.close()
        return sorted(lat)

    def bytes_per_row(changing_adapt: bool) -> float:
        """File size per recorded row (after a checkpoint), the adaptation state held
        (most ticks of a real session) or changing on every tick (the worst case)."""
        store, sid = session()
        rec = SessionRecorder(store, sid)
        for i, (t, s, adapt, r) in enumerate(ticks):
            if changing_adapt:
                adapt = AdaptState((0.5, i * 1e-6), (1.0, 0.8), (0.2, -0.1), ())
            rec.record(t, s, adapt, r)
        rec.close()
        store.conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        path = store.path
        store.close()
        return path.stat().st_size / n

    full_s = best_of(recorder_full)  # first: the rows kept by record_only slow the GC
    rec_s = best_of(record_only)
    base_s = best_of(bare_executemany)
    us = 1e6 / n
    print(f"rows per run: {n}")
    print(f"record() only:              {rec_s * us:6.2f} us/call")
    print(f"recorder (record + commit): {full_s * us:6.2f} us/row  {n / full_s:10.0f} rows/s")
    print(f"bare executemany baseline:  {base_s * us:6.2f} us/row  {n / base_s:10.0f} rows/s")
    print(f"ratio recorder / baseline:  {full_s / base_s:6.2f}")
    print(f"share of a 25 us tick (600 Hz at 60x real time): {full_s * us / 25:.0%}")
    held, changing = bytes_per_row(False), bytes_per_row(True)
    print(
        f"file size: {held:.0f} B/row with the adaptation state held, {changing:.0f} B/row "
        f"with it changing every tick (ratio {held / changing:.2f}); "
        f"15 min at 300 Hz: {held * 270_000 / 1e6:.0f} MB / {changing * 270_000 / 1e6:.0f} MB"
    )
    lat = realtime_flushes()
    med, p99, worst = (lat[int(q * (len(lat) - 1))] * 1e3 for q in (0.5, 0.99, 1.0))
    print(
        f"real-time commit (30 rows): median {med:.3f} ms, p99 {p99:.3f} ms, max {worst:.3f} ms "
        f"over {len(lat)} commits; frame budget 16.7 ms"
    )


if __name__ == "__main__":
    main()
