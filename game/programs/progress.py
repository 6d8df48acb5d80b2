"""A subject's progress as data: key metrics of a session, and series across sessions.

No pygame here: the results and history screens draw these with pygame, the
PDF report with matplotlib (``game/reports/pdf.py``).

- :func:`metric_label`, :func:`format_metric`: a metric's label and unit and its
  value's text, from the game's table (``LevelSpec.metrics``: one entry per metric
  with label, unit, description, range), so every screen and the report name a
  metric the same way;
- :func:`metric_rows`: the (label, text) rows of a session's key metrics, in
  the order its game declares them (``LevelSpec.key_metrics``); a dict metric
  gives one row per element (``Tracking error · knuckle (MCP)``), a per-repetition
  list its mean; nothing is capped;
- :func:`measures`: the numeric key metrics flattened to one float each (the
  progress charts' measures; a value the session has no data for is NaN);
- :func:`series`: one measure across the subject's sessions, one series per
  condition, each point dated (local time) and marked ``complete``,
  ``aborted`` or ``calibration``; only complete points make a trend;
  :func:`chart_series` the same divided per minute (or per lap) where the table
  says the measure is a session total, so sessions of different lengths compare.
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any  # Any: values of stored sessions (JSON)

from levels.base import LevelSpec, Metric

#: name suffix -> unit shown after a label (metrics a game's table does not name)
_UNITS: tuple[tuple[str, str], ...] = (
    ("_mm", "mm"),
    ("_ms", "ms"),
    ("_s", "s"),
    ("_n", "N"),
    ("_nm", "N·m"),
    ("_deg", "°"),
    ("_rad", "rad"),
)
#: words a label writes in full
_WORDS = {"rms": "RMS", "sparc": "SPARC", "mcp": "MCP", "pip": "PIP", "rmse": "RMSE"}


def _guess_label(base: str) -> tuple[str, str]:
    """(label, unit) of a metric no table names: ``time_in_symmetry_s`` -> (``Time in
    symmetry``, ``s``)."""
    unit = ""
    for suffix, text in _UNITS:
        if base.endswith(suffix) and len(base) > len(suffix):
            base, unit = base[: -len(suffix)], text
            break
    words = [_WORDS.get(w, w) for w in base.replace("_", " ").split()]
    if words and words[0] == words[0].lower():
        words[0] = words[0].capitalize()
    return " ".join(words), unit


def metric_info(name: str, spec: LevelSpec | None = None) -> Metric | None:
    """The game's table entry of metric ``name`` (an element's name ``rms_error mcp`` gives
    the entry of ``rms_error``), or None."""
    if spec is None:
        return None
    return spec.metric(name.partition(" ")[0])


def metric_label(name: str, spec: LevelSpec | None = None) -> str:
    """The label with its unit of a metric or one of its elements, from the game's table
    (``LevelSpec.metrics``): ``position_error_mm`` -> ``Mirror error (mm)``,
    ``rms_error mcp`` -> ``Tracking error (RMS) · knuckle (MCP) (N·m)``. Without a table
    entry the name is spelled out: ``time_in_symmetry_s`` -> ``Time in symmetry (s)``."""
    base, _, element = name.partition(" ")
    info = metric_info(base, spec)
    if info is not None:
        label, unit = info.label, info.unit
        element_text = info.elements.get(element, element) if element else ""
    else:
        label, unit = _guess_label(base)
        element_text = _WORDS.get(element, element) if element else ""
    if element_text:
        label += " · " + element_text
    return f"{label} ({unit})" if unit else label


def significant(value: float, digits: int = 3) -> str:
    """``value`` to ``digits`` significant digits, never in exponent form and without
    trailing zeros: 0.003078 -> ``0.00308``, 84.04 -> ``84``, 12345.6 -> ``12346``."""
    if not math.isfinite(value):
        return "–"
    if value == 0:
        return "0"
    decimals = max(0, digits - 1 - math.floor(math.log10(abs(value))))
    text = f"{value:.{decimals}f}"
    if "." in text:
        text = text.rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def format_metric(value: Any, info: Metric | None = None) -> str | None:
    """A short text for a metric value (``info``'s significant digits); None for values
    that do not fit one line. A list of numbers (per repetition) shows its mean."""
    digits = info.digits if info is not None else 4
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return significant(value, digits)
    if isinstance(value, str):
        return value if len(value) <= 40 else value[:37] + "..."
    if isinstance(value, Sequence) and _numbers(value):
        finite = [float(v) for v in value if math.isfinite(float(v))]
        if not finite:
            return "–"
        if len(value) == 1:
            return significant(finite[0], digits)
        mean = math.fsum(finite) / len(finite)
        return f"{significant(mean, digits)} (mean of {len(finite)})"
    return None


def _numbers(value: Any) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)


def _elements(name: str, value: Any) -> list[tuple[str, Any]]:
    """A metric as (name, value) pairs: a dict by element, anything else as it is."""
    if isinstance(value, Mapping):
        return [(f"{name} {k}", v) for k, v in value.items()]
    return [(name, value)]


def _missing(metrics: Mapping[str, Any], info: Metric | None) -> bool:
    """True when the metric's ``needs`` count is 0: its value means nothing."""
    if info is None or info.needs is None:
        return False
    count = metrics.get(info.needs)
    return isinstance(count, (int, float)) and not isinstance(count, bool) and count <= 0


def metric_rows(
    metrics: Mapping[str, Any], names: Sequence[str] = (), spec: LevelSpec | None = None
) -> list[tuple[str, str]]:
    """(label, text) of the key metrics ``names`` (all of them when empty), in that order.

    Labels and digits come from the game's table (``spec``); a dict metric gives one
    row per element, a list of numbers (one per repetition) one row with its mean; a
    metric the session did not produce is left out, one whose ``needs`` count is 0 shows
    "–"; values that do not fit a line (logs, traces) are left out too.
    """
    chosen = list(names) if names else list(metrics)
    rows: list[tuple[str, str]] = []
    for name in chosen:
        if name not in metrics:
            continue
        info = metric_info(name, spec)
        missing = _missing(metrics, info)
        for element, value in _elements(name, metrics[name]):
            text = "–" if missing else format_metric(value, info)
            if text is not None:
                rows.append((metric_label(element, spec), text))
    return rows


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value)


