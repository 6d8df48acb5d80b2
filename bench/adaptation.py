"""Adaptation benchmarks: each figure beside a baseline measured in the same run.

Targets (not timed tests): BLS fit N = 5000, ~200 nodes ≤ 50 ms; one prediction
≤ 50 µs; partial_fit of one window ≤ 2 ms; one damping decision per 1 s window
≤ 1 ms (the source: 50 ms on a 3.7 GHz desktop); one engine update ≤ 20 µs (with
the torque-tracking, damping, and assistance-as-needed + challenge-point laws).

Run: ``python bench/adaptation.py`` (``make bench``). BLAS is limited to one
thread, as in the game process.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

from adaptation.aan import AssistanceAsNeeded, AssistanceAsNeededLaw  # noqa: E402
from adaptation.bls import BroadLearningSystem  # noqa: E402
from adaptation.challenge import ChallengePointLaw  # noqa: E402
from adaptation.damping import DampingLaw, DampingParams, train_damping_model  # noqa: E402
from adaptation.engine import AdaptationEngine, Performance  # noqa: E402
from adaptation.performance import kinematic_features  # noqa: E402
from adaptation.state import AdaptState, ChannelSpec, ChannelSpecs  # noqa: E402
from adaptation.torque_tracking import TorqueTrackingLaw, TorqueTrackingParams  # noqa: E402


def per_call(fn: Callable[[], object], number: int, repeat: int = 7) -> float:
    """Median seconds per call over ``repeat`` runs of ``number`` calls."""
    fn()
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        runs.append((time.perf_counter() - t0) / number)
    return statistics.median(runs)


def fmt(seconds: float) -> str:
    if seconds >= 1e-3:
        return f"{seconds * 1e3:8.2f} ms"
    return f"{seconds * 1e6:8.2f} µs"


ROWS: list[tuple[str, float, float, str, float]] = []


def row(name: str, value: float, target: float, baseline_name: str, baseline: float) -> None:
    ROWS.append((name, value, target, baseline_name, baseline))
    ok = "ok " if value <= target else "SLOW"
    print(
        f"{ok} {name:<34} {fmt(value)}  (target {fmt(target).strip()})   "
        f"{baseline_name:<34} {fmt(baseline)}   ratio {value / baseline:7.3g}"
    )


class _Null:
    def update(self, state, perf, dt):
        return {}

    def reset(self) -> None:
        pass


def main() -> None:
    rng = np.random.default_rng(0)

    def f(x: np.ndarray) -> np.ndarray:
        return np.sin(2 * x[:, 0]) + 0.5 * x[:, 1] ** 2 - x[:, 0] * x[:, 2]

    x = rng.uniform(-1, 1, (5000, 3))
    y = f(x)
    bls = BroadLearningSystem(10, 10, 100, seed=1)
    print(f"BLS nodes: {bls.n_nodes} (10 groups x 10 feature nodes + 100 enhancement + bias)")
    print("fig  name                                 value                       baseline")

    fit = per_call(lambda: BroadLearningSystem(10, 10, 100, seed=1).fit(x, y), 3, 5)
    bls.fit(x, y)
    a = bls.transform(x)
    lstsq = per_call(lambda: np.linalg.lstsq(a, y, rcond=None), 3, 5)
    row("BLS fit N=5000 (maps + ridge)", fit, 50e-3, "numpy lstsq on the same A", lstsq)
    lin = per_call(lambda: np.linalg.lstsq(np.c_[x, np.ones(len(x))], y, rcond=None), 20)
    row("BLS fit N=5000 (maps + ridge)", fit, 50e-3, "numpy lstsq linear model", lin)

    one = x[:1]
    pred = per_call(lambda: bls.predict(one), 2000)
    w_lin = np.linalg.lstsq(np.c_[x, np.ones(len(x))], y, rcond=None)[0]
    base_pred = per_call(lambda: one @ w_lin[:3] + w_lin[3], 5000)
    row("BLS predict one sample", pred, 50e-6, "linear model predict (numpy)", base_pred)

    xw, yw = x[:1], y[:1]
    pf = per_call(lambda: bls.partial_fit(xw, yw), 200)
    refit = per_call(lambda: bls.refit_output(x, y), 5, 5)
    row("BLS partial_fit one window", pf, 2e-3, "full output refit on N=5000", refit)

    # a trained damping model, as after the pre-train sweep
    fs = 240.0
    n = int(fs)
    t = np.arange(n) / fs
    shape = np.sin(np.pi * 2 * t) ** 2
    ks = np.repeat(np.round(np.arange(0.001, 0.0150001, 0.0002), 6), 4)
    fh = np.array([kinematic_features(100 * shape + rng.normal(0, 1, n), fs) for _ in ks])
    fi = np.array(
        [kinematic_features((150 - 8000 * k) * shape + rng.normal(0, 1, n), fs) for k in ks]
    )
    model = train_damping_model(fh, fi, ks, seed=0)
    law = DampingLaw(DampingParams(), model=model.model, normalizer=model.normalizer)
    sh = (100 * shape).tolist()
    si = (120 * shape + 5).tolist()
    decide = per_call(lambda: law.decide(sh, si, 0.005, fs), 300)
    feats = per_call(lambda: kinematic_features(sh, fs), 1000)
    row("damping decision, 1 s at 240 Hz", decide, 1e-3, "kinematic_features of one side", feats)
    row("damping decision, 1 s at 240 Hz", decide, 1e-3, "source figure (3.7 GHz desktop)", 50e-3)

    # engine updates: per-tick cost averaged over whole windows
    tunnels = ChannelSpecs(
        difficulty=ChannelSpec(("r0", "k"), (0.0, 0.0), (1.0, 3.0), (1.0, 3.0)),
        transparency=ChannelSpec(("mcp", "pip"), (0.0, 0.0), (1.0, 1.0), (1.0, 1.0)),
        assistance=ChannelSpec(("mcp", "pip"), (-1.0, -1.0), (1.0, 1.0), (0.0, 0.0)),
    )
    tt = TorqueTrackingLaw(TorqueTrackingParams(window_s=2.0))
    eng = AdaptationEngine(tunnels, laws={"difficulty": tt, "assistance": tt, "transparency": tt})
    perfs = [Performance(error=(0.1 * np.sin(i / 50), 0.05)) for i in range(1200)]
    it = iter(range(10**9))
    eng_tt = per_call(lambda: eng.update(perfs[next(it) % 1200], 1 / 600), 12000)
    null = _Null()
    eng0 = AdaptationEngine(
        tunnels, laws={"difficulty": null, "assistance": null, "transparency": null}
    )
    eng_null = per_call(lambda: eng0.update(perfs[0], 1 / 600), 12000)
    row("engine update, tunnels law 600 Hz", eng_tt, 20e-6, "engine update, no-op law", eng_null)

    mirror = ChannelSpecs(
        damping=ChannelSpec(("h", "i"), (0.001, 0.001), (0.015, 0.015), (0.004, 0.005))
    )
    dl = DampingLaw(DampingParams(), model=model.model, normalizer=model.normalizer)
    eng_m = AdaptationEngine(mirror, laws={"damping": dl})
    mp = [
        Performance(signals={"speed_healthy": 100 * s, "speed_impaired": 120 * s + 5})
        for s in shape
    ]
    it2 = iter(range(10**9))
    eng_d = per_call(lambda: eng_m.update(mp[next(it2) % n], 1 / fs), 4800)
    eng0m = AdaptationEngine(mirror, laws={"damping": _Null()})
    eng_dn = per_call(lambda: eng0m.update(mp[0], 1 / fs), 4800)
    row("engine update, damping law 240 Hz", eng_d, 20e-6, "engine update, no-op law", eng_dn)
    st = AdaptState()
    base = per_call(lambda: st.with_channel("difficulty", (0.5,)), 20000)
    row("engine update, damping law 240 Hz", eng_d, 20e-6, "one AdaptState.with_channel", base)

    # steady-hand and generic laws: a repetition / trial ends every 600 ticks
    aan_law = AssistanceAsNeededLaw(AssistanceAsNeeded(m_full=0))
    cp = ChallengePointLaw()
    eng_a = AdaptationEngine(ChannelSpecs(), laws={"assistance": aan_law, "difficulty": cp})
    ap = [Performance(trial_outcome=0.6 if i % 600 == 599 else None) for i in range(1200)]
    it3 = iter(range(10**9))
    eng_aan = per_call(lambda: eng_a.update(ap[next(it3) % 1200], 1 / 600), 12000)
    eng0a = AdaptationEngine(ChannelSpecs(), laws={"assistance": _Null(), "difficulty": _Null()})
    eng_an = per_call(lambda: eng0a.update(ap[0], 1 / 600), 12000)
    row("engine update, AAN + challenge laws", eng_aan, 20e-6, "engine update, no-op law", eng_an)

    slow = [r[0] for r in ROWS if r[1] > r[2]]
    print("all figures within target" if not slow else f"over target: {', '.join(set(slow))}")


if __name__ == "__main__":
    with threadpool_limits(1):
        main()
