"""Charts drawn with pygame primitives: progress across sessions and live traces.

- :func:`draw_series_chart`: one measure over dated sessions, one line per
  condition (results and history screens);
- :func:`polyline`, :func:`nice_limits`: a live trace in a plot cell (the
  therapist console);
- :func:`draw_rows`: label/value rows in up to three columns (results);
  :func:`draw_table`: a small table with a header row (results' comparisons).

Axis rules: :func:`nice_range` puts a progress axis on round numbers that
include 0, labelled with the decimals its step needs (:func:`tick_labels`);
progress charts count sessions on the x axis with their days as labels
(:func:`session_ticks`); :func:`nice_limits` pads a live trace's band around
its values and never past what the quantity can take. Colours come from the
palette (:class:`levels.view.Palette`), sizes from the caller's scaled font;
every text goes through :func:`levels.view.render_text`.
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Mapping, Sequence
from typing import Any  # Any: pygame surfaces, rects and fonts

from game.programs.progress import ABORTED, CALIBRATION, Point, trend
from levels.view import STANDARD, Palette, fit_text, render_text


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


def tick_decimals(lo: float, step: float, n: int) -> int:
    """Decimals that write the ``n + 1`` ticks ``lo + k·step`` exactly and all different
    (0, 0.25, 0.5 needs 2; 0.2, 0.4 needs 1; 150, 200 needs 0)."""
    for decimals in range(0, 10):
        texts = [f"{lo + k * step:.{decimals}f}" for k in range(n + 1)]
        exact = all(
            abs(float(t) - (lo + k * step)) <= abs(step) * 1e-6 for k, t in enumerate(texts)
        )
        if exact and len(set(texts)) == len(texts):
            return decimals
    return 9


def tick_labels(lo: float, hi: float, n: int) -> list[tuple[float, str]]:
    """(value, text) of the ``n + 1`` grid lines from ``lo`` to ``hi``: as many decimals as
    the step needs (:func:`tick_decimals`), the same for every line; ``-0`` written ``0``."""
    step = (hi - lo) / n
    decimals = tick_decimals(lo, step, n)
    out = []
    for k in range(n + 1):
        v = lo + k * step
        text = f"{v:.{decimals}f}"
        if float(text) == 0.0:
            text = text.lstrip("-")
        out.append((v, text))
    return out


def session_ticks(
    points: Sequence[Point], n: int
) -> tuple[dict[int, int], list[tuple[int, str, str]]]:
    """Sessions by number: (x index of each point by ``id``, ticks ``(index, number,
    day)``). Every point gets its own place in start order (1 = the first session shown);
    at most ``n`` ticks are labelled, and a tick names its day (``02 Dec``) when it is the
    first labelled session of that day."""
    order = sorted(
        points,
        key=lambda p: (p.when is None, p.when or _dt.datetime.min.replace(tzinfo=_dt.UTC),
                       p.session_id or 0),
    )  # fmt: skip
    index = {id(p): i for i, p in enumerate(order)}
    every = max(1, math.ceil(len(order) / max(1, n)))
    ticks: list[tuple[int, str, str]] = []
    last_day = None
    for i, p in enumerate(order):
        if i % every and i != len(order) - 1:
            continue
        day = p.when.strftime("%d %b") if p.when is not None else ""
        ticks.append((i, str(i + 1), day if day != last_day else ""))
        last_day = day or last_day
    return index, ticks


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
    empty_text: str = "No sessions to chart yet.",
) -> None:
    """A measure across sessions in ``rect``: one coloured, labelled line per condition.

    The x axis counts sessions (1 = the first shown) in the order they started, and
    names the day under the first session of each day, so every session has a place
    of its own and a date reads true. Complete points are joined, aborted ones drawn
    as hollow rings and calibration runs as hollow squares, never joined; a session
    without a value (NaN: no data) keeps its place but has no point, so missing never
    reads as 0. The current session is ringed in the palette's highlight colour. The
    y axis includes 0 and is labelled with as many decimals as its step
    needs. Sizes follow ``font`` (a layout's scaled font).
    """
    import pygame

    line_h = font.get_linesize()
    u = max(1, line_h // 14)  # one "line unit": marks and gaps scale with the text
    pygame.draw.rect(surface, palette.panel, rect, border_radius=4 * u)
    pygame.draw.rect(surface, palette.line, rect, 1, border_radius=4 * u)
    fg, grid, dim = palette.text, palette.grid, palette.dim
    colours = palette.series
    pad = line_h // 2
    if title:
        img = render_text(font, fit_text(font, title, rect.width - 2 * pad), fg)
        surface.blit(img, (rect.x + pad, rect.y + pad // 2))
    points = [p for pts in lines.values() for p in pts]
    finite = [p for p in points if math.isfinite(p.value)]
    legend_h = line_h + pad // 2
    small = rect.height < 10 * line_h  # no axis-name line; two grid steps
    steps = 2 if small else 4
    if not finite:
        text = empty_text if not points else "No data yet: no session produced this measure."
        msg = render_text(font, fit_text(font, text, rect.width - 2 * pad), fg)
        surface.blit(msg, msg.get_rect(center=rect.center))
        return
    ys = [p.value for p in finite]
    lo, hi = nice_range(min(ys), max(ys), steps)
    ticks_y = tick_labels(lo, hi, steps)
    label_w = max(font.size(t)[0] for _, t in ticks_y)
    below = (1 if small else 3) * line_h + pad  # numbers, days and the axis' name
    plot = pygame.Rect(
        rect.x + pad + label_w + pad,
        rect.y + pad + line_h + pad // 2,
        rect.width - 3 * pad - label_w - pad,
        rect.height - 2 * pad - line_h - below - legend_h,
    )
    if plot.height < 2 * line_h or plot.width < 4 * line_h:
        msg = render_text(font, fit_text(font, "Too small for a chart", rect.width - 8), dim)
        surface.blit(msg, msg.get_rect(center=rect.center))
        return
    tick_w = max(font.size("00 Mmm")[0], 1)
    index, ticks_x = session_ticks(points, max(1, plot.width // (tick_w + pad)))
    n = len(points)

    def x_of(p: Point) -> int:
        return plot.centerx if n == 1 else plot.x + round(index[id(p)] * plot.width / (n - 1))

    def x_at(i: int) -> int:
        return plot.centerx if n == 1 else plot.x + round(i * plot.width / (n - 1))

    def y_of(v: float) -> int:
        return plot.bottom - round((v - lo) / (hi - lo) * plot.height)

    for k, (_v, text) in enumerate(ticks_y):  # horizontal grid with value labels
        y = plot.bottom - round(k * plot.height / steps)
        pygame.draw.line(surface, grid, (plot.x, y), (plot.right, y))
        lab = render_text(font, text, fg)
        surface.blit(lab, (plot.x - lab.get_width() - pad, y - lab.get_height() // 2))
    pygame.draw.line(surface, fg, plot.bottomleft, plot.bottomright)
    pygame.draw.line(surface, fg, plot.bottomleft, plot.topleft)
    right_edge = rect.x + pad
    for i, number, day in ticks_x:
        x = x_at(i)
        pygame.draw.line(surface, fg, (x, plot.bottom), (x, plot.bottom + u * 3))
        for row, text, colour in ((0, number, fg), (1, day, dim)):
            if not text or (row == 1 and small):
                continue
            lab = render_text(font, text, colour)
            lx = min(max(x - lab.get_width() // 2, rect.x + 2), rect.right - lab.get_width() - 2)
            if row == 1:
                if lx < right_edge:
                    continue  # this day's name would run into the last one
                right_edge = lx + lab.get_width() + pad
            surface.blit(lab, (lx, plot.bottom + u * 3 + row * line_h))
    if not small:
        axis_text = unit_label or "session, by date"
        axis = render_text(font, fit_text(font, axis_text, plot.width // 2), dim)
        surface.blit(axis, (plot.right - axis.get_width(), plot.bottom + u * 3 + 2 * line_h))
    legend: list[tuple[str, tuple[int, int, int], str]] = []
    r = 2 * u + 2
    for i, (condition, pts) in enumerate(lines.items()):
        colour = colours[i % len(colours)]
        joined = trend(pts)
        if len(joined) > 1:
            coords = [(x_of(p), y_of(p.value)) for p in sorted(joined, key=x_of)]
            pygame.draw.lines(surface, colour, False, coords, max(2, u))
        for p in pts:
            if not math.isfinite(p.value):
                continue
            c = (x_of(p), y_of(p.value))
            if p.kind == CALIBRATION:
                side = 2 * r + 1
                pygame.draw.rect(surface, colour, pygame.Rect(c[0] - r, c[1] - r, side, side), u)
            else:
                pygame.draw.circle(surface, colour, c, r, u if p.kind == ABORTED else 0)
            if current_id is not None and p.session_id == current_id:
                pygame.draw.circle(surface, palette.highlight, c, 2 * r, u)
        legend.append((condition, colour, "square" if condition == CALIBRATION else "dot"))
    if any(p.kind == ABORTED for p in points):
        legend.append(("aborted (not in trend)", dim, "ring"))
    x, y = rect.x + pad, rect.bottom - legend_h
    for text, colour, mark in legend:
        if mark == "square":
            text += " (not in trend)"
        img = render_text(font, text, fg)
        if x + 3 * r + img.get_width() > rect.right - pad and x > rect.x + pad:
            break  # the legend ends where the box does
        cy = y + line_h // 2
        if mark == "square":
            side = 2 * r + 1
            pygame.draw.rect(surface, colour, pygame.Rect(x, cy - r, side, side), u)
        else:
            pygame.draw.circle(surface, colour, (x + r, cy), r, u if mark == "ring" else 0)
        surface.blit(img, (x + 3 * r, y))
        x += 3 * r + img.get_width() + 2 * pad


def rows_layout(
    rows: Sequence[tuple[str, str]],
    width: int,
    height: int,
    font_for: Any,
    max_columns: int = 3,
    *,
    largest: int = 24,
    smallest: int = 14,
) -> tuple[int, int, int]:
    """(font px, columns, rows per column) for the largest font from ``largest`` px down to
    ``smallest`` px at which every row fits in ``width`` x ``height``, in up to
    ``max_columns`` columns (the screen passes its layout's scaled sizes)."""
    px = largest
    step = max(1, round(largest / 12))
    while True:
        font = font_for(px)
        row_h = font.get_linesize() + 2
        per_col = max(1, height // row_h)
        columns = math.ceil(len(rows) / per_col) if rows else 1
        label_w = max((font.size(a)[0] for a, _ in rows), default=0) + font.size("  ")[0]
        value_w = max((font.size(b)[0] for _, b in rows), default=0) + font.size("   ")[0]
        fits = columns <= max_columns and columns * (label_w + value_w) <= width
        if fits or px <= smallest:
            return px, columns, per_col
        px = max(smallest, px - step)


def rows_height(rows: Sequence[tuple[str, str]], width: int, font_for: Any, px: int = 16) -> int:
    """The height the rows need at ``px`` in up to three columns that fit ``width``."""
    font = font_for(px)
    row_h = font.get_linesize() + 2
    pair_w = max((font.size(a)[0] + font.size(b)[0] for a, b in rows), default=0)
    pair_w += font.size("     ")[0]
    columns = max(1, min(3, width // max(1, pair_w)))
    return math.ceil(len(rows) / columns) * row_h + 4


def draw_rows(
    surface: Any,
    rect: Any,
    rows: Sequence[tuple[str, str]],
    font_for: Any,
    palette: Palette = STANDARD,
    *,
    largest: int = 24,
    smallest: int = 14,
) -> int:
    """The (label, value) rows in ``rect`` (:func:`rows_layout`); a label too long for its
    column is cut with an ellipsis. Returns the font size used."""
    if not rows:
        return 0
    px, columns, per_col = rows_layout(
        rows, rect.width, rect.height, font_for, largest=largest, smallest=smallest
    )
    font = font_for(px)
    row_h = font.get_linesize() + 2
    col_w = rect.width // max(1, columns)
    gap = font.size("  ")[0]
    label_w = max(font.size(a)[0] for a, _ in rows) + gap
    value_w = max(font.size(b)[0] for _, b in rows) + gap
    lw = min(label_w, max(col_w * 3 // 5, col_w - value_w))  # labels whole when they fit
    for i, (label, value) in enumerate(rows):
        c, r = divmod(i, per_col)
        x, y = rect.x + c * col_w, rect.y + r * row_h
        if y + font.get_height() > rect.bottom:
            continue  # no room (a smallest font that still does not fit)
        first = i == 0
        text = fit_text(font, label, lw - gap)
        surface.blit(render_text(font, text, palette.dim), (x, y))
        colour = palette.emphasis if first else palette.text
        value_text = fit_text(font, value, col_w - lw - gap)
        surface.blit(render_text(font, value_text, colour), (x + lw, y))
    return px


def draw_table(
    surface: Any,
    rect: Any,
    rows: Sequence[tuple[str, Sequence[str]]],
    font: Any,
    palette: Palette = STANDARD,
) -> int:
    """A table (first row: the header) in ``rect``, one line per row at ``font``'s line
    pitch; cells are cut with an ellipsis. Returns the height used."""
    if not rows:
        return 0
    row_h = font.get_linesize()
    ncol = 1 + max(len(cells) for _label, cells in rows)
    label_w = max(font.size(str(label))[0] for label, _ in rows) + font.size("  ")[0]
    label_w = min(label_w, rect.width * 2 // (ncol + 1))
    col_w = (rect.width - label_w) // max(1, ncol - 1)
    y = rect.y
    for r, (label, cells) in enumerate(rows):
        if y + row_h > rect.bottom:
            break
        colour = palette.text if r == 0 else palette.dim
        text = fit_text(font, str(label), label_w - 6)
        surface.blit(render_text(font, text, colour), (rect.x, y))
        for c, cell in enumerate(cells):
            img = render_text(font, fit_text(font, str(cell), col_w - 6), palette.text)
            surface.blit(img, (rect.x + label_w + c * col_w, y))
        y += row_h
    return y - rect.y


def nice_limits(
    lo: float, hi: float, lower: float | None = None, upper: float | None = None
) -> tuple[float, float]:
    """Axis limits around [lo, hi] with a margin; a flat line gets a ±0.5 (or ±5 %) band.

    ``lower`` and ``upper`` are the values the quantity can take (a score or an error
    is never below 0, an accuracy never above 1): the limits never pass them.
    """
    if not (math.isfinite(lo) and math.isfinite(hi)):
        lo_, hi_ = 0.0, 1.0
    elif hi - lo < 1e-12:
        pad = max(abs(hi) * 0.05, 0.5)
        lo_, hi_ = lo - pad, hi + pad
    else:
        pad = (hi - lo) * 0.08
        lo_, hi_ = lo - pad, hi + pad
    if lower is not None and lo_ < lower:
        lo_ = lower
        hi_ = max(hi_, lower + 1e-9)
    if upper is not None and hi_ > upper:
        hi_ = upper
        lo_ = min(lo_, upper - 1e-9)
    return lo_, hi_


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
