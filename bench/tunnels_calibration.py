"""Tunnels calibration cohort: the constants derived from virtual subjects' errors.

e0 and κ_m (eq. 2.4, the k_ff law) and κ_t (eq. 2.6) sit where the subjects'
window errors are, and the source (000) reports scores, not errors. So they are
measured on a *calibration cohort*: virtual subjects drawn from the study's
cohort distributions (``assets/studies/tunnels.toml`` [cohort]) with seeds from
``levels.human.calibration_seeds`` (a stream no study subject ever gets), never
on a study's own subjects (docs/tunnels.md, "Deriving e0, κ_m and κ_t").

    python bench/tunnels_calibration.py --scores [--n 16]   # pre-test scores vs the source
    python bench/tunnels_calibration.py --errors [--n 16]   # window errors -> e0, κ_m, κ_t

``--scores``: each subject's first evaluation (the pre-test, 10 trials): the
per-trial score's mean and SD, and the between-subject SD of the subjects'
mean scores, beside the source's pre-training 21.1 (SD 6.5).
``--errors``: each subject's first ``--seconds`` of training at the starting
task, cursor fully visible, k_ff held at 0 and at ±0.25: the per-joint window
errors ē_j (eq. 2.1, 2 s of play) and their sensitivity to the gain, then
D1–D3.

Figures to read, not timed tests; measured on a shared machine.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import tomllib  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from adaptation.state import AdaptState  # noqa: E402
from levels.base import NO_INPUT  # noqa: E402
from levels.human import Cohort, calibration_seeds  # noqa: E402
from levels.tunnels import SPEC  # noqa: E402

HZ = SPEC.control_hz
DT = 1.0 / HZ
SPEC_FILE = ROOT / "assets" / "studies" / "tunnels.toml"
SOURCE_PRE = (21.1, 6.5)  # source 000, pre-training evaluation score: mean, SD
LOOP_GAIN = 0.5  # D2: the error -> gain -> error loop gain at e0


def cohort_players(n: int, spec_file: Path = SPEC_FILE) -> list[tuple[int, dict[str, str]]]:
    """(seed, player options) of calibration subjects 0..n-1, drawn like a study's."""
    data = tomllib.loads(spec_file.read_text(encoding="utf-8"))
    fixed = {k: str(v) for k, v in data.get("player", {}).items()}
    cohort = Cohort.parse({k: v for k, v in data["cohort"].items() if k != "n_per_group"})
    out = []
    for seed in calibration_seeds(n):
        rng = np.random.default_rng(seed)
        drawn = {k: cohort.params[k].draw(rng) for k in sorted(cohort.params)}
        out.append((seed, {**fixed, **{k: f"{v:.12g}" for k, v in drawn.items()}}))
    return out


def pre_test_scores(seed: int, options: dict[str, str]) -> list[float]:
    """Per-trial scores of the subject's first evaluation (the game's own session)."""
    from game.runtime.build import build_session, run_session
    from game.runtime.options import SessionOptions

    opts = SessionOptions(
        game="tunnels",
        protocol="evaluation",
        player="virtual:" + ",".join(f"{k}={v}" for k, v in sorted(options.items())),
        seed=seed,
        record=False,
    )
    return [r["score"] for r in run_session(build_session(opts))["metrics"]["run_log"]]


def window_errors(
    seed: int, options: dict[str, str], seconds: float, gain: float = 0.0
) -> np.ndarray:
    """Per-joint window errors ē_j ((N·m)², rows = 2 s windows of play) over the first
    ``seconds`` of training at the starting task (r0 = 1, k_demo), full visibility,
    k_ff held at ``gain``."""
    cfg = SPEC.default_config()
    level = SPEC.make_model(cfg)
    dev = SPEC.make_device(cfg)
    rng = np.random.default_rng(seed)
    dev.reseed(rng)
    dev.open()
    player = SPEC.make_player(cfg, options)
    player.reset(rng)
    level.reset(int(rng.integers(2**31)))
    state = AdaptState((1.0, min(level.task.k_demo, cfg.k0)), (1.0, 1.0), (gain, gain), ())
    n_window = round(cfg.window_s * HZ)
    windows, acc, n = [], [0.0, 0.0], 0
    for _ in range(int(seconds * HZ)):
        effort = level.human_effort(NO_INPUT, player.act(level.observation(), DT))
        dev.drive(effort)
        dev.advance(DT)
        r = level.step(dev.read(), NO_INPUT, state, DT)
        dev.command(level.device_command())
        if r.perf.valid and r.perf.error:
            e = r.perf.error
            acc[0] += e[0] * e[0]
            acc[1] += e[1] * e[1]
            n += 1
            if n == n_window:
                windows.append((acc[0] / n, acc[1] / n))
                acc, n = [0.0, 0.0], 0
    return np.array(windows)


