"""Does the working tree record the same sessions as a git revision? Row by row, byte by byte.

    python bench/same_recording.py REV [--seconds S] [--game NAME ...] [--seed K]
        [--protocol P] [--set NAME=VALUE ...] [--player SPEC] [--no-jit]

Records one seeded headless session per game with the working tree and with
``REV`` (each in its own process with ``PYTHONPATH`` set to its tree, as
``bench/compare.py`` runs them), then compares every stored row of the two
databases: the session row (seed, config, score, duration, metrics), the sample
layouts, every sample row and sample batch (the packed bytes as stored), every
event and parameter change, the subject state. Columns that hold wall-clock
times (``*_at``) or the writing process (``writer``) are left out. Prints the
first differences per table and exits 1 if any game differs: a change of
numbers must be intended and said so in its commit. ``--no-jit`` runs the
working tree's compiled kernels as plain Python: the same rows show that the
results do not depend on the JIT. ``--values``: for a game that differs, the
recordings decoded (by the working tree's reader) and compared value by value:
per sample segment and named output the largest difference and the rows that
differ, and the session's score and metrics side by side (what a commit that
changes numbers reports).
"""

from __future__ import annotations

import argparse
import math
import sqlite3
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from trees import ROOT, TreeError, Worker, exported, resolve  # noqa: E402

GAMES = ("tunnels", "mirror-square", "ring-wire", "emg-trigger")
#: tables compared, each ordered by its key
TABLES = {
    "sessions": "id",
    "layouts": "session_id, id",
    "samples": "session_id, seq",
    "sample_batches": "session_id, seq, part",
    "events": "session_id, seq",
    "param_changes": "session_id, seq",
    "subject_state": "subject_id, key",
}
SHOW = 3  # differences printed per table


def _columns(con: sqlite3.Connection, table: str) -> list[str]:
    cols = [r[1] for r in con.execute(f"PRAGMA table_info({table})")]
    return [c for c in cols if not c.endswith("_at") and c != "writer"]


def _tables(con: sqlite3.Connection) -> set[str]:
    return {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}


def _same(a: object, b: object) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b and type(a) is type(b)


def compare_dbs(new: Path, old: Path) -> list[str]:
    """Differences between the stored rows of two session databases (empty: the same)."""
    out: list[str] = []
    a = sqlite3.connect(f"file:{new}?mode=ro", uri=True)
    b = sqlite3.connect(f"file:{old}?mode=ro", uri=True)
    try:
        ta, tb = _tables(a), _tables(b)
        for table, key in TABLES.items():
            if table not in ta and table not in tb:
                continue
            if (table in ta) != (table in tb):
                out.append(f"{table}: only in {'the working tree' if table in ta else 'REV'}")
                continue
            cols_a, cols_b = _columns(a, table), _columns(b, table)
            if cols_a != cols_b:
                out.append(f"{table}: columns differ: {cols_a} vs {cols_b}")
                continue
            sel = f"SELECT {', '.join(cols_a)} FROM {table} ORDER BY {key}"
            rows_a = a.execute(sel).fetchall()
            rows_b = b.execute(sel).fetchall()
            if len(rows_a) != len(rows_b):
                out.append(f"{table}: {len(rows_a)} rows here, {len(rows_b)} in REV")
            shown = 0
            for i, (ra, rb) in enumerate(zip(rows_a, rows_b, strict=False)):
                bad = [c for c, x, y in zip(cols_a, ra, rb, strict=True) if not _same(x, y)]
                if bad:
                    if shown < SHOW:
                        diffs = "; ".join(
                            f"{c}: {_short(ra[cols_a.index(c)])} vs {_short(rb[cols_a.index(c)])}"
                            for c in bad
                        )
                        out.append(f"{table} row {i}: {diffs}")
                    shown += 1
            if shown > SHOW:
                out.append(f"{table}: {shown - SHOW} more rows differ")
    finally:
        a.close()
        b.close()
    return out


