"""Who holds the session database's lock: the processes with the file open, and
the sessions they record, for the one-line message a blocked writer gets.

The holders are read from ``/proc/locks`` (Linux); elsewhere the message names no process.
"""

from __future__ import annotations

import json
import os
import sqlite3
from pathlib import Path

from game.store.liveness import writer_alive


def is_busy(exc: sqlite3.Error) -> bool:
    """Whether ``exc`` is SQLite's "another connection holds the lock" (BUSY or LOCKED)."""
    code = getattr(exc, "sqlite_errorcode", None)
    if isinstance(code, int):
        return code & 0xFF in (sqlite3.SQLITE_BUSY, sqlite3.SQLITE_LOCKED)
    text = str(exc).lower()
    return "locked" in text or "busy" in text


def readlink(path: Path) -> str:
    try:
        return os.readlink(path)
    except OSError:
        return "?"


def lock_holders(path: str | os.PathLike[str]) -> list[int]:
    """Process ids holding a write lock on the database ``path`` (Linux: ``/proc/locks``).

    SQLite takes POSIX advisory locks: in WAL mode a writer holds byte 120 of the
    ``-shm`` file (``WAL_WRITE_LOCK``); in rollback mode a writer holds a write
    lock on the database file itself. This process is left out. Empty where
    ``/proc/locks`` cannot be read (other systems) or shows no such lock.
    """
    inodes: dict[int, str] = {}
    for name, what in ((os.fspath(path), "db"), (f"{os.fspath(path)}-shm", "shm")):
        try:
            inodes[os.stat(name).st_ino] = what
        except OSError:
            continue
    try:
        with open("/proc/locks", encoding="ascii", errors="replace") as fh:
            lines = fh.read().splitlines()
    except OSError:
        return []
    me = os.getpid()
    found: list[int] = []
    for line in lines:
        parts = line.split()
        if len(parts) < 8 or parts[1] == "->" or parts[3] != "WRITE":
            continue  # a waiter's entry, or a read (shared) lock
        try:
            pid = int(parts[4])
            inode = int(parts[5].rsplit(":", 1)[1])
            start = int(parts[6])
        except (ValueError, IndexError):
            continue
        kind = inodes.get(inode)
        if kind is None or pid in (me, -1) or pid in found:
            continue
        if kind == "shm" and start != 120:
            continue  # a reader's or checkpointer's slot, not the write lock
        found.append(pid)
    return found


def _process_name(pid: int) -> str | None:
    try:
        with open(f"/proc/{pid}/comm", encoding="utf-8", errors="replace") as fh:
            return fh.read().strip() or None
    except OSError:
        return None


def _recording_sessions(path: Path) -> dict[int, int]:
    """pid -> id of the ``running`` sessions whose writer process is alive (read-only,
    without waiting; empty when the file cannot be read now)."""
    try:
        uri = path.resolve().as_uri() + "?mode=ro"
        conn = sqlite3.connect(uri, uri=True, timeout=0.0, isolation_level=None)
    except (sqlite3.Error, OSError):
        return {}
    try:
        rows = conn.execute("SELECT id, writer FROM sessions WHERE status='running'").fetchall()
    except (sqlite3.Error, UnicodeDecodeError):
        return {}
    finally:
        conn.close()
    out: dict[int, int] = {}
    for sid, writer in rows:
        if not writer_alive(writer):
            continue
        try:
            out[int(json.loads(writer)["pid"])] = int(sid)
        except (ValueError, TypeError, KeyError):
            continue
    return out


def describe_lock_holders(path: Path, conn: sqlite3.Connection | None = None) -> str:
    """Who holds the write lock of the database ``path``, in words (for a one-line error):
    the process ids with their names (:func:`lock_holders`), and the session each one
    records when it is a session of this program (its ``writer`` column)."""
    del conn  # a fresh read-only connection sees the sessions the holder has committed
    sessions = _recording_sessions(path)
    holders = lock_holders(path)
    parts: list[str] = []
    for pid in holders:
        name = _process_name(pid)
        what = f"process {pid}" + (f" ({name})" if name else "")
        if pid in sessions:
            what += f", recording session {sessions[pid]}"
        parts.append(what)
    if not parts and sessions:  # no /proc/locks here: the sessions being recorded
        parts = [f"process {pid}, recording session {sid}" for pid, sid in sessions.items()]
    if not parts:
        return "a process this program cannot name: another program, or another machine"
    return "; ".join(parts)
