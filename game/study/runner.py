"""Run an in-silico study: virtual subjects through a schedule of sessions, on Dask.

One task per subject, since a subject's sessions run in order and its state
(learned skill, the laws' per-subject state) carries over between them. Every
subject's seed comes from the study seed through ``SeedSequence`` with the
spawn key (group, subject), so results are identical whatever the worker
count or the order the subjects finish in. Every finished subject is written
at once to the study's SQLite file; ``--resume`` skips those.

A subject's sessions are not drawn and not recorded: each keeps only what the
study needs (its summary and metrics, the subject's learned state and the
laws' per-subject state, which carry over to its next session). With
``record="full"`` every session is recorded too, tick by tick, in one session
store per subject under ``OUT/recordings/`` (a local cluster, or workers that
share that folder).

Under ``--duration-scale`` the sessions are shorter, but the rests between
them are the design's: forgetting in the virtual subjects is a fraction of
what was learned per hour of rest (levels/human/learning.py, H5), so the
design's rests take the same fraction of a shorter session's learning as
the full design's would, whereas scaled rests (a day's gap as 2.4 h at 0.1)
would remove most of the overnight forgetting the design has.
"""

from __future__ import annotations

import json
import math
import os
import sqlite3
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO  # Any: metrics and rows (JSON)

import numpy as np

from game.study.outcomes import flat_metric
from game.study.spec import StudySpec, StudySpecError, spec_key

STUDY_DB = "study.sqlite"
SUBJECT_PREFIX = "V"


@dataclass(frozen=True)
class SubjectTask:
    """Everything a worker needs to run one subject (plain data, picklable)."""

    group: str
    group_index: int
    index: int
    seed: int
    game: str
    params: dict[str, str]
    player: dict[str, str]
    pins: dict[str, tuple[float, ...] | str]
    #: (label, protocol, seconds, the session's own pins or None for the group's)
    visits: tuple[tuple[str, str, float, dict[str, tuple[float, ...] | str] | None], ...]
    gaps_h: tuple[float, ...]
    outcomes: tuple[str, ...]
    #: a folder for every session's recording (``record="full"``); None: not recorded
    recordings: str | None = None

    @property
    def key(self) -> str:
        return f"{self.group}/{self.index:04d}"


def subject_seed(study_seed: int, group_index: int, index: int) -> int:
    """Seed of subject ``index`` of group ``group_index`` (SeedSequence spawn key)."""
    ss = np.random.SeedSequence(int(study_seed), spawn_key=(group_index, index))
    return int(ss.generate_state(1, dtype=np.uint64)[0] >> 1)


RECORD_MODES = ("study", "full")


def plan_tasks(
    spec: StudySpec,
    n_per_group: int,
    duration_scale: float,
    *,
    recordings: Path | None = None,
) -> list[SubjectTask]:
    """The subjects of a study, group by group, with their drawn parameters.

    Each session lasts :meth:`Visit.seconds` under ``duration_scale``; the rests
    between sessions are the design's (the module docstring says why).
    ``recordings``: a folder for full recordings, or None.
    """
    if not (0.0 < duration_scale <= 1.0):
        raise StudySpecError(f"--duration-scale {duration_scale!r} is not in (0, 1]")
    if not (1 <= n_per_group <= 10_000):
        raise StudySpecError(f"--subjects {n_per_group!r} is not in [1, 10000]")
    tasks = []
    gaps = tuple(spec.gaps_h())
    visits = tuple(
        (v.label, v.protocol, v.seconds(duration_scale), None if v.pins is None else dict(v.pins))
        for v in spec.schedule
    )
    for gi, group in enumerate(spec.groups):
        merged = dict(spec.cohort.params)
        merged.update(group.cohort.params)
        for i in range(n_per_group):
            seed = subject_seed(spec.seed, gi, i)
            rng = np.random.default_rng(seed)
            drawn = {k: merged[k].draw(rng) for k in sorted(merged)}
            player = {**spec.player, **group.player, **{k: f"{v:.12g}" for k, v in drawn.items()}}
            tasks.append(
                SubjectTask(
                    group=group.name,
                    group_index=gi,
                    index=i,
                    seed=seed,
                    game=spec.game,
                    params={**spec.params, **group.params},
                    player=player,
                    pins=dict(group.pins),
                    visits=visits,
                    gaps_h=gaps,
                    outcomes=spec.session_outcomes,
                    recordings=None if recordings is None else str(recordings),
                )
            )
    return tasks