def value_diffs(new: Path, old: Path) -> list[str]:
    """How the recorded numbers of two one-session databases differ: per segment or
    named output, the largest absolute difference and the rows that differ; then
    score, duration and metrics that differ."""
    if sys.path[0] != str(ROOT):  # the tree's packages before bench/'s own scripts
        sys.path.insert(0, str(ROOT))
    from game.store.db import StoreTables  # the working tree's reader (same format)

    out: list[str] = []
    a, b = StoreTables(new, read_only=True), StoreTables(old, read_only=True)
    try:
        sa, sb = a.list_sessions()[0]["id"], b.list_sessions()[0]["id"]
        worst: dict[str, tuple[float, int]] = {}

        def note(name: str, x: object, y: object) -> None:
            if x == y or (x != x and y != y):  # noqa: PLR0124  (equal, or both NaN)
                return
            try:
                d = abs(float(x) - float(y))  # type: ignore[arg-type]
            except (TypeError, ValueError):  # a number on one side only
                d = math.inf
            m, k = worst.get(name, (0.0, 0))
            worst[name] = (max(m, d if d == d else math.inf), k + 1)

        rows = 0
        for ra, rb in zip(a.iter_records(sa), b.iter_records(sb), strict=False):
            rows += 1
            if ra.sample is not None and rb.sample is not None:
                for seg in ("position", "velocity", "force"):
                    for i, (x, y) in enumerate(
                        zip(
                            getattr(ra.sample, seg).tolist(),
                            getattr(rb.sample, seg).tolist(),
                            strict=False,
                        )
                    ):
                        note(f"sample.{seg}[{i}]", x, y)
            for i, (x, y) in enumerate(zip(ra.error, rb.error, strict=False)):
                note(f"error[{i}]", x, y)
            for k in ra.outputs.keys() | rb.outputs.keys():
                note(f"outputs.{k}", ra.outputs.get(k, math.nan), rb.outputs.get(k, math.nan))
            for c in ("difficulty", "transparency", "assistance", "damping"):
                for i, (x, y) in enumerate(
                    zip(getattr(ra.adapt, c), getattr(rb.adapt, c), strict=False)
                ):
                    note(f"adapt.{c}[{i}]", x, y)
            note("trial_outcome", ra.trial_outcome, rb.trial_outcome)
        for name, (m, k) in sorted(worst.items(), key=lambda kv: -kv[1][0]):
            out.append(f"{name}: up to {m:.3g} apart, {k} of {rows} rows")
        ma, mb = a.get_session(sa), b.get_session(sb)
        for key in ("score", "duration_s"):
            if ma[key] != mb[key]:
                out.append(f"session {key}: {ma[key]!r} here, {mb[key]!r} in REV")
        xa, xb = ma.get("metrics") or {}, mb.get("metrics") or {}
        for key in sorted(xa.keys() | xb.keys()):
            if xa.get(key) != xb.get(key):
                out.append(f"metrics.{key}: {xa.get(key)!r} here, {xb.get(key)!r} in REV")
    finally:
        a.close()
        b.close()
    return out


def _short(v: object) -> str:
    s = v.hex() if isinstance(v, bytes) else repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("rev", help="git revision to compare against")
    p.add_argument("--seconds", type=float, default=60.0, help="session time per game, s")
    p.add_argument("--game", action="append", help=f"only these games (default: {GAMES})")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--protocol", help="session protocol (e.g. evaluation)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a game setting, as main.py's --set (e.g. condition=fixed)",
    )
    p.add_argument("--player", help="player spec, as main.py's --player (default: virtual)")
    p.add_argument(
        "--no-jit",
        action="store_true",
        help="run the working tree with NUMBA_DISABLE_JIT=1 (its kernels as plain Python)",
    )
    p.add_argument(
        "--values",
        action="store_true",
        help="for a game that differs: how far apart its recorded numbers are",
    )
    args = p.parse_args(argv)
    games = args.game or list(GAMES)
    jit_env = {"NUMBA_DISABLE_JIT": "1"} if args.no_jit else None
    options: dict[str, object] = {}
    if args.protocol:
        options["protocol"] = args.protocol
    if args.player:
        options["player"] = args.player
    if args.set:
        bad = [kv for kv in args.set if "=" not in kv]
        if bad:
            p.error(f"--set needs NAME=VALUE, got {bad[0]!r}")
        options["overrides"] = dict(kv.split("=", 1) for kv in args.set)
    what = ", ".join(f"{k}={v}" for k, v in options.items())
    try:
        commit = resolve(args.rev)
        with (
            exported(commit) as old_tree,
            tempfile.TemporaryDirectory() as tmp,
            Worker(ROOT, "working tree", jit_env) as new,
            Worker(old_tree, args.rev) as old,
        ):
            differ = 0
            for game in games:
                dbs = {}
                for side, worker in (("new", new), ("old", old)):
                    db = Path(tmp) / f"{game}-{side}.db"
                    worker.call(
                        op="run",
                        game=game,
                        seconds=args.seconds,
                        seed=args.seed,
                        db=str(db),
                        options=options,
                    )
                    dbs[side] = db
                diffs = compare_dbs(dbs["new"], dbs["old"])
                if diffs:
                    differ += 1
                    print(
                        f"{game}: DIFFERS from {args.rev} ({args.seconds:g} s, seed {args.seed}"
                        f"{', ' + what if what else ''})"
                    )
                    for d in diffs:
                        print(f"  {d}")
                    if args.values:
                        print("  values:")
                        for d in value_diffs(dbs["new"], dbs["old"]):
                            print(f"    {d}")
                else:
                    with sqlite3.connect(dbs["new"]) as con:
                        n = con.execute("SELECT COUNT(*) FROM samples").fetchone()[0]
                    print(
                        f"{game}: same rows as {args.rev} ({n} samples, {args.seconds:g} s, "
                        f"seed {args.seed}{', ' + what if what else ''})"
                    )
    except TreeError as exc:
        print(f"same_recording: {exc}", file=sys.stderr)
        return 2
    return 1 if differ else 0


if __name__ == "__main__":
    raise SystemExit(main())
