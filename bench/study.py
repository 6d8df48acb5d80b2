"""Study runner: overhead against a plain loop, scaling over workers, the cost of recording.

    python bench/study.py                          # 4 subjects x 3 sessions x 2 min (tunnels)
    python bench/study.py --subjects 8 --minutes 5 --repeats 1

Prints, from one run (every figure a ratio of times measured in it):
- the plain loop: the same subjects' sessions one after another in this
  process with ``game.study.runner.run_subject`` (the baseline), unrecorded as
  a study runs them, and recorded (``--record full``);
- the runner with 1 worker and with 2 (a LocalCluster each): wall time, the
  speed-up of 2 workers over 1 and the scaling efficiency (speed-up / 2;
  target >= 0.9), with and without the cluster's start and stop;
- the runner's overhead per subject against the plain loop (target <= 3 %),
  from the 1-worker run with the cluster's start-up apart, in wall time and
  in CPU time (this process's and its worker processes', from getrusage):
  on a machine other people load, the CPU time is the figure to read, since
  a wall time there measures the others' work as much as this one's. The
  start-up is a cluster's start and stop with one warm-up task per worker
  (a 1 s session: imports and compiled kernels, paid once per process).

The configurations run in ABBA order (``--repeats`` rounds, the second
reversed) and each figure is the median of its runs, so that a load that
changes during the run weighs on every configuration alike. Figures to read,
not timed tests.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import resource  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import tomllib  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from game.study.runner import (  # noqa: E402
    STUDY_DASK_CONFIG,
    StudyDB,
    SubjectTask,
    _dask_env,
    _local_cluster,
    execute,
    plan_tasks,
    run_subject,
)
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
    ap.add_argument("--subjects", type=int, default=4)
    ap.add_argument("--minutes", type=float, default=2.0)
    ap.add_argument("--repeats", type=int, default=2, help="ABBA rounds (1: one pass)")
    args = ap.parse_args()
    spec = parse_spec(tomllib.loads(SPEC.format(n=args.subjects, m=args.minutes)), "bench")
    tasks = plan_tasks(spec, args.subjects, 1.0)
    session_s = args.subjects * 3 * args.minutes * 60.0
    print(
        f"study bench: {args.subjects} subjects x 3 sessions x {args.minutes:g} min of tunnels "
        f"({session_s / 60:.0f} session-minutes), {os.cpu_count()} cores, "
        f"load average {os.getloadavg()[0]:.1f} at the start"
    )
    import dask
    from dask.distributed import Client

    os.environ.update(_dask_env())  # as the runner sets it for its workers
    _warm_up(tasks[0])  # the plain loop's one-off costs, like a worker's, are not a subject's

    rows_seen: dict[str, list[list[dict[str, object]]]] = {}
    cpu: dict[str, list[float]] = {}

    def cpu_now() -> float:
        """CPU s of this process and of its finished (joined) worker processes."""
        own = resource.getrusage(resource.RUSAGE_SELF)
        kids = resource.getrusage(resource.RUSAGE_CHILDREN)
        return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime

    def plain(recorded: bool) -> Callable[[], float]:
        def run() -> float:
            with tempfile.TemporaryDirectory() as tmp:
                todo: list[SubjectTask] = (
                    plan_tasks(spec, args.subjects, 1.0, recordings=Path(tmp))
                    if recorded
                    else tasks
                )
                c0, t0 = cpu_now(), time.perf_counter()
                out = [run_subject(t) for t in todo]
                wall = time.perf_counter() - t0
                name = "plain, recorded" if recorded else "plain"
                cpu.setdefault(name, []).append(cpu_now() - c0)
            rows_seen[name] = out
            return wall

        return run

    def runner(workers: int) -> Callable[[], float]:
        def run() -> float:
            with tempfile.TemporaryDirectory() as tmp:
                db = StudyDB(
                    Path(tmp) / "s.sqlite", spec_key(spec, args.subjects, 1.0), resume=False
                )
                try:
                    c0, t0 = cpu_now(), time.perf_counter()
                    results = execute(tasks, db, workers=workers, scheduler=None, progress=None)
                    wall = time.perf_counter() - t0
                    cpu.setdefault(f"runner {workers}", []).append(cpu_now() - c0)
                finally:
                    db.close()
            rows_seen[f"runner {workers}"] = [results[t.key] for t in tasks]
            return wall

        return run

    def startup(workers: int) -> Callable[[], float]:
        def run() -> float:  # what a cluster costs to start and stop, apart from the work
            c0, t0 = cpu_now(), time.perf_counter()
            with (
                dask.config.set(STUDY_DASK_CONFIG),
                _local_cluster(workers) as cluster,
                Client(cluster) as client,
            ):
                # one warm-up per worker: what a subject's first session imports
                futures = [
                    client.submit(_warm_up, tasks[0], key=f"warm-{i}", pure=False)
                    for i in range(workers)
                ]
                client.gather(futures)
            wall = time.perf_counter() - t0
            cpu.setdefault(f"start-up {workers}", []).append(cpu_now() - c0)
            return wall

        return run

    configs: dict[str, Callable[[], float]] = {
        "plain": plain(False),
        "plain, recorded": plain(True),
        "start-up 1": startup(1),
        "start-up 2": startup(2),
        "runner 1": runner(1),
        "runner 2": runner(2),
    }
    order = list(configs)
    times: dict[str, list[float]] = {k: [] for k in configs}
    for r in range(max(1, args.repeats)):
        for name in order if r % 2 == 0 else order[::-1]:
            times[name].append(configs[name]())
    t = {k: statistics.median(v) for k, v in times.items()}
    same = all(rows == rows_seen["plain"] for rows in rows_seen.values())

    def line(name: str) -> str:
        runs = ", ".join(f"{v:.1f}" for v in times[name])
        return f"  {name:17s} {t[name]:7.1f} s  ({runs})   {session_s / t[name]:6.1f}x real time"

    print(line("plain") + "   <- baseline")
    print(line("plain, recorded"))
    print(line("runner 1"))
    print(line("runner 2"))
    print(f"  cluster start and stop alone: {t['start-up 1']:.1f} s (1 worker), "
          f"{t['start-up 2']:.1f} s (2)")  # fmt: skip
    print(f"  every configuration gave the same rows: {same}")
    print(
        f"  recording every session costs {t['plain, recorded'] / t['plain']:.3f}x "
        "the study's own (unrecorded) sessions"
    )
    speedup = t["runner 1"] / t["runner 2"]
    work = {w: t[f"runner {w}"] - t[f"start-up {w}"] for w in (1, 2)}
    print(
        f"  scaling 1 -> 2 workers: speed-up {speedup:.2f}, efficiency {speedup / 2:.2f}; "
        f"without the start-up {work[1] / work[2] / 2:.2f} (target >= 0.9)"
    )
    over = (work[1] - t["plain"]) / t["plain"]
    print(
        f"  runner overhead against the plain loop (1 worker, start-up apart): "
        f"{100 * over:+.1f} % wall ({(work[1] - t['plain']) / args.subjects:+.2f} s per "
        f"subject); with the start-up {100 * (t['runner 1'] - t['plain']) / t['plain']:+.1f} %"
    )
    c = {k: statistics.median(v) for k, v in cpu.items()}
    print(
        f"  CPU time: plain {c['plain']:.1f} s, runner 1 worker {c['runner 1']:.1f} s, "
        f"2 workers {c['runner 2']:.1f} s, start-up {c['start-up 1']:.1f} s (1), "
        f"{c['start-up 2']:.1f} s (2)"
    )
    for w in (1, 2):
        extra = c[f"runner {w}"] - c[f"start-up {w}"] - c["plain"]
        print(
            f"  runner overhead in CPU time, {w} worker{'s' if w > 1 else ''}, start-up apart: "
            f"{100 * extra / c['plain']:+.1f} % ({extra / args.subjects:+.2f} s per subject; "
            f"target <= 3 %); with the start-up "
            f"{100 * (c[f'runner {w}'] - c['plain']) / c['plain']:+.1f} %"
        )


def _warm_up(task: SubjectTask) -> None:
    """A 1 s session: what a process pays once (imports, compiled kernels), not per subject."""
    (label, protocol, _, pins), *_ = task.visits
    run_subject(dataclasses.replace(task, visits=((label, protocol, 1.0, pins),), gaps_h=(0.0,)))


if __name__ == "__main__":
    main()