def resolve_pins(
    game: str, params: Mapping[str, str], pins: Mapping[str, tuple[float, ...] | str]
) -> dict[str, tuple[float, ...]]:
    """Pins with ``"initial"`` replaced by the channel's value at session start
    (``"free"``, a session's release of a group's pin, is left out)."""
    from levels import base as levels_base
    from levels.params import apply_overrides

    spec = levels_base.get(game)
    specs = spec.channel_specs(apply_overrides(spec.default_config(), dict(params)))
    return {
        ch: tuple(specs.get(ch).initial) if isinstance(v, str) else tuple(v)
        for ch, v in pins.items()
        if v != "free"
    }


def session_pins(
    protocol: str,
    group_pins: Mapping[str, tuple[float, ...] | str],
    own: Mapping[str, tuple[float, ...] | str] | None,
) -> dict[str, tuple[float, ...] | str]:
    """What one session holds: the group's pins in training sessions (evaluations are
    the same for every group), and a session's own pins over them, whatever its protocol."""
    held = dict(group_pins) if protocol == "training" else {}
    if own is not None:
        held.update(own)
    return {ch: v for ch, v in held.items() if v != "free"}


def _pin_script(path: Path, pins: Mapping[str, tuple[float, ...]], seconds: float) -> Path:
    lines = [f"end = {seconds!r}", ""]
    for ch, vals in pins.items():
        lines += ["[[action]]", "t = 0.0", f'pin = "{ch}"']
        lines.append(f"values = {list(vals)!r}" if len(vals) > 1 else f"value = {vals[0]!r}")
        lines.append("")
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def run_subject(task: SubjectTask) -> list[dict[str, Any]]:
    """Run one subject's whole schedule headless; one row per session.

    Runs in a worker process: BLAS is limited to one thread, the subject's
    sessions share a private session store in a temporary folder (its
    learned state and the laws' per-subject state carry over), and nothing is
    left behind; no session is drawn, and none is recorded unless
    ``task.recordings`` names a folder for them.
    """
    from threadpoolctl import threadpool_limits

    from game.runtime.build import run_headless
    from game.runtime.options import SessionOptions
    from game.store import SessionStore

    rows: list[dict[str, Any]] = []
    subject = f"{SUBJECT_PREFIX}{task.group_index:02d}{task.index:04d}"
    seeds = np.random.SeedSequence(task.seed).spawn(len(task.visits))
    with threadpool_limits(1), tempfile.TemporaryDirectory(prefix="study-") as tmp:
        if task.recordings is not None:
            folder = Path(task.recordings)
            folder.mkdir(parents=True, exist_ok=True)
            db = folder / f"{subject}.sqlite"
            for old in folder.glob(f"{subject}.sqlite*"):  # a subject run again starts afresh
                old.unlink()
        else:
            db = Path(tmp) / "sessions.sqlite"
        store = SessionStore(db)
        try:
            store.add_subject(subject)
        finally:
            store.close()
        for n, ((label, protocol, seconds, own_pins), gap) in enumerate(
            zip(task.visits, task.gaps_h, strict=True)
        ):
            player = dict(task.player)
            player["rest_h"] = f"{gap:.9g}"
            script = None
            held = session_pins(protocol, task.pins, own_pins)
            pins = resolve_pins(task.game, task.params, held) if held else {}
            if pins:
                script = _pin_script(Path(tmp) / f"pins{n}.toml", pins, seconds)
            options = SessionOptions(
                game=task.game,
                subject=subject,
                protocol=protocol,
                seed=int(seeds[n].generate_state(1, dtype=np.uint64)[0] >> 1),
                db=db,
                overrides=dict(task.params),
                player="virtual:" + ",".join(f"{k}={v}" for k, v in sorted(player.items())),
                seconds=seconds,
                script=script,
                record=task.recordings is not None,
            )
            summary = run_headless(options)
            metrics = summary.get("metrics", {})
            row: dict[str, Any] = {
                "group": task.group,
                "subject": task.index,
                "subject_seed": task.seed,
                "session": n + 1,
                "label": label,
                "protocol": protocol,
                "rest_h": gap,
                "duration_s": float(summary.get("duration_s", 0.0)),
                "status": summary.get("status"),
                "score": float(summary.get("score", math.nan)),
            }
            for name in task.outcomes:
                if name != "score":
                    row[name] = flat_metric(metrics, name)
            row["latent_skill"] = _latent_skill(db, subject, task.game)
            row["metrics_json"] = json.dumps(metrics, sort_keys=True, allow_nan=True)
            rows.append(row)
    return rows


