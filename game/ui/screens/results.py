"""Results screen after a session (score, duration, key metrics, progress chart, note),
and the history screen of one subject (sessions, charts per game and measure, CSV
export, PDF report, replay).

The key metrics are the game's own list (``LevelSpec.key_metrics``), a dict
metric one row per element (``game/programs/progress.py``). The chart shows one
measure of this subject in this game across sessions, one labelled series per
condition, dates on the x axis (local time); aborted sessions (hollow rings)
and calibration runs (hollow squares) are shown but never joined into a
trend. It is drawn once with pygame primitives into a cached surface (on
enter and on resize), never per frame.
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from game.programs.progress import (
    ABORTED,
    CALIBRATION,
    Point,
    format_local,
    format_metric,
    metric_label,
    metric_rows,
    series,
    sweep_problem,
    trend,
)
from game.ui.hud import format_clock, format_score
from game.ui.scenes import GuiScene, MessageArea

__all__ = ["format_metric", "key_metrics", "ResultsScene", "HistoryScene"]

#: Okabe-Ito colours: told apart with any colour vision
SERIES_COLOURS: tuple[tuple[int, int, int], ...] = (
    (86, 180, 233),
    (230, 159, 0),
    (0, 158, 115),
    (204, 121, 167),
    (240, 228, 66),
    (213, 94, 0),
    (0, 114, 178),
)
CURRENT = (250, 250, 250)


def format_duration(seconds: float) -> str:
    """``12.5 s`` below a minute, else ``m:ss``."""
    if math.isfinite(seconds) and 0 <= seconds < 60:
        return f"{seconds:.1f} s"
    return format_clock(seconds)


def key_metrics(metrics: Mapping[str, Any], names: Sequence[str] = ()) -> list[tuple[str, str]]:
    """(label, text) rows of the game's key metrics ``names`` (every metric when empty)."""
    return metric_rows(metrics, names)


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
) -> None:
    """A measure over time in ``rect``: one coloured, labelled line per condition.

    Points are placed at their session's start time (local dates on the x
    axis); complete points are joined, aborted ones drawn as hollow rings and
    calibration runs as hollow squares, never joined. The current session is
    ringed in white.
    """
    import pygame

    pygame.draw.rect(surface, (30, 33, 44), rect, border_radius=8)
    pygame.draw.rect(surface, (70, 76, 96), rect, 1, border_radius=8)
    fg, grid, dim = (225, 228, 238), (55, 60, 78), (160, 165, 180)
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
    span = (max(dated) - t0).total_seconds() if dated else 0.0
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
        colour = SERIES_COLOURS[i % len(SERIES_COLOURS)]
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
                pygame.draw.circle(surface, CURRENT, c, 8, 2)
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


def fit_text(font: Any, text: str, width: int) -> str:
    """``text`` cut with an ellipsis so that it renders within ``width`` pixels."""
    if font.size(text)[0] <= width:
        return text
    while text and font.size(text + "…")[0] > width:
        text = text[:-1]
    return text + "…"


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


def draw_rows(surface: Any, rect: Any, rows: Sequence[tuple[str, str]], font_for: Any) -> int:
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
        surface.blit(font.render(text, True, (170, 175, 190)), (x, y))
        colour = (250, 220, 120) if first else (235, 235, 240)
        surface.blit(font.render(fit_text(font, value, col_w - lw - 8), True, colour), (x + lw, y))
    return px


def _spec(game: Any) -> Any:
    from levels.base import registered

    return registered(include_test_only=True).get(str(game))


