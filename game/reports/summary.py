"""What a subject's report says, as data: measures per session, their trends, the cover's summary.

No matplotlib here (``game/reports/pdf.py`` draws it). The report charts
each game *by session* (session 1, 2, ... of that game, dated below), and
the measures are made comparable across sessions of different lengths:

- a score that accumulates over the session (:data:`RATE_SCORES`) is charted
  per minute of session, not as a total (a 60 s session is not "worse" than a
  40 s one because its total is larger);
- a session that produced nothing to score (zero completed repetitions) has
  *no* score (NaN, "no data"), not a score of 0;
- a per-repetition metric (a list, one value per repetition) is one value per
  session, its mean over the session's repetitions: repetition 3 of one
  session and repetition 3 of the next are not the same thing.

A measure's trend is the least-squares slope over the session numbers of
the complete sessions; whether up is better is :func:`better_direction`.
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any  # Any: stored sessions (JSON)

from game.programs.progress import (
    ABORTED,
    CALIBRATION,
    COMPLETE,
    local_time,
    metric_label,
    session_condition,
    session_kind,
)
from levels.base import LevelSpec

#: games whose score adds up over the session: charted per minute
RATE_SCORES = frozenset({"mirror-square", "emg-trigger"})
SCORE = "score"
SCORE_RATE = "score_per_min"
#: a trend is "steady" when its fitted change over the sessions is below this share of the mean
STEADY_SHARE = 0.05
#: name fragments of measures where a smaller value is better
_LOWER_BETTER = (
    "error", "rmse", "dissimilarity", "delay", "contact", "false", "missed", "latency",
    "completion_time", "settle", "force_difference", "n_peaks", "timed_out", "resets",
)  # fmt: skip
#: name fragments of measures where a larger value is better
_HIGHER_BETTER = (
    "score", "coins", "survival", "laps", "time_in_symmetry", "accuracy", "correct",
    "performance", "repetitions", "sparc", "best",
)  # fmt: skip


def better_direction(name: str) -> int:
    """+1 when a larger value of measure ``name`` is better, -1 when a smaller one is,
    0 when neither (an adaptation setting such as amplitude, gain or damping).

    SPARC is negative and nearer 0 for smoother movement, so larger is better.
    """
    base = name.split(" ")[0].lower()
    if any(f in base for f in _LOWER_BETTER):
        return -1
    if any(f in base for f in _HIGHER_BETTER):
        return 1
    return 0


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value) if math.isfinite(float(value)) else None


def _mean(values: Sequence[Any]) -> float:
    nums = [v for v in (_number(x) for x in values) if v is not None]
    return sum(nums) / len(nums) if nums else math.nan


def has_no_data(session: Mapping[str, Any]) -> bool:
    """True for a session that completed nothing to score (``repetitions`` == 0)."""
    metrics = session.get("metrics") or {}
    return isinstance(metrics, Mapping) and metrics.get("repetitions") == 0


def session_measures(spec: LevelSpec | None, session: Mapping[str, Any]) -> dict[str, float]:
    """One value per measure of a stored session (NaN: no data).

    ``score`` (or ``score_per_min`` for :data:`RATE_SCORES`), then each key
    metric: a number as it is, a dict one value per element (``rms_error
    mcp``), a list of numbers (per repetition) its mean, anything else left out.
    """
    game = spec.name if spec is not None else str(session.get("game"))
    out: dict[str, float] = {}
    score = _number(session.get("score"))
    if has_no_data(session):
        score = None
    if game in RATE_SCORES:
        minutes = (_number(session.get("duration_s")) or 0.0) / 60.0
        out[SCORE_RATE] = score / minutes if score is not None and minutes > 0 else math.nan
    else:
        out[SCORE] = math.nan if score is None else score
    metrics = session.get("metrics") or {}
    if not isinstance(metrics, Mapping):
        return out
    names = tuple(spec.key_metrics) if spec is not None and spec.key_metrics else tuple(metrics)
    score_words = (spec.score_label if spec is not None else "Score").lower()
    for name in names:
        if name not in metrics or metric_label(name).lower() == score_words:
            continue  # missing, or the score itself under its metric name
        value = metrics[name]
        if isinstance(value, Mapping):
            for k, v in value.items():
                number = _number(v)
                if number is not None or v is None:
                    out[f"{name} {k}"] = math.nan if number is None else number
        elif isinstance(value, list | tuple):
            if all(_number(v) is not None for v in value):
                out[name] = _mean(value)
        elif value is None or _number(value) is not None:
            number = _number(value)
            out[name] = math.nan if number is None else number
    return out


def measure_label(spec: LevelSpec | None, name: str, *, per_repetition: bool = False) -> str:
    """The measure's words with its unit: ``Score (symmetry + laps) per minute``,
    ``RMS error · MCP``, ``Translation RMSE (mm), mean per repetition``."""
    score_label = spec.score_label if spec is not None else "Score"
    if name == SCORE:
        return score_label
    if name == SCORE_RATE:
        return f"{score_label} per minute"
    label = metric_label(name)
    return f"{label}, mean per repetition" if per_repetition else label


def per_repetition_names(sessions: Sequence[Mapping[str, Any]]) -> set[str]:
    """The metrics that some session stored as a list (one value per repetition)."""
    out: set[str] = set()
    for row in sessions:
        metrics = row.get("metrics") or {}
        if isinstance(metrics, Mapping):
            out.update(k for k, v in metrics.items() if isinstance(v, list | tuple))
    return out


# -- series by session ----------------------------------------------------------------
@dataclass(frozen=True)
class SessionPoint:
    """One session of a game in the report's charts.

    Attributes:
        number: the session's place among the subject's sessions of this game, from 1.
        session_id: database id.
        when: its start, local time (None if unknown).
        condition: the condition it ran under (calibration runs: ``calibration``).
        kind: ``complete``, ``aborted`` or ``calibration``.
        values: measure name -> value (NaN: no data).
        duration_s: session time, s (0 if unknown).
    """

    number: int
    session_id: int
    when: _dt.datetime | None
    condition: str
    kind: str
    values: Mapping[str, float]
    duration_s: float

    def in_trend(self, name: str) -> bool:
        return self.kind == COMPLETE and math.isfinite(self.values.get(name, math.nan))


def game_points(
    spec: LevelSpec | None, sessions: Sequence[Mapping[str, Any]]
) -> list[SessionPoint]:
    """The subject's sessions of one game (oldest first) as numbered points."""
    out = []
    for i, row in enumerate(sessions, start=1):
        kind = session_kind(row, spec)
        out.append(
            SessionPoint(
                number=i,
                session_id=int(row["id"]),
                when=local_time(row.get("started_at")),
                condition=CALIBRATION if kind == CALIBRATION else session_condition(row, spec),
                kind=kind,
                values=session_measures(spec, row),
                duration_s=_number(row.get("duration_s")) or 0.0,
            )
        )
    return out


