"""BLS model bundles: the model plus its feature normalizer, with a safe fallback.

A bundle is two files with the same stem: ``<stem>.npz`` written by
:meth:`adaptation.bls.BroadLearningSystem.save` and ``<stem>.json`` holding the
:class:`adaptation.damping.FeatureNormalizer` (``to_dict``) and metadata
(what the model was trained on). The shipped default is
``assets/mirror_square/default_bls.npz`` (+ ``.json``), produced by
``python -m levels.mirror_square.train_default_model``.

A missing or corrupted subject model never stops a session:
:func:`resolve_model` returns the default bundle and a message saying why.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from levels.mirror_square.player import ASSETS

log = logging.getLogger(__name__)

DEFAULT_MODEL = ASSETS / "default_bls.npz"
N_FEATURES = 3  # mean speed, peak speed, number of peaks (eq. 1.1)


class ModelError(ValueError):
    """A model bundle is missing or unreadable; the message names the file."""


@dataclass
class ModelBundle:
    """A loaded BLS model and its normalizer.

    Attributes:
        model: the BroadLearningSystem (predicts the damping step in N·s/mm).
        normalizer: FeatureNormalizer of the kinematic features.
        path: the ``.npz`` file it came from.
        meta: training metadata (JSON).
        source: "subject" or "default".
    """

    model: Any
    normalizer: Any
    path: Path
    meta: dict[str, Any] = field(default_factory=dict)
    source: str = "subject"


def sidecar(path: Path) -> Path:
    return path.with_suffix(".json")


def save_bundle(path: str | Path, model: Any, normalizer: Any, meta: dict[str, Any]) -> Path:
    """Write ``<stem>.npz`` and ``<stem>.json``; returns the ``.npz`` path."""
    p = Path(path)
    if p.suffix != ".npz":
        p = p.with_suffix(".npz")
    p.parent.mkdir(parents=True, exist_ok=True)
    model.save(p)
    doc = {"format": "mirror-square-bls/1", "normalizer": normalizer.to_dict(), "meta": meta}
    tmp = sidecar(p).with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=1, sort_keys=True), encoding="utf-8")
    os.replace(tmp, sidecar(p))
    return p


_CACHE: dict[tuple[str, int, int, int, int], ModelBundle] = {}


def load_bundle(path: str | Path, source: str = "subject") -> ModelBundle:
    """Load a bundle; raises :class:`ModelError` naming the file on any problem."""
    from adaptation.bls import BroadLearningSystem
    from adaptation.damping import FeatureNormalizer

    p = Path(path)
    js = sidecar(p)
    try:
        st, sj = p.stat(), js.stat()
    except FileNotFoundError as exc:
        raise ModelError(f"BLS model {exc.filename}: file not found") from None
    except OSError as exc:
        raise ModelError(f"BLS model {p}: cannot be read ({exc.strerror})") from None
    key = (str(p.resolve()), st.st_mtime_ns, st.st_size, sj.st_mtime_ns, sj.st_size)
    hit = _CACHE.get(key)
    if hit is not None:
        return ModelBundle(hit.model, hit.normalizer, hit.path, hit.meta, source)
    try:
        doc = json.loads(js.read_text(encoding="utf-8"))
        if not isinstance(doc, dict) or "normalizer" not in doc:
            raise ValueError("no 'normalizer' entry")
        normalizer = FeatureNormalizer.from_dict(doc["normalizer"])
        meta = doc.get("meta", {})
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as exc:
        raise ModelError(f"BLS model {js}: corrupted normalizer file ({exc})") from None
    try:
        model = BroadLearningSystem.load(p)
    except (OSError, ValueError, KeyError, TypeError, EOFError) as exc:
        raise ModelError(f"BLS model {p}: corrupted ({exc})") from None
    _check_shapes(p, js, model, normalizer)
    bundle = ModelBundle(model, normalizer, p, meta if isinstance(meta, dict) else {}, source)
    if len(_CACHE) > 8:
        _CACHE.clear()
    _CACHE[key] = bundle
    return ModelBundle(model, normalizer, p, bundle.meta, source)


def _check_shapes(p: Path, js: Path, model: Any, normalizer: Any) -> None:
    """A readable bundle that the damping law cannot use is as bad as a corrupted one."""
    if not model.fitted or model.n_inputs != N_FEATURES or model.n_outputs != 1:
        shape = f"{model.n_inputs} -> {model.n_outputs}" if model.fitted else "not fitted"
        raise ModelError(
            f"BLS model {p}: not a damping-step model ({shape}; needs {N_FEATURES} -> 1)"
        )
    if not normalizer.fitted or any(
        len(getattr(normalizer, name)) != N_FEATURES for name in ("offset", "lam", "mean", "std")
    ):
        raise ModelError(f"BLS model {js}: the normalizer is not for {N_FEATURES} features")


def resolve_model(model_path: str | Path | None) -> tuple[ModelBundle | None, str | None]:
    """The bundle to use and a message when something had to be replaced.

    ``model_path`` empty/None: the default model. A subject model that is
    missing or corrupted: the default model, with a message naming the file
    and the reason. If even the default is unusable: ``(None, message)``;
    the caller then falls back to the fixed-step rule.
    """
    message = None
    if model_path:
        try:
            return load_bundle(model_path, "subject"), None
        except ModelError as exc:
            message = f"{exc}; using the default model"
            log.warning(message)
    try:
        return load_bundle(DEFAULT_MODEL, "default"), message
    except (ModelError, ImportError) as exc:
        msg = f"{exc}; no usable BLS model, the fixed-step rule is used instead"
        if message:
            msg = f"{message}, but {msg}"
        log.warning(msg)
        return None, msg
