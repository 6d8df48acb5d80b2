"""Session store: one SQLite file (WAL) with subjects, sessions and recordings.

:class:`SessionStore` opens (or creates) the file, migrates its schema to
:data:`SCHEMA_VERSION` and marks sessions whose writer process is gone as
``aborted``. :class:`SessionRecorder` buffers the per-tick rows of one session
and commits them in batches, so a killed process loses at most the last batch.
Every table and CSV column is documented in ``docs/data-format.md``.

Durability: WAL with ``synchronous=NORMAL``. A committed batch survives the
writer being killed (``kill -9``); after a power cut the last few batches may
be lost but the file stays consistent.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import datetime as _dt
import hashlib
import json
import logging
import math
import os
import re
import socket
import sqlite3
import stat
import struct
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from adaptation.engine import ParamChange
from adaptation.state import CHANNELS, AdaptState
from devices.base import Sample, SampleBatch, SampleBlock
from devices.replay import Recording
from game.store import privacy
from levels.base import StepResult

log = logging.getLogger(__name__)

APP_NAME = "motortrain"
DB_ENV = "MOTORTRAIN_DB"
SQLITE_MAGIC = b"SQLite format 3\x00"
# the menu's rule (game/ui/screens/main_menu.py): 2-32 characters, starting with a letter or digit
SUBJECT_ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{1,31}")
STATUSES = ("running", "complete", "aborted")  # sessions.status values
_F64 = np.dtype("<f8")
#: page size of a new session database, bytes (an existing file keeps its own)
PAGE_SIZE = 8192


class StoreError(Exception):
    """The session database cannot be used; the message names the file."""


class CorruptStoreError(StoreError):
    """The file is not a session database (or is damaged). It is never overwritten."""


class SchemaVersionError(StoreError):
    """The file was written by a newer program version. It is left untouched."""


class FreeTextRefused(ValueError):
    """Free text typed by a person was not stored: the privacy setting does not allow it."""


class SubjectIdError(StoreError, ValueError):
    """A subject ID is not a pseudonymous code."""


# ---------------------------------------------------------------------------
# schema and migrations
# ---------------------------------------------------------------------------

#: Migration N brings a file from schema N-1 to N; each runs in one transaction.
MIGRATIONS: tuple[tuple[str, ...], ...] = (
    # 1: the core tables
    (
        """CREATE TABLE subjects (
            id TEXT PRIMARY KEY,
            created_at TEXT NOT NULL
        )""",
        """CREATE TABLE subject_state (
            subject_id TEXT NOT NULL REFERENCES subjects(id),
            key TEXT NOT NULL,
            value TEXT NOT NULL,
            updated_at TEXT NOT NULL,
            PRIMARY KEY (subject_id, key)
        )""",
        """CREATE TABLE sessions (
            id INTEGER PRIMARY KEY AUTOINCREMENT,
            subject_id TEXT REFERENCES subjects(id),
            game TEXT NOT NULL,
            device TEXT NOT NULL,
            protocol TEXT NOT NULL,
            seed,
            config TEXT NOT NULL,
            started_at TEXT NOT NULL,
            ended_at TEXT,
            status TEXT NOT NULL CHECK (status IN ('running', 'complete', 'aborted')),
            score REAL,
            duration_s REAL,
            metrics TEXT
        )""",
        """CREATE TABLE layouts (
            session_id INTEGER NOT NULL REFERENCES sessions(id),
            id INTEGER NOT NULL,
            spec TEXT NOT NULL,
            PRIMARY KEY (session_id, id)
        ) WITHOUT ROWID""",
        """CREATE TABLE samples (
            session_id INTEGER NOT NULL REFERENCES sessions(id),
            seq INTEGER NOT NULL,
            t REAL,
            sample_t REAL,
            valid INTEGER,
            trial_outcome REAL,
            layout INTEGER NOT NULL,
            data BLOB NOT NULL,
            PRIMARY KEY (session_id, seq)
        ) WITHOUT ROWID""",
        """CREATE TABLE events (
            session_id INTEGER NOT NULL REFERENCES sessions(id),
            seq INTEGER NOT NULL,
            t REAL,
            kind TEXT NOT NULL,
            data TEXT NOT NULL,
            PRIMARY KEY (session_id, seq)
        ) WITHOUT ROWID""",
        """CREATE TABLE param_changes (
            session_id INTEGER NOT NULL REFERENCES sessions(id),
            seq INTEGER NOT NULL,
            t REAL,
            name TEXT NOT NULL,
            source TEXT NOT NULL,
            old TEXT NOT NULL,
            new TEXT NOT NULL,
            PRIMARY KEY (session_id, seq)
        ) WITHOUT ROWID""",
    ),
    # 2: crash-recovery bookkeeping and the per-subject history index
    (
        "ALTER TABLE sessions ADD COLUMN writer TEXT",
        "ALTER TABLE sessions ADD COLUMN last_commit_at TEXT",
        "ALTER TABLE sessions ADD COLUMN n_samples INTEGER NOT NULL DEFAULT 0",
        "UPDATE sessions SET n_samples = "
        "(SELECT count(*) FROM samples WHERE samples.session_id = sessions.id)",
        "CREATE INDEX sessions_by_subject ON sessions (subject_id, started_at)",
    ),
    # 3: a sample row may inherit the previous row's adaptation state (layouts with
    # "adapt_inherited"); no table changes, but older versions cannot read such rows
    (),
    # 4: every sample of a tick's batch (levels with wants_batches), packed per tick
    (
        """CREATE TABLE sample_batches (
            session_id INTEGER NOT NULL REFERENCES sessions(id),
            seq INTEGER NOT NULL,
            part INTEGER NOT NULL,
            n INTEGER NOT NULL,
            layout INTEGER NOT NULL,
            times BLOB NOT NULL,
            valid BLOB NOT NULL,
            data BLOB NOT NULL,
            PRIMARY KEY (session_id, seq, part)
        ) WITHOUT ROWID""",
    ),
    # 5: the therapist's workflow: per-subject presets with their history, a note
    # per session, session plans assigned to a subject and the sessions of each step
    (
        """CREATE TABLE presets (
            subject_id TEXT NOT NULL REFERENCES subjects(id),
            game TEXT NOT NULL,
            seq INTEGER NOT NULL,
            changed_at TEXT NOT NULL,
            source TEXT NOT NULL,
            preset_values TEXT NOT NULL,
            PRIMARY KEY (subject_id, game, seq)
        ) WITHOUT ROWID""",
        """CREATE TABLE session_notes (
            session_id INTEGER PRIMARY KEY REFERENCES sessions(id),
            note TEXT NOT NULL,
            updated_at TEXT NOT NULL
        )""",
        """CREATE TABLE plan_assignments (
            id INTEGER PRIMARY KEY AUTOINCREMENT,
            subject_id TEXT NOT NULL REFERENCES subjects(id),
            plan_name TEXT NOT NULL,
            plan TEXT NOT NULL,
            assigned_at TEXT NOT NULL,
            active INTEGER NOT NULL DEFAULT 1
        )""",
        """CREATE TABLE plan_steps (
            assignment_id INTEGER NOT NULL REFERENCES plan_assignments(id),
            step INTEGER NOT NULL,
            attempt INTEGER NOT NULL,
            session_id INTEGER REFERENCES sessions(id),
            started_at TEXT NOT NULL,
            PRIMARY KEY (assignment_id, step, attempt)
        ) WITHOUT ROWID""",
    ),
)
SCHEMA_VERSION = len(MIGRATIONS)
#: files up to this size get the full integrity check on opening, larger ones the quick check
FULL_CHECK_MAX_BYTES = 64 << 20
_OUR_TABLES = {"subjects", "subject_state", "sessions", "samples", "events", "param_changes"}
#: the sample segments of a layout: what a ``sample_batches`` row packs per sample
_SAMPLE_SEGMENTS = ("position", "velocity", "force", "emg", "extra")


def migrate(conn: sqlite3.Connection, target: int = SCHEMA_VERSION) -> int:
    """Apply the migrations after the file's ``user_version`` up to ``target``.

    Each migration and its version bump commit together, so an interrupted
    migration leaves the previous version intact. Returns the new version.
    """
    version = conn.execute("PRAGMA user_version").fetchone()[0]
    for number in range(version + 1, target + 1):
        conn.execute("BEGIN IMMEDIATE")
        try:
            for statement in MIGRATIONS[number - 1]:
                conn.execute(statement)
            conn.execute(f"PRAGMA user_version = {number:d}")
            conn.execute("COMMIT")
        except BaseException:
            conn.execute("ROLLBACK")
            raise
        version = number
    return version


# ---------------------------------------------------------------------------
# small helpers
# ---------------------------------------------------------------------------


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
        store = SessionStore(path, read_only=None)  # a replay only reads
        try:
            return store.load_recording(session_id)
        finally:
            store.close()

    return load
def _subject_syntax_problem(subject_id: str) -> str | None:
    """Why ``subject_id`` is not 2-32 letters, digits, _ or - (None when it is)."""
    if SUBJECT_ID_PATTERN.fullmatch(subject_id):
        return None
    if not subject_id.strip():
        return "it is empty"
    if any(c.isspace() for c in subject_id):
        return "it contains spaces (it looks like a name)"
    if len(subject_id) > 32:
        return "it is longer than 32 characters"
    if len(subject_id) < 2:
        return "it is shorter than 2 characters"
    return "it contains characters other than letters, digits, _ and - (or starts with _ or -)"


def _valid_date(year: int, month: int, day: int) -> bool:
    try:
        _dt.date(year, month, day)
    except ValueError:
        return False
    return True


def _personal_data_problem(subject_id: str) -> str | None:
    """Why a well-formed ID looks like a name or a date (None when it looks like a code).

    Refused: no digit at all (``Anna``); a word of 4 or more letters with a
    lower-case letter (``Jane``, ``mueller``), or two words of 3 letters with
    one (``Ann_Lee``), since codes use short or capital prefixes (``S``,
    ``P-``, ``CTRL``); a year 1900-2019 (``1985``); a day-month-year or
    year-month-day date, written with separators (``12-05-85``) or as 6 or 8
    digits (``120585``, ``19850512``).
    """
    if not any(c.isdigit() for c in subject_id):
        return "it has no digit (it looks like a name)"
    words = re.findall(r"[A-Za-z]+", re.sub(r"(?<=[a-z])(?=[A-Z])", " ", subject_id))
    for word in words:
        if len(word) >= 4 and any(c.islower() for c in word):
            return f"it contains the word {word!r}, which looks like a name"
    if sum(1 for w in words if len(w) >= 3 and any(c.islower() for c in w)) >= 2:
        return "it contains two words, which look like a first and last name"
    m = re.search(r"(?<!\d)\d{1,4}[-_]\d{1,2}[-_]\d{1,4}(?!\d)", subject_id)
    if m:
        a, b, c = (int(x) for x in re.split(r"[-_]", m.group(0)))
        year_first = _valid_date(a if a > 99 else 1900 + a, b, c)
        if year_first or _valid_date(c if c > 99 else 1900 + c, b, a):
            return f"{m.group(0)!r} looks like a date"
    for run in re.findall(r"\d+", subject_id):
        if len(run) == 4 and 1900 <= int(run) <= 2019:
            return f"{run!r} looks like a year of birth"
        if len(run) == 8 and (
            _valid_date(int(run[:4]), int(run[4:6]), int(run[6:]))
            and 1900 <= int(run[:4]) <= 2099
            or _valid_date(int(run[4:]), int(run[2:4]), int(run[:2]))
            and 1900 <= int(run[4:]) <= 2099
        ):
            return f"{run!r} looks like a date"
        if len(run) == 6 and _valid_date(1900 + int(run[4:]), int(run[2:4]), int(run[:2])):
            return f"{run!r} looks like a date (day, month, year)"
    return None


def _subject_id_error(why: str) -> SubjectIdError:
    return SubjectIdError(
        f"invalid subject ID: {why}. Use a pseudonymous code of 2-32 letters, digits, "
        "_ or - with at least one digit (e.g. S014, P-0042); never a person's name or "
        "birth date, which would leave the lab with every session file and export."
    )


def check_subject_id_syntax(subject_id: object) -> str:
    """Return ``subject_id`` if it is 2-32 letters, digits, ``_`` or ``-``; for looking up
    stored subjects, which may predate the pseudonymity rule of :func:`validate_subject_id`."""
    if not isinstance(subject_id, str):
        raise SubjectIdError(f"subject ID must be a string, got {type(subject_id).__name__}")
    why = _subject_syntax_problem(subject_id)
    if why is not None:
        raise _subject_id_error(why)
    return subject_id


def validate_subject_id(subject_id: object) -> str:
    """Return ``subject_id`` if it is a pseudonymous code, else raise :class:`SubjectIdError`.

    A code is 2-32 letters, digits, ``_`` or ``-``, starts with a letter or
    digit and holds at least one digit (e.g. ``S014``, ``P-0042``), the same
    rule as the menu's, and does not look like a name or a date
    (``Jane_Doe_1985``, ``Anna``, ``S120585``; see ``docs/data-format.md``):
    the store must never hold personal data. Subjects stored before a rule
    existed stay usable (:meth:`SessionStore.start_session`).
    """
    check_subject_id_syntax(subject_id)
    assert isinstance(subject_id, str)
    why = _personal_data_problem(subject_id)
    if why is not None:
        raise _subject_id_error(why)
    return subject_id


def _writable(path: Path) -> bool:
    """Whether the file and its directory (for the WAL and -shm files) can be written."""
    return os.access(path, os.W_OK) and os.access(path.parent, os.W_OK | os.X_OK)


def _parse_json(text: Any, where: str) -> Any:
    """A JSON column's value; damaged text raises :class:`CorruptStoreError` naming ``where``."""
    try:
        return json.loads(text)
    except (ValueError, TypeError) as exc:
        raise CorruptStoreError(f"{where}: damaged JSON in the session database ({exc})") from None


