"""Train the default BLS damping model from pre-train sweeps of virtual players.

Usage::

    python -m levels.mirror_square.train_default_model [--out PATH] [--quick]

For every virtual pair (impaired players of several impairments, against the
healthy virtual player at several healthy dampings) it runs the pre-train
sweep headless (impaired damping 0.001 → 0.015 N·s/mm by 0.0002, 5 s each),
collects the per-window features and trains one BLS on all sweeps (see
:mod:`levels.mirror_square.training`). The model is written to
``assets/mirror_square/default_bls.npz`` (+ ``.json``), the one the game uses
for a subject without a model of their own. Deterministic: fixed seeds.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import time
from dataclasses import replace
from pathlib import Path

from levels.mirror_square.bundle import DEFAULT_MODEL, save_bundle
from levels.mirror_square.config import MirrorSquareConfig
from levels.mirror_square.training import sweep_records, train_bundle

IMPAIRMENTS = (0.45, 0.55, 0.65, 0.75)
HEALTHY_DAMPINGS = (0.006, 0.008, 0.010)


def run_sweeps(
    impairments: tuple[float, ...] = IMPAIRMENTS,
    healthy_dampings: tuple[float, ...] = HEALTHY_DAMPINGS,
    base: MirrorSquareConfig | None = None,
    seed: int = 2024,
    verbose: bool = True,
) -> list[dict]:
    """One pre-train sweep per (impairment, healthy damping); returns the sweep records."""
    from levels.mirror_square.sim import run_trial

    cfg0 = replace(base or MirrorSquareConfig(), condition="sweep", model_out="")
    sweeps = []
    for n, imp in enumerate(impairments):
        for m, kh in enumerate(healthy_dampings):
            cfg = replace(cfg0, healthy_damping=kh, impaired_damping=cfg0.sweep_start)
            t0 = time.perf_counter()
            trial = run_trial(cfg, player={"impairment": f"{imp:g}"}, seed=seed + 100 * n + m)
            rec = sweep_records(trial.level.windows, cfg)
            rec["impairment"] = imp
            rec["healthy_damping"] = kh
            sweeps.append(rec)
            if verbose:
                print(
                    f"sweep impairment={imp:g} k_H={kh:g}: {len(rec['k_impaired'])} windows "
                    f"in {time.perf_counter() - t0:.1f} s"
                )
    return sweeps


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_MODEL, help="model path (.npz)")
    ap.add_argument("--seed", type=int, default=2024, help="seed of the sweeps and the BLS")
    ap.add_argument(
        "--quick", action="store_true", help="coarse sweeps (step 0.001) for a smoke test"
    )
    args = ap.parse_args(argv)
    # the sweeps run before any default model exists: its absence is expected here
    logging.getLogger("levels.mirror_square.bundle").setLevel(logging.ERROR)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    base = MirrorSquareConfig()
    if args.quick:
        base = replace(base, sweep_step=0.001)
    sweeps = run_sweeps(base=base, seed=args.seed)
    bundle, meta = train_bundle(sweeps, seed=args.seed)
    meta["trained_on"] = [
        {"impairment": s["impairment"], "healthy_damping": s["healthy_damping"]} for s in sweeps
    ]
    meta["script"] = "python -m levels.mirror_square.train_default_model"
    meta["sweep"] = {
        "start": base.sweep_start,
        "stop": base.sweep_stop,
        "step": base.sweep_step,
        "hold_s": base.sweep_hold_s,
    }
    path = save_bundle(args.out, bundle.model, bundle.normalizer, meta)
    keys = ("samples", "train_rmse", "target_std")
    print(json.dumps({"model": str(path), **{k: meta[k] for k in keys}}))
    print("k* per sweep:", ", ".join(f"{k:.4f}" for k in meta["k_star"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
