"""Mirror-square benchmarks (targets, not timed tests). Run::

    python bench/mirror_square.py [--seconds S] [--seeds N] [--delay-seconds S]
        [--study all|delays|decay] [--profile force|stroke|both]

Prints, each beside a baseline measured in the same run (an empty Python
loop of the same tick count, so figures compare across machines):

- µs (process CPU time) per tick of model + device + players (the level's own share), and of
  the whole lean loop (plus safety wrapper and adaptation engine);
- the real-time factor of a full ``game.runtime.session`` headless run (recording
  to a temporary store); target ≥ 60×;
- the cost of one damping decision (features, normalization, BLS step,
  interpolation) per 1 s window; target ≤ 1 ms;
- view frame time percentiles at 1280×720; target p99 ≤ 8 ms;
- how often the decay (eq. 4.4) fires once the sides match;
- adjustment delay and damping settling time of BLS vs fixed-step (at
  Δk′ = 0.0005, 0.001, 0.002) on the same virtual pairs (several seeds), for
  the weakness-only impaired player and the stroke profile (spasticity,
  noisy direction, slowness of its own).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

# the project root first: bench/adaptation.py must not shadow the adaptation package
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from devices.base import unwrap  # noqa: E402
from game.runtime.build import headless_session, run_session  # noqa: E402
from levels.base import NO_INPUT  # noqa: E402
from levels.mirror_square.config import MirrorSquareConfig  # noqa: E402

HZ = 240


#: CPU time of this process: on a shared 2-core machine less disturbed than wall time
CLOCK = time.process_time


def baseline_us(n: int) -> float:
    n *= 20  # the empty loop is short: run it longer for a stable figure
    t0 = CLOCK()
    acc = 0.0
    for k in range(n):
        acc += k * 1e-9
    return (CLOCK() - t0) / n * 1e6


def level_tick_us(seconds: float, condition: str = "bls") -> float:
    """Model + device + players only (no safety wrapper, no engine)."""
    cfg = MirrorSquareConfig(condition=condition, duration_s=seconds + 5)
    session = headless_session("mirror-square", cfg, player={}, seed=1)
    level, sim, state = session.level, unwrap(session.device), session.engine.state
    player = session.player
    dt = 1.0 / HZ
    n = round(seconds * HZ)
    obs, act, effort, step, dcmd = (
        level.observation,
        player.act,
        level.human_effort,
        level.step,
        level.device_command,
    )
    drive, advance, read, command = sim.drive, sim.advance, sim.read, sim.command
    t0 = CLOCK()
    for _ in range(n):
        drive(effort(NO_INPUT, act(obs(), dt)))
        advance(dt)
        step(read(), NO_INPUT, state, dt)
        command(dcmd())
    return (CLOCK() - t0) / n * 1e6


def lean_tick_us(seconds: float, condition: str = "bls") -> float:
    """The one Session, unrecorded (safety wrapper, engine, session bookkeeping)."""
    cfg = MirrorSquareConfig(condition=condition, duration_s=seconds)
    session = headless_session("mirror-square", cfg, player={}, seed=1)
    t0 = CLOCK()
    run_session(session)
    return (CLOCK() - t0) / session.ticks * 1e6


def session_realtime(seconds: float, condition: str = "bls") -> tuple[float, float]:
    from game.runtime.build import run_headless
    from game.runtime.options import SessionOptions

    with tempfile.TemporaryDirectory() as tmp:
        summary = run_headless(
            SessionOptions(
                game="mirror-square",
                seed=1,
                seconds=seconds,
                db=Path(tmp) / "bench.db",
                player="virtual",
                overrides={"condition": condition},
            )
        )
    return float(summary["realtime_factor"]), summary["wall_s"] / summary["samples"] * 1e6


def decision_ms(repeat: int = 200) -> float:
    from adaptation.damping import DampingLaw
    from levels.mirror_square.bundle import resolve_model
    from levels.mirror_square.laws import damping_params

    bundle, _ = resolve_model("")
    law = DampingLaw(damping_params(MirrorSquareConfig(), "bls"), bundle.model, bundle.normalizer)
    rng = np.random.default_rng(0)
    sh = (150 + 50 * rng.standard_normal(HZ)).tolist()
    si = (120 + 60 * rng.standard_normal(HZ)).tolist()
    law.decide(sh, si, 0.008, HZ)
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        law.decide(sh, si, 0.008, HZ)
        runs.append(time.perf_counter() - t0)
    return statistics.median(runs) * 1e3


def frame_ms(frames: int = 600) -> tuple[float, float]:
    import pygame

    from levels.mirror_square.view import MirrorSquareView

    pygame.display.init()
    pygame.font.init()
    surface = pygame.Surface((1280, 720))
    cfg = MirrorSquareConfig(condition="bls", duration_s=frames / 60 + 2)
    session = headless_session("mirror-square", cfg, player={}, seed=1)
    level, sim, state = session.level, unwrap(session.device), session.engine.state
    player = session.player
    view = MirrorSquareView(cfg)
    dt = 1.0 / HZ
    times = []
    for _ in range(frames):
        for _ in range(HZ // 60):
            sim.drive(level.human_effort(NO_INPUT, player.act(level.observation(), dt)))
            sim.advance(dt)
            level.step(sim.read(), NO_INPUT, state, dt)
        t0 = time.perf_counter()
        view.draw(surface, level.snapshot(), 1.0)
        times.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(times)), float(np.percentile(times, 99))


class _Trial:
    """A finished headless session's raw level metrics (NaN stays NaN)."""

    def __init__(self, metrics: dict) -> None:
        self.metrics = metrics


