"""Per-subject BLS models: where they live and how a session finds them.

A subject's model is saved with the subject: under the session store's
directory, ``<store dir>/models/<subject>/mirror_square_bls.npz`` (+ ``.json``
and the ``mirror_square_bls_sweeps/`` training data of every sweep so far),
and its path is kept in the subject state under :data:`SUBJECT_MODEL_KEY`.

Usage::

    python -m levels.mirror_square.subject sweep --subject S01 [--db PATH] [--player virtual]
    python -m levels.mirror_square.subject show --subject S01 [--db PATH]

``sweep`` runs (and records) the pre-train sweep session for the subject,
trains or updates their model from all their sweeps, and registers it.
:func:`config_for_subject` turns a config into one that uses the subject's
model, or the default one with a clear message when theirs is missing or
corrupted.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path
from typing import Any

from levels.mirror_square.bundle import ModelError, load_bundle
from levels.mirror_square.config import MirrorSquareConfig

SUBJECT_MODEL_KEY = "mirror_square/bls_model"


def subject_model_path(store: Any, subject_id: str) -> Path:
    """Where ``subject_id``'s model is saved: next to the store's database file."""
    return Path(store.path).parent / "models" / subject_id / "mirror_square_bls.npz"


def config_for_subject(
    config: MirrorSquareConfig, store: Any, subject_id: str
) -> tuple[MirrorSquareConfig, str | None]:
    """The config for a session of ``subject_id``, and a message when the default is used.

    Sets ``model_path`` to the subject's registered model if it loads, else
    leaves it empty (the default model); a sweep condition saves to the
    subject's model path. A subject without a model is worth a message only
    in the ``bls`` condition (the others use the model just for the feature
    scale; the sweep is about to make one); a registered model that does not
    load gets one in every condition.
    """
    if config.model_path:  # an explicit --set model_path wins over the subject's model
        return _sweep_to_subject(config, store, subject_id), None
    message = None
    model_path = ""
    registered = store.get_subject_state(subject_id, SUBJECT_MODEL_KEY, None)
    if not registered and subject_model_path(store, subject_id).exists():
        # a sweep played from the menu or `main.py play` saves here without registering
        registered = str(subject_model_path(store, subject_id))
        store.set_subject_state(subject_id, SUBJECT_MODEL_KEY, registered)
    if not registered:
        if config.condition == "bls":
            message = f"subject {subject_id} has no model of their own yet; using the default model"
    else:
        try:
            load_bundle(registered)
            model_path = str(registered)
        except ModelError as exc:
            message = f"{exc}; using the default model"
    return _sweep_to_subject(replace(config, model_path=model_path), store, subject_id), message


def _sweep_to_subject(
    config: MirrorSquareConfig, store: Any, subject_id: str
) -> MirrorSquareConfig:
    """A sweep without an explicit ``model_out`` trains the subject's own model."""
    if config.condition == "sweep" and not config.model_out:
        return replace(config, model_out=str(subject_model_path(store, subject_id)))
    return config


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
    from game.session import SessionOptions, run_headless
    from game.store import SessionStore, default_db_path

    db_path = Path(db) if db is not None else default_db_path()
    store = SessionStore(db_path)
    try:
        out = subject_model_path(store, subject_id)
    finally:
        store.close()
    sets = {"condition": "sweep", "model_out": str(out), **(overrides or {})}
    summary = run_headless(
        SessionOptions(
            game="mirror-square",
            subject=subject_id,
            db=db_path,
            seed=seed,
            player=player,
            overrides=sets,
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="mirror-square subject models")
    ap.add_argument("action", choices=("sweep", "show"))
    ap.add_argument("--subject", required=True)
    ap.add_argument("--db", type=Path, default=None)
    ap.add_argument("--player", default=None, help='e.g. "virtual:impairment=0.6"')
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument(
        "--set", action="append", default=[], metavar="NAME=VALUE", help="level parameter"
    )
    args = ap.parse_args(argv)
    sets = {}
    for item in args.set:
        name, eq, value = item.partition("=")
        if not eq:
            ap.error(f"--set expects NAME=VALUE, got {item!r}")
        sets[name.strip()] = value.strip()
    if args.action == "sweep":
        summary = run_pretrain_sweep(
            args.db, args.subject, player=args.player, seed=args.seed, overrides=sets
        )
        print(json.dumps((summary.get("metrics") or {}).get("sweep"), indent=1))
        return 0
    from game.store import SessionStore, default_db_path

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
