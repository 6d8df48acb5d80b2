"""The session store: one SQLite file (WAL) per user with subjects, sessions and recordings.

Split by concern, lowest first: :mod:`~game.store.errors`, :mod:`~game.store.schema`
(tables and migrations), :mod:`~game.store.subjects` (pseudonymous IDs),
:mod:`~game.store.privacy` (what may be stored and exported),
:mod:`~game.store.liveness` (crash recovery), :mod:`~game.store.records` (row
packing and decoding), :mod:`~game.store.db` (the tables), then what builds on
their public interface: :mod:`~game.store.recorder`, :mod:`~game.store.export`,
:mod:`~game.store.digest`, and :class:`SessionStore`, which puts them together.
The names below are the store's public interface; every table and CSV column is
documented in ``docs/data-format.md``.

Durability: WAL with ``synchronous=NORMAL``. A committed batch survives the
writer being killed (``kill -9``); after a power cut the last few batches may
be lost but the file stays consistent.
"""

from game.store.db import DB_ENV, StoreTables, default_db_path, recording_loader
from game.store.errors import (
    CorruptStoreError,
    FreeTextRefused,
    SchemaVersionError,
    StoreError,
    SubjectIdError,
)
from game.store.recorder import SessionRecorder
from game.store.records import SEGMENTS, Layout, Record, RecordedEvent, dumps, pack_floats
from game.store.schema import (
    APP_NAME,
    FULL_CHECK_MAX_BYTES,
    MIGRATIONS,
    PAGE_SIZE,
    SCHEMA_VERSION,
    STATUSES,
    migrate,
)
from game.store.session_store import SessionStore
from game.store.subjects import SUBJECT_ID_PATTERN, check_subject_id_syntax, validate_subject_id

__all__ = [
    "APP_NAME",
    "DB_ENV",
    "FULL_CHECK_MAX_BYTES",
    "MIGRATIONS",
    "PAGE_SIZE",
    "SCHEMA_VERSION",
    "SEGMENTS",
    "STATUSES",
    "SUBJECT_ID_PATTERN",
    "CorruptStoreError",
    "FreeTextRefused",
    "Layout",
    "Record",
    "RecordedEvent",
    "SchemaVersionError",
    "SessionRecorder",
    "SessionStore",
    "StoreError",
    "StoreTables",
    "SubjectIdError",
    "check_subject_id_syntax",
    "default_db_path",
    "dumps",
    "migrate",
    "pack_floats",
    "recording_loader",
    "validate_subject_id",
]
