"""Emg-trigger game benchmarks (targets, not timed tests). Run::

    python bench/emg_trigger.py [--seconds S] [--frames N] [--seed K]

Prints each figure beside a baseline measured in the same run:

- real-time factor of a headless session with the virtual player (calibration
  then cues; target ≥ 60×), beside the joints + AFSMC alone as the joint bench
  ran them before the game (600 Hz, 4 sub-steps) and the game's own parts
  (the level with its joints and controller, the simulated EMG device);
- frame time at 1280×720 (the ticks of one 60 Hz frame, the snapshot and the
  view's draw), median and p99 (target p99 ≤ 8 ms), beside a frame that only
  clears the screen;
- the decoder's cost per 50 ms step (8 channels, default pipeline) at
  200 Hz and 1200 Hz: ``EmgPipeline.process`` (target ≤ 40 µs at 1200 Hz) and
  ``stream_features`` (calibration), beside the same step done by the numpy
  and scipy reference (``sosfilt``, concatenated windows, the numpy feature
  functions, the same classifier);
- onset-to-trigger latency with the vote (target ≤ 150 ms): a trained
  decoder, the activation stepped from rest to a held flexion or extension
  (60 % of full) at known times; the time to the trigger event, median and
  p90, beside the same without a vote (vote_n = 1) and the vote's nominal
  added latency.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import argparse  # noqa: E402
import gc  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from adaptation.emg import features as emg_features  # noqa: E402
from adaptation.emg.pipeline import EmgPipeline, PipelineConfig  # noqa: E402
from adaptation.emg.windows import sliding_windows  # noqa: E402
from adaptation.state import AdaptState  # noqa: E402
from devices.base import SampleBatch  # noqa: E402
from game.runtime.build import headless_session  # noqa: E402
from levels.base import NO_INPUT  # noqa: E402
from levels.emg_trigger.config import CONTROL_HZ, EmgTriggerConfig  # noqa: E402
from levels.emg_trigger.controller import make_controller  # noqa: E402
from levels.emg_trigger.device import EmgSimDevice  # noqa: E402
from levels.emg_trigger.joint import ExoArm  # noqa: E402
from levels.emg_trigger.model import JOINT_HZ, JOINT_SUBSTEPS, EmgTriggerLevel  # noqa: E402
from levels.emg_trigger.player import VirtualEmgPlayer  # noqa: E402

DT = 1.0 / CONTROL_HZ
FAST = dict(calib_reps=3, calib_hold_s=3.0, calib_countdown_s=1.0)


def _adapt(cfg: EmgTriggerConfig) -> AdaptState:
    return AdaptState((0.0,), (), (cfg.amplitude, cfg.gain_scale), ())


def realtime(seconds: float, seed: int) -> None:
    session = headless_session("emg-trigger", seed=seed, player={}, seconds=seconds)
    t0 = time.perf_counter()
    session.run(seconds)
    wall = time.perf_counter() - t0
    # baseline: the two joints + AFSMC as the joint bench ran them (600 Hz, 4 sub-steps)
    arm = ExoArm()
    ctrls = [make_controller("adaptive", n) for n in ("wrist", "elbow")]
    n = int(min(seconds, 20.0) * 600)
    t1 = time.perf_counter()
    for k in range(n):
        qd = 0.3 * (1.0 - np.cos(k / 600.0))
        q, dq = arm.q, arm.dq
        u = [c.command(q[i], dq[i], qd, 0.0, 0.0, 1 / 600) for i, c in enumerate(ctrls)]
        arm.step(u, 1 / 600)
    base = (time.perf_counter() - t1) / (n / 600.0)
    # the game's parts
    cfg = EmgTriggerConfig()
    dev = EmgSimDevice(cfg.emg_rate, seed=seed)
    dev.open()
    m = int(min(seconds, 20.0) * CONTROL_HZ)
    t2 = time.perf_counter()
    for _ in range(m):
        dev.drive(np.array([0.3, 0.0]))
        dev.advance(DT)
        dev.read_batch()
    dev_cost = (time.perf_counter() - t2) / (m * DT)
    level = EmgTriggerLevel(cfg)
    adapt = _adapt(cfg)
    t3 = time.perf_counter()
    for _ in range(m):
        level._control(adapt, DT)
    ctl_cost = (time.perf_counter() - t3) / (m * DT)
    print(
        f"headless session ({seconds:g} s, virtual player): {seconds / wall:6.1f}x real time "
        f"({wall / seconds * 1e3:.1f} ms per session second; target >= 60x)"
    )
    print(f"  baseline, joints + AFSMC at 600 Hz x 4 (before the game): {1e3 * base:.1f} ms/s")
    inner = JOINT_HZ // CONTROL_HZ
    print(
        f"  the game's joints + controller ({CONTROL_HZ} Hz ticks of {inner} steps at "
        f"{JOINT_HZ} Hz x {JOINT_SUBSTEPS}): {1e3 * ctl_cost:.1f} ms/s"
    )
    print(f"  the simulated EMG device at {cfg.emg_rate:g} Hz: {1e3 * dev_cost:.1f} ms/s")


def frames(n_frames: int, seed: int) -> None:
    import pygame

    pygame.display.init()
    surface = pygame.Surface((1280, 720))
    session = headless_session("emg-trigger", seed=seed, player={}, seconds=3600.0)
    from levels.base import get

    spec = get("emg-trigger")
    view = spec.make_view(spec.default_config())
    per_frame = CONTROL_HZ // 60
    for _ in range(60 * 20):  # past the first calibration prompts
        for _ in range(per_frame):
            session.tick()
    gc.collect()
    gc.freeze()
    times, blank, draws = [], [], []
    for _ in range(n_frames):
        t0 = time.perf_counter()
        for _ in range(per_frame):
            session.tick()
        td = time.perf_counter()
        view.draw(surface, session.level.snapshot(), 1.0)
        t_end = time.perf_counter()
        times.append(t_end - t0)
        draws.append(t_end - td)
        t1 = time.perf_counter()
        surface.fill((0, 0, 0))
        blank.append(time.perf_counter() - t1)
    gc.unfreeze()
    a, b = np.array(times) * 1e3, np.array(blank) * 1e3
    print(
        f"frame ({per_frame} ticks + snapshot + draw, 1280x720): median {np.median(a):.2f} ms, "
        f"p99 {np.percentile(a, 99):.2f} ms (target <= 8 ms); clear-only frame: median "
        f"{np.median(b):.3f} ms, p99 {np.percentile(b, 99):.3f} ms"
    )
    d = np.array(draws) * 1e3
    print(
        f"  of which snapshot + draw: median {np.median(d):.2f} ms, "
        f"p99 {np.percentile(d, 99):.2f} ms"
    )


class _ReferenceDecoder:
    """One streaming step as numpy and scipy do it: the baseline of :func:`decoder`."""

    def __init__(self, pipe: EmgPipeline) -> None:
        from scipy import signal

        self.pipe, self.sosfilt = pipe, signal.sosfilt
        self.sos = pipe._filter.sos
        self.zi: np.ndarray | None = None
        self.buf = np.empty((0, pipe.config.n_channels))
        self.length, self.step = pipe.config.window
        self.fc = pipe.config.feature_config()

    def features(self, x: np.ndarray) -> np.ndarray:
        if self.zi is None:
            self.zi = self.pipe._filter._zi_unit[:, :, None] * x[0][None, None, :]
        y, self.zi = self.sosfilt(self.sos, x, axis=0, zi=self.zi)
        buf = np.concatenate([self.buf, y])
        n = (buf.shape[0] - self.length) // self.step + 1 if buf.shape[0] >= self.length else 0
        w = np.ascontiguousarray(sliding_windows(buf, self.length, self.step)[:n])
        self.buf = buf[n * self.step :].copy()
        F, fc = emg_features, self.fc
        blocks = {
            "logmav": lambda: np.log(F.mav(w) + F.LOG_FLOOR),
            "logwl": lambda: np.log(F.waveform_length(w) / (w.shape[1] - 1) + F.LOG_FLOOR),
            "zc": lambda: F.zero_crossings(w, fc.zc_threshold),
            "ssc": lambda: F.slope_sign_changes(w, fc.ssc_threshold),
        }
        return np.concatenate([blocks[name]() for name in fc.names], axis=1)

    def decide(self, x: np.ndarray) -> list[int]:
        feats = self.features(x)
        return [int(p.argmax()) for p in self.pipe.predict_proba_features(feats)]


def _per_call_us(fn, batches: np.ndarray) -> float:
    gc.collect()
    times = []
    for b in batches:
        t0 = time.perf_counter()
        fn(b)
        times.append(time.perf_counter() - t0)
    return float(np.median(times[20:]) * 1e6)


def decoder(seed: int, steps: int = 1500) -> None:
    rng = np.random.default_rng(seed)
    pattern = np.array([[2.0] * 8, [2.0] * 4 + [30.0] * 4, [30.0] * 4 + [2.0] * 4])
    for rate in (200.0, 1200.0):
        cfg = PipelineConfig(rate_hz=rate)
        assert cfg.feature_set == "loghudgins", "the reference below spells out loghudgins"
        n = int(2 * rate)
        train = [
            (rng.normal(size=(n, 8)) * pattern[c] * 20, np.full(n, c)) for c in (0, 1, 0, 2, 1, 2)
        ]
        pipe = EmgPipeline(cfg).fit(train)
        step = cfg.window[1]
        batches = rng.normal(size=(steps, step, 8)) * 40
        pipe.reset_stream()
        t_process = _per_call_us(pipe.process, batches)
        pipe.reset_stream()
        t_features = _per_call_us(pipe.stream_features, batches)
        ref = _ReferenceDecoder(pipe)
        t_ref = _per_call_us(ref.decide, batches)
        ref = _ReferenceDecoder(pipe)
        t_ref_f = _per_call_us(ref.features, batches)
        print(
            f"decoder, one {step}-sample step at {rate:g} Hz (8 ch, {cfg.feature_set}, LDA): "
            f"process {t_process:.1f} us ({t_ref / t_process:.1f}x faster than numpy/scipy "
            f"{t_ref:.1f} us), stream_features {t_features:.1f} us ({t_ref_f / t_features:.1f}x "
            f"vs {t_ref_f:.1f} us)" + ("; target <= 40 us" if rate == 1200.0 else "")
        )


def _trained(cfg: EmgTriggerConfig, seed: int):
    level = EmgTriggerLevel(cfg)
    level.reset(seed)
    dev = EmgSimDevice(cfg.emg_rate, seed=seed)
    dev.open()
    player = VirtualEmgPlayer(skill=1.0)
    player.reset(np.random.default_rng(seed))
    adapt = _adapt(cfg)
    while level.phase != "game":
        effort = level.human_effort(NO_INPUT, player.act(level.observation(), DT))
        dev.drive(effort)
        dev.advance(DT)
        s = tuple(dev.read_batch())
        level.step_batch(SampleBatch(s, s[-1] if s else None), NO_INPUT, adapt, DT)
    return level, dev, adapt


def latency(seed: int, onsets: int) -> None:
    for vote_n in (3, 1):
        cfg = EmgTriggerConfig(**FAST, vote_n=vote_n, cues=10_000)
        level, dev, adapt = _trained(cfg, seed)
        rng = np.random.default_rng(seed)
        lat = []
        for i in range(onsets):
            cls = 1 + (i % 2)
            rest = int((3.5 + rng.uniform(0.0, 1.0)) * CONTROL_HZ)
            hold = int(1.5 * CONTROL_HZ)
            onset_t = None
            for k in range(rest + hold):
                act = np.zeros(2)
                if k >= rest:
                    act[cls - 1] = 0.6
                    if onset_t is None:
                        onset_t = level.t  # the activation acts from this tick's samples on
                dev.drive(act)
                dev.advance(DT)
                s = tuple(dev.read_batch())
                res = level.step_batch(SampleBatch(s, s[-1] if s else None), NO_INPUT, adapt, DT)
                for e in res.events:
                    if e.kind == "trigger" and onset_t is not None and len(lat) == i:
                        lat.append(e.data["t"] - onset_t)
            if len(lat) == i:
                lat.append(np.nan)
        arr = np.array(lat) * 1e3
        nominal = level.pipeline.vote_latency_s() * 1e3 if level.pipeline else float("nan")
        ok = np.isfinite(arr)
        print(
            f"onset-to-trigger, vote_n={vote_n}: median {np.nanmedian(arr):.0f} ms, p90 "
            f"{np.nanpercentile(arr, 90):.0f} ms over {ok.sum()}/{arr.size} onsets "
            f"(vote's nominal added latency {nominal:.0f} ms; target <= 150 ms with the vote)"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=120.0)
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--onsets", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    print("emg-trigger benchmarks (figures under load when the machine is shared)")
    decoder(args.seed)
    realtime(args.seconds, args.seed)
    frames(args.frames, args.seed)
    latency(args.seed, args.onsets)


if __name__ == "__main__":
    main()