def _latent_skill(db: Path, subject: str, game: str) -> float:
    """The virtual subject's own skill after a session (only a simulation can know it)."""
    from game.store import SessionStore

    store = SessionStore(db)
    try:
        state = store.get_subject_state(subject, f"player/{game}", None)
    finally:
        store.close()
    value = state.get("current_skill") if isinstance(state, dict) else None
    return float(value) if isinstance(value, int | float) else math.nan


class StudyDB:
    """The study's SQLite file: finished subjects, committed one by one (resume)."""

    def __init__(self, path: Path, key: str, *, resume: bool) -> None:
        existed = path.exists()
        if existed and not resume:
            raise StudySpecError(
                f"{path.name} already holds a study; pass --resume to continue it "
                "or choose another --out"
            )
        self.path = path
        self.con = sqlite3.connect(path, timeout=30.0)
        self.con.execute("PRAGMA journal_mode=WAL")
        self.con.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
        self.con.execute(
            "CREATE TABLE IF NOT EXISTS subjects (key TEXT PRIMARY KEY, rows TEXT NOT NULL)"
        )
        found = self.con.execute("SELECT value FROM meta WHERE key='spec'").fetchone()
        if found is None:
            with self.con:
                self.con.execute("INSERT INTO meta VALUES ('spec', ?)", (key,))
        elif found[0] != key:
            self.con.close()
            raise StudySpecError(
                f"{path.name} was started with another spec or other --subjects/"
                "--duration-scale; resume needs the same ones"
            )

    def runs(self) -> list[dict[str, Any]]:
        """Every run into this file: workers, scheduler, subjects run, wall time (s)."""
        found = self.con.execute("SELECT value FROM meta WHERE key='runs'").fetchone()
        return list(json.loads(found[0])) if found else []

    def add_run(self, run: Mapping[str, Any]) -> None:
        with self.con:
            self.con.execute(
                "INSERT OR REPLACE INTO meta VALUES ('runs', ?)",
                (json.dumps([*self.runs(), dict(run)]),),
            )

    def done(self) -> dict[str, list[dict[str, Any]]]:
        return {k: json.loads(r) for k, r in self.con.execute("SELECT key, rows FROM subjects")}

    def save(self, key: str, rows: list[dict[str, Any]]) -> None:
        with self.con:
            self.con.execute(
                "INSERT OR REPLACE INTO subjects VALUES (?, ?)", (key, json.dumps(rows))
            )

    def close(self) -> None:
        self.con.close()


class Progress:
    """One status line: subjects done of total, elapsed and estimated time left."""

    def __init__(self, total: int, done: int, stream: TextIO | None = None) -> None:
        self.total, self.done, self.start_done = total, done, done
        self.t0 = time.perf_counter()
        self.stream = stream if stream is not None else sys.stderr

    def text(self, now: float | None = None) -> str:
        elapsed = (time.perf_counter() if now is None else now) - self.t0
        ran = self.done - self.start_done
        left = (self.total - self.done) * elapsed / ran if ran else math.nan
        width = 24
        filled = int(width * self.done / self.total) if self.total else width
        eta = "?" if math.isnan(left) else _duration(left)
        return (
            f"[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} subjects, "
            f"{_duration(elapsed)} elapsed, ~{eta} left"
        )

    def step(self) -> None:
        self.done += 1
        self.show()

    def show(self) -> None:
        end = "\n" if self.done >= self.total else "\r"
        print(self.text(), end=end, file=self.stream, flush=True)


def _duration(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s"


#: Dask's own periodic work, slowed down for a study's local cluster: a subject is one
#: task of minutes, and nobody watches a dashboard. The worker's statistical profiler
#: (a thread walking the running task's stack every 10 ms) is off; the event loops'
#: tick, the system and memory monitors run every second or five instead of every
#: 20 ms, 500 ms and 100 ms. In the environment too, so the worker processes get them.
STUDY_DASK_CONFIG: dict[str, Any] = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}


def _dask_env() -> dict[str, str]:
    """:data:`STUDY_DASK_CONFIG` as ``DASK_...`` environment variables."""
    out = {}
    for key, value in STUDY_DASK_CONFIG.items():
        name = "DASK_" + key.upper().replace(".", "__").replace("-", "_")
        out[name] = str(value)
    return out


def _blas_env() -> dict[str, str]:
    return {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}


