"""Inputs that used to end in a traceback or exit 1: each is one line on stderr and exit 2,
with nothing created or changed.

- a TOML integer of 5,001 digits (Python's ``int()`` refuses more than 4,300) in a
  config, a script, a study spec and a plan;
- plan files read like every other TOML file: deep nesting, ``/dev/zero``, a FIFO,
  over 1 MiB;
- a database locked by another writer: a bounded wait, then who holds it;
- a damaged database whose integrity message is not UTF-8;
- ``--db`` that is a directory, a link to nothing, ``/proc/self/mem`` or a name too
  long for the system; a ``robot=`` host that does not resolve; an LSL stream with
  another EMG channel count than the game's.
"""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "conformance"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "store"))
import probe_level  # noqa: E402

from game import cli  # noqa: E402
from game.store import db as db_module  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
GAME = probe_level.NAME
DIGITS = "1" * 5001  # past sys.get_int_max_str_digits() (4300 by default)


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def one_line_usage(code: int, err: str, *words: str) -> None:
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for word in words:
        assert word in err, err


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def record(capsys: pytest.CaptureFixture[str], db: Path) -> int:
    code, out, err = run(
        capsys, "play", GAME, "--headless", "--json", "--seconds", "1", "--seed", "5",
        "--db", str(db),
    )  # fmt: skip
    assert code == 0, err
    return int(json.loads(out)["session_id"])


# -- a TOML integer of 5,001 digits ------------------------------------------------------


@pytest.mark.parametrize("option", ["--config", "--script"])
def test_a_5001_digit_integer_in_a_config_or_script_is_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, option: str
) -> None:
    p = tmp_path / "long.toml"
    p.write_text(f"amplitude = {DIGITS}\n", encoding="utf-8")
    code, out, err = run(capsys, "play", GAME, "--headless", "--no-record", option, str(p))
    assert out == ""
    one_line_usage(code, err, "long.toml", "not valid TOML", "too many digits")


def test_a_5001_digit_integer_in_a_study_spec_is_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    p = tmp_path / "study.toml"
    p.write_text(f'[study]\nname = "x"\nseed = {DIGITS}\n', encoding="utf-8")
    out_dir = tmp_path / "out"
    code, out, err = run(capsys, "study", str(p), "--out", str(out_dir), "--quiet")
    one_line_usage(code, err, "study.toml", "too many digits")
    assert not out_dir.exists()


