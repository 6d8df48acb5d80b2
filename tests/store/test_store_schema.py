"""Opening, schema versions, migrations and refusing files that are not ours."""

from __future__ import annotations

import hashlib
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from game import store as store_mod
from game.store import (
    SCHEMA_VERSION,
    CorruptStoreError,
    SchemaVersionError,
    SessionStore,
    StoreError,
    default_db_path,
    migrate,
)


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_new_file_is_wal_at_the_latest_version(tmp_path: Path) -> None:
    db = tmp_path / "sub" / "dir" / "sessions.db"
    with SessionStore(db) as store:
        assert store.schema_version == SCHEMA_VERSION
        assert store.integrity_check() == ["ok"]
    raw = sqlite3.connect(db)
    try:
        assert raw.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert raw.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
        tables = {r[0] for r in raw.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    finally:
        raw.close()
    assert {"subjects", "subject_state", "sessions", "samples", "events", "param_changes"} <= (
        tables
    )


def test_empty_file_is_initialised(tmp_path: Path) -> None:
    db = tmp_path / "empty.db"
    db.touch()
    with SessionStore(db) as store:
        assert store.schema_version == SCHEMA_VERSION


def test_version_1_file_is_migrated_keeping_its_data(tmp_path: Path) -> None:
    db = tmp_path / "old.db"
    conn = sqlite3.connect(db, isolation_level=None)
    assert migrate(conn, target=1) == 1
    conn.execute("INSERT INTO subjects VALUES ('S01', '2025-01-01T00:00:00+00:00')")
    conn.execute(
        "INSERT INTO sessions (subject_id, game, device, protocol, seed, config, started_at, "
        "ended_at, status, score, duration_s, metrics) VALUES ('S01', 'tunnels', 'sim', "
        "'training', 3, '{}', '2025-01-01T00:00:00+00:00', '2025-01-01T00:10:00+00:00', "
        "'complete', 12.5, 600.0, '{}')"
    )
    conn.execute(
        "INSERT INTO sessions (subject_id, game, device, protocol, seed, config, started_at, "
        "status) VALUES ('S01', 'tunnels', 'sim', 'training', 4, '{}', "
        "'2025-01-02T00:00:00+00:00', 'running')"
    )
    layout = store_mod.Layout(position=1, velocity=1, force=1)
    conn.execute("INSERT INTO layouts VALUES (2, 0, ?)", (layout.to_json(),))
    for i in range(3):
        data = np.array([i, 0.0, 0.0]).tobytes()
        conn.execute(
            "INSERT INTO samples VALUES (2, ?, ?, ?, 1, NULL, 0, ?)", (i, i * 0.1, i * 0.1, data)
        )
    assert conn.execute("PRAGMA user_version").fetchone()[0] == 1
    conn.close()

    with SessionStore(db) as store:
        assert store.schema_version == SCHEMA_VERSION
        done, left = store.list_sessions("S01")
        assert (done["status"], done["score"], done["n_samples"]) == ("complete", 12.5, 0)
        # a v1 file has no writer column: its running session cannot be alive
        assert store.recovered == [2]
        assert (left["status"], left["n_samples"]) == ("aborted", 3)
        assert left["duration_s"] == pytest.approx(0.2)
        assert [s.position[0] for s in store.read_samples(2)] == [0.0, 1.0, 2.0]
        assert store.integrity_check() == ["ok"]


def test_newer_schema_is_refused_and_untouched(tmp_path: Path) -> None:
    db = tmp_path / "future.db"
    with SessionStore(db) as store:
        store.add_subject("S01")
    raw = sqlite3.connect(db)
    raw.execute("PRAGMA journal_mode=DELETE")  # fold the WAL in, so the file alone is the db
    raw.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 5}")
    raw.close()
    before = digest(db)
    with pytest.raises(SchemaVersionError) as err:
        SessionStore(db)
    msg = str(err.value)
    assert str(db) in msg and "newer" in msg and str(SCHEMA_VERSION + 5) in msg
    assert digest(db) == before
    assert not db.with_name(db.name + "-wal").exists()


@pytest.mark.parametrize(
    "content",
    [
        np.random.default_rng(1).bytes(4096),
        b"SQLite format 3\x00" + np.random.default_rng(2).bytes(8192),
        b"not a database at all\n",
    ],
    ids=["random", "sqlite-header-then-garbage", "text"],
)
def test_corrupt_file_gets_a_clear_error_and_is_never_overwritten(
    tmp_path: Path, content: bytes
) -> None:
    db = tmp_path / "broken.db"
    db.write_bytes(content)
    with pytest.raises(CorruptStoreError) as err:
        SessionStore(db)
    assert str(db) in str(err.value)
    assert "untouched" in str(err.value)
    assert db.read_bytes() == content


def test_foreign_sqlite_database_is_refused(tmp_path: Path) -> None:
    db = tmp_path / "other.db"
    raw = sqlite3.connect(db)
    raw.execute("CREATE TABLE invoices (id INTEGER)")
    raw.commit()
    raw.close()
    before = digest(db)
    with pytest.raises(CorruptStoreError, match="not a motortrain session store"):
        SessionStore(db)
    assert digest(db) == before


def test_directory_is_refused(tmp_path: Path) -> None:
    with pytest.raises(StoreError, match="is a directory"):
        SessionStore(tmp_path)


def test_failed_migration_rolls_back(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    db = tmp_path / "v1.db"
    conn = sqlite3.connect(db, isolation_level=None)
    migrate(conn, target=1)
    conn.close()
    broken = (*store_mod.MIGRATIONS[1], "THIS IS NOT SQL")
    monkeypatch.setattr(store_mod.schema, "MIGRATIONS", (store_mod.MIGRATIONS[0], broken))
    with pytest.raises(StoreError):
        SessionStore(db)
    raw = sqlite3.connect(db)
    try:
        assert raw.execute("PRAGMA user_version").fetchone()[0] == 1
        cols = [r[1] for r in raw.execute("PRAGMA table_info(sessions)")]
    finally:
        raw.close()
    assert "writer" not in cols  # the half-done migration left nothing behind


def test_default_db_path(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("MOTORTRAIN_DB", str(tmp_path / "x.db"))
    assert default_db_path() == tmp_path / "x.db"
    monkeypatch.delenv("MOTORTRAIN_DB")
    path = default_db_path()
    assert path.name == "sessions.db" and path.parent.name == "motortrain"


def test_recovery_waits_for_a_busy_writer(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    raw = sqlite3.connect(db, isolation_level=None)
    with SessionStore(db) as store:
        sid = store.start_session("S01", "probe", "sim", "training", 1, {})
    raw.execute("UPDATE sessions SET writer = NULL")  # its writer is unknown: gone
    raw.execute("BEGIN IMMEDIATE")  # another process is mid-commit
    try:
        with SessionStore(db, busy_timeout_s=0.05) as store:
            assert store.recovered == []
            assert store.get_session(sid)["status"] == "running"
    finally:
        raw.execute("ROLLBACK")
        raw.close()
    with SessionStore(db) as store:
        assert store.recovered == [sid]
        assert store.get_session(sid)["status"] == "aborted"
