"""The database schema: its tables as migrations, the version, and how a file is upgraded.

Every table and column is documented in ``docs/data-format.md``. A migration and
its version bump commit together, so an interrupted upgrade leaves the previous
version intact.
"""

from __future__ import annotations

import sqlite3

APP_NAME = "motortrain"


SQLITE_MAGIC = b"SQLite format 3\x00"


STATUSES = ("running", "complete", "aborted")  # sessions.status values


#: page size of a new session database, bytes (an existing file keeps its own)
PAGE_SIZE = 8192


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


OUR_TABLES = {"subjects", "subject_state", "sessions", "samples", "events", "param_changes"}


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
