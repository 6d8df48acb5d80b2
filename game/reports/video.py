"""Render a recorded session to a video file, off-screen (``main.py export ID --video``).

The session is played back through the one :class:`~game.runtime.session.Session`
with the replay device (its recorded samples, its recorded parameters and
seed), and the game's own view draws every ``control_hz / fps``-th tick into
an off-screen surface; opencv's ``VideoWriter`` encodes the frames (``mp4v``
for ``.mp4``, ``MJPG`` for ``.avi``).

Every frame carries a caption a clinic can file it by: the subject's code,
the session number and date, the session time (of its length) and the
score at that moment. With ``traces`` the bottom quarter of each frame is
the session's traces, one strip per panel of the PDF report's adaptation
page (:mod:`game.reports.traces`), each with its unit and a scale (its
range at the top and bottom), a time axis in seconds, and a cursor at the
frame's session time.

Nothing here opens a window: the SDL video driver is the dummy one unless
pygame was already set up by the caller.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any  # Any: pygame surfaces, fonts, rects; cv2, numpy

from game.runtime.settings import override_text
from levels.view import STANDARD, fit_text

if TYPE_CHECKING:
    from game.runtime.options import SessionOptions

CODECS = {".mp4": "mp4v", ".m4v": "mp4v", ".avi": "MJPG", ".mov": "mp4v"}
TRACE_COLOURS = STANDARD.series
PALETTE = STANDARD


class VideoError(ValueError):
    """A video that cannot be made (unknown session, codec, size): one line."""


def replay_options(session_row: Mapping[str, Any], db: str | os.PathLike[str]) -> SessionOptions:
    """Options that play a stored session back with its own parameters and seed."""
    from game.runtime.options import SessionOptions

    config = session_row.get("config") or {}
    params = config.get("params", {}) if isinstance(config, Mapping) else {}
    return SessionOptions(
        game=str(session_row["game"]),
        device="replay",
        device_options={"session": str(session_row["id"]), "db": str(db)},
        subject=None,
        protocol=str(session_row.get("protocol") or "training"),
        seed=session_row.get("seed"),
        db=Path(db),
        overrides={
            k: override_text(v) for k, v in params.items() if not isinstance(v, (dict, list))
        },
        seconds=config.get("seconds") if isinstance(config, Mapping) else None,
        record=False,
    )


def _nice_step(span: float, ticks: int) -> float:
    """A 1, 2 or 5 times a power of ten step giving about ``ticks`` ticks over ``span``."""
    raw = max(span, 1e-9) / max(1, ticks)
    power = 10.0 ** math.floor(math.log10(raw))
    return next(m * power for m in (1.0, 2.0, 5.0, 10.0) if m * power >= raw)


def _scale_text(value: float) -> str:
    return f"{value:.3g}" if abs(value) < 1e4 else f"{value:.2e}"


def trace_panel(
    size: tuple[int, int],
    panels: Sequence[Mapping[str, Any]],
    font: Any,
    duration_s: float,
) -> tuple[Any, Any]:
    """The traces (a pygame Surface of ``size``) and the time axis' plot rect in it.

    One strip per panel of :func:`game.reports.traces.session_traces`, its
    lines over the session's time on a shared y scale in the panel's unit:
    the range is written at the strip's top and bottom edge and the unit at
    its left. Under the strips a time axis with ticks in seconds.
    """
    import pygame

    w, h = size
    surf = pygame.Surface(size)
    surf.fill(PALETTE.bg)
    pygame.draw.line(surf, PALETTE.line, (0, 0), (w, 0))
    line_h = font.get_linesize()
    label_w = min(260, w // 4)
    axis_h = line_h + 4
    plot = pygame.Rect(label_w + 8, 4, w - label_w - 16, h - 8 - axis_h)
    if not panels or plot.height < 8 or plot.width < 20:
        msg = font.render("no traces recorded", True, PALETTE.dim)
        surf.blit(msg, msg.get_rect(center=(w // 2, h // 2)))
        return surf, plot
    span = duration_s if duration_s > 0 else max(max(p["t"] or [1.0]) for p in panels)
    n = len(panels)
    strip_h = plot.height // n
    for k, panel in enumerate(panels):
        strip = pygame.Rect(plot.x, plot.y + k * strip_h, plot.width, strip_h - 2)
        pygame.draw.rect(surf, PALETTE.grid, strip, 1)
        values = [v for vs in panel["lines"].values() for v in vs if math.isfinite(v)]
        lo, hi = (min(values), max(values)) if values else (0.0, 1.0)
        if panel.get("nonnegative"):
            lo = min(lo, 0.0)
        if panel.get("top") is not None:
            hi = max(hi, float(panel["top"]))
        if hi - lo < 1e-12:
            lo, hi = lo - 0.5, hi + 0.5
        t = panel["t"]
        x_label = 6
        for i, (label, vs) in enumerate(panel["lines"].items()):
            colour = TRACE_COLOURS[i % len(TRACE_COLOURS)]
            pts = [
                (strip.x + round(max(tt / span, 0.0) * (strip.width - 1)),
                 strip.bottom - 1 - round((v - lo) / (hi - lo) * (strip.height - 2)))
                for tt, v in zip(t, vs, strict=False)
                if math.isfinite(v) and tt <= span  # a video of the first seconds only
            ]  # fmt: skip
            if len(pts) > 1:
                pygame.draw.lines(surf, colour, False, pts, 1)
            if strip_h >= 2 * line_h and x_label < label_w:
                img = font.render(fit_text(font, label, label_w - x_label), True, colour)
                surf.blit(img, (x_label, strip.y + line_h))
                x_label += img.get_width() + 8
        unit = f" ({panel['unit']})" if panel.get("unit") else ""
        title = fit_text(font, str(panel["title"]) + unit, label_w - 6)
        surf.blit(font.render(title, True, PALETTE.text), (6, strip.y))
        # the scale: the strip's range at its edges, in the panel's unit
        top_img = font.render(_scale_text(hi), True, PALETTE.dim)
        surf.blit(top_img, (strip.x + 3, strip.y + 1))
        if strip_h >= 2 * line_h:
            low_img = font.render(_scale_text(lo), True, PALETTE.dim)
            surf.blit(low_img, (strip.x + 3, strip.bottom - low_img.get_height()))
        if lo < 0 < hi:
            y0 = strip.bottom - 1 - round((0 - lo) / (hi - lo) * (strip.height - 2))
            pygame.draw.line(surf, PALETTE.grid, (strip.x, y0), (strip.right - 1, y0))
    # the time axis
    axis_y = plot.y + n * strip_h
    step = _nice_step(span, max(2, plot.width // 120))
    tick = 0.0
    while tick <= span + 1e-9:
        x = plot.x + round(tick / span * (plot.width - 1))
        pygame.draw.line(surf, PALETTE.dim, (x, axis_y), (x, axis_y + 3))
        img = font.render(f"{tick:g} s", True, PALETTE.dim)
        surf.blit(img, (min(x - img.get_width() // 2, w - img.get_width()), axis_y + 3))
        tick += step
    return surf, pygame.Rect(plot.x, plot.y, plot.width, n * strip_h)


def caption_text(row: Mapping[str, Any], t: float, duration_s: float, score: float) -> str:
    """The frame's caption: subject, session, date, time (of the length) and score."""
    from game.programs.progress import format_local

    def clock(s: float) -> str:
        m, sec = divmod(max(0, int(s)), 60)
        return f"{m}:{sec:02d}"

    subject = row.get("subject_id") or "no subject"
    when = format_local(row.get("started_at")) or "date unknown"
    length = f" / {clock(duration_s)}" if duration_s > 0 else ""
    return (
        f"{subject} · session #{row.get('id')} · {when} · time {clock(t)}{length} · "
        f"score {score:.1f}"
    )


