"""The session database's tables: opening a file safely, subjects, sessions, presets,
notes, plans, and reading recordings back.

:class:`StoreTables` opens (or creates) the file, migrates its schema to
:data:`~game.store.schema.SCHEMA_VERSION` and marks sessions whose writer process
is gone as ``aborted``. What builds on it (the recorder, CSV export, digests)
uses only its public methods; :class:`game.store.SessionStore` puts them together.
Every table and CSV column is documented in ``docs/data-format.md``.

Durability: WAL with ``synchronous=NORMAL``. A committed batch survives the
writer being killed (``kill -9``); after a power cut the last few batches may
be lost but the file stays consistent.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import logging
import os
import sqlite3
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Self  # Any: JSON-like values and SQLite row values

from adaptation.engine import ParamChange
from adaptation.state import AdaptState
from devices.base import Sample
from devices.replay import Recording
from game.store import privacy, schema
from game.store.errors import (
    CorruptStoreError,
    SchemaVersionError,
    StoreError,
    StoreLockedError,
    StorePathError,
    lenient_text,
    one_line,
)
from game.store.liveness import writer_alive, writer_identity
from game.store.locks import describe_lock_holders, is_busy
from game.store.opening import check_file, verify
from game.store.records import (
    INSERT_CHANGE,
    INSERT_EVENT,
    INSERT_LAYOUT,
    SAMPLE_COLUMNS,
    Layout,
    Record,
    RecordedEvent,
    decode_batch,
    dumps,
    nan_if_none,
    parse_json,
    row_decoder,
)
from game.store.schema import APP_NAME, PAGE_SIZE, migrate
from game.store.subjects import validate_subject_id

log = logging.getLogger(__name__)

DB_ENV = "MOTORTRAIN_DB"
#: how long a write waits for another process's write lock before it gives up, s
BUSY_TIMEOUT_S = 5.0


def default_db_path() -> Path:
    """``$MOTORTRAIN_DB`` if set, else ``sessions.db`` in the per-user data directory."""
    env = os.environ.get(DB_ENV)
    if env:
        return Path(env).expanduser()
    import platformdirs

    return Path(platformdirs.user_data_path(APP_NAME, appauthor=False)) / "sessions.db"


def recording_loader(db: str | os.PathLike[str] | None = None) -> Callable[[int], Recording]:
    """``session_id -> Recording`` read from the store at ``db`` (default the per-user file).

    For the device registry's replay (``DeviceContext.load_recording``): the
    store is opened per call and closed again. Raises FileNotFoundError when
    there is no database and KeyError for an unknown session.
    """

    def load(session_id: int) -> Recording:
        path = Path(db) if db is not None else default_db_path()
        if not path.is_file():
            raise FileNotFoundError(f"no session database at {path}")
        store = StoreTables(path, read_only=None)  # a replay only reads
        try:
            return store.load_recording(session_id)
        finally:
            store.close()

    return load


def _writable(path: Path) -> bool:
    """Whether the file and its directory (for the WAL and -shm files) can be written."""
    return os.access(path, os.W_OK) and os.access(path.parent, os.W_OK | os.X_OK)


def _utc_now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds")


_SESSION_COLUMNS = (
    "id",
    "subject_id",
    "game",
    "device",
    "protocol",
    "seed",
    "config",
    "started_at",
    "ended_at",
    "status",
    "score",
    "duration_s",
    "metrics",
    "n_samples",
    "last_commit_at",
)


class StoreTables:
    """One SQLite session database (see ``docs/data-format.md``).

    Opening creates the file (and its directory) if needed, refuses files that
    are not session databases or come from a newer schema (both untouched),
    migrates older schemas, and marks ``running`` sessions whose writer process
    has gone as ``aborted`` (see :meth:`recover`).

    Before anything is written, an existing file is checked: the full
    ``PRAGMA integrity_check`` for files up to :data:`~game.store.schema.FULL_CHECK_MAX_BYTES`,
    ``PRAGMA quick_check`` above (``check="full"`` forces the full check). A
    damaged file raises :class:`CorruptStoreError` and is left byte for byte
    as it was.

    Args:
        path: the database file.
        busy_timeout_s: how long a write waits for another process's lock, s
            (default :data:`BUSY_TIMEOUT_S`).
        now: wall-clock timestamp source (ISO 8601 UTC strings), for tests.
        read_only: open without writing anything (no WAL set-up, migration or
            crash recovery; writes raise :class:`StoreError`). ``None``: read-only
            exactly when the existing file or its directory is not writable
            (mode 0444, a read-only directory or medium). A missing file is
            never created read-only.
        check: ``"auto"`` (above), ``"full"`` or ``"quick"``.
        keep_free_text: store free text a person typed into a script or a session
            (a script's pause reasons); off by default (:mod:`game.store.privacy`).
            The caller decides, e.g. from the user setting ``app.store_free_text``.
        keep_notes: store the therapist's session notes (on by default: the notes
            stay in this database and leave it only when an export asks for them,
            :mod:`game.store.therapy`). The caller decides, e.g. from the user
            setting ``app.store_notes``.
        create: create the file when it does not exist (the default, for
            commands that record); False refuses a missing file with
            :class:`StorePathError` and creates nothing, not even its folder
            (commands that only read).

    Raises:
        StorePathError: the path cannot hold a database (a directory, a symbolic
            link to nothing, an unreadable file, a name too long), or there is none
            and ``create`` is False or ``read_only`` True.
        CorruptStoreError: a damaged file or not a session database (untouched).
        StoreLockedError: another process held the write lock longer than
            ``busy_timeout_s`` (default :data:`BUSY_TIMEOUT_S`); the message names
            it when it can be found (:func:`lock_holders`).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        busy_timeout_s: float | None = None,
        now: Callable[[], str] = _utc_now,
        read_only: bool | None = False,
        check: str = "auto",
        keep_free_text: bool = False,
        keep_notes: bool = True,
        create: bool = True,
    ) -> None:
        self.path = Path(path)
        #: whether free text typed by a person is stored (see ``keep_free_text``)
        self.keep_free_text = bool(keep_free_text)
        #: whether the therapist's session notes are stored (see ``keep_notes``)
        self.keep_notes = bool(keep_notes)
        self._now = now
        if busy_timeout_s is None:
            busy_timeout_s = BUSY_TIMEOUT_S
        self.busy_timeout_ms = max(0, int(busy_timeout_s * 1000))
        self._conn: sqlite3.Connection | None = None
        if check not in ("auto", "full", "quick"):
            raise ValueError(f"check must be 'auto', 'full' or 'quick', got {check!r}")
        exists = check_file(self.path)
        if not exists and (read_only or not create):
            raise StorePathError(
                f"{self.path}: no session database at this path (nothing was created)"
            )
        if read_only is None:
            read_only = exists and not _writable(self.path)
        elif not read_only and exists and not _writable(self.path):
            raise StoreError(
                f"{self.path}: cannot be written here (a read-only file, folder or medium); "
                "this command writes to the database"
            )
        #: True when the file was opened without write access (see ``read_only``)
        self.read_only = bool(read_only)
        #: True when even SQLite's read-only WAL access failed and the file was
        #: opened as immutable (rows still in a ``-wal`` file are then not seen)
        self.immutable = False
        if not self.read_only:
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise StoreError(f"{self.path}: cannot create its directory: {exc}") from exc
        if exists:
            # check on a read-only connection of its own, before any other: closing a
            # writable one would fold a leftover -wal file into the damaged file (a
            # checkpoint), and an ordinary read-only one creates -wal and -shm files
            self._probe(busy_timeout_s, check)
        conn = self._connect(busy_timeout_s, self.read_only)
        try:
            self._open(conn)
        except BaseException:
            conn.close()
            raise
        self._conn = conn
        #: sessions this open marked aborted (see :meth:`recover`)
        self.recovered: list[int] = []
        if self.read_only:
            return
        try:
            self.recovered = self.recover()
        except sqlite3.OperationalError as exc:
            # another process holds the write lock for long: recover on a later open
            log.warning("%s: crash recovery postponed: %s", self.path, exc)
        except BaseException:
            self.close()
            raise

    # -- opening -----------------------------------------------------------
    def _connect(self, busy_timeout_s: float, read_only: bool) -> sqlite3.Connection:
        p = self.path
        try:
            if not read_only:
                return sqlite3.connect(str(p), timeout=busy_timeout_s, isolation_level=None)
            uri = p.resolve().as_uri() + "?mode=ro"
            conn = sqlite3.connect(uri, uri=True, timeout=busy_timeout_s, isolation_level=None)
            try:
                conn.execute("PRAGMA user_version").fetchone()
                return conn
            except sqlite3.OperationalError as exc:
                if is_busy(exc):
                    conn.close()
                    raise self._locked(exc) from None
                # a WAL file whose -shm cannot be created here (read-only directory)
                conn.close()
            except sqlite3.DatabaseError:
                return conn  # not a database or damaged: _open says so
            self.immutable = self.read_only
            uri += "&immutable=1"
            return sqlite3.connect(uri, uri=True, timeout=busy_timeout_s, isolation_level=None)
        except sqlite3.Error as exc:
            raise StoreError(f"{p}: cannot open session database: {one_line(exc)}") from exc

    def _probe(self, busy_timeout_s: float, check: str) -> None:
        """Check an existing file on a read-only connection that changes nothing beside it.

        Without a ``-wal`` file (no process has the file open for writing, and
        none was left by a crash) the file is opened ``immutable``: SQLite then
        creates no ``-wal`` or ``-shm`` file beside it, which an ordinary
        read-only connection does, even beside a damaged file. With one, the
        check must see the rows it holds: read-only, falling back to immutable
        where the ``-shm`` file cannot be made (a read-only folder).
        """
        p = self.path
        uri = p.resolve().as_uri() + "?mode=ro"
        sidecars = any(os.path.lexists(f"{p}{tail}") for tail in ("-wal", "-journal"))
        try:
            if not sidecars:
                conn = sqlite3.connect(uri + "&immutable=1", uri=True, isolation_level=None)
            else:
                conn = sqlite3.connect(uri, uri=True, timeout=busy_timeout_s, isolation_level=None)
                try:
                    conn.execute("PRAGMA user_version").fetchone()
                except sqlite3.OperationalError as exc:
                    conn.close()
                    if is_busy(exc):
                        raise self._locked(exc) from None
                    conn = sqlite3.connect(uri + "&immutable=1", uri=True, isolation_level=None)
                except (sqlite3.DatabaseError, UnicodeDecodeError):
                    pass  # damaged: the check below says so
        except sqlite3.Error as exc:
            raise StoreError(f"{p}: cannot open session database: {one_line(exc)}") from exc
        try:
            verify(self.path, conn, check, self._locked)
        finally:
            conn.close()

    def _open(self, conn: sqlite3.Connection) -> None:
        p = self.path
        try:
            conn.text_factory = lenient_text  # names in a damaged schema may not be UTF-8
            try:
                version = conn.execute("PRAGMA user_version").fetchone()[0]
                tables = {
                    r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")
                }
            finally:
                conn.text_factory = str
        except sqlite3.OperationalError as exc:
            if is_busy(exc):
                raise self._locked(exc) from None
            raise StoreError(f"{p}: cannot read session database: {one_line(exc)}") from exc
        except (sqlite3.DatabaseError, UnicodeDecodeError) as exc:
            raise CorruptStoreError(
                f"{p}: damaged or not a session database ({one_line(exc)}); the file was "
                "left untouched. Move it away or choose another file with --db."
            ) from exc
        if version > schema.SCHEMA_VERSION:
            raise SchemaVersionError(
                f"{p}: written by a newer version of {APP_NAME} (schema {version}; this "
                f"version reads up to {schema.SCHEMA_VERSION}). Upgrade {APP_NAME} to open it; "
                "the file was left untouched."
            )
        if version == 0 and tables - {"sqlite_sequence"}:
            raise CorruptStoreError(
                f"{p}: a SQLite database but not a {APP_NAME} session store (tables: "
                f"{', '.join(sorted(tables))}); the file was left untouched."
            )
        if version > 0 and not tables >= schema.OUR_TABLES:
            raise CorruptStoreError(
                f"{p}: schema {version} but tables are missing "
                f"({', '.join(sorted(schema.OUR_TABLES - tables))}); the file was left untouched."
            )
        if self.read_only:
            if any(schema.MIGRATIONS[version:]):
                raise StoreError(
                    f"{p}: schema {version} must be upgraded to {schema.SCHEMA_VERSION}, which "
                    "needs write access; open it once where it can be written"
                )
            self.schema_version = version
            return
        try:
            if version == 0 and not tables:
                # a new file: 8 KiB pages keep a tick's batch of EMG (10 samples of 8
                # channels, ~1.2 KB) inside its b-tree page; with 4 KiB it spills to
                # overflow pages and an insert cost 18 µs instead of 6 (measured)
                conn.execute(f"PRAGMA page_size = {PAGE_SIZE:d}")
            mode = conn.execute("PRAGMA journal_mode=WAL").fetchone()[0]
            if str(mode).lower() != "wal":
                log.warning("%s: journal mode is %s, not WAL", p, mode)
            conn.execute("PRAGMA synchronous=NORMAL")
            conn.execute("PRAGMA foreign_keys=ON")
            self.schema_version = migrate(conn)
        except sqlite3.OperationalError as exc:
            if is_busy(exc):
                raise self._locked(exc) from None
            raise StoreError(f"{p}: cannot prepare session database: {one_line(exc)}") from exc
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"{p}: cannot prepare session database: {one_line(exc)}") from exc

    def _locked(self, exc: BaseException) -> StoreLockedError:
        """The error for a lock another process held past the busy timeout: who holds it."""
        waited = self.busy_timeout_ms / 1000.0
        who = describe_lock_holders(self.path, self._conn)
        return StoreLockedError(
            f"{self.path}: locked by another writer ({who}); waited {waited:g} s and wrote "
            "nothing. Try again when it has finished, or choose another file with --db."
        )

    @property
    def conn(self) -> sqlite3.Connection:
        if self._conn is None:
            raise StoreError(f"{self.path}: the session store is closed")
        return self._conn

    def close(self) -> None:
        """Close the database (idempotent). Open recorders must be closed first."""
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def integrity_check(self, full: bool = True) -> list[str]:
        """``PRAGMA integrity_check`` (or ``quick_check``) messages; ``["ok"]`` for a sound file."""
        pragma = "integrity_check" if full else "quick_check"
        return [r[0] for r in self.conn.execute(f"PRAGMA {pragma}")]

    def _write(self, sql: str, params: Sequence[Any] = ()) -> sqlite3.Cursor:
        """Run one writing statement; another process's lock held past the busy timeout
        is a :class:`StoreLockedError` naming who holds it."""
        if self.read_only:
            raise StoreError(f"{self.path}: opened read-only; nothing can be written")
        try:
            return self.conn.execute(sql, params)
        except sqlite3.OperationalError as exc:
            if is_busy(exc):
                raise self._locked(exc) from None
            raise

    # -- recovery ------------------------------------------------------------
    def recover(self) -> list[int]:
        """Mark ``running`` sessions whose writer process is gone as ``aborted``.

        ``ended_at`` becomes the time of the last committed batch,
        ``duration_s`` the session time of the last committed sample, and an
        ``aborted`` event records why. Returns the ids of the sessions marked.
        """
        conn = self.conn
        rows = conn.execute(
            "SELECT id, writer, started_at, last_commit_at FROM sessions WHERE status='running'"
        ).fetchall()
        marked: list[int] = []
        for sid, writer, started_at, last_commit in rows:
            if writer_alive(writer):
                continue
            conn.execute("BEGIN IMMEDIATE")
            try:
                cur = conn.execute(
                    "SELECT t FROM samples WHERE session_id=? ORDER BY seq DESC LIMIT 1", (sid,)
                ).fetchone()
                last_t = cur[0] if cur else None
                seq = conn.execute(
                    "SELECT coalesce(max(seq) + 1, 0) FROM events WHERE session_id=?", (sid,)
                ).fetchone()[0]
                updated = conn.execute(
                    "UPDATE sessions SET status='aborted', ended_at=?, duration_s=? "
                    "WHERE id=? AND status='running'",
                    (last_commit or started_at, last_t, sid),
                ).rowcount
                if updated:
                    conn.execute(
                        INSERT_EVENT,
                        (
                            sid,
                            seq,
                            last_t,
                            "aborted",
                            dumps({"reason": "the recording process ended without closing"}),
                        ),
                    )
                conn.execute("COMMIT")
            except BaseException:
                conn.execute("ROLLBACK")
                raise
            if updated:
                log.warning("%s: session %d was left running; marked aborted", self.path, sid)
                marked.append(sid)
        return marked

    # -- subjects --------------------------------------------------------------
    def add_subject(self, subject_id: str) -> str:
        """Create a subject (idempotent); returns the validated ID."""
        sid = validate_subject_id(subject_id)
        self._write(
            "INSERT OR IGNORE INTO subjects (id, created_at) VALUES (?, ?)", (sid, self._now())
        )
        return sid

    def list_subjects(self) -> list[str]:
        return [r[0] for r in self.conn.execute("SELECT id FROM subjects ORDER BY id")]

    def has_subject(self, subject_id: str) -> bool:
        row = self.conn.execute("SELECT 1 FROM subjects WHERE id=?", (subject_id,)).fetchone()
        return row is not None

    def get_subject_state(self, subject_id: str, key: str, default: Any = None) -> Any:
        """The JSON value stored under ``key`` for the subject, or ``default``."""
        row = self.conn.execute(
            "SELECT value FROM subject_state WHERE subject_id=? AND key=?", (subject_id, key)
        ).fetchone()
        return default if row is None else json.loads(row[0])

    def set_subject_state(self, subject_id: str, key: str, value: Any) -> None:
        """Store a JSON-able ``value`` (skill estimate, model path, AAN state) for the subject.

        Creates the subject if needed. Refuses values JSON cannot hold.
        """
        if not isinstance(key, str) or not key:
            raise ValueError("subject state key must be a non-empty string")
        try:
            text = dumps(value)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"subject state {key!r} is not JSON-serializable: {exc}") from exc
        sid = self.add_subject(subject_id)
        self._write(
            "INSERT INTO subject_state (subject_id, key, value, updated_at) VALUES (?, ?, ?, ?) "
            "ON CONFLICT (subject_id, key) DO UPDATE SET value=excluded.value, "
            "updated_at=excluded.updated_at",
            (sid, key, text, self._now()),
        )

    @staticmethod
    def state_key(game: str, key: str) -> str:
        """The subject-state key of ``key`` for ``game``: ``<key>/<game>`` (``player/tunnels``)."""
        return f"{key}/{game}"

    def load_state(self, subject: str, game: str, key: str) -> dict | None:
        """The subject's saved state ``key`` for ``game`` (a dict), None if there is none.

        Implements :class:`adaptation.persistence.SubjectStateStore`; anything
        stored that is not a JSON object counts as none.
        """
        value = self.get_subject_state(subject, self.state_key(game, key), None)
        return value if isinstance(value, dict) else None

    def save_state(self, subject: str, game: str, key: str, data: dict) -> None:
        """Save ``data`` (JSON-able) as the subject's state ``key`` for ``game``."""
        self.set_subject_state(subject, self.state_key(game, key), data)

    def subject_state(self, subject_id: str) -> dict[str, Any]:
        """Every state key of the subject."""
        return {
            k: json.loads(v)
            for k, v in self.conn.execute(
                "SELECT key, value FROM subject_state WHERE subject_id=? ORDER BY key",
                (subject_id,),
            )
        }

    # -- sessions ----------------------------------------------------------------
    def start_session(
        self,
        subject_id: str | None,
        game: str,
        device: str,
        protocol: str,
        seed: int | None,
        config: Mapping[str, Any] | Any,
    ) -> int:
        """Create a ``running`` session and return its id.

        ``subject_id`` None records an anonymous session; an unknown (valid)
        subject is created; an existing subject is used as stored (files from
        before the ID rule required a digit keep working). ``config`` is stored
        as JSON (a dataclass is converted field by field). Seeds beyond 64 bits
        are stored as text.
        """
        if subject_id is None:
            sid = None
        elif isinstance(subject_id, str) and self.has_subject(subject_id):
            sid = subject_id  # already stored (maybe under an older, looser ID rule)
        else:
            sid = self.add_subject(subject_id)
        for name, value in (("game", game), ("device", device), ("protocol", protocol)):
            if not isinstance(value, str) or not value:
                raise ValueError(f"{name} must be a non-empty string")
        if seed is not None:
            seed = int(seed)
            seed_value: int | str | None = seed if -(2**63) <= seed < 2**63 else str(seed)
        else:
            seed_value = None
        try:
            # no local paths or file names, no network address other than loopback
            plain = privacy.scrub_paths(json.loads(dumps(config)))
            config_text = dumps(privacy.redact_addresses(plain))
        except (TypeError, ValueError) as exc:
            raise TypeError(f"session config is not JSON-serializable: {exc}") from exc
        cur = self._write(
            "INSERT INTO sessions (subject_id, game, device, protocol, seed, config, started_at, "
            "status, writer) VALUES (?, ?, ?, ?, ?, ?, ?, 'running', ?)",
            (sid, game, device, protocol, seed_value, config_text, self._now(),
             dumps(writer_identity())),
        )  # fmt: skip
        assert cur.lastrowid is not None
        return int(cur.lastrowid)

    def end_session(
        self,
        session_id: int,
        status: str = "complete",
        score: float | None = None,
        duration_s: float | None = None,
        metrics: Mapping[str, Any] | None = None,
    ) -> None:
        """Close a running session as ``complete`` or ``aborted``."""
        if status not in ("complete", "aborted"):
            raise ValueError(f"status must be 'complete' or 'aborted', got {status!r}")
        try:
            metrics_text = dumps(privacy.scrub_paths(json.loads(dumps(dict(metrics or {})))))
        except (TypeError, ValueError) as exc:
            raise TypeError(f"session metrics are not JSON-serializable: {exc}") from exc
        current = self.get_session(session_id)["status"]
        if current != "running":
            raise StoreError(f"{self.path}: session {session_id} is already {current}")
        self._write(
            "UPDATE sessions SET status=?, ended_at=?, score=?, duration_s=?, metrics=? "
            "WHERE id=? AND status='running'",
            (
                status,
                self._now(),
                None if score is None else float(score),
                None if duration_s is None else float(duration_s),
                metrics_text,
                session_id,
            ),
        )

    @staticmethod
    def _session_dict(row: Sequence[Any]) -> dict[str, Any]:
        d = dict(zip(_SESSION_COLUMNS, row, strict=True))
        if isinstance(d["seed"], str):
            d["seed"] = int(d["seed"])
        where = f"session {d['id']}"
        d["config"] = parse_json(d["config"], f"{where} config") if d["config"] else {}
        d["metrics"] = parse_json(d["metrics"], f"{where} metrics") if d["metrics"] else {}
        return d

    def get_session(self, session_id: int) -> dict[str, Any]:
        """One session row as a dict (config and metrics parsed); KeyError if unknown."""
        row = self.conn.execute(
            f"SELECT {', '.join(_SESSION_COLUMNS)} FROM sessions WHERE id=?", (int(session_id),)
        ).fetchone()
        if row is None:
            raise KeyError(f"no session {session_id} in {self.path}")
        return self._session_dict(row)

    def list_sessions(self, subject_id: str | None = None) -> list[dict[str, Any]]:
        """Sessions, oldest first, optionally of one subject (see :meth:`get_session`)."""
        sql = f"SELECT {', '.join(_SESSION_COLUMNS)} FROM sessions"
        params: tuple[Any, ...] = ()
        if subject_id is not None:
            sql += " WHERE subject_id=?"
            params = (subject_id,)
        return [self._session_dict(r) for r in self.conn.execute(sql + " ORDER BY id", params)]

    def scores(self, subject_id: str, game: str | None = None) -> list[tuple[int, str, float]]:
        """``(session_id, started_at, score)`` of the subject's complete, scored sessions."""
        sql = (
            "SELECT id, started_at, score FROM sessions WHERE subject_id=? "
            "AND status='complete' AND score IS NOT NULL"
        )
        params: list[Any] = [subject_id]
        if game is not None:
            sql += " AND game=?"
            params.append(game)
        return [
            (int(i), s, float(v)) for i, s, v in self.conn.execute(sql + " ORDER BY id", params)
        ]

    # -- recording (the public interface of game.store.recorder) --------------------
    def next_seqs(self, session_id: int) -> tuple[int, int, int]:
        """The next free ``seq`` of the session's samples, events and parameter changes
        (0, 0, 0 for a new session; a resumed one continues after its last rows)."""
        samples, events, changes = (
            int(self.conn.execute(
                f"SELECT coalesce(max(seq) + 1, 0) FROM {table} WHERE session_id=?",
                (session_id,),
            ).fetchone()[0])
            for table in ("samples", "events", "param_changes")
        )  # fmt: skip
        return samples, events, changes

    def append_rows(
        self,
        session_id: int,
        *,
        layouts: Sequence[tuple[int, str]] = (),
        samples: Sequence[tuple[Any, ...]] = (),
        batches: Sequence[tuple[Any, ...]] = (),
        events: Sequence[tuple[Any, ...]] = (),
        changes: Sequence[tuple[Any, ...]] = (),
        busy_timeout_ms: int | None = None,
    ) -> None:
        """Write one batch of a running session's rows in one transaction.

        Rows are as :mod:`game.store.records` packs them, without the session id:
        ``layouts`` (id, spec JSON), ``samples`` (seq, t, sample_t, valid,
        trial_outcome, layout, data), ``batches`` (seq, part, n, layout, times,
        valid, data), ``events`` (seq, t, kind, data) and ``changes`` (seq, t, name,
        source, old, new). The session's ``n_samples`` and ``last_commit_at``
        follow. ``busy_timeout_ms`` waits that long for another writer's lock
        instead of the store's own timeout. Raises ``sqlite3.OperationalError``
        (locked, disk full) with nothing written.
        """
        if self.read_only:
            raise StoreError(f"{self.path}: opened read-only; nothing can be written")
        conn = self.conn
        sid = int(session_id)
        short = busy_timeout_ms is not None and busy_timeout_ms != self.busy_timeout_ms
        try:
            if short:
                conn.execute(f"PRAGMA busy_timeout = {int(busy_timeout_ms or 0):d}")
            conn.execute("BEGIN IMMEDIATE")
            try:
                if layouts:
                    conn.executemany(INSERT_LAYOUT, [(sid, *row) for row in layouts])
                if samples:
                    # the session id is a trusted int: one bound parameter fewer per row
                    conn.executemany(
                        f"INSERT INTO samples (session_id, {SAMPLE_COLUMNS}) "
                        f"VALUES ({sid:d}, ?, ?, ?, ?, ?, ?, ?)",
                        samples,
                    )
                if batches:
                    conn.executemany(
                        "INSERT INTO sample_batches "
                        "(session_id, seq, part, n, layout, times, valid, data) "
                        f"VALUES ({sid:d}, ?, ?, ?, ?, ?, ?, ?)",
                        batches,
                    )
                if events:
                    conn.executemany(INSERT_EVENT, [(sid, *row) for row in events])
                if changes:
                    conn.executemany(INSERT_CHANGE, [(sid, *row) for row in changes])
                conn.execute(
                    "UPDATE sessions SET n_samples = n_samples + ?, last_commit_at = ? "
                    "WHERE id = ?",
                    (len(samples), self._now(), sid),
                )
                conn.execute("COMMIT")
            except BaseException:
                if conn.in_transaction:
                    conn.execute("ROLLBACK")
                raise
        finally:
            if short:
                conn.execute(f"PRAGMA busy_timeout = {self.busy_timeout_ms:d}")

    # -- reading recordings --------------------------------------------------------
    def layouts(self, session_id: int) -> dict[int, Layout]:
        """The session's row layouts by id (``layouts`` table)."""
        out: dict[int, Layout] = {}
        for i, spec in self.conn.execute(
            "SELECT id, spec FROM layouts WHERE session_id=?", (session_id,)
        ):
            try:
                out[i] = Layout.from_json(spec)
            except (ValueError, TypeError, KeyError) as exc:
                raise CorruptStoreError(
                    f"{self.path}: session {session_id} layout {i} is damaged ({exc})"
                ) from None
        return out

    def iter_records(self, session_id: int) -> Iterator[Record]:
        """Every recorded tick of the session in order, decoded exactly as written."""
        self.get_session(session_id)
        layouts = self.layouts(session_id)
        decoders: dict[int, Callable[..., Record]] = {}
        adapt_cache: dict[bytes, AdaptState] = {}
        cur = self.conn.execute(
            f"SELECT {SAMPLE_COLUMNS} FROM samples WHERE session_id=? ORDER BY seq",
            (session_id,),
        )
        batches = self.iter_batches(session_id, layouts)
        pending = next(batches, None)
        prev: Record | None = None
        for seq, t, sample_t, valid, outcome, layout, data in cur:
            decode = decoders.get(layout)
            if decode is None:
                if layout not in layouts:
                    raise CorruptStoreError(
                        f"{self.path}: session {session_id} sample {seq} uses unknown layout "
                        f"{layout}"
                    )
                decode = decoders[layout] = row_decoder(layouts[layout], adapt_cache)
            prev = decode(seq, t, sample_t, valid, outcome, data, prev)
            if pending is not None and pending[0] == seq:
                prev = dataclasses.replace(prev, batch=pending[1])
                pending = next(batches, None)
            yield prev
        if pending is not None:
            raise CorruptStoreError(
                f"{self.path}: session {session_id} has a sample batch for tick {pending[0]} "
                "without its sample row"
            )

    def iter_batches(
        self, session_id: int, layouts: Mapping[int, Layout]
    ) -> Iterator[tuple[int, tuple[Sample, ...]]]:
        """``(seq, samples)`` of every recorded batch in tick order (table ``sample_batches``)."""
        cur = self.conn.execute(
            "SELECT seq, part, n, layout, times, valid, data FROM sample_batches "
            "WHERE session_id=? ORDER BY seq, part",
            (session_id,),
        )
        seq_now: int | None = None
        samples: list[Sample] = []
        for seq, _part, n, layout, times, valid, data in cur:
            if seq != seq_now:
                if seq_now is not None:
                    yield seq_now, tuple(samples)
                seq_now, samples = seq, []
            lay = layouts.get(layout)
            if lay is None:
                raise CorruptStoreError(
                    f"{self.path}: session {session_id} batch of tick {seq} uses unknown "
                    f"layout {layout}"
                )
            samples.extend(decode_batch(lay, seq, n, times, valid, data))
        if seq_now is not None:
            yield seq_now, tuple(samples)

    def read_records(self, session_id: int) -> list[Record]:
        return list(self.iter_records(session_id))

    def read_samples(self, session_id: int) -> list[Sample]:
        """The device samples of the session in order (ticks without a sample skipped)."""
        return [r.sample for r in self.iter_records(session_id) if r.sample is not None]

    def load_recording(self, session_id: int) -> Recording:
        """The session as a :class:`devices.replay.Recording` for a replay device.

        A session of a level with ``wants_batches`` also gives every tick's
        batch and the tick times, so that the replay hands the level the same
        batches on the same ticks.

        Raises:
            KeyError: no such session.
        """
        info = self.get_session(session_id)
        hz = info["config"].get("control_hz") if isinstance(info["config"], dict) else None
        records = [r for r in self.iter_records(session_id) if r.sample is not None]
        batched = any(r.batch is not None for r in records)
        return Recording(
            samples=tuple(r.sample for r in records if r.sample is not None),  # every one has
            batches=tuple(r.batch or () for r in records) if batched else None,
            tick_times=tuple(r.t for r in records) if batched else None,
            game=info["game"],
            session_id=int(session_id),
            device=info["device"],
            control_hz=float(hz) if isinstance(hz, (int, float)) else None,
            config=info["config"],
        )

    def read_events(self, session_id: int) -> list[RecordedEvent]:
        self.get_session(session_id)
        return [
            RecordedEvent(nan_if_none(t), kind, parse_json(data, f"session {session_id} event"))
            for t, kind, data in self.conn.execute(
                "SELECT t, kind, data FROM events WHERE session_id=? ORDER BY seq", (session_id,)
            )
        ]

    def read_param_changes(self, session_id: int) -> list[ParamChange]:
        """Logged changes; list values come back as tuples, as :class:`ParamChange` has them."""
        self.get_session(session_id)

        def value(text: str) -> Any:
            v = parse_json(text, f"session {session_id} parameter change")
            return tuple(v) if isinstance(v, list) else v

        return [
            ParamChange(nan_if_none(t), name, value(old), value(new), source)
            for t, name, source, old, new in self.conn.execute(
                "SELECT t, name, source, old, new FROM param_changes WHERE session_id=? "
                "ORDER BY seq",
                (session_id,),
            )
        ]
