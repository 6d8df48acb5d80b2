"""The workflow commands: plan, preset, report and export --video refuse bad input in one line."""

from __future__ import annotations

from pathlib import Path

from game.cli import main
from game.store import SessionStore


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_preset_set_and_show_with_history(capsys, db: Path) -> None:
    assert run(capsys, "--db", str(db), "subjects", "add", "S01")[0] == 0
    code, out, _ = run(capsys, "--db", str(db), "preset", "set", "tunnels", "--subject", "S01",
                       "rest_s=2.5")  # fmt: skip
    assert code == 0 and "version 1" in out
    code, out, _ = run(capsys, "--db", str(db), "preset", "set", "tunnels", "--subject", "S01",
                       "rest_s=3")  # fmt: skip
    code, out, _ = run(capsys, "--db", str(db), "preset", "show", "tunnels", "--subject", "S01")
    assert code == 0
    lines = out.splitlines()
    assert lines[0].startswith("v1") and "rest_s: None -> 2.5" in lines[0]
    assert lines[1].startswith("v2") and "rest_s: 2.5 -> 3.0" in lines[1]
    assert lines[-1] == "current: rest_s=3.0"
    code, _, err = run(capsys, "--db", str(db), "preset", "set", "tunnels", "--subject", "S01",
                       "rest_s=99")  # fmt: skip
    assert code == 2 and "rest_s" in err and len(err.strip().splitlines()) == 1
    with SessionStore(db) as store:
        assert len(store.preset_history("S01", "tunnels")) == 2  # the refused one left nothing


def test_a_headless_session_of_the_subject_uses_their_preset(capsys, db: Path) -> None:
    assert run(capsys, "--db", str(db), "subjects", "add", "S01")[0] == 0
    run(capsys, "--db", str(db), "preset", "set", "mirror-square", "--subject", "S01",
        "condition=fixed-step")  # fmt: skip
    play = ("--db", str(db), "play", "mirror-square", "--headless", "--subject", "S01",
            "--player", "virtual", "--seconds", "1", "--json")  # fmt: skip
    code, out, _ = run(capsys, *play)
    assert code == 0 and '"condition": "fixed-step"' in out
    code, out, _ = run(capsys, *play, "--set", "condition=unassisted")
    assert '"condition": "unassisted"' in out  # --set wins over the preset


def test_plan_commands(capsys, db: Path) -> None:
    code, out, _ = run(capsys, "plan", "list")
    assert code == 0 and "tunnels-pre-train-post" in out and "mirror-square-conditions" in out
    code, _, err = run(
        capsys, "--db", str(db), "plan", "assign", "no-such-plan", "--subject", "S01"
    )
    assert code == 2 and "no plan 'no-such-plan'" in err
    code, out, _ = run(capsys, "--db", str(db), "plan", "show", "--subject", "S01")
    assert code == 2 or "no plan" in out
    code, out, _ = run(capsys, "--db", str(db), "plan", "assign", "mirror-square-conditions",
                       "--subject", "S01")  # fmt: skip
    assert code == 0 and "0/5 steps done" in out
    code, out, _ = run(capsys, "--db", str(db), "plan", "show", "--subject", "S01")
    assert code == 0 and "today (plan day 1):" in out and "Pre-train sweep" in out


def test_export_needs_out_or_video_and_a_known_type(capsys, db: Path, tmp_path: Path) -> None:
    code, _, err = run(capsys, "--db", str(db), "export", "1")
    assert code == 2 and "--out DIR" in err and "--video" in err
    code, _, err = run(capsys, "--db", str(db), "export", "1", "--video", "x.mp4", "--size", "big")
    assert code == 2 and "--size must be WxH" in err
    code, _, err = run(capsys, "--db", str(db), "export", "7", "--video", str(tmp_path / "x.mp4"))
    assert code == 2 and "no session database" in err and not db.exists()  # only reads
    assert run(capsys, "--db", str(db), "subjects", "add", "S01")[0] == 0
    code, _, err = run(capsys, "--db", str(db), "export", "7", "--video", str(tmp_path / "x.mp4"))
    assert code == 2 and "no session 7" in err
