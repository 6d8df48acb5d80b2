"""Broad Learning System regressor (Chen & Liu 2018), docs/adaptation.md section 5.

Structure (eq. 5.1–5.4):

- inputs standardized with the mean and standard deviation of the first fit;
- ``n_feature_groups`` groups of ``nodes_per_group`` linear feature nodes
  ``Z_i = [X, 1] W_ei``: ``W_ei`` starts random in U[−1, 1] and is refined by the
  sparse-autoencoder step of Chen & Liu (an L1-regularized least-squares fit of
  the input from the random nodes, solved by ADMM; its transpose becomes the
  feature weights), then each node is min-max scaled to [−1, 1] on the first fit;
- ``n_enhancement`` enhancement nodes ``H = tanh(s · [Z, 1] W_h)`` with
  orthonormal random ``W_h`` and ``s = shrink / max |[Z, 1] W_h|`` (first fit);
- output weights by the ridge-regularized pseudoinverse
  ``W = (AᵀA + λI)⁻¹ Aᵀ y`` with ``A = [Z, H, 1]`` (eq. 5.4).

The feature and enhancement maps are frozen by the first :meth:`fit`. The
normal-equation accumulators ``AᵀA`` and ``Aᵀy`` are kept, so
:meth:`partial_fit` adds new samples exactly (eq. 5.5): the result equals a
ridge solve on all samples seen since the last :meth:`fit` with the same maps.
"""

from __future__ import annotations

import io
import json
import math
import os
import zipfile
from pathlib import Path

import numpy as np
import scipy.linalg

from adaptation._common import check_int

FORMAT = "motortrain-bls"
VERSION = 1

_X_MAX = 1e100
_ARRAYS = ("wz", "bz", "wh", "bh", "w_out", "gram", "cross", "x_mean", "x_std")


def _as_xy(X: object, y: object | None, n_in: int | None) -> tuple[np.ndarray, np.ndarray | None]:
    try:
        x = np.asarray(X, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"X must be numeric: {exc}") from None
    if x.ndim == 1 and n_in is not None:
        x = x.reshape(1, -1) if x.size == n_in else x.reshape(-1, 1)
    if x.ndim != 2 or x.shape[0] == 0 or x.shape[1] == 0:
        raise ValueError(f"X must be a non-empty 2-D array (samples x features), got {x.shape}")
    if n_in is not None and x.shape[1] != n_in:
        raise ValueError(f"X has {x.shape[1]} features, the model was fitted on {n_in}")
    # one comparison rejects NaN, inf and magnitudes that would overflow the maps
    if not np.abs(x).max() <= _X_MAX:
        raise ValueError(f"X contains NaN, inf or values beyond ±{_X_MAX:g}")
    if y is None:
        return x, None
    yy = np.asarray(y, dtype=np.float64)
    if yy.ndim == 1:
        yy = yy.reshape(-1, 1)
    if yy.ndim != 2 or yy.shape[0] != x.shape[0]:
        raise ValueError(f"y must have one row per sample: X {x.shape}, y {np.shape(y)}")
    # Aᵀy of targets near the float limit overflows the accumulators (NaN weights)
    if yy.size and not np.abs(yy).max() <= _X_MAX:
        raise ValueError(f"y contains NaN, inf or values beyond ±{_X_MAX:g}")
    return x, yy


def _sparse_autoencoder(z: np.ndarray, x: np.ndarray, lam: float, iters: int) -> np.ndarray:
    """ADMM for ``min_W ½‖z W − x‖² + lam ‖W‖₁`` (Chen & Liu's sparse step), W: (p, d)."""
    p = z.shape[1]
    # ZᵀZ + ρI (ρ = 1) is small (p × p) and well conditioned: invert it once
    inv = np.linalg.inv(z.T @ z + np.eye(p))
    ztx = z.T @ x
    w = np.zeros((p, x.shape[1]))
    u = np.zeros_like(w)
    zz = np.zeros_like(w)
    for _ in range(iters):
        w = inv @ (ztx + zz - u)
        v = w + u
        zz = np.sign(v) * np.maximum(np.abs(v) - lam, 0.0)
        u += w - zz
    return zz


