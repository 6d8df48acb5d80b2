"""Crash test: kill -9 a writer mid-session, then check the file and its contents."""

from __future__ import annotations

import json
import os
import selectors
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from storetest_helpers import check_tick

from game import store as store_mod
from game.store import SessionStore
from game.store.liveness import writer_alive

WRITER = Path(__file__).with_name("crash_writer.py")
ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")


class Writer:
    """The crash writer subprocess and its stdout reports."""

    def __init__(self, db: Path, max_rows: int, *mode: str) -> None:
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        self.proc = subprocess.Popen(
            [sys.executable, str(WRITER), str(db), str(max_rows), *mode],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            cwd=ROOT,
            env=env,
            text=True,
        )
        self.sel = selectors.DefaultSelector()
        assert self.proc.stdout is not None
        self.sel.register(self.proc.stdout, selectors.EVENT_READ)
        self.session_id = -1
        self.rows = 0
        self.commits = 0

    def _line(self, timeout: float = 60.0) -> str:
        # a guard against a hung child, not a timing assertion
        assert self.proc.stdout is not None
        if not self.sel.select(timeout):
            self.kill()
            pytest.fail("crash writer printed nothing for 60 s")
        line = self.proc.stdout.readline()
        if not line:
            err = self.proc.stderr.read() if self.proc.stderr else ""
            pytest.fail(f"crash writer exited early: {err}")
        return line

    def wait_ready(self) -> int:
        word, sid = self._line().split()
        assert word == "ready"
        self.session_id = int(sid)
        return self.session_id

    def wait_commits(self, n: int) -> None:
        while self.commits < n:
            word, rows, commits = self._line().split()
            assert word == "committed"
            self.rows, self.commits = int(rows), int(commits)

    def wait_for(self, word: str) -> None:
        while True:
            line = self._line().split()
            if line[0] == word:
                return
            assert line[0] == "committed"
            self.rows, self.commits = int(line[1]), int(line[2])

    def kill(self) -> None:
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait()  # reap it, so its PID is really gone
        self.sel.close()
        for stream in (self.proc.stdout, self.proc.stderr):
            if stream is not None:
                stream.close()


def verify_after_kill(db: Path, sid: int, reported_rows: int) -> int:
    # 1. the raw file, before any recovery writes to it
    raw = sqlite3.connect(db)
    try:
        assert raw.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
        n, first, last = raw.execute(
            "SELECT count(*), min(seq), max(seq) FROM samples WHERE session_id=?", (sid,)
        ).fetchone()
        status, n_samples = raw.execute(
            "SELECT status, n_samples FROM sessions WHERE id=?", (sid,)
        ).fetchone()
        ev_n, ev_last = raw.execute(
            "SELECT count(*), max(seq) FROM events WHERE session_id=?", (sid,)
        ).fetchone()
    finally:
        raw.close()
    assert status == "running"
    assert n >= reported_rows > 0, "a reported commit is missing"
    assert (first, last) == (0, n - 1), "committed samples must be a gap-free prefix"
    assert n_samples == n, "session bookkeeping and samples commit together"
    assert ev_n == 0 or ev_last == ev_n - 1

    # 2. the store: recovery marks the session aborted, every row reads back exactly
    store = SessionStore(db)
    try:
        assert store.recovered == [sid]
        info = store.get_session(sid)
        assert info["status"] == "aborted"
        assert info["ended_at"] is not None
        records = store.read_records(sid)
        assert len(records) == n
        for i in (0, 1, n // 2, n - 2, n - 1):
            check_tick(records[i], i)
        assert info["duration_s"] == records[-1].t
        events = store.read_events(sid)
        assert events[-1].kind == "aborted"
        coins = [e for e in events if e.kind == "coin"]
        assert [e.data["i"] for e in coins] == list(range(0, 97 * len(coins), 97))
        assert all(e.data["i"] < n for e in coins)  # an event never outruns its tick
        assert store.integrity_check() == ["ok"]
    finally:
        store.close()
    # 3. a second open finds nothing more to recover
    with SessionStore(db) as again:
        assert again.recovered == []
        assert again.get_session(sid)["status"] == "aborted"
    return n


@pytest.mark.parametrize("max_rows", [25, 400])
def test_kill_9_mid_session_keeps_committed_batches(tmp_path: Path, max_rows: int) -> None:
    db = tmp_path / "sessions.db"
    w = Writer(db, max_rows)
    sid = w.wait_ready()
    w.wait_commits(12)
    w.kill()
    assert w.proc.returncode == -signal.SIGKILL
    n = verify_after_kill(db, sid, w.rows)
    assert n >= w.commits  # every reported batch held at least one row


def test_kill_9_inside_a_transaction_loses_only_that_batch(tmp_path: Path) -> None:
    db = tmp_path / "sessions.db"
    w = Writer(db, 50, "stall")
    sid = w.wait_ready()
    w.wait_for("mid")  # the writer now sits inside a big, half-written INSERT
    wal = db.with_name(db.name + "-wal")
    # the uncommitted half batch has spilled into the WAL (3 committed batches are ~30 kB)
    assert wal.stat().st_size > 200_000
    w.kill()
    assert w.commits == 3
    n = verify_after_kill(db, sid, w.rows)
    assert n == w.rows  # exactly the committed batches, nothing of the torn one


def test_live_writer_is_not_aborted_by_another_process(tmp_path: Path) -> None:
    db = tmp_path / "sessions.db"
    w = Writer(db, 50)
    sid = w.wait_ready()
    w.wait_commits(3)
    try:
        with SessionStore(db) as reader:  # e.g. the menu listing sessions meanwhile
            assert reader.recovered == []
            info = reader.get_session(sid)
            assert info["status"] == "running"
            assert info["n_samples"] >= w.rows
    finally:
        w.kill()
    verify_after_kill(db, sid, w.rows)


def test_unreaped_writer_counts_as_gone(tmp_path: Path) -> None:
    """A killed writer that is still a zombie must not keep its session 'running'."""
    if not Path("/proc/self/stat").exists():
        pytest.skip("needs /proc to see zombies")
    db = tmp_path / "sessions.db"
    w = Writer(db, 50)
    sid = w.wait_ready()
    w.wait_commits(2)
    os.kill(w.proc.pid, signal.SIGKILL)
    for _ in range(200):  # until the kernel has made it a zombie
        state = Path(f"/proc/{w.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        if state == "Z":
            break
        time.sleep(0.01)
    try:
        with SessionStore(db) as store:
            assert store.recovered == [sid]
    finally:
        w.kill()


def test_writer_liveness_rules() -> None:
    me = store_mod.liveness.writer_identity()
    assert writer_alive(json.dumps(me))
    assert not writer_alive(json.dumps({**me, "host": me["host"] + "-elsewhere"}))
    # the machine is a random install identifier, not its name or a hash of it
    assert me["host"].startswith("install:") and socket.gethostname() not in me["host"]
    assert me["host"] != store_mod.liveness.legacy_host_token()
    assert writer_alive(json.dumps({**me, "host": store_mod.liveness.legacy_host_token()}))  # older
    assert writer_alive(json.dumps({**me, "host": socket.gethostname()}))  # oldest files
    assert not writer_alive(json.dumps({**me, "pid": 0}))
    assert not writer_alive("not json") and not writer_alive(None) and not writer_alive("{}")
    if me["start"] is not None:
        # the same PID after a restart (e.g. PID 1 in a container) is another process
        assert not writer_alive(json.dumps({**me, "start": str(int(me["start"]) + 1)}))
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    assert not writer_alive(json.dumps({"host": me["host"], "pid": child.pid, "start": None}))
