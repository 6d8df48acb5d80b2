"""Charts drawn with pygame primitives: progress across sessions and live traces.

- :func:`draw_series_chart`: one measure over dated sessions, one line per
  condition (results and history screens);
- :func:`polyline`, :func:`nice_limits`: a live trace in a plot cell (the
  therapist console);
- :func:`draw_rows`: label/value rows in up to three columns (results).

Axis rules: :func:`nice_range` puts a progress axis on round numbers that
include 0; :func:`nice_limits` pads a live trace's band around its values.
Colours come from the palette (:class:`levels.view.Palette`).
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Mapping, Sequence
from typing import Any  # Any: pygame surfaces, rects and fonts

from game.programs.progress import ABORTED, CALIBRATION, Point, trend
from game.ui.format import format_score
from levels.view import STANDARD, Palette, fit_text


def nice_step(span: float, ticks: int = 4) -> float:
    """A round grid step (1, 2, 2.5 or 5 × 10^k) so that ``ticks`` steps cover ``span``."""
    raw = span / ticks
    mag = 10.0 ** math.floor(math.log10(raw))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        if raw <= m * mag + 1e-12:
            return m * mag
    return 10.0 * mag


def nice_range(lo: float, hi: float, ticks: int = 4) -> tuple[float, float]:
    """Axis limits on round numbers that include 0 and [lo, hi], ``ticks`` steps apart."""
    lo, hi = min(lo, 0.0), max(hi, 0.0)
    if hi - lo < 1e-9:
        hi = lo + 1.0
    step = nice_step(hi - lo, ticks)
    lo_n = math.floor(lo / step + 1e-9) * step
    while lo_n + ticks * step < hi - 1e-9:
        step = nice_step(step * ticks * 1.0001, ticks)
        lo_n = math.floor(lo / step + 1e-9) * step
    return lo_n, lo_n + ticks * step


def date_ticks(times: Sequence[_dt.datetime], n: int = 4) -> list[tuple[_dt.datetime, str]]:
    """Up to ``n`` evenly spaced x-axis labels between the first and last time: the hour
    within one day, else the day (``15 Dec``)."""
    if not times:
        return []
    lo, hi = min(times), max(times)
    span = (hi - lo).total_seconds()
    fmt = "%H:%M" if span < 86400 and lo.date() == hi.date() else "%d %b"
    if span <= 0:
        return [(lo, lo.strftime(fmt))]
    out: list[tuple[_dt.datetime, str]] = []
    for k in range(n):
        t = lo + _dt.timedelta(seconds=span * k / (n - 1))
        text = t.strftime(fmt)
        if not out or out[-1][1] != text:
            out.append((t, text))
    return out


def draw_series_chart(
    surface: Any,
    rect: Any,
    lines: Mapping[str, Sequence[Point]],
    font: Any,
    *,
    current_id: int | None = None,
    title: str = "",
    unit_label: str = "",
    palette: Palette = STANDARD,
) -> None:
    """A measure over time in ``rect``: one coloured, labelled line per condition.

    Points are placed at their session's start time (local dates on the x
    axis); complete points are joined, aborted ones drawn as hollow rings and
    calibration runs as hollow squares, never joined. The current session is
    ringed in the palette's highlight colour.
    """
    import pygame

    pygame.draw.rect(surface, palette.panel, rect, border_radius=8)
    pygame.draw.rect(surface, palette.line, rect, 1, border_radius=8)
    fg, grid, dim = palette.text, palette.grid, palette.dim
    colours = palette.series
    line_h = font.get_linesize()
    if title:
        surface.blit(font.render(title, True, fg), (rect.x + 12, rect.y + 6))
    points = [p for pts in lines.values() for p in pts]
    finite = [p for p in points if math.isfinite(p.value)]
    legend_h = line_h + 4
    small = rect.height < 200  # no axis-name line; two grid steps
    below = (1 if small else 2) * line_h + 8
    plot = pygame.Rect(
        rect.x + 60,
        rect.y + 12 + line_h,
        rect.width - 76,
        rect.height - 16 - line_h - below - legend_h,
    )
    steps = 2 if small else 4
    if not finite or plot.height < 20 or plot.width < 40:
        msg = font.render("No sessions to chart yet.", True, fg)
        surface.blit(msg, msg.get_rect(center=rect.center))
        return
    ys = [p.value for p in finite]
    lo, hi = nice_range(min(ys), max(ys), steps)
    dated = [p.when for p in finite if p.when is not None]
    t0 = min(dated) if dated else None
    span = (max(dated) - t0).total_seconds() if t0 is not None else 0.0
    order = {
        id(p): i for i, p in enumerate(sorted(finite, key=lambda q: (q.when is None, q.when or 0)))
    }  # noqa: E501

    def x_of(p: Point) -> int:
        if p.when is None or t0 is None or span <= 0:
            n = len(finite)
            return plot.centerx if n == 1 else plot.x + round(order[id(p)] * plot.width / (n - 1))
        return plot.x + round((p.when - t0).total_seconds() / span * plot.width)

    def y_of(v: float) -> int:
        return plot.bottom - round((v - lo) / (hi - lo) * plot.height)

    for k in range(steps + 1):  # horizontal grid with value labels
        v = lo + (hi - lo) * k / steps
        y = plot.bottom - round(k * plot.height / steps)
        pygame.draw.line(surface, grid, (plot.x, y), (plot.right, y))
        lab = font.render(format_score(v), True, fg)
        surface.blit(lab, (plot.x - lab.get_width() - 6, y - lab.get_height() // 2))
    pygame.draw.line(surface, fg, plot.bottomleft, plot.bottomright)
    pygame.draw.line(surface, fg, plot.bottomleft, plot.topleft)
    if t0 is not None:
        for when, text in date_ticks(dated, 4 if plot.width > 300 else 2):
            x = plot.x + (round((when - t0).total_seconds() / span * plot.width) if span else 0)
            if span <= 0:
                x = plot.centerx
            lab = font.render(text, True, fg)
            lx = min(max(x - lab.get_width() // 2, rect.x + 4), rect.right - lab.get_width() - 4)
            surface.blit(lab, (lx, plot.bottom + 4))
            pygame.draw.line(surface, fg, (x, plot.bottom), (x, plot.bottom + 3))
    if not small:
        axis = font.render(unit_label or "date (local time)", True, dim)
        surface.blit(axis, (plot.right - axis.get_width(), plot.bottom + 4 + line_h))
    legend: list[tuple[str, tuple[int, int, int], str]] = []
    for i, (condition, pts) in enumerate(lines.items()):
        colour = colours[i % len(colours)]
        joined = trend(pts)
        if len(joined) > 1:
            coords = [(x_of(p), y_of(p.value)) for p in sorted(joined, key=lambda q: x_of(q))]
            pygame.draw.lines(surface, colour, False, coords, 2)
        for p in pts:
            if not math.isfinite(p.value):
                continue
            c = (x_of(p), y_of(p.value))
            if p.kind == CALIBRATION:
                pygame.draw.rect(surface, colour, pygame.Rect(c[0] - 4, c[1] - 4, 9, 9), 2)
            else:
                pygame.draw.circle(surface, colour, c, 4, 2 if p.kind == ABORTED else 0)
            if current_id is not None and p.session_id == current_id:
                pygame.draw.circle(surface, palette.highlight, c, 8, 2)
        legend.append((condition, colour, "square" if condition == CALIBRATION else "dot"))
    if any(p.kind == ABORTED for p in points):
        legend.append(("aborted (not in trend)", dim, "ring"))
    x, y = rect.x + 12, rect.bottom - legend_h
    for text, colour, mark in legend:
        if mark == "square":
            text += " (not in trend)"
        img = font.render(text, True, fg)
        if x + 18 + img.get_width() > rect.right - 8 and x > rect.x + 12:
            break  # the legend ends where the box does
        cy = y + line_h // 2
        if mark == "square":
            pygame.draw.rect(surface, colour, pygame.Rect(x, cy - 4, 9, 9), 2)
        else:
            pygame.draw.circle(surface, colour, (x + 4, cy), 4, 2 if mark == "ring" else 0)
        surface.blit(img, (x + 14, y))
        x += 14 + img.get_width() + 16


def rows_layout(
    rows: Sequence[tuple[str, str]], width: int, height: int, font_for: Any, max_columns: int = 3
) -> tuple[int, int, int]:
    """(font px, columns, rows per column) for the largest font from 24 px down to 14 px
    at which every row fits in ``width`` x ``height``, using up to ``max_columns`` columns."""
    px = 24
    while True:
        font = font_for(px)
        row_h = font.get_linesize() + 2
        per_col = max(1, height // row_h)
        columns = math.ceil(len(rows) / per_col) if rows else 1
        label_w = max((font.size(a)[0] for a, _ in rows), default=0) + 12
        value_w = max((font.size(b)[0] for _, b in rows), default=0) + 16
        fits = columns <= max_columns and columns * (label_w + value_w) <= width
        if fits or px <= 14:
            return px, columns, per_col
        px -= 2


def rows_height(rows: Sequence[tuple[str, str]], width: int, font_for: Any) -> int:
    """The height the rows need at 16 px in up to three columns that fit ``width``."""
    font = font_for(16)
    row_h = font.get_linesize() + 2
    pair_w = max((font.size(a)[0] + font.size(b)[0] for a, b in rows), default=0) + 28
    columns = max(1, min(3, width // max(1, pair_w)))
    return math.ceil(len(rows) / columns) * row_h + 4


def draw_rows(
    surface: Any,
    rect: Any,
    rows: Sequence[tuple[str, str]],
    font_for: Any,
    palette: Palette = STANDARD,
) -> int:
    """The (label, value) rows in ``rect`` (:func:`rows_layout`); a label too long for its
    column is cut with an ellipsis. Returns the font size used."""
    if not rows:
        return 0
    px, columns, per_col = rows_layout(rows, rect.width, rect.height, font_for)
    font = font_for(px)
    row_h = font.get_linesize() + 2
    col_w = rect.width // max(1, columns)
    label_w = max(font.size(a)[0] for a, _ in rows) + 12
    lw = min(label_w, col_w * 3 // 5)
    for i, (label, value) in enumerate(rows):
        c, r = divmod(i, per_col)
        x, y = rect.x + c * col_w, rect.y + r * row_h
        first = i == 0
        text = fit_text(font, label, lw - 8)
        surface.blit(font.render(text, True, palette.dim), (x, y))
        colour = palette.emphasis if first else palette.text
        surface.blit(font.render(fit_text(font, value, col_w - lw - 8), True, colour), (x + lw, y))
    return px


def nice_limits(lo: float, hi: float) -> tuple[float, float]:
    """Axis limits around [lo, hi] with a margin; a flat line gets a ±0.5 (or ±5 %) band."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return 0.0, 1.0
    if hi - lo < 1e-12:
        pad = max(abs(hi) * 0.05, 0.5)
        return lo - pad, hi + pad
    pad = (hi - lo) * 0.08
    return lo - pad, hi + pad


def polyline(
    t: Sequence[float],
    v: Sequence[float],
    rect: tuple[int, int, int, int],
    t_range: tuple[float, float],
    v_range: tuple[float, float],
) -> list[tuple[int, int]]:
    """Pixel points of (t, v) in ``rect`` (x, y, w, h); NaN values are left out.

    At most one point per pixel column is kept (the last one), so a plot costs
    ``O(width)`` lines whatever the sampling rate.
    """
    x0, y0, w, h = rect
    t0, t1 = t_range
    lo, hi = v_range
    span_t = (t1 - t0) or 1.0
    span_v = (hi - lo) or 1.0
    cols: dict[int, tuple[int, int]] = {}
    for tt, vv in zip(t, v, strict=True):
        if not math.isfinite(vv) or tt < t0:
            continue
        x = x0 + round((tt - t0) / span_t * (w - 1))
        y = y0 + h - 1 - round((min(max(vv, lo), hi) - lo) / span_v * (h - 1))
        cols[x] = (x, y)
    return [cols[k] for k in sorted(cols)]
