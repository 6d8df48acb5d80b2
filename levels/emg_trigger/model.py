"""The emg-trigger level: cues, the decoder on every sample batch, triggered
exoskeleton motion under the chosen controller, scoring (docs/emg-trigger.md, "Game").

Phases of a session:

- ``calibration`` (no usable subject model, ``calibrate=always``, or asked
  for during the offer): per repetition, the prompts rest, flex, extend,
  each a countdown of ``calib_countdown_s`` then a hold of ``calib_hold_s``.
  The decoder's windows that end in a hold's last ``hold − 0.5`` s are
  labelled with the prompted class; after the last prompt the pipeline is
  trained on them (``EmgPipeline.fit_features``) and saved to ``model_out``.
- ``offer``: a loaded subject model; for ``offer_s`` the player may press C
  (keyboard) or Y (gamepad) to recalibrate instead.
- ``game``: cues on a timeline. Cue i has a class (flex, extend, rest;
  balanced blocks of three in a seeded order), a hold of h_i s and then a
  gap of g_i s; h and g follow the difficulty level ℓ ∈ [0, 1] at the cue's
  onset: h = h_easy + (h_hard − h_easy) ℓ, g = g_easy + (g_hard − g_easy) ℓ.

Triggers: a *trigger* is the voted decision turning into flexion or
extension. During a flex/extend cue, the cued class is ``correct`` (once per
cue; latency = trigger time − onset) and the other class ``wrong`` (a false
trigger); during a rest cue or a gap any trigger is ``false``. A flex/extend
cue that ends without a correct trigger is ``missed``. A correct trigger
scores 10·(1 − ½ latency/h); false triggers and misses cost 5 each. Every
trigger (correct or not) starts the movement q_d = d·A(1 − cos ωτ) on both
joints (d = +1 flexion, −1 extension) unless one is running. The trial
outcome reported to the challenge-point law at the end of each cue is 1 −
½ latency/h for a correct cue, 0 for a missed or wrong one, and 1 (0 with a
false trigger) for a rest cue.

Exoskeleton: the two harmonic-drive joints (:class:`~levels.emg_trigger.joint.ExoArm`,
the subject's arm drawn from the seed) are simulated here, tracked by the
AFSMC or the PD controller (``controller``) in the exoskeleton's own control
loop: JOINT_HZ = 600 Hz, 5 steps inside each 120 Hz tick, each integrating 4
physics sub-steps (one compiled call per joint, ``HarmonicDriveJoint.control_loop``).
The torques of each tick's last step go to the device too (a real
exoskeleton) through the safety gate.

Adaptation channels: ``difficulty = (level,)`` in [0, 1] (the generic
challenge-point law drives it); ``assistance = (A rad, gain scale)``, read at
each movement's start, within [0.05, 0.6] rad and [0.5, 1.5].

Bad input (checked every 50 ms over the last 200 ms of each channel, so found
within 250 ms): a flat channel (spread below ``flat_counts``), a saturated one
(half its samples at |x| ≥ ``saturation_counts``), or a lost stream (no valid
sample for 200 ms): torques are zeroed, the movement is cancelled and the game
pauses with a message naming the channel; it resumes after 1 s of good signal
(an interrupted cue is dropped, not judged).
"""

from __future__ import annotations

import math
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from adaptation.emg.pipeline import (
    EmgPipeline,
    PipelineConfig,
    PipelineFileError,
    load_training_modules,
)
from adaptation.engine import Performance
from adaptation.state import AdaptState
from devices.base import Command, Sample, SampleBatch
from levels.base import Event, InputState, Level, StepResult
from levels.emg_trigger.config import CONTROL_HZ, EmgTriggerConfig
from levels.emg_trigger.controller import (
    AFSMC_GAINS,
    PD_GAINS,
    CosineTrajectory,
    JointController,
    make_controller,
)
from levels.emg_trigger.joint import JOINT_NAMES, ExoArm, SubjectArm
from levels.emg_trigger.kernels import ring_check

CLASS_NAMES = ("rest", "flex", "extend")
_F64 = np.dtype(np.float64)
#: the exoskeleton's joint control loop, Hz: JOINT_HZ / CONTROL_HZ controller steps a tick
JOINT_HZ = 600
JOINT_SUBSTEPS = 4  # 2.4 kHz physics: the stiffest drawn arm (1290 rad/s) keeps ω·dt < 0.6
FAULT_WINDOW_S = 0.2  # the span each channel check looks at, s
LOST_AFTER_S = 0.2  # no valid sample for this long: the stream is lost, s
RESUME_AFTER_S = 1.0  # good signal for this long ends a pause, s
CALIB_SETTLE_S = 0.5  # the first part of a calibration hold is not labelled, s
#: a window is active when its amplitude is at least this times the median rest window's
ACTIVE_RATIO = 2.5
#: a contraction prompt with fewer active windows than this share is prompted again
MIN_ACTIVE_SHARE = 0.5
MAX_REPEATS = 2  # times one calibration prompt is repeated before it is taken as it is
TRACE_S = 1.0  # EMG traces in the snapshot, s
TRACE_POINTS = 100
PLOT_S = 4.0  # tracking plot span, s
PLOT_EVERY = 4  # ticks between tracking plot points (30 Hz)
CORRECT_POINTS = 10.0
PENALTY = 5.0