def draw_caption(surface: Any, text: str, font: Any) -> None:
    """The caption in a dark band along the top edge of ``surface``."""
    import pygame

    img = font.render(fit_text(font, text, surface.get_width() - 16), True, PALETTE.text)
    band = pygame.Surface((img.get_width() + 16, img.get_height() + 8), pygame.SRCALPHA)
    band.fill((*PALETTE.bg, 215))
    surface.blit(band, (0, 0))
    surface.blit(img, (8, 4))


def bgr_frame(surface: Any, cv2: Any, np: Any) -> Any:
    """The surface's pixels as an (h, w, 3) BGR array for opencv.

    A 32-bit surface with the usual masks is BGRA in memory: read in place
    (about 0.5 ms at 1280x720, against 5-8 ms through ``tobytes``); any other
    layout goes through an RGB copy.
    """
    w, h = surface.get_size()
    if surface.get_bitsize() == 32 and surface.get_masks()[:3] == (0xFF0000, 0xFF00, 0xFF):
        buf = surface.get_buffer()  # locks the surface until released
        try:
            rows = np.frombuffer(buf, dtype=np.uint8).reshape(h, surface.get_pitch() // 4, 4)
            return cv2.cvtColor(np.ascontiguousarray(rows[:, :w]), cv2.COLOR_BGRA2BGR)
        finally:
            del buf
    rgb = np.frombuffer(pygame_tobytes(surface), dtype=np.uint8).reshape(h, w, 3)
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)


