"""Numbers, times and values as the screens write them (no pygame).

One copy of each rule, used by the HUD, the results and history screens, the
plan screen, the settings menu and the therapist controls.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any  # Any: metrics and parameter values (JSON)

from game.programs.progress import format_local, metric_rows
from levels.base import LevelSpec


def format_clock(seconds: float) -> str:
    """``m:ss`` for a time in s, rounded down (negative and NaN show as 0:00)."""
    if not math.isfinite(seconds) or seconds < 0:
        seconds = 0.0
    m, s = divmod(int(seconds), 60)
    return f"{m}:{s:02d}"


def format_countdown(seconds: float) -> str:
    """``m:ss`` for a time left in s, rounded up (a full minute shows as 1:00, not 0:59)."""
    if not math.isfinite(seconds) or seconds < 0:
        seconds = 0.0
    return format_clock(float(math.ceil(seconds - 1e-9)))


def format_score(score: float) -> str:
    if not math.isfinite(score):
        return "–"
    return f"{score:.0f}" if abs(score) >= 100 or float(score).is_integer() else f"{score:.1f}"


def format_duration(seconds: float) -> str:
    """``12.5 s`` below a minute, else ``m:ss``."""
    if math.isfinite(seconds) and 0 <= seconds < 60:
        return f"{seconds:.1f} s"
    return format_clock(seconds)


def key_metrics(
    metrics: Mapping[str, Any], names: Sequence[str] = (), spec: LevelSpec | None = None
) -> list[tuple[str, str]]:
    """(label, text) rows of the game's key metrics ``names`` (every metric when empty),
    named from ``spec``'s metric table."""
    return metric_rows(metrics, names, spec)


def session_line(row: Mapping[str, Any], *, with_game: bool = True) -> str:
    """One line of the history list: id, start (local time), game (unless ``with_game`` is
    False: a list of one game's sessions), status, score, duration."""
    started = format_local(row.get("started_at")) or str(row.get("started_at") or "")[:16]
    score = row.get("score")
    score_text = format_score(float(score)) if score is not None else "–"
    duration = row.get("duration_s")
    dur = format_duration(float(duration)) if duration is not None else "–"
    game = f"  {row.get('game', '')}" if with_game else ""
    return f"#{row['id']}  {started}{game}  {row.get('status', '')}  score {score_text}  {dur}"


def short_title(title: str) -> str:
    """A game title without its parenthesised explanation ("Tunnels and coins (finger…)")."""
    return title.split(" (")[0].strip() or title


def show_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)
