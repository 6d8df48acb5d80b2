"""Whether a path can hold a session database, and whether the file at it is sound,
checked before anything is written to it (nothing here creates or changes a file).
"""

from __future__ import annotations

import os
import sqlite3
import stat
from collections.abc import Callable
from pathlib import Path

from game.store import schema
from game.store.errors import CorruptStoreError, StorePathError, lenient_text, one_line
from game.store.locks import is_busy, readlink
from game.store.schema import SQLITE_MAGIC


def check_file(path: Path) -> bool:
    """Refuse a path that cannot hold a session database; True when the file exists.

    Nothing is created or changed here. A symbolic link is followed, but one
    that points to nothing is refused (SQLite would create its target).
    """
    p = path
    try:
        info = os.stat(p)
    except FileNotFoundError:
        if os.path.islink(p):
            raise StorePathError(
                f"{p}: a symbolic link to nothing ({readlink(p)}); give the database "
                "file itself, or a path where a new one may be created"
            ) from None
        return False
    except NotADirectoryError:
        raise StorePathError(f"{p}: a part of this path is a file, not a folder") from None
    except OSError as exc:  # a name too long, a loop of links, no permission
        raise StorePathError(
            f"{p}: cannot be used as a session database ({exc.strerror or exc})"
        ) from None
    if stat.S_ISDIR(info.st_mode):
        raise StorePathError(
            f"{p}: is a directory, not a session database file; give a file such as sessions.db"
        )
    if not stat.S_ISREG(info.st_mode):  # a FIFO would block the read below, a device never end
        raise CorruptStoreError(
            f"{p}: not a regular file (a FIFO, device or socket), so not a session "
            "database; it was left untouched. Choose another file with --db."
        )
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
        try:
            head = os.read(fd, len(SQLITE_MAGIC))
        finally:
            os.close(fd)
    except OSError as exc:  # e.g. /proc/self/mem: EIO at offset 0
        raise StorePathError(
            f"{p}: cannot read it as a session database ({exc.strerror or exc})"
        ) from None
    if head and head != SQLITE_MAGIC:
        raise CorruptStoreError(
            f"{p}: not a SQLite session database (unknown header); the file was left "
            "untouched. Move it away or choose another file with --db."
        )
    return True


def verify(
    path: Path, conn: sqlite3.Connection, check: str, locked: Callable[[BaseException], Exception]
) -> None:
    """Refuse a damaged file before anything is written to it.

    SQLite's messages name tables and indexes as the file stores them; a
    damaged file may store bytes that are not UTF-8 there, so they are read
    with the bad bytes escaped (``\\xff``), never decoded strictly. ``locked``
    makes the error for a lock held past the busy timeout.
    """
    p = path
    try:
        size = p.stat().st_size
    except OSError:
        size = 0
    if size == 0:
        return  # a new (or empty) file: nothing to check yet
    full = check == "full" or (check == "auto" and size <= schema.FULL_CHECK_MAX_BYTES)
    pragma = "integrity_check" if full else "quick_check"
    conn.text_factory = lenient_text
    try:
        problems = [str(r[0]) for r in conn.execute(f"PRAGMA {pragma}(5)")]
    except sqlite3.OperationalError as exc:
        if is_busy(exc):
            raise locked(exc) from None
        problems = [one_line(exc)]
    except (sqlite3.DatabaseError, UnicodeDecodeError) as exc:
        problems = [one_line(exc)]
    finally:
        conn.text_factory = str
    if problems != ["ok"]:
        found = " ".join(str(problems[0]).split())
        raise CorruptStoreError(
            f"{p}: damaged session database ({pragma}: {found}); the file was left "
            "untouched. Restore it from a backup, or choose another file with --db."
        )