def measures(
    metrics: Mapping[str, Any], names: Sequence[str] = (), spec: LevelSpec | None = None
) -> dict[str, float]:
    """The numeric key metrics, one float per element (``rms_error mcp``); a list of
    numbers (per repetition) counts as its mean; NaN stays NaN, and a metric whose
    ``needs`` count is 0 (``spec``'s table) is NaN: missing, not 0."""
    chosen = list(names) if names else list(metrics)
    out: dict[str, float] = {}
    for name in chosen:
        if name not in metrics:
            continue
        missing = _missing(metrics, metric_info(name, spec))
        for element, value in _elements(name, metrics[name]):
            number = _number(value)
            if number is None and isinstance(value, Sequence) and not isinstance(value, str):
                if value and _numbers(value):
                    finite = [float(v) for v in value if math.isfinite(float(v))]
                    number = math.fsum(finite) / len(finite) if finite else math.nan
                elif not value:
                    number = math.nan
            if number is not None:
                out[element] = math.nan if missing else number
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


def measure_value(
    session: Mapping[str, Any], measure: str, spec: LevelSpec | None = None
) -> float:
    """``score``, ``duration_s`` or a flattened key metric of a stored session; NaN if none
    (or when the game's table says the value needs a count the session has none of)."""
    metrics = session.get("metrics") or {}
    if measure in ("score", "duration_s"):
        number = _number(session.get(measure))
        if number is None or _missing(metrics, metric_info(measure, spec)):
            return math.nan
        return number
    flat = measures(metrics, (), spec)
    return flat.get(measure, math.nan)


def per_unit(
    session: Mapping[str, Any], measure: str, value: float, spec: LevelSpec | None = None
) -> float:
    """``value`` of a session total divided as the game's table says (``Metric.per``): by
    the session's minutes, or by a count metric; NaN when the divisor is 0 or unknown."""
    info = metric_info(measure, spec)
    if info is None or info.per is None or not math.isfinite(value):
        return value
    if info.per == "minute":
        duration = _number(session.get("duration_s"))
        if duration is None:
            duration = _number((session.get("metrics") or {}).get("duration_s"))
        return value / (duration / 60.0) if duration else math.nan
    count = _number((session.get("metrics") or {}).get(info.per))
    return value / count if count else math.nan


def measure_title(measure: str, spec: LevelSpec | None = None, *, unit: bool = True) -> str:
    """What a chart of ``measure`` across sessions plots: its label, ``per minute`` (or per
    lap, ...) when sessions are normalised, and the unit (unless ``unit`` is False)."""
    info = metric_info(measure, spec)
    base, _, element = measure.partition(" ")
    if info is None:
        return "Score" if measure == "score" else metric_label(measure, spec)
    label = info.label
    if element:
        label += " · " + info.elements.get(element, element)
    text = info.unit
    if info.per == "minute":
        label += " per minute"
        text = f"{text}/min" if text else ""
    elif info.per:
        label += f" per {info.per.rstrip('s')}"
        text = f"{text}/{info.per.rstrip('s')}" if text else ""
    return f"{label} ({text})" if text and unit else label


