"""The PDF report (pages, subject ID, metrics, notes) and the video export (frames, size)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import cv2
import pypdf  # the test extra: reads the report back
import pytest
from workflow_support import record

from game.programs.plans import load_plan
from game.programs.progress import chart_measures
from game.reports.pdf import write_report
from game.store import SessionStore
from levels.base import registered

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def history(db: Path) -> Path:
    """S01: two mirror-square conditions, an aborted session, tunnels, a plan and a note."""
    first = record(db, "mirror-square", overrides={"condition": "unassisted"}, seed=1)
    record(db, "mirror-square", overrides={"condition": "fixed-step"}, seed=2)
    record(db, "tunnels", seed=3)
    with SessionStore(db) as store:
        sid = store.start_session("S01", "mirror-square", "sim", "training", 4,
                                  {"params": {"condition": "bls"}})  # fmt: skip
        store.end_session(sid, "aborted", score=1.0, duration_s=0.5)
        plan = load_plan("mirror-square-conditions")
        store.assign_plan("S01", plan.name, plan.to_dict())
        store.keep_free_text = True  # the therapist's computer allows notes
        store.set_note(first["session_id"], "Reached the corners without help today")
    return db


def pdf_text(path: Path) -> tuple[int, str]:
    reader = pypdf.PdfReader(str(path))
    return len(reader.pages), "\n".join(page.extract_text() for page in reader.pages)


def test_report_pages_and_text(history: Path, tmp_path: Path) -> None:
    out = tmp_path / "out" / "report.pdf"
    with SessionStore(history) as store:
        pages = write_report(store, "S01", out)
        sessions = store.list_sessions("S01")
    n_pages, text = pdf_text(out)
    assert n_pages == pages
    # head + per game (table, progress charts six a page, one trace page per condition
    # with a complete session) + notes
    expected = 1 + 1
    for game, conditions in (("mirror-square", 2), ("tunnels", 1)):
        rows = [r for r in sessions if r["game"] == game]
        expected += 1 + math.ceil(len(chart_measures(registered()[game], rows)) / 6) + conditions
    assert n_pages == expected
    assert "S01" in text and "Progress report" in text
    for label in ("Dissimilarity mean", "Time in symmetry (s)", "RMS error · MCP", "Gain · PIP"):
        assert label in text, label
    assert "aborted: not in trends" in text  # the aborted session is listed and marked
    assert "mirror-square-conditions" in text and "0 of 5 steps done" in text
    assert "Reached the corners without help today" in text
    assert str(history.parent) not in text  # only the database's name, never its folder


def test_report_command_writes_the_file(history: Path, tmp_path: Path) -> None:
    out = tmp_path / "r.pdf"
    res = subprocess.run(
        [sys.executable, str(ROOT / "main.py"), "--db", str(history), "report", "--subject",
         "S01", "--out", str(out)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert out.exists() and "pages" in res.stdout
    bad = subprocess.run(
        [sys.executable, str(ROOT / "main.py"), "--db", str(history), "report", "--subject",
         "S99", "--out", str(out)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert bad.returncode == 2 and "unknown subject" in bad.stderr


@pytest.mark.parametrize(("game", "traces"), [("mirror-square", True), ("tunnels", False)])
def test_video_frames_and_size_read_back(db: Path, tmp_path: Path, game: str, traces: bool):
    from game.reports.video import render_video

    summary = record(db, game, seconds=1.5, seed=5)
    out = tmp_path / f"{game}.mp4"
    info = render_video(db, summary["session_id"], out, size=(320, 180), fps=30, traces=traces)
    cap = cv2.VideoCapture(str(out))
    try:
        frames = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        ok, first = cap.read()
    finally:
        cap.release()
    assert ok and first.shape == (180, 320, 3)
    assert size == (320, 180) == info["size"]
    assert frames == info["frames"] == round(1.5 * 30)  # one frame per 1/30 s of session
    assert first.std() > 0  # the game was drawn, not a blank frame


def test_video_refuses_an_unknown_type_and_session(db: Path, tmp_path: Path) -> None:
    from game.reports.video import VideoError, render_video

    summary = record(db, "mirror-square", seconds=0.5)
    with pytest.raises(VideoError, match="unknown video type"):
        render_video(db, summary["session_id"], tmp_path / "v.gif")
    with pytest.raises(VideoError, match="no session 999"):
        render_video(db, 999, tmp_path / "v.mp4")
