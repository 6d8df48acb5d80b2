"""Commands that only read: they work on a database that cannot be written, never call a
healthy file damaged, and never create anything: no database for a mistyped ``--db``,
no folders, no ``-wal`` or ``-shm`` file beside a damaged file.
"""

from __future__ import annotations

import os
import stat
import sys
from pathlib import Path

import pytest
from test_store_damage import (  # the same set-up as the damage tests
    _cli,
    _other_user_prefix,
    damaged_db,  # noqa: F401  (a fixture)
    record,
    run,
    sha256,
    shared_dir,  # noqa: F401  (a fixture)
)

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "conformance"))
import probe_level  # noqa: E402

GAME = probe_level.NAME

#: every command that only reads the database (``OUT`` becomes a folder of the test's)
READERS = {
    "sessions": ["sessions"],
    "sessions-json": ["sessions", "--json"],
    "export": ["export", "1", "--out", "OUT"],
    "db-check": ["db", "check"],
    "subjects-list": ["subjects", "list"],
    "report": ["report", "--subject", "S014", "--out", "OUT/report.pdf"],
    "plan-show": ["plan", "show", "--subject", "S014"],
    "preset-show": ["preset", "show", "tunnels", "--subject", "S014"],
}


def argv_for(name: str, out: Path) -> list[str]:
    return [a.replace("OUT", str(out)) for a in READERS[name]]


def alone(db: Path) -> Path:
    """``db`` without the empty -wal and -shm files the fixture's own check left beside it
    (SQLite's reader made them: the very thing the commands must not do)."""
    wal = Path(f"{db}-wal")
    if wal.exists():
        assert wal.stat().st_size == 0
        wal.unlink()
    Path(f"{db}-shm").unlink(missing_ok=True)
    assert sorted(p.name for p in db.parent.iterdir()) == [db.name]
    return db


@pytest.mark.parametrize("name", list(READERS))
def test_a_mistyped_db_creates_no_folder_and_no_database(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, name: str
) -> None:
    typo = tmp_path / "typo" / "x.db"
    code, out, err = run(capsys, *argv_for(name, tmp_path / "out"), "--db", str(typo))
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "no session database" in err and "nothing was created" in err
    assert not (tmp_path / "typo").exists()
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("name", list(READERS))
def test_nothing_is_created_beside_a_damaged_file(
    capsys: pytest.CaptureFixture[str], damaged_db: Path, name: str  # noqa: F811
) -> None:
    alone(damaged_db)
    assert damaged_db.read_bytes()[18:20] == b"\x02\x02"  # a WAL file, whose readers make -shm
    before = sha256(damaged_db)
    out_dir = damaged_db.parent / "out"
    code, out, err = run(capsys, *argv_for(name, out_dir), "--db", str(damaged_db))
    assert code == 2 and out == "" and err.count("\n") == 1 and "damaged" in err
    assert sha256(damaged_db) == before
    assert sorted(p.name for p in damaged_db.parent.iterdir()) == ["sessions.db"]


def test_play_creates_nothing_beside_a_damaged_file(
    capsys: pytest.CaptureFixture[str], damaged_db: Path  # noqa: F811
) -> None:
    alone(damaged_db)
    code, _, err = run(capsys, "play", GAME, "--headless", "--seconds", "0.5", "--db",
                       str(damaged_db))  # fmt: skip
    assert code == 2 and "damaged" in err
    assert sorted(p.name for p in damaged_db.parent.iterdir()) == ["sessions.db"]


# -- a healthy database that cannot be written ---------------------------------------------


def _subject_with_a_plan_and_a_preset(capsys: pytest.CaptureFixture[str], db: Path) -> int:
    assert run(capsys, "subjects", "add", "S014", "--db", str(db))[0] == 0
    code, out, err = run(
        capsys, "play", GAME, "--headless", "--json", "--seconds", "1", "--seed", "5",
        "--subject", "S014", "--db", str(db),
    )  # fmt: skip
    assert code == 0, err
    code, _, err = run(capsys, "plan", "assign", "tunnels-pre-train-post", "--subject", "S014",
                       "--db", str(db))  # fmt: skip
    assert code == 0, err
    code, _, err = run(capsys, "preset", "set", "tunnels", "--subject", "S014", "rest_s=5",
                       "--db", str(db))  # fmt: skip
    assert code == 0, err
    return 1


@pytest.mark.parametrize("protect", ["file-0444", "read-only-directory"])
def test_report_plan_and_preset_show_work_on_a_read_only_database(
    capsys: pytest.CaptureFixture[str], shared_dir: Path, protect: str  # noqa: F811
) -> None:
    data = shared_dir / "data"
    data.mkdir()
    db = data / "sessions.db"
    _subject_with_a_plan_and_a_preset(capsys, db)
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
    report = _cli(user, ["report", "--subject", "S014", "--out", str(out / "r.pdf"),
                         "--db", str(db)])  # fmt: skip
    assert report.returncode == 0, report.stderr
    assert (out / "r.pdf").read_bytes()[:5] == b"%PDF-"
    plan = _cli(user, ["plan", "show", "--subject", "S014", "--db", str(db)])
    assert plan.returncode == 0, plan.stderr
    assert "today (plan day 1):" in plan.stdout
    preset = _cli(user, ["preset", "show", "tunnels", "--subject", "S014", "--db", str(db)])
    assert preset.returncode == 0, preset.stderr
    assert "current: rest_s=5" in preset.stdout
    # a command that writes says the file cannot be written, never that it is damaged
    add = _cli(user, ["subjects", "add", "S015", "--db", str(db)])
    assert add.returncode == 1 and add.stderr.count("\n") == 1
    assert "cannot be written" in add.stderr and "damaged" not in add.stderr
    for result in (report, plan, preset, add):
        assert "damaged" not in result.stderr
    assert sha256(db) == before
    assert sorted(p.name for p in data.iterdir()) == ["sessions.db"]  # no -wal or -shm left
    assert stat.S_IMODE(db.stat().st_mode) == 0o444


def test_subjects_list_of_a_fresh_install_says_there_is_no_database(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    default = tmp_path / "data" / "sessions.db"
    monkeypatch.setenv("MOTORTRAIN_DB", str(default))
    code, _, err = run(capsys, "subjects", "list")
    assert code == 2 and "no session database" in err
    assert not default.parent.exists()
    record(capsys, default)  # the first recorded session creates it
    assert run(capsys, "sessions")[0] == 0