def series(
    sessions: Iterable[Mapping[str, Any]], spec: LevelSpec | None = None, measure: str = "score"
) -> dict[str, list[Point]]:
    """``measure`` over the sessions (store dicts, oldest first), one list per condition.

    Conditions keep the order they first appear in. Aborted and calibration
    sessions are kept as points (drawn marked) so that nothing is hidden, but
    :attr:`Point.in_trend` is False for them.
    """
    return _series(sessions, spec, measure, normalise=False)


def chart_series(
    sessions: Iterable[Mapping[str, Any]], spec: LevelSpec | None = None, measure: str = "score"
) -> tuple[str, dict[str, list[Point]]]:
    """(title, :func:`series`) of what a progress chart plots: a session total divided
    as the game's table says (:func:`per_unit`), so that sessions of different lengths
    compare; a missing value is NaN (drawn as missing, never as 0)."""
    return measure_title(measure, spec), _series(sessions, spec, measure, normalise=True)


def _series(
    sessions: Iterable[Mapping[str, Any]],
    spec: LevelSpec | None,
    measure: str,
    *,
    normalise: bool,
) -> dict[str, list[Point]]:
    out: dict[str, list[Point]] = {}
    for row in sessions:
        kind = session_kind(row, spec)
        condition = CALIBRATION if kind == CALIBRATION else session_condition(row, spec)
        sid = row.get("id")
        value = measure_value(row, measure, spec)
        if normalise:
            value = per_unit(row, measure, value, spec)
        out.setdefault(condition, []).append(
            Point(None if sid is None else int(sid), local_time(row.get("started_at")), value, kind)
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
        for name, value in measures(row.get("metrics") or {}, names, spec).items():
            if math.isfinite(value):
                found.setdefault(name, None)
    ordered = [n for n in _flat_order(names, found)]
    return ["score", *ordered]


def _flat_order(names: Sequence[str], found: Mapping[str, None]) -> list[str]:
    out = []
    for name in names:
        out += [k for k in found if k == name or k.startswith(name + " ")]
    return out


#: a pre-train sweep that trained its model on fewer samples than this gets a warning
SWEEP_MIN_SAMPLES = 50


def sweep_rows(metrics: Mapping[str, Any]) -> list[tuple[str, str]]:
    """The pre-train sweep's own block (mirror-square): (label, text) of the windows it
    kept, the samples the model trained on, the best damping k* it found per sweep and
    where the model was saved (the file's name); nothing for a session without a sweep."""
    sweep = metrics.get("sweep") if isinstance(metrics, Mapping) else None
    if not isinstance(sweep, Mapping):
        return []
    rows = [("Sweep windows", str(sweep.get("windows", "–")))]
    if "samples" in sweep:
        rows.append(("Samples trained on", str(sweep["samples"])))
    k_star = sweep.get("k_star")
    if isinstance(k_star, Sequence) and k_star and _numbers(k_star):
        text = ", ".join(significant(float(k), 3) for k in k_star[:4])
        rows.append(("Best damping k* (N·s/mm)", text + (" …" if len(k_star) > 4 else "")))
    path = sweep.get("model_path")
    if path:
        rows.append(("Model saved as", _file_name(str(path))))
    elif not sweep.get("error"):
        rows.append(("Model saved as", "not saved"))
    return rows


def _file_name(path: str) -> str:
    return path.replace("\\", "/").rstrip("/").rsplit("/", 1)[-1]


def sweep_problem(metrics: Mapping[str, Any]) -> str | None:
    """What went wrong with a pre-train sweep (mirror-square), None when it trained.

    A sweep whose training failed (``sweep.error``), that kept no windows, whose
    model was not saved (``sweep.warning``) or that trained on fewer than
    :data:`SWEEP_MIN_SAMPLES` samples says so instead of "Session complete".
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
    samples = sweep.get("samples")
    if isinstance(samples, int) and not isinstance(samples, bool) and samples < SWEEP_MIN_SAMPLES:
        return (
            f"Sweep trained on only {samples} samples (at least {SWEEP_MIN_SAMPLES} make a "
            "usable model): run a longer sweep (more steps or longer holds)"
        )
    return None