class ResultsScene(GuiScene):
    """Shown after a session; a note field; buttons: Play again (or Next plan step),
    Main menu, Quit.

    Args:
        summary: ``Session.finish()``'s dict (score, duration_s, metrics, ...).
        options: the session's options (for Play again); None hides that button.
        choice: the menu selection to return to.
        plan_next: optional callable that starts the subject's next plan step (the
            plan screen passes it); the first button is then "Next plan step".
    """

    name = "results"

    def __init__(
        self,
        summary: Mapping[str, Any],
        *,
        options: Any = None,
        choice: Any = None,
        plan_next: Any = None,
    ):
        super().__init__()
        self.summary = dict(summary)
        self.options = options
        self.choice = choice
        self.plan_next = plan_next
        self.sessions: list[dict[str, Any]] = []
        self.history_error: str | None = None
        self.chart: Any = None
        self.chart_rect: Any = None
        self.rows: list[tuple[str, str]] = []
        self.rows_surface: Any = None
        self.rows_rect: Any = None
        #: the game's side-by-side table of this subject's sessions (header row first)
        self.comparison: list[tuple[str, list[str]]] = []
        self.comparison_surface: Any = None
        self.comparison_rect: Any = None
        self.note = ""

    @property
    def complete(self) -> bool:
        return self.summary.get("status", "complete") == "complete"

    @property
    def spec(self) -> Any:
        return _spec(self.summary.get("game"))

    @property
    def warning(self) -> str | None:
        """Why a complete session did not do its job (a failed pre-train sweep), or None."""
        return sweep_problem(self.summary.get("metrics") or {})

    def title_text(self) -> str:
        if not self.complete:
            return "Session ended early"
        if self.warning is not None:
            return "Sweep failed" if self.warning.startswith("Sweep failed") else "Sweep: warning"
        return "Session complete"

    def enter(self) -> None:
        subject = self.summary.get("subject")
        if subject:
            try:
                game = self.summary.get("game")
                self.sessions = [
                    r for r in self.app.store.list_sessions(subject) if r.get("game") == game
                ]
                self.comparison = self._comparison()
                sid = self.summary.get("session_id")
                if sid is not None:
                    self.note = self.app.store.note(int(sid))
            except Exception as exc:  # the results must show even if the history cannot be read
                self.history_error = f"History unavailable: {exc}"
        self.rows = self.result_rows()
        super().enter()

    def _comparison(self) -> list[tuple[str, list[str]]]:
        spec = self.spec
        if spec is None or spec.compare_sessions is None:
            return []
        done = [row for row in self.sessions if row.get("status") == "complete"]
        return list(spec.compare_sessions(done))

    def result_rows(self) -> list[tuple[str, str]]:
        """Score (under the game's name for it), duration, game, subject, session, then
        every key metric the game declares, dicts per element."""
        s = self.summary
        spec = self.spec
        sid = s.get("session_id")
        rows = [
            (getattr(spec, "score_label", "Score"), format_score(float(s.get("score", math.nan)))),
            ("Duration", format_duration(float(s.get("duration_s", 0.0)))),
            ("Game", str(s.get("game", ""))),
            ("Subject", str(s.get("subject") or "–")),
            ("Session", str(sid) if sid is not None else "–"),
        ]
        names = tuple(getattr(spec, "key_metrics", ()) or ())
        return rows + key_metrics(s.get("metrics") or {}, names)

    def points(self) -> dict[str, list[Point]]:
        """The score series of this subject in this game, the current session included."""
        rows = list(self.sessions)
        sid = self.summary.get("session_id")
        if sid is None or all(r.get("id") != sid for r in rows):
            now = _dt.datetime.now(_dt.UTC).isoformat()
            rows.append(
                {
                    "id": sid,
                    "status": self.summary.get("status", "complete"),
                    "score": self.summary.get("score"),
                    "started_at": now,
                    "protocol": self.summary.get("protocol"),
                    "config": {"params": dict(getattr(self.options, "overrides", None) or {})},
                    "metrics": self.summary.get("metrics") or {},
                }
            )
        return series(rows, self.spec, "score")

    def build(self) -> None:
        import pygame
        from pygame_gui.elements import UIButton, UILabel, UITextEntryLine

        m = self.manager
        w, h = self.app.size
        el: dict[str, Any] = {}
        self.el = el
        warn = self.warning if self.complete else None
        oid = "#title"
        title_h = 50 if h >= 480 else 48
        el["title"] = UILabel(pygame.Rect(0, 8, w, title_h), self.title_text(), m, object_id=oid)
        margin = max(12, min(40, w // 32))
        top = 8 + title_h + 4
        bh = 50 if h >= 480 else 36
        by = h - bh - 10
        gap = 8
        bw = min(200, (w - 2 * margin - 2 * gap) // 3)
        first = "Next plan step" if self.plan_next is not None else "Play again"
        el["again"] = UIButton(
            pygame.Rect(w // 2 - bw * 3 // 2 - gap, by, bw, bh), first, m, object_id="#primary"
        )
        if self.options is None and self.plan_next is None:
            el["again"].disable()
        el["menu"] = UIButton(pygame.Rect(w // 2 - bw // 2, by, bw, bh), "Main menu", m)
        el["quit"] = UIButton(
            pygame.Rect(w // 2 + bw // 2 + gap, by, bw, bh), "Quit", m, object_id="#danger"
        )
        # the therapist's note of this session, kept in the store on Enter or "Save note"
        ny = by - 36 - gap
        note_ok = self.summary.get("session_id") is not None and bool(self.summary.get("subject"))
        sw = 130
        el["note"] = UITextEntryLine(
            pygame.Rect(margin, ny, w - 2 * margin - sw - gap, 36),
            m,
            placeholder_text="Therapist note for this session",
        )
        if self.note:
            el["note"].set_text(self.note)
        el["save_note"] = UIButton(pygame.Rect(w - margin - sw, ny, sw, 36), "Save note", m)
        if not note_ok:
            el["note"].disable()
            el["save_note"].disable()
        msg_h = 52 if warn else 44 if h >= 480 else 30  # a warning gets two lines
        el["message"] = MessageArea(
            pygame.Rect(margin, ny - msg_h - 4, w - 2 * margin, msg_h),
            m,
            text=warn or self.history_error or "",
            error=bool(warn or self.history_error),
        )
        body = pygame.Rect(margin, top, w - 2 * margin, ny - msg_h - 8 - top)
        wide = body.width >= 760
        left_w = body.width * 9 // 20 if wide else body.width
        if wide:
            rows_h = body.height
        else:  # the rows first; the chart gets what is left if that is enough to read
            need = rows_height(self.rows, left_w, self.app.font)
            rows_h = need if body.height - need >= 140 else body.height
        self.rows_rect = pygame.Rect(body.x, body.y, left_w, rows_h)
        self.render_rows()
        if wide:
            right = pygame.Rect(body.x + left_w + 20, body.y, body.width - left_w - 20, body.height)
        else:
            right = pygame.Rect(body.x, self.rows_rect.bottom + 6, body.width,
                                body.bottom - self.rows_rect.bottom - 6)  # fmt: skip
        self.chart = self.chart_rect = None
        self.comparison_surface = self.comparison_rect = None
        if right.height < 140:
            return  # a small window: the numbers matter more than the chart
        if self.comparison and right.height > 200:
            table_h = min(right.height // 2, 26 * len(self.comparison) + 8)
            self.render_comparison(
                pygame.Rect(right.left, right.bottom - table_h, right.width, table_h)
            )
            right.height -= table_h + 12
        self.render_chart(right)

    def render_rows(self) -> None:
        import pygame

        surf = pygame.Surface(self.rows_rect.size, pygame.SRCALPHA)
        draw_rows(surf, surf.get_rect(), self.rows, self.app.font)
        self.rows_surface = surf

    def render_comparison(self, rect: Any) -> None:
        """Draw the game's comparison table once into a cached surface."""
        import pygame

        self.comparison_rect = rect
        surf = pygame.Surface(rect.size, pygame.SRCALPHA)
        rows = self.comparison
        font = self.app.font(self.layout.px(20))
        ncol = 1 + max(len(cells) for _label, cells in rows)
        label_w = rect.width * 2 // (ncol + 1)
        col_w = (rect.width - label_w) // max(1, ncol - 1)
        row_h = min(26, rect.height // max(1, len(rows)))
        for r, (label, cells) in enumerate(rows):
            colour = (235, 235, 240) if r == 0 else (170, 175, 185)
            surf.blit(font.render(fit_text(font, str(label), label_w - 6), True, colour),
                      (0, r * row_h))  # fmt: skip
            for c, cell in enumerate(cells):
                img = font.render(fit_text(font, str(cell), col_w - 6), True, (235, 235, 240))
                surf.blit(img, (label_w + c * col_w, r * row_h))
        self.comparison_surface = surf

    def render_chart(self, rect: Any) -> None:
        """Draw the history chart once into a cached surface."""
        import pygame

        self.chart_rect = rect
        surf = pygame.Surface(rect.size, pygame.SRCALPHA)
        if self._game_figure(surf):  # the game's own figure (ring-wire: Figs. 3 and 5)
            self.chart = surf
            return
        subject = self.summary.get("subject")
        game = self.summary.get("game", "")
        title = f"Scores of {subject} in {game}" if subject else "No subject: no score history"
        draw_series_chart(
            surf,
            surf.get_rect(),
            self.points() if subject else {},
            self.app.font(20 if rect.height > 240 else 16),
            current_id=self.summary.get("session_id"),
            title=title,
        )
        self.chart = surf

    def _game_figure(self, surf: Any) -> bool:
        """A game's view may draw its own results figure: ``draw_results(surface, rect,
        summary, sessions, font) -> bool`` (False: the score chart instead)."""
        from levels.base import registered

        spec = registered(include_test_only=True).get(str(self.summary.get("game")))
        try:
            view = spec.make_view(spec.default_config()) if spec else None
            draw = getattr(view, "draw_results", None)
            sessions = [r for r in self.sessions if r.get("status") == "complete"]
            return bool(
                draw and draw(surf, surf.get_rect(), self.summary, sessions, self.app.font(20))
            )
        except Exception:  # a figure that cannot be drawn: the score chart shows instead
            return False

    def draw_content(self, surface: Any, alpha: float) -> None:
        if self.rows_surface is not None:
            surface.blit(self.rows_surface, self.rows_rect)
        if self.chart is not None:
            surface.blit(self.chart, self.chart_rect)
        if self.comparison_surface is not None:
            surface.blit(self.comparison_surface, self.comparison_rect)

    def on_event(self, event: Any) -> None:
        import pygame
        import pygame_gui

        if event.type == pygame_gui.UI_BUTTON_PRESSED:
            if event.ui_element is self.el.get("again"):
                if self.plan_next is not None:
                    self.plan_next(self)
                else:
                    self.play_again()
            elif event.ui_element is self.el.get("menu"):
                self.to_menu()
            elif event.ui_element is self.el.get("quit"):
                self.app.running = False
            elif event.ui_element is self.el.get("save_note"):
                self.save_note()
        elif event.type == pygame_gui.UI_TEXT_ENTRY_FINISHED and event.ui_element is self.el.get(
            "note"
        ):
            self.save_note()
        elif event.type == pygame.KEYDOWN and event.key in (pygame.K_RETURN, pygame.K_ESCAPE):
            if self.el["note"].is_focused:
                return  # Enter in the note saves it (above); Esc leaves the field
            self.to_menu()

    def save_note(self, text: str | None = None) -> bool:
        """Keep the note field's text as the session's therapist note."""
        sid = self.summary.get("session_id")
        if sid is None:
            self.el["message"].show("This session was not recorded: no note.", error=True)
            return False
        note = self.el["note"].get_text() if text is None else text
        try:
            self.app.store.set_note(int(sid), note)
        except Exception as exc:  # a locked or read-only database: say so, keep the text
            self.el["message"].show(f"Note not saved: {exc}", error=True)
            return False
        self.note = note.strip()
        self.el["message"].show("Note saved." if self.note else "Note removed.")
        return True

    def to_menu(self) -> None:
        from game.ui.screens.main_menu import MainMenu

        self.stack.replace(MainMenu(choice=self.choice))

    def play_again(self) -> bool:
        """Same game, subject, device and settings; a new seed."""
        import dataclasses

        from game.store import StoreError
        from game.ui.app import SessionStartError

        if self.options is None:
            return False
        options = dataclasses.replace(self.options, seed=None)
        try:
            self.app.start_session(options, choice=self.choice)
        except SessionStartError as exc:
            self.el["message"].show(f"Cannot start {exc}", error=True)
            return False
        except (KeyError, ValueError, OSError, StoreError) as exc:
            self.el["message"].show(f"Cannot start: {exc}", error=True)
            return False
        return True


def session_line(row: Mapping[str, Any]) -> str:
    """One line of the history list: id, start (local time), game, status, score, duration."""
    started = format_local(row.get("started_at")) or str(row.get("started_at") or "")[:16]
    score = row.get("score")
    score_text = format_score(float(score)) if score is not None else "–"
    duration = row.get("duration_s")
    dur = format_duration(float(duration)) if duration is not None else "–"
    return (
        f"#{row['id']}  {started}  {row.get('game', '')}  {row.get('status', '')}"
        f"  score {score_text}  {dur}"
    )


class HistoryScene(GuiScene):
    """A subject's sessions: list, a chart per game and measure (every key metric,
    split by condition, dated), CSV export and replay of one session, the PDF report.

    Args:
        subject: the pseudonymous subject ID.
        game: the game whose chart is shown first; None: the last one played.
    """

    name = "history"
    ALL = "(all games)"

    def __init__(self, subject: str, game: str | None = None) -> None:
        super().__init__()
        self.subject = subject
        self.game = game
        self.measure = "score"
        self.sessions: list[dict[str, Any]] = []
        self.selected: int | None = None
        self.chart: Any = None
        self.chart_rect: Any = None

    def enter(self) -> None:
        try:
            self.sessions = list(self.app.store.list_sessions(self.subject))
        except Exception as exc:  # show the screen with the reason instead of failing
            self.sessions = []
            self.message, self.message_is_error = f"History unavailable: {exc}", True
        games = self.games()
        if self.game not in games:
            self.game = self.sessions[-1]["game"] if self.sessions else None
        super().enter()

    def games(self) -> list[str]:
        return sorted({str(r["game"]) for r in self.sessions})

    def shown(self) -> list[dict[str, Any]]:
        """Sessions in the list, newest first, of the chosen game (or all)."""
        rows = [r for r in self.sessions if self.game is None or r["game"] == self.game]
        return list(reversed(rows))

    def measures(self) -> list[str]:
        """The chosen game's chartable measures (score first)."""
        from game.programs.progress import chart_measures

        if self.game is None:
            return ["score"]
        rows = [r for r in self.sessions if r["game"] == self.game]
        return chart_measures(_spec(self.game), rows)

    def export_dir(self, session_id: int) -> Path:
        """Default export folder: ``exports/session-ID`` beside the session database."""
        return self._out_dir() / f"session-{session_id}"

    def _out_dir(self) -> Path:
        db = self.app.db_path
        if db is None:
            from game.store import default_db_path

            db = default_db_path()
        return Path(db).parent / "exports"

    def report_path(self) -> Path:
        """Default report file: ``exports/report-SUBJECT.pdf`` beside the session database."""
        return self._out_dir() / f"report-{self.subject}.pdf"

    def build(self) -> None:
        import pygame
        from pygame_gui.elements import UIButton, UIDropDownMenu, UILabel, UISelectionList

        m = self.manager
        w, h = self.app.size
        el: dict[str, Any] = {}
        self.el = el
        title_h = 50 if h >= 480 else 48
        el["title"] = UILabel(
            pygame.Rect(0, 8, w, title_h), f"History · {self.subject}", m, object_id="#title"
        )
        x0 = max(12, min(40, w // 32))
        y0 = 8 + title_h + 6
        gap = 8
        wide = w >= 1000
        lw = min(560, w // 2 - x0) if wide else w - 2 * x0
        bh = 44 if h >= 480 else 32
        by = h - bh - 10
        msg_h = 44 if h >= 480 else 28
        el["message"] = MessageArea(
            pygame.Rect(x0, by - msg_h - 6, w - 2 * x0, msg_h),
            m,
            text=self.message,
            error=self.message_is_error,
        )
        options = [(self.ALL, self.ALL)] + [(g, g) for g in self.games()]
        start = self.game if self.game is not None else self.ALL
        half = (lw - gap) // 2
        el["game"] = UIDropDownMenu(options, (start, start), pygame.Rect(x0, y0, half, 34), m)
        measures = self.measures()
        if self.measure not in measures:
            self.measure = "score"
        mopts = [(metric_label(n) if n != "score" else "Score", n) for n in measures]
        current = next(o for o in mopts if o[1] == self.measure)
        el["measure"] = UIDropDownMenu(
            mopts, current, pygame.Rect(x0 + half + gap, y0, lw - half - gap, 34), m
        )
        body_top = y0 + 34 + gap
        body_bottom = by - msg_h - 12
        rows = self.shown()
        items = [(session_line(r), str(r["id"])) for r in rows] or [("No sessions yet.", "")]
        if wide:
            list_rect = pygame.Rect(x0, body_top, lw, body_bottom - body_top)
            chart = pygame.Rect(x0 + lw + 24, y0, w - (x0 + lw + 24) - x0, body_bottom - y0)
        else:
            list_h = (body_bottom - body_top) // 3
            list_rect = pygame.Rect(x0, body_top, lw, list_h)
            chart_h = body_bottom - body_top - list_h - gap
            chart = pygame.Rect(x0, body_top + list_h + gap, lw, chart_h)
        el["list"] = UISelectionList(list_rect, items, m)
        labels = ("Export CSV", "Replay", "Report (PDF)", "Back (Esc)")
        bw = min(240, (w - 2 * x0 - 3 * gap) // 4)
        for i, (key, text) in enumerate(
            zip(("export", "replay", "report", "back"), labels, strict=True)
        ):  # noqa: E501
            x = x0 + i * (bw + gap) if key != "back" else w - x0 - bw
            el[key] = UIButton(
                pygame.Rect(x, by, bw, bh),
                text,
                m,
                object_id="#primary" if key == "export" else None,
                tool_tip_text={
                    "export": "samples, events, parameter changes and the summary as CSV",
                    "replay": "play the selected session back from its recording",
                    "report": "a printable PDF: plan, adherence, metrics, progress, notes",
                    "back": None,
                }[key],
            )
        self.render_chart(chart)

    def render_chart(self, rect: Any) -> None:
        import pygame

        self.chart_rect = rect
        surf = pygame.Surface(rect.size, pygame.SRCALPHA)
        if self.game is None:
            title, lines = "Choose a game to see its progress", {}
        else:
            rows = [r for r in self.sessions if r["game"] == self.game]
            label = "Score" if self.measure == "score" else metric_label(self.measure)
            title = f"{label} of {self.subject} in {self.game}"
            lines = series(rows, _spec(self.game), self.measure)
        font = self.app.font(20 if rect.height > 240 else 16)
        draw_series_chart(surf, surf.get_rect(), lines, font, title=title)
        self.chart = surf

    def draw_content(self, surface: Any, alpha: float) -> None:
        if self.chart is not None:
            surface.blit(self.chart, self.chart_rect)

    def on_event(self, event: Any) -> None:
        import pygame
        import pygame_gui

        if event.type == pygame.KEYDOWN and event.key == pygame.K_ESCAPE:
            self.stack.pop()
        elif event.type == pygame_gui.UI_BUTTON_PRESSED:
            if event.ui_element is self.el.get("back"):
                self.stack.pop()
            elif event.ui_element is self.el.get("export"):
                self.export()
            elif event.ui_element is self.el.get("replay"):
                self.replay()
            elif event.ui_element is self.el.get("report"):
                self.report()
        elif event.type == pygame_gui.UI_DROP_DOWN_MENU_CHANGED:
            if event.ui_element is self.el.get("game"):
                self.choose_game(event.text)
            elif event.ui_element is self.el.get("measure"):
                self.choose_measure(event.selected_option_id)
        elif (
            event.type == pygame_gui.UI_SELECTION_LIST_NEW_SELECTION
            and event.ui_element is self.el.get("list")
        ):
            self.select(self.el["list"].get_single_selection(include_object_id=True))

    def choose_game(self, game: str) -> None:
        self.game = None if game == self.ALL else game
        self.selected = None
        self.measure = "score"
        self.rebuild()

    def choose_measure(self, measure: str) -> None:
        self.measure = measure
        self.rebuild()

    def select(self, selection: Any) -> None:
        oid = selection[1] if isinstance(selection, tuple) else None
        self.selected = int(oid) if oid else None

    def export(self) -> list[Path]:
        """Write the selected session as CSV; the message says where."""
        if self.selected is None:
            self.say("Select a session in the list first.", error=True)
            return []
        out = self.export_dir(self.selected)
        try:
            paths = self.app.store.export_csv(self.selected, out)
        except Exception as exc:  # a full disk or a locked file: say so, keep the screen
            self.say(f"Export failed: {exc}", error=True)
            return []
        self.say(f"Session {self.selected}: {len(paths)} files written to {out}")
        return list(paths)

    def report(self) -> Path | None:
        """Write the subject's PDF report (``game/reports/pdf.py``); the message says where."""
        from game.reports.pdf import write_report

        out = self.report_path()
        try:
            pages = write_report(self.app.store, self.subject, out)
        except Exception as exc:  # no matplotlib, a full disk: say so, keep the screen
            self.say(f"Report failed: {exc}", error=True)
            return None
        self.say(f"Report of {self.subject}: {pages} pages written to {out}")
        return out

    def replay(self) -> bool:
        """Play the selected session back (``--device replay:session=ID``) in its game."""
        from game.runtime.session import SessionOptions
        from game.store import StoreError
        from game.ui.app import SessionStartError

        if self.selected is None:
            self.say("Select a session in the list first.", error=True)
            return False
        row = next((r for r in self.sessions if r["id"] == self.selected), None)
        if row is None:
            self.say(f"Session {self.selected} is not in this list.", error=True)
            return False
        options = SessionOptions(
            game=str(row["game"]),
            device="replay",
            device_options={"session": str(self.selected)},
            subject=None,
            protocol=str(row.get("protocol") or "training"),
            seed=row.get("seed"),
            db=self.app.db_path,
            record=False,
        )
        from game.runtime.session import build_session

        try:
            session = build_session(options, clock=self.app.clock)
            stack = self.stack
            stack.pop()  # the replay's results return to the menu below, not to a second one
            self.app.start_session(options, session=session)
        except (SessionStartError, KeyError, ValueError, OSError, StoreError) as exc:
            msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
            self.say(f"Cannot replay: {msg}", error=True)
            return False
        return True