def mtanh_shape(g_guide: float, g_aug: float) -> tuple[float, float, float]:
    """m, d, ρ of eq. 2.4."""
    m = 0.5 * (g_guide + g_aug)
    d = 0.5 * (g_guide - g_aug)
    return m, d, d / m


def derive(e0: float, sensitivity: float, g_guide: float, g_aug: float, n_window: int):
    """D2: κ_m with loop gain LOOP_GAIN at e0; D3: κ_t = ln 2 / (N e0)."""
    m, _d, rho = mtanh_shape(g_guide, g_aug)
    kappa_m = LOOP_GAIN / (m * (1.0 - rho * rho) * abs(sensitivity))
    kappa_t = math.log(2.0) / (n_window * e0)
    return kappa_m, kappa_t


def study_scores(n: int) -> None:
    subjects = cohort_players(n)
    trials, means = [], []
    for i, (seed, options) in enumerate(subjects):
        sc = pre_test_scores(seed, options)
        trials += sc
        means.append(float(np.mean(sc)))
        print(f"  subject {i:2d} skill {float(options['skill']):.3f}: mean {means[-1]:6.1f}")
    t, m = np.array(trials), np.array(means)
    print(f"calibration cohort, n = {n}, pre-test (first evaluation, 10 trials each)")
    sd = t.std(ddof=1)
    print(f"  per trial: mean {t.mean():.1f}, SD {sd:.1f}, CV {sd / t.mean():.2f}")
    print(
        f"  subject means: mean {m.mean():.1f}, between-subject SD {m.std(ddof=1):.1f}, "
        f"CV {m.std(ddof=1) / m.mean():.2f}"
    )
    mu, sd = SOURCE_PRE
    print(f"  source 000: mean {mu}, SD {sd} (per trial, pooled), CV {sd / mu:.2f}")


def study_errors(n: int, seconds: float) -> None:
    cfg = SPEC.default_config()
    subjects = cohort_players(n)
    pooled, sens = [], []
    for i, (seed, options) in enumerate(subjects):
        w = window_errors(seed, options, seconds)
        lo = window_errors(seed, options, seconds, -0.25)
        hi = window_errors(seed, options, seconds, 0.25)
        pooled.append(w.ravel())
        s = (np.median(hi, axis=0) - np.median(lo, axis=0)) / 0.5
        sens.append(s)
        print(
            f"  subject {i:2d} skill {float(options['skill']):.3f}: median ē "
            f"{np.median(w, axis=0) * 1e4} 1e-4 (N·m)², dē/dk_ff {s * 1e4} 1e-4"
        )
    e = np.concatenate(pooled)
    s = np.concatenate(sens)
    q = np.percentile(e, [10, 25, 50, 75, 90])
    print(f"calibration cohort, n = {n}, first {seconds:g} s of training, k_ff = 0, visible")
    names = ("p10", "p25", "median", "p75", "p90")
    print(
        "  window errors ē_j pooled, 1e-4 (N·m)²: "
        + " ".join(f"{k} {v * 1e4:.2f}" for k, v in zip(names, q, strict=True))
    )
    print(f"  sensitivity dē_j/dk_ff, median {np.median(s) * 1e4:.2f} 1e-4 (N·m)² per unit gain")
    e0 = float(q[2])
    n_window = round(cfg.window_s * HZ)
    kappa_m, kappa_t = derive(e0, float(np.median(s)), cfg.g_guide, cfg.g_aug, n_window)
    from adaptation.torque_tracking import TorqueTrackingParams, mtanh

    p = TorqueTrackingParams(
        e0=e0, kappa_m=kappa_m, g_guide=cfg.g_guide, g_aug=cfg.g_aug, direction=cfg.direction
    )
    print(f"  D1 e0 = median = {e0:.3g} (N·m)²")
    print(f"  D2 kappa_m = {kappa_m:.4g} 1/(N·m)² (loop gain {LOOP_GAIN} at e0)")
    print(f"  D3 kappa_t = ln 2 / (N e0) = {kappa_t:.4g} 1/(N·m)² (N = {n_window})")
    print("  k_ff at the cohort's p10..p90: " + ", ".join(f"{mtanh(v, p):+.2f}" for v in q))
    print(
        f"  evaluation: eval_gain_scale = {1.92 / kappa_m:.3g} (N·m)² keeps κ_m·scale = 1.92, "
        "the evaluation's resistive range k_ff in (-0.47, 0]"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scores", action="store_true", help="pre-test scores against the source")
    ap.add_argument("--errors", action="store_true", help="window errors -> e0, κ_m, κ_t")
    ap.add_argument("--n", type=int, default=16, help="calibration subjects")
    ap.add_argument("--seconds", type=float, default=120.0, help="training seconds (--errors)")
    args = ap.parse_args()
    if args.scores:
        study_scores(args.n)
    if args.errors:
        study_errors(args.n, args.seconds)
    if not (args.scores or args.errors):
        ap.print_help()


if __name__ == "__main__":
    main()
