"""A session's adaptation traces as the sources draw them: the panels and their data.

Each game's panels follow its source's figures (docs/*.md name them):

- tunnels, Fig. 4: (a) torque RMS error per joint, (b) task amplitude and
  frequency normalised to their upper bounds, (c) feed-forward assistance
  gain per joint, (d) visual feedback transparency per joint;
- mirror-square, Figs. 6 and 9: the damping of both handles (the impaired
  side's K_I adapted), the mirror position error, the handles' speeds;
- ring-wire, Figs. 2 and 5: the assistance intensity α, the ring's
  translation error and its distance to the wire, the rotation error;
- emg-trigger, Figs. 6-9: the joint angles against the target q_d, and the
  control torques.

A game without its own panels gets one panel per adaptation channel. No
matplotlib here: :func:`session_traces` returns plain lists for
``game/reports/pdf.py`` (and the video's trace panel).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any  # Any: stored sessions (JSON)

import numpy as np

from levels.base import LevelSpec, find

if TYPE_CHECKING:
    from game.store import SessionStore

#: samples kept per line: enough for a printed figure, cheap to draw
TRACE_POINTS = 1500
#: window of the running RMS of a tracking error, s (tunnels' performance window)
RMS_WINDOW_S = 1.0


@dataclass(frozen=True)
class Line:
    """One line of a panel.

    Attributes:
        label: legend text.
        source: ``adapt`` (a channel element), ``error`` (``perf.error`` element,
            drawn as its running RMS), ``output`` or ``signal`` (by name).
        key: the channel or the output/signal name (``error``: unused).
        element: the element's index (``adapt``, ``error``).
        normalise: divide by the channel element's upper bound (``adapt``).
    """

    label: str
    source: str
    key: str = ""
    element: int = 0
    normalise: bool = False


@dataclass(frozen=True)
class Panel:
    title: str
    unit: str
    lines: tuple[Line, ...]
    #: the quantity cannot be negative: the axis starts at 0
    nonnegative: bool = False
    #: the top of the quantity's range (e.g. 1 for a share), None: the data's
    top: float | None = None


def _per_joint(
    label: str, source: str, key: str, joints: Sequence[str], **kw: Any
) -> tuple[Line, ...]:
    return tuple(Line(f"{label} {j}".strip(), source, key, i, **kw) for i, j in enumerate(joints))


TUNNELS = (
    Panel("(a) Torque RMS error, 1 s window", "N·m",
          _per_joint("", "error", "", ("MCP", "PIP")), nonnegative=True),
    Panel("(b) Task amplitude and frequency, normalised", "of upper bound",
          (Line("amplitude r0", "adapt", "difficulty", 0, normalise=True),
           Line("frequency k", "adapt", "difficulty", 1, normalise=True)), nonnegative=True,
          top=1.0),
    Panel("(c) Feed-forward assistance gain (negative: error augmentation)", "",
          _per_joint("gain", "adapt", "assistance", ("MCP", "PIP"))),
    Panel("(d) Visual feedback transparency", "0 hidden, 1 shown",
          _per_joint("visibility", "adapt", "transparency", ("MCP", "PIP")), nonnegative=True,
          top=1.0),
)  # fmt: skip
MIRROR_SQUARE = (
    Panel("Damping of the handles (the impaired side's K_I adapts)", "N·s/mm",
          (Line("healthy K_H", "adapt", "damping", 0), Line("impaired K_I", "adapt", "damping", 1)),
          nonnegative=True),
    Panel("Mirror position error", "mm", (Line("error", "output", "mirror_error_mm"),),
          nonnegative=True),
    Panel("Handle speed", "mm/s",
          (Line("healthy", "signal", "speed_healthy"),
           Line("impaired", "signal", "speed_impaired")),
          nonnegative=True),
)  # fmt: skip
RING_WIRE = (
    Panel("Assistance intensity α", "0 none, 1 full", (Line("α", "output", "alpha"),),
          nonnegative=True, top=1.0),
    Panel("Ring position", "mm",
          (Line("translation error", "output", "translation_error_mm"),
           Line("distance to the wire", "output", "ring_wire_distance_mm")), nonnegative=True),
    Panel("Ring orientation error", "deg",
          (Line("rotation error", "output", "rotation_error_deg"),), nonnegative=True),
)  # fmt: skip
EMG_TRIGGER = (
    Panel("Joint angles and the target movement q_d", "rad",
          (Line("target q_d", "output", "q_d"), Line("wrist", "output", "q_wrist"),
           Line("elbow", "output", "q_elbow"))),
    Panel("Control torque", "N·m",
          (Line("wrist", "output", "u_wrist"), Line("elbow", "output", "u_elbow"))),
)  # fmt: skip
#: the games' own panels (see the module docstring)
GAME_PANELS: dict[str, tuple[Panel, ...]] = {
    "tunnels": TUNNELS,
    "mirror-square": MIRROR_SQUARE,
    "ring-wire": RING_WIRE,
    "emg-trigger": EMG_TRIGGER,
}


def _config_specs(spec: LevelSpec, config: Mapping[str, Any]) -> Any:
    """The session's channel specs (its own parameters; the defaults' for an old config)."""
    try:
        from levels.params import apply_overrides

        known = {k: v for k, v in config.items() if k in spec.parameters()}
        return spec.channel_specs(apply_overrides(spec.default_config(), known))
    except Exception:  # an old config the game no longer reads
        return spec.channel_specs(spec.default_config())


def channel_panels(spec: LevelSpec | None, config: Mapping[str, Any]) -> tuple[Panel, ...]:
    """One panel per adaptation channel the game uses, every element a line."""
    from adaptation.state import CHANNELS

    if spec is None:
        return ()
    specs = _config_specs(spec, config)
    panels = []
    for channel in CHANNELS:
        cs = specs.get(channel)
        if cs.labels:
            lines = tuple(Line(str(lab), "adapt", channel, i) for i, lab in enumerate(cs.labels))
            panels.append(Panel(channel.capitalize(), cs.unit, lines))
    return tuple(panels)


def panels_for(spec: LevelSpec | None, config: Mapping[str, Any]) -> tuple[Panel, ...]:
    """The game's own panels, or one per adaptation channel."""
    if spec is not None and spec.name in GAME_PANELS:
        return GAME_PANELS[spec.name]
    return channel_panels(spec, config)


