"""Command line: bad arguments (one line, exit 2), headless JSON runs, store commands."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "conformance"))
import probe_level  # noqa: E402

from game import cli  # noqa: E402
from game.store import SessionStore  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
GAME = probe_level.NAME
DB_COMMANDS = ("play", "sessions", "subjects")


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["play"], "the following arguments are required: GAME"),
        (["play", "no-such-game", "--headless"], "unknown game 'no-such-game'; valid games:"),
        ([GAME, "--headless"], "invalid choice"),
        (["play", GAME, "--device", "telepathy"], "unknown device 'telepathy'; valid devices: "),
        (
            ["play", GAME, "--headless", "--device", "replay"],
            "give the recorded session as session=ID",
        ),
        (["play", GAME, "--headless", "--device", "sim:gain=2"], r"unknown option\(s\) gain"),
        (["play", GAME, "--headless", "--device", "replay:session"], "expected key=value"),
        (["play", GAME, "--protocol", "warmup"], "argument --protocol: invalid choice: 'warmup'"),
        (["play", GAME, "--seconds", "-3"], "must be a positive number of seconds"),
        (["play", GAME, "--seconds", "nan"], "must be a positive number of seconds"),
        (["play", GAME, "--seed", "x"], "argument --seed: expected a whole number"),
        (["play", GAME, "--seed", "-1"], r"argument --seed: must be in \[0, 2\*\*63 - 1\]"),
        (["play", GAME, "--seed", str(2**63)], r"must be in \[0, 2\*\*63 - 1\]"),
        (["subjects", "add", "Anna"], "looks like a name"),
        (["sessions", "--subject", "Jane Doe"], "--subject: invalid subject ID"),
        (
            ["play", GAME, "--headless", "--no-record", "--device", "replay:session=4"],
            # the --db file, not the per-user default
            r"no session database at .*test_bad_arguments.*/s\.db",
        ),
        (["play", GAME, "--headless", "--set", "damping"], "--set: expected key=value"),
        (
            ["play", GAME, "--headless", "--no-record", "--set", "damping=99"],
            r"damping = 99 is out of range \[0, 50\] N·s/m",
        ),
        (
            ["play", GAME, "--headless", "--no-record", "--set", "wobble=1"],
            "unknown parameter 'wobble'",
        ),
        (["play", GAME, "--render"], "--render draws off-screen and needs --headless"),
        (["play", GAME, "--headless", "--player", "human"], "unknown player 'human'"),
        (
            ["play", GAME, "--headless", "--no-record", "--player", "virtual", "--device", "udp"],
            "--player virtual plays a simulated device; with --device udp the person",
        ),
        (["play", GAME, "--headless", "--subject", "Jane Doe"], "looks like a name"),
        (["play", GAME, "--headless", "--config", "missing.toml"], "missing.toml: no such file"),
        (["play", GAME, "--headless", "--script", "missing.toml"], "cannot read script"),
        (["export", "abc", "--out", "x"], "expected a session number"),
        (["export", "3"], "export needs --out DIR \\(CSV files\\) or --video FILE.mp4"),
        (["subjects"], "required: ACTION"),
        (["subjects", "add", "Jane Doe"], "invalid subject ID"),
        (["frobnicate"], "invalid choice: 'frobnicate'"),
        (["play", GAME, "--headless", "--input", "joystick"], "--input 'joystick': use one of"),
        (
            ["play", GAME, "--headless", "--no-record", "--device", "mouse", "--input", "keyboard"],
            "--device mouse plays with the mouse only; for other inputs use --device sim",
        ),
    ],
)
def test_bad_arguments_one_line_exit_2(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, argv: list[str], message: str
) -> None:
    code, out, err = run(
        capsys, *(["--db", str(tmp_path / "s.db")] if argv[0] in DB_COMMANDS else []), *argv
    )
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert re.search(message, lines[0]), lines[0]


def test_unknown_subject_and_session(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    db = str(tmp_path / "s.db")
    code, _, err = run(capsys, "play", GAME, "--headless", "--subject", "S42", "--db", db)
    assert code == 2 and "unknown subject 'S42'" in err and "subjects add S42" in err
    code, _, err = run(capsys, "export", "7", "--out", str(tmp_path / "out"), "--db", db)
    assert code == 2 and "no session 7" in err


def test_headless_json_summary(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    db = str(tmp_path / "s.db")
    code, out, err = run(
        capsys,
        "play", GAME, "--headless", "--json", "--seed", "9", "--seconds", "1",
        "--player", "virtual:skill=0.9", "--set", "damping=3", "amplitude=0.04", "--db", db,
    )  # fmt: skip
    assert code == 0, err
    lines = out.strip().splitlines()
    assert len(lines) == 1
    s = json.loads(lines[0])
    assert list(s) == [  # exactly the keys of the issue, no frame_ms without frames
        "game", "session_id", "seed", "duration_s", "samples", "score", "metrics",
        "adaptation", "wall_s", "realtime_factor",
    ]  # fmt: skip
    assert s["game"] == GAME and s["seed"] == 9 and s["duration_s"] == pytest.approx(1.0)
    assert s["samples"] == 240 and "frame_ms" not in s
    store = SessionStore(db)
    try:
        row = store.get_session(s["session_id"])
    finally:
        store.close()
    assert row["config"]["params"]["damping"] == 3.0
    assert row["config"]["params"]["amplitude"] == 0.04


def test_headless_render_reports_frame_times(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(
        capsys, "play", GAME, "--headless", "--render", "--json", "--no-record", "--seconds", "0.5"
    )
    assert code == 0
    s = json.loads(out)
    assert set(s) == set(cli.JSON_KEYS) | {"frame_ms"}
    assert set(s["frame_ms"]) == {"median", "p99"} and s["frame_ms"]["median"] >= 0


def test_same_seed_same_recording_through_the_cli(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    db = str(tmp_path / "s.db")
    script = tmp_path / "s.toml"
    script.write_text("[[action]]\nt = 0.5\npin = 'assistance'\nvalue = 0.3\n", encoding="utf-8")
    ids = []
    for _ in range(2):
        code, out, _ = run(
            capsys,
            "play", GAME, "--headless", "--json", "--seed", "4", "--seconds", "1",
            "--player", "virtual", "--script", str(script), "--db", db,
        )  # fmt: skip
        assert code == 0
        ids.append(json.loads(out)["session_id"])
    store = SessionStore(db)
    try:
        assert store.first_difference(*ids) is None
        assert store.session_digest(ids[0]) == store.session_digest(ids[1])
    finally:
        store.close()


def test_human_summary_and_store_commands(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    db = str(tmp_path / "s.db")
    assert run(capsys, "subjects", "add", "S01", "--db", db)[1] == "subject S01 added\n"
    assert run(capsys, "subjects", "add", "S01", "--db", db)[1] == "subject S01 already exists\n"
    run(capsys, "subjects", "add", "S02", "--db", db)
    assert run(capsys, "subjects", "list", "--db", db)[1].split() == ["S01", "S02"]
    code, out, _ = run(
        capsys, "play", GAME, "--headless", "--subject", "S01", "--seconds", "0.5", "--db", db
    )
    assert code == 0 and "session 1 complete" in out and "score" in out.lower()
    run(capsys, "play", GAME, "--headless", "--subject", "S02", "--seconds", "0.5", "--db", db)
    code, out, _ = run(capsys, "sessions", "--db", db)
    assert code == 0 and out.splitlines()[0].split()[:3] == ["id", "subject", "game"]
    assert len(out.splitlines()) == 3
    code, out, _ = run(capsys, "sessions", "--subject", "S02", "--db", db, "--json")
    rows = json.loads(out)
    assert [r["subject_id"] for r in rows] == ["S02"]
    code, out, _ = run(capsys, "export", "1", "--out", str(tmp_path / "csv"), "--db", db)
    assert code == 0
    paths = [Path(p) for p in out.split()]
    assert paths and all(p.exists() for p in paths)
    assert "samples.csv" in {p.name for p in paths}


def test_no_command_opens_the_menu(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    import game.ui.app

    seen = {}

    def fake_menu(args: object) -> int:
        seen["db"] = args.db  # type: ignore[attr-defined]
        return 0

    monkeypatch.setattr(game.ui.app, "run_menu", fake_menu)
    assert cli.main(["--db", str(tmp_path / "s.db")]) == 0
    assert seen["db"] == tmp_path / "s.db"


def test_windowed_play_goes_to_the_app(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import game.ui.app
    from game.runtime.settings import UserSettings
    from levels import base as levels_base

    settings_file = tmp_path / "settings.toml"
    monkeypatch.setenv("MOTORTRAIN_SETTINGS", str(settings_file))
    saved = UserSettings.load()
    saved.set_game_values(levels_base.get(GAME), {"damping": "7", "amplitude": "0.1"})
    saved.save()
    calls: list = []
    monkeypatch.setattr(game.ui.app, "run_play", lambda options, **_kw: calls.append(options) or 0)
    assert cli.main(["play", GAME, "--seed", "3", "--player", "virtual", "--set", "damping=4"]) == 0
    o = calls[-1]
    assert (o.game, o.seed, o.player, o.overrides) == (GAME, 3, "virtual", {"damping": "4"})
    assert o.saved_values == {"damping": 7.0, "amplitude": 0.1}
    from game.runtime.build import load_config

    config = load_config(levels_base.get(GAME), o)
    assert (config.damping, config.amplitude) == (4.0, 0.1)  # --set wins over saved settings
    # a broken settings file warns on one line and is left alone
    settings_file.write_bytes(b"[app\n")
    assert cli.main(["play", GAME]) == 0
    assert len(calls) == 2 and calls[-1].saved_values == {}
    err = capsys.readouterr().err
    assert "warning" in err and str(settings_file) in err
    assert settings_file.read_bytes() == b"[app\n"


def _clean_env() -> dict[str, str]:
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
    }
    env["PYTHONPATH"] = str(ROOT)
    return env


def test_main_py_subprocess_errors_and_blas_limit(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, str(ROOT / "main.py"), "play", "no-such-game", "--headless"],
        capture_output=True,
        text=True,
        env=_clean_env(),
        cwd=tmp_path,
        timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert len(proc.stderr.strip().splitlines()) == 1
    assert "unknown game 'no-such-game'; valid games:" in proc.stderr
    main_py = str(ROOT / "main.py")
    probe = "\n".join(
        [
            "import os, runpy, sys",
            "sys.argv = ['main.py', '--help']",
            "try:",
            f"    runpy.run_path({main_py!r}, run_name='__main__')",
            "except SystemExit as e:",
            "    code = e.code",
            "print(os.environ['OPENBLAS_NUM_THREADS'], os.environ['OMP_NUM_THREADS'], code)",
            "import numpy, threadpoolctl",
            "print(max([p['num_threads'] for p in threadpoolctl.threadpool_info()] or [1]))",
        ]
    )
    proc = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, env=_clean_env(), timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert lines[-2] == "1 1 0"
    assert lines[-1] == "1"


def test_main_py_headless_json_end_to_end(tmp_path: Path) -> None:
    from levels import base as levels_base

    games = sorted(levels_base.registered())
    if not games:
        pytest.skip("no real game registered")
    game = games[0]
    proc = subprocess.run(
        [sys.executable, str(ROOT / "main.py"), "play", game, "--headless", "--player", "virtual",
         "--seconds", "0.5", "--seed", "3", "--render", "--json", "--db", str(tmp_path / "s.db")],
        capture_output=True, text=True, env=_clean_env(), cwd=tmp_path, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["game"] == game and summary["seed"] == 3 and summary["session_id"] == 1
    assert list(summary) == [*cli.JSON_KEYS, "frame_ms"]
    assert (tmp_path / "s.db").exists()


def test_windowed_json_prints_the_summary_after_the_window_closes(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import game.ui.app

    monkeypatch.setenv("MOTORTRAIN_SETTINGS", str(tmp_path / "settings.toml"))
    summary = {k: 1 for k in cli.JSON_KEYS} | {
        "status": "complete",
        "frame_ms": {"median": 2.0, "p99": 5.0, "frames": 60},
    }

    def fake_play(options: object, report: object = None, **_kw: object) -> int:
        assert callable(report)
        report(summary)
        return 0

    monkeypatch.setattr(game.ui.app, "run_play", fake_play)
    code, out, err = run(capsys, "play", GAME, "--json", "--db", str(tmp_path / "s.db"))
    assert code == 0, err
    assert json.loads(out) == {k: 1 for k in cli.JSON_KEYS} | {
        "frame_ms": {"median": 2.0, "p99": 5.0}
    }


def test_subjects_add_and_list_pseudonymous_codes(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    db = str(tmp_path / "s.db")
    assert run(capsys, "subjects", "add", "S014", "--db", db)[:2] == (0, "subject S014 added\n")
    assert run(capsys, "subjects", "add", "S014", "--db", db)[1] == "subject S014 already exists\n"
    assert run(capsys, "subjects", "list", "--db", db)[1] == "S014\n"


def test_a_device_that_cannot_open_names_itself_exit_1(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import game.runtime.build as session_mod

    class Busy:
        stale = False

        def open(self) -> None:
            raise OSError(98, "Address already in use")

        def close(self) -> None:
            pass

    monkeypatch.setattr(session_mod, "_make_safety", lambda device, clock: Busy())
    code, out, err = run(capsys, "play", GAME, "--headless", "--no-record", "--device", "udp")
    assert code == 1 and out == ""
    assert err.strip().splitlines() == [
        "main.py: device 'udp' cannot be opened: [Errno 98] Address already in use"
    ]


def test_replay_of_another_games_session_and_export_to_a_file_are_refused(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    db = str(tmp_path / "s.db")
    code, out, err = run(
        capsys, "play", GAME, "--headless", "--json", "--seconds", "0.2", "--db", db
    )
    assert code == 0, err
    sid = json.loads(out)["session_id"]
    code, out, err = run(
        capsys, "play", "tunnels", "--headless", "--no-record", "--db", db,
        "--device", f"replay:session={sid}",
    )  # fmt: skip
    assert code == 2 and out == ""
    assert err.strip().splitlines() == [
        f"main.py: device 'replay': session {sid} was recorded with {GAME}, not tunnels; "
        f"replay it with {GAME}"
    ]
    afile = tmp_path / "afile"
    afile.write_text("keep me", encoding="utf-8")
    code, out, err = run(capsys, "export", str(sid), "--out", str(afile), "--db", db)
    assert code == 2 and "--out:" in err and "is a file" in err and len(err.splitlines()) == 1
    assert afile.read_text(encoding="utf-8") == "keep me"


def test_windowed_build_errors_are_one_line_exit_2(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The windowed path reports a session that cannot be built like --headless does."""
    import game.ui.app

    monkeypatch.setenv("MOTORTRAIN_SETTINGS", str(tmp_path / "settings.toml"))

    def failing_play(options: object, report: object = None, **_kw: object) -> int:
        raise KeyError("unknown thing 'x'; valid things: a, b")

    monkeypatch.setattr(game.ui.app, "run_play", failing_play)
    for extra in ([], ["--json"]):
        code, out, err = run(capsys, "play", GAME, *extra, "--db", str(tmp_path / "s.db"))
        assert (code, out) == (2, "")
        assert err.strip().splitlines() == ["main.py: unknown thing 'x'; valid things: a, b"]


def test_legacy_input_device_still_plays_and_points_to_input(
    capsys: pytest.CaptureFixture[str],
) -> None:
    args = ["play", GAME, "--headless", "--no-record", "--seconds", "0.1", "--json"]
    code, out, err = run(capsys, *args, "--device", "keyboard")
    assert code == 0 and json.loads(out)["duration_s"] == pytest.approx(0.1)
    assert "--input keyboard" in err
    code, out, err = run(capsys, *args, "--input", "keyboard")
    assert code == 0 and err == "" and json.loads(out)["samples"] > 0
