"""Whether the process that writes a session is still alive (crash recovery).

A ``running`` session records its writer (host token, pid, process start
token); on opening, a store marks the sessions of writers that are gone as
``aborted``.
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import sys
from typing import Any  # Any: JSON-like values and SQLite row values

from game.store import privacy


def _proc_start_token(pid: int) -> str | None:
    """Start time of ``pid`` from /proc (Linux), to tell a reused PID apart."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            stat = fh.read()
    except OSError:
        return None
    fields = stat[stat.rfind(b")") + 2 :].split()
    if fields and fields[0] in (b"Z", b"X"):
        return "zombie"
    return fields[19].decode() if len(fields) > 19 else None


def _host_token() -> str:
    """This installation: a random identifier, created once (:func:`game.store.privacy.install_id`).

    Not the host name, which often carries a person's name, nor a hash of it,
    which a dictionary of host names reverses.
    """
    return "install:" + privacy.install_id()


def legacy_host_token() -> str:
    """The unsalted host-name hash that files before the install identifier hold."""
    digest = hashlib.sha256(socket.gethostname().encode("utf-8", "replace")).hexdigest()
    return "sha256:" + digest[:16]


def writer_identity() -> dict[str, Any]:
    pid = os.getpid()
    return {"host": _host_token(), "pid": pid, "start": _proc_start_token(pid)}


def _pid_alive(pid: int) -> bool:
    if sys.platform == "win32":  # pragma: no cover - exercised on Windows only
        import ctypes

        kernel32 = ctypes.windll.kernel32  # type: ignore[attr-defined]  # only on Windows
        handle = kernel32.OpenProcess(0x1000, False, pid)  # PROCESS_QUERY_LIMITED_INFORMATION
        if not handle:
            return False
        try:
            code = ctypes.c_ulong()
            ok = kernel32.GetExitCodeProcess(handle, ctypes.byref(code))
            return bool(ok) and code.value == 259  # STILL_ACTIVE
        finally:
            kernel32.CloseHandle(handle)
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:
        return False
    return True


def writer_alive(writer_json: str | None) -> bool:
    """True when the process recorded in a session's ``writer`` column still runs here.

    Unknown writers (older files, another host, unreadable JSON) count as gone.
    """
    if not writer_json:
        return False
    try:
        writer = json.loads(writer_json)
        host, pid, start = writer["host"], int(writer["pid"]), writer.get("start")
    except (ValueError, TypeError, KeyError):
        return False
    # older files hold the host-name hash, or before that the plain name
    if host not in (_host_token(), legacy_host_token(), socket.gethostname()) or pid <= 0:
        return False
    # a restarted app may get its old PID back (containers): the start time tells them apart
    if pid != os.getpid() and not _pid_alive(pid):
        return False
    now = _proc_start_token(pid)
    if now == "zombie":
        return False
    return start is None or now is None or now == start
