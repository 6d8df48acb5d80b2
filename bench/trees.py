"""Two source trees side by side: the working tree and a git revision, each in its own process.

Used by ``bench/compare.py`` (speed-up against a revision) and
``bench/same_recording.py`` (the stored rows of a seeded session against a
revision). The revision is exported with ``git archive`` into a temporary
directory (no worktree bookkeeping is left behind); each tree gets one
long-lived worker process with ``PYTHONPATH`` set to that tree, so that its
own ``game``, ``levels``, ``devices`` and ``adaptation`` are imported, and the
worker runs the tree's own ``bench/headless.py:run_full`` (a recorded headless
session with the game's virtual player), whatever shape the session code has
in that tree.

Protocol: one JSON request per line on the worker's stdin, one JSON reply per
line on its stdout (``{"ok": ...}`` or ``{"error": "..."}``); the worker's own
prints go to stderr. This module imports only the standard library, so the
worker starts clean and loads nothing from the tree that launched it.
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve()
ROOT = HERE.parents[1]


class TreeError(RuntimeError):
    """A revision that cannot be exported, or a worker that failed."""


def resolve(rev: str, repo: Path = ROOT) -> str:
    """The full commit id of ``rev`` (a one-line error if git does not know it)."""
    out = subprocess.run(
        ["git", "-C", str(repo), "rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}"],
        capture_output=True,
        text=True,
    )
    if out.returncode != 0 or not out.stdout.strip():
        raise TreeError(f"git does not know the revision {rev!r}")
    return out.stdout.strip()


@contextlib.contextmanager
def exported(rev: str, repo: Path = ROOT) -> Iterator[Path]:
    """A temporary directory holding the files of commit ``rev`` (removed afterwards)."""
    commit = resolve(rev, repo)
    tmp = Path(tempfile.mkdtemp(prefix=f"rev-{commit[:9]}-"))
    try:
        tar_path = tmp / "src.tar"
        with open(tar_path, "wb") as fh:
            done = subprocess.run(
                ["git", "-C", str(repo), "archive", "--format=tar", commit],
                stdout=fh,
                stderr=subprocess.PIPE,
            )
        if done.returncode != 0:
            raise TreeError(f"git archive {commit[:9]} failed: {done.stderr.decode().strip()}")
        tree = tmp / "tree"
        tree.mkdir()
        with tarfile.open(tar_path) as tar:
            tar.extractall(tree, filter="data")
        tar_path.unlink()
        yield tree
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def worker_env(tree: Path) -> dict[str, str]:
    """The environment of a worker for ``tree``: its sources first, one BLAS thread."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(tree)
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env[var] = "1"
    env.setdefault("SDL_VIDEODRIVER", "dummy")
    env.setdefault("SDL_AUDIODRIVER", "dummy")
    env.pop("NUMBA_DISABLE_JIT", None)  # compiled, as sessions run (a Worker's env may say)
    return env