def run_trial(cfg, *, player: dict, seed: int, laws=None) -> _Trial:
    """One mirror-square session through the one Session (game.runtime.session)."""
    session = headless_session("mirror-square", cfg, player=player, seed=seed, laws=laws)
    run_session(session)
    return _Trial(session.level.metrics())


def _trial(cond: str, imp: str, seed: int, seconds: float, profile: str, **cfg_kw):
    """One trial with the condition's laws built here, so their history can be read."""
    from levels.mirror_square.laws import make_laws

    cfg = MirrorSquareConfig(condition=cond, duration_s=seconds, **cfg_kw)
    laws = make_laws(cfg, "training", np.random.default_rng(0))
    trial = run_trial(
        cfg,
        player={"impairment": imp, "profile": profile, "learning": "off"},
        seed=100 + seed,
        laws=laws,
    )
    hist = list(laws["damping"].history) if "damping" in laws else []
    return trial.metrics, hist


def _delay_cell(d: list) -> str:
    got = [x for x in d if x is not None and np.isfinite(x)]
    if not got:
        return "  none measurable    "
    return f"{np.median(got):5.1f} s [{min(got):3.0f}..{max(got):3.0f}]"


def delays(
    seconds: float,
    seeds: int,
    profile: str = "force",
    impairments: tuple[str, ...] = ("0.5", "0.6", "0.7"),
    fixed_steps: tuple[float, ...] = (0.0005, 0.001, 0.002),
) -> None:
    """Adjustment delay per condition: median and range over the seeds whose L dropped
    measurably (fixed-step over a Δk′ sweep)."""
    print(f"  player profile {profile!r}, {seconds:g} s trials, seeds 100..{99 + seeds}")
    conds = [("unassisted", {})]
    conds += [(f"fixed-step {fs:g}", {"fixed_step": fs}) for fs in fixed_steps]
    conds += [("bls", {})]
    for imp in impairments:
        for label, kw in conds:
            cond = label.split()[0]
            d, s, L, dec = [], [], [], []
            for seed in range(seeds):
                m, hist = _trial(cond, imp, seed, seconds, profile, **kw)
                d.append(m["adjustment_delay_s"])
                s.append(m["damping_settle_s"])
                L.append(m["dissimilarity_mean"])
                dec.extend(bool(h.get("decayed")) for h in hist if "decayed" in h)
            n_drop = sum(x is not None and np.isfinite(x) for x in d)
            decay = f"{np.mean(dec) * 100:4.1f} %" if dec else "   –  "
            print(
                f"  impairment {imp} {label:18s} dissimilarity {np.mean(L):6.2f}  "
                f"delay {_delay_cell(d)}, {n_drop}/{seeds} with a drop  "
                f"damping settles {np.median(s):5.1f} s  decay fired {decay}"
            )


def decay_trace(seconds: float) -> None:
    """Eq. 4.4 in play: how often the decay fires once the sides match (a mirrored pair
    with impairment 0 at the healthy damping) and when they do not (impairment 0.6)."""
    for imp in ("0.0", "0.6"):
        for cond in ("fixed-step", "bls"):
            _, hist = _trial(cond, imp, 0, seconds, "force")
            got = [h for h in hist if "decayed" in h]
            L = np.array([h["dissimilarity"] for h in got])
            fired = np.array([h["decayed"] for h in got])
            print(
                f"  impairment {imp} {cond:10s}: {len(got)} windows, L median {np.median(L):.2f} "
                f"[p10 {np.percentile(L, 10):.2f}], decay fired in {fired.mean() * 100:.0f} % "
                f"(L_th = {MirrorSquareConfig().threshold:g})"
            )