def execute(
    tasks: list[SubjectTask],
    db: StudyDB,
    *,
    workers: int | None,
    scheduler: str | None,
    progress: Progress | None,
    runner: Callable[[SubjectTask], list[dict[str, Any]]] = run_subject,
) -> dict[str, list[dict[str, Any]]]:
    """Run the tasks not yet in ``db`` on Dask; return every subject's rows by key."""
    results = db.done()
    # subject by subject across the groups, so that a study stopped part way has every
    # group about equally far (the results do not depend on the order)
    todo = sorted(
        (t for t in tasks if t.key not in results), key=lambda t: (t.index, t.group_index)
    )
    if not todo:
        return results
    from dask.distributed import Client, as_completed

    t0 = time.perf_counter()
    os.environ.update(_blas_env())  # inherited by the worker processes
    cluster = None
    if scheduler is None:
        import dask

        os.environ.update(_dask_env())
        n = workers or os.cpu_count() or 1
        with dask.config.set(STUDY_DASK_CONFIG):
            cluster = _local_cluster(n)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    n_workers = len(client.scheduler_info().get("workers", {})) or (workers or 0)
    ran = 0
    try:
        futures = {client.submit(runner, t, key=f"subject-{t.key}", pure=False): t for t in todo}
        for fut in as_completed(futures):
            task = futures[fut]
            rows = fut.result()
            db.save(task.key, rows)
            results[task.key] = rows
            ran += 1
            if progress is not None:
                progress.step()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
        db.add_run(
            {
                "workers": n_workers,
                "scheduler": "local" if scheduler is None else "remote",
                "subjects": ran,
                "wall_s": round(time.perf_counter() - t0, 3),
                "cores": os.cpu_count(),
            }
        )
    return results


def _local_cluster(n: int) -> Any:
    """A LocalCluster of ``n`` worker processes, one thread each, on loopback, no dashboard."""
    from dask.distributed import LocalCluster

    return LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        # None would still bind the HTTP server to 8787 (and warn when that is taken):
        # an ephemeral loopback port, and no dashboard on it
        dashboard_address="127.0.0.1:0",
        scheduler_kwargs={"dashboard": False},
        silence_logs=40,
    )


def ordered_rows(
    tasks: Iterable[SubjectTask], results: Mapping[str, list[dict[str, Any]]]
) -> list[dict[str, Any]]:
    """Every session row in plan order (group, subject, session): the CSV's order."""
    return [row for t in tasks for row in results[t.key]]


def run_study(
    spec: StudySpec,
    out: Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    n_per_group: int | None = None,
    duration_scale: float = 1.0,
    show_progress: bool = True,
    record: str = "study",
    report_only: bool = False,
    runner: Callable[[SubjectTask], list[dict[str, Any]]] = run_subject,
) -> dict[str, Any]:
    """Run (or resume) a study into ``out``; write the CSV, figures, report and results.json.

    ``record``: ``"study"`` keeps what the study needs; ``"full"`` records every
    session too, in ``out/recordings/`` (one session store per subject).
    ``report_only``: run nothing; write the outputs from the subjects ``out``
    holds so far (a study stopped part way: the report says how many).
    """
    from game.study.report import write_outputs

    if record not in RECORD_MODES:
        raise StudySpecError(f"--record {record!r}: choose {', '.join(RECORD_MODES)}")
    n = spec.n_per_group if n_per_group is None else int(n_per_group)
    recordings = (out / "recordings").resolve() if record == "full" else None
    tasks = plan_tasks(spec, n, duration_scale, recordings=recordings)
    if report_only and not (out / STUDY_DB).is_file():
        raise StudySpecError(f"--report-only: {out.name} holds no study ({STUDY_DB})")
    out.mkdir(parents=True, exist_ok=True)
    key = spec_key(spec, n, duration_scale)
    db = StudyDB(out / STUDY_DB, key, resume=resume or report_only)
    try:
        if report_only:
            results = db.done()
        else:
            progress = None
            if show_progress:
                progress = Progress(len(tasks), len(db.done()))
                progress.show()
            results = execute(
                tasks, db, workers=workers, scheduler=scheduler, progress=progress, runner=runner
            )
        runs = db.runs()
    finally:
        db.close()
    finished = [t for t in tasks if t.key in results]
    if not finished:
        raise StudySpecError(f"{out.name}: no subject has finished yet; nothing to report")
    rows = ordered_rows(finished, results)
    return write_outputs(
        spec,
        rows,
        out,
        n_per_group=n,
        duration_scale=duration_scale,
        runs=runs,
        subjects_planned=len(tasks),
    )