class Worker:
    """A process that runs sessions of one tree on request (see the module doc)."""

    def __init__(self, tree: Path, label: str, env: dict[str, str] | None = None) -> None:
        self.tree = Path(tree)
        self.label = label
        environ = worker_env(self.tree)
        environ.update(env or {})
        self.proc = subprocess.Popen(
            [sys.executable, "-u", str(HERE), "--worker", str(self.tree)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=None,  # the worker's own output (import notices) shows as it comes
            text=True,
            env=environ,
            cwd=str(self.tree),
        )

    def call(self, **request: Any) -> dict[str, Any]:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(json.dumps(request) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise TreeError(f"the {self.label} worker exited (code {self.proc.wait()})")
        reply = json.loads(line)
        if "error" in reply:
            raise TreeError(f"{self.label}: {reply['error']}")
        return reply["ok"]

    def close(self) -> None:
        if self.proc.poll() is None:
            assert self.proc.stdin is not None
            try:
                self.proc.stdin.close()
                self.proc.wait(timeout=30)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait()

    def __enter__(self) -> Worker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- the worker side -----------------------------------------------------------------


class _Stopwatch:
    """Stands in for ``time`` inside the tree's headless module: ``perf_counter()``
    returns CPU time of this process and notes the wall time of the same call, so one
    run gives both clocks around exactly the span that ``run_full`` times."""

    def __init__(self) -> None:
        self.marks: list[tuple[float, float]] = []

    def perf_counter(self) -> float:
        cpu = time.process_time()
        self.marks.append((time.perf_counter(), cpu))
        return cpu

    def __getattr__(self, name: str) -> Any:
        return getattr(time, name)


def _run_with_options(req: dict[str, Any], db: Path | None) -> tuple[float, int]:
    """A recorded session with more of the tree's ``SessionOptions`` than ``run_full``
    takes (``protocol``, ``overrides``, ``player``); (session s, ticks)."""
    try:
        from game.runtime.build import build_session, run_session
        from game.runtime.options import SessionOptions
    except ImportError:  # a tree from before game/ was laid out by concern
        from game.session import SessionOptions, build_session, run_session  # type: ignore
    from levels import base

    opts = dict(req["options"])
    spec = base.get(req["game"])
    opts.setdefault("player", "virtual" if spec.make_player is not None else None)
    options = SessionOptions(
        game=req["game"],
        seed=req["seed"],
        seconds=float(req["seconds"]),
        db=db,
        record=db is not None,
        **opts,
    )
    session = build_session(options)
    summary = run_session(session)
    return float(summary["duration_s"]), session.ticks


def _serve(tree: Path) -> int:
    out = sys.stdout
    sys.stdout = sys.stderr  # anything the tree prints stays off the reply channel
    here = str(HERE.parent)
    sys.path[:] = [p for p in sys.path if p not in ("", here)]
    sys.path.insert(0, str(tree))
    spec = importlib.util.spec_from_file_location("_tree_headless", tree / "bench" / "headless.py")
    if spec is None or spec.loader is None:
        out.write(json.dumps({"error": f"no bench/headless.py in {tree}"}) + "\n")
        return 1
    headless = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(headless)
        import game  # noqa: F401  (where the session code comes from, checked below)

        where = Path(sys.modules["game"].__file__ or "").resolve()
        if tree.resolve() not in where.parents:
            raise RuntimeError(f"game/ was imported from {where.parent}, not from {tree}")
        try:
            from threadpoolctl import threadpool_limits

            threadpool_limits(limits=1)
        except ImportError:
            pass
    except Exception as exc:  # noqa: BLE001 - reported to the parent as one line
        out.write(json.dumps({"error": f"cannot load {tree}: {type(exc).__name__}: {exc}"}) + "\n")
        return 1
    watch = _Stopwatch()
    headless.time = watch
    for line in sys.stdin:
        if not line.strip():
            continue
        req = json.loads(line)
        try:
            if req["op"] != "run":
                raise ValueError(f"unknown request {req['op']!r}")
            db = Path(req["db"]) if req.get("db") else None
            watch.marks.clear()
            w0, c0 = time.perf_counter(), time.process_time()
            if req.get("options"):
                sim_s, ticks = _run_with_options(req, db)
            else:
                _, sim_s, ticks = headless.run_full(
                    req["game"], float(req["seconds"]), db, req["seed"]
                )
            w1, c1 = time.perf_counter(), time.process_time()
            if len(watch.marks) >= 2:
                (w0, c0), (w1, c1) = watch.marks[-2], watch.marks[-1]
            reply = {"wall": w1 - w0, "cpu": c1 - c0, "sim_s": sim_s, "ticks": ticks}
        except Exception as exc:  # noqa: BLE001 - reported to the parent as one line
            reply = {"error": f"{type(exc).__name__}: {exc}"}
        else:
            reply = {"ok": reply}
        out.write(json.dumps(reply) + "\n")
        out.flush()
    return 0


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--worker":
        raise SystemExit(_serve(Path(sys.argv[2])))
    raise SystemExit("bench/trees.py is a helper of bench/compare.py and bench/same_recording.py")