def update_vs_refit(seconds: float, seeds: int) -> None:
    """A subject's model updated with a second sweep by partial_fit (U) against
    refitted from scratch on both sweeps (R). Sweep 1 at impairment 0.6, sweep 2 at 0.55 (the
    subject improved); then BLS trials at 0.55. Raw-unit errors compare across models (their
    normalizers, and so their L, differ)."""
    import shutil

    from levels.mirror_square.bundle import load_bundle, save_bundle
    from levels.mirror_square.training import load_sweeps, sweep_dir, train_bundle

    with tempfile.TemporaryDirectory() as tmp:
        upd = Path(tmp) / "upd" / "bls.npz"
        sweep = MirrorSquareConfig(condition="sweep", model_out=str(upd))
        run_trial(sweep, player={"impairment": "0.6"}, seed=11)
        meta2 = run_trial(sweep, player={"impairment": "0.55"}, seed=12).metrics["sweep"]
        ref = Path(tmp) / "ref" / "bls.npz"
        ref.parent.mkdir()
        shutil.copytree(sweep_dir(upd), sweep_dir(ref))
        sweeps, _ = load_sweeps(sweep_dir(ref))
        bundle, meta_r = train_bundle(sweeps, seed=0)
        save_bundle(ref, bundle.model, bundle.normalizer, meta_r)
        print(
            f"  update: {meta2.get('updated')}, k* per sweep {meta2['k_star']}, "
            f"refit k* {meta_r['k_star']}"
        )
        for label, path in (("updated (partial_fit)", upd), ("refitted", ref)):
            load_bundle(path)  # both load as subject models
            rows = []
            for seed in range(seeds):
                m = run_trial(
                    MirrorSquareConfig(condition="bls", duration_s=seconds, model_path=str(path)),
                    player={"impairment": "0.55"},
                    seed=200 + seed,
                ).metrics
                rows.append(
                    (
                        m["mean_velocity_error"],
                        m["peak_velocity_error"],
                        m["n_peaks_error"],
                        m["dissimilarity_mean"],
                        m["damping_impaired"],
                    )
                )
            r = np.array(rows)
            print(
                f"  {label:22s} mean-speed err {r[:, 0].mean():5.1f} mm/s, peak-speed err "
                f"{r[:, 1].mean():5.1f} mm/s, peaks err {r[:, 2].mean():4.2f}, "
                f"L {r[:, 3].mean():5.2f} (own normalizer), final K_I {np.median(r[:, 4]):.4f}"
            )


