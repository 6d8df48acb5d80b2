"""A subject's printable PDF report (``python main.py report --subject ID``).

A4 portrait pages (matplotlib's PDF backend, no display needed), text kept
as text:

1. the cover: the subject's code, the period, a table per game of sessions,
   sessions ended early and time trained, the plan's adherence, and the main
   measures with their first and last value and trend (improving, worsening,
   steady: :mod:`game.reports.summary`);
2. the plan, a week per row: each plan day's steps with their status and
   the date it was done (:func:`game.programs.plans.week_view`);
3. per game: a table of the sessions (date, condition, status, time, score
   and the key measures, units in the headers); charts of each measure *by
   session* (session 1, 2, ... with its date below), one colour and marker
   per condition, ended-early sessions hollow and calibration runs square,
   never joined into a trend, "no data" left out rather than drawn as 0;
   the adaptation traces of the latest complete session of each condition,
   drawn like the source's figures (:mod:`game.reports.traces`);
4. the therapist's notes (:mod:`game.store.therapy`), one per session.

Only the database file's name is printed, never its folder.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any  # Any: stored sessions (JSON), matplotlib objects

from game.programs.progress import ABORTED, CALIBRATION, COMPLETE, format_local
from game.reports.summary import (
    SessionPoint,
    chart_names,
    format_hours,
    format_value,
    game_points,
    game_summary,
    measure_label,
    per_repetition_names,
)
from game.reports.traces import TRACE_POINTS, adaptation_trace, session_traces
from levels.base import LevelSpec, find

if TYPE_CHECKING:
    from game.store import SessionStore

__all__ = ["TRACE_POINTS", "adaptation_trace", "write_report"]

A4 = (8.27, 11.69)  # inches
#: Okabe-Ito colours that read on white paper and to colour-blind readers, darkest first
COLOURS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000")
#: one marker per condition as well, so that a grey print still tells them apart
MARKERS = ("o", "s", "^", "D", "v", "P", "X")
TABLE_ROWS = 32
MEASURES_PER_TABLE = 5
CHARTS_PER_PAGE = 6
INK, DIM, RULE = "#1a1a1a", "#5a5a5a", "#c8c8c8"


def _figure(title: str, subtitle: str = "") -> Any:
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=A4)
    size = 15 if len(title) <= 55 else 12 if len(title) <= 75 else 10
    fig.text(0.07, 0.955, title, fontsize=size, weight="bold", va="top", color=INK)
    if subtitle:
        fig.text(0.07, 0.925, subtitle, fontsize=9, va="top", color=DIM)
    return fig


def _save(pdf: Any, fig: Any) -> int:
    import matplotlib.pyplot as plt

    pdf.savefig(fig)
    plt.close(fig)
    return 1


def _table(fig: Any, left: float, top: float, width: float, header: Sequence[str],
           rows: Sequence[Sequence[str]], widths: Sequence[float] | None = None,
           font: float = 8.0) -> float:  # fmt: skip
    """A ruled table from (``left``, ``top``) down (figure fractions), each row as tall as
    its lines need; returns the figure fraction of its bottom edge."""
    line = font * 1.3 / (A4[1] * 72)  # one text line, as a fraction of the page's height
    pad = font * 0.9 / (A4[1] * 72)
    n_cols = len(header)
    widths = list(widths) if widths is not None else [1.0 / n_cols] * n_cols
    # characters that fit a column (an average glyph is about 0.55 em wide)
    fits = [max(4, int(w * width * A4[0] * 72 / (font * 0.56)) - 1) for w in widths]

    def wrapped(row: Sequence[str]) -> list[str]:
        return ["\n".join(ln for part in str(c).split("\n") for ln in _wrap(part, fits[i]))
                for i, c in enumerate(row)]  # fmt: skip

    all_rows = [wrapped(header), *(wrapped(r) for r in rows)] if rows else [wrapped(header)]
    lines = [max(str(c).count("\n") + 1 for c in r) for r in all_rows]
    heights = [n * line + pad for n in lines]
    total = sum(heights)
    ax = fig.add_axes((left, top - total, width, total))
    ax.axis("off")
    if not rows:
        ax.text(0, 0.5 * (1 - heights[0] / total), "(none)", fontsize=font, va="top", color=DIM)
    table = ax.table(cellText=all_rows[1:] if rows else None,
                     colLabels=all_rows[0], loc="upper left", cellLoc="left", colLoc="left",
                     colWidths=widths, bbox=(0, 0, 1, 1) if rows else None)  # fmt: skip
    table.auto_set_font_size(False)
    table.set_fontsize(font)
    for (r, _c), cell in table.get_celld().items():
        cell.set_height(heights[r] / total)
        cell.set_edgecolor(RULE)
        cell.set_linewidth(0.5)
        cell.PAD = 0.03
        if r == 0:
            cell.set_text_props(weight="bold", color=INK)
            cell.set_facecolor("#eef2f6")
    return top - total


def _chunks(items: Sequence[Any], n: int) -> list[Sequence[Any]]:
    return [items[i : i + n] for i in range(0, len(items), n)] or [[]]


def _date(when: _dt.datetime | None, fmt: str = "%Y-%m-%d") -> str:
    return when.strftime(fmt) if when is not None else "–"


# -- the cover ---------------------------------------------------------------------------
def _adherence_lines(store: SessionStore, subject: str) -> list[str]:
    from game.programs.plans import PlanError, progress

    try:
        state = progress(store, subject)
    except PlanError as exc:
        return [f"The assigned plan cannot be read: {exc}"]
    if state is None:
        return ["No session plan is assigned to this subject."]
    a = state.adherence()
    return [
        f"Plan: {state.plan.title} ({state.plan.name}), assigned "
        f"{format_local(state.assigned_at, '%Y-%m-%d')}",
        f"{a['steps_done']} of {a['steps']} steps done ({100 * a['fraction_done']:.0f} %); "
        f"{a['days_done']} of {a['days']} plan days complete, {a['days_on_schedule']} of them "
        "on their scheduled date",
        f"{a['attempts']} attempt(s), {a['attempts_not_completed']} not completed "
        "(ended early or interrupted)",
    ]


def _cover(pdf: Any, store: SessionStore, subject: str,
           by_game: Mapping[str, Sequence[Mapping[str, Any]]]) -> int:  # fmt: skip
    summaries = [game_summary(find(g), g, rows) for g, rows in by_game.items()]
    dates = [d for s in summaries for d in (s.first, s.last) if d is not None]
    period = f"{_date(min(dates))} to {_date(max(dates))}" if dates else "no sessions yet"
    fig = _figure(
        f"Progress report · {subject}",
        f"Sessions {period} · written {_dt.datetime.now().astimezone():%Y-%m-%d %H:%M} "
        f"(local time) · database {Path(str(store.path)).name}",
    )
    total = sum(s.sessions for s in summaries)
    seconds = sum(s.seconds for s in summaries)
    early = sum(s.ended_early for s in summaries)
    fig.text(0.07, 0.885, "Summary", fontsize=12, weight="bold", va="top", color=INK)
    fig.text(0.07, 0.862,
             f"{total} session(s) in {len(summaries)} game(s), {format_hours(seconds)} trained; "
             f"{early} ended early.", fontsize=9, va="top", color=INK)  # fmt: skip
    rows = [(s.title, str(s.sessions), str(s.complete), str(s.ended_early),
             str(s.calibration), format_hours(s.seconds), _date(s.first), _date(s.last))
            for s in summaries]  # fmt: skip
    y = _table(fig, 0.07, 0.84, 0.86,
               ("Game", "Sessions", "Complete", "Ended early", "Calibration", "Time trained",
                "First", "Last"), rows,
               widths=(0.25, 0.09, 0.09, 0.1, 0.12, 0.13, 0.11, 0.11))  # fmt: skip
    y -= 0.035
    fig.text(0.07, y, "Adherence", fontsize=12, weight="bold", va="top", color=INK)
    for line in _adherence_lines(store, subject):
        y -= 0.022
        fig.text(0.07, y, line, fontsize=9, va="top", color=INK)
    y -= 0.045
    fig.text(0.07, y, "Main measures (complete sessions, by session)", fontsize=12,
             weight="bold", va="top", color=INK)  # fmt: skip
    mrows = []
    for s in summaries:
        for k, t in enumerate(s.trends):
            slope = "–" if not math.isfinite(t.slope) else f"{format_value(t.slope)} / session"
            mrows.append((s.title if k == 0 else "", s.labels.get(t.name, t.name), str(t.n),
                          format_value(t.first),
                          format_value(t.last), slope, t.verdict))  # fmt: skip
    mrows = mrows[:TABLE_ROWS]
    _table(fig, 0.07, y - 0.025, 0.86,
           ("Game", "Measure", "n", "First", "Last", "Trend", "Reading"), mrows,
           widths=(0.17, 0.31, 0.05, 0.1, 0.1, 0.15, 0.12), font=7.5)  # fmt: skip
    fig.text(0.07, 0.055,
             "Trend: the least-squares change per session over the complete sessions; 'steady' "
             "when the fitted change is under 5 % of the typical value.\nScores that add up over "
             "a session are given per minute. n: complete sessions with a value.",
             fontsize=7, color=DIM, va="top")  # fmt: skip
    return _save(pdf, fig)


# -- the plan -----------------------------------------------------------------------------
STATUS_MARK = {"done": "✓ done", "interrupted": "✗ interrupted", "running": "… running",
               "pending": "○ pending"}  # fmt: skip


def _plan_pages(pdf: Any, store: SessionStore, subject: str) -> int:
    from game.programs.plans import PlanError, progress, week_view

    try:
        state = progress(store, subject)
    except PlanError:
        return 0
    if state is None:
        return 0
    weeks = week_view(state)
    pages = 0
    for chunk in _chunks(weeks, 3):
        fig = _figure(f"Plan · {state.plan.title}", "\n".join(_adherence_lines(store, subject)[1:]))
        y = 0.88
        for week in chunk:
            fig.text(0.07, y, f"Week {week.number}", fontsize=11, weight="bold", va="top")
            header = [f"Day {d.day}\n{_date(d.scheduled, '%a %d %b')}\n{d.adherence()}"
                      for d in week.days]  # fmt: skip
            n = max((len(d.steps) for d in week.days), default=0)
            rows = []
            for k in range(n):
                row = []
                for d in week.days:
                    if k < len(d.steps):
                        s = d.steps[k]
                        done = f", {s.done_at:%d %b}" if s.done_at else ""
                        row.append(f"{s.step.title()}\n{STATUS_MARK.get(s.status, s.status)}{done}")
                    else:
                        row.append("")
                rows.append(row)
            y = _table(fig, 0.07, y - 0.025, 0.86, header, rows, font=6.5) - 0.04
        pages += _save(pdf, fig)
    return pages


# -- a game's sessions -----------------------------------------------------------------------
def _units_header(label: str) -> str:
    return label.replace(", mean per repetition", " (mean per repetition)")


def _session_tables(pdf: Any, subject: str, spec: LevelSpec | None, title: str,
                    points: Sequence[SessionPoint], labels: Mapping[str, str]) -> int:  # fmt: skip
    names = chart_names(points)
    kind_text = {COMPLETE: "complete", ABORTED: "ended early", CALIBRATION: "calibration"}
    groups = _chunks(names, MEASURES_PER_TABLE)
    pages = 0
    for rows_chunk in _chunks(points, TABLE_ROWS):
        for gi, group in enumerate(groups):
            cont = f" (measures {gi + 1} of {len(groups)})" if len(groups) > 1 else ""
            fig = _figure(f"Sessions of {subject} in {title}{cont}",
                          "Local dates. Ended-early and calibration sessions are listed but "
                          "left out of the trends. – : no data.")  # fmt: skip
            header = ["No.", "ID", "Date", "Condition", "Status", "Time\n(min)",
                      *(_units_header(labels.get(n, n)) for n in group)]  # fmt: skip
            rows = [[str(p.number), f"#{p.session_id}", _date(p.when, "%Y-%m-%d\n%H:%M"),
                     p.condition, kind_text.get(p.kind, p.kind), f"{p.duration_s / 60:.1f}",
                     *(format_value(p.values.get(n, math.nan)) for n in group)]
                    for p in rows_chunk]  # fmt: skip
            fixed = (0.045, 0.055, 0.1, 0.15, 0.09, 0.06)
            rest = (1 - sum(fixed)) / max(1, len(group))
            _table(fig, 0.05, 0.9, 0.9, header, rows,
                   widths=(*fixed, *([rest] * len(group))), font=7)  # fmt: skip
            pages += _save(pdf, fig)
    return pages


def _session_axis(ax: Any, points: Sequence[SessionPoint]) -> None:
    """x: the session number, with its date under it (every k-th when many)."""
    n = len(points)
    step = max(1, math.ceil(n / 10))
    ticks = [p.number for p in points][::step]
    ax.set_xticks(ticks)
    ax.set_xticklabels([f"{p.number}\n{_date(p.when, '%d %b')}" for p in points][::step])
    ax.set_xlim(0.5, n + 0.5)
    ax.set_xlabel("session (date)", fontsize=7, color=DIM)


def _progress_pages(pdf: Any, subject: str, title: str, points: Sequence[SessionPoint],
                    labels: Mapping[str, str]) -> int:  # fmt: skip
    import matplotlib.pyplot as plt

    names = chart_names(points)
    conditions = list(dict.fromkeys(p.condition for p in points))
    pages = 0
    for chunk in _chunks(names, CHARTS_PER_PAGE):
        fig, axes = plt.subplots(3, 2, figsize=A4, squeeze=False)
        fig.suptitle(f"Progress of {subject} in {title}, by session", fontsize=13)
        for ax, name in zip(axes.flat, [*chunk, *([None] * CHARTS_PER_PAGE)], strict=False):
            if name is None:
                ax.axis("off")
                continue
            values = [p.values.get(name, math.nan) for p in points]
            finite = [v for v in values if math.isfinite(v)]
            for ci, condition in enumerate(conditions):
                colour, marker = COLOURS[ci % len(COLOURS)], MARKERS[ci % len(MARKERS)]
                mine = [p for p in points if p.condition == condition]
                joined = [p for p in mine if p.in_trend(name)]
                if joined:
                    ax.plot([p.number for p in joined], [p.values[name] for p in joined],
                            "-", marker=marker, color=colour, ms=4, lw=1.2,
                            label=condition)  # fmt: skip
                for kind, text in ((ABORTED, "ended early"), (CALIBRATION, "calibration")):
                    sel = [p for p in mine if p.kind == kind and math.isfinite(
                        p.values.get(name, math.nan))]  # fmt: skip
                    if sel:
                        ax.plot([p.number for p in sel], [p.values[name] for p in sel],
                                "s" if kind == CALIBRATION else marker, mfc="none",
                                color=colour, ms=5, label=f"{condition}: {text}")  # fmt: skip
            ax.set_title(labels.get(name, name), fontsize=9)
            _session_axis(ax, points)
            if finite:
                lo, hi = min(finite), max(finite)
                # a span of at least 4 % of the values' size: nearly equal values read as flat
                span = max(hi - lo, 0.04 * max(abs(lo), abs(hi)))
                pad = span * 0.12 if span > 0 else 1.0
                mid = (lo + hi) / 2
                lo, hi = min(lo, mid - span / 2), max(hi, mid + span / 2)
                bottom = lo - pad
                if lo >= 0 and bottom < 0:  # a quantity that cannot be negative
                    bottom = 0.0
                ax.set_ylim(bottom, hi + pad)
            else:
                ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center", color=DIM)
            ax.ticklabel_format(axis="y", useOffset=False)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=6, loc="best")
        fig.tight_layout(rect=(0, 0, 1, 0.96))
        pages += _save(pdf, fig)
    return pages


def _trace_pages(pdf: Any, store: SessionStore, title: str, rows: Sequence[Mapping[str, Any]],
                 spec: LevelSpec | None) -> int:  # fmt: skip
    import matplotlib.pyplot as plt

    from game.programs.progress import session_condition

    latest: dict[str, Mapping[str, Any]] = {}
    for row in rows:
        if row.get("status") == "complete" and int(row.get("n_samples") or 0) > 0:
            latest[session_condition(row, spec)] = row
    pages = 0
    for condition, row in latest.items():
        panels = session_traces(store, int(row["id"]))
        if not panels:
            continue
        fig, axes = plt.subplots(len(panels), 1, figsize=A4, squeeze=False, sharex=True)
        when = format_local(row.get("started_at"))
        fig.suptitle(f"Adaptation during session #{row['id']}, {when}\n{title}: {condition}",
                     fontsize=11)  # fmt: skip
        for ax, panel in zip(axes[:, 0], panels, strict=True):
            for i, (label, values) in enumerate(panel["lines"].items()):
                ax.plot(panel["t"], values, color=COLOURS[i % len(COLOURS)], lw=1.0, label=label)
            ax.set_title(panel["title"], fontsize=9, loc="left")
            ax.set_ylabel(panel["unit"], fontsize=8)
            finite = [v for vs in panel["lines"].values() for v in vs if math.isfinite(v)]
            top = panel["top"]
            if top is not None:  # a quantity with a fixed range, e.g. 0 to 1
                ax.set_ylim(min(0.0, *finite) if finite else 0.0, max(top, *finite) * 1.04)
            elif panel["nonnegative"]:
                ax.set_ylim(0.0, max(finite) * 1.08 if finite and max(finite) > 0 else 1.0)
            ax.ticklabel_format(axis="y", useOffset=False)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="upper right")
            ax.tick_params(labelsize=7)
        axes[-1, 0].set_xlabel("session time (s)", fontsize=8)
        fig.tight_layout(rect=(0, 0, 1, 0.96))
        pages += _save(pdf, fig)
    return pages


# -- notes ----------------------------------------------------------------------------------
def _wrap(text: str, width: int) -> list[str]:
    """``text`` in lines of at most ``width`` characters, at spaces (a longer word is cut
    after a ``-`` or ``/`` where it has one, else anywhere)."""
    out: list[str] = []
    for para in text.splitlines() or [""]:
        line = ""
        words: list[str] = []
        for word in para.split():
            while len(word) > width:
                cut = max(word.rfind("-", 0, width), word.rfind("/", 0, width))
                cut = cut + 1 if cut > 0 else width
                words.append(word[:cut])
                word = word[cut:]
            words.append(word)
        for word in words:
            if line and len(line) + 1 + len(word) > width:
                out.append(line)
                line = word
            else:
                line = f"{line} {word}" if line else word
        out.append(line)
    return out


def _notes_pages(pdf: Any, notes: Mapping[int, str],
                 by_id: Mapping[int, Mapping[str, Any]]) -> int:  # fmt: skip
    blocks: list[list[str]] = []
    for sid, note in notes.items():
        row = by_id.get(sid, {})
        head = f"Session #{sid} · {format_local(row.get('started_at'))} · {row.get('game', '')}"
        blocks.append([head, *_wrap(note, 95)])
    if not blocks:
        blocks = [["No notes were written for this subject's sessions."]]
    pages = 0
    fig = _figure("Therapist notes", "Notes as typed after each session.")
    y = 0.89
    for block in blocks:
        need = 0.02 * len(block) + 0.02
        if y - need < 0.05:
            pages += _save(pdf, fig)
            fig = _figure("Therapist notes (cont.)")
            y = 0.89
        for k, line in enumerate(block):
            fig.text(0.07, y, line, fontsize=9, va="top", color=INK if k else DIM,
                     weight="bold" if k == 0 else None)  # fmt: skip
            y -= 0.02
        y -= 0.02
    return pages + _save(pdf, fig)


def write_report(store: SessionStore, subject: str, out: str | os.PathLike[str]) -> int:
    """Write the subject's report to ``out`` (PDF); returns the number of pages."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_pdf import PdfPages

    sessions = store.list_sessions(subject)
    notes = store.notes(subject)
    by_game: dict[str, list[dict[str, Any]]] = {}
    for row in sessions:
        by_game.setdefault(str(row["game"]), []).append(row)
    by_game = dict(sorted(by_game.items()))
    out = Path(out)
    if out.parent and not out.parent.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    pages = 0
    try:
        with PdfPages(tmp, metadata={"Title": f"Progress report {subject}"}) as pdf:
            pages += _cover(pdf, store, subject, by_game)
            pages += _plan_pages(pdf, store, subject)
            for game, rows in by_game.items():
                spec = find(game)
                title = spec.title if spec is not None else game
                points = game_points(spec, rows)
                reps = per_repetition_names(rows)
                labels = {n: measure_label(spec, n, per_repetition=n in reps)
                          for n in chart_names(points)}  # fmt: skip
                pages += _session_tables(pdf, subject, spec, title, points, labels)
                pages += _progress_pages(pdf, subject, title, points, labels)
                pages += _trace_pages(pdf, store, title, rows, spec)
            pages += _notes_pages(pdf, notes, {int(r["id"]): r for r in sessions})
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()
    return pages
