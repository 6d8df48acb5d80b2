"""Privacy: no local paths, typed free text, robot addresses, host names or real-name IDs.

Session files are research data that leave the lab; every check below looks at
the bytes a real CLI run leaves in the database and its export.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import socket
import sqlite3
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "conformance"))
import probe_level  # noqa: E402

from game import cli  # noqa: E402
from game import store as store_mod  # noqa: E402
from game.store import SessionStore, SubjectIdError, validate_subject_id  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
GAME = probe_level.NAME
REASON = "Anna cried, her mother phoned"


@pytest.fixture(autouse=True)
def private_dirs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Install id and settings of this test only; free text off unless a test allows it."""
    data = tmp_path / "userdata"
    monkeypatch.setenv("MOTORTRAIN_DATA_DIR", str(data))
    monkeypatch.setenv("MOTORTRAIN_SETTINGS", str(tmp_path / "settings.toml"))
    monkeypatch.delenv("MOTORTRAIN_STORE_FREE_TEXT", raising=False)
    from game.store import privacy

    privacy._install_ids.clear()
    return data


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def dump(db: Path) -> str:
    raw = sqlite3.connect(db)
    try:
        return "\n".join(raw.iterdump())
    finally:
        raw.close()


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def play(capsys: pytest.CaptureFixture[str], db: Path, *extra: str, game: str = GAME) -> int:
    code, out, err = run(
        capsys, "play", game, "--headless", "--json", "--seconds", "1.5", "--seed", "2",
        "--db", str(db), *extra,
    )  # fmt: skip
    assert code == 0, err
    return int(json.loads(out)["session_id"])


def write_script(path: Path) -> Path:
    path.write_text(
        f'[[action]]\nt = 0.2\npause = "{REASON}"\n[[action]]\nt = 0.4\nresume = true\n',
        encoding="utf-8",
    )
    return path


def local_strings(tmp_path: Path) -> list[str]:
    """Strings that reveal this machine's folders or user."""
    found = [str(tmp_path), str(ROOT)]
    home = str(Path.home())
    if home not in ("/", ""):
        found.append(home)
    return found


# -- paths -----------------------------------------------------------------------------


