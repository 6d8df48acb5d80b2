"""Tunnels bench: per-tick cost of the game's parts, and the studies behind docs/tunnels.md.

Default (cost): per-tick cost of the virtual player, simulated device, level.

Runs the level's loop (player → effort → device physics → level step →
command) for ``--seconds`` of session time at the game's control rate with a fixed adaptation
state, timing each part separately, and prints µs per tick next to a
baseline measured in the same run: the same loop shape calling no-op
functions (the cost of the timing and the calls themselves). The whole
session, safety wrapper, engine and recorder included, is measured by
``bench/headless.py --game tunnels``.

    python bench/tunnels.py [--seconds S]

Studies (figures quoted in docs/tunnels.md, "Departures from the source"):

    python bench/tunnels.py --errors      # unassisted window errors -> derived e0, κ_m, κ_t
    python bench/tunnels.py --traces docs/tunnels_traces.png   # 15-min sessions, 3 skills
    python bench/tunnels.py --evaluation  # post-training evaluation: scores, capped trials
    python bench/tunnels.py --kappa-y     # effect of eq. 2's κ_y output coupling

Figures to read, not timed tests.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from adaptation.state import AdaptState  # noqa: E402
from levels.base import NO_INPUT  # noqa: E402
from levels.tunnels import SPEC  # noqa: E402

HZ = SPEC.control_hz
DT = 1.0 / HZ


def measure(seconds: float) -> dict[str, float]:
    cfg = SPEC.default_config()
    level = SPEC.make_model(cfg)
    dev = SPEC.make_device(cfg)
    dev.reseed(np.random.default_rng(1))
    dev.open()
    player = SPEC.make_player(cfg, {"skill": "0.5"})
    player.reset(np.random.default_rng(2))
    level.reset(3)
    state = AdaptState((1.0, level.task.k_demo), (0.8, 0.8), (0.3, 0.3), ())
    n = int(seconds * HZ)
    pc = time.perf_counter
    tp = td = tl = 0.0
    for _ in range(n):
        t0 = pc()
        effort = level.human_effort(NO_INPUT, player.act(level.observation(), DT))
        t1 = pc()
        dev.drive(effort)
        dev.advance(DT)
        sample = dev.read()
        t2 = pc()
        level.step(sample, NO_INPUT, state, DT)
        dev.command(level.device_command())
        t3 = pc()
        tp += t1 - t0
        td += t2 - t1
        tl += t3 - t2
    return {"player": tp / n * 1e6, "device": td / n * 1e6, "level": tl / n * 1e6}


def baseline(seconds: float) -> float:
    def noop(*_args):
        return None

    n = int(seconds * HZ)
    pc = time.perf_counter
    total = 0.0
    for _ in range(n):
        t0 = pc()
        noop(noop(noop()), noop())
        t1 = pc()
        noop(None)
        noop(DT)
        noop()
        t2 = pc()
        noop(None, None, None, DT)
        noop(noop())
        t3 = pc()
        total += (t1 - t0) + (t2 - t1) + (t3 - t2)
    return total / n * 1e6


# -- studies (docs/tunnels.md, "Departures from the source") -------------------------

SKILLS = (0.2, 0.5, 0.8)  # novice, intermediate, trained virtual players
TRAINED = 0.8


def unassisted_errors(
    skill: float, seconds: float, seed: int, gain: float = 0.0, visibility: float = 1.0
) -> np.ndarray:
    """Per-joint window errors ē_j (eq. 2.1, (N·m)², rows = 2 s windows of play) of a
    virtual player at a fixed gain and visibility and the starting task (r0 = 1, k_demo)."""
    cfg = SPEC.default_config()
    level = SPEC.make_model(cfg)
    dev = SPEC.make_device(cfg)
    dev.reseed(np.random.default_rng(seed))
    dev.open()
    player = SPEC.make_player(cfg, {"skill": str(skill)})
    player.reset(np.random.default_rng(seed + 1))
    level.reset(seed + 2)
    state = AdaptState((1.0, min(level.task.k_demo, cfg.k0)), (visibility,) * 2, (gain,) * 2, ())
    n_window = round(cfg.window_s * HZ)
    windows, acc, n = [], [0.0, 0.0], 0
    for _ in range(int(seconds * HZ)):
        effort = level.human_effort(NO_INPUT, player.act(level.observation(), DT))
        dev.drive(effort)
        dev.advance(DT)
        r = level.step(dev.read(), NO_INPUT, state, DT)
        dev.command(level.device_command())
        if r.perf.valid and r.perf.error:  # run ticks only, as the law sees them
            e = r.perf.error
            acc[0] += e[0] * e[0]
            acc[1] += e[1] * e[1]
            n += 1
            if n == n_window:
                windows.append((acc[0] / n, acc[1] / n))
                acc, n = [0.0, 0.0], 0
    return np.array(windows)


def derive_constants(e0: float, e_mid: float, g_guide: float, g_aug: float, n_window: int):
    """e0, κ_m, κ_t from the measured errors (docs/tunnels.md, D1-D3):

    (D1) e0 = median per-joint window error of the trained player, unassisted;
    (D2) κ_m such that k_ff(ē_mid) = −g_aug/2 at the intermediate player's median ē_mid:
         κ_m = (atanh q + atanh ρ)/(e0 − ē_mid), q = (−g_aug/2 − d)/m (eq. 2.4);
    (D3) κ_t such that t = 1/2 at e0: κ_t = ln 2 / (N·e0), N = ticks per window (eq. 2.6).
    """
    m = 0.5 * (g_guide + g_aug)
    d = 0.5 * (g_guide - g_aug)
    q = (-0.5 * g_aug - d) / m
    kappa_m = (np.arctanh(q) + np.arctanh(d / m)) / (e0 - e_mid)
    kappa_t = np.log(2.0) / (n_window * e0)
    return float(kappa_m), float(kappa_t)


def study_errors(seconds: float, seeds: int) -> None:
    cfg = SPEC.default_config()
    n_window = round(cfg.window_s * HZ)
    print(f"unassisted window errors ē_j, {seconds:g} s x {seeds} seeds per skill, 1e-4 (N·m)²")
    print("skill  joint   p5     p25    p50    p75    p95   | sensitivity dē_j/dk_ff")
    med = {}
    for skill in SKILLS:
        w = np.vstack([unassisted_errors(skill, seconds, 10 + i) for i in range(seeds)])
        lo = np.vstack([unassisted_errors(skill, seconds, 10 + i, -0.25) for i in range(seeds)])
        hi = np.vstack([unassisted_errors(skill, seconds, 10 + i, 0.25) for i in range(seeds)])
        sens = (np.median(hi, axis=0) - np.median(lo, axis=0)) / 0.5
        med[skill] = float(np.median(w))  # both joints pooled
        for j, name in enumerate(("mcp", "pip")):
            q = np.percentile(w[:, j], [5, 25, 50, 75, 95]) * 1e4
            row = " ".join(f"{v:6.2f}" for v in q)
            print(f"{skill:4.1f}   {name}  {row} | {sens[j] * 1e4:7.2f}")
        print(f"       pooled median {med[skill] * 1e4:.3f}")
    e0 = med[TRAINED]
    kappa_m, kappa_t = derive_constants(e0, med[0.5], cfg.g_guide, cfg.g_aug, n_window)
    print(
        f"derived: e0 = {e0:.3g} (N·m)²  kappa_m = {kappa_m:.4g} 1/(N·m)²  "
        f"kappa_t = {kappa_t:.4g} 1/(N·m)²  (window {n_window} ticks)"
    )
    m = 0.5 * (cfg.g_guide + cfg.g_aug)
    rho = (cfg.g_guide - cfg.g_aug) / (cfg.g_guide + cfg.g_aug)
    print(f"config:  e0 = {cfg.e0:.3g}  kappa_m = {cfg.kappa_m:.4g}  kappa_t = {cfg.kappa_t:.4g}")
    print(f"mtanh slope at e0 (config) = {cfg.kappa_m * m * (1 - rho**2):.4g} per (N·m)²")


def training_trace(skill: float, seconds: float, seed: int, overrides=None) -> dict:
    """One headless training session (the game's own Session, no recording): the channels
    sampled once per 2 s of session time, and the summary metrics."""
    from game.runtime.build import build_session
    from game.runtime.options import SessionOptions

    options = SessionOptions(
        game="tunnels",
        player=f"virtual:skill={skill}",
        seconds=seconds,
        seed=seed,
        record=False,
        overrides=dict(overrides or {}),
    )
    session = build_session(options)
    every = round(2.0 * session.control_hz)
    rows = []
    i = 0
    while not session.done:
        session.tick()
        i += 1
        if i % every == 0:
            st = session.engine.state
            rows.append((session.t, *st.assistance, *st.transparency, *st.difficulty))
    summary = session.finish()
    return {"trace": np.array(rows), "metrics": summary["metrics"]}


def study_traces(seconds: float, out: Path | None) -> None:
    print(f"training sessions of {seconds:g} s, seed 1 (channels sampled every 2 s)")
    print(
        "skill | gain mcp: median [p10, p90], % > 0.9, % < 0 | visibility mcp median "
        "[p10, p90], % < 0.2 | r0 median | runs, mean survival s"
    )
    traces = {}
    for skill in SKILLS:
        res = training_trace(skill, seconds, 1)
        tr = res["trace"]
        traces[skill] = tr
        late = tr[tr[:, 0] > 60.0]  # after the first minute
        g, v = late[:, 1], late[:, 3]
        m = res["metrics"]
        print(
            f"{skill:4.1f} | {np.median(g):+.2f} [{np.percentile(g, 10):+.2f}, "
            f"{np.percentile(g, 90):+.2f}], {np.mean(g > 0.9) * 100:3.0f} %, "
            f"{np.mean(g < 0) * 100:3.0f} % | {np.median(v):.2f} [{np.percentile(v, 10):.2f}, "
            f"{np.percentile(v, 90):.2f}], {np.mean(v < 0.2) * 100:3.0f} % | "
            f"{np.median(late[:, 5]):.2f} | {m['runs']}, {m['survival_s']:.1f}"
        )
    if out is None:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    colours = {0.2: "tab:red", 0.5: "tab:orange", 0.8: "tab:blue"}
    for skill, tr in traces.items():
        t_min = tr[:, 0] / 60.0
        c = colours[skill]
        axes[0].plot(t_min, tr[:, 1], color=c, lw=0.9, label=f"skill {skill} MCP")
        axes[0].plot(t_min, tr[:, 2], color=c, lw=0.6, ls=":", label=f"skill {skill} PIP")
        axes[1].plot(t_min, tr[:, 3], color=c, lw=0.9, label=f"skill {skill} MCP")
        axes[1].plot(t_min, tr[:, 4], color=c, lw=0.6, ls=":", label=f"skill {skill} PIP")
    axes[0].axhline(0.0, color="k", lw=0.5)
    axes[0].set_ylabel("gain k_ff\n(> 0 guidance, < 0 augmentation)")
    axes[1].set_ylabel("cursor visibility t")
    axes[1].set_xlabel("session time, min")
    axes[0].set_ylim(-0.6, 1.05)
    axes[1].set_ylim(-0.02, 1.02)
    axes[0].legend(ncol=3, fontsize=7, loc="upper right")
    axes[0].set_title("Tunnels training, 15 min, virtual players (bench/tunnels.py --traces)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"figure: {out}")


def study_evaluation(seeds: int, overrides=None) -> None:
    """Post-training evaluation (players after 15 min of practice, P6): scores, trials
    ended by the cap, presented gains."""
    from game.runtime.build import build_session, run_session
    from game.runtime.options import SessionOptions

    cfg = SPEC.default_config()
    ov = dict(overrides or {})
    cap = float(ov.get("trial_max_s", cfg.trial_max_s))
    print(
        f"evaluation, {cfg.eval_trials} trials x {seeds} seeds per skill, "
        f"trial cap {cap:g} s"
    )
    print(
        "skill | score mean (SD) | survival mean, max s | trials capped | "
        "gain range [min, max], % guidance"
    )
    for skill in SKILLS:
        scores, surv, capped, gains = [], [], 0, []
        for seed in range(1, seeds + 1):
            options = SessionOptions(
                game="tunnels",
                protocol="evaluation",
                player=f"virtual:skill={skill}",
                seed=seed,
                record=False,
                overrides=ov,
            )
            summary = run_session(build_session(options))
            for r in summary["metrics"]["run_log"]:
                scores.append(r["score"])
                surv.append(r["survival_s"])
                capped += r["reason"] == "time"
                gains.extend(r["adapt"]["assistance"])
        sc, sv, g = np.array(scores), np.array(surv), np.array(gains)
        print(
            f"{skill:4.1f} | {sc.mean():6.1f} ({sc.std(ddof=1):5.1f}) | {sv.mean():6.1f}, "
            f"{sv.max():6.1f} | {capped}/{sc.size} | [{g.min():+.3f}, {g.max():+.3f}], "
            f"{np.mean(g > 0) * 100:.0f} %"
        )


def study_kappa_y(seconds: float) -> None:
    """Training with the source's output coupling κ_y (eq. 2) on and off."""
    print(f"training, {seconds:g} s, seed 1: rms error (run ticks), mean survival, final gain")
    print("skill  kappa_y | rms mcp, pip N·m | survival s | runs | gain mcp")
    for skill in SKILLS:
        for ky in (0.0, 1.0, 3.0):
            res = training_trace(skill, seconds, 1, {"kappa_y": str(ky)})
            m = res["metrics"]
            g = res["trace"][:, 1]
            print(
                f"{skill:4.1f}  {ky:4.1f}    | {m['rms_error']['mcp']:.4f}, "
                f"{m['rms_error']['pip']:.4f} | {m['survival_s']:6.1f} | {m['runs']:4d} | "
                f"median {np.median(g[10:]):+.2f}"
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--errors", action="store_true", help="unassisted error distribution")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument(
        "--traces",
        nargs="?",
        const="",
        metavar="PNG",
        default=None,
        help="15-minute training traces (optionally saved as a figure)",
    )
    ap.add_argument("--evaluation", action="store_true", help="post-training evaluation")
    ap.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="NAME=VALUE",
        help="level parameters for the studies",
    )
    ap.add_argument("--kappa-y", action="store_true", help="effect of eq. 2's κ_y coupling")
    args = ap.parse_args()
    if args.kappa_y:
        study_kappa_y(max(args.seconds, 60.0))
        return
    overrides = dict(kv.split("=", 1) for kv in args.set)
    if args.evaluation:
        study_evaluation(args.seeds, overrides)
        return
    if args.traces is not None:
        study_traces(900.0, Path(args.traces) if args.traces else None)
        return
    if args.errors:
        study_errors(max(args.seconds, 60.0), args.seeds)
        return
    SPEC.make_model(SPEC.default_config())  # learn the task once, outside the timing
    base = baseline(args.seconds)
    parts = measure(args.seconds)
    total = sum(parts.values())
    print(f"tunnels per-tick cost over {args.seconds:g} s at {HZ} Hz")
    print(f"  baseline (no-op calls + timers) {base:7.2f} µs/tick")
    for name, us in parts.items():
        print(f"  {name:<30} {us:7.2f} µs/tick  ({us / base:5.1f}x baseline)")
    print(
        f"  {'player + device + level':<30} {total:7.2f} µs/tick  ({total / base:5.1f}x baseline)"
    )
    print(f"  bare loop alone would run at {1e6 / (total * HZ):.0f}x real time")


if __name__ == "__main__":
    main()
