"""The screenshots command finds nothing at 640×360, 1280×720, 4K and the largest text size.

``python main.py screenshots`` drives every screen of every game with the virtual
player and writes what does not fit into ``problems.json`` (game/cli/screenshots.py).
This runs it as a user would, in a subprocess, at the four settings the layout must
hold, with a few seconds of play per game and no PNGs (``--check-only``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SETTINGS = [
    ("640x360", ()),
    ("1280x720", ()),
    ("3840x2160", ()),
    ("1280x720", ("--text-size", "huge", "--high-contrast")),
]


def shoot(tmp_path: Path, size: str, extra: tuple[str, ...]) -> list[dict]:
    out = tmp_path / "shots"
    env = dict(os.environ, SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    cmd = [sys.executable, str(ROOT / "main.py"), "screenshots", "--size", size, *extra]
    cmd += ["--out", str(out), "--seconds", "2", "--history", "1", "--check-only"]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode in (0, 1), done.stderr[-2000:]
    problems = json.loads((out / "problems.json").read_text(encoding="utf-8"))
    assert (done.returncode == 0) == (problems == [])
    for p in problems:
        assert set(p) == {"screen", "size", "widget", "problem"}
    return problems


@pytest.mark.parametrize(
    ("size", "extra"), SETTINGS, ids=["640x360", "1280x720", "4k", "huge-high-contrast"]
)
def test_every_screen_fits(tmp_path: Path, size: str, extra: tuple[str, ...]) -> None:
    problems = shoot(tmp_path, size, extra)
    text = "\n".join(f"{p['screen']} {p['size']}: {p['widget']} {p['problem']}" for p in problems)
    assert problems == [], text