class BroadLearningSystem:
    """Broad Learning System regressor (eq. 5.1–5.5).

    Args:
        n_feature_groups: number n of feature-node groups (≥ 1).
        nodes_per_group: feature nodes per group (≥ 1).
        n_enhancement: number m of tanh enhancement nodes (≥ 1).
        reg: ridge coefficient λ of the output solve (> 0).
        seed: seed of the random feature and enhancement weights.
        shrink: enhancement scale s·max|·| (the tanh input range), > 0.
        sparse_lam: L1 weight of the sparse-autoencoder step (≥ 0).
        sparse_iters: ADMM iterations of that step (0 keeps the random weights).
    """

    def __init__(
        self,
        n_feature_groups: int = 10,
        nodes_per_group: int = 10,
        n_enhancement: int = 100,
        reg: float = 1e-3,
        seed: int = 0,
        *,
        shrink: float = 0.8,
        sparse_lam: float = 1e-3,
        sparse_iters: int = 50,
    ) -> None:
        n_feature_groups = check_int(n_feature_groups, "n_feature_groups", hi=10_000)
        nodes_per_group = check_int(nodes_per_group, "nodes_per_group", hi=10_000)
        n_enhancement = check_int(n_enhancement, "n_enhancement", hi=10_000)
        sparse_iters = check_int(sparse_iters, "sparse_iters", lo=0, hi=100_000)
        if not (math.isfinite(reg) and reg > 0):
            raise ValueError(f"reg must be finite and > 0, got {reg}")
        if not (math.isfinite(shrink) and shrink > 0):
            raise ValueError(f"shrink must be finite and > 0, got {shrink}")
        if not (math.isfinite(sparse_lam) and sparse_lam >= 0):
            raise ValueError(f"sparse_lam must be finite and >= 0, got {sparse_lam}")
        self.n_feature_groups = int(n_feature_groups)
        self.nodes_per_group = int(nodes_per_group)
        self.n_enhancement = int(n_enhancement)
        self.reg = float(reg)
        self.seed = int(seed)
        self.shrink = float(shrink)
        self.sparse_lam = float(sparse_lam)
        self.sparse_iters = int(sparse_iters)
        self._fitted = False
        self.n_samples = 0

    # -- structure -------------------------------------------------------
    @property
    def fitted(self) -> bool:
        return self._fitted

    @property
    def n_inputs(self) -> int:
        self._need_fit()
        return int(self._wz.shape[0])

    @property
    def n_outputs(self) -> int:
        self._need_fit()
        return int(self._w_out.shape[1])

    @property
    def n_nodes(self) -> int:
        """Columns of A: feature nodes + enhancement nodes + the bias."""
        return self.n_feature_groups * self.nodes_per_group + self.n_enhancement + 1

    def _need_fit(self) -> None:
        if not self._fitted:
            raise RuntimeError("the BLS model is not fitted yet: call fit(X, y) first")

    def _build_maps(self, x: np.ndarray) -> np.ndarray:
        """Draw and refine the maps on ``x``; return the node matrix A of ``x``."""
        rng = np.random.default_rng(self.seed)
        n, d = x.shape
        mean = x.mean(axis=0)
        std = x.std(axis=0)
        std[std == 0.0] = 1.0
        xs = (x - mean) / std
        xa = np.hstack([xs, np.ones((n, 1))])
        p = self.nodes_per_group
        groups = []
        for _ in range(self.n_feature_groups):
            w_rand = rng.uniform(-1.0, 1.0, size=(d + 1, p))
            w = w_rand
            if self.sparse_iters > 0:
                z0 = xa @ w_rand
                lo, hi = z0.min(axis=0), z0.max(axis=0)
                span = np.where(hi > lo, hi - lo, 1.0)
                z0 = 2.0 * (z0 - lo) / span - 1.0
                w_sparse = _sparse_autoencoder(z0, xa, self.sparse_lam, self.sparse_iters).T
                # an all-zero sparse code (tiny data) keeps the random weights
                w = w_sparse if np.abs(w_sparse).max() > 0 else w_rand
            groups.append(w)
        we = np.hstack(groups)  # (d + 1, n p) on standardized inputs
        z = xa @ we
        lo, hi = z.min(axis=0), z.max(axis=0)
        span = np.where(hi > lo, hi - lo, 1.0)
        scale = 2.0 / span
        # fold standardization and min-max scaling into one affine map of raw X
        w_std = we[:d] * scale
        wz = w_std / std[:, None]
        bz = (we[d] - lo) * scale - 1.0 - mean / std @ w_std
        nz = wz.shape[1]
        m = self.n_enhancement
        raw = rng.standard_normal((nz + 1, m))
        # orthonormal columns when there are enough rows, else orthonormal rows
        wh_full = np.linalg.qr(raw)[0] if nz + 1 >= m else np.linalg.qr(raw.T)[0].T
        zmap = x @ wz + bz
        t = zmap @ wh_full[:nz] + wh_full[nz]
        top = float(np.abs(t).max())
        s = self.shrink / top if top > 0 else 1.0
        self._x_mean, self._x_std = mean, std
        self._wz, self._bz = wz, bz
        self._wh, self._bh = wh_full[:nz] * s, wh_full[nz] * s
        return np.hstack([zmap, np.tanh(t * s), np.ones((n, 1))])

    def transform(self, X: object) -> np.ndarray:
        """The node matrix ``A = [Z, H, 1]`` for raw inputs X (eq. 5.1–5.3)."""
        self._need_fit()
        x, _ = _as_xy(X, None, self._wz.shape[0])
        return self._nodes(x)

    def _nodes(self, x: np.ndarray) -> np.ndarray:
        z = x @ self._wz + self._bz
        h = np.tanh(z @ self._wh + self._bh)
        return np.hstack([z, h, np.ones((x.shape[0], 1))])

    # -- fitting -----------------------------------------------------------
    def _solve(self) -> None:
        a = self._gram + self.reg * np.eye(self._gram.shape[0])
        try:
            self._w_out = scipy.linalg.solve(a, self._cross, assume_a="pos", check_finite=False)
        except np.linalg.LinAlgError:
            self._w_out = np.linalg.lstsq(a, self._cross, rcond=None)[0]
        w = self._w_out
        self._wo_z = w[: self._wz.shape[1]]
        self._wo_h = w[self._wz.shape[1] : -1]
        self._wo_b = w[-1]

    def fit(self, X: object, y: object) -> BroadLearningSystem:
        """Build the maps from X (seeded) and solve the output weights (eq. 5.4).

        Args:
            X: (N, d) inputs; y: (N,) or (N, k) targets. Finite, with magnitudes up to
                1e100 (larger values raise ValueError).
        """
        x, yy = _as_xy(X, y, None)
        self._y_1d = np.ndim(y) == 1
        a = self._build_maps(x)
        self._fitted = True
        return self._solve_from(a, yy)

    def refit_output(self, X: object, y: object) -> BroadLearningSystem:
        """Solve the output weights from scratch on (X, y), keeping the frozen maps."""
        self._need_fit()
        x, yy = _as_xy(X, y, self._wz.shape[0])
        return self._solve_from(self._nodes(x), yy)

    def _solve_from(self, a: np.ndarray, yy: np.ndarray) -> BroadLearningSystem:
        self._gram = a.T @ a
        self._cross = a.T @ yy
        self.n_samples = a.shape[0]
        self._solve()
        return self

    def partial_fit(self, X: object, y: object) -> BroadLearningSystem:
        """Add samples to the accumulators and re-solve exactly (eq. 5.5).

        The first call on an unfitted model is a :meth:`fit`.
        """
        if not self._fitted:
            return self.fit(X, y)
        x, yy = _as_xy(X, y, self._wz.shape[0])
        if yy.shape[1] != self._cross.shape[1]:
            raise ValueError(f"y has {yy.shape[1]} outputs, the model has {self._cross.shape[1]}")
        a = self._nodes(x)
        self._gram += a.T @ a
        self._cross += a.T @ yy
        self.n_samples += x.shape[0]
        self._solve()
        return self

    def predict(self, X: object) -> np.ndarray:
        """Predictions for X: (N,) for a 1-D target, else (N, k)."""
        self._need_fit()
        x, _ = _as_xy(X, None, self._wz.shape[0])
        z = x @ self._wz + self._bz
        h = np.tanh(z @ self._wh + self._bh)
        out = z @ self._wo_z + h @ self._wo_h + self._wo_b
        return out[:, 0] if self._y_1d else out

    def predict_one(self, x: object) -> float:
        """Prediction for one input vector (1-D target only)."""
        out = self.predict(np.asarray(x, dtype=np.float64).reshape(1, -1))
        return float(out.reshape(-1)[0])

    def score(self, X: object, y: object) -> float:
        """Coefficient of determination R² on (X, y)."""
        pred = self.predict(X).reshape(len(np.asarray(y)), -1)
        yy = np.asarray(y, dtype=np.float64).reshape(pred.shape)
        ss_res = float(((yy - pred) ** 2).sum())
        ss_tot = float(((yy - yy.mean(axis=0)) ** 2).sum())
        return 1.0 - ss_res / ss_tot if ss_tot > 0 else (1.0 if ss_res == 0 else 0.0)

    # -- persistence -------------------------------------------------------
    def _meta(self) -> dict:
        return {
            "format": FORMAT,
            "version": VERSION,
            "n_feature_groups": self.n_feature_groups,
            "nodes_per_group": self.nodes_per_group,
            "n_enhancement": self.n_enhancement,
            "reg": self.reg,
            "seed": self.seed,
            "shrink": self.shrink,
            "sparse_lam": self.sparse_lam,
            "sparse_iters": self.sparse_iters,
            "n_samples": self.n_samples,
            "y_1d": bool(self._y_1d),
        }

    def _arrays(self) -> dict[str, np.ndarray]:
        return {
            "wz": self._wz,
            "bz": self._bz,
            "wh": self._wh,
            "bh": self._bh,
            "w_out": self._w_out,
            "gram": self._gram,
            "cross": self._cross,
            "x_mean": self._x_mean,
            "x_std": self._x_std,
        }

    def save(self, path: str | Path) -> Path:
        """Save to ``path``: JSON if it ends in ``.json``, else a numpy ``.npz``.

        Written to a temporary file beside ``path`` and moved over it, so a crash
        mid-save leaves the previous model intact.
        """
        self._need_fit()
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        try:
            with tmp.open("wb") as fh:
                if path.suffix.lower() == ".json":
                    arrays = {k: v.tolist() for k, v in self._arrays().items()}
                    fh.write(json.dumps({**self._meta(), "arrays": arrays}).encode("utf-8"))
                else:
                    np.savez(fh, meta=np.array(json.dumps(self._meta())), **self._arrays())
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)
        return path

    @classmethod
    def load(cls, path: str | Path) -> BroadLearningSystem:
        """Load a model saved by :meth:`save`; a corrupt or foreign file raises ValueError."""
        path = Path(path)
        try:
            raw = path.read_bytes()
        except OSError as exc:
            raise ValueError(f"cannot read BLS model {path}: {exc}") from None
        try:
            if raw[:2] == b"PK":
                with np.load(io.BytesIO(raw), allow_pickle=False) as data:
                    meta = json.loads(str(data["meta"]))
                    arrays = {k: np.array(data[k], dtype=np.float64) for k in _ARRAYS}
            else:
                doc = json.loads(raw.decode("utf-8"))
                meta = {k: v for k, v in doc.items() if k != "arrays"}
                arrays = {k: np.array(doc["arrays"][k], dtype=np.float64) for k in _ARRAYS}
        except (KeyError, TypeError, ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
            raise ValueError(f"{path} is not a valid BLS model file: {exc}") from None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            raise ValueError(f"{path} is not a BLS model file (format tag missing)")
        if meta.get("version") != VERSION:
            raise ValueError(f"{path}: unsupported BLS model version {meta.get('version')}")
        try:
            model = cls(
                meta["n_feature_groups"],
                meta["nodes_per_group"],
                meta["n_enhancement"],
                meta["reg"],
                meta["seed"],
                shrink=meta["shrink"],
                sparse_lam=meta["sparse_lam"],
                sparse_iters=meta["sparse_iters"],
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: bad BLS model settings: {exc}") from None
        model._check_arrays(arrays, path)
        model._x_mean, model._x_std = arrays["x_mean"], arrays["x_std"]
        model._wz, model._bz = arrays["wz"], arrays["bz"]
        model._wh, model._bh = arrays["wh"], arrays["bh"]
        model._gram, model._cross = arrays["gram"], arrays["cross"]
        model._y_1d = bool(meta.get("y_1d", True))
        model.n_samples = int(meta.get("n_samples", 0))
        model._fitted = True
        model._w_out = arrays["w_out"]
        nz = model._wz.shape[1]
        model._wo_z, model._wo_h, model._wo_b = (
            model._w_out[:nz],
            model._w_out[nz:-1],
            model._w_out[-1],
        )
        return model

    def _check_arrays(self, a: dict[str, np.ndarray], path: Path) -> None:
        nz = self.n_feature_groups * self.nodes_per_group
        m = self.n_enhancement
        cols = nz + m + 1
        d = a["wz"].shape[0] if a["wz"].ndim == 2 else -1
        k = a["w_out"].shape[1] if a["w_out"].ndim == 2 else -1
        want = {
            "wz": (d, nz),
            "bz": (nz,),
            "wh": (nz, m),
            "bh": (m,),
            "w_out": (cols, k),
            "gram": (cols, cols),
            "cross": (cols, k),
            "x_mean": (d,),
            "x_std": (d,),
        }
        for name, shape in want.items():
            if d < 1 or k < 1 or a[name].shape != shape:
                raise ValueError(
                    f"{path}: array {name} has shape {a[name].shape}, expected {shape}"
                )
            if not np.isfinite(a[name]).all():
                raise ValueError(f"{path}: array {name} contains NaN or inf")