def _utc_now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds")


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (set, frozenset)):
        return sorted(obj, key=repr)
    if isinstance(obj, Path):
        return str(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.asdict(obj)
    if isinstance(obj, AdaptState):
        return obj.as_dict()
    raise TypeError(f"{type(obj).__name__} is not JSON serializable")


def dumps(obj: Any) -> str:
    """JSON text for the store: numpy scalars/arrays, tuples, sets and dataclasses allowed."""
    return json.dumps(obj, default=_json_default, separators=(",", ":"), sort_keys=False)


_PACKERS: dict[int, Callable[..., bytes]] = {}


def _packer(n: int) -> Callable[..., bytes]:
    pack = _PACKERS.get(n)
    if pack is None:
        pack = _PACKERS[n] = struct.Struct(f"<{n}d").pack
    return pack


def pack_floats(values: Iterable[float]) -> bytes:
    """Little-endian float64 blob of ``values`` (the store's array encoding)."""
    vals = tuple(values)
    return _packer(len(vals))(*vals)


def _array_blob(values: Any) -> bytes:
    """Slow path of the per-tick packing: anything array-like to a float64 blob."""
    return np.ascontiguousarray(values, dtype=_F64).reshape(-1).tobytes()


def _sample_blobs(sample: Sample) -> tuple[bytes, bytes, bytes, bytes, int | None]:
    """(position, velocity, force, emg) packed as float64 bytes, and the emg length in
    bytes (None without EMG): what a samples row and a sample_batches run store."""
    a = sample.position
    pb = a.tobytes() if type(a) is np.ndarray and a.dtype is _F64 else _array_blob(a)
    a = sample.velocity
    vb = a.tobytes() if type(a) is np.ndarray and a.dtype is _F64 else _array_blob(a)
    a = sample.force
    fb = a.tobytes() if type(a) is np.ndarray and a.dtype is _F64 else _array_blob(a)
    a = sample.emg
    if a is None:
        return pb, vb, fb, b"", None
    mb = a.tobytes() if type(a) is np.ndarray and a.dtype is _F64 else _array_blob(a)
    return pb, vb, fb, mb, len(mb)


def _nan_if_none(value: float | None) -> float:
    return math.nan if value is None else value


# -- writer liveness (crash recovery) ---------------------------------------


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


def _legacy_host_token() -> str:
    """The unsalted host-name hash that files before the install identifier hold."""
    digest = hashlib.sha256(socket.gethostname().encode("utf-8", "replace")).hexdigest()
    return "sha256:" + digest[:16]


def _writer_identity() -> dict[str, Any]:
    pid = os.getpid()
    return {"host": _host_token(), "pid": pid, "start": _proc_start_token(pid)}


def _pid_alive(pid: int) -> bool:
    if sys.platform == "win32":  # pragma: no cover - exercised on Windows only
        import ctypes

        kernel32 = ctypes.windll.kernel32  # type: ignore[attr-defined]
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
    if host not in (_host_token(), _legacy_host_token(), socket.gethostname()) or pid <= 0:
        return False
    # a restarted app may get its old PID back (containers): the start time tells them apart
    if pid != os.getpid() and not _pid_alive(pid):
        return False
    now = _proc_start_token(pid)
    if now == "zombie":
        return False
    return start is None or now is None or now == start


# ---------------------------------------------------------------------------
# read-back records
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Record:
    """One recorded tick, read back from ``samples``.

    Attributes:
        seq: row number within the session, from 0.
        t: session time, s.
        sample: the device sample, or None when the device had none that tick.
        adapt: the adaptation state recorded with the tick.
        error: ``perf.error`` per joint, level unit.
        trial_outcome: ``perf.trial_outcome`` (set on the tick a trial ends).
        signals: ``perf.signals``.
        outputs: the level's ``StepResult.outputs``.
        batch: every sample the level got that tick, oldest first (a level with
            ``wants_batches``; ``sample`` is the newest, or the held one for an
            empty batch); None when the session recorded no batches.
    """

    seq: int
    t: float
    sample: Sample | None
    adapt: AdaptState
    error: tuple[float, ...] = ()
    trial_outcome: float | None = None
    signals: Mapping[str, float] = field(default_factory=dict)
    outputs: Mapping[str, float] = field(default_factory=dict)
    batch: tuple[Sample, ...] | None = None


@dataclass(frozen=True)
class RecordedEvent:
    """One row of ``events``: session time in s, kind and JSON data."""

    t: float
    kind: str
    data: Any


#: Segments of ``samples.data`` in the order they are packed.
SEGMENTS: tuple[str, ...] = (
    "position",
    "velocity",
    "force",
    "emg",
    "extra",
    "difficulty",
    "transparency",
    "assistance",
    "damping",
    "error",
    "signals",
    "outputs",
)
_NAMED = ("extra", "signals", "outputs")


@dataclass(frozen=True)
class Layout:
    """How one ``samples.data`` blob splits into channels (see docs/data-format.md).

    Counts are float64 elements; named segments list their names in order.
    ``emg`` is None when the sample carried no EMG. With ``adapt_inherited``
    the four adaptation channels (widths as given) are not in the blob: the
    row has the adaptation state of the session's previous row (schema 3).
    """

    position: int = 0
    velocity: int = 0
    force: int = 0
    emg: int | None = None
    extra: tuple[str, ...] = ()
    difficulty: int = 0
    transparency: int = 0
    assistance: int = 0
    damping: int = 0
    error: int = 0
    signals: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    adapt_inherited: bool = False

    def to_json(self) -> str:
        d: dict[str, Any] = {k: getattr(self, k) for k in SEGMENTS}
        if self.adapt_inherited:  # only then: older layouts keep their exact text
            d["adapt_inherited"] = True
        return dumps(d)

    @classmethod
    def from_json(cls, text: str) -> Layout:
        d = json.loads(text)
        fields = {k: tuple(d[k]) if k in _NAMED else d[k] for k in SEGMENTS if k in d}
        return cls(**fields, adapt_inherited=bool(d.get("adapt_inherited", False)))

    def width(self, segment: str) -> int:
        """Values of ``segment`` per tick (CSV columns)."""
        v = getattr(self, segment)
        return len(v) if segment in _NAMED else (v or 0)

    def stored(self, segment: str) -> int:
        """Values of ``segment`` in the data blob (0 for inherited adaptation channels)."""
        if self.adapt_inherited and segment in CHANNELS:
            return 0
        return self.width(segment)

    def bounds(self) -> dict[str, tuple[int, int]]:
        """``segment -> (start, stop)`` element offsets into the data blob."""
        out, i = {}, 0
        for k in SEGMENTS:
            n = self.stored(k)
            out[k] = (i, i + n)
            i += n
        return out

    @property
    def size(self) -> int:
        """float64 values in the data blob."""
        return sum(self.stored(k) for k in SEGMENTS)


_SAMPLE_COLUMNS = "seq, t, sample_t, valid, trial_outcome, layout, data"
_INSERT_EVENT = "INSERT INTO events (session_id, seq, t, kind, data) VALUES (?, ?, ?, ?, ?)"
_INSERT_CHANGE = (
    "INSERT INTO param_changes (session_id, seq, t, name, source, old, new) "
    "VALUES (?, ?, ?, ?, ?, ?, ?)"
)
_INSERT_LAYOUT = "INSERT INTO layouts (session_id, id, spec) VALUES (?, ?, ?)"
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


# ---------------------------------------------------------------------------
# the store
# ---------------------------------------------------------------------------


class SessionStore:
    """One SQLite session database (see ``docs/data-format.md``).

    Opening creates the file (and its directory) if needed, refuses files that
    are not session databases or come from a newer schema (both untouched),
    migrates older schemas, and marks ``running`` sessions whose writer process
    has gone as ``aborted`` (see :meth:`recover`).

    Before anything is written, an existing file is checked: the full
    ``PRAGMA integrity_check`` for files up to :data:`FULL_CHECK_MAX_BYTES`,
    ``PRAGMA quick_check`` above (``check="full"`` forces the full check). A
    damaged file raises :class:`CorruptStoreError` and is left byte for byte
    as it was.

    Args:
        path: the database file.
        busy_timeout_s: how long a write waits for another process's lock, s.
        now: wall-clock timestamp source (ISO 8601 UTC strings), for tests.
        read_only: open without writing anything (no WAL set-up, migration or
            crash recovery; writes raise :class:`StoreError`). ``None``: read-only
            exactly when the existing file or its directory is not writable
            (mode 0444, a read-only directory or medium). A missing file is
            never created read-only.
        check: ``"auto"`` (above), ``"full"`` or ``"quick"``.
    """

    #: whether free text typed by a person is stored; None: the user setting decides
    _keep_free_text: bool | None = None

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        busy_timeout_s: float = 5.0,
        now: Callable[[], str] = _utc_now,
        read_only: bool | None = False,
        check: str = "auto",
    ) -> None:
        self.path = Path(path)
        self._now = now
        self.busy_timeout_ms = max(0, int(busy_timeout_s * 1000))
        self._conn: sqlite3.Connection | None = None
        if check not in ("auto", "full", "quick"):
            raise ValueError(f"check must be 'auto', 'full' or 'quick', got {check!r}")
        self._check_file()
        if read_only is None:
            read_only = self.path.exists() and not _writable(self.path)
        elif read_only and not self.path.exists():
            raise StoreError(f"{self.path}: no session database at this path")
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
        if not self.read_only and self.path.exists():
            # check on a read-only connection: closing a writable one would fold a
            # leftover -wal file into the damaged file (a checkpoint), changing it
            probe = self._connect(busy_timeout_s, read_only=True)
            try:
                self._verify(probe, check)
            finally:
                probe.close()
        conn = self._connect(busy_timeout_s, self.read_only)
        try:
            if self.read_only:
                self._verify(conn, check)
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
            except sqlite3.OperationalError:
                # a WAL file whose -shm cannot be created here (read-only directory)
                conn.close()
            except sqlite3.DatabaseError:
                return conn  # not a database or damaged: _verify says so
            self.immutable = self.read_only
            uri += "&immutable=1"
            return sqlite3.connect(uri, uri=True, timeout=busy_timeout_s, isolation_level=None)
        except sqlite3.Error as exc:
            raise StoreError(f"{p}: cannot open session database: {exc}") from exc

    def _verify(self, conn: sqlite3.Connection, check: str) -> None:
        """Refuse a damaged file before anything is written to it."""
        p = self.path
        try:
            size = p.stat().st_size
        except OSError:
            size = 0
        if size == 0:
            return  # a new (or empty) file: nothing to check yet
        full = check == "full" or (check == "auto" and size <= FULL_CHECK_MAX_BYTES)
        pragma = "integrity_check" if full else "quick_check"
        try:
            problems = [r[0] for r in conn.execute(f"PRAGMA {pragma}(5)")]
        except sqlite3.DatabaseError as exc:
            problems = [str(exc)]
        if problems != ["ok"]:
            found = " ".join(str(problems[0]).split())
            raise CorruptStoreError(
                f"{p}: damaged session database ({pragma}: {found}); the file was left "
                "untouched. Restore it from a backup, or choose another file with --db."
            )

    def _check_file(self) -> None:
        p = self.path
        if p.is_dir():
            raise StoreError(f"{p}: is a directory, not a session database file")
        if not p.exists():
            return
        try:
            mode = p.stat().st_mode
        except OSError as exc:
            raise StoreError(f"{p}: cannot read session database: {exc}") from exc
        if not stat.S_ISREG(mode):  # a FIFO would block the read below, a device never end
            raise CorruptStoreError(
                f"{p}: not a regular file (a FIFO, device or socket), so not a session "
                "database; it was left untouched. Choose another file with --db."
            )
        try:
            with open(p, "rb") as fh:
                head = fh.read(len(SQLITE_MAGIC))
        except OSError as exc:
            raise StoreError(f"{p}: cannot read session database: {exc}") from exc
        if head and head != SQLITE_MAGIC:
            raise CorruptStoreError(
                f"{p}: not a SQLite session database (unknown header); the file was left "
                "untouched. Move it away or choose another file with --db."
            )

    def _open(self, conn: sqlite3.Connection) -> None:
        p = self.path
        try:
            version = conn.execute("PRAGMA user_version").fetchone()[0]
            tables = {
                r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")
            }
        except sqlite3.DatabaseError as exc:
            raise CorruptStoreError(
                f"{p}: damaged or not a session database ({exc}); the file was left untouched. "
                "Move it away or choose another file with --db."
            ) from exc
        if version > SCHEMA_VERSION:
            raise SchemaVersionError(
                f"{p}: written by a newer version of {APP_NAME} (schema {version}; this version "
                f"reads up to {SCHEMA_VERSION}). Upgrade {APP_NAME} to open it; the file was "
                "left untouched."
            )
        if version == 0 and tables - {"sqlite_sequence"}:
            raise CorruptStoreError(
                f"{p}: a SQLite database but not a {APP_NAME} session store (tables: "
                f"{', '.join(sorted(tables))}); the file was left untouched."
            )
        if version > 0 and not tables >= _OUR_TABLES:
            raise CorruptStoreError(
                f"{p}: schema {version} but tables are missing "
                f"({', '.join(sorted(_OUR_TABLES - tables))}); the file was left untouched."
            )
        if self.read_only:
            if any(MIGRATIONS[version:]):
                raise StoreError(
                    f"{p}: schema {version} must be upgraded to {SCHEMA_VERSION}, which needs "
                    "write access; open it once where it can be written"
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
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"{p}: cannot prepare session database: {exc}") from exc

    @property
    def keep_free_text(self) -> bool:
        """Whether free text a person typed (a script's pause reason) is stored.

        Off unless the per-user setting ``app.store_free_text`` (or
        ``$MOTORTRAIN_STORE_FREE_TEXT=1``) allows it; read when first needed.
        """
        if self._keep_free_text is None:
            from game.runtime.settings import store_free_text_allowed

            self._keep_free_text = store_free_text_allowed()
        return self._keep_free_text

    @keep_free_text.setter
    def keep_free_text(self, allowed: bool) -> None:
        self._keep_free_text = bool(allowed)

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

    def __enter__(self) -> SessionStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def integrity_check(self, full: bool = True) -> list[str]:
        """``PRAGMA integrity_check`` (or ``quick_check``) messages; ``["ok"]`` for a sound file."""
        pragma = "integrity_check" if full else "quick_check"
        return [r[0] for r in self.conn.execute(f"PRAGMA {pragma}")]

    def _write(self, sql: str, params: Sequence[Any] = ()) -> sqlite3.Cursor:
        if self.read_only:
            raise StoreError(f"{self.path}: opened read-only; nothing can be written")
        return self.conn.execute(sql, params)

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
                        _INSERT_EVENT,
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
            config_text = dumps(privacy.scrub_paths(json.loads(dumps(config))))  # no local paths
        except (TypeError, ValueError) as exc:
            raise TypeError(f"session config is not JSON-serializable: {exc}") from exc
        cur = self._write(
            "INSERT INTO sessions (subject_id, game, device, protocol, seed, config, started_at, "
            "status, writer) VALUES (?, ?, ?, ?, ?, ?, ?, 'running', ?)",
            (sid, game, device, protocol, seed_value, config_text, self._now(),
             dumps(_writer_identity())),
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
        d["config"] = _parse_json(d["config"], f"{where} config") if d["config"] else {}
        d["metrics"] = _parse_json(d["metrics"], f"{where} metrics") if d["metrics"] else {}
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

    # -- per-subject presets (schema 4) ----------------------------------------------
    def save_preset(
        self, subject_id: str, game: str, values: Mapping[str, Any], source: str = "therapist"
    ) -> int:
        """Store the subject's whole parameter preset for ``game``; returns its version.

        Every change is a new row, so the history of a preset stays readable
        (:meth:`preset_history`); an unchanged preset adds no row. ``values``
        maps parameter names to JSON-able values (validate them before).
        """
        if not isinstance(game, str) or not game:
            raise ValueError("game must be a non-empty string")
        try:
            text = dumps(dict(values))
        except (TypeError, ValueError) as exc:
            raise TypeError(f"preset values are not JSON-serializable: {exc}") from exc
        sid = self.add_subject(subject_id) if not self.has_subject(subject_id) else subject_id
        last = self.conn.execute(
            "SELECT seq, preset_values FROM presets WHERE subject_id=? AND game=? "
            "ORDER BY seq DESC LIMIT 1",
            (sid, game),
        ).fetchone()
        if last is not None and json.loads(last[1]) == json.loads(text):
            return int(last[0])
        seq = 1 if last is None else int(last[0]) + 1
        self._write(
            "INSERT INTO presets (subject_id, game, seq, changed_at, source, preset_values) "
            "VALUES (?, ?, ?, ?, ?, ?)",
            (sid, game, seq, self._now(), str(source), text),
        )
        return seq

    def preset(self, subject_id: str, game: str) -> dict[str, Any]:
        """The subject's current preset for ``game`` (empty when none was saved)."""
        row = self.conn.execute(
            "SELECT preset_values FROM presets WHERE subject_id=? AND game=? "
            "ORDER BY seq DESC LIMIT 1",
            (subject_id, game),
        ).fetchone()
        return {} if row is None else dict(json.loads(row[0]))

    def preset_history(self, subject_id: str, game: str) -> list[dict[str, Any]]:
        """Every version of the preset, oldest first: seq, changed_at, source, values,
        and ``changed`` (name -> (old, new)) against the version before."""
        out: list[dict[str, Any]] = []
        before: dict[str, Any] = {}
        for seq, at, source, text in self.conn.execute(
            "SELECT seq, changed_at, source, preset_values FROM presets "
            "WHERE subject_id=? AND game=? ORDER BY seq",
            (subject_id, game),
        ):
            values = dict(json.loads(text))
            changed = {
                k: (before.get(k), values.get(k))
                for k in sorted(set(before) | set(values))
                if before.get(k) != values.get(k)
            }
            out.append(
                {"seq": seq, "changed_at": at, "source": source, "values": values,
                 "changed": changed}
            )  # fmt: skip
            before = values
        return out

    # -- therapist notes (schema 4) ---------------------------------------------------
    def set_note(self, session_id: int, note: str) -> None:
        """Keep the therapist's note of a session (an empty note deletes it).

        A note is free text a person typed: it is stored only where
        :attr:`keep_free_text` allows it (the setting ``app.store_free_text``),
        else :class:`FreeTextRefused` says so and nothing is written.
        """
        self.get_session(session_id)  # KeyError for an unknown session
        if not isinstance(note, str):
            raise TypeError("a note is text")
        note = note.strip()
        if note and not self.keep_free_text:
            raise FreeTextRefused(
                "notes are free text, which this computer does not store "
                "(allow it with store_free_text = true in the settings file's [app])"
            )
        if not note:
            self._write("DELETE FROM session_notes WHERE session_id=?", (int(session_id),))
            return
        self._write(
            "INSERT INTO session_notes (session_id, note, updated_at) VALUES (?, ?, ?) "
            "ON CONFLICT (session_id) DO UPDATE SET note=excluded.note, "
            "updated_at=excluded.updated_at",
            (int(session_id), note, self._now()),
        )

    def note(self, session_id: int) -> str:
        """The session's note, "" when none."""
        row = self.conn.execute(
            "SELECT note FROM session_notes WHERE session_id=?", (int(session_id),)
        ).fetchone()
        return "" if row is None else str(row[0])

    def notes(self, subject_id: str) -> dict[int, str]:
        """session id -> note, for every noted session of the subject."""
        return {
            int(i): str(n)
            for i, n in self.conn.execute(
                "SELECT n.session_id, n.note FROM session_notes n JOIN sessions s "
                "ON s.id = n.session_id WHERE s.subject_id=? ORDER BY n.session_id",
                (subject_id,),
            )
        }

    # -- session plans (schema 4) -----------------------------------------------------
    def assign_plan(self, subject_id: str, name: str, plan: Mapping[str, Any]) -> int:
        """Give the subject a plan (its JSON kept as assigned); the previous one ends."""
        sid = self.add_subject(subject_id) if not self.has_subject(subject_id) else subject_id
        text = dumps(dict(plan))
        self._write("UPDATE plan_assignments SET active=0 WHERE subject_id=?", (sid,))
        cur = self._write(
            "INSERT INTO plan_assignments (subject_id, plan_name, plan, assigned_at, active) "
            "VALUES (?, ?, ?, ?, 1)",
            (sid, str(name), text, self._now()),
        )
        assert cur.lastrowid is not None
        return int(cur.lastrowid)

    def active_plan(self, subject_id: str) -> dict[str, Any] | None:
        """The subject's current plan assignment: id, plan_name, plan, assigned_at; or None."""
        row = self.conn.execute(
            "SELECT id, plan_name, plan, assigned_at FROM plan_assignments "
            "WHERE subject_id=? AND active=1 ORDER BY id DESC LIMIT 1",
            (subject_id,),
        ).fetchone()
        if row is None:
            return None
        return {"id": row[0], "plan_name": row[1], "plan": json.loads(row[2]),
                "assigned_at": row[3]}  # fmt: skip

    def start_plan_step(self, assignment_id: int, step: int, session_id: int) -> int:
        """Record that ``session_id`` runs step ``step`` of the assignment; returns the attempt."""
        n = self.conn.execute(
            "SELECT coalesce(max(attempt), 0) FROM plan_steps WHERE assignment_id=? AND step=?",
            (int(assignment_id), int(step)),
        ).fetchone()[0]
        self._write(
            "INSERT INTO plan_steps (assignment_id, step, attempt, session_id, started_at) "
            "VALUES (?, ?, ?, ?, ?)",
            (int(assignment_id), int(step), int(n) + 1, int(session_id), self._now()),
        )
        return int(n) + 1

    def plan_attempts(self, assignment_id: int) -> list[dict[str, Any]]:
        """Every attempt at a step, in order: step, attempt, session_id, started_at and
        the session's status, started_at/ended_at and duration_s (the session is the
        one source of truth: a crashed attempt is ``aborted`` once :meth:`recover` ran)."""
        rows = self.conn.execute(
            "SELECT p.step, p.attempt, p.session_id, p.started_at, s.status, s.ended_at, "
            "s.duration_s FROM plan_steps p LEFT JOIN sessions s ON s.id = p.session_id "
            "WHERE p.assignment_id=? ORDER BY p.step, p.attempt",
            (int(assignment_id),),
        )
        keys = ("step", "attempt", "session_id", "started_at", "status", "ended_at",
                "duration_s")  # fmt: skip
        return [dict(zip(keys, r, strict=True)) for r in rows]

    def recorder(self, session_id: int, **options: Any) -> SessionRecorder:
        """A :class:`SessionRecorder` for ``session_id`` (options as its constructor)."""
        return SessionRecorder(self, session_id, **options)

    # -- reading recordings --------------------------------------------------------
    def _layouts(self, session_id: int) -> dict[int, Layout]:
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
        layouts = self._layouts(session_id)
        decoders: dict[int, Callable[..., Record]] = {}
        adapt_cache: dict[bytes, AdaptState] = {}
        cur = self.conn.execute(
            f"SELECT {_SAMPLE_COLUMNS} FROM samples WHERE session_id=? ORDER BY seq",
            (session_id,),
        )
        batches = self._iter_batches(session_id, layouts)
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
                decode = decoders[layout] = _decoder(layouts[layout], adapt_cache)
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

    def _batch_table(self, session_id: int) -> tuple[list[str], Iterator[list[str]]]:
        """Header and rows of ``batches.csv``: every sample of every recorded batch (the
        signal at its own rate, e.g. every EMG sample), in order (docs/data-format.md)."""
        layouts = self._layouts(session_id)
        width = {
            k: max((lay.width(k) for lay in layouts.values()), default=0)
            for k in ("position", "velocity", "force", "emg")
        }
        extra: dict[str, None] = {}
        for lay in layouts.values():
            extra.update(dict.fromkeys(lay.extra))
        header = ["tick", "t", "sample_t", "valid"]
        for k in ("position", "velocity", "force", "emg"):
            header += [f"{k}_{i}" for i in range(width[k])]
        header += [f"extra_{n}" for n in extra]
        tick_t = dict(
            self.conn.execute("SELECT seq, t FROM samples WHERE session_id=?", (session_id,))
        )

        def rows() -> Iterator[list[str]]:
            for seq, samples in self._iter_batches(session_id, layouts):
                t = tick_t.get(seq)
                for smp in samples:
                    row = [str(seq), "" if t is None else repr(t), repr(smp.t)]
                    row.append("1" if smp.valid else "0")
                    for k in ("position", "velocity", "force", "emg"):
                        arr = getattr(smp, k)
                        vals = [] if arr is None else arr.tolist()
                        row += [repr(v) for v in vals] + [""] * (width[k] - len(vals))
                    row += ["" if n not in smp.extra else repr(smp.extra[n]) for n in extra]
                    yield row

        return header, rows()

    def _iter_batches(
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
            samples.extend(_decode_batch(lay, seq, n, times, valid, data))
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
            samples=tuple(r.sample for r in records),  # type: ignore[misc]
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
            RecordedEvent(_nan_if_none(t), kind, _parse_json(data, f"session {session_id} event"))
            for t, kind, data in self.conn.execute(
                "SELECT t, kind, data FROM events WHERE session_id=? ORDER BY seq", (session_id,)
            )
        ]

    def read_param_changes(self, session_id: int) -> list[ParamChange]:
        """Logged changes; list values come back as tuples, as :class:`ParamChange` has them."""
        self.get_session(session_id)

        def value(text: str) -> Any:
            v = _parse_json(text, f"session {session_id} parameter change")
            return tuple(v) if isinstance(v, list) else v

        return [
            ParamChange(_nan_if_none(t), name, value(old), value(new), source)
            for t, name, source, old, new in self.conn.execute(
                "SELECT t, name, source, old, new FROM param_changes WHERE session_id=? "
                "ORDER BY seq",
                (session_id,),
            )
        ]

    # -- determinism support -----------------------------------------------------
    def session_digest(self, session_id: int) -> str:
        """SHA-256 over everything recorded in the session (samples, events, changes).

        Wall-clock columns and the session id are left out, so two runs with the
        same seed, script and config give the same digest.
        """
        self.get_session(session_id)
        h = hashlib.sha256()

        def feed(table: str, cols: str, order: str = "seq") -> None:
            h.update(table.encode())
            for row in self.conn.execute(
                f"SELECT {cols} FROM {table} WHERE session_id=? ORDER BY {order}", (session_id,)
            ):
                for v in row:
                    if v is None:
                        h.update(b"N")
                    elif isinstance(v, float):
                        h.update(b"F" + struct.pack("<d", v))
                    elif isinstance(v, int):
                        h.update(b"I" + str(v).encode() + b";")
                    elif isinstance(v, bytes):
                        h.update(b"B" + str(len(v)).encode() + b":" + v)
                    else:
                        s = str(v).encode()
                        h.update(b"S" + str(len(s)).encode() + b":" + s)

        layouts = self._layouts(session_id)
        h.update(dumps([(i, lay.to_json()) for i, lay in sorted(layouts.items())]).encode())
        feed("samples", _SAMPLE_COLUMNS)
        if self.conn.execute(
            "SELECT 1 FROM sample_batches WHERE session_id=? LIMIT 1", (session_id,)
        ).fetchone():  # only then: a session without batches keeps its digest
            feed("sample_batches", "seq, part, n, layout, times, valid, data", "seq, part")
        feed("events", "seq, t, kind, data")
        feed("param_changes", "seq, t, name, source, old, new")
        return h.hexdigest()

    def first_difference(self, session_a: int, session_b: int) -> str | None:
        """None if two sessions recorded the same thing, else where they first differ."""
        ra, rb = self.iter_records(session_a), self.iter_records(session_b)
        sentinel = object()
        for a, b in _zip_longest(ra, rb, sentinel):
            if a is sentinel or b is sentinel:
                longer, first = (session_b, b) if a is sentinel else (session_a, a)
                return f"session {longer} has more samples (from seq {first.seq})"
            why = _record_difference(a, b)  # type: ignore[arg-type]
            if why:
                return f"sample seq {a.seq} (t={a.t!r} s): {why}"  # type: ignore[union-attr]
        for what, read in (("event", self.read_events), ("param change", self.read_param_changes)):
            xa, xb = read(session_a), read(session_b)
            for i, (a, b) in enumerate(zip(xa, xb, strict=False)):
                if _canonical(a) != _canonical(b):
                    return f"{what} {i}: {a!r} != {b!r}"
            if len(xa) != len(xb):
                return f"{what} count differs: {len(xa)} != {len(xb)}"
        return None

    # -- CSV export ------------------------------------------------------------------
    def export_csv(
        self, session_id: int, out_dir: str | os.PathLike[str], *, free_text: bool = False
    ) -> list[Path]:
        """Write ``samples.csv``, ``events.csv``, ``param_changes.csv`` and ``session.json``,
        and ``batches.csv`` for a session with sample batches (every EMG sample).

        Exports leave the lab: IP addresses other than loopback are replaced
        by ``[address]``, and free text that a setting allowed to be stored is
        replaced by a placeholder unless ``free_text`` is True
        (:mod:`game.store.privacy`).

        Columns are documented in ``docs/data-format.md``. All four files are
        written under temporary names and renamed only once every one is
        complete, so a reader never sees half a file and a failed export (a
        damaged row, a full disk) leaves the directory as it was, without
        ``*.tmp`` files. Returns the paths written.
        """
        session = self.get_session(session_id)
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        layouts = [lay for _, lay in sorted(self._layouts(session_id).items())]
        width = {k: max((lay.width(k) for lay in layouts), default=0) for k in SEGMENTS}
        names: dict[str, dict[str, None]] = {k: {} for k in _NAMED}
        for lay in layouts:
            for k in _NAMED:
                names[k].update(dict.fromkeys(getattr(lay, k)))
        prefix = {"extra": "extra_", "signals": "signal_", "outputs": "out_"}
        header = ["t", "sample_t", "valid"]
        for k in SEGMENTS:
            if k in _NAMED:
                header += [prefix[k] + n for n in names[k]]
            else:
                col = f"adapt_{k}" if k in CHANNELS else k
                header += [f"{col}_{i}" for i in range(width[k])]
            if k == "error":
                header.append("trial_outcome")

        column = {name: i for i, name in enumerate(header)}
        i_outcome = column["trial_outcome"]

        def placement(lay: Layout) -> tuple[list[tuple[int, int]], list[tuple[int, int]], bool]:
            """(CSV column, index into the row's values) for every value of a layout.

            Returns the pairs of the stored values other than the adaptation
            state, those of the adaptation state (empty when inherited), and
            whether the row inherits the previous row's adaptation cells.
            """
            pairs, adapt = [], []
            for k, (start, _) in lay.bounds().items():
                if k in _NAMED:
                    cols = [prefix[k] + n for n in getattr(lay, k)]
                else:
                    col = f"adapt_{k}" if k in CHANNELS else k
                    cols = [f"{col}_{i}" for i in range(lay.stored(k))]
                (adapt if k in CHANNELS else pairs).extend(
                    (column[c], start + j) for j, c in enumerate(cols)
                )
            return pairs, adapt, lay.adapt_inherited

        places = {i: placement(lay) for i, lay in self._layouts(session_id).items()}
        sizes = {i: lay.size * 8 for i, lay in self._layouts(session_id).items()}
        n_cols = len(header)

        first_seq = self.conn.execute(
            "SELECT min(seq) FROM samples WHERE session_id=?", (session_id,)
        ).fetchone()[0]

        def sample_rows() -> Iterator[list[str]]:
            cur = self.conn.execute(
                f"SELECT {_SAMPLE_COLUMNS} FROM samples WHERE session_id=? ORDER BY seq",
                (session_id,),
            )
            adapt_cells: list[tuple[int, str]] = []  # the last row's adaptation columns
            for seq, t, sample_t, valid, outcome, layout, data in cur:
                if layout not in sizes or not isinstance(data, bytes) or len(data) != sizes[layout]:
                    raise CorruptStoreError(
                        f"{self.path}: session {session_id} sample {seq}: its data does not "
                        "match its layout (the row is damaged); nothing was exported"
                    )
                row = [""] * n_cols
                row[0] = repr(_nan_if_none(t))
                if valid is not None:
                    row[1] = repr(_nan_if_none(sample_t))
                    row[2] = "1" if valid else "0"
                if outcome is not None:
                    row[i_outcome] = repr(outcome)
                text = list(map(repr, np.frombuffer(data, dtype=_F64).tolist()))
                pairs, adapt_pairs, inherited = places[layout]
                for c, v in pairs:
                    row[c] = text[v]
                if inherited:
                    if seq == first_seq:
                        raise CorruptStoreError(
                            f"{self.path}: session {session_id} sample {seq} inherits an "
                            "adaptation state but is the first row"
                        )
                else:
                    adapt_cells = [(c, text[v]) for c, v in adapt_pairs]
                for c, v in adapt_cells:
                    row[c] = v
                yield row

        def event_data(data: Any) -> Any:
            return data if free_text else privacy.strip_free_text(data)

        has_batches = (
            self.conn.execute(
                "SELECT 1 FROM sample_batches WHERE session_id=? LIMIT 1", (session_id,)
            ).fetchone()
            is not None
        )
        names_out = ("samples.csv", "events.csv", "param_changes.csv", "session.json")
        if has_batches:
            names_out += ("batches.csv",)
        finals = [out / name for name in names_out]
        tmps = [p.with_name(p.name + ".tmp") for p in finals]
        try:
            _write_csv(tmps[0], header, sample_rows())
            if has_batches:
                _write_csv(tmps[4], *self._batch_table(session_id))
            _write_csv(
                tmps[1],
                ["t", "kind", "data"],
                (
                    [repr(e.t), e.kind, dumps(privacy.redact_addresses(event_data(e.data)))]
                    for e in self.read_events(session_id)
                ),
            )
            _write_csv(
                tmps[2],
                ["t", "name", "source", "old", "new"],
                (
                    [
                        repr(c.t),
                        c.name,
                        c.source,
                        *(dumps(privacy.redact_addresses(v)) for v in (c.old, c.new)),
                    ]
                    for c in self.read_param_changes(session_id)
                ),
            )
            meta = privacy.redact_addresses({**session, "schema_version": SCHEMA_VERSION})
            tmps[3].write_text(json.dumps(meta, indent=2, default=str) + "\n", encoding="utf-8")
        except BaseException:
            for tmp in tmps:
                with contextlib.suppress(OSError):  # keep the export's own error
                    tmp.unlink(missing_ok=True)
            raise
        for tmp, final in zip(tmps, finals, strict=True):
            os.replace(tmp, final)
        return finals


_UNCHECKED = object()


def _decoder(layout: Layout, adapt_cache: dict[bytes, AdaptState]) -> Callable[..., Record]:
    """A row decoder for one layout (offsets computed once).

    ``adapt_cache`` is shared by the decoders of one read, so every tick with
    the same adaptation state gets the same :class:`AdaptState` object. A
    layout with ``adapt_inherited`` takes the state of the previous record.
    """
    b = layout.bounds()
    size = layout.size * 8
    p0, p1 = b["position"]
    v0, v1 = b["velocity"]
    f0, f1 = b["force"]
    m0, m1 = b["emg"]
    x0, x1 = b["extra"]
    a0, a1 = b["difficulty"][0], b["damping"][1]
    cuts = [(b[c][0] - a0, b[c][1] - a0) for c in CHANNELS]
    r0, r1 = b["error"]
    s0, s1 = b["signals"]
    o0, o1 = b["outputs"]
    has_emg = layout.emg is not None
    extra_names, signal_names, output_names = layout.extra, layout.signals, layout.outputs
    lens = b"".join(struct.pack("<I", j - i) for i, j in cuts)
    inherited = layout.adapt_inherited
    widths = tuple(layout.width(c) for c in CHANNELS)
    checked: object = _UNCHECKED

    def decode(
        seq: int,
        t: float | None,
        sample_t: float | None,
        valid: int | None,
        outcome: float | None,
        data: bytes,
        prev: Record | None,
    ) -> Record:
        if len(data) != size:
            raise CorruptStoreError(
                f"sample {seq}: data has {len(data)} bytes, its layout needs {size}"
            )
        arr = np.frombuffer(data, dtype=_F64)
        sample = None
        if valid is not None:
            sample = Sample(
                _nan_if_none(sample_t),
                arr[p0:p1],
                arr[v0:v1],
                arr[f0:f1],
                arr[m0:m1] if has_emg else None,
                dict(zip(extra_names, arr[x0:x1].tolist(), strict=True)),
                bool(valid),
            )
        if inherited:
            nonlocal checked
            adapt = None if prev is None else prev.adapt
            if adapt is not checked:  # a shape check once per distinct state
                if adapt is None or tuple(len(adapt.get(c)) for c in CHANNELS) != widths:
                    raise CorruptStoreError(
                        f"sample {seq}: inherits the adaptation state, but the previous row "
                        "has none of that shape"
                    )
                checked = adapt
        else:
            key = lens + data[a0 * 8 : a1 * 8]
            adapt = adapt_cache.get(key)
            if adapt is None:
                vals = arr[a0:a1].tolist()
                adapt = adapt_cache[key] = AdaptState(*(tuple(vals[i:j]) for i, j in cuts))
        return Record(
            seq=seq,
            t=_nan_if_none(t),
            sample=sample,
            adapt=adapt,
            error=tuple(arr[r0:r1].tolist()),
            trial_outcome=outcome,
            signals=dict(zip(signal_names, arr[s0:s1].tolist(), strict=True)),
            outputs=dict(zip(output_names, arr[o0:o1].tolist(), strict=True)),
        )

    return decode


def _decode_batch(
    layout: Layout, seq: int, n: int, times: bytes, valid: bytes, data: bytes
) -> list[Sample]:
    """The ``n`` samples of one ``sample_batches`` row (its layout's sample segments)."""
    b = layout.bounds()
    width = b["extra"][1]  # the sample segments come first in every layout
    if len(times) != 8 * n or len(valid) != n or len(data) != 8 * n * width:
        raise CorruptStoreError(
            f"batch of tick {seq}: {len(times)}/{len(valid)}/{len(data)} bytes of times, "
            f"flags and data do not hold {n} samples of {width} values"
        )
    ts = np.frombuffer(times, dtype=_F64).tolist()
    arr = np.frombuffer(data, dtype=_F64).reshape(n, width) if n else np.zeros((0, width))
    p0, p1 = b["position"]
    v0, v1 = b["velocity"]
    f0, f1 = b["force"]
    m0, m1 = b["emg"]
    x0, x1 = b["extra"]
    names = layout.extra
    has_emg = layout.emg is not None
    return [
        Sample(
            ts[i],
            row[p0:p1],
            row[v0:v1],
            row[f0:f1],
            row[m0:m1] if has_emg else None,
            dict(zip(names, row[x0:x1].tolist(), strict=True)),
            bool(valid[i]),
        )
        for i, row in enumerate(arr)
    ]


def _write_csv(path: Path, header: list[str], rows: Iterable[list[str]]) -> Path:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        writer.writerows(rows)
    return path


def _zip_longest(a: Iterator[Any], b: Iterator[Any], fill: object) -> Iterator[tuple[Any, Any]]:
    while True:
        x, y = next(a, fill), next(b, fill)
        if x is fill and y is fill:
            return
        yield x, y


def _canonical(obj: Any) -> Any:
    """Comparable form in which NaN equals NaN and -0.0 differs from 0.0 (bitwise)."""
    if isinstance(obj, float):
        return ("f", struct.pack("<d", obj))
    if isinstance(obj, (list, tuple)):
        return tuple(_canonical(x) for x in obj)
    if isinstance(obj, Mapping):
        return tuple((k, _canonical(v)) for k, v in obj.items())
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return tuple(_canonical(getattr(obj, f.name)) for f in dataclasses.fields(obj))
    if isinstance(obj, np.ndarray):
        return ("a", obj.dtype.str, obj.shape, obj.tobytes())
    return obj


def _record_difference(a: Record, b: Record) -> str | None:
    if _canonical(a.t) != _canonical(b.t):
        return f"t {a.t!r} != {b.t!r}"
    if (a.sample is None) != (b.sample is None):
        return "one run had no device sample"
    if a.sample is not None and b.sample is not None:
        for name in ("t", "valid", "position", "velocity", "force", "emg", "extra"):
            va, vb = getattr(a.sample, name), getattr(b.sample, name)
            if _canonical(va) != _canonical(vb):
                return f"sample.{name} {va!r} != {vb!r}"
    for channel in CHANNELS:
        va, vb = a.adapt.get(channel), b.adapt.get(channel)
        if _canonical(va) != _canonical(vb):
            return f"adapt.{channel} {va!r} != {vb!r}"
    for name in ("error", "trial_outcome", "signals", "outputs"):
        va, vb = getattr(a, name), getattr(b, name)
        if _canonical(va) != _canonical(vb):
            return f"{name} {va!r} != {vb!r}"
    if (a.batch is None) != (b.batch is None):
        return "one run recorded a sample batch"
    if a.batch is not None and b.batch is not None:
        if len(a.batch) != len(b.batch):
            return f"batch of {len(a.batch)} samples != {len(b.batch)}"
        for i, (x, y) in enumerate(zip(a.batch, b.batch, strict=True)):
            if not x.equals(y):
                return f"batch sample {i} differs"
    return None


# ---------------------------------------------------------------------------
# the recorder
# ---------------------------------------------------------------------------


class SessionRecorder:
    """Buffers one session's rows and commits them in batches.

    A batch commits when ``max_interval_s`` of wall-clock time (from
    ``clock``) has passed since the last commit, or when ``max_rows`` rows are
    pending, whichever comes first; so a headless run faster than real time
    still commits every ``max_rows`` rows and a real-time run at least
    ``1 / max_interval_s`` times per second while rows arrive. A failed
    commit triggered from :meth:`record` (database locked, disk full) is
    logged and retried after ``retry_after_s``; such automatic commits wait at
    most ``busy_timeout_s`` for another process's lock, so a busy database
    never stalls the game loop for long. :meth:`flush` and :meth:`close` wait
    the store's full timeout and raise.

    A row whose adaptation state is bit for bit the previous row's leaves the
    state out (layout ``adapt_inherited``, docs/data-format.md); the first
    row a recorder writes always carries it.

    Args:
        store: the open store.
        session_id: a ``running`` session of ``store``.
        clock: wall-clock seconds (a callable or an object with ``now()``).
        max_interval_s: longest time between commits while rows arrive, s (> 0).
        max_rows: most rows (samples + events + changes) per batch (>= 1).
        max_pending: rows kept across failed commits; beyond that :meth:`record`
            raises :class:`StoreError` rather than grow without bound.
        busy_timeout_s: lock wait of an automatic commit, s.
        retry_after_s: pause after a failed automatic commit before the next try, s.
    """

    def __init__(
        self,
        store: SessionStore,
        session_id: int,
        *,
        clock: Callable[[], float] | Any = time.monotonic,
        max_interval_s: float = 0.05,
        max_rows: int = 2000,
        max_pending: int = 200_000,
        busy_timeout_s: float = 0.25,
        retry_after_s: float = 0.5,
    ) -> None:
        if not max_interval_s > 0:
            raise ValueError("max_interval_s must be > 0")
        if max_rows < 1:
            raise ValueError("max_rows must be >= 1")
        self.store = store
        self.session_id = int(session_id)
        status = store.get_session(self.session_id)["status"]
        if status != "running":
            raise StoreError(f"{store.path}: session {session_id} is {status}, not running")
        self._clock: Callable[[], float] = clock.now if hasattr(clock, "now") else clock
        self.max_interval_s = float(max_interval_s)
        self.max_rows = int(max_rows)
        self.max_pending = int(max_pending)
        self._busy_ms = max(0, int(busy_timeout_s * 1000))
        self.retry_after_s = float(retry_after_s)
        self._retry_at = -math.inf
        conn = store.conn

        def next_seq(table: str) -> int:
            row = conn.execute(
                f"SELECT coalesce(max(seq) + 1, 0) FROM {table} WHERE session_id=?",
                (self.session_id,),
            ).fetchone()
            return int(row[0])

        self._seq = next_seq("samples")
        self._event_seq = next_seq("events")
        self._change_seq = next_seq("param_changes")
        self._layouts: dict[Layout, int] = {
            v: k for k, v in store._layouts(self.session_id).items()
        }
        self._layout_rows: list[tuple[Any, ...]] = []
        self._key_ids: dict[tuple[Any, ...], int] = {}
        # the session id is a trusted int: binding one parameter fewer per row is cheaper
        self._insert_sample = (
            f"INSERT INTO samples (session_id, {_SAMPLE_COLUMNS}) "
            f"VALUES ({self.session_id:d}, ?, ?, ?, ?, ?, ?, ?)"
        )
        self._key: tuple[Any, ...] = ()
        self._layout = -1
        self._adapt_obj: AdaptState | None = None
        self._adapt_blob = b""
        self._adapt_lens: tuple[int, ...] = ()
        # the first row of a recorder carries its state (a resumed session included)
        self._has_prev = False
        self._samples: list[tuple[Any, ...]] = []
        self._batches: list[tuple[Any, ...]] = []
        self._insert_batch = (
            "INSERT INTO sample_batches (session_id, seq, part, n, layout, times, valid, data) "
            f"VALUES ({self.session_id:d}, ?, ?, ?, ?, ?, ?, ?)"
        )
        self._events: list[tuple[Any, ...]] = []
        self._changes: list[tuple[Any, ...]] = []
        self._pending = 0
        self._last_commit = self._clock()
        self._last_t: float | None = None
        self.closed = False
        #: committed batches, committed sample rows, failed commit attempts
        self.commits = 0
        self.rows_committed = 0
        self.failed_commits = 0
        self.last_error: Exception | None = None

    # -- hot path -------------------------------------------------------------
    def _layout_for(self, key: tuple[Any, ...]) -> int:
        """Layout id for a key of byte lengths and names (see :meth:`record`)."""
        layout = self._key_ids.get(key)
        if layout is not None:  # a level switching between output sets stays cheap
            return layout
        lp, lv, lf, le, ek, (ld, lt, la, lm), lerr, sk, ok, inherit = key
        lay = Layout(
            lp // 8, lv // 8, lf // 8, None if le is None else le // 8, ek,
            ld // 8, lt // 8, la // 8, lm // 8, lerr // 8, sk, ok, inherit,
        )  # fmt: skip
        layout = self._layouts.get(lay)
        if layout is None:
            layout = max(self._layouts.values(), default=-1) + 1
            self._layouts[lay] = layout
            self._layout_rows.append((self.session_id, layout, lay.to_json()))
        self._key_ids[key] = layout
        return layout

    def record(
        self,
        t: float,
        sample: Sample | None,
        adapt: AdaptState,
        result: StepResult,
        batch: Sequence[Sample] | SampleBatch | None = None,
    ) -> None:
        """Buffer one tick: the sample, the adaptation state and the level's outputs.

        ``batch``: every sample the level got this tick, oldest first (a level
        with ``wants_batches``; ``sample`` is then the batch's newest or held
        one); stored in ``sample_batches``, an empty batch too, so a replay
        hands the level the same batches again. ``result.events`` are not
        written here: the shell passes them, with its own events (pause,
        device stale), to :meth:`event`. Values are packed now, so later
        mutation of the inputs cannot change the recording.
        """
        if self.closed:
            raise StoreError(f"session {self.session_id}: the recorder is closed")
        t = float(t)
        if sample is None:
            sample_t = valid = None
            pb = vb = fb = mb = xb = b""
            le = None
            ek: tuple[str, ...] = ()
        else:
            sample_t = float(sample.t)
            valid = 1 if sample.valid else 0
            pb, vb, fb, mb, le = _sample_blobs(sample)
            x = sample.extra
            if x:
                ek = tuple(x)
                xb = self._pack_named(x, ek, "sample.extra")
            else:
                ek, xb = (), b""
        # the state mostly holds for many ticks: a row repeating the previous row's
        # state leaves it out (layout "adapt_inherited"), ~48 B of a 2-DOF tick
        if adapt is not self._adapt_obj:
            blobs = [pack_floats(adapt.get(c)) for c in CHANNELS]
            blob = b"".join(blobs)
            lens = tuple(len(b) for b in blobs)
            inherit = self._has_prev and blob == self._adapt_blob and lens == self._adapt_lens
            self._adapt_obj = adapt
            self._adapt_blob = blob
            self._adapt_lens = lens
        else:
            inherit = self._has_prev
        perf = result.perf
        x = perf.error
        rb = _packer(len(x))(*x) if x else b""
        outcome = perf.trial_outcome
        if outcome is not None:
            outcome = float(outcome)
        x = perf.signals
        if x:
            sk = tuple(x)
            sb = self._pack_named(x, sk, "perf.signals")
        else:
            sk, sb = (), b""
        x = result.outputs
        if x:
            ok = tuple(x)
            ob = self._pack_named(x, ok, "outputs")
        else:
            ok, ob = (), b""
        key = (len(pb), len(vb), len(fb), le, ek, self._adapt_lens, len(rb), sk, ok, inherit)
        if key != self._key:
            self._key = key
            self._layout = self._layout_for(key)
        seq = self._seq
        self._seq = seq + 1
        self._samples.append(
            (seq, t, sample_t, valid, outcome, self._layout,
             b"".join((pb, vb, fb, mb, xb, b"" if inherit else self._adapt_blob, rb, sb, ob)))
        )  # fmt: skip
        if batch is not None:
            self._add_batch(seq, batch)
        self._has_prev = True
        self._last_t = t
        self._pending += 1
        if self._pending >= self.max_rows or (
            self._clock() - self._last_commit >= self.max_interval_s
        ):
            self._flush(raise_errors=False)

    def _add_block(self, seq: int, block: SampleBlock) -> None:
        """Buffer one tick's block as one row, packed as arrays: the same bytes as its
        samples one by one (position, velocity, force, EMG per sample)."""
        n = len(block)
        head = block.position.tobytes() + block.velocity.tobytes() + block.force.tobytes()
        emg = block.emg.tobytes()
        width = len(emg) // n
        data = b"".join([head + emg[i : i + width] for i in range(0, len(emg), width)])
        key = (
            block.position.size * 8, block.velocity.size * 8, block.force.size * 8,
            width, (), (0, 0, 0, 0), 0, (), (), False,
        )  # fmt: skip
        valid = b"\x01" * n if block.in_order else block.valid.astype(np.uint8).tobytes()
        self._batches.append(
            (seq, 0, n, self._layout_for(key), block.times.astype(_F64).tobytes(), valid, data)
        )
        self._pending += 1

    def _add_batch(self, seq: int, batch: Sequence[Sample] | SampleBatch) -> None:
        """Buffer the rows of one tick's batch: a run of samples of one shape per row."""
        if isinstance(batch, SampleBatch):
            block = batch.block
            if block is not None and len(block) and block.emg.ndim == 2:
                self._add_block(seq, block)
                return
            batch = batch.samples
        runs: list[tuple[tuple[Any, ...], list[float], bytearray, list[bytes]]] = []
        for s in batch:
            pb, vb, fb, mb, le = _sample_blobs(s)
            x = s.extra
            ek = tuple(x) if x else ()
            xb = self._pack_named(x, ek, "sample.extra") if x else b""
            key = (len(pb), len(vb), len(fb), le, ek, (0, 0, 0, 0), 0, (), (), False)
            if not runs or runs[-1][0] != key:
                runs.append((key, [], bytearray(), []))
            run = runs[-1]
            run[1].append(float(s.t))
            run[2].append(1 if s.valid else 0)
            run[3].append(b"".join((pb, vb, fb, mb, xb)))
        if not runs:  # an empty batch is a row too: the replay gives an empty batch back
            runs.append(((0, 0, 0, None, (), (0, 0, 0, 0), 0, (), (), False), [], bytearray(), []))
        for part, (key, times, valid, blobs) in enumerate(runs):
            self._batches.append(
                (seq, part, len(times), self._layout_for(key),
                 pack_floats(times), bytes(valid), b"".join(blobs))
            )  # fmt: skip
        self._pending += len(runs)

    @staticmethod
    def _pack_named(values: Mapping[str, float], names: tuple[str, ...], what: str) -> bytes:
        try:
            return _packer(len(names))(*values.values())
        except (struct.error, TypeError) as exc:
            bad = [k for k, v in values.items() if not isinstance(v, (int, float, np.number))]
            raise TypeError(f"{what} must be numeric scalars; not numeric: {bad}") from exc

    # -- other rows -------------------------------------------------------------
    def _add_event(self, t: float, kind: str, data: Any) -> None:
        if not isinstance(kind, str) or not kind:
            raise ValueError("event kind must be a non-empty string")
        try:
            if isinstance(data, Mapping):
                data = privacy.scrub_paths(dict(data))
                if privacy.has_free_text(data):
                    data = privacy.redact_free_text(data, self.store.keep_free_text)
            text = dumps(data)
        except (TypeError, ValueError):
            # never lose an event (or crash the game) over one odd value
            text = dumps({"repr": repr(data)})
        self._events.append((self.session_id, self._event_seq, float(t), kind, text))
        self._event_seq += 1
        self._pending += 1

    def event(self, t: float, kind: str, data: Mapping[str, Any] | None = None) -> None:
        """Buffer a shell event (``pause``, ``device_stale``, ...) at session time ``t`` s."""
        if self.closed:
            raise StoreError(f"session {self.session_id}: the recorder is closed")
        self._add_event(t, kind, {} if data is None else data)
        self.maybe_flush()

    def param_change(self, change: ParamChange) -> None:
        """Buffer a logged channel or parameter change (engine, therapist or script)."""
        if self.closed:
            raise StoreError(f"session {self.session_id}: the recorder is closed")

        def text(v: Any) -> str:
            try:
                return dumps(v)
            except (TypeError, ValueError):
                return dumps(repr(v))

        self._changes.append(
            (self.session_id, self._change_seq, float(change.t), str(change.name),
             str(change.source), text(change.old), text(change.new))
        )  # fmt: skip
        self._change_seq += 1
        self._pending += 1
        self.maybe_flush()

    # -- committing -------------------------------------------------------------
    @property
    def pending(self) -> int:
        """Rows buffered but not committed yet."""
        return self._pending

    @property
    def rows_recorded(self) -> int:
        """Sample rows recorded so far (committed or pending)."""
        return self._seq

    def maybe_flush(self) -> bool:
        """Commit if rows are pending and the interval has passed (call once per frame)."""
        if self._pending and (
            self._pending >= self.max_rows
            or self._clock() - self._last_commit >= self.max_interval_s
        ):
            return self._flush(raise_errors=False)
        return False

    def flush(self) -> None:
        """Commit every pending row now; raises on database errors."""
        self._flush(raise_errors=True)

    def _flush(self, raise_errors: bool) -> bool:
        if not self._pending and not self._layout_rows:
            self._last_commit = self._clock()
            return False
        if not raise_errors and self._clock() < self._retry_at:
            if self._pending > self.max_pending:
                raise StoreError(
                    f"{self.store.path}: cannot commit session {self.session_id} "
                    f"({self._pending} rows pending): {self.last_error}"
                )
            return False  # backing off after a failed commit
        conn = self.store.conn
        short = not raise_errors and self._busy_ms != self.store.busy_timeout_ms
        samples, batches, events, changes, layouts = (
            self._samples,
            self._batches,
            self._events,
            self._changes,
            self._layout_rows,
        )
        try:
            if short:
                conn.execute(f"PRAGMA busy_timeout = {self._busy_ms:d}")
            conn.execute("BEGIN IMMEDIATE")
            try:
                if layouts:
                    conn.executemany(_INSERT_LAYOUT, layouts)
                if samples:
                    conn.executemany(self._insert_sample, samples)
                if batches:
                    conn.executemany(self._insert_batch, batches)
                if events:
                    conn.executemany(_INSERT_EVENT, events)
                if changes:
                    conn.executemany(_INSERT_CHANGE, changes)
                conn.execute(
                    "UPDATE sessions SET n_samples = n_samples + ?, last_commit_at = ? "
                    "WHERE id = ?",
                    (len(samples), self.store._now(), self.session_id),
                )
                conn.execute("COMMIT")
            except BaseException:
                if conn.in_transaction:
                    conn.execute("ROLLBACK")
                raise
        except sqlite3.OperationalError as exc:
            self.failed_commits += 1
            self.last_error = exc
            self._last_commit = self._clock()
            self._retry_at = self._last_commit + self.retry_after_s
            if raise_errors or self._pending > self.max_pending:
                raise StoreError(
                    f"{self.store.path}: cannot commit session {self.session_id} "
                    f"({self._pending} rows pending): {exc}"
                ) from exc
            log.warning(
                "%s: commit failed (%s); retrying with the next batch", self.store.path, exc
            )
            return False
        finally:
            if short:
                conn.execute(f"PRAGMA busy_timeout = {self.store.busy_timeout_ms:d}")
        self._samples, self._batches, self._events = [], [], []
        self._changes, self._layout_rows = [], []
        self._retry_at = -math.inf
        self.rows_committed += len(samples)
        self.commits += 1
        self._pending = 0
        self._last_commit = self._clock()
        return True

    def close(
        self,
        status: str = "complete",
        score: float | None = None,
        duration_s: float | None = None,
        metrics: Mapping[str, Any] | None = None,
    ) -> None:
        """Commit what is pending and end the session (``duration_s`` defaults to the last t)."""
        if self.closed:
            raise StoreError(f"session {self.session_id}: the recorder is already closed")
        self.flush()
        if duration_s is None:
            duration_s = self._last_t
        self.store.end_session(self.session_id, status, score, duration_s, metrics)
        self.closed = True

    def __enter__(self) -> SessionRecorder:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if not self.closed:
            self.close("aborted" if exc_type is not None else "complete")
