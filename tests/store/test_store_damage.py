"""A damaged session database is refused untouched; a read-only one is still read.

Real files: each test records a short session with the CLI, then damages
(or write-protects) the file and runs the CLI commands a lab would run.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sqlite3
import stat
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "conformance"))
import probe_level  # noqa: E402

from game import cli  # noqa: E402
from game import store as store_mod  # noqa: E402
from game.store import PAGE_SIZE, CorruptStoreError, SessionStore  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
GAME = probe_level.NAME
PAGE = PAGE_SIZE  # the page size the store gives a new file


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def record(capsys: pytest.CaptureFixture[str], db: Path, seconds: str = "3") -> int:
    code, out, err = run(
        capsys, "play", GAME, "--headless", "--json", "--seconds", seconds, "--seed", "5",
        "--db", str(db),
    )  # fmt: skip
    assert code == 0, err
    return int(json.loads(out)["session_id"])


def damage_page(db: Path, page: int, seed: int = 0) -> None:
    """Overwrite one whole page (numbered from 0) with random bytes."""
    data = bytearray(db.read_bytes())
    assert len(data) >= (page + 1) * PAGE
    data[page * PAGE : (page + 1) * PAGE] = np.random.default_rng(seed).bytes(PAGE)
    db.write_bytes(bytes(data))


@pytest.fixture
def damaged_db(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> Path:
    db = tmp_path / "sessions.db"
    record(capsys, db)
    raw = sqlite3.connect(db, isolation_level=None)
    raw.execute("VACUUM")  # a page layout that does not depend on commit timing
    raw.close()
    pages = db.stat().st_size // PAGE
    assert pages >= 8, "the session should span several pages"
    damage_page(db, pages // 2)
    raw = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        assert raw.execute("PRAGMA integrity_check").fetchall() != [("ok",)]
    except sqlite3.DatabaseError:
        pass  # "malformed": damaged as intended
    finally:
        raw.close()
    return db


@pytest.mark.parametrize(
    "argv",
    [
        ["play", GAME, "--headless", "--seconds", "1"],
        ["sessions"],
        ["sessions", "--json"],
        ["export", "1", "--out", "OUT"],
        ["db", "check"],
        ["subjects", "add", "S014"],
    ],
    ids=["play", "sessions", "sessions-json", "export", "db-check", "subjects-add"],
)
def test_damaged_file_is_refused_and_left_untouched(
    capsys: pytest.CaptureFixture[str], damaged_db: Path, argv: list[str]
) -> None:
    before = sha256(damaged_db)
    argv = [str(damaged_db.parent / "out") if a == "OUT" else a for a in argv]
    code, out, err = run(capsys, *argv, "--db", str(damaged_db))
    assert code == 2, (out, err)
    assert out == ""
    assert err.count("\n") == 1 and "damaged session database" in err and str(damaged_db) in err
    assert "untouched" in err
    assert sha256(damaged_db) == before
    assert not (damaged_db.parent / "out" / "samples.csv.tmp").exists()


def test_every_page_damaged_in_turn_is_refused_untouched(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """Any page but the header page (whose damage is 'not a database', also refused)."""
    clean = tmp_path / "clean.db"
    record(capsys, clean, seconds="1")
    raw = sqlite3.connect(clean, isolation_level=None)
    raw.execute("VACUUM")  # no free pages, whose content no check can judge
    assert raw.execute("PRAGMA freelist_count").fetchone()[0] == 0
    raw.close()
    pages = clean.stat().st_size // PAGE
    for page in range(1, pages):
        db = tmp_path / f"p{page}.db"
        shutil.copyfile(clean, db)
        damage_page(db, page, seed=page)
        before = sha256(db)
        try:
            SessionStore(db).close()
        except CorruptStoreError as exc:
            assert "damaged" in str(exc) or "not a" in str(exc)
        else:
            pytest.fail(f"page {page}: damage was not detected")
        assert sha256(db) == before, f"page {page}: the file was changed"


def _damage_index_only(db: Path) -> None:
    """Make the sessions index disagree with its table: only the full check sees it."""
    raw = sqlite3.connect(db)
    try:
        raw.execute("PRAGMA writable_schema=ON")
        raw.execute(
            "UPDATE sqlite_master SET sql=replace(sql, '(subject_id, started_at)', "
            "'(game, started_at)') WHERE name='sessions_by_subject'"
        )
        raw.commit()
    finally:
        raw.close()
    raw = sqlite3.connect(db)
    try:
        assert raw.execute("PRAGMA quick_check").fetchall() == [("ok",)]
        assert raw.execute("PRAGMA integrity_check").fetchall() != [("ok",)]
    finally:
        raw.close()


def test_large_files_get_the_quick_check_and_db_check_the_full_one(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    db = tmp_path / "sessions.db"
    record(capsys, db, seconds="1")
    _damage_index_only(db)
    before = sha256(db)
    # a small file gets the full check on opening
    code, _, err = run(capsys, "sessions", "--db", str(db))
    assert code == 2 and "integrity_check" in err
    # "large": the quick check passes, the listing works read-only
    monkeypatch.setattr(store_mod.schema, "FULL_CHECK_MAX_BYTES", 0)
    with SessionStore(db, read_only=True) as store:
        assert len(store.list_sessions()) == 1
    code, _, err = run(capsys, "db", "check", "--db", str(db))
    assert code == 2 and err.count("\n") == 1 and "integrity_check" in err
    assert sha256(db) == before


def test_db_check_of_a_sound_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    db = tmp_path / "sessions.db"
    record(capsys, db, seconds="1")
    before = sha256(db)
    code, out, err = run(capsys, "db", "check", "--db", str(db))
    assert code == 0, err
    assert out.startswith(f"{db}: ok (schema {store_mod.SCHEMA_VERSION}, 1 sessions")
    assert sha256(db) == before
    code, out, err = run(capsys, "db", "check", "--db", str(tmp_path / "missing.db"))
    assert code == 2 and "no session database" in err
    assert not (tmp_path / "missing.db").exists()


# -- read-only files ------------------------------------------------------------------


def _other_user_prefix() -> list[str]:
    """A command prefix that runs the CLI with file modes applied to it.

    Root ignores file modes through its DAC capabilities, so as root the CLI
    runs as root without CAP_DAC_OVERRIDE and CAP_DAC_READ_SEARCH (``setpriv``):
    a 0444 file and a 0555 directory then refuse it as they refuse any user,
    while the clone stays readable even in a directory only its owner may
    enter (a 0700 checkout); the test gives the database to another user, so
    that root is refused as anyone else would be. Skipped where that cannot be
    arranged, saying why.
    """
    if os.name != "posix":
        pytest.skip("file modes are POSIX")
    if os.geteuid() != 0:
        return []
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        pytest.skip("running as root without setpriv: file modes cannot be tested")
    drop = "-dac_override,-dac_read_search"
    prefix = [setpriv, f"--bounding-set={drop}", f"--inh-caps={drop}", "--"]
    with tempfile.TemporaryDirectory() as tmp:
        locked = Path(tmp) / "locked"
        locked.write_text("")
        locked.chmod(0o444)
        probe = subprocess.run(
            [*prefix, sys.executable, "-c", f"open({str(locked)!r}, 'a')"],
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
    if "PermissionError" not in probe.stderr:
        pytest.skip(f"cannot drop root's file-mode override here: {probe.stderr.strip()}")
    return prefix


@pytest.fixture
def shared_dir() -> Iterator[Path]:
    """A directory every user can enter (pytest's tmp dirs are private to their owner)."""
    d = Path(tempfile.mkdtemp(prefix="motortrain-ro-"))
    d.chmod(0o755)
    try:
        yield d
    finally:
        for p in (d, *d.rglob("*")):
            if p.is_dir():
                p.chmod(0o755)
        shutil.rmtree(d)


def _cli(prefix: list[str], argv: list[str]) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy", HOME="/nonexistent")
    return subprocess.run(
        [*prefix, sys.executable, str(ROOT / "main.py"), *argv],
        capture_output=True, text=True, timeout=300, env=env, cwd=ROOT,
    )  # fmt: skip


@pytest.mark.parametrize("protect", ["file-0444", "read-only-directory"])
def test_read_only_database_still_lists_and_exports(
    capsys: pytest.CaptureFixture[str], shared_dir: Path, protect: str
) -> None:
    data = shared_dir / "data"
    data.mkdir()
    db = data / "sessions.db"
    sid = record(capsys, db, seconds="1")
    out = shared_dir / "out"
    out.mkdir()
    out.chmod(0o777)
    db.chmod(0o444)
    if protect == "read-only-directory":
        data.chmod(0o555)
    before = sha256(db)
    user = _other_user_prefix()
    if user:  # root without the override: the file and folder belong to someone else
        for path in (db, data):
            os.chown(path, 65534, 65534)
    listing = _cli(user, ["sessions", "--json", "--db", str(db)])
    assert listing.returncode == 0, listing.stderr
    rows = json.loads(listing.stdout)
    assert [r["id"] for r in rows] == [sid] and rows[0]["status"] == "complete"
    export = _cli(user, ["export", str(sid), "--out", str(out), "--db", str(db)])
    assert export.returncode == 0, export.stderr
    assert (out / "samples.csv").read_text(encoding="utf-8").count("\n") > 100
    check = _cli(user, ["db", "check", "--db", str(db)])
    assert check.returncode == 0, check.stderr
    subjects = _cli(user, ["subjects", "list", "--db", str(db)])
    assert subjects.returncode == 0, subjects.stderr
    assert sha256(db) == before
    assert sorted(p.name for p in data.iterdir()) == ["sessions.db"]  # no -wal or -shm left
    assert stat.S_IMODE(db.stat().st_mode) == 0o444


def test_read_only_store_refuses_writes(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    db = tmp_path / "sessions.db"
    record(capsys, db, seconds="1")
    before = sha256(db)
    with SessionStore(db, read_only=True) as store:
        assert store.read_only and len(store.list_sessions()) == 1
        with pytest.raises(store_mod.StoreError, match="read-only"):
            store.add_subject("S014")
    assert sha256(db) == before
    with pytest.raises(store_mod.StoreError, match="no session database"):
        SessionStore(tmp_path / "missing.db", read_only=True)


# -- things that are not database files --------------------------------------------------


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this platform")
@pytest.mark.parametrize(
    "command", [["sessions"], ["export", "1", "--out", "OUT"], ["db", "check"]]
)
def test_a_fifo_as_database_is_refused_without_waiting(tmp_path: Path, command: list[str]) -> None:
    fifo = tmp_path / "sessions.db"
    os.mkfifo(fifo)
    argv = [str(tmp_path / "out") if a == "OUT" else a for a in command]
    proc = _cli([], [*argv, "--db", str(fifo)])  # a subprocess: a hang fails, not stalls
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert stat.S_ISFIFO(fifo.stat().st_mode)


@pytest.mark.parametrize("command", [["sessions"], ["db", "check"], ["play", GAME, "--headless"]])
def test_a_header_only_file_is_damaged_for_every_command(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, command: list[str]
) -> None:
    db = tmp_path / "trunc.db"
    db.write_bytes(b"SQLite format 3\x00")
    code, out, err = run(capsys, *command, "--db", str(db))
    assert code == 2 and out == "" and err.count("\n") == 1 and "damaged" in err
    assert db.read_bytes() == b"SQLite format 3\x00"


def test_dev_zero_as_database_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero here")
    code, _, err = run(capsys, "sessions", "--db", "/dev/zero")
    assert code == 2 and "not a regular file" in err


def test_a_damaged_file_with_a_leftover_wal_keeps_both_untouched(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """A crash leaves committed rows in ``-wal``; closing a writable connection would
    fold them into the (damaged) file. The check must not do that."""
    live = tmp_path / "live.db"
    record(capsys, live)
    raw = sqlite3.connect(live, isolation_level=None)
    raw.execute("PRAGMA wal_autocheckpoint=0")
    raw.execute("UPDATE sessions SET score = 42")  # a committed change, still in the WAL
    db = tmp_path / "crashed.db"
    shutil.copyfile(live, db)  # the files as a killed writer leaves them
    shutil.copyfile(live.with_name("live.db-wal"), db.with_name("crashed.db-wal"))
    raw.close()
    damage_page(db, db.stat().st_size // PAGE // 2)
    wal = db.with_name("crashed.db-wal")
    before = (sha256(db), sha256(wal))
    for argv in (["sessions"], ["play", GAME, "--headless", "--seconds", "1"], ["db", "check"]):
        code, _, err = run(capsys, *argv, "--db", str(db))
        assert code == 2 and "damaged" in err, (argv, err)
        assert wal.exists() and (sha256(db), sha256(wal)) == before, argv


def test_a_new_store_has_8_kib_pages_and_an_old_file_keeps_its_own(tmp_path: Path) -> None:
    with SessionStore(tmp_path / "new.db") as store:
        assert store.conn.execute("PRAGMA page_size").fetchone()[0] == PAGE_SIZE == 8192
    old = tmp_path / "old.db"
    with SessionStore(old):
        pass
    raw = sqlite3.connect(old)
    raw.execute("PRAGMA journal_mode=DELETE")
    raw.execute("PRAGMA page_size=4096")
    raw.execute("VACUUM")  # the file as an older version wrote it
    raw.close()
    with SessionStore(old) as store:
        assert store.conn.execute("PRAGMA page_size").fetchone()[0] == 4096
        sid = store.start_session(None, "g", "sim", "training", 1, {})
        assert store.get_session(sid)["status"] == "running"
