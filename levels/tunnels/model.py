"""Tunnels-and-coins game model: rules, score, runs and trials (docs/tunnels.md, "Game").

Each joint (MCP, PIP) has a tunnel whose centre line is the desired torque
y_d,j(t) from the task generator and whose half-width narrows linearly with
the distance travelled in the current run (G1)

    w(d) = max(w_min, w0 − n·d)          N·m, d = seconds travelled in the run.

The cursor is the measured SEA torque y_j. A run ends when, after the grace
period, |y_j − y_d,j| > w(d) for either joint (wall contact). Coins sit on the
centre lines every ``coin_spacing_s`` of travel (PIP coins offset by half a
spacing); a coin is collected when the cursor passes it within
``coin_radius``·w(d) of the centre line. The run score is (G2)

    score = seconds survived + coins collected,

the session score is the best run score. Training repeats runs (with a short
rest between them) until ``training_s``; evaluation plays ``eval_trials``
trials of at most ``trial_max_s``. Each run end reports
``trial_outcome = min(1, survived / trial_max_s)``.

A tick whose sample is missing, flagged invalid, non-finite or beyond
``torque_valid_max`` is an invalid sample: it is counted, reported with
``perf.valid = False``, and neither advances the run clock nor tests walls or
coins. Outside a run (the rests, after the protocol) the error is not play:
``perf.error`` is empty there, so the laws skip those ticks, and ``rms_error``
counts run ticks only.

Recorded outputs per tick: ``yd_mcp``, ``yd_pip`` (N·m), ``width`` (N·m),
``phase`` (rad, [0, 2π)) and ``valid`` (1.0 or 0.0: the verdict above).
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np

from adaptation.engine import Performance
from adaptation.state import AdaptState
from devices.base import Command, Sample, immutable
from levels.base import Event, InputState, Level, StepResult
from levels.tunnels.config import JOINTS, TunnelsConfig
from levels.tunnels.device import FingerExoParams
from levels.tunnels.learning import torque_task
from levels.tunnels.oscillator import TaskGenerator

_EMPTY: Mapping[str, float] = MappingProxyType({})
HISTORY_HZ = 60.0
HISTORY_S = 3.0
PREVIEW_S = 6.0
GAIN_SLEW = 2.0  # 1/s, fastest change of the applied assistance gain


def _frozen(values) -> np.ndarray:
    arr = np.array(values, dtype=float)
    arr.flags.writeable = False
    return arr


class TunnelsLevel(Level):
    """The tunnels game (see module docstring)."""

    name = "tunnels"

    def __init__(
        self,
        config: TunnelsConfig,
        protocol: str = "training",
        device_params: FingerExoParams | None = None,
        control_hz: int = 300,
    ) -> None:
        self.cfg = config
        self.bundle = torque_task(config)
        self.task = self.bundle.torque
        self.device_params = device_params or FingerExoParams()
        self.control_hz = control_hz
        self._range: tuple[float, tuple[float, float]] | None = None
        # over bytes (immutable): the safety gate knows these set points by identity
        self._rest_posture = immutable([float(q) for q in self.device_params.rest])
        self._stiffness = immutable([float(config.hold_stiffness)] * 2)
        self._damping = immutable([float(config.hold_damping)] * 2)
        self.set_protocol(protocol)
        self.reset(0)

    # -- protocol ---------------------------------------------------------
    def set_protocol(self, protocol: str) -> None:
        if protocol not in ("training", "evaluation"):
            raise ValueError(f"unknown protocol {protocol!r}; protocols: training, evaluation")
        self.protocol = protocol

    def initial_difficulty(self) -> tuple[float, float]:
        """(r0, k) at session start: full amplitude, the demonstration's pace (≤ k0)."""
        return 1.0, min(self.task.k_demo, self.cfg.k0)

    def reset(self, seed: int | None = None) -> None:
        """Back to the start of the protocol: rest before run 1, y_d on its cycle at ϕ = 0."""
        cfg = self.cfg
        self.rng = np.random.default_rng(seed)
        r0, k = self.initial_difficulty()
        self.gen = TaskGenerator(self.task, mu=cfg.mu, kappa=cfg.kappa_x2, kappa_y=cfg.kappa_y)
        self.gen.reset(r0=r0, k=k, phase=0.0)
        self.t = 0.0
        self.dt = 1.0 / self.control_hz
        self.yd = list(self.gen.y)
        self.y = list(self.yd)
        self.valid = False
        self.state = "rest"
        self.state_t = 0.0
        self.run_index = 0  # runs started
        self.run_t = 0.0
        self.run_coins = 0
        self.width = cfg.width0
        self._next_coin = [cfg.coin_spacing_s, 1.5 * cfg.coin_spacing_s]
        self.coins_total = 0
        self.coin_seq = 0
        self.runs: list[dict[str, Any]] = []
        self.best = 0.0
        self.sum_sq = [0.0, 0.0]
        self.n_err = 0
        self.invalid_samples = 0
        self.finished = False
        self.adapt: AdaptState | None = None
        self.run_start_adapt: dict[str, list[float]] | None = None
        self._key_effort = [0.0, 0.0]
        self.gain = [0.0, 0.0]  # applied k_ff per joint (rate-limited channel value)
        self._hist: deque[tuple[float, float, float, float, float, bool]] = deque(
            maxlen=int(HISTORY_HZ * HISTORY_S)
        )
        self._hist_every = max(1, round(self.control_hz / HISTORY_HZ))
        self._tick = 0
        self._obs: dict[str, Any] = {
            "t": 0.0,
            "yd": self.yd,
            "y": self.y,
            "visibility": (1.0, 1.0),
            "in_run": False,
            "assistance": (0.0, 0.0),
            "preview": self.gen.preview,
        }
        self._cmd = Command(
            force=_frozen([0.0, 0.0]),
            position=self._rest_posture,
            stiffness=self._stiffness,
            damping=self._damping,
        )

    LIVE = ("width0", "width_min", "narrowing")

    def set_live_parameter(self, name: str, value: Any) -> None:
        """Tunnel geometry changes live; it applies from the next tick."""
        if name not in self.LIVE:
            raise KeyError(f"{self.name}: parameter {name!r} cannot be changed live")
        new = dataclasses.replace(self.cfg, **{name: value})
        new.validate()
        self.cfg = new

    # -- helpers ----------------------------------------------------------
    def half_width(self, d: float) -> float:
        """(G1): half-width after ``d`` seconds of travel, N·m."""
        cfg = self.cfg
        return max(cfg.width_min, cfg.width0 - cfg.narrowing * d)

    @property
    def score(self) -> float:
        """The session score: the best run score so far, the current run included."""
        return max(self.best, self.run_score)

    @property
    def best_score(self) -> float:
        return self.score

    @property
    def run_score(self) -> float:
        """(G2) of the current run: seconds survived + coins (0 outside a run)."""
        return self.run_t + self.run_coins if self.state == "run" else 0.0

    def _start_run(self, events: list[Event]) -> None:
        self.state = "run"
        self.state_t = 0.0
        self.run_index += 1
        self.run_t = 0.0
        self.run_coins = 0
        self.width = self.cfg.width0
        sp = self.cfg.coin_spacing_s
        self._next_coin = [sp, 1.5 * sp]
        a = self.adapt
        self.run_start_adapt = None if a is None else a.as_dict()
        kind = "trial_start" if self.protocol == "evaluation" else "run_start"
        events.append(Event(kind, {"run": self.run_index, "t": self.t}))

    def _end_run(self, reason: str, events: list[Event]) -> float:
        # reported to 1 ns: the run clock is a sum of ticks, its last digits are rounding
        surv = round(self.run_t, 9)
        score = surv + self.run_coins
        rec = {
            "run": self.run_index,
            "survival_s": surv,
            "coins": self.run_coins,
            "score": score,
            "reason": reason,
            "adapt": self.run_start_adapt,
        }
        self.runs.append(rec)
        self.best = max(self.best, score)
        self.state = "rest"
        self.state_t = 0.0
        outcome = min(1.0, self.run_t / self.cfg.trial_max_s)
        data = {k: v for k, v in rec.items() if k != "adapt"}
        events.append(Event("run_end", data))
        if reason == "wall":
            events.append(Event("collision", {"run": self.run_index, "t": self.t}))
        if self.protocol == "evaluation":
            events.append(Event("trial_end", {**data, "outcome": outcome}))
        return outcome

    # -- the tick ---------------------------------------------------------
    def step(
        self, sample: Sample | None, inputs: InputState, adapt: AdaptState, dt: float
    ) -> StepResult:
        """One control tick of ``dt`` s: validate the sample, step y_d, apply the rules (G1, G2).

        ``perf.error`` is y − y_d per joint (N·m, 0 on invalid ticks) against the y_d
        shown this tick; the command for the device is ready in :meth:`device_command`.
        """
        cfg = self.cfg
        self.dt = dt
        t = self.t = self.t + dt
        self.adapt = adapt
        events: list[Event] = []
        yd = self.yd
        y = self.y
        # -- the sample: invalid when missing, flagged, non-finite or out of range
        valid = False
        if sample is not None and sample.valid:
            f = sample.force.tolist()
            if len(f) == 2:
                lim = cfg.torque_valid_max
                y0, y1 = f
                if abs(y0) <= lim and abs(y1) <= lim:  # also False for NaN
                    y[0] = y0
                    y[1] = y1
                    valid = True
        self.valid = valid
        running = self.state == "run"
        if valid:
            # error against the y_d the subject saw this tick (before the generator steps)
            e0 = y[0] - yd[0]
            e1 = y[1] - yd[1]
            if running:  # the rests between runs are not play: rms_error leaves them out
                sq = self.sum_sq
                sq[0] += e0 * e0
                sq[1] += e1 * e1
                self.n_err += 1
        else:
            e0 = e1 = 0.0
            self.invalid_samples += 1
        gen = self.gen
        r0, k = adapt.difficulty
        if not (r0 > 0.0 and k > 0.0):  # NaN or ≤ 0 (only outside the engine's bounds)
            r0, k = gen.r0, gen.k
        # output feedback (O2) and coupling (O6, κ_y) act on valid samples during runs only
        coupled = running and valid
        new = gen.step(r0, k, e0 * e0 + e1 * e1 if running else 0.0, dt, y if coupled else None)
        yd[0] = new[0]
        yd[1] = new[1]
        outcome = None
        self.state_t += dt
        if running:
            if valid:
                rt = self.run_t = self.run_t + dt
                w = self.width = max(cfg.width_min, cfg.width0 - cfg.narrowing * rt)  # (G1)
                if rt > cfg.grace_s and (abs(e0) > w or abs(e1) > w):
                    outcome = self._end_run("wall", events)
                else:
                    nc = self._next_coin
                    if rt >= nc[0] or rt >= nc[1]:
                        self._coins(rt, w * cfg.coin_radius, e0, e1, events)
            if (
                self.protocol == "evaluation"
                and self.state == "run"
                and self.run_t >= cfg.trial_max_s - 1e-9
            ):
                outcome = self._end_run("time", events)
        elif self.state == "rest" and not self.finished and self.state_t >= cfg.rest_s - 1e-9:
            self._start_run(events)
        if not self.finished:
            if self.protocol == "training":
                if t >= cfg.training_s - 1e-9:
                    if self.state == "run":
                        outcome = self._end_run("time", events)
                    self.finished = True
            elif len(self.runs) >= cfg.eval_trials:
                self.finished = True
        done = self.finished
        if done and self.state != "done":
            self.state = "done"
            events.append(Event("protocol_end", {"runs": len(self.runs), "best": self.best}))
        # device command: assistance torque τ_a = k_ff · y_d per joint (device.py D3, D4);
        # the gain follows its channel at a bounded rate, as the law changes it in steps
        g = adapt.assistance
        gs = self.gain
        lim = GAIN_SLEW * dt
        # a NaN gain (only outside the engine's bounds) holds the applied gain
        d = g[0] - gs[0]
        g0 = gs[0] = gs[0] + (lim if d > lim else (-lim if d < -lim else (d if d == d else 0.0)))
        d = g[1] - gs[1]
        g1 = gs[1] = gs[1] + (lim if d > lim else (-lim if d < -lim else (d if d == d else 0.0)))
        force = np.array((g0 * yd[0], g1 * yd[1]))
        force.setflags(write=False)
        self._cmd = Command(force, self._rest_posture, self._damping, self._stiffness)
        self._tick += 1
        if self._tick % self._hist_every == 0:
            self._hist.append((yd[0], yd[1], y[0], y[1], self.width, valid))
        obs = self._obs
        obs["t"] = t
        obs["visibility"] = adapt.transparency
        obs["in_run"] = self.state == "run"
        obs["assistance"] = (g0, g1)  # the gain the subject feels through the exoskeleton
        # outside a run there is no task: a valid, empty error tells the laws to leave the
        # tick out (docs/adaptation.md eq. 2.1), so rests neither feed nor lengthen a window
        # (an invalid sample in a rest included: the game's verdict is in outputs["valid"])
        if running:
            perf = Performance((e0, e1), _EMPTY, outcome, valid)
        else:
            perf = Performance((), _EMPTY, outcome, True)
        # "valid" records the level's verdict: a finite reading beyond torque_valid_max is
        # valid for the device but not for the game
        outputs = {
            "yd_mcp": yd[0],
            "yd_pip": yd[1],
            "width": self.width,
            "phase": self.gen.phase,
            "valid": 1.0 if valid else 0.0,
        }
        return StepResult(perf, tuple(events) if events else (), outputs, done)

    def _coins(self, rt: float, radius: float, e0: float, e1: float, events: list[Event]):
        nc = self._next_coin
        for j, e in ((0, e0), (1, e1)):
            if rt >= nc[j]:
                nc[j] += self.cfg.coin_spacing_s
                if abs(e) <= radius:
                    self.run_coins += 1
                    self.coins_total += 1
                    self.coin_seq += 1
                    events.append(
                        Event("coin", {"joint": JOINTS[j], "run": self.run_index, "t": self.t})
                    )

    def device_command(self) -> Command:
        return self._cmd

    def human_effort(self, inputs: InputState, player: np.ndarray | None) -> np.ndarray:
        """Effort per joint, N·m: the player's, else gamepad ly/ry plus keyboard W/S, Up/Down.

        A full stick deflection (axis ±1) is ``max_effort``; axis values beyond ±1
        are clipped and a non-finite axis counts as centred. A held key ramps the effort at
        ``key_rate`` N·m/s and releasing it holds the level reached.
        """
        if player is not None:
            out = player.tolist()
            if math.isfinite(out[0] + out[1]):
                return player  # the virtual player plays both joints
        else:
            out = [math.nan, math.nan]
        cfg = self.cfg
        keys = inputs.keys
        for j, (axis, up, down) in enumerate((("ly", "w", "s"), ("ry", "up", "down"))):
            if math.isfinite(out[j]):
                continue
            ke = self._key_effort[j]
            if keys:
                ke += cfg.key_rate * self.dt * ((up in keys) - (down in keys))
                ke = max(-cfg.max_effort, min(cfg.max_effort, ke))
                self._key_effort[j] = ke
            ax = inputs.axis(axis)
            if not -1.0 <= ax <= 1.0:
                # a non-finite axis is a driver glitch: a centred stick, not full force
                ax = (1.0 if ax > 0.0 else -1.0) if math.isfinite(ax) else 0.0
            e = ke + cfg.max_effort * ax
            out[j] = max(-cfg.max_effort, min(cfg.max_effort, e))
        return np.array(out)

    def observation(self) -> Mapping[str, Any]:
        """For the virtual player: t (s), yd and y (N·m per joint), visibility, in_run,
        assistance (the applied gain k_ff per joint) and
        ``preview(horizon_s)`` (y_d on the current cycle). Reused between ticks: read only."""
        return self._obs

    # -- views and metrics ------------------------------------------------
    def snapshot(self) -> dict[str, Any]:
        """Plain data for the view: torques in N·m, times in s, the tunnel ahead and behind."""
        cfg = self.cfg
        gen = self.gen
        n_ahead = 90
        ahead_t = [PREVIEW_S * i / n_ahead for i in range(n_ahead + 1)]
        ahead = [gen.preview(h) for h in ahead_t]
        in_run = self.state == "run"
        widths = [self.half_width(self.run_t + h) if in_run else cfg.width0 for h in ahead_t]
        coins = []
        if in_run:
            for j in range(2):
                d = self._next_coin[j] - self.run_t
                while d <= PREVIEW_S:
                    coins.append((j, d))
                    d += cfg.coin_spacing_s
        hist = list(self._hist)
        return {
            "game": self.name,
            "protocol": self.protocol,
            "state": self.state,
            "time": self.t,
            "countdown": max(0.0, cfg.rest_s - self.state_t) if self.state == "rest" else 0.0,
            "remaining_s": (
                max(0.0, cfg.training_s - self.t)
                if self.protocol == "training"
                else float(cfg.eval_trials - len(self.runs))
            ),
            "run": self.run_index,
            "runs_done": len(self.runs),
            # the last finished run (why it ended, its survival, coins, score): run-end feedback
            "last_run": (
                {k: v for k, v in self.runs[-1].items() if k != "adapt"} if self.runs else None
            ),
            "run_score": self.run_score,
            "survival_s": self.run_t if in_run else 0.0,
            "run_coins": self.run_coins,
            "best": self.score,
            "coins_total": self.coins_total,
            "coin": self.coin_seq,
            "width": self.width,
            "yd": list(self.yd),
            "y": list(self.y),
            "valid": self.valid,
            "history": hist,
            "history_dt": 1.0 / HISTORY_HZ,
            "ahead_t": ahead_t,
            "ahead": ahead,
            "ahead_width": widths,
            "coins_ahead": coins,
            "joints": list(JOINTS),
            "torque_range": self.torque_range(),
        }

    def torque_range(self) -> tuple[float, float]:
        """A fixed display range (N·m) covering the task at full amplitude plus the widest walls."""
        key = self.cfg.width0
        if self._range is not None and self._range[0] == key:
            return self._range[1]
        z = self.task.tables()[1]
        lo = min(min(self.task.y_m[j] + min(z[j]) for j in range(2)), 0.0)
        hi = max(self.task.y_m[j] + max(z[j]) for j in range(2))
        pad = self.cfg.width0 * 1.5
        rng = (float(lo - pad), float(hi + pad))
        self._range = (key, rng)
        return rng

    def metrics(self) -> dict[str, Any]:
        """The ``--json`` metrics (docs/tunnels.md, "Metrics"); a run cut by the end counts."""
        n = max(self.n_err, 1)
        a = self.adapt
        diff = a.difficulty if a is not None else self.initial_difficulty()
        gain = a.assistance if a is not None else (0.0, 0.0)
        vis = a.transparency if a is not None else (1.0, 1.0)
        runs = list(self.runs)
        if self.state == "run" and self.run_t > 0.0:  # the session stopped mid-run
            runs.append(
                {
                    "run": self.run_index,
                    "survival_s": round(self.run_t, 9),
                    "coins": self.run_coins,
                    "score": round(self.run_t, 9) + self.run_coins,
                    "reason": "stopped",
                    "adapt": self.run_start_adapt,
                }
            )
        surv = [r["survival_s"] for r in runs]
        return {
            "protocol": self.protocol,
            "runs": len(runs),
            "coins": self.coins_total,
            "survival_s": round(float(np.mean(surv)), 9) if surv else 0.0,
            "survival_total_s": round(math.fsum(surv), 9),
            "survival_best_s": float(max(surv)) if surv else 0.0,
            "best_score": self.score,
            "rms_error": {j: math.sqrt(self.sum_sq[i] / n) for i, j in enumerate(JOINTS)},
            "amplitude": float(diff[0]),
            "frequency": float(diff[1]),
            "gain": {j: float(gain[i]) for i, j in enumerate(JOINTS)},
            "visibility": {j: float(vis[i]) for i, j in enumerate(JOINTS)},
            "invalid_samples": self.invalid_samples,
            "run_log": [
                {k: v for k, v in r.items() if k != "adapt"}
                | ({"adapt": r["adapt"]} if self.protocol == "evaluation" else {})
                for r in runs
            ],
            "task": {
                "source": self.bundle.source,
                "k_demo": self.task.k_demo,
                "torque_amplitude": self.task.amplitude().tolist(),
            },
        }