def test_a_5001_digit_integer_in_a_plan_is_one_line_and_opens_no_database(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    p = tmp_path / "plan.toml"
    p.write_text(
        f'name = "p"\n[[step]]\nday = {DIGITS}\ngame = "{GAME}"\nprotocol = "training"\n',
        encoding="utf-8",
    )
    db = tmp_path / "sessions.db"
    code, _, err = run(capsys, "plan", "assign", str(p), "--subject", "S01", "--db", str(db))
    one_line_usage(code, err, "plan.toml", "too many digits")
    assert not db.exists()


# -- plan files go through the same reader as configs and scripts -------------------------


def test_plan_assign_with_deeply_nested_toml_is_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    p = tmp_path / "deep.toml"
    p.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n", encoding="utf-8")  # ~10 kB
    db = tmp_path / "sessions.db"
    code, _, err = run(capsys, "plan", "assign", str(p), "--subject", "S01", "--db", str(db))
    one_line_usage(code, err, "deep.toml", "nested too deeply")
    assert not db.exists()


def test_a_plan_over_1_mib_or_not_a_file_is_refused(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    big = tmp_path / "big.toml"
    big.write_text("# padding\n" * ((1 << 20) // 10 + 1), encoding="utf-8")  # valid TOML
    db = str(tmp_path / "sessions.db")
    code, _, err = run(capsys, "plan", "assign", str(big), "--subject", "S01", "--db", db)
    one_line_usage(code, err, "larger than 1024 KiB")
    code, _, err = run(capsys, "plan", "assign", str(tmp_path), "--subject", "S01", "--db", db)
    one_line_usage(code, err, "is a directory")
    if Path("/dev/zero").exists():
        code, _, err = run(capsys, "plan", "assign", "/dev/zero", "--subject", "S01", "--db", db)
        one_line_usage(code, err, "is a device")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this platform")
def test_a_plan_that_is_a_fifo_is_refused_without_waiting(tmp_path: Path) -> None:
    fifo = tmp_path / "plan.toml"
    os.mkfifo(fifo)
    proc = subprocess.run(
        [sys.executable, str(ROOT / "main.py"), "plan", "assign", str(fifo), "--subject", "S01",
         "--db", str(tmp_path / "sessions.db")],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )  # fmt: skip
    one_line_usage(proc.returncode, proc.stderr, "FIFO")


# -- a database locked by another writer ---------------------------------------------------

HOLDER = """
import sqlite3, sys, time
conn = sqlite3.connect(sys.argv[1], isolation_level=None)
conn.execute("BEGIN IMMEDIATE")  # the write lock, held in a transaction
conn.execute("INSERT INTO subjects (id, created_at) VALUES ('S99', 'now')")
print("held", flush=True)
time.sleep(60)
"""


@pytest.fixture
def short_wait(monkeypatch: pytest.MonkeyPatch) -> float:
    """The store waits 0.5 s for a lock instead of 5 s (the bound is what is tested)."""
    monkeypatch.setattr(db_module, "BUSY_TIMEOUT_S", 0.5)
    return 0.5


def _start(argv: list[str], ready: str) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )  # fmt: skip
    assert proc.stdout is not None
    line = proc.stdout.readline()
    while line and not line.startswith(ready):
        line = proc.stdout.readline()
    if not line:
        proc.kill()
        pytest.fail(f"the lock holder did not start: {proc.stderr.read() if proc.stderr else ''}")
    return proc


@pytest.fixture
def held(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> Iterator[tuple[Path, int]]:
    """A database whose write lock another process holds: (path, its pid). It knows
    subject S01 (a preset is set only for a known subject)."""
    db = tmp_path / "sessions.db"
    record(capsys, db)
    assert run(capsys, "subjects", "add", "S01", "--db", str(db))[0] == 0
    proc = _start([sys.executable, "-c", HOLDER, str(db)], "held")
    try:
        yield db, proc.pid
    finally:
        proc.kill()
        proc.wait(timeout=30)


def test_a_locked_database_is_one_line_naming_the_holder(
    capsys: pytest.CaptureFixture[str], held: tuple[Path, int], short_wait: float
) -> None:
    db, pid = held
    code, out, err = run(capsys, "play", GAME, "--headless", "--seconds", "1", "--db", str(db))
    assert out == ""
    one_line_usage(code, err, "locked by another writer", f"waited {short_wait:g} s")
    if Path("/proc/locks").exists():
        assert f"process {pid}" in err
    # the holder commits nothing and ends: the file holds what it held before the attempt
    with sqlite3.connect(db) as raw:
        assert raw.execute("SELECT count(*) FROM sessions").fetchone() == (1,)


@pytest.mark.parametrize(
    "command",
    [["subjects", "add", "S02"], ["preset", "set", GAME, "--subject", "S01", "damping=6"]],
)
def test_every_write_to_a_locked_database_is_one_line(
    capsys: pytest.CaptureFixture[str],
    held: tuple[Path, int],
    short_wait: float,
    command: list[str],
) -> None:
    db, _ = held
    code, _, err = run(capsys, *command, "--db", str(db))
    one_line_usage(code, err, "locked by another writer")


def test_a_database_a_session_is_recording_into_names_that_session(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, short_wait: float
) -> None:
    db = tmp_path / "sessions.db"
    writer = ROOT / "tests" / "store" / "crash_writer.py"
    # the writer stops inside a write transaction of its session (see crash_writer.py)
    proc = _start([sys.executable, str(writer), str(db), "100000", "stall"], "mid")
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as raw:
            (sid,) = raw.execute("SELECT id FROM sessions WHERE status='running'").fetchone()
        code, _, err = run(capsys, "subjects", "add", "S02", "--db", str(db))
        one_line_usage(code, err, "locked by another writer", f"recording session {sid}")
        assert f"process {proc.pid}" in err
    finally:
        proc.kill()
        proc.wait(timeout=30)


def test_the_wait_for_a_lock_is_bounded(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Out of process, with the store's own wait (5 s): it ends, one line, exit 2."""
    db = tmp_path / "sessions.db"
    record(capsys, db)
    holder = _start([sys.executable, "-c", HOLDER, str(db)], "held")
    try:
        proc = subprocess.run(
            [sys.executable, str(ROOT / "main.py"), "subjects", "add", "S02", "--db", str(db)],
            capture_output=True, text=True, timeout=120, cwd=ROOT,
            env=dict(os.environ, PYTHONPATH=str(ROOT)),
        )  # fmt: skip
    finally:
        holder.kill()
        holder.wait(timeout=30)
    one_line_usage(proc.returncode, proc.stderr, "locked by another writer", "waited 5 s")


# -- a damaged database whose integrity message is not UTF-8 ---------------------------------


def _name_an_index_with_bytes_that_are_not_utf8(db: Path) -> None:
    raw = sqlite3.connect(db, isolation_level=None)
    try:
        raw.execute("CREATE INDEX idx_damage ON subjects(created_at)")
        raw.execute("PRAGMA writable_schema=ON")
        raw.execute(
            "UPDATE sqlite_master SET name = CAST(X'6964785FFF' AS TEXT), sql = NULL "
            "WHERE name = 'idx_damage'"
        )
    finally:
        raw.close()


@pytest.mark.parametrize(
    "command",
    [
        ["sessions"],
        ["db", "check"],
        ["export", "1", "--out", "OUT"],
        ["subjects", "add", "S02"],
        ["play", GAME, "--headless", "--seconds", "0.5"],
    ],
    ids=["sessions", "db-check", "export", "subjects-add", "play"],
)
def test_an_integrity_message_that_is_not_utf8_is_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, command: list[str]
) -> None:
    db = tmp_path / "data" / "sessions.db"
    record(capsys, db)
    _name_an_index_with_bytes_that_are_not_utf8(db)
    before = sha256(db)
    argv = [str(tmp_path / "out") if a == "OUT" else a for a in command]
    code, _, err = run(capsys, *argv, "--db", str(db))
    one_line_usage(code, err, "damaged session database", "idx_\\xff")
    assert sha256(db) == before
    assert sorted(p.name for p in db.parent.iterdir()) == ["sessions.db"]  # no -wal, no -shm
    assert not (tmp_path / "out").exists()


# -- --db paths that cannot hold a database, and device options that name nothing ------------

TOO_LONG = "x" * 300 + ".db"  # longer than NAME_MAX (255 bytes) on common file systems


def _db_paths(tmp_path: Path) -> dict[str, Path]:
    (tmp_path / "folder.db").mkdir()
    (tmp_path / "link.db").symlink_to(tmp_path / "nowhere" / "target.db")
    return {
        "directory": tmp_path / "folder.db",
        "dangling-link": tmp_path / "link.db",
        "proc-self-mem": Path("/proc/self/mem"),
        "name-too-long": tmp_path / TOO_LONG,
    }


@pytest.mark.parametrize("kind", ["directory", "dangling-link", "proc-self-mem", "name-too-long"])
@pytest.mark.parametrize(
    "command",
    [
        ["play", GAME, "--headless", "--seconds", "0.2"],
        ["sessions"],
        ["subjects", "add", "S01"],
        ["db", "check"],
    ],
    ids=["play", "sessions", "subjects-add", "db-check"],
)
def test_a_db_path_that_cannot_hold_a_database_exits_2(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, kind: str, command: list[str]
) -> None:
    path = _db_paths(tmp_path)[kind]
    if kind == "proc-self-mem" and not path.exists():
        pytest.skip("no /proc/self/mem here")
    before = sorted(p.name for p in tmp_path.iterdir())
    code, _, err = run(capsys, *command, "--db", str(path))
    one_line_usage(code, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing created
    assert not (tmp_path / "nowhere").exists()  # the link's target was not made


def test_an_unresolvable_robot_host_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(
        capsys, "play", GAME, "--headless", "--no-record", "--seconds", "0.2",
        "--device", "udp:port=0,robot=no-such-robot.invalid:50501",
    )  # fmt: skip
    assert out == ""
    one_line_usage(code, err, "device 'udp'", "no-such-robot.invalid", "does not resolve")


def test_a_3_channel_lsl_stream_for_the_8_channel_game_exits_2(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """emg-trigger declares its armband's 8 channels, so LSL refuses a 3-channel stream
    (a fake pylsl stands in for liblsl, as in tests/devices/test_devices_lsl_channels.py)."""
    from types import SimpleNamespace

    import devices.lsl as lsl_module
    import levels.emg_trigger  # noqa: F401  (registers the game)
    from levels.emg_trigger.device import PROFILE

    assert PROFILE.emg_channels == 8

    def resolve(pred: str, n: int, timeout: float) -> list:
        info = SimpleNamespace(
            channel_count=lambda: 3, name=lambda: "armband", type=lambda: "EMG",
            nominal_srate=lambda: 200.0, source_id=lambda: "armband-1",
        )  # fmt: skip
        return [info]

    fake = SimpleNamespace(
        resolve_bypred=resolve, local_clock=time.monotonic, StreamInlet=lambda *a, **k: None
    )
    monkeypatch.setitem(sys.modules, "pylsl", fake)
    monkeypatch.setattr(lsl_module, "configure_network", lambda network="loopback": None)
    db = tmp_path / "sessions.db"
    code, out, err = run(
        capsys, "play", "emg-trigger", "--headless", "--seconds", "0.5",
        "--device", "lsl:type=EMG,timeout=0.2", "--db", str(db),
    )  # fmt: skip
    assert out == ""
    one_line_usage(code, err, "device 'lsl'", "has 3 EMG channels; the game needs 8")
    with sqlite3.connect(db) as raw:  # a device that cannot open records no session
        assert raw.execute("SELECT count(*) FROM sessions").fetchone() == (0,)