def pygame_tobytes(surface: Any) -> bytes:
    import pygame

    return pygame.image.tobytes(surface, "RGB")


def render_video(
    db: str | os.PathLike[str],
    session_id: int,
    out: str | os.PathLike[str],
    *,
    size: tuple[int, int] = (1280, 720),
    fps: int = 30,
    traces: bool = True,
    seconds: float | None = None,
) -> dict[str, Any]:
    """Render recorded session ``session_id`` of database ``db`` to ``out``.

    Args:
        size: frame size in pixels (even numbers).
        fps: frame rate; a frame is drawn every ``control_hz / fps`` ticks
            (rounded), so the video lasts as long as the session.
        traces: add the adaptation-trace panel (bottom quarter).
        seconds: render only the first ``seconds`` of session time.

    Returns ``{"path", "frames", "fps", "size", "duration_s", "wall_s"}``.
    Raises :class:`VideoError` for an unknown session, a file type without a
    codec, or a writer that cannot be opened.
    """
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    if "pygame" not in sys.modules:
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # off-screen only: no window
    import cv2
    import numpy as np
    import pygame

    from devices.input import NO_INPUT
    from game.reports.traces import session_traces
    from game.runtime.build import build_session
    from game.store import SessionStore

    out = Path(out)
    codec = CODECS.get(out.suffix.lower())
    if codec is None:
        raise VideoError(f"{out.name}: unknown video type; use one of {', '.join(CODECS)}")
    w, h = int(size[0]) & ~1, int(size[1]) & ~1
    if not 1 <= fps <= 120:
        raise VideoError(f"fps must be in [1, 120], got {fps}")
    with SessionStore(db) as store:
        try:
            row = store.get_session(session_id)
        except KeyError:
            raise VideoError(f"no session {session_id} in {Path(str(db)).name}") from None
        if not row.get("n_samples"):
            raise VideoError(f"session {session_id} has no recorded samples to render")
        trace = session_traces(store, session_id) if traces else None
    t0 = time.perf_counter()
    session = build_session(replay_options(row, db))
    pygame.display.init()
    pygame.font.init()
    panel_h = h // 4 if traces else 0
    canvas = pygame.Surface((w, h), 0, 32)
    game_surface = canvas.subsurface(pygame.Rect(0, 0, w, h - panel_h))
    view = session.spec.make_view(session.config)
    duration = float(row.get("duration_s") or 0.0)
    if seconds is not None:
        duration = min(duration, seconds) if duration else seconds
    panel: Any = None  # the trace panel (a pygame Surface) and its plot rect
    plot: Any = None
    font = pygame.font.Font(None, max(14, round(h / 36)))
    if trace is not None:
        panel, plot = trace_panel((w, panel_h), trace, pygame.font.Font(None, max(12, h // 48)),
                                  duration)  # fmt: skip
    out.parent.mkdir(parents=True, exist_ok=True)
    writer = cv2.VideoWriter(str(out), cv2.VideoWriter.fourcc(*codec), float(fps), (w, h))
    if not writer.isOpened():
        session.finish("aborted")
        raise VideoError(f"{out.name}: opencv cannot write {codec} video here")
    per_frame = max(1, round(session.control_hz / fps))
    frames = 0
    status = "aborted"
    try:
        ticks = 0
        end_t = seconds if seconds is not None else math.inf
        while not session.done and session.t < end_t - 1e-9:
            session.tick(NO_INPUT)
            ticks += 1
            if ticks % per_frame:
                continue
            snap = session.snapshot()
            view.draw(game_surface, snap, 1.0)
            score = float(snap.get("score", session.score))
            draw_caption(game_surface, caption_text(row, session.t, duration, score), font)
            if panel is not None:
                canvas.blit(panel, (0, h - panel_h))
                x = plot.x + round(min(session.t / duration, 1.0) * plot.width) if duration else 0
                pygame.draw.line(
                    canvas,
                    PALETTE.highlight,
                    (x, h - panel_h + plot.y),
                    (x, h - panel_h + plot.bottom),
                )
            writer.write(bgr_frame(canvas, cv2, np))
            frames += 1
        status = "complete"
    finally:
        writer.release()
        session.finish(status)
    return {
        "path": str(out),
        "frames": frames,
        "fps": fps,
        "size": (w, h),
        "duration_s": session.t,
        "wall_s": time.perf_counter() - t0,
    }
