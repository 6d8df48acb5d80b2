"""Scripted playthroughs: timed inputs and therapist actions from a TOML file.

The format is documented in ``docs/scripts.md``. A script has two timelines,
both in session time (s, from 0 at session start):

- ``[[input]]`` segments: keys, axes, pointer and buttons held from ``t`` until
  ``until`` (default: the next segment's ``t``, or the end of the session);
  segments must not overlap. Script input is merged over live input.
- ``[[action]]`` entries: therapist actions fired once at ``t``: ``pin`` a
  channel, ``unpin`` it, ``set`` a parameter, ``pause`` or ``resume``.

Everything is validated on load; an error names the file and the entry.
Checks that need the game (parameter names and values, channel lengths) run
in :meth:`Script.check_against`, called by the session before it starts.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any  # Any: values as read from a script's TOML

from adaptation.state import CHANNELS
from game.runtime.textfiles import TextFileError, parse_toml, read_text_file
from game.store.privacy import FreeText
from levels.base import NO_INPUT, InputState, LevelConfig, LevelSpec
from levels.params import ParameterError

ACTION_KINDS: tuple[str, ...] = ("pin", "unpin", "set", "pause", "resume")
_INPUT_KEYS = {"t", "until", "keys", "axes", "pointer", "buttons"}
_AXIS_RANGES = {"lt": (0.0, 1.0), "rt": (0.0, 1.0)}
_EPS = 1e-9  # s: tolerance when comparing script times with session time


class ScriptError(ValueError):
    """A script was refused; the message names the file and the entry."""


@dataclass(frozen=True)
class InputSegment:
    """Input held over ``[start, end)`` s of session time."""

    start: float
    end: float
    state: InputState


@dataclass(frozen=True)
class Action:
    """One therapist action at session time ``t`` s.

    ``kind`` is one of :data:`ACTION_KINDS`; ``target`` the channel (pin,
    unpin) or parameter name (set); ``values`` the pinned values; ``value``
    the raw parameter value; ``reason`` the pause message.
    """

    t: float
    kind: str
    target: str = ""
    values: tuple[float, ...] = ()
    value: Any = None
    reason: str = ""
    where: str = ""

    def describe(self) -> str:
        if self.kind == "pin":
            return f"pin {self.target} to {', '.join(f'{v:g}' for v in self.values)}"
        if self.kind == "set":
            return f"set {self.target} to {self.value!r}"
        if self.kind == "unpin":
            return f"unpin {self.target}"
        if self.kind == "pause":
            text = f"pause ({self.reason})"
            # a typed reason stays marked, so the store leaves it out (game/store/privacy.py)
            return FreeText(text) if isinstance(self.reason, FreeText) else text
        return "resume"


@dataclass(frozen=True)
class Script:
    """A validated scripted playthrough (see module docstring)."""

    source: str
    inputs: tuple[InputSegment, ...] = ()
    actions: tuple[Action, ...] = ()
    end: float | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)

    def check_against(self, spec: LevelSpec, config: LevelConfig) -> None:
        """Validate ``set`` names/values and ``pin`` lengths for one game.

        Raises :class:`ScriptError` naming the file and the entry.
        """
        from adaptation.challenge import CHALLENGE_PARAMETERS

        rows = {**spec.parameters(), **CHALLENGE_PARAMETERS}
        channels = spec.channel_specs(config)
        for act in self.actions:
            if act.kind == "set":
                row = rows.get(act.target)
                if row is None:
                    known = ", ".join(sorted(rows)) or "(none)"
                    raise ScriptError(
                        f"{act.where}: unknown parameter {act.target!r} for {spec.name}; "
                        f"known parameters: {known}"
                    )
                if not row.live:
                    raise ScriptError(
                        f"{act.where}: parameter {act.target!r} cannot be changed while a "
                        "session runs; put it in the config file or use --set"
                    )
                try:
                    row.parse(act.value)
                except ParameterError as exc:
                    raise ScriptError(f"{act.where}: {exc}") from None
            elif act.kind == "pin":
                cspec = channels.get(act.target)
                if len(cspec.labels) == 0:
                    raise ScriptError(f"{act.where}: {spec.name} does not use {act.target}")
                if len(act.values) != len(cspec.labels):
                    raise ScriptError(
                        f"{act.where}: {act.target} takes {len(cspec.labels)} value(s) "
                        f"({', '.join(cspec.labels)}), got {len(act.values)}"
                    )
                for label, v, lo, hi in zip(
                    cspec.labels, act.values, cspec.lower, cspec.upper, strict=True
                ):
                    if not lo <= v <= hi:
                        raise ScriptError(
                            f"{act.where}: {act.target}.{label} = {v:g} is outside "
                            f"[{lo:g}, {hi:g}] {cspec.unit}".rstrip()
                        )


class ScriptCursor:
    """Walks a script along session time; cheap enough to call every tick."""

    def __init__(self, script: Script) -> None:
        self.script = script
        self._inputs = script.inputs
        self._actions = script.actions
        self._i_in = 0
        self._i_act = 0
        self._merged_for: tuple[int, InputState] | None = None
        self._merged = NO_INPUT

    def due_actions(self, t: float) -> list[Action]:
        """Actions with time ``<= t`` not returned before, in order."""
        acts = self._actions
        i = self._i_act
        if i >= len(acts) or acts[i].t > t + _EPS:
            return []
        out = []
        while i < len(acts) and acts[i].t <= t + _EPS:
            out.append(acts[i])
            i += 1
        self._i_act = i
        return out

    def inputs(self, t: float, live: InputState) -> InputState:
        """The input at time ``t``: the active segment merged over ``live``."""
        segs = self._inputs
        i = self._i_in
        tt = t + _EPS  # session time is n * dt: 1.0 s may come out as 0.999...
        while i < len(segs) and segs[i].end <= tt:
            i += 1
        self._i_in = i
        if i >= len(segs) or segs[i].start > tt:
            return live
        seg = segs[i].state
        if live is NO_INPUT:
            return seg
        cached = self._merged_for
        if cached is not None and cached[0] == i and cached[1] is live:
            return self._merged
        merged = InputState(
            axes={**live.axes, **seg.axes},
            keys=live.keys | seg.keys,
            pointer=seg.pointer if seg.pointer is not None else live.pointer,
            buttons=live.buttons | seg.buttons,
            hands=live.hands,  # a camera's hands: a script has none of its own
        )
        self._merged_for = (i, live)
        self._merged = merged
        return merged


def _num(value: Any, where: str, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScriptError(f"{where}: {name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ScriptError(f"{where}: {name} must be finite, got {value!r}")
    return v


def _time(value: Any, where: str, name: str = "t") -> float:
    v = _num(value, where, name)
    if v < 0:
        raise ScriptError(f"{where}: {name} must be >= 0 s, got {v:g}")
    return v


def _str_list(value: Any, where: str, name: str) -> frozenset[str]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(k, str) and k for k in value):
        raise ScriptError(f"{where}: {name} must be a list of names, got {value!r}")
    return frozenset(value)


def _parse_input(i: int, entry: Any, where_file: str) -> tuple[float, float | None, InputState]:
    where = f"{where_file}: input #{i + 1}"
    if not isinstance(entry, dict):
        raise ScriptError(f"{where}: must be a table, got {entry!r}")
    if "t" not in entry:
        raise ScriptError(f"{where}: missing t (start time in s)")
    t = _time(entry["t"], where)
    where = f"{where_file}: input #{i + 1} (t = {t:g} s)"
    unknown = set(entry) - _INPUT_KEYS
    if unknown:
        raise ScriptError(
            f"{where}: unknown key(s) {', '.join(sorted(unknown))}; "
            f"allowed: {', '.join(sorted(_INPUT_KEYS))}"
        )
    until = None
    if "until" in entry:
        until = _time(entry["until"], where, "until")
        if until <= t:
            raise ScriptError(f"{where}: until ({until:g} s) must be after t ({t:g} s)")
    keys = _str_list(entry.get("keys", []), where, "keys")
    buttons = _str_list(entry.get("buttons", []), where, "buttons")
    axes_raw = entry.get("axes", {})
    if not isinstance(axes_raw, dict):
        raise ScriptError(f"{where}: axes must be a table like {{ lx = 0.5 }}, got {axes_raw!r}")
    axes: dict[str, float] = {}
    for name, raw in axes_raw.items():
        v = _num(raw, where, f"axis {name}")
        lo, hi = _AXIS_RANGES.get(name, (-1.0, 1.0))
        if not lo <= v <= hi:
            raise ScriptError(f"{where}: axis {name} = {v:g} is outside [{lo:g}, {hi:g}]")
        axes[name] = v
    pointer = None
    if "pointer" in entry:
        p = entry["pointer"]
        if not isinstance(p, list) or len(p) != 2:
            raise ScriptError(f"{where}: pointer must be [x, y] in [0, 1], got {p!r}")
        px, py = (_num(v, where, "pointer") for v in p)
        if not (0.0 <= px <= 1.0 and 0.0 <= py <= 1.0):
            raise ScriptError(f"{where}: pointer [{px:g}, {py:g}] is outside [0, 1]")
        pointer = (px, py)
    return t, until, InputState(axes=axes, keys=keys, pointer=pointer, buttons=buttons)


def _parse_action(i: int, entry: Any, where_file: str) -> Action:
    where = f"{where_file}: action #{i + 1}"
    if not isinstance(entry, dict):
        raise ScriptError(f"{where}: must be a table, got {entry!r}")
    if "t" not in entry:
        raise ScriptError(f"{where}: missing t (time in s)")
    t = _time(entry["t"], where)
    where = f"{where_file}: action #{i + 1} (t = {t:g} s)"
    kinds = [k for k in ACTION_KINDS if k in entry]
    if len(kinds) != 1:
        raise ScriptError(
            f"{where}: needs exactly one of {', '.join(ACTION_KINDS)}, got "
            f"{', '.join(kinds) or 'none'}"
        )
    kind = kinds[0]
    allowed = {"t", kind} | {"pin": {"values", "value"}, "set": {"value"}}.get(kind, set())
    unknown = set(entry) - allowed
    if unknown:
        raise ScriptError(
            f"{where}: unknown key(s) {', '.join(sorted(unknown))} for a {kind} action; "
            f"allowed: {', '.join(sorted(allowed))}"
        )
    if kind in ("pin", "unpin"):
        channel = entry[kind]
        if channel not in CHANNELS:
            raise ScriptError(
                f"{where}: unknown channel {channel!r}; channels are {', '.join(CHANNELS)}"
            )
        if kind == "unpin":
            return Action(t, kind, target=channel, where=where)
        if ("values" in entry) == ("value" in entry):
            raise ScriptError(f"{where}: pin needs either values = [..] or value = x")
        raw = entry["values"] if "values" in entry else [entry["value"]]
        if not isinstance(raw, list) or not raw:
            raise ScriptError(f"{where}: values must be a non-empty list of numbers")
        values = tuple(_num(v, where, "values") for v in raw)
        return Action(t, kind, target=channel, values=values, where=where)
    if kind == "set":
        name = entry["set"]
        if not isinstance(name, str) or not name:
            raise ScriptError(f"{where}: set needs a parameter name, got {name!r}")
        if "value" not in entry:
            raise ScriptError(f"{where}: set {name} needs value = ...")
        return Action(t, kind, target=name, value=entry["value"], where=where)
    if kind == "pause":
        reason = entry["pause"]
        if reason is True:
            reason = "Paused by script"
        elif isinstance(reason, str) and reason:
            reason = FreeText(reason)  # typed by a person: not stored unless allowed
        else:
            raise ScriptError(f"{where}: pause takes a message string or true")
        return Action(t, kind, reason=reason, where=where)
    if entry["resume"] is not True:
        raise ScriptError(f"{where}: write resume = true")
    return Action(t, kind, where=where)


def parse_script(data: Mapping[str, Any], source: str = "<script>") -> Script:
    """Validate an already-parsed TOML document (see module docstring)."""
    allowed = {"end", "input", "action", "meta"}
    unknown = set(data) - allowed
    if unknown:
        raise ScriptError(
            f"{source}: unknown top-level key(s) {', '.join(sorted(unknown))}; "
            f"allowed: {', '.join(sorted(allowed))}"
        )
    end = None
    if "end" in data:
        end = _time(data["end"], source, "end")
        if end <= 0:
            raise ScriptError(f"{source}: end must be > 0 s")
    raw_inputs = data.get("input", [])
    raw_actions = data.get("action", [])
    for name, raw in (("input", raw_inputs), ("action", raw_actions)):
        if not isinstance(raw, list):
            raise ScriptError(f"{source}: {name} must be an array of tables ([[{name}]])")
    parsed = [_parse_input(i, e, source) for i, e in enumerate(raw_inputs)]
    order = sorted(range(len(parsed)), key=lambda k: parsed[k][0])
    segments: list[InputSegment] = []
    for pos, k in enumerate(order):
        t, until, state = parsed[k]
        nxt = parsed[order[pos + 1]][0] if pos + 1 < len(order) else math.inf
        end_t = until if until is not None else nxt
        if end_t > nxt + 1e-12:
            raise ScriptError(
                f"{source}: input #{k + 1} (t = {t:g} s) runs until {end_t:g} s and overlaps "
                f"input #{order[pos + 1] + 1} starting at {nxt:g} s"
            )
        if segments and t < segments[-1].end - 1e-12:
            raise ScriptError(f"{source}: input #{k + 1} starts at the same time as another")
        segments.append(InputSegment(t, end_t, state))
    actions = [_parse_action(i, e, source) for i, e in enumerate(raw_actions)]
    actions.sort(key=lambda a: a.t)  # stable: same-time actions keep file order
    meta = data.get("meta", {})
    if not isinstance(meta, dict):
        raise ScriptError(f"{source}: meta must be a table")
    return Script(source, tuple(segments), tuple(actions), end, meta)


def load_script(path: str | Path) -> Script:
    """Read and validate a TOML script; :class:`ScriptError` names file and entry."""
    p = Path(path)
    try:
        text = read_text_file(p)
    except TextFileError as exc:  # "<path>: <why>"
        raise ScriptError(f"{p}: cannot read script: {str(exc).removeprefix(f'{p}: ')}") from None
    try:
        data = parse_toml(text, str(p))
    except TextFileError as exc:
        raise ScriptError(str(exc)) from None
    return parse_script(data, str(p))
