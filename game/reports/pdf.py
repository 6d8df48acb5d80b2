"""A subject's printable PDF report (``python main.py report --subject ID``).

Pages (A4 portrait, matplotlib's PDF backend, no display needed):

1. the subject, the plan and its adherence (steps, days, attempts not completed);
2. per game, a table of the sessions: date (local time), condition, status,
   score and the game's key metrics; aborted and calibration sessions are
   listed and marked;
3. per game, progress charts of each key measure across sessions, one
   labelled series per condition, dates on the x axis; aborted and
   calibration sessions are drawn hollow and never joined into a trend;
4. per game, the adaptation traces of the latest complete session of each
   condition (every channel element over session time, like the sources'
   figures of gain, visibility and damping);
5. the therapist's notes, one per session.

Only the database file's name is printed, never its folder.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any  # Any: stored sessions (JSON), matplotlib's PdfPages

from game.programs.progress import (
    ABORTED,
    CALIBRATION,
    chart_measures,
    format_local,
    metric_label,
    metric_rows,
    series,
    session_condition,
    session_kind,
    trend,
)
from levels.base import LevelSpec, find
from levels.view import STANDARD

if TYPE_CHECKING:
    from game.store import SessionStore

A4 = (8.27, 11.69)  # inches
#: the palette's series colours (colour-blind safe), as matplotlib hex
COLOURS = tuple("#{:02x}{:02x}{:02x}".format(*rgb) for rgb in STANDARD.series)
ROWS_PER_PAGE = 34
CHARTS_PER_PAGE = 6
#: samples kept per trace: enough for a printed figure, cheap to draw
TRACE_POINTS = 1500


def _text_page(pdf: Any, title: str, lines: Sequence[str], *, mono: bool = False) -> None:
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=A4)
    fig.text(0.07, 0.95, title, fontsize=16, weight="bold", va="top")
    y = 0.91
    for line in lines:
        fig.text(0.07, y, line, fontsize=9, va="top", family="monospace" if mono else None)
        y -= 0.024
    pdf.savefig(fig)
    plt.close(fig)


def _chunks(items: Sequence[Any], n: int) -> list[Sequence[Any]]:
    return [items[i : i + n] for i in range(0, len(items), n)] or [[]]


def _plan_lines(store: SessionStore, subject: str) -> list[str]:
    from game.programs.plans import PlanError, progress

    try:
        state = progress(store, subject)
    except PlanError as exc:
        return [f"The assigned plan cannot be read: {exc}"]
    if state is None:
        return ["No session plan is assigned to this subject."]
    a = state.adherence()
    lines = [
        f"Plan: {state.plan.title} ({state.plan.name})",
        f"Assigned: {format_local(state.assigned_at, '%Y-%m-%d')}",
    ]
    if state.plan.source:
        lines.append(f"Protocol source: {state.plan.source}")
    lines += [
        "",
        f"Adherence: {a['steps_done']} of {a['steps']} steps done "
        f"({100 * a['fraction_done']:.0f} %), {a['days_done']} of {a['days']} plan days complete, "
        f"{a['days_on_schedule']} on their scheduled date;",
        f"{a['attempts']} attempt(s), {a['attempts_not_completed']} not completed "
        "(ended early or interrupted).",
        "",
        f"{'day':>3}  {'scheduled':<10}  {'step':<38} {'status':<11} {'session':>7}  done",
    ]
    for s in state.steps:
        when = state.scheduled_date(s.step.day)
        lines.append(
            f"{s.step.day:>3}  {when.isoformat() if when else '':<10}  {s.step.title()[:38]:<38} "
            f"{s.status:<11} {s.session_id if s.session_id is not None else '-':>7}  "
            f"{s.done_at.isoformat() if s.done_at else ''}"
        )
    return lines


def _session_table(sessions: Sequence[Mapping[str, Any]], spec: LevelSpec | None) -> list[str]:
    """One block per session: id, date, condition, status, score, then its key metrics."""
    names = tuple(spec.key_metrics) if spec is not None else ()
    lines = []
    for row in sessions:
        kind = session_kind(row, spec)
        mark = {ABORTED: "  [aborted: not in trends]", CALIBRATION: "  [calibration]"}.get(kind, "")
        score = row.get("score")
        dur = row.get("duration_s")
        lines.append(
            f"#{row['id']}  {format_local(row.get('started_at'))}  "
            f"{session_condition(row, spec)}  {row.get('status')}  "
            f"score {'-' if score is None else f'{float(score):.1f}'}  "
            f"{'-' if dur is None else f'{float(dur):.0f} s'}{mark}"
        )
        metrics = metric_rows(row.get("metrics") or {}, names)
        cells = [f"{label} {text}" for label, text in metrics]
        line = "     "
        for cell in cells:
            if len(line) + len(cell) + 3 > 100:
                lines.append(line.rstrip(" ;"))
                line = "     "
            line += cell + ";  "
        if cells:
            lines.append(line.rstrip(" ;"))
    return lines


def _progress_pages(pdf: Any, subject: str, game: str, rows: Sequence[Mapping[str, Any]]) -> int:
    import matplotlib.dates as mdates
    import matplotlib.pyplot as plt

    spec = find(game)
    names = chart_measures(spec, rows)
    pages = 0
    for chunk in _chunks(names, CHARTS_PER_PAGE):
        fig, axes = plt.subplots(3, 2, figsize=A4, squeeze=False)
        fig.suptitle(f"Progress of {subject} in {game} (by condition; local dates)", fontsize=13)
        for ax, name in zip(axes.flat, list(chunk) + [None] * CHARTS_PER_PAGE, strict=False):
            if name is None:
                ax.axis("off")
                continue
            lines = series(rows, spec, name)
            for i, (condition, pts) in enumerate(lines.items()):
                colour = COLOURS[i % len(COLOURS)]
                joined = sorted(trend(pts), key=lambda p: p.when or _dt.datetime.min)
                if joined:
                    ax.plot(
                        [p.when for p in joined],
                        [p.value for p in joined],
                        "-o",
                        color=colour,
                        ms=4,
                        label=condition,
                    )
                others = [p for p in pts if not p.in_trend and math.isfinite(p.value)]
                for kind, marker, text in (
                    (ABORTED, "o", "aborted"),
                    (CALIBRATION, "s", "calibration"),
                ):
                    sel = [p for p in others if p.kind == kind]
                    if sel:
                        ax.plot(
                            [p.when for p in sel],
                            [p.value for p in sel],
                            marker,
                            mfc="none",
                            color=colour,
                            label=f"{condition}: {text} (not in trend)"
                            if kind == ABORTED
                            else f"{text} (not in trend)",
                        )
            label = "Score" if name == "score" else metric_label(name)
            ax.set_title(label, fontsize=10)
            dates = [p.when for pts in lines.values() for p in pts if p.when is not None]
            if dates and (max(dates) - min(dates)).total_seconds() < 600:
                # sessions minutes apart: an hour either side, not an axis of years
                pad = _dt.timedelta(hours=1)
                ax.set_xlim(min(dates) - pad, max(dates) + pad)
            locator = mdates.AutoDateLocator(minticks=2, maxticks=5)
            ax.xaxis.set_major_locator(locator)
            ax.xaxis.set_major_formatter(mdates.ConciseDateFormatter(locator))
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
            if lines:
                ax.legend(fontsize=6, loc="best")
        fig.tight_layout(rect=(0, 0, 1, 0.96))
        pdf.savefig(fig)
        plt.close(fig)
        pages += 1
    return pages


def adaptation_trace(
    store: SessionStore, session_id: int, points: int = TRACE_POINTS
) -> dict[str, Any]:
    """Session time (s) and every channel element's value, thinned to about ``points``
    samples: ``{"t": [...], "channels": {"assistance mcp": [...], ...}}``."""
    rows = store.get_session(session_id)
    n = max(1, int(rows.get("n_samples") or 0))
    every = max(1, n // points)
    t: list[float] = []
    values: dict[str, list[float]] = {}
    spec = find(str(rows["game"]))
    config = rows.get("config") or {}
    labels = _channel_labels(spec, config.get("params", {}) if isinstance(config, dict) else {})
    for rec in store.iter_records(session_id):
        if rec.seq % every:
            continue
        t.append(rec.t)
        for channel, elements in labels.items():
            vals = rec.adapt.get(channel)
            for i, name in enumerate(elements):
                if i < len(vals):
                    values.setdefault(f"{channel} {name}", []).append(float(vals[i]))
    return {"t": t, "channels": {k: v for k, v in values.items() if len(v) == len(t)}}


def _channel_labels(
    spec: LevelSpec | None, config: Mapping[str, Any]
) -> dict[str, tuple[str, ...]]:
    from adaptation.state import CHANNELS

    if spec is None:
        return {}
    try:
        from levels.params import apply_overrides

        cfg = spec.default_config()
        known = {k: v for k, v in config.items() if k in spec.parameters()}
        cfg = apply_overrides(cfg, known)
        specs = spec.channel_specs(cfg)
    except Exception:  # an old config: the defaults' labels
        specs = spec.channel_specs(spec.default_config())
    return {c: tuple(specs.get(c).labels) for c in CHANNELS if specs.get(c).labels}


def _trace_pages(
    pdf: Any, store: SessionStore, game: str, rows: Sequence[Mapping[str, Any]]
) -> int:
    import matplotlib.pyplot as plt

    spec = find(game)
    latest: dict[str, Mapping[str, Any]] = {}
    for row in rows:
        if row.get("status") == "complete" and int(row.get("n_samples") or 0) > 0:
            latest[session_condition(row, spec)] = row
    pages = 0
    for condition, row in latest.items():
        trace = adaptation_trace(store, int(row["id"]))
        channels = trace["channels"]
        if not channels or not trace["t"]:
            continue
        groups: dict[str, list[str]] = {}
        for key in channels:
            groups.setdefault(key.split(" ")[0], []).append(key)
        fig, axes = plt.subplots(len(groups), 1, figsize=A4, squeeze=False, sharex=True)
        fig.suptitle(
            f"Adaptation of session #{row['id']} ({game}, {condition}, "
            f"{format_local(row.get('started_at'))})",
            fontsize=12,
        )
        for ax, (channel, keys) in zip(axes[:, 0], groups.items(), strict=True):
            for i, key in enumerate(keys):
                ax.plot(trace["t"], channels[key], color=COLOURS[i % len(COLOURS)], label=key)
            ax.set_ylabel(channel, fontsize=9)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="best")
            ax.tick_params(labelsize=7)
        axes[-1, 0].set_xlabel("session time (s)")
        fig.tight_layout(rect=(0, 0, 1, 0.96))
        pdf.savefig(fig)
        plt.close(fig)
        pages += 1
    return pages


def write_report(store: SessionStore, subject: str, out: str | os.PathLike[str]) -> int:
    """Write the subject's report to ``out`` (PDF); returns the number of pages."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_pdf import PdfPages

    sessions = store.list_sessions(subject)
    notes = store.notes(subject)
    out = Path(out)
    if out.parent and not out.parent.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    pages = 0
    games = sorted({str(r["game"]) for r in sessions})
    try:
        with PdfPages(tmp, metadata={"Title": f"Progress report {subject}"}) as pdf:
            head = [
                f"Subject: {subject}",
                f"Report written {_dt.datetime.now().astimezone():%Y-%m-%d %H:%M} (local time)",
                f"Database: {Path(str(store.path)).name}",
                f"Sessions: {len(sessions)} in {len(games)} game(s) "
                f"({sum(r.get('status') == 'complete' for r in sessions)} complete, "
                f"{sum(r.get('status') == 'aborted' for r in sessions)} aborted)",
                "",
                *_plan_lines(store, subject),
            ]
            for i, chunk in enumerate(_chunks(head, ROWS_PER_PAGE + 4)):
                _text_page(pdf, f"Progress report · {subject}" + (" (cont.)" if i else ""), chunk,
                           mono=True)  # fmt: skip
                pages += 1
            for game in games:
                rows = [r for r in sessions if r["game"] == game]
                table = _session_table(rows, find(game))
                for i, chunk in enumerate(_chunks(table, ROWS_PER_PAGE)):
                    title = f"Sessions of {subject} in {game}" + (" (cont.)" if i else "")
                    _text_page(pdf, title, chunk, mono=True)
                    pages += 1
                pages += _progress_pages(pdf, subject, game, rows)
                pages += _trace_pages(pdf, store, game, rows)
            note_lines: list[str] = []
            by_id = {int(r["id"]): r for r in sessions}
            for sid, note in notes.items():
                row = by_id.get(sid, {})
                note_lines.append(
                    f"#{sid}  {format_local(row.get('started_at'))}  {row.get('game', '')}"
                )
                words = note.split()
                line = "     "
                for word in words:
                    if len(line) + len(word) + 1 > 100:
                        note_lines.append(line)
                        line = "     "
                    line += word + " "
                note_lines += [line.rstrip(), ""]
            if not note_lines:
                note_lines = ["No notes were written for this subject's sessions."]
            for i, chunk in enumerate(_chunks(note_lines, ROWS_PER_PAGE)):
                _text_page(pdf, "Therapist notes" + (" (cont.)" if i else ""), chunk, mono=True)
                pages += 1
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()
    return pages
