"""Study runner: scaling over workers and overhead against a plain loop.

    python bench/study.py                       # 8 subjects x 3 sessions x 5 min (tunnels)
    python bench/study.py --subjects 4 --minutes 1

Prints, from one run:
- the plain loop: the same subjects' sessions run one after another in this
  process with ``game.study.runner.run_subject`` (the baseline);
- the runner with 1 worker and with 2 (a LocalCluster each): wall time,
  speed-up over 1 worker and efficiency (speed-up / workers, target >= 0.8);
- the runner's overhead per subject against the plain loop (target <= 5 %),
  from the 1-worker run (cluster start-up included and shown apart).

Figures to read, not timed tests.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import tomllib  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from game.study.runner import StudyDB, execute, plan_tasks, run_subject  # noqa: E402
from game.study.spec import parse_spec, spec_key  # noqa: E402

SPEC = """
[study]
name = "bench"
game = "tunnels"
seed = 11
[cohort]
n_per_group = {n}
skill = {{ kind = "uniform", a = 0.2, b = 0.6 }}
[[groups]]
name = "all"
[[schedule]]
label = "s1"
minutes = {m}
day = 1
time = "09:00"
[[schedule]]
label = "s2"
minutes = {m}
day = 1
time = "14:00"
[[schedule]]
label = "s3"
minutes = {m}
day = 2
time = "09:00"
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subjects", type=int, default=8)
    ap.add_argument("--minutes", type=float, default=5.0)
    args = ap.parse_args()
    spec = parse_spec(tomllib.loads(SPEC.format(n=args.subjects, m=args.minutes)), "bench")
    tasks = plan_tasks(spec, args.subjects, 1.0)
    session_s = args.subjects * 3 * args.minutes * 60.0
    print(
        f"study bench: {args.subjects} subjects x 3 sessions x {args.minutes:g} min of tunnels "
        f"({session_s / 60:.0f} session-minutes), {os.cpu_count()} cores"
    )

    t0 = time.perf_counter()
    plain_rows = [run_subject(t) for t in tasks]
    plain = time.perf_counter() - t0
    print(f"  plain loop (baseline)  {plain:7.1f} s   {session_s / plain:6.1f}x real time")

    startup = {}
    from dask.distributed import Client, LocalCluster

    for workers in (1, 2):  # what a cluster costs to start and stop, apart from the work
        t0 = time.perf_counter()
        with LocalCluster(
            n_workers=workers, threads_per_worker=1, host="127.0.0.1", dashboard_address=None
        ) as cluster, Client(cluster):
            pass
        startup[workers] = time.perf_counter() - t0
    walls = {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            db = StudyDB(Path(tmp) / "s.sqlite", spec_key(spec, args.subjects, 1.0), resume=False)
            try:
                t0 = time.perf_counter()
                results = execute(tasks, db, workers=workers, scheduler=None, progress=None)
                walls[workers] = time.perf_counter() - t0
            finally:
                db.close()
        same = [results[t.key] for t in tasks] == plain_rows
        print(
            f"  runner, {workers} worker{'s' if workers > 1 else ' '} {walls[workers]:7.1f} s   "
            f"{session_s / walls[workers]:6.1f}x real time   rows identical to the loop: {same}"
            f"   (cluster start and stop alone {startup[workers]:.1f} s)"
        )
    speedup = walls[1] / walls[2]
    work = {w: walls[w] - startup[w] for w in walls}
    print(
        f"  speed-up 2 vs 1 workers {speedup:.2f}, efficiency {speedup / 2:.2f}; "
        f"without the start-up {work[1] / work[2] / 2:.2f} (target >= 0.8)"
    )
    over = (work[1] - plain) / plain
    print(
        f"  runner overhead per subject (1 worker, start-up apart): {100 * over:+.1f} % "
        f"({(work[1] - plain) / args.subjects:+.2f} s per subject; target <= 5 %); "
        f"start-up {startup[1]:.1f} s per study"
    )


if __name__ == "__main__":
    main()