def chart_names(points: Sequence[SessionPoint]) -> list[str]:
    """Measures worth a chart: those with a value in at least one complete session, in order."""
    seen: dict[str, None] = {}
    for p in points:
        for name, v in p.values.items():
            if p.kind == COMPLETE and math.isfinite(v):
                seen.setdefault(name, None)
    order = [n for p in points for n in p.values]  # the stored order, score first
    return [n for n in dict.fromkeys(order) if n in seen]


@dataclass(frozen=True)
class Trend:
    """A measure over the complete sessions: first and last value, fitted change.

    Attributes:
        name: the measure.
        n: complete sessions with a value.
        first: value in the first of them (NaN when n == 0).
        last: value in the last of them.
        slope: least-squares change per session (NaN when n < 2).
        verdict: ``improving``, ``worsening``, ``steady``, ``changing`` (no
            better direction), ``one session`` or ``no data``.
    """

    name: str
    n: int
    first: float
    last: float
    slope: float
    verdict: str


def trend(points: Sequence[SessionPoint], name: str) -> Trend:
    """The trend of ``name`` over the complete sessions (see :class:`Trend`)."""
    pts = [(float(p.number), p.values[name]) for p in points if p.in_trend(name)]
    if not pts:
        return Trend(name, 0, math.nan, math.nan, math.nan, "no data")
    first, last = pts[0][1], pts[-1][1]
    if len(pts) < 2:
        return Trend(name, 1, first, last, math.nan, "one session")
    xs = [x for x, _ in pts]
    ys = [y for _, y in pts]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    sxx = sum((x - mx) ** 2 for x in xs)
    slope = sum((x - mx) * (y - my) for x, y in pts) / sxx if sxx > 0 else 0.0
    change = slope * (xs[-1] - xs[0])
    scale = max(abs(my), max(abs(y) for y in ys), 1e-12)
    direction = better_direction(name)
    if abs(change) < STEADY_SHARE * scale:
        verdict = "steady"
    elif direction == 0:
        verdict = "changing"
    else:
        verdict = "improving" if change * direction > 0 else "worsening"
    return Trend(name, len(pts), first, last, slope, verdict)


# -- the cover -------------------------------------------------------------------------
@dataclass(frozen=True)
class GameSummary:
    """One game on the cover: sessions, time, dates and the main measures' trends."""

    game: str
    title: str
    sessions: int
    complete: int
    ended_early: int
    calibration: int
    seconds: float
    first: _dt.datetime | None
    last: _dt.datetime | None
    trends: tuple[Trend, ...]
    labels: Mapping[str, str]


def game_summary(
    spec: LevelSpec | None, game: str, sessions: Sequence[Mapping[str, Any]], n_measures: int = 3
) -> GameSummary:
    """The cover's lines for one game: counts, time trained (every session's own
    duration, ended-early ones included), and the trends of the score and of the
    first ``n_measures`` key measures that have a better direction."""
    points = game_points(spec, sessions)
    names = chart_names(points)
    reps = per_repetition_names(sessions)
    main = [n for n in names if n in (SCORE, SCORE_RATE)]
    main += [n for n in names if n not in main and better_direction(n) != 0][:n_measures]
    dates = [p.when for p in points if p.when is not None]
    return GameSummary(
        game=game,
        title=spec.title if spec is not None else game,
        sessions=len(points),
        complete=sum(p.kind == COMPLETE for p in points),
        ended_early=sum(p.kind == ABORTED for p in points),
        calibration=sum(p.kind == CALIBRATION for p in points),
        seconds=sum(p.duration_s for p in points),
        first=min(dates) if dates else None,
        last=max(dates) if dates else None,
        trends=tuple(trend(points, n) for n in main),
        labels={n: measure_label(spec, n, per_repetition=n in reps) for n in names},
    )


def format_value(value: float) -> str:
    """A measure for a table: 4 significant digits, "–" for no data."""
    if not math.isfinite(value):
        return "–"
    if value != 0 and (abs(value) >= 1e5 or abs(value) < 1e-3):
        return f"{value:.3g}"
    return f"{value:.4g}"


def format_hours(seconds: float) -> str:
    """``1 h 05 min``, ``12 min``, ``40 s``."""
    s = max(0, round(seconds))
    if s < 60:
        return f"{s} s"
    h, m = divmod(round(s / 60), 60)
    return f"{h} h {m:02d} min" if h else f"{m} min"
