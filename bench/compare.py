"""Speed-up of the working tree against a git revision, per game, measured in one run.

    python bench/compare.py REV [--seconds S] [--rounds N] [--game NAME ...] [--seed K]

Both trees run the same recorded headless sessions (``bench/headless.py``'s
``run_full``: the game's virtual player, the full session, a temporary
database), each tree in its own long-lived worker process with ``PYTHONPATH``
set to that tree (the revision exported with ``git archive``). Each worker
first runs a short warm-up session of every game (imports, compiled kernels,
caches), then the rounds alternate: per round and game one session of each
tree, back to back, the order swapped every round so that neither side always
runs second. The figure per game is the median over rounds of the per-round
ratio ``µs/tick of REV / µs/tick of the working tree`` (> 1: the working tree
is faster) with its lowest and highest round, in CPU time of the worker (less
disturbed by other processes on a shared machine) and in wall time.

Absolute times differ between machines by 2x and more, and on a loaded machine
from minute to minute: the ratio of two trees measured in the same minutes is
the figure to quote (the speed targets of docs/tunnels.md, docs/mirror-square.md
are in these terms). Figures to read, not a timed test.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from trees import ROOT, TreeError, Worker, exported, resolve  # noqa: E402

GAMES = ("tunnels", "mirror-square", "ring-wire", "emg-trigger")
WARMUP_S = 2.0


def summary(ratios: list[float]) -> str:
    """``median (low..high)`` of per-round ratios."""
    med = statistics.median(ratios)
    return f"{med:5.2f}x ({min(ratios):.2f}..{max(ratios):.2f})"


def dirty(repo: Path) -> bool:
    out = subprocess.run(
        ["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
        capture_output=True,
        text=True,
    )
    return bool(out.stdout.strip())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("rev", help="git revision to compare against (e.g. a commit id)")
    p.add_argument("--seconds", type=float, default=120.0, help="session time per run, s")
    p.add_argument("--rounds", type=int, default=5, help="A/B rounds per game")
    p.add_argument("--game", action="append", help=f"only these games (default: {GAMES})")
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args(argv)
    if args.rounds < 1 or not args.seconds > 0:
        p.error("--rounds must be >= 1 and --seconds > 0")
    games = args.game or list(GAMES)
    try:
        commit = resolve(args.rev)
    except TreeError as exc:
        print(f"compare: {exc}", file=sys.stderr)
        return 2
    here = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    state = f"{here}{' + uncommitted changes' if dirty(ROOT) else ''}"
    print(f"working tree ({state}) against {args.rev} ({commit[:9]}), recorded sessions of")
    print(
        f"{args.seconds:g} s, seed {args.seed}, {args.rounds} rounds, A/B order swapped each round"
    )
    cpu: dict[str, list[float]] = {g: [] for g in games}
    wall: dict[str, list[float]] = {g: [] for g in games}
    us: dict[str, dict[str, list[float]]] = {g: {"new": [], "old": []} for g in games}
    rtf: dict[str, list[float]] = {g: [] for g in games}
    try:
        with (
            exported(commit) as old_tree,
            tempfile.TemporaryDirectory() as tmp,
            Worker(ROOT, "working tree") as new,
            Worker(old_tree, args.rev) as old,
        ):
            n_db = 0

            def run(worker: Worker, game: str, seconds: float) -> dict:
                nonlocal n_db
                n_db += 1
                db = Path(tmp) / f"run{n_db}.db"
                try:
                    return worker.call(
                        op="run", game=game, seconds=seconds, seed=args.seed, db=str(db)
                    )
                finally:
                    for suffix in ("", "-wal", "-shm"):
                        Path(f"{db}{suffix}").unlink(missing_ok=True)

            print("warm-up ...", flush=True)
            for game in games:
                run(new, game, WARMUP_S)
                run(old, game, WARMUP_S)
            for r in range(args.rounds):
                for game in games:
                    pair = (new, old) if r % 2 == 0 else (old, new)
                    res = {w.label: run(w, game, args.seconds) for w in pair}
                    a, b = res[new.label], res[old.label]
                    if a["ticks"] != b["ticks"]:
                        print(f"  note: {game} ran {a['ticks']} ticks here, {b['ticks']} in REV")
                    pa = {k: a[k] / max(a["ticks"], 1) for k in ("cpu", "wall")}
                    pb = {k: b[k] / max(b["ticks"], 1) for k in ("cpu", "wall")}
                    cpu[game].append(pb["cpu"] / pa["cpu"])
                    wall[game].append(pb["wall"] / pa["wall"])
                    us[game]["new"].append(1e6 * pa["cpu"])
                    us[game]["old"].append(1e6 * pb["cpu"])
                    rtf[game].append(a["sim_s"] / a["wall"])
                print(
                    f"round {r + 1}/{args.rounds}: "
                    + ", ".join(f"{g} {cpu[g][-1]:.2f}x" for g in games),
                    flush=True,
                )
    except TreeError as exc:
        print(f"compare: {exc}", file=sys.stderr)
        return 1
    print()
    print(f"speed-up of the working tree over {args.rev} (REV µs/tick / working tree µs/tick),")
    print("median over rounds (lowest..highest round):")
    print(
        f"{'game':<14} {'CPU':>22} {'wall':>22}   "
        f"{'µs/tick CPU (REV -> tree)':>26}  {'x real time':>11}"
    )
    for game in games:
        u_new = statistics.median(us[game]["new"])
        u_old = statistics.median(us[game]["old"])
        print(
            f"{game:<14} {summary(cpu[game]):>22} {summary(wall[game]):>22}   "
            f"{u_old:11.1f} -> {u_new:8.1f}     {statistics.median(rtf[game]):10.1f}x"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
