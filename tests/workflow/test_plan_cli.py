"""``plan show`` prints the plan by weeks; ``plan export`` writes it back as a plan file."""

from __future__ import annotations

from pathlib import Path

import pytest

from game import cli
from game.programs.plans import load_plan


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_show_by_weeks_and_export_round_trip(db: Path, tmp_path: Path, capsys) -> None:
    assert run(capsys, "--db", str(db), "subjects", "add", "S01")[0] == 0
    assert run(capsys, "--db", str(db), "plan", "assign", "tunnels-pre-train-post",
               "--subject", "S01")[0] == 0  # fmt: skip
    code, out, _ = run(capsys, "--db", str(db), "plan", "show", "--subject", "S01")
    assert code == 0 and "by week" in out and "week 1: day 1 " in out and ": today;" in out
    out_file = tmp_path / "plans" / "mine.toml"
    code, out, _ = run(capsys, "--db", str(db), "plan", "export", "--subject", "S01",
                       "--out", str(out_file))  # fmt: skip
    assert code == 0 and "7 steps over 5 days" in out
    assert load_plan(out_file) == load_plan("tunnels-pre-train-post")
    assert run(capsys, "--db", str(db), "subjects", "add", "S02")[0] == 0
    code, out, err = run(capsys, "--db", str(db), "plan", "export", "--subject", "S02",
                         "--out", str(out_file))  # fmt: skip
    assert code == 2 and "has no plan to export" in err
