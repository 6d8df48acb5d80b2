"""Fullscreen at start, no display, therapist notices on the console, a clean terminal."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from test_app_gui_support import frames, make_app

from game.runtime.options import SessionOptions

ROOT = Path(__file__).resolve().parents[2]


def test_fullscreen_at_start_does_not_crash(tmp_path) -> None:
    app = make_app(tmp_path, fullscreen=True)  # toggled once the scene stack exists
    try:
        assert app.stack is not None
    finally:
        app.close()


def test_no_display_is_said_in_one_line(monkeypatch) -> None:
    from game.ui import app as app_module

    monkeypatch.delenv("SDL_VIDEODRIVER", raising=False)
    monkeypatch.setattr("pygame.display.init", lambda: None)
    monkeypatch.setattr("pygame.display.get_driver", lambda: "offscreen")
    monkeypatch.setattr("pygame.display.quit", lambda: None)
    problem = app_module.display_problem()
    assert problem is not None and "no display" in problem and "\n" not in problem
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # a driver asked for: no complaint
    assert app_module.display_problem() is None


def test_a_notice_for_the_therapist_never_reaches_the_subjects_screen(tmp_path) -> None:
    app = make_app(tmp_path)
    try:
        app.store.add_subject("S01")
        options = SessionOptions(
            game="mirror-square", subject="S01", db=app.db_path, seed=3, player="virtual",
            seconds=5.0,
        )  # fmt: skip
        session = app.start_session(options)
        frames(app, 3)
        play = app.stack.top
        assert session.notices, "mirror-square says when a subject has no model of their own"
        assert not [n for n in app.notices if "model" in n.text]  # not on the game's window
        assert play.therapist_notices == list(session.notices)
        overlay = play.open_therapist()  # --console overlay in these tests: the side panel
        frames(app, 2)
        assert "model" in overlay.message
    finally:
        app.close()


def test_a_ring_wire_run_prints_no_pybullet_banner(tmp_path) -> None:
    cmd = [sys.executable, str(ROOT / "main.py"), "play", "ring-wire", "--headless",
           "--seconds", "0.5", "--player", "virtual", "--no-record", "--json"]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert "pybullet build time" not in done.stdout + done.stderr
    assert done.stdout.count("\n") == 1  # one JSON object, nothing else