def _running_rms(t: np.ndarray, x: np.ndarray, window_s: float) -> np.ndarray:
    """RMS of ``x`` over the last ``window_s`` of ``t`` at each sample; NaN samples are
    left out of the windows (and stay NaN)."""
    ok = np.isfinite(x)
    sq = np.where(ok, x * x, 0.0)
    csum = np.concatenate(([0.0], np.cumsum(sq)))
    ccount = np.concatenate(([0], np.cumsum(ok)))
    start = np.searchsorted(t, t - window_s, side="right")
    idx = np.arange(len(t)) + 1
    n = ccount[idx] - ccount[start]
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.sqrt((csum[idx] - csum[start]) / n)
    return np.where(ok & (n > 0), out, np.nan)


def session_traces(
    store: SessionStore, session_id: int, points: int = TRACE_POINTS
) -> list[dict[str, Any]]:
    """The session's panels with their data, thinned to about ``points`` samples:
    ``[{"title", "unit", "nonnegative", "t": [...], "lines": {label: [...]}}, ...]``.

    Values the session did not record are NaN (drawn as gaps); a line with no
    finite value and a panel with no line are left out.
    """
    row = store.get_session(session_id)
    spec = find(str(row["game"]))
    config = row.get("config") or {}
    params = config.get("params", {}) if isinstance(config, Mapping) else {}
    panels = panels_for(spec, params if isinstance(params, Mapping) else {})
    upper: dict[tuple[str, int], float] = {}
    if spec is not None:
        specs = _config_specs(spec, params if isinstance(params, Mapping) else {})
        for panel in panels:
            for line in panel.lines:
                if line.source == "adapt" and line.normalise:
                    bounds = specs.get(line.key).upper
                    if line.element < len(bounds) and bounds[line.element] > 0:
                        upper[(line.key, line.element)] = float(bounds[line.element])
    lines = [line for panel in panels for line in panel.lines]
    t: list[float] = []
    cols: list[list[float]] = [[] for _ in lines]
    nan = math.nan
    for rec in store.iter_records(session_id):
        t.append(rec.t)
        for col, line in zip(cols, lines, strict=True):
            if line.source == "adapt":
                vals = rec.adapt.get(line.key)
                v = float(vals[line.element]) if line.element < len(vals) else nan
            elif line.source == "error":
                v = float(rec.error[line.element]) if line.element < len(rec.error) else nan
            elif line.source == "output":
                v = float(rec.outputs.get(line.key, nan))
            else:
                v = float(rec.signals.get(line.key, nan))
            col.append(v)
    if not t:
        return []
    ta = np.asarray(t, dtype=float)
    every = max(1, len(t) // max(1, points))
    keep = slice(None, None, every)
    out: list[dict[str, Any]] = []
    k = 0
    for panel in panels:
        data: dict[str, list[float]] = {}
        for line in panel.lines:
            x = np.asarray(cols[k], dtype=float)
            k += 1
            if line.source == "error":
                x = _running_rms(ta, x, RMS_WINDOW_S)
            if (line.key, line.element) in upper:
                x = x / upper[(line.key, line.element)]
            x = x[keep]
            if np.isfinite(x).any():
                data[line.label] = x.tolist()
        if data:
            out.append({"title": panel.title, "unit": panel.unit,
                        "nonnegative": panel.nonnegative, "top": panel.top,
                        "t": ta[keep].tolist(), "lines": data})  # fmt: skip
    return out


def adaptation_trace(
    store: SessionStore, session_id: int, points: int = TRACE_POINTS
) -> dict[str, Any]:
    """Session time (s) and every adaptation channel element's value, thinned to about
    ``points`` samples: ``{"t": [...], "channels": {"assistance mcp": [...], ...}}``."""
    row = store.get_session(session_id)
    spec = find(str(row["game"]))
    config = row.get("config") or {}
    params = config.get("params", {}) if isinstance(config, Mapping) else {}
    panels = channel_panels(spec, params if isinstance(params, Mapping) else {})
    n = max(1, int(row.get("n_samples") or 0))
    every = max(1, n // points)
    t: list[float] = []
    values: dict[str, list[float]] = {}
    for rec in store.iter_records(session_id):
        if rec.seq % every:
            continue
        t.append(rec.t)
        for panel in panels:
            for line in panel.lines:
                vals = rec.adapt.get(line.key)
                if line.element < len(vals):
                    values.setdefault(f"{line.key} {line.label}", []).append(
                        float(vals[line.element])
                    )
    return {"t": t, "channels": {k: v for k, v in values.items() if len(v) == len(t)}}
