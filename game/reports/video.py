"""Render a recorded session to a video file, off-screen (``main.py export ID --video``).

The session is played back through the one :class:`~game.runtime.session.Session`
with the replay device (its recorded samples, its recorded parameters and
seed), and the game's own view draws every ``control_hz / fps``-th tick into
an off-screen surface; opencv's ``VideoWriter`` encodes the frames (``mp4v``
for ``.mp4``, ``MJPG`` for ``.avi``). With ``traces`` the bottom quarter of
each frame is a panel with the session's adaptation channels over the whole
session (drawn once) and a cursor at the frame's session time.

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


def trace_panel(
    size: tuple[int, int],
    trace: Mapping[str, Any],
    font: Any,
    duration_s: float,
) -> tuple[Any, Any]:
    """The adaptation-trace panel (a pygame Surface) and its plot rect.

    One line per channel element, each scaled to its own range over the
    session (labelled with it), x = session time over ``duration_s``.
    """
    import pygame

    w, h = size
    surf = pygame.Surface(size)
    surf.fill(PALETTE.bg)
    pygame.draw.line(surf, PALETTE.line, (0, 0), (w, 0))
    t = list(trace.get("t") or [])
    channels: dict[str, Sequence[float]] = dict(trace.get("channels") or {})
    legend_w = min(300, w // 3)
    plot = pygame.Rect(legend_w + 8, 8, w - legend_w - 20, h - 16)
    pygame.draw.rect(surf, PALETTE.grid, plot, 1)
    span = duration_s if duration_s > 0 else (t[-1] if t else 1.0)
    line_h = font.get_linesize()
    for i, (name, values) in enumerate(channels.items()):
        colour = TRACE_COLOURS[i % len(TRACE_COLOURS)]
        finite = [v for v in values if math.isfinite(v)]
        if not finite or len(values) != len(t):
            continue
        lo, hi = min(finite), max(finite)
        text = f"{name}  {lo:.3g}..{hi:.3g}"
        if hi - lo < 1e-12:
            text = f"{name}  {lo:.3g} (constant)"
            lo, hi = lo - 0.5, hi + 0.5
        pts = [
            (
                plot.x + round(min(max(tt / span, 0.0), 1.0) * plot.width),
                plot.bottom - round((v - lo) / (hi - lo) * plot.height),
            )
            for tt, v in zip(t, values, strict=True)
            if math.isfinite(v)
        ]
        if len(pts) > 1:
            pygame.draw.lines(surf, colour, False, pts, 2)
        y = 6 + i * line_h
        if y + line_h < h:
            text = fit_text(font, text, legend_w)
            surf.blit(font.render(text, True, colour), (8, y))
    if not channels:
        msg = font.render("no adaptation channels recorded", True, PALETTE.dim)
        surf.blit(msg, msg.get_rect(center=plot.center))
    return surf, plot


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
    from game.reports.pdf import adaptation_trace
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
        trace = adaptation_trace(store, session_id) if traces else None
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
    if trace is not None:
        font = pygame.font.Font(None, 20 if w >= 1000 else 16)
        panel, plot = trace_panel((w, panel_h), trace, font, duration)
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
            view.draw(game_surface, session.snapshot(), 1.0)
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
