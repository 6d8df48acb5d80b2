"""Damping adaptation for bilateral mirror training, docs/adaptation.md section 4.

Damping values are in N·s/mm with speeds in mm/s (the source's device range is
0.001–0.015 N·s/mm, i.e. 1–15 N·s/m). Only the impaired handle's damping is
adapted; the healthy handle's damping is left as it is in the state.

Once per window (default 1 s) the law computes the kinematic features of both
sides (eq. 1.1), normalizes them, measures the dissimilarity L (eq. 1.2) and
takes a damping step Δk, either predicted by a Broad Learning System from
``X^H − X^I`` (eq. 4.1) or by the fixed-step rule (eq. 4.2). The step is
saturated (eq. 4.3), decayed while L is below a threshold (eq. 4.4), clamped to
the device range (eq. 4.6) and spread over the next window in logarithmically
interpolated sub-steps (eq. 4.5).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.special
import scipy.stats

from adaptation._common import check_finite, check_int, finite_array, window_ticks
from adaptation.bls import BroadLearningSystem
from adaptation.engine import Performance
from adaptation.performance import dissimilarity, kinematic_features
from adaptation.state import AdaptState

METHODS = ("bls", "fixed-step", "none")
SIGNAL_HEALTHY = "speed_healthy"
SIGNAL_IMPAIRED = "speed_impaired"
#: fewest valid samples in a window for a damping decision
MIN_WINDOW_SAMPLES = 3
#: normalized features are clipped to ±Z_CLIP standard deviations
Z_CLIP = 1e3
#: floor of the relative-feature scale when no normalizer is given (feature units)
REL_FLOOR = 1e-9


@dataclass(frozen=True)
class DampingParams:
    """Parameters of the damping law (eq. 4.1–4.6). Damping in N·s/mm.

    Attributes:
        window_s: decision window T, s (> 0).
        method: "bls" (learned step, eq. 4.1), "fixed-step" (eq. 4.2) or "none"
            (measure only, never change damping).
        fixed_step: Δk′ of the fixed-step rule, N·s/mm (≥ 0).
        dk_limit: saturation |Δk| ≤ Δk_limit, N·s/mm (≥ 0).
        c: log-interpolation sharpness c, 1/(N·s/mm) (> 0).
        num_substeps: sub-steps per window, in [1, 10000].
        decay: δ, step multiplier while L < threshold, in [0, 1].
        threshold: dissimilarity threshold of the decay (≥ 0, dimensionless, on the
            scale of L over the normalized features in use: eq. 4.7's z-scores by default).
        k_min: lowest damping, N·s/mm.
        k_max: highest damping, N·s/mm.
    """

    window_s: float = 1.0
    method: str = "bls"
    fixed_step: float = 0.0005
    dk_limit: float = 0.003
    c: float = 1000.0
    num_substeps: int = 10
    decay: float = 0.001
    threshold: float = 0.5
    k_min: float = 0.001
    k_max: float = 0.015

    def __post_init__(self) -> None:
        check_finite(self.window_s, "window_s", lo=1e-6)
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
        check_finite(self.fixed_step, "fixed_step", lo=0.0)
        check_finite(self.dk_limit, "dk_limit", lo=0.0)
        check_finite(self.c, "c", lo=1e-12)
        check_int(self.num_substeps, "num_substeps", hi=10_000)
        check_finite(self.decay, "decay", lo=0.0, hi=1.0)
        check_finite(self.threshold, "threshold", lo=0.0)
        check_finite(self.k_min, "k_min", lo=0.0)
        check_finite(self.k_max, "k_max", lo=self.k_min)


def fixed_step_delta(x_impaired: object, x_healthy: object, step: float) -> float:
    """Fixed-step rule ``Δk = Δk′ · sign(Σ_i sign(x_i^I − x_i^H))`` in N·s/mm (eq. 4.2).

    The features vote: the step is always ``−Δk′``, 0 or ``+Δk′`` (the source's
    sign takes the values −1 and +1), never a multiple of Δk′. A faster or
    jerkier impaired side (most features above the healthy side's) raises its
    damping; a tie gives no step.
    """
    xi = finite_array(x_impaired, "x_impaired")
    xh = finite_array(x_healthy, "x_healthy")
    if xi.shape != xh.shape:
        raise ValueError(f"feature vectors differ in length: {xi.shape} vs {xh.shape}")
    step = check_finite(step, "step", lo=0.0)
    return step * float(np.sign(np.sign(xi - xh).sum()))


def saturate(dk: float, limit: float) -> float:
    """Saturation ``sat(Δk) = min(max(Δk, −Δk_limit), Δk_limit)`` (eq. 4.3); ±inf saturate."""
    v = float(dk)
    if math.isnan(v):
        raise ValueError("dk is NaN")
    limit = check_finite(limit, "limit", lo=0.0)
    return min(max(v, -limit), limit)


def log_interpolation(k_i: float, dk: float, num: int, c: float = 1000.0) -> np.ndarray:
    """Logarithmic interpolation of one damping step into ``num`` sub-steps (eq. 4.5).

    ``k_{i+j} = ln(e^{c k_i} + j·stride) / c`` with
    ``stride = (e^{c (k_i + Δk)} − e^{c k_i}) / num`` for j = 1..num, computed in
    the equivalent overflow-free form ``k_i + log1p(j·expm1(c Δk)/num) / c``.
    The last value is ``k_i + Δk``. Returns the ``num`` values, N·s/mm.
    """
    k_i = check_finite(k_i, "k_i")
    dk = check_finite(dk, "dk")
    c = check_finite(c, "c", lo=1e-12)
    num = check_int(num, "num")
    if dk == 0.0:
        return np.full(num, k_i)
    j = np.arange(1, num + 1, dtype=np.float64)
    if c * dk < 700.0:
        # a large fall rounds expm1 to −1: log1p(−1) = −inf at j = num, replaced below
        with np.errstate(divide="ignore"):
            out = k_i + np.log1p(j * (math.expm1(c * dk) / num)) / c
    else:
        # e^{c dk} would overflow: ln(1 + j g / num) = c dk + ln(j / num) to double precision
        out = k_i + dk + np.log(j / num) / c
    out[-1] = k_i + dk
    return out


class FeatureNormalizer:
    """Box-Cox transform then z-score of each feature (eq. 4.7).

    Per feature j: ``u = x + o_j`` with ``o_j = 1 − min_j`` over the fit data (so
    u ≥ 1 there; later values are floored at 1e-6), ``b = (u^λ_j − 1)/λ_j`` (``ln u``
    for λ_j = 0) with λ_j by maximum likelihood (scipy), then
    ``z = (b − μ_j)/s_j`` clipped to ±``Z_CLIP``.
    """

    def __init__(self) -> None:
        self.offset: np.ndarray | None = None
        self.lam: np.ndarray | None = None
        self.mean: np.ndarray | None = None
        self.std: np.ndarray | None = None

    @property
    def fitted(self) -> bool:
        return self.offset is not None

    def fit(self, features: object) -> FeatureNormalizer:
        """Fit on (N, d) raw features (both sides stacked); ValueError if not finite."""
        f = finite_array(features, "features", ndim=2)
        offset = 1.0 - f.min(axis=0)
        with np.errstate(over="ignore"):
            shifted = f + offset
        # a fitted normalizer must stay finite, or its saved bundle would not load (from_dict)
        if not (np.isfinite(offset).all() and np.isfinite(shifted).all()):
            raise ValueError("features too large to normalize (the Box-Cox shift overflows)")
        lam = np.ones(f.shape[1])
        for j in range(f.shape[1]):
            u = shifted[:, j]
            if np.ptp(u) > 0 and u.size >= 2:
                try:
                    lj = float(scipy.stats.boxcox_normmax(u, method="mle"))
                except (ValueError, FloatingPointError, RuntimeError):
                    lj = 1.0
                lam[j] = min(max(lj, -5.0), 5.0) if math.isfinite(lj) else 1.0
        self.offset, self.lam = offset, lam
        self.mean = np.zeros(f.shape[1])
        self.std = np.ones(f.shape[1])
        with np.errstate(over="ignore", invalid="ignore"):
            b = self._boxcox(f)
            mean = b.mean(axis=0)
            std = b.std(axis=0)
        std[~(std > 0)] = 1.0
        if not (np.isfinite(mean).all() and np.isfinite(std).all()):
            self.offset = self.lam = self.mean = self.std = None
            raise ValueError("features too large to normalize (the Box-Cox transform overflows)")
        self.mean, self.std = mean, std
        return self

    def _boxcox(self, f: np.ndarray) -> np.ndarray:
        u = np.maximum(f + self.offset, 1e-6)
        with np.errstate(over="ignore", invalid="ignore"):
            return scipy.special.boxcox(u, self.lam)

    def transform(self, features: object) -> np.ndarray:
        """Normalize (d,) or (N, d) raw features; output has the input's shape."""
        if not self.fitted:
            raise RuntimeError("FeatureNormalizer is not fitted: call fit() first")
        f = np.asarray(features, dtype=np.float64)
        if f.shape[-1:] != self.offset.shape or f.ndim not in (1, 2):
            raise ValueError(f"features must have {self.offset.size} columns, got {f.shape}")
        if not np.isfinite(f).all():
            raise ValueError("features contain NaN or inf")
        z = (self._boxcox(f) - self.mean) / self.std
        return np.clip(np.nan_to_num(z, nan=0.0, posinf=Z_CLIP, neginf=-Z_CLIP), -Z_CLIP, Z_CLIP)

    def to_dict(self) -> dict:
        if not self.fitted:
            raise RuntimeError("FeatureNormalizer is not fitted")
        return {
            "offset": self.offset.tolist(),
            "lam": self.lam.tolist(),
            "mean": self.mean.tolist(),
            "std": self.std.tolist(),
        }

    @classmethod
    def from_dict(cls, data: Mapping) -> FeatureNormalizer:
        """Rebuild from :meth:`to_dict`; malformed data raises ValueError."""
        try:
            arrays = {k: np.asarray(data[k], dtype=np.float64) for k in ("offset", "lam", "mean")}
            arrays["std"] = np.asarray(data["std"], dtype=np.float64)
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"bad FeatureNormalizer data: {exc}") from None
        shapes = {a.shape for a in arrays.values()}
        if len(shapes) != 1 or arrays["offset"].ndim != 1 or arrays["offset"].size == 0:
            raise ValueError(f"FeatureNormalizer arrays must be 1-D of one length, got {shapes}")
        if not all(np.isfinite(a).all() for a in arrays.values()) or (arrays["std"] <= 0).any():
            raise ValueError("FeatureNormalizer data must be finite with positive std")
        out = cls()
        out.offset, out.lam, out.mean, out.std = (
            arrays["offset"],
            arrays["lam"],
            arrays["mean"],
            arrays["std"],
        )
        return out


def normalize_pair(
    f_healthy: object, f_impaired: object, normalizer: FeatureNormalizer | None
) -> tuple[np.ndarray, np.ndarray]:
    """Normalized (healthy, impaired) features of one window or of (N, d) rows.

    With a fitted normalizer: eq. 4.7. Without: each feature divided by the
    larger magnitude of the two sides (relative features in [0, 1], eq. 4.8).
    """
    fh = finite_array(f_healthy, "features_healthy", ndim=None)
    fi = finite_array(f_impaired, "features_impaired", ndim=None)
    if fh.shape != fi.shape:
        raise ValueError(f"feature shapes differ: {fh.shape} vs {fi.shape}")
    if normalizer is not None:
        return normalizer.transform(fh), normalizer.transform(fi)
    scale = np.maximum(np.maximum(np.abs(fh), np.abs(fi)), REL_FLOOR)
    return fh / scale, fi / scale


#: the most steps a pre-train sweep may have (71 by default; 10⁴ steps of 5 s are 14 h)
MAX_SWEEP_STEPS = 10_000


def sweep_schedule(
    k_start: float = 0.001, k_stop: float = 0.015, step: float = 0.0002, hold_s: float = 5.0
) -> np.ndarray:
    """Pre-train sweep of the impaired damping (eq. 4.9).

    Returns an (n, 2) array of rows ``(start time s, k N·s/mm)``: k from
    ``k_start`` to ``k_stop`` (inclusive) in ``step`` increments, each held
    ``hold_s`` seconds. The sweep lasts ``n·hold_s`` s (71 steps, 355 s by default).

    Raises:
        ValueError: a bound that is not finite, or more than
            :data:`MAX_SWEEP_STEPS` steps (a range that would fill the memory).
    """
    k_start = check_finite(k_start, "k_start", lo=0.0)
    k_stop = check_finite(k_stop, "k_stop", lo=k_start)
    step = check_finite(step, "step", lo=1e-12)
    hold_s = check_finite(hold_s, "hold_s", lo=1e-9)
    steps = math.floor((k_stop - k_start) / step + 1e-9) + 1
    if steps > MAX_SWEEP_STEPS:
        raise ValueError(
            f"sweep_schedule: {steps:.3g} steps from k_start {k_start:g} to k_stop {k_stop:g} "
            f"by {step:g}; at most {MAX_SWEEP_STEPS} (a larger step or a narrower range)"
        )
    i = np.arange(int(steps), dtype=np.float64)
    return np.column_stack([i * hold_s, np.round(k_start + i * step, 12)])


def build_training_set(
    features_healthy: object,
    features_impaired: object,
    k_impaired: object,
    k_star: float | object,
) -> tuple[np.ndarray, np.ndarray]:
    """Training pairs of the BLS step model (eq. 4.10).

    Args:
        features_healthy, features_impaired: (N, d) normalized features per window.
        k_impaired: (N,) impaired damping of each window, N·s/mm.
        k_star: damping of least dissimilarity (scalar or (N,)), N·s/mm.

    Returns:
        ``X = X^H − X^I`` (N, d) and ``y = k* − k^I`` (N,).
    """
    fh = finite_array(features_healthy, "features_healthy", ndim=2)
    fi = finite_array(features_impaired, "features_impaired", ndim=2)
    if fh.shape != fi.shape:
        raise ValueError(f"feature shapes differ: {fh.shape} vs {fi.shape}")
    k = finite_array(k_impaired, "k_impaired")
    if k.size != fh.shape[0]:
        raise ValueError(f"k_impaired needs {fh.shape[0]} values, got {k.size}")
    ks = finite_array(np.broadcast_to(np.asarray(k_star, dtype=float), k.shape), "k_star")
    return fh - fi, ks - k


def least_dissimilarity_damping(dissim: object, k_impaired: object) -> float:
    """k*: the swept damping whose windows have the lowest mean dissimilarity L (eq. 4.10)."""
    d = finite_array(dissim, "dissimilarity")
    k = finite_array(k_impaired, "k_impaired")
    if d.shape != k.shape:
        raise ValueError("one dissimilarity per window and k value is needed")
    levels, inv = np.unique(k, return_inverse=True)
    mean = np.bincount(inv, weights=d) / np.bincount(inv)
    return float(levels[int(np.argmin(mean))])


@dataclass
class DampingModel:
    """A trained step model: the BLS, its normalizer and the sweep's k*."""

    model: BroadLearningSystem
    normalizer: FeatureNormalizer
    k_star: float


def train_damping_model(
    features_healthy: object,
    features_impaired: object,
    k_impaired: object,
    *,
    seed: int = 0,
    **bls_kwargs: object,
) -> DampingModel:
    """Train the BLS step model from a pre-train sweep (eq. 4.7, 4.10, section 5).

    Args:
        features_healthy, features_impaired: (N, 3) raw kinematic features per window.
        k_impaired: (N,) impaired damping during each window, N·s/mm.
        seed: BLS seed; ``bls_kwargs`` go to :class:`BroadLearningSystem`.
    """
    fh = finite_array(features_healthy, "features_healthy", ndim=2)
    fi = finite_array(features_impaired, "features_impaired", ndim=2)
    norm = FeatureNormalizer().fit(np.vstack([fh, fi]))
    xh, xi = norm.transform(fh), norm.transform(fi)
    dis = ((xi - xh) ** 2).sum(axis=1)
    k_star = least_dissimilarity_damping(dis, k_impaired)
    x, y = build_training_set(xh, xi, k_impaired, k_star)
    kwargs = {"n_feature_groups": 5, "nodes_per_group": 8, "n_enhancement": 60, "reg": 1e-4}
    kwargs.update(bls_kwargs)
    model = BroadLearningSystem(seed=seed, **kwargs).fit(x, y)
    return DampingModel(model, norm, k_star)


class _SpeedWindow:
    """Per-tick accumulation of both sides' speeds (Python lists: cheap appends)."""

    __slots__ = ("healthy", "impaired", "ticks")

    def __init__(self) -> None:
        self.healthy: list[float] = []
        self.impaired: list[float] = []
        self.ticks = 0

    def add(self, perf: Performance) -> None:
        self.ticks += 1
        if not perf.valid:
            return
        sig = perf.signals
        h = sig.get(SIGNAL_HEALTHY)
        i = sig.get(SIGNAL_IMPAIRED)
        if h is None or i is None:
            return
        h, i = float(h), float(i)
        if math.isfinite(h) and math.isfinite(i):
            self.healthy.append(h)
            self.impaired.append(i)

    def clear(self) -> None:
        self.healthy.clear()
        self.impaired.clear()
        self.ticks = 0


def _damping_pair(state: AdaptState) -> tuple[float, float]:
    d = state.damping
    if len(d) != 2:
        raise ValueError(f"the damping channel needs (healthy, impaired), got {len(d)} values")
    return float(d[0]), float(d[1])


class DampingLaw:
    """Window-by-window damping adaptation of the impaired handle (section 4); a :class:`Law`.

    Each tick consumes ``perf.signals["speed_healthy"]`` and
    ``perf.signals["speed_impaired"]`` (mm/s); invalid or non-finite ticks are
    skipped but still count towards the window. At each window end it decides
    a step and spreads its log-interpolated sub-steps over the next window,
    returning ``{"damping": (k_healthy, k_impaired)}`` on the ticks where the
    impaired damping changes, otherwise ``{}``.

    With ``method="bls"`` and no ``model``, the fixed-step rule is used and
    each history entry says so (``"method": "fixed-step"``).

    Attributes:
        last_dissimilarity: L of the latest window (None before the first).
        history: per-window dicts (t, features, L, dk_raw, dk, k_from, k_to, method),
            the last ``max_history`` windows.
    """

    def __init__(
        self,
        params: DampingParams | None = None,
        model: BroadLearningSystem | None = None,
        normalizer: FeatureNormalizer | None = None,
        *,
        max_history: int = 100_000,
    ) -> None:
        self.params = params or DampingParams()
        if model is not None and not model.fitted:
            raise ValueError("the damping model must be fitted")
        if normalizer is not None and not normalizer.fitted:
            raise ValueError("the feature normalizer must be fitted")
        self.model = model
        self.normalizer = normalizer
        if self.params.method == "bls" and model is not None and model.n_inputs != 3:
            raise ValueError(f"the damping model takes 3 features, not {model.n_inputs}")
        self.method = (
            "fixed-step" if self.params.method == "bls" and model is None else self.params.method
        )
        self._max_history = check_int(max_history, "max_history", hi=10_000_000)
        self.reset()

    def reset(self) -> None:
        self._win = _SpeedWindow()
        self._dt = 0.0
        self._n = 0
        self._plan: deque[tuple[int, float]] = deque()
        self._since = 0
        self._t = 0.0
        self.last_dissimilarity: float | None = None
        self.history: deque[dict] = deque(maxlen=self._max_history)

    def update(
        self, state: AdaptState, perf: Performance, dt: float
    ) -> Mapping[str, tuple[float, ...]]:
        if dt != self._dt:
            self._n = window_ticks(self.params.window_s, dt)
            self._dt = dt
        self._t += dt
        k_h, k_now = _damping_pair(state)
        self._win.add(perf)
        self._since += 1
        changed = False
        plan = self._plan
        while plan and plan[0][0] <= self._since:
            k_now = plan.popleft()[1]
            changed = True
        if self._win.ticks >= self._n:
            self._decide(k_now)
            while plan and plan[0][0] <= 0:
                k_now = plan.popleft()[1]
                changed = True
        if changed:
            return {"damping": (k_h, k_now)}
        return {}

    def decide(self, speed_healthy: object, speed_impaired: object, k_now: float, fs: float):
        """One full damping decision for one window (eq. 1.1, 1.2, 4.1–4.6).

        Returns the window's history entry; ``"plan"`` holds the sub-step values.
        """
        p = self.params
        fh = kinematic_features(speed_healthy, fs)
        fi = kinematic_features(speed_impaired, fs)
        xh, xi = normalize_pair(fh, fi, self.normalizer)
        dis = dissimilarity(xi, xh)
        if self.method == "bls":
            dk_raw = float(self.model.predict(np.asarray(xh - xi).reshape(1, -1))[0])
        elif self.method == "fixed-step":
            dk_raw = fixed_step_delta(xi, xh, p.fixed_step)
        else:
            dk_raw = 0.0
        dk = saturate(dk_raw, p.dk_limit)
        decayed = dis < p.threshold
        if decayed:
            dk *= p.decay
        k_from = min(max(k_now, p.k_min), p.k_max)
        k_to = min(max(k_from + dk, p.k_min), p.k_max)
        plan = log_interpolation(k_from, k_to - k_from, p.num_substeps, p.c)
        return {
            "t": self._t,
            "features_healthy": fh,
            "features_impaired": fi,
            "dissimilarity": dis,
            "dk_raw": dk_raw,
            "decayed": decayed,
            "dk": k_to - k_from,
            "k_from": k_from,
            "k_to": k_to,
            "method": self.method,
            "plan": plan,
        }

    def _decide(self, k_now: float) -> None:
        win = self._win
        n = self._n
        self._plan.clear()
        self._since = 0
        if len(win.healthy) < MIN_WINDOW_SAMPLES:
            self.history.append({"t": self._t, "skipped": "too few valid samples"})
            win.clear()
            return
        entry = self.decide(win.healthy, win.impaired, k_now, 1.0 / self._dt)
        win.clear()
        plan = entry.pop("plan")
        self.last_dissimilarity = entry["dissimilarity"]
        self.history.append(entry)
        if entry["k_to"] == k_now:
            return  # nothing to move
        num = plan.size
        # sub-step j = 1..num lands round((j − 1)·n/num) ticks after the decision (the
        # first at once), so the full step is reached before the next decision
        for j, value in enumerate(plan.tolist()):
            self._plan.append((round(j * n / num), value))


class DampingSweepLaw:
    """Pre-train sweep driver and recorder (eq. 4.9); a :class:`Law` on ``damping``.

    Steps the impaired damping along ``schedule`` (rows ``(start s, k)``, see
    :func:`sweep_schedule`), leaves the healthy side as in the state, and
    records the raw kinematic features of both sides for every full window
    of ``window_s`` s inside each hold (windows that straddle a step are
    dropped). ``windows`` lists ``(features_healthy, features_impaired, k)``
    with k the impaired damping the handle really had (the state's, which a
    therapist pin or the channel bounds may make differ from the schedule; a
    window during which it changed is dropped). Whenever the state differs from
    the hold's damping the law asks for it again, so releasing a pin returns the
    handle to the schedule at once. :attr:`done` turns True after the last hold.
    """

    def __init__(self, schedule: np.ndarray | None = None, window_s: float = 1.0) -> None:
        sched = sweep_schedule() if schedule is None else finite_array(schedule, "schedule", ndim=2)
        if sched.shape[1] != 2 or (np.diff(sched[:, 0]) <= 0).any():
            raise ValueError("schedule rows must be (start time s, k) with increasing times")
        self.schedule = sched
        self.window_s = check_finite(window_s, "window_s", lo=1e-6)
        hold = np.diff(sched[:, 0])
        self._end = float(sched[-1, 0] + (hold[-1] if hold.size else self.window_s))
        self.reset()

    def reset(self) -> None:
        self._t = 0.0
        self._idx = -1
        self._win = _SpeedWindow()
        self._win_k = math.nan
        self._dt = 0.0
        self._n = 0
        self.windows: list[tuple[tuple[float, float, int], tuple[float, float, int], float]] = []

    @property
    def done(self) -> bool:
        return self._t >= self._end - 1e-9

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(features_healthy (N, 3), features_impaired (N, 3), k (N,)) of the recorded windows."""
        if not self.windows:
            return np.empty((0, 3)), np.empty((0, 3)), np.empty(0)
        fh, fi, k = zip(*self.windows, strict=True)
        return np.array(fh, dtype=float), np.array(fi, dtype=float), np.array(k, dtype=float)

    def update(
        self, state: AdaptState, perf: Performance, dt: float
    ) -> Mapping[str, tuple[float, ...]]:
        if dt != self._dt:
            self._n = window_ticks(self.window_s, dt)
            self._dt = dt
        k_h, k_state = _damping_pair(state)
        t = self._t
        self._t += dt
        if t >= self._end - 1e-9:
            return {}
        idx = int(np.searchsorted(self.schedule[:, 0], t + 1e-9, side="right")) - 1
        idx = max(idx, 0)
        k = float(self.schedule[idx, 1])
        if idx != self._idx:
            self._idx = idx
            self._win.clear()
            self._win_k = math.nan
            # the first tick of a hold runs at the new damping: record from the next one
            return {"damping": (k_h, k)}
        if k_state != self._win_k:
            # the damping changed under the window (a pin, or its first tick): start over
            self._win.clear()
            self._win_k = k_state
        self._win.add(perf)
        if self._win.ticks >= self._n:
            if len(self._win.healthy) >= MIN_WINDOW_SAMPLES:
                fs = 1.0 / dt
                self.windows.append(
                    (
                        kinematic_features(self._win.healthy, fs),
                        kinematic_features(self._win.impaired, fs),
                        k_state,
                    )
                )
            self._win.clear()
        # hold the schedule: after an unpin the handle returns to the hold's damping
        return {"damping": (k_h, k)} if k_state != k else {}


def speeds_to_windows(
    speeds: Sequence[float], fs: float, window_s: float = 1.0
) -> list[tuple[float, float, int]]:
    """Kinematic features of consecutive full windows of a speed trace (eq. 1.1)."""
    s = finite_array(speeds, "speeds", allow_empty=True)
    n = window_ticks(window_s, 1.0 / check_finite(fs, "fs", lo=1e-9))
    return [kinematic_features(s[i : i + n], fs) for i in range(0, s.size - n + 1, n)]
