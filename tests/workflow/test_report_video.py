"""The PDF report (pages, subject ID, metrics, notes) and the video export (frames, size)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import pypdf  # the test extra: reads the report back
import pytest
from workflow_support import record

from game.programs.plans import load_plan
from game.reports.pdf import write_report
from game.store import SessionStore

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
        store.set_note(first["session_id"], "Reached the corners without help today")
    return db


def pdf_text(path: Path) -> tuple[int, str]:
    reader = pypdf.PdfReader(str(path))
    return len(reader.pages), "\n".join(page.extract_text() for page in reader.pages)


def pages_text(path: Path) -> list[str]:
    return [page.extract_text() for page in pypdf.PdfReader(str(path)).pages]


def test_report_pages_and_text(history: Path, tmp_path: Path) -> None:
    out = tmp_path / "out" / "report.pdf"
    with SessionStore(history) as store:
        pages = write_report(store, "S01", out)
    n_pages, text = pdf_text(out)
    by_page = pages_text(out)
    assert n_pages == pages == len(by_page)
    cover = by_page[0]
    assert "Progress report · S01" in cover
    for heading in ("Summary", "Adherence", "Main measures"):
        assert heading in cover, heading
    # the cover counts the sessions: 2 mirror-square + 1 ended early, 1 tunnels
    assert "4 session(s) in 2 game(s)" in cover and "1 ended early" in cover
    assert "0 of 5 steps done" in cover and "mirror-square-conditions" in cover
    assert "Plan ·" in by_page[1] and "Week 1" in by_page[1] and "Day 1" in by_page[1]
    # per game: tables, charts by session, one adaptation page per condition
    assert sum("Sessions of S01 in Mirror square" in p for p in by_page) >= 1
    assert any("Progress of S01 in Mirror square, by session" in p for p in by_page)
    assert sum("Adaptation during session" in p for p in by_page) == 3  # 2 + 1 conditions
    assert any("(a) Torque RMS error" in p and "(d) Visual feedback" in p for p in by_page)
    assert any("Damping of the handles" in p for p in by_page)
    assert "Therapist notes" in by_page[-1]
    assert "Reached the corners without help today" in by_page[-1]
    for label in ("Dissimilarity mean", "Time in symmetry (s)", "RMS error · MCP", "Gain · PIP",
                  "Score (symmetry + laps) per minute"):  # fmt: skip
        assert label in text, label
    assert "ended early" in text  # the aborted session is listed and marked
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


def test_video_frames_carry_a_caption_and_traces_a_scale(db: Path, tmp_path: Path) -> None:
    import pygame

    from game.reports.traces import session_traces
    from game.reports.video import caption_text, trace_panel

    summary = record(db, "tunnels", seconds=3.0, seed=5)
    with SessionStore(db) as store:
        row = store.get_session(summary["session_id"])
        panels = session_traces(store, summary["session_id"])
    text = caption_text(row, 65.4, 900.0, 17.25)
    assert text.startswith(f"S01 · session #{row['id']} · ")
    assert text.endswith(" · time 1:05 / 15:00 · score 17.2")
    pygame.font.init()
    font = pygame.font.Font(None, 14)
    surf, plot = trace_panel((640, 180), panels, font, 3.0)
    assert surf.get_size() == (640, 180) and plot.width > 300
    # one strip per panel, each framed inside the plot area
    assert len(panels) == 4 and plot.height >= 4 * 20
