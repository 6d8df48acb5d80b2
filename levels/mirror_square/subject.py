"""Per-subject BLS models: where they live and how a session finds them.

A subject's model is saved with the subject: under the session store's
directory, ``<store dir>/models/<subject>/mirror_square_bls.npz`` (+ ``.json``
and the ``mirror_square_bls_sweeps/`` training data of every sweep so far),
and its path is kept in the subject state under :data:`SUBJECT_MODEL_KEY`.

The sweep session that trains a subject's model runs through the session
(``python -m game.programs.mirror_square sweep --subject S01``): this module
never imports ``game/``; ``store`` is anything with the session store's
``path``, ``get_subject_state`` and ``set_subject_state``.
:func:`config_for_subject` turns a config into one that uses the subject's
model, or the default one with a clear message when theirs is missing or
corrupted.
"""

from __future__ import annotations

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