def _amplitude(x: np.ndarray) -> float:
    """RMS (counts) of raw EMG rows (n, channels) about each channel's mean: the
    activation bar's value and the calibration's activity measure."""
    # np.sqrt(np.mean(np.square(x - x.mean(axis=0)))) without np.mean's Python layer:
    # the same reductions and divisions (mean is add.reduce / count), the same floats
    d = x - np.add.reduce(x, axis=0) / x.shape[0]
    return math.sqrt(float(np.add.reduce(np.square(d), axis=None)) / d.size)


class EmgTriggerLevel(Level):
    """The game (module docstring)."""

    name = "emg-trigger"
    wants_batches = True

    def __init__(self, config: EmgTriggerConfig, protocol: str = "training") -> None:
        self.config = config
        self.protocol = protocol
        # what calibration will train with is imported now, not mid-session
        load_training_modules(self._pipeline_config(8))
        self.reset(0)

    # ------------------------------------------------------------------ set-up
    def reset(self, seed: int | None = None) -> None:
        c = self.config
        self.rng = np.random.default_rng(seed)
        self.t = 0.0
        self.notice: str | None = None
        self.arm = ExoArm(
            SubjectArm.draw(self.rng), substeps=JOINT_SUBSTEPS, min_control_hz=JOINT_HZ
        )
        self.arm.reset()
        self._gain = math.nan
        self.controllers: tuple[JointController, ...] = ()  # a new session: nothing learnt
        self._build_controllers(1.0)
        self.traj = CosineTrajectory(c.amplitude, c.omega)
        self.pipeline: EmgPipeline | None = None
        self.trained = False
        self._load_model()
        self.phase = "calibration"
        if self.trained:
            self.phase = "calibration" if c.calibrate == "always" else "offer"
            if c.calibrate == "always":
                self.trained = False
        self._phase_t0 = 0.0
        self._calib_steps = self._prompts()
        self._calib_i = 0
        self._calib_X: list[np.ndarray] = []
        self._calib_y: list[int] = []
        self._calib_amp: list[float] = []  # each window's amplitude (counts RMS)
        self._calib_step: list[int] = []  # the calibration step each window came from
        self._repeats: dict[tuple[int, int], int] = {}
        self._stream_n = 0  # raw samples given to the decoder since its stream started
        # decoder stream
        self._buf: list[np.ndarray] = []  # EMG chunks (n, channels) not yet decoded
        self._buf_n = 0  # rows in them
        self._label = 0
        self._confidence = 0.0
        self._proba = [1.0, 0.0, 0.0]
        # fault detection
        self._ring: np.ndarray | None = None
        self._ring_i = 0
        self._ring_n = 0
        self._since_valid = 0.0
        self.paused = False
        self.fault: str | None = None
        self._good_s = 0.0
        # cues
        self._cue_order: list[int] = []
        self.cue: dict[str, Any] | None = None
        self.cue_id = 0
        self.cues_done = 0
        self.past_cues: deque = deque(maxlen=8)
        self._next_onset = 1.0
        self.outcome = ""
        self.outcome_id = 0
        self.outcome_latency = math.nan
        # counts
        self.triggers = 0
        self.correct = 0
        self.false_triggers = 0
        self.missed = 0
        self._score = 0.0
        self._latencies: list[float] = []
        self._confusion = np.zeros((3, 3), dtype=np.int64)
        # tracking error over the running movements: Σ(q − q_d)² and the control steps
        # counted, wrist then elbow (the joint loop adds to it)
        self._track_acc = np.zeros(4)
        self._u = (0.0, 0.0)
        self._qd = 0.0
        self._plot: deque = deque(maxlen=int(PLOT_S * CONTROL_HZ / PLOT_EVERY))
        self._tick = 0
        self._trace = np.zeros((0, 8))
        self._activation = 0.0
        self._done = False
        self._rate_span = 0.0
        self._rate_n = 0
        self._rate_checked = False
        self.rate_fault = False
        self.fault_cleared = True
        self._stream_t0 = 0.0
        self._adapt_assist = (float(c.amplitude), float(c.gain_scale))

    def _build_controllers(self, gain: float) -> None:
        """Controllers with their gains × ``gain``; existing ones are retuned in place,
        so a gain change keeps what the AFSMC has learnt."""
        if gain == self._gain:
            return
        self._gain = gain
        kind = self.config.controller
        existing = getattr(self, "controllers", ())
        keep = len(existing) == len(JOINT_NAMES) and all(c.name == kind for c in existing)
        ctrls = []
        for i, name in enumerate(JOINT_NAMES):
            if kind == "adaptive":
                base = {"lam": 20.0, "k": 20.0, **AFSMC_GAINS[name]}
                fields = {"k": base["k"] * gain}
            else:
                kp, kd = PD_GAINS[name]
                fields = {"kp": kp * gain, "kd": kd * gain}
            if keep:
                existing[i].retune(**fields)
                ctrls.append(existing[i])
            else:
                ctrls.append(make_controller(kind, name, **fields))
        self.controllers = tuple(ctrls)

    def _pipeline_config(self, n_channels: int) -> PipelineConfig:
        c = self.config
        return PipelineConfig(
            rate_hz=c.emg_rate,
            n_channels=n_channels,
            classifier=c.classifier,
            vote_n=c.vote_n,
            lowpass_hz=min(450.0, 0.45 * c.emg_rate),
            seed=0,
        )

    def _load_model(self) -> None:
        path = self.config.model_path
        if not path:
            return
        try:
            pipe = EmgPipeline.load(path)
        except PipelineFileError as exc:
            self.notice = f"{exc}; calibrating first"
            return
        if abs(pipe.config.rate_hz - self.config.emg_rate) > 1e-6:
            self.notice = (
                f"{path}: the decoder was trained at {pipe.config.rate_hz:g} Hz, the EMG is at "
                f"{self.config.emg_rate:g} Hz; calibrating first"
            )
            return
        self.pipeline = pipe
        self.trained = True

    # ------------------------------------------------------------------ inputs
    def human_effort(self, inputs: InputState, player: np.ndarray | None) -> np.ndarray:
        """Activations (flexor, extensor) in [0, 1]: the player's, else the gamepad
        triggers (LT flex, RT extend) or held keys (F / left: flex, E / right: extend)."""
        if player is not None:
            if type(player) is np.ndarray and player.shape == (2,) and player.dtype == _F64:
                p = player.tolist()  # the virtual player's pair, every tick
            else:
                p = np.asarray(player, dtype=float).reshape(-1)[:2].tolist()
            if len(p) == 2 and math.isfinite(p[0] + p[1]):
                return np.array([min(1.0, max(0.0, p[0])), min(1.0, max(0.0, p[1]))])
        keys = inputs.keys
        flex = max(inputs.axis("lt"), 0.7 if ("f" in keys or "left" in keys) else 0.0)
        ext = max(inputs.axis("rt"), 0.7 if ("e" in keys or "right" in keys) else 0.0)
        return np.clip(np.array([flex, ext], dtype=float), 0.0, 1.0)

    def observation(self) -> dict[str, Any]:
        target, hold = 0, 1.0
        if self.phase == "calibration" and self._calib_i < len(self._calib_steps):
            kind, cls, _ = self._calib_steps[self._calib_i]
            target = cls if kind == "hold" else 0
            hold = self.config.calib_hold_s
        elif self.phase == "game" and self.cue is not None and self.cue["active"]:
            target, hold = self.cue["cls"], self.cue["hold"]
        return {
            "phase": self.phase,
            "target": target,
            "cue_id": self.cue_id,
            "hold_s": hold,
            "outcome": self.outcome,
            "outcome_id": self.outcome_id,
            "outcome_latency_s": self.outcome_latency,
        }

    # ------------------------------------------------------------------ stepping
    def step(
        self, sample: Sample | None, inputs: InputState, adapt: AdaptState, dt: float
    ) -> StepResult:
        samples = (sample,) if sample is not None else ()
        return self.step_batch(SampleBatch(samples, sample), inputs, adapt, dt)

    def step_batch(
        self, batch: SampleBatch, inputs: InputState, adapt: AdaptState, dt: float
    ) -> StepResult:
        events: list[Event] = []
        self.t += dt
        self._tick += 1
        block = batch.block
        if block is not None:  # a source's block: its valid rows as one array
            valid = block.valid
            if block.in_order:  # every sample valid
                emg, times = block.emg, block.times
            else:
                emg, times = block.emg[valid], block.times[valid]
            chunk: np.ndarray | None = emg if emg.shape[0] else None
            first_t, last_t = (float(times[0]), float(times[-1])) if emg.shape[0] else (0.0, 0.0)
        else:
            good = [s for s in batch.samples if s.valid and s.emg is not None]
            rows = [s.emg for s in good]
            if rows and rows[0].size != rows[-1].size:  # a stream that changed its channels
                good = [s for s in good if s.emg.size == rows[-1].size]
                rows = [s.emg for s in good]
            chunk = np.array(rows) if rows else None
            first_t, last_t = (good[0].t, good[-1].t) if rows else (0.0, 0.0)
        if chunk is not None:
            self._since_valid = 0.0
            if not self._rate_checked:
                self._check_rate(first_t, last_t, chunk.shape[0], events)
            if self._buf and self._buf[-1].shape[1] != chunk.shape[1]:
                self._buf.clear()
                self._buf_n = 0
            self._buf.append(chunk)  # chunks until the next decoder step: one array per step
            self._buf_n += chunk.shape[0]
        else:
            self._since_valid += dt
        outcome: float | None = None
        if self.pipeline is None and chunk is not None:
            self.pipeline = EmgPipeline(self._pipeline_config(chunk.shape[1]))
            self._stream_t0 = self.t - dt
            self._stream_n = 0
        elif chunk is not None and chunk.shape[1] != self.pipeline.config.n_channels:
            self._fault(
                events,
                f"the stream has {chunk.shape[1]} EMG channels, the decoder "
                f"{self.pipeline.config.n_channels}: recalibrate",
            )
        step = self.pipeline.config.window[1] if self.pipeline is not None else 1
        if self._buf_n >= step:
            x = np.concatenate(self._buf) if len(self._buf) > 1 else self._buf[0]
            self._buf.clear()
            self._buf_n = 0
            self._check_signal(x, events)
            if not self.paused:
                outcome = self._decode(x, events, inputs)
        if self._since_valid > LOST_AFTER_S and not self.paused and self.t > LOST_AFTER_S:
            self._fault(events, f"EMG stream lost (no valid sample for {LOST_AFTER_S:g} s)")
        if self.paused:
            ok = chunk is not None and self.fault_cleared and not self.rate_fault
            self._good_s = self._good_s + dt if ok else 0.0
            if self._good_s >= RESUME_AFTER_S:
                self.paused = False
                self.fault = None
                self._next_onset = self.t + 1.0  # the next cue a second after the pause
                self._phase_t0 = self.t  # an interrupted calibration prompt starts again
                events.append(Event("resume", {"t": self.t}))
        if not self.paused:
            self._advance_phase(inputs, adapt, events)
            if self.phase == "game":
                o = self._advance_cues(adapt, events)
                outcome = o if o is not None else outcome
        self._control(adapt, dt)
        if self.phase == "game" and self.cues_done >= self.config.cues and not self._done:
            self._done = True
            events.append(Event("protocol_end", {"t": self.t}))
        q = self.arm.q
        outputs = {
            "q_wrist": q[0],
            "q_elbow": q[1],
            "q_d": self._qd,
            "u_wrist": self._u[0],
            "u_elbow": self._u[1],
            "label": float(self._label),
            "paused": float(self.paused),
        }
        perf = Performance(
            error=(q[0] - self._qd, q[1] - self._qd),
            trial_outcome=outcome,
            valid=not self.paused and (chunk is not None or self._since_valid < LOST_AFTER_S),
        )
        return StepResult(perf, tuple(events), outputs, self._done)

    # -- signal checks -----------------------------------------------------------
    def _check_signal(self, x: np.ndarray, events: list[Event]) -> None:
        """Flat and saturated channels over the last FAULT_WINDOW_S s (module docstring)."""
        n = max(2, int(round(FAULT_WINDOW_S * self.config.emg_rate)))
        ch = x.shape[1]
        if self._ring is None or self._ring.shape[1] != ch:
            self._ring = np.zeros((n, ch))
            self._ring_i = 0
            self._ring_n = 0
            self._spread = np.zeros(ch)
            self._saturated = np.zeros(ch)
        spread, sat = self._spread, self._saturated
        self._ring_i = ring_check(
            self._ring,
            self._ring_i,
            np.ascontiguousarray(x, dtype=np.float64),
            float(self.config.saturation_counts),
            spread,
            sat,
        )
        self._ring_n = min(n, self._ring_n + x.shape[0])
        self.fault_cleared = True
        if self._ring_n < n:
            return
        flat = np.flatnonzero(spread <= self.config.flat_counts)
        high = np.flatnonzero(sat >= 0.5)
        why = None
        if flat.size:
            why = f"EMG channel {int(flat[0]) + 1} is flat: check its electrode"
        elif high.size:
            why = f"EMG channel {int(high[0]) + 1} is saturated: check its electrode and gain"
        if why is not None:
            self.fault_cleared = False
            if not self.paused:
                self._fault(events, why)

    fault_cleared = True
    _rate_span = 0.0
    _rate_n = 0
    _rate_checked = False

    def _check_rate(self, t_first: float, t_last: float, n: int, events: list[Event]) -> None:
        """The stream's rate from the time stamps inside its batches, Σ(n − 1)/Σ span
        over batches of two or more samples (a source that hands one sample per tick
        says nothing about its rate); after 1 s of such spans it must be the decoder's
        ``emg_rate`` within 5 %, else the game pauses naming both."""
        span = t_last - t_first
        if self._rate_checked or n < 2 or not span > 0.0:
            return
        self._rate_n += n - 1
        self._rate_span += span
        if self._rate_span < 1.0:
            return
        self._rate_checked = True
        measured = self._rate_n / self._rate_span
        if abs(measured / self.config.emg_rate - 1.0) > 0.05:
            self._fault(
                events,
                f"the EMG stream runs at {measured:.0f} Hz, the game expects "
                f"{self.config.emg_rate:g} Hz: --set emg_rate={measured:.0f}",
            )
            self.rate_fault = True

    rate_fault = False

    def _fault(self, events: list[Event], why: str) -> None:
        self.paused = True
        self.fault = why
        self._good_s = 0.0
        self.fault_cleared = False
        self.traj = CosineTrajectory(self.traj.amplitude, self.traj.omega)  # cancel the movement
        self._u = (0.0, 0.0)
        if self.cue is not None and self.cue["active"]:
            self.cue = None  # a cue the fault interrupted is not judged (no unfair miss)
        events.append(Event("pause", {"t": self.t, "reason": why}))

    # -- decoding --------------------------------------------------------------
    def _decode(self, x: np.ndarray, events: list[Event], inputs: InputState) -> float | None:
        pipe = self.pipeline
        assert pipe is not None
        self._trace = np.vstack([self._trace, x])[-int(TRACE_S * self.config.emg_rate) :]
        self._activation = _amplitude(x)
        self._stream_n += x.shape[0]
        if not self.trained:
            feats, ends = pipe.stream_features(x)
            if self.phase == "calibration" and feats.shape[0]:
                self._collect(feats, ends)
            return None
        for d in pipe.process(x):
            self._confidence = d.confidence
            self._proba = [float(p) for p in d.proba]
            label = d.label
            if self.phase == "game" and self.cue is not None and self.cue["active"]:
                self._confusion[self.cue["cls"], label] += 1
            if label != self._label and label in (1, 2) and self.phase == "game":
                self._trigger(label, self.t, events)
            self._label = label
        return None

    def _collect(self, feats: np.ndarray, ends: np.ndarray) -> None:
        if self._calib_i >= len(self._calib_steps):
            return
        kind, cls, _ = self._calib_steps[self._calib_i]
        if kind != "hold":
            return
        rate = self.config.emg_rate
        start = self._phase_t0 + CALIB_SETTLE_S
        length = self.pipeline.config.window[0] if self.pipeline is not None else 1
        trace = self._trace
        for f, end in zip(feats, ends.tolist(), strict=True):
            t_end = self._sample_time(end, rate)
            if t_end >= start:
                stop = trace.shape[0] - (self._stream_n - end)  # the window's end in the trace
                rows = trace[max(0, stop - length) : max(0, stop)]
                self._calib_X.append(f)
                self._calib_y.append(cls)
                self._calib_amp.append(_amplitude(rows) if rows.shape[0] > 1 else math.nan)
                self._calib_step.append(self._calib_i)

    def _sample_time(self, end_index: int, rate: float) -> float:
        return self._stream_t0 + end_index / rate

    _stream_t0 = 0.0

    def _trigger(self, label: int, t: float, events: list[Event]) -> None:
        cue = self.cue
        active = cue is not None and cue["active"]
        if active and label == cue["cls"] and cue["status"] == "correct":
            return  # the cued class again in a cue already hit: neither scored nor false
        self.triggers += 1
        kind = "false"
        if cue is not None and cue["active"] and cue["cls"] in (1, 2):
            if label == cue["cls"] and cue["status"] == "pending":
                kind = "correct"
                latency = max(0.0, t - cue["onset"])
                cue["status"] = "correct"
                cue["latency"] = latency
                self.correct += 1
                self._latencies.append(latency)
                self._score += CORRECT_POINTS * (1.0 - 0.5 * min(1.0, latency / cue["hold"]))
            elif label != cue["cls"]:
                kind = "wrong"
        elif cue is not None and cue["active"]:
            cue["false"] = True
        if kind in ("false", "wrong"):
            self.false_triggers += 1
            self._score = max(0.0, self._score - PENALTY)  # a score never goes below 0
            if cue is not None and kind == "wrong":
                cue["wrong"] = True
        direction = 1 if label == 1 else -1
        started = False
        if not self.traj.active(self.t):
            self._start_movement(direction)
            started = True
        events.append(
            Event(
                "trigger",
                {"t": self.t, "class": CLASS_NAMES[label], "kind": kind, "movement": started},
            )
        )

    def _start_movement(self, direction: int) -> None:
        a = self._adapt_assist
        self.traj.amplitude = a[0]
        self._build_controllers(a[1])
        self.traj.start(direction, self.t)

    _adapt_assist = (0.35, 1.0)

    # -- phases -----------------------------------------------------------------
    def _advance_phase(self, inputs: InputState, adapt: AdaptState, events: list[Event]) -> None:
        c = self.config
        if self.phase == "offer":
            if "c" in inputs.keys or "y" in inputs.buttons:
                self.phase = "calibration"
                self.trained = False
                self.pipeline = None
                self._phase_t0 = self.t
                self.cue_id += 1
                events.append(Event("calibration_start", {"t": self.t, "asked": True}))
            elif self.t >= c.offer_s:
                self._begin_game(events)
        if self.phase != "calibration":
            return
        if self._calib_i >= len(self._calib_steps):
            return
        kind, cls, rep = self._calib_steps[self._calib_i]
        length = c.calib_countdown_s if kind == "countdown" else c.calib_hold_s
        if self.t - self._phase_t0 >= length:
            if kind == "hold" and cls in (1, 2):
                self._check_prompt(cls, rep, events)
            self._calib_i += 1
            self._phase_t0 = self.t
            self.cue_id += 1
            if self._calib_i >= len(self._calib_steps):
                self._finish_calibration(events)

    def _prompts(self) -> list[tuple[str, int, int]]:
        """The calibration's (kind, class, rep) steps: per rep rest, flex, extend, each a
        countdown then a hold."""
        return [
            (kind, cls, rep)
            for rep in range(1, self.config.calib_reps + 1)
            for cls in (0, 1, 2)
            for kind in ("countdown", "hold")
        ]

    def _active_level(self) -> float:
        """The amplitude (counts RMS) from which a window counts as a contraction:
        ACTIVE_RATIO × the median rest window's (NaN before any rest window)."""
        rest = [a for a, y in zip(self._calib_amp, self._calib_y, strict=True) if y == 0]
        rest = [a for a in rest if math.isfinite(a)]
        return ACTIVE_RATIO * float(np.median(rest)) if rest else math.nan

    def _check_prompt(self, cls: int, rep: int, events: list[Event]) -> None:
        """After a flex/extend hold: too few active windows (the subject did not
        contract, or barely) and the prompt comes again, at most MAX_REPEATS times."""
        if self.notice is not None and self.notice == self._repeat_notice:
            self.notice = None  # the prompt it asked again for is done
        level = self._active_level()
        if not math.isfinite(level):
            return
        amps = [
            a
            for a, k in zip(self._calib_amp, self._calib_step, strict=True)
            if k == self._calib_i and math.isfinite(a)
        ]
        active = sum(a >= level for a in amps)
        if amps and active >= MIN_ACTIVE_SHARE * len(amps):
            return
        done = self._repeats.get((cls, rep), 0)
        if done >= MAX_REPEATS:
            return
        self._repeats[(cls, rep)] = done + 1
        at = self._calib_i + 1
        self._calib_steps[at:at] = [("countdown", cls, rep), ("hold", cls, rep)]
        self.notice = self._repeat_notice = f"no {CLASS_NAMES[cls]} seen in rep {rep}: once more"
        events.append(
            Event(
                "calibration_repeat",
                {"t": self.t, "class": CLASS_NAMES[cls], "rep": rep, "active": active},
            )
        )

    _repeat_notice: str | None = None

    def _calibration_windows(self, events: list[Event]) -> tuple[np.ndarray, np.ndarray]:
        """The windows to train on: rest windows below the active level (no twitches),
        flex/extend windows at or above it (no missed starts), then without a flex or
        extend prompt whose windows look like the other class (the wrong muscle:
        nearer the other class's mean than the mean of its own class's other prompts,
        in standardised features)."""
        X = np.vstack(self._calib_X)
        y = np.asarray(self._calib_y, dtype=np.int64)
        amp = np.asarray(self._calib_amp)
        step = np.asarray(self._calib_step)
        level = self._active_level()
        if math.isfinite(level):
            known = np.isfinite(amp)
            active = known & (amp >= level)
            keep = ~known | np.where(y == 0, ~active, active)
            X, y, step = X[keep], y[keep], step[keep]
        z = (X - X.mean(axis=0)) / np.where(X.std(axis=0) > 1e-12, X.std(axis=0), 1.0)
        drop = np.zeros(y.size, dtype=bool)
        for cls in (1, 2):
            for k in np.unique(step[y == cls]).tolist():
                mine = step == k
                same, other = (y == cls) & ~mine, y == 3 - cls
                if not same.any() or not other.any():
                    continue
                m = z[mine].mean(axis=0)
                if np.linalg.norm(m - z[other].mean(axis=0)) < np.linalg.norm(
                    m - z[same].mean(axis=0)
                ):
                    drop |= mine
                    events.append(
                        Event(
                            "calibration_prompt_dropped", {"t": self.t, "class": CLASS_NAMES[cls]}
                        )
                    )
        return X[~drop], y[~drop]

    def _finish_calibration(self, events: list[Event]) -> None:
        pipe = self.pipeline
        X, y = self._calibration_windows(events) if self._calib_y else (None, None)
        if pipe is None or X is None or y is None or len(set(y.tolist())) < 3:
            self.notice = "calibration recorded too little of every class; calibrating again"
            self._calib_i = 0
            self._calib_steps, self._repeats = self._prompts(), {}
            self._calib_X, self._calib_y, self._calib_amp, self._calib_step = [], [], [], []
            events.append(Event("calibration_retry", {"t": self.t}))
            return
        pipe.fit_features(X, y)
        if self.notice is not None and self.notice == self._repeat_notice:
            self.notice = None
        self.trained = True
        self._label = 0
        events.append(Event("calibration_end", {"t": self.t, "windows": int(y.size)}))
        out = self.config.model_out
        if out:
            try:
                Path(out).parent.mkdir(parents=True, exist_ok=True)
                pipe.save(out)
            except OSError as exc:
                self.notice = f"{out}: the decoder could not be saved ({exc.strerror or exc})"
        # the fitted pipeline restarts its stream: keep the last window's samples in it
        self._begin_game(events)

    def _begin_game(self, events: list[Event]) -> None:
        self.phase = "game"
        self._next_onset = self.t + 1.0
        events.append(Event("run_start", {"t": self.t}))

    def _advance_cues(self, adapt: AdaptState, events: list[Event]) -> float | None:
        outcome = None
        cue = self.cue
        if cue is not None and cue["active"] and self.t >= cue["onset"] + cue["hold"]:
            cue["active"] = False
            outcome = self._judge(cue, events)
        idle = cue is None or not cue["active"]
        if idle and self.t >= self._next_onset and self.cues_done < self.config.cues:
            self._new_cue(adapt)
        return outcome

    def _new_cue(self, adapt: AdaptState) -> None:
        c = self.config
        if not self._cue_order:
            block = [0, 1, 2]
            self.rng.shuffle(block)
            self._cue_order = [int(b) for b in block]
        cls = self._cue_order.pop(0)
        level = float(adapt.difficulty[0]) if adapt.difficulty else 0.0
        level = min(1.0, max(0.0, level)) if math.isfinite(level) else 0.0
        hold = c.hold_easy_s + (c.hold_hard_s - c.hold_easy_s) * level
        gap = c.gap_easy_s + (c.gap_hard_s - c.gap_easy_s) * level
        self.cue_id += 1
        self.cue = {
            "id": self.cue_id,
            "cls": cls,
            "onset": self.t,
            "hold": hold,
            "active": True,
            "status": "pending",
            "latency": math.nan,
            "false": False,
            "wrong": False,
        }
        self._next_onset = self.t + hold + gap

    def _judge(self, cue: dict[str, Any], events: list[Event]) -> float:
        self.cues_done += 1
        if cue["cls"] == 0:
            kind = "false" if cue["false"] else "correct"
            value = 0.0 if cue["false"] else 1.0
        elif cue["status"] == "correct":
            kind = "correct"
            value = 1.0 - 0.5 * min(1.0, cue["latency"] / cue["hold"])
        else:
            kind = "wrong" if cue["wrong"] else "missed"
            if kind == "missed":
                self.missed += 1
                self._score = max(0.0, self._score - PENALTY)
            value = 0.0
        cue["status"] = kind
        self.outcome = kind
        self.outcome_id += 1
        self.outcome_latency = cue["latency"]
        self.past_cues.append(
            {"cls": cue["cls"], "onset": cue["onset"], "hold": cue["hold"], "status": kind}
        )
        events.append(
            Event(
                "trial_end",
                {
                    "cue": CLASS_NAMES[cue["cls"]],
                    "outcome": kind,
                    "latency_s": cue["latency"],
                    "t": self.t,
                },
            )
        )
        return value

    # -- the exoskeleton -------------------------------------------------------
    def _control(self, adapt: AdaptState, dt: float) -> None:
        a = adapt.assistance
        if len(a) >= 2 and math.isfinite(a[0]) and math.isfinite(a[1]):
            self._adapt_assist = (min(0.6, max(0.05, float(a[0]))), min(1.5, max(0.5, float(a[1]))))
        # the exoskeleton's own joint loop: JOINT_HZ control steps over this tick, each
        # integrating JOINT_SUBSTEPS physics sub-steps (a caller's longer tick: more steps)
        arm, traj = self.arm, self.traj
        n = max(1, math.ceil(dt * JOINT_HZ - 1e-9))
        h = dt / n
        q = arm.q
        self._qd = traj.sample(self.t)[0]
        if self._tick % PLOT_EVERY == 0:
            self._plot.append((self.t, self._qd, q[0], q[1]))
        params = traj.params()
        acc = self._track_acc
        (wrist, elbow), (j_wrist, j_elbow) = self.controllers, arm.joints
        u0 = j_wrist.control_loop(wrist, n, h, self.t, params, acc[:2], off=self.paused)
        u1 = j_elbow.control_loop(elbow, n, h, self.t, params, acc[2:], off=self.paused)
        traj.sample(self.t + (n - 1) * h)  # the movement's own end, as the loop saw it
        self._u = (u0, u1)

    def device_command(self) -> Command:
        if self.paused:
            return Command.safe()
        return Command(force=np.array(self._u, dtype=float))

    # ------------------------------------------------------------------ read-outs
    def _prompt(self) -> tuple[str, float]:
        c = self.config
        if self.paused:
            return f"Paused: {self.fault}", 0.0
        if self.phase == "offer":
            return "Decoder loaded. Press C (gamepad Y) to recalibrate", max(
                0.0, c.offer_s - self.t
            )
        if self.phase == "calibration" and self._calib_i < len(self._calib_steps):
            kind, cls, rep = self._calib_steps[self._calib_i]
            length = c.calib_countdown_s if kind == "countdown" else c.calib_hold_s
            left = max(0.0, length - (self.t - self._phase_t0))
            verb = "get ready to" if kind == "countdown" else "now"
            return (
                f"{verb} {CLASS_NAMES[cls]} — rep {rep} of {c.calib_reps}",
                left,
            )
        if self.phase == "game" and self.cue is not None and self.cue["active"]:
            left = self.cue["onset"] + self.cue["hold"] - self.t
            return CLASS_NAMES[self.cue["cls"]], max(0.0, left)
        return "", 0.0

    def snapshot(self) -> dict[str, Any]:
        prompt, left = self._prompt()
        q = self.arm.q
        cue = self.cue
        trace = self._trace
        step = max(1, trace.shape[0] // TRACE_POINTS)
        return {
            "t": self.t,
            "phase": self.phase,
            "prompt": prompt,
            "countdown_s": left,
            "activation": self._activation,
            "paused": self.paused,
            "fault": self.fault,
            "notice": self.notice,
            "q": list(q),
            "q_d": self._qd,
            "cue": None
            if cue is None
            else {
                "cls": cue["cls"],
                "onset": cue["onset"],
                "hold": cue["hold"],
                "active": cue["active"],
                "status": cue["status"],
            },
            "next_onset": self._next_onset,
            "past_cues": list(self.past_cues),
            "label": self._label,
            "confidence": self._confidence,
            "score": self._score,
            "counts": {
                "correct": self.correct,
                "false_triggers": self.false_triggers,
                "missed": self.missed,
                "cues": self.cues_done,
                "of": self.config.cues,
            },
            "therapist": {
                "emg": trace[::step].T.tolist() if trace.size else [],
                "proba": list(self._proba),
                "plot": [list(p) for p in self._plot],
                "controller": self.config.controller,
                "u": list(self._u),
            },
        }

    def _balanced_accuracy(self) -> float:
        m = self._confusion
        rec = [m[i, i] / m[i].sum() for i in range(3) if m[i].sum() > 0]
        return float(np.mean(rec)) if rec else math.nan

    def metrics(self) -> dict[str, Any]:
        acc = self._track_acc.tolist()
        rmse = {
            name: (math.sqrt(acc[2 * i] / acc[2 * i + 1]) if acc[2 * i + 1] else math.nan)
            for i, name in enumerate(JOINT_NAMES)
        }
        lat = self._latencies
        return {
            "triggers": self.triggers,
            "correct": self.correct,
            "false_triggers": self.false_triggers,
            "missed": self.missed,
            "cues": self.cues_done,
            "balanced_accuracy": self._balanced_accuracy(),
            "decision_latency_ms": float(np.median(lat) * 1000.0) if lat else math.nan,
            "tracking_rmse_rad": rmse,
            "controller": self.config.controller,
            "calibrated": self.trained,
            "score": self._score,
        }

    @property
    def score(self) -> float:
        return float(self._score)