def test_no_absolute_paths_are_stored_only_file_names_and_hashes(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    db = tmp_path / "data" / "sessions.db"
    config = tmp_path / "conf" / "lab.toml"
    config.parent.mkdir()
    config.write_text("amplitude = 0.05\n", encoding="utf-8")
    script = write_script(tmp_path / "conf" / "visit.toml")
    sid = play(capsys, db, "--config", str(config), "--script", str(script))
    # a replay names its database; tunnels stores its task's demonstration file
    replay = play(capsys, db, "--device", f"replay:session={sid},db={db}")
    tunnels = play(capsys, db, game="tunnels")
    text = dump(db)
    for local in local_strings(tmp_path):
        assert local not in text, f"{local!r} is stored"
    with SessionStore(db) as store:
        stored = store.get_session(sid)["config"]
        assert stored["config_file"] == {"ext": ".toml", "sha256": sha256(config)}
        assert stored["script"] == {"ext": ".toml", "sha256": sha256(script)}
        db_ref = store.get_session(replay)["config"]["device_options"]["db"]
        assert db_ref["ext"] == ".db" and len(db_ref["sha256"]) == 64
        source = store.get_session(tunnels)["metrics"]["task"]["source"]
        assert source["ext"] == ".csv" and len(source["sha256"]) == 64
    out = tmp_path / "export"
    for session in (sid, replay, tunnels):
        code, _, err = run(capsys, "export", str(session), "--out", str(out), "--db", str(db))
        assert code == 0, err
        exported = "".join(p.read_text(encoding="utf-8") for p in out.iterdir())
        for local in local_strings(tmp_path):
            assert local not in exported


def test_paths_inside_messages_keep_only_their_extension() -> None:
    from game.store.privacy import file_reference, scrub_paths

    data = {
        "error": "cannot read '/home/jane.doe/lab/x.toml': no such file",
        "win": "C:\\Users\\Jane Doe\\x.toml",
        "units": "N·s/m",
        "url": "see https://example.org/a/b",
        "relative": "levels/tunnels",
        "nested": [{"p": "~/secret/y.csv"}],
    }
    out = scrub_paths(data)
    assert out["error"] == "cannot read '[file].toml': no such file"
    assert out["win"] == {"ext": ".toml", "sha256": None}
    assert out["units"] == "N·s/m" and out["url"] == data["url"]
    assert out["relative"] == "levels/tunnels"
    assert out["nested"] == [{"p": {"ext": ".csv", "sha256": None}}]
    assert file_reference(None) is None


# -- free text -------------------------------------------------------------------------


def events_of(db: Path, sid: int) -> list[tuple[str, dict]]:
    with SessionStore(db) as store:
        return [(e.kind, e.data) for e in store.read_events(sid)]


def export_events(capsys: pytest.CaptureFixture[str], db: Path, sid: int, out: Path, *flags: str):
    code, _, err = run(capsys, "export", str(sid), "--out", str(out), "--db", str(db), *flags)
    assert code == 0, err
    with open(out / "events.csv", newline="", encoding="utf-8") as fh:
        return [(row["kind"], json.loads(row["data"])) for row in csv.DictReader(fh)]


def test_typed_pause_reasons_are_not_stored_by_default(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    from game.store.privacy import FREE_TEXT_PLACEHOLDER

    db = tmp_path / "sessions.db"
    sid = play(capsys, db, "--script", str(write_script(tmp_path / "s.toml")))
    assert "Anna" not in dump(db)
    pauses = [d for k, d in events_of(db, sid) if k == "pause"]
    assert pauses == [{"reason": FREE_TEXT_PLACEHOLDER}]
    # a fixed program message is not free text
    sid2 = play(capsys, db, "--script", str(_script_pause_true(tmp_path)))
    assert [d for k, d in events_of(db, sid2) if k == "pause"] == [{"reason": "Paused by script"}]


def _script_pause_true(tmp_path: Path) -> Path:
    p = tmp_path / "plain.toml"
    p.write_text("[[action]]\nt = 0.2\npause = true\n[[action]]\nt = 0.4\nresume = true\n")
    return p


@pytest.mark.parametrize("how", ["environment", "settings-file"])
def test_a_setting_allows_free_text_and_exports_still_strip_it(
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    how: str,
) -> None:
    from game.store.privacy import FREE_TEXT_PLACEHOLDER

    if how == "environment":
        monkeypatch.setenv("MOTORTRAIN_STORE_FREE_TEXT", "1")
    else:
        (tmp_path / "settings.toml").write_text("[app]\nstore_free_text = true\n")
    db = tmp_path / "sessions.db"
    sid = play(capsys, db, "--script", str(write_script(tmp_path / "s.toml")))
    pauses = [d for k, d in events_of(db, sid) if k == "pause"]
    assert pauses == [{"reason": REASON, "free_text_keys": ["reason"]}]
    exported = export_events(capsys, db, sid, tmp_path / "out")
    assert [d for k, d in exported if k == "pause"] == [{"reason": FREE_TEXT_PLACEHOLDER}]
    assert "Anna" not in (tmp_path / "out" / "events.csv").read_text(encoding="utf-8")
    kept = export_events(capsys, db, sid, tmp_path / "out2", "--with-free-text")
    assert [d for k, d in kept if k == "pause"] == [pauses[0]]


# -- network addresses -----------------------------------------------------------------


def test_exports_hold_no_robot_addresses(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    db = tmp_path / "sessions.db"
    addresses = ["10.1.2.3", "192.168.178.20", "fe80::1ff:fe23:4567:890a", "2001:db8::7"]
    with SessionStore(db) as store:
        sid = store.start_session(
            None, GAME, "udp", "training", 1,
            {"device_options": {"robot": "10.1.2.3:50501", "host": "192.168.178.20"},
             "note": "peer [2001:db8::7]:9", "version": "1.2.3.400", "local": "127.0.0.1"},
        )  # fmt: skip
        rec = store.recorder(sid)
        rec.event(0.1, "device_error", {"error": "timed out: 10.1.2.3:50501"})
        rec.event(0.2, "peer", {"addr": "fe80::1ff:fe23:4567:890a%eth0", "port": 5})
        rec.close(metrics={"robot": "10.1.2.3"})
    out = tmp_path / "out"
    code, _, err = run(capsys, "export", str(sid), "--out", str(out), "--db", str(db))
    assert code == 0, err
    exported = "\n".join(p.read_text(encoding="utf-8") for p in sorted(out.iterdir()))
    for address in addresses:
        assert address not in exported
    assert "[address]" in exported
    meta = json.loads((out / "session.json").read_text(encoding="utf-8"))
    assert meta["config"]["device_options"] == {"robot": "[address]:50501", "host": "[address]"}
    assert meta["config"]["version"] == "1.2.3.400" and meta["config"]["local"] == "127.0.0.1"


def test_the_database_keeps_no_robot_host_no_key_file_and_no_file_names(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """A real UDP session (loopback, no robot streaming: it waits and ends) whose options
    name the robot by host name and a key file, with a config and a script whose file
    names carry a person's name: none of it is in the database's bytes or the export."""
    folder = tmp_path / "anna-meier"
    folder.mkdir()
    key = folder / "anna-meier.key"
    key.write_text("00" * 32 + "\n", encoding="ascii")
    key.chmod(0o600)
    config = folder / "anna-meier.settings.toml"
    config.write_text(f'game = "{GAME}"\n', encoding="utf-8")
    script = folder / "AnnaMeier_visit3.toml"
    script.write_text("[[action]]\nt = 0.1\npause = true\n", encoding="utf-8")
    db = tmp_path / "sessions.db"
    device = f"udp:port=0,robot=localhost:50501,key={key}"
    code, out, err = run(
        capsys, "play", GAME, "--headless", "--json", "--seconds", "0.3", "--device", device,
        "--config", str(config), "--script", str(script), "--db", str(db),
    )  # fmt: skip
    assert code == 0, err
    sid = int(json.loads(out)["session_id"])
    with SessionStore(db) as store:
        stored = store.get_session(sid)["config"]
    assert stored["device_options"] == {"port": "0", "robot": "[address]:50501",
                                        "key": "[key file]"}  # fmt: skip
    assert stored["config_file"] == {"ext": ".toml", "sha256": sha256(config)}
    assert stored["script"] == {"ext": ".toml", "sha256": sha256(script)}
    target = tmp_path / "out"
    code, _, err = run(capsys, "export", str(sid), "--out", str(target), "--db", str(db))
    assert code == 0, err
    exported = "\n".join(p.read_text(encoding="utf-8") for p in sorted(target.iterdir()))
    for text in (dump(db), exported):
        for secret in ("anna", "Anna", "meier", "Meier", "localhost", "127.0.0.1", ".key",
                       "settings.toml"):  # fmt: skip
            assert secret not in text, secret


def test_device_options_keep_no_robot_address_and_no_key_file() -> None:
    from game.store.privacy import scrub_device_options

    out = scrub_device_options(
        {"robot": "lab-robot-anna.example:50501", "host": "192.168.1.20", "key": "/home/a/k.key",
         "port": "50500", "rate": "240", "queue": "4", "db": "/home/anna/sessions.db"}
    )  # fmt: skip
    assert out == {
        "robot": "[address]:50501", "host": "[address]", "key": "[key file]", "port": "50500",
        "rate": "240", "queue": "4", "db": {"ext": ".db", "sha256": None},
    }  # fmt: skip
    assert scrub_device_options({"robot": "127.0.0.1:9", "host": "0.0.0.0"}) == {
        "robot": "127.0.0.1:9", "host": "0.0.0.0"
    }  # a loopback (or any-address) literal names no machine
    assert scrub_device_options({"robot": "10.0.0.7:50501"})["robot"] == "[address]:50501"


def test_a_file_reference_keeps_only_the_last_extension() -> None:
    from game.store.privacy import file_extension, file_reference

    assert file_extension("/x/anna.meier.toml") == ".toml"
    assert file_extension("C:\\Users\\x\\Plan.TOML") == ".toml"
    assert file_extension("/x/anna") == "" and file_extension("/x/.bashrc") == ""
    assert file_extension("/x/a.Anna-Meier") == ""  # not an extension: maybe a name
    assert file_reference("/nowhere/anna-meier.csv") == {"ext": ".csv", "sha256": None}


# -- the machine -----------------------------------------------------------------------


def test_the_writer_is_a_random_install_id_not_the_host_name(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, private_dirs: Path
) -> None:
    from game.store import privacy

    db = tmp_path / "sessions.db"
    play(capsys, db)
    id_file = private_dirs / "install-id"
    first = id_file.read_text(encoding="ascii").strip()
    assert len(first) == 32 and int(first, 16) >= 0
    text = dump(db)
    assert f"install:{first}" in text
    host = socket.gethostname()
    assert store_mod.liveness.legacy_host_token() not in text
    assert json.dumps(host) not in text
    # created once: another process (a cleared cache) reads the same identifier
    privacy._install_ids.clear()
    assert privacy.install_id() == first
    assert id_file.read_text(encoding="ascii").strip() == first
    # a damaged file is replaced by a new random identifier
    id_file.write_text("not-an-id\n", encoding="ascii")
    privacy._install_ids.clear()
    second = privacy.install_id()
    assert second != first and id_file.read_text(encoding="ascii").strip() == second


def test_two_installs_get_different_ids(tmp_path: Path) -> None:
    from game.store import privacy

    a, b = privacy.install_id(tmp_path / "a"), privacy.install_id(tmp_path / "b")
    assert a != b


# -- subject IDs -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("bad", "why"),
    [
        ("Jane_Doe_1985", "the word 'Jane', which looks like a name"),
        ("JaneDoe1", "looks like a name"),
        ("anna7", "looks like a name"),
        ("Mueller01", "looks like a name"),
        ("Ann_Lee_3", "first and last name"),
        ("S1985", "'1985' looks like a year of birth"),
        ("jd_1985", "year of birth"),
        ("S12-05-85", "'12-05-85' looks like a date"),
        ("1985-05-12", "looks like a date"),
        ("P19850312", "'19850312' looks like a date"),
        ("S120585", "looks like a date"),
    ],
)
def test_ids_that_look_like_names_or_dates_are_refused(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, bad: str, why: str
) -> None:
    with pytest.raises(SubjectIdError, match=why):
        validate_subject_id(bad)
    db = tmp_path / "s.db"
    code, out, err = run(capsys, "subjects", "add", bad, "--db", str(db))
    assert code == 2 and out == "" and err.count("\n") == 1
    assert why.split("'")[-1].strip() in err and "pseudonymous" in err and "leave the lab" in err
    with SessionStore(db) as store:
        assert store.list_subjects() == []


@pytest.mark.parametrize(
    "good", ["S014", "P-0042", "CTRL_PD_01", "sub-07", "HC12", "S0014", "2024_S3", "AB12"]
)
def test_pseudonymous_codes_pass(good: str) -> None:
    assert validate_subject_id(good) == good


def test_a_subject_stored_before_the_rule_can_still_be_used(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    db = tmp_path / "s.db"
    with SessionStore(db) as store:
        store.conn.execute(
            "INSERT INTO subjects (id, created_at) VALUES ('Jane_Doe_1985', '2025-01-01')"
        )
    sid = play(capsys, db, "--subject", "Jane_Doe_1985")
    code, out, err = run(
        capsys, "sessions", "--subject", "Jane_Doe_1985", "--json", "--db", str(db)
    )
    assert code == 0, err
    assert [r["id"] for r in json.loads(out)] == [sid]
    code, out, _ = run(capsys, "subjects", "add", "Jane_Doe_1985", "--db", str(db))
    assert code == 0 and "already exists" in out
    # a new one of the same kind is refused
    code, _, err = run(capsys, "subjects", "add", "John_Roe_1990", "--db", str(db))
    assert code == 2 and "looks like a name" in err


def test_nothing_personal_leaves_with_an_export(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """One run with everything at once, and a look at every exported byte."""
    db = tmp_path / "lab" / "sessions.db"
    code, _, err = run(capsys, "subjects", "add", "S014", "--db", str(db))
    assert code == 0, err
    cfg = tmp_path / "lab" / "cfg.toml"
    cfg.write_text("amplitude = 0.05\n", encoding="utf-8")
    sid = play(
        capsys, db, "--subject", "S014", "--config", str(cfg),
        "--script", str(write_script(tmp_path / "lab" / "s.toml")),
    )  # fmt: skip
    out = tmp_path / "out"
    code, _, err = run(capsys, "export", str(sid), "--out", str(out), "--db", str(db))
    assert code == 0, err
    exported = "\n".join(p.read_text(encoding="utf-8") for p in sorted(out.iterdir()))
    for secret in (*local_strings(tmp_path), "Anna", socket.gethostname(), os.sep + "lab" + os.sep):
        assert secret not in exported, secret


def test_data_format_documents_what_leaves_the_lab() -> None:
    from game.store import privacy

    doc = (ROOT / "docs" / "data-format.md").read_text(encoding="utf-8")
    section = doc.split("## What leaves the lab", 1)[1].split("\n## ", 1)[0]
    assert "| item | in the database | in an export | why |" in section
    for needle in (
        privacy.FREE_TEXT_PLACEHOLDER, privacy.ADDRESS_PLACEHOLDER, "store_free_text",
        "--with-free-text", "SHA-256", "per-install identifier", "subject_state",
    ):  # fmt: skip
        assert needle in section, needle
    assert privacy.FREE_TEXT_KEYS in doc and privacy.DATA_DIR_ENV in doc
