"""A failed export (damaged rows, an unwritable target) leaves the directory as it was."""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "conformance"))
import probe_level  # noqa: E402

from game import cli  # noqa: E402
from game.store import export as export_module  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]

GAME = probe_level.NAME


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def snapshot(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


@pytest.fixture
def exported(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> tuple[Path, Path, int]:
    """A recorded session, already exported once into ``out``."""
    db = tmp_path / "sessions.db"
    code, out, err = run(
        capsys, "play", GAME, "--headless", "--json", "--seconds", "2", "--seed", "3",
        "--db", str(db),
    )  # fmt: skip
    assert code == 0, err
    sid = int(json.loads(out)["session_id"])
    target = tmp_path / "out"
    code, _, err = run(capsys, "export", str(sid), "--out", str(target), "--db", str(db))
    assert code == 0, err
    assert sorted(p.name for p in target.iterdir()) == [
        "events.csv", "param_changes.csv", "samples.csv", "session.json",
    ]  # fmt: skip
    return db, target, sid


def tamper(db: Path, sql: str) -> None:
    raw = sqlite3.connect(db)
    try:
        raw.execute(sql)
        raw.commit()
    finally:
        raw.close()


@pytest.mark.parametrize(
    ("sql", "message"),
    [
        (
            "UPDATE samples SET data = substr(data, 1, 5) WHERE seq = 200",
            "does not match its layout",
        ),
        ("UPDATE samples SET data = zeroblob(8) WHERE seq = 300", "does not match its layout"),
        ("DELETE FROM samples WHERE seq = 0", "inherits"),
        ("UPDATE layouts SET spec = '{\"position\": ' WHERE id = 0", "layout 0 is damaged"),
        ("UPDATE events SET data = '{nope' WHERE seq = 1", "damaged JSON"),
        ("UPDATE sessions SET config = '[[[' ", "damaged JSON"),
    ],
    ids=["short-blob", "wrong-size-blob", "orphan-inherit", "layout", "event-json", "config-json"],
)
def test_damaged_rows_fail_the_export_in_one_line_and_change_nothing(
    capsys: pytest.CaptureFixture[str],
    exported: tuple[Path, Path, int],
    sql: str,
    message: str,
) -> None:
    db, target, sid = exported
    before = snapshot(target)
    tamper(db, sql)
    code, out, err = run(capsys, "export", str(sid), "--out", str(target), "--db", str(db))
    assert code == 2, err
    assert out == "" and err.count("\n") == 1 and message in err
    assert snapshot(target) == before  # no .tmp files, and the earlier export is intact


def _second_session(capsys: pytest.CaptureFixture[str], db: Path) -> int:
    code, out, err = run(
        capsys, "play", GAME, "--headless", "--json", "--seconds", "2", "--seed", "4",
        "--db", str(db),
    )  # fmt: skip
    assert code == 0, err
    return int(json.loads(out)["session_id"])


def test_a_rename_that_fails_midway_puts_every_file_back(
    capsys: pytest.CaptureFixture[str],
    exported: tuple[Path, Path, int],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    db, target, _ = exported
    other = _second_session(capsys, db)
    before = snapshot(target)
    real_replace = os.replace
    calls: list[str] = []

    def failing_replace(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> None:
        forward = not Path(dst).name.endswith(".tmp") and not str(src).endswith(".old.tmp")
        if Path(dst).parent == target and forward:  # a new file to its name (not a put-back)
            calls.append(Path(dst).name)
            if len(calls) == 3:  # two files of the new export are in place already
                raise OSError(28, "No space left on device")
        real_replace(src, dst)

    monkeypatch.setattr(export_module.os, "replace", failing_replace)
    code, out, err = run(capsys, "export", str(other), "--out", str(target), "--db", str(db))
    monkeypatch.undo()
    assert len(calls) == 3
    assert code == 1 and out == "" and err.count("\n") == 1 and "No space left" in err
    assert snapshot(target) == before  # still the first session's export, whole, no .tmp


def test_a_full_disk_leaves_no_temporary_files_and_the_old_export(
    capsys: pytest.CaptureFixture[str], exported: tuple[Path, Path, int]
) -> None:
    db, target, _ = exported
    other = _second_session(capsys, db)
    before = snapshot(target)
    # bytes: the samples file is larger (checked); SQLite's 32 KiB -shm file still fits
    limit = 48 << 10
    assert len(before["samples.csv"]) > limit + 8192
    # a file-size limit makes writes past it fail with EFBIG, as a full disk fails them
    code = (
        "import resource, signal, sys\n"
        "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
        f"resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))\n"
        "from game import cli\n"
        "sys.exit(cli.main(sys.argv[1:]))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, "export", str(other), "--out", str(target), "--db", str(db)],
        capture_output=True, text=True, timeout=300, cwd=ROOT,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )  # fmt: skip
    assert proc.returncode == 1, proc.stderr
    assert proc.stdout == "" and proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert "File too large" in proc.stderr
    assert snapshot(target) == before


def test_a_failed_export_into_a_new_folder_leaves_no_folder(
    capsys: pytest.CaptureFixture[str], exported: tuple[Path, Path, int], tmp_path: Path
) -> None:
    db, _, sid = exported
    tamper(db, "UPDATE samples SET data = zeroblob(8) WHERE seq = 300")
    fresh = tmp_path / "new-export"
    code, out, err = run(capsys, "export", str(sid), "--out", str(fresh), "--db", str(db))
    assert code == 2 and err.count("\n") == 1
    assert not fresh.exists()


def test_files_named_like_temporaries_are_the_users_and_stay(
    capsys: pytest.CaptureFixture[str], exported: tuple[Path, Path, int]
) -> None:
    db, target, sid = exported
    (target / "session.json.tmp").mkdir()
    (target / "samples.csv.tmp").write_text("mine\n", encoding="utf-8")
    code, _, err = run(capsys, "export", str(sid), "--out", str(target), "--db", str(db))
    assert code == 0, err
    assert (target / "session.json.tmp").is_dir()
    assert (target / "samples.csv.tmp").read_text(encoding="utf-8") == "mine\n"
    assert not [p for p in target.iterdir() if p.name.startswith(".")]


def test_a_directory_in_the_place_of_an_export_file_fails_before_writing(
    capsys: pytest.CaptureFixture[str], exported: tuple[Path, Path, int]
) -> None:
    db, target, sid = exported
    (target / "events.csv").unlink()
    (target / "events.csv").mkdir()
    before = snapshot_names(target)
    code, out, err = run(capsys, "export", str(sid), "--out", str(target), "--db", str(db))
    assert code == 1 and out == "" and err.count("\n") == 1 and "events.csv" in err
    assert snapshot_names(target) == before


def snapshot_names(directory: Path) -> dict[str, bytes | None]:
    return {p.name: None if p.is_dir() else p.read_bytes() for p in sorted(directory.iterdir())}


def test_damaged_config_json_fails_sessions_in_one_line(
    capsys: pytest.CaptureFixture[str], exported: tuple[Path, Path, int]
) -> None:
    db, _, _ = exported
    tamper(db, "UPDATE sessions SET metrics = 'not json'")
    code, out, err = run(capsys, "sessions", "--db", str(db))
    assert code == 2 and out == "" and err.count("\n") == 1 and "damaged JSON" in err
