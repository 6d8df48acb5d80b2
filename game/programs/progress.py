"""A subject's progress as data: key metrics of a session, and series across sessions.

No pygame here: the results and history screens draw these with pygame, the
PDF report with matplotlib (``game/reports/pdf.py``).

- :func:`metric_rows`: the (label, text) rows of a session's key metrics, in
  the order its game declares them (``LevelSpec.key_metrics``); a dict metric
  gives one row per element (``Rms error · mcp``), nothing is capped.
- :func:`measures`: the numeric key metrics flattened to one float each (the
  progress charts' measures).
- :func:`series`: one measure across the subject's sessions, one series per
  condition, each point dated (local time) and marked ``complete``,
  ``aborted`` or ``calibration``; only complete points make a trend.
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any  # Any: values of stored sessions (JSON)

from levels.base import LevelSpec

#: name suffix -> unit shown after a label
_UNITS: tuple[tuple[str, str], ...] = (
    ("_mm", "mm"),
    ("_s", "s"),
    ("_n", "N"),
    ("_nm", "N·m"),
)
#: words a label writes in full
_WORDS = {"rms": "RMS", "sparc": "SPARC", "mcp": "MCP", "pip": "PIP"}


def metric_label(name: str) -> str:
    """``time_in_symmetry_s`` -> ``Time in symmetry (s)``;
    ``rms_error mcp`` -> ``RMS error · MCP``."""
    base, _, element = name.partition(" ")
    unit = ""
    for suffix, text in _UNITS:
        if base.endswith(suffix) and len(base) > len(suffix):
            base, unit = base[: -len(suffix)], text
            break
    words = [_WORDS.get(w, w) for w in base.replace("_", " ").split()]
    if words and words[0] == words[0].lower():
        words[0] = words[0].capitalize()
    label = " ".join(words)
    if element:
        label += " · " + _WORDS.get(element, element)
    return f"{label} ({unit})" if unit else label


def format_metric(value: Any) -> str | None:
    """A short text for a metric value; None for values that do not fit one line."""
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.4g}" if math.isfinite(value) else "–"
    if isinstance(value, str):
        return value if len(value) <= 40 else value[:37] + "..."
    if (
        isinstance(value, Sequence)
        and len(value) <= 4
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    ):
        return ", ".join(f"{float(v):.3g}" for v in value)
    return None


def _elements(name: str, value: Any) -> list[tuple[str, Any]]:
    """A metric as (name, value) pairs: a dict or a list of numbers by element."""
    if isinstance(value, Mapping):
        return [(f"{name} {k}", v) for k, v in value.items()]
    if (
        isinstance(value, Sequence)
        and not isinstance(value, str)
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        and len(value) <= 8
    ):
        if not value:  # e.g. per-repetition values before the first repetition
            return [(name, None)]
        return [(f"{name} {i + 1}", v) for i, v in enumerate(value)]
    return [(name, value)]


def metric_rows(metrics: Mapping[str, Any], names: Sequence[str] = ()) -> list[tuple[str, str]]:
    """(label, text) of the key metrics ``names`` (all of them when empty), in that order.

    A dict metric gives one row per element; a metric the session did not
    produce is left out; values that do not fit a line (logs, traces) too.
    """
    chosen = list(names) if names else list(metrics)
    rows: list[tuple[str, str]] = []
    for name in chosen:
        if name not in metrics:
            continue
        for element, value in _elements(name, metrics[name]):
            text = format_metric(value)
            if text is not None:
                rows.append((metric_label(element), text))
    return rows


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value)


def measures(metrics: Mapping[str, Any], names: Sequence[str] = ()) -> dict[str, float]:
    """The numeric key metrics, one float per element (``rms_error mcp``); NaN stays NaN."""
    chosen = list(names) if names else list(metrics)
    out: dict[str, float] = {}
    for name in chosen:
        if name not in metrics:
            continue
        for element, value in _elements(name, metrics[name]):
            number = _number(value)
            if number is not None:
                out[element] = number
    return out


def local_time(text: Any) -> _dt.datetime | None:
    """A stored timestamp (ISO 8601, UTC) as an aware local datetime; None if unreadable."""
    if not text:
        return None
    try:
        when = _dt.datetime.fromisoformat(str(text).replace("Z", "+00:00"))
    except ValueError:
        return None
    if when.tzinfo is None:  # stored naive: the store always wrote UTC
        when = when.replace(tzinfo=_dt.UTC)
    return when.astimezone()


def format_local(text: Any, fmt: str = "%Y-%m-%d %H:%M") -> str:
    """A stored UTC timestamp in local time (``2026-12-15 14:40``), "" if unreadable."""
    when = local_time(text)
    return when.strftime(fmt) if when is not None else ""


# -- series across sessions ------------------------------------------------------------
COMPLETE, ABORTED, CALIBRATION = "complete", "aborted", "calibration"


@dataclass(frozen=True)
class Point:
    """One session in a progress series.

    Attributes:
        session_id: database id (None: a session that was not recorded).
        when: its start, local time (None if unknown).
        value: the measure (NaN when the session did not produce it).
        kind: ``complete``, ``aborted`` or ``calibration``; only complete points
            belong to a trend.
    """

    session_id: int | None
    when: _dt.datetime | None
    value: float
    kind: str

    @property
    def in_trend(self) -> bool:
        return self.kind == COMPLETE and math.isfinite(self.value)


def session_kind(session: Mapping[str, Any], spec: LevelSpec | None = None) -> str:
    """``aborted`` for a session that did not end normally (or still runs), else
    ``calibration`` if the game says so (``LevelSpec.is_calibration``), else ``complete``."""
    if session.get("status") != "complete":
        return ABORTED
    check = spec.is_calibration if spec is not None else None
    if check is not None and check(session):
        return CALIBRATION
    return COMPLETE


def session_condition(session: Mapping[str, Any], spec: LevelSpec | None = None) -> str:
    """The condition a session ran under (``LevelSpec.session_condition``; default: protocol)."""
    name = spec.session_condition if spec is not None else None
    if name is not None:
        try:
            return str(name(session))
        except Exception:  # an old row without the config keys the game reads
            pass
    return str(session.get("protocol") or "training")


def measure_value(session: Mapping[str, Any], measure: str) -> float:
    """``score``, ``duration_s`` or a flattened key metric of a stored session; NaN if none."""
    if measure in ("score", "duration_s"):
        number = _number(session.get(measure))
        return math.nan if number is None else number
    flat = measures(session.get("metrics") or {}, ())
    return flat.get(measure, math.nan)


def series(
    sessions: Iterable[Mapping[str, Any]], spec: LevelSpec | None = None, measure: str = "score"
) -> dict[str, list[Point]]:
    """``measure`` over the sessions (store dicts, oldest first), one list per condition.

    Conditions keep the order they first appear in. Aborted and calibration
    sessions are kept as points (drawn marked) so that nothing is hidden, but
    :attr:`Point.in_trend` is False for them.
    """
    out: dict[str, list[Point]] = {}
    for row in sessions:
        kind = session_kind(row, spec)
        condition = CALIBRATION if kind == CALIBRATION else session_condition(row, spec)
        sid = row.get("id")
        out.setdefault(condition, []).append(
            Point(
                None if sid is None else int(sid),
                local_time(row.get("started_at")),
                measure_value(row, measure),
                kind,
            )
        )
    return out


def trend(points: Sequence[Point]) -> list[Point]:
    """The points a trend line joins: complete, finite, not calibration."""
    return [p for p in points if p.in_trend]


def chart_measures(spec: LevelSpec | None, sessions: Sequence[Mapping[str, Any]]) -> list[str]:
    """The measures worth a progress chart: the score, then each numeric key metric
    (per element) that some complete session of the game produced."""
    names = tuple(spec.key_metrics) if spec is not None else ()
    found: dict[str, None] = {}
    for row in sessions:
        if row.get("status") != "complete":
            continue
        for name in measures(row.get("metrics") or {}, names):
            found.setdefault(name, None)
    ordered = [n for n in _flat_order(names, found)]
    return ["score", *ordered]


def _flat_order(names: Sequence[str], found: Mapping[str, None]) -> list[str]:
    out = []
    for name in names:
        out += [k for k in found if k == name or k.startswith(name + " ")]
    return out


def sweep_problem(metrics: Mapping[str, Any]) -> str | None:
    """What went wrong with a pre-train sweep (mirror-square), None when it trained.

    A sweep whose training failed (``sweep.error``), that kept no windows, or
    whose model was not saved (``sweep.warning``) says so instead of
    "Session complete".
    """
    sweep = metrics.get("sweep") if isinstance(metrics, Mapping) else None
    if not isinstance(sweep, Mapping):
        return None
    if sweep.get("error"):
        return f"Sweep failed, no model trained: {sweep['error']}"
    if not sweep.get("windows"):
        return "Sweep failed: it kept no windows to train on (holds too short for the window)"
    if sweep.get("warning"):
        return f"Sweep trained, but {sweep['warning']}"
    return None