def bls_feature_nodes(seeds: int) -> None:
    """The BLS feature nodes with our bias and min-max scaling (Chen & Liu's
    reference BLS) against the source's eq. 6 (linear nodes X·W, no bias, no scaling), on one
    sweep of a virtual pair (impairment 0.6): training RMSE of the step and the spread of the
    two models' predictions. The same seeds, the same maps otherwise."""
    from adaptation.bls import BroadLearningSystem, _sparse_autoencoder
    from levels.mirror_square.training import BLS_SHAPE, best_damping, sweep_records

    class LinearNodes(BroadLearningSystem):
        """Eq. 6 as printed: Z = X W on standardized inputs, no bias column, no scaling."""

        def _build_maps(self, x: np.ndarray) -> np.ndarray:
            rng = np.random.default_rng(self.seed)
            n, d = x.shape
            mean, std = x.mean(axis=0), x.std(axis=0)
            std[std == 0.0] = 1.0
            xs = (x - mean) / std
            groups = []
            for _ in range(self.n_feature_groups):
                w_rand = rng.uniform(-1.0, 1.0, size=(d + 1, self.nodes_per_group))[:d]
                w_sp = _sparse_autoencoder(xs @ w_rand, xs, self.sparse_lam, self.sparse_iters).T
                groups.append(w_sp if np.abs(w_sp).max() > 0 else w_rand)
            we = np.hstack(groups)
            wz = we / std[:, None]
            bz = -(mean / std) @ we
            nz, m = wz.shape[1], self.n_enhancement
            raw = rng.standard_normal((nz + 1, m))
            wh = np.linalg.qr(raw)[0] if nz + 1 >= m else np.linalg.qr(raw.T)[0].T
            zmap = x @ wz + bz
            t = zmap @ wh[:nz] + wh[nz]
            sc = self.shrink / float(np.abs(t).max())
            self._x_mean, self._x_std = mean, std
            self._wz, self._bz = wz, bz
            self._wh, self._bh = wh[:nz] * sc, wh[nz] * sc
            return np.hstack([zmap, np.tanh(t * sc), np.ones((n, 1))])

    from adaptation.damping import FeatureNormalizer, build_training_set

    trial = run_trial(MirrorSquareConfig(condition="sweep"), player={"impairment": "0.6"}, seed=11)
    rec = sweep_records(trial.level.windows)
    norm = FeatureNormalizer().fit(np.vstack([rec["fh"], rec["fi"]]))
    fh_n, fi_n = norm.transform(rec["fh"]), norm.transform(rec["fi"])
    k_star, _, _ = best_damping(fh_n, fi_n, rec["k_impaired"])
    X, y = build_training_set(fh_n, fi_n, rec["k_impaired"], k_star)
    rng = np.random.default_rng(0)
    idx = rng.permutation(len(y))
    half = len(y) // 2
    tr, te = idx[:half], idx[half:]
    print(
        f"  one sweep, impairment 0.6: {len(y)} windows, k* {k_star:.4f}; "
        f"target spread {np.std(y):.5f} N·s/mm; half to fit, half to test"
    )
    for label, cls in (
        ("ours (bias, min-max)", BroadLearningSystem),
        ("eq. 6 (linear)", LinearNodes),
    ):
        tr_err, te_err = [], []
        for seed in range(seeds):
            m = cls(**BLS_SHAPE, seed=seed).fit(X[tr], y[tr])
            tr_err.append(np.sqrt(np.mean((m.predict(X[tr]) - y[tr]) ** 2)))
            te_err.append(np.sqrt(np.mean((m.predict(X[te]) - y[te]) ** 2)))
        print(
            f"  {label:22s} RMSE fit {np.mean(tr_err):.5f}, test {np.mean(te_err):.5f} "
            f"N·s/mm (mean of {seeds} seeds)"
        )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="mirror-square benchmarks")
    ap.add_argument("--seconds", type=float, default=60.0, help="simulated s per measurement")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument(
        "--delay-seconds",
        type=float,
        default=120.0,
        help="trial length for the adjustment delays (the steady band is the last quarter)",
    )
    ap.add_argument(
        "--study",
        choices=("all", "cost", "delays", "decay", "update", "bls-nodes"),
        default="all",
        help="delays: the condition comparison only (both player profiles); decay: eq. 4.4",
    )
    ap.add_argument("--profile", choices=("force", "stroke", "both"), default="both")
    args = ap.parse_args(argv)
    profiles = ("force", "stroke") if args.profile == "both" else (args.profile,)
    if args.study == "decay":
        decay_trace(args.delay_seconds)
        return 0
    if args.study == "bls-nodes":
        bls_feature_nodes(args.seeds)
        return 0
    if args.study == "update":
        update_vs_refit(args.delay_seconds, args.seeds)
        return 0
    if args.study == "delays":
        for prof in profiles:
            delays(args.delay_seconds, args.seeds, prof)
        return 0
    n = round(args.seconds * HZ)
    base = baseline_us(n)
    lvl = level_tick_us(args.seconds)
    lean = lean_tick_us(args.seconds)
    print(f"baseline empty loop: {base:.2f} µs/iteration")
    print(f"model+device+players: {lvl:.1f} µs/tick ({lvl / base:.0f}x baseline)")
    print(f"session, unrecorded: {lean:.1f} µs/tick ({lean / base:.0f}x baseline)")
    rt, us = session_realtime(args.seconds)
    print(
        f"game.runtime.session headless with recording: {rt:.0f}x real time, {us:.1f} µs/tick "
        "(target >= 60x)"
    )
    print(f"one damping decision (BLS): {decision_ms():.3f} ms (target <= 1 ms)")
    med, p99 = frame_ms()
    print(f"view frame 1280x720: median {med:.2f} ms, p99 {p99:.2f} ms (target p99 <= 8 ms)")
    if args.study == "cost":
        return 0
    print("decay (eq. 4.4) once the sides match:")
    decay_trace(args.delay_seconds)
    print(f"BLS vs fixed-step on the same virtual pairs ({args.delay_seconds:g} s trials):")
    for prof in profiles:
        delays(args.delay_seconds, args.seeds, prof)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
