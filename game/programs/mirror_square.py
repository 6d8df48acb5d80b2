"""Mirror-square runs that need the session: a subject's pre-train sweep, the default model.

Both run the one :class:`~game.runtime.session.Session` headless (there is no private
runner). The level side (where a subject's model lives, how sweeps become
training data) stays in :mod:`levels.mirror_square.subject` and
:mod:`levels.mirror_square.training`; this module only runs sessions.

Usage::

    python -m game.programs.mirror_square sweep --subject S01 [--db PATH] [--player virtual]
    python -m game.programs.mirror_square show --subject S01 [--db PATH]
    python -m game.programs.mirror_square train-default [--out PATH] [--seed N] [--quick]

``sweep`` runs (and records) the pre-train sweep session for the subject,
trains or updates their model from all their sweeps and registers it.
``train-default`` runs one unrecorded sweep per virtual pair (impaired
players of several impairments against the healthy virtual player at several
healthy dampings: impaired damping 0.001 -> 0.015 N·s/mm by 0.0002, 5 s each),
trains one BLS on all of them (:func:`levels.mirror_square.training.train_bundle`)
and writes ``assets/mirror_square/default_bls.npz`` (+ ``.json``), the model
for a subject without one of their own. Deterministic: fixed seeds.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import time
from pathlib import Path
from typing import Any  # Any: JSON-like summaries

from game.runtime.build import headless_session, run_headless, run_session
from game.runtime.options import SessionOptions, parse_pair
from game.store import SessionStore, default_db_path
from levels.mirror_square.config import MirrorSquareConfig
from levels.mirror_square.model import MirrorSquareLevel
from levels.mirror_square.subject import (
    SUBJECT_MODEL_KEY,
    config_for_subject,
    subject_model_path,
)

GAME = "mirror-square"
IMPAIRMENTS = (0.45, 0.55, 0.65, 0.75)
HEALTHY_DAMPINGS = (0.006, 0.008, 0.010)
TRAIN_SCRIPT = "python -m game.programs.mirror_square train-default"


def run_pretrain_sweep(
    db: Path | None,
    subject_id: str,
    *,
    player: str | None = None,
    seed: int | None = None,
    overrides: dict[str, str] | None = None,
) -> dict[str, Any]:
    """Run and record the subject's pre-train sweep session; register the trained model.

    Returns the session summary (its ``metrics["sweep"]`` says what was trained).
    """

    db_path = Path(db) if db is not None else default_db_path()
    store = SessionStore(db_path)
    try:
        out = subject_model_path(store, subject_id)
    finally:
        store.close()
    sets = {"condition": "sweep", "model_out": str(out), **(overrides or {})}
    summary = run_headless(
        SessionOptions(
            game=GAME, subject=subject_id, db=db_path, seed=seed, player=player, overrides=sets
        )
    )
    sweep = (summary.get("metrics") or {}).get("sweep") or {}
    if sweep.get("model_path"):
        store = SessionStore(db_path)
        try:
            store.set_subject_state(subject_id, SUBJECT_MODEL_KEY, sweep["model_path"])
        finally:
            store.close()
    return summary


def run_sweeps(
    impairments: tuple[float, ...] = IMPAIRMENTS,
    healthy_dampings: tuple[float, ...] = HEALTHY_DAMPINGS,
    base: MirrorSquareConfig | None = None,
    seed: int = 2024,
    verbose: bool = True,
) -> list[dict]:
    """One pre-train sweep session per (impairment, healthy damping); the sweep records."""
    from levels.mirror_square.training import sweep_records

    base = base or MirrorSquareConfig()
    sweeps = []
    for n, imp in enumerate(impairments):
        for m, kh in enumerate(healthy_dampings):
            t0 = time.perf_counter()
            session = headless_session(
                GAME,
                base,
                overrides={
                    "condition": "sweep",
                    "model_out": "",
                    "healthy_damping": kh,
                    "impaired_damping": base.sweep_start,
                },
                player={"impairment": f"{imp:g}", "learning": "off"},
                seed=seed + 100 * n + m,
            )
            run_session(session)
            level = session.level
            assert isinstance(level, MirrorSquareLevel)  # headless_session(GAME) made it
            rec: dict[str, Any] = sweep_records(level.windows, session.config)
            rec["impairment"] = imp
            rec["healthy_damping"] = kh
            sweeps.append(rec)
            if verbose:
                print(
                    f"sweep impairment={imp:g} k_H={kh:g}: {len(rec['k_impaired'])} windows "
                    f"in {time.perf_counter() - t0:.1f} s"
                )
    return sweeps


def train_default(out: Path, seed: int = 2024, quick: bool = False) -> dict[str, Any]:
    """Run the sweeps, train the default BLS and save it to ``out``; returns its summary."""
    from adaptation.params import apply_overrides
    from levels.mirror_square.bundle import save_bundle
    from levels.mirror_square.training import train_bundle

    # the sweeps run before any default model exists: its absence is expected here
    logging.getLogger("levels.mirror_square.bundle").setLevel(logging.ERROR)
    base = MirrorSquareConfig()
    if quick:
        base = apply_overrides(base, {"sweep_step": 0.001})
    sweeps = run_sweeps(base=base, seed=seed)
    bundle, meta = train_bundle(sweeps, seed=seed)
    meta["trained_on"] = [
        {"impairment": s["impairment"], "healthy_damping": s["healthy_damping"]} for s in sweeps
    ]
    meta["script"] = TRAIN_SCRIPT
    meta["sweep"] = {
        "start": base.sweep_start,
        "stop": base.sweep_stop,
        "step": base.sweep_step,
        "hold_s": base.sweep_hold_s,
    }
    path = save_bundle(out, bundle.model, bundle.normalizer, meta)
    return {
        "model": str(path),
        **{k: meta[k] for k in ("samples", "train_rmse", "target_std")},
        "k_star": meta["k_star"],
    }


def main(argv: list[str] | None = None) -> int:
    from levels.mirror_square.bundle import DEFAULT_MODEL

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="action", required=True)
    for name in ("sweep", "show"):
        sp = sub.add_parser(name)
        sp.add_argument("--subject", required=True)
        sp.add_argument("--db", type=Path, default=None)
        if name == "sweep":
            sp.add_argument("--player", default=None, help='e.g. "virtual:impairment=0.6"')
            sp.add_argument("--seed", type=int, default=None)
            sp.add_argument(
                "--set", action="append", default=[], metavar="NAME=VALUE", help="level parameter"
            )
    tr = sub.add_parser("train-default", help="train the shipped default model")
    tr.add_argument("--out", type=Path, default=DEFAULT_MODEL, help="model path (.npz)")
    tr.add_argument("--seed", type=int, default=2024, help="seed of the sweeps and the BLS")
    tr.add_argument("--quick", action="store_true", help="coarse sweeps (step 0.001), a smoke test")
    args = ap.parse_args(argv)
    if args.action == "train-default":
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
        info = train_default(args.out, seed=args.seed, quick=args.quick)
        k_star = info.pop("k_star")
        print(json.dumps(info))
        print("k* per sweep:", ", ".join(f"{k:.4f}" for k in k_star))
        return 0
    if args.action == "sweep":
        try:
            sets = dict(parse_pair(item, "--set") for item in args.set)
        except ValueError as exc:
            ap.error(str(exc))
        summary = run_pretrain_sweep(
            args.db, args.subject, player=args.player, seed=args.seed, overrides=sets
        )
        print(json.dumps((summary.get("metrics") or {}).get("sweep"), indent=1))
        return 0

    store = SessionStore(args.db or default_db_path())
    try:
        cfg, msg = config_for_subject(MirrorSquareConfig(), store, args.subject)
    finally:
        store.close()
    print(cfg.model_path or "(default model)")
    if msg:
        print(msg)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
