"""The store's errors: each names the file or the value refused."""

from __future__ import annotations


class StoreError(Exception):
    """The session database cannot be used; the message names the file."""


class CorruptStoreError(StoreError):
    """The file is not a session database (or is damaged). It is never overwritten."""


class StorePathError(StoreError):
    """The path given cannot hold a session database: a directory, a symbolic link to
    nothing, a file that cannot be read (``/proc/self/mem``), a name too long for the
    system, or no database at all where one must already exist (a command that only
    reads). A bad argument: nothing was created or changed."""


class StoreLockedError(StoreError):
    """Another process held the database's write lock for longer than the store waits;
    the message says who, when that can be found out. Nothing was written."""


class SchemaVersionError(StoreError):
    """The file was written by a newer program version. It is left untouched."""


class FreeTextRefused(ValueError):
    """Free text typed by a person was not stored: the privacy setting does not allow it."""


class SubjectIdError(StoreError, ValueError):
    """A subject ID is not a pseudonymous code."""


def lenient_text(raw: bytes) -> str:
    """Text read from a file that may be damaged: bytes that are not UTF-8 escaped."""
    return raw.decode("utf-8", "backslashreplace")


def one_line(exc: BaseException) -> str:
    """``exc``'s message on one line. SQLite's message about a damaged file may hold
    bytes that are not UTF-8 (a table name as the file stores it): Python then raises
    UnicodeDecodeError in its place, whose ``object`` is the message's bytes."""
    if isinstance(exc, UnicodeDecodeError) and isinstance(exc.object, bytes | bytearray):
        text = bytes(exc.object).decode("utf-8", "backslashreplace")
    else:
        text = str(exc)
    return " ".join(text.split())
