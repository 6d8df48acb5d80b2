"""sEMG window features, vectorised over windows and channels.

Every function takes windows ``w`` of shape (n_windows, N, channels) (N
samples per window) and returns (n_windows, channels) or, for the AR
coefficients, (n_windows, channels, order). With ``x_i`` the samples of one
channel in one window (i = 1..N):

- MAV  = (1/N) Σ |x_i|                                  (mean absolute value)
- RMS  = sqrt((1/N) Σ x_i²)
- WL   = Σ_{i=1}^{N-1} |x_{i+1} − x_i|                   (waveform length)
- ZC   = #{i : x_i·x_{i+1} < 0 and |x_i − x_{i+1}| >= thr}   (zero crossings)
- SSC  = #{i = 2..N-1 : (x_i − x_{i−1})·(x_i − x_{i+1}) > thr} (slope sign changes)
- WAMP = #{i : |x_i − x_{i+1}| >= thr}                   (Willison amplitude)
- AR   = a_1..a_p of x_i = Σ_k a_k x_{i−k} + e_i, Yule–Walker (biased
  autocorrelation of the mean-removed window, Levinson–Durbin)
- MNF  = Σ f_j P_j / Σ P_j                               (mean frequency, Hz)
- MDF  = the lowest f_j with Σ_{j' <= j} P_j' >= ½ Σ P_j (median frequency, Hz)

where P_j = |rfft(x − mean x)|_j² is the periodogram at f_j = j·rate/N.
Thresholds are in the signal's units (after filtering) and must be >= 0.

Feature sets (names used by the pipeline): see :data:`FEATURE_SETS`.

The functions below are the vectorised statement of these definitions.
:func:`extract` computes the time-domain ones (and their logs) for all
windows and channels in one compiled pass,
:func:`adaptation.emg.kernels.time_domain_features` (~4 µs for a 1200 Hz
streaming window instead of ~45 µs of small numpy calls). It sums each
window's samples in order, as numpy does for C-ordered windows, so the values
are these functions' to the last bit there (to rounding, ~1e-15 relative, where
numpy sums pairwise); the counts are exact and the log is numpy's. The
offline and the streaming paths both go through it, so they agree exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from adaptation.emg import kernels

#: Feature names per set. "hudgins" is the classic MAV/WL/ZC/SSC set.
FEATURE_SETS: dict[str, tuple[str, ...]] = {
    "hudgins": ("mav", "wl", "zc", "ssc"),
    "td": ("mav", "rms", "wl", "zc", "ssc", "wamp"),
    "td_ar": ("mav", "rms", "wl", "zc", "ssc", "wamp", "ar"),
    "full": ("mav", "rms", "wl", "zc", "ssc", "wamp", "ar", "mnf", "mdf"),
    "loghudgins": ("logmav", "logwl", "zc", "ssc"),
    "logtd_ar": ("logmav", "logrms", "logwl", "zc", "ssc", "wamp", "ar"),
    "logfull": ("logmav", "logrms", "logwl", "zc", "ssc", "wamp", "ar", "mnf", "mdf"),
}
KNOWN_FEATURES = (
    "mav", "rms", "wl", "zc", "ssc", "wamp", "ar", "mnf", "mdf", "logmav", "logrms", "logwl",
)  # fmt: skip
#: Floor inside the log features (signal units), so a flat channel gives a finite value.
LOG_FLOOR = 1e-3
#: Features computed by the compiled time-domain pass, with their kernel codes.
TD_CODES: dict[str, int] = {
    "mav": kernels.TD_MAV,
    "rms": kernels.TD_RMS,
    "wl": kernels.TD_WL,
    "zc": kernels.TD_ZC,
    "ssc": kernels.TD_SSC,
    "wamp": kernels.TD_WAMP,
    "logmav": kernels.TD_LOGMAV_ARG,
    "logrms": kernels.TD_LOGRMS_ARG,
    "logwl": kernels.TD_LOGWL_ARG,
}
LOG_FEATURES = ("logmav", "logrms", "logwl")


def _check(w: np.ndarray) -> np.ndarray:
    w = np.asarray(w, dtype=np.float64)
    if w.ndim != 3 or w.shape[1] < 2:
        raise ValueError(f"expected windows (n, N >= 2, channels), got shape {w.shape}")
    return w


def mav(w: np.ndarray) -> np.ndarray:
    return np.abs(_check(w)).mean(axis=1)


def rms(w: np.ndarray) -> np.ndarray:
    w = _check(w)
    return np.sqrt(np.einsum("nic,nic->nc", w, w) / w.shape[1])


def waveform_length(w: np.ndarray) -> np.ndarray:
    return np.abs(np.diff(_check(w), axis=1)).sum(axis=1)


def zero_crossings(w: np.ndarray, threshold: float = 0.0) -> np.ndarray:
    w = _check(w)
    a, b = w[:, :-1], w[:, 1:]
    return ((a * b < 0) & (np.abs(a - b) >= threshold)).sum(axis=1).astype(np.float64)


def slope_sign_changes(w: np.ndarray, threshold: float = 0.0) -> np.ndarray:
    w = _check(w)
    mid = w[:, 1:-1]
    prod = (mid - w[:, :-2]) * (mid - w[:, 2:])
    return (prod > threshold).sum(axis=1).astype(np.float64)


def willison_amplitude(w: np.ndarray, threshold: float = 0.0) -> np.ndarray:
    return (np.abs(np.diff(_check(w), axis=1)) >= threshold).sum(axis=1).astype(np.float64)


def ar_coefficients(w: np.ndarray, order: int = 4) -> np.ndarray:
    """Yule–Walker AR coefficients (n, channels, order) by Levinson–Durbin.

    A window with no variance gets all-zero coefficients.
    """
    w = _check(w)
    if not 1 <= order < w.shape[1]:
        raise ValueError(f"AR order must be in [1, {w.shape[1] - 1}], got {order}")
    x = w - w.mean(axis=1, keepdims=True)
    n = x.shape[1]
    # biased autocorrelation r_0..r_p, shape (n_win, channels, p + 1)
    r = np.stack(
        [np.einsum("nic,nic->nc", x[:, : n - k], x[:, k:]) / n for k in range(order + 1)],
        axis=-1,
    )
    flat = r[..., 0] <= 1e-12 * (1.0 + np.abs(r[..., 0]).max(initial=0.0))
    r0 = np.where(flat, 1.0, r[..., 0])
    a = np.zeros(r.shape[:-1] + (order,))
    err = r0.copy()
    for m in range(order):
        # reflection coefficient k = (r_{m+1} − Σ_{j<m} a_j r_{m−j}) / err
        acc = r[..., m + 1] - np.einsum("ncj,ncj->nc", a[..., :m], r[..., m:0:-1])
        k = np.where(err > 0, acc / np.where(err > 0, err, 1.0), 0.0)
        prev = a[..., :m].copy()
        a[..., :m] = prev - k[..., None] * prev[..., ::-1]
        a[..., m] = k
        err = err * (1.0 - k * k)
    a[flat] = 0.0
    return a


def _periodogram(w: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    x = w - w.mean(axis=1, keepdims=True)
    power = np.abs(np.fft.rfft(x, axis=1)) ** 2  # (n, bins, channels)
    freqs = np.fft.rfftfreq(w.shape[1], d=1.0 / rate_hz)
    return freqs, power


def mean_frequency(w: np.ndarray, rate_hz: float) -> np.ndarray:
    """Σ f P / Σ P in Hz; 0 for a window without power."""
    freqs, p = _periodogram(_check(w), rate_hz)
    total = p.sum(axis=1)
    return np.where(total > 0, np.einsum("j,njc->nc", freqs, p) / np.where(total > 0, total, 1), 0)


def median_frequency(w: np.ndarray, rate_hz: float) -> np.ndarray:
    """The lowest bin frequency where the cumulative power reaches half, Hz; 0 if no power."""
    freqs, p = _periodogram(_check(w), rate_hz)
    cum = np.cumsum(p, axis=1)
    total = cum[:, -1:, :]
    idx = (cum >= 0.5 * total * (1 - 1e-12)).argmax(axis=1)  # rounding: half is half
    return np.where(total[:, 0, :] > 0, freqs[idx], 0.0)


@dataclass(frozen=True)
class FeatureConfig:
    """Which features, with which thresholds.

    Attributes:
        names: feature names, in output order (see :data:`KNOWN_FEATURES`).
        rate_hz: sample rate, Hz (frequency features).
        zc_threshold, ssc_threshold, wamp_threshold: in signal units (>= 0).
        ar_order: number of AR coefficients per channel.
    """

    names: tuple[str, ...]
    rate_hz: float
    zc_threshold: float = 1.0
    ssc_threshold: float = 1.0
    wamp_threshold: float = 2.0
    ar_order: int = 4

    def __post_init__(self) -> None:
        unknown = [n for n in self.names if n not in KNOWN_FEATURES]
        if unknown or not self.names:
            raise ValueError(f"unknown features {unknown}; known: {', '.join(KNOWN_FEATURES)}")
        if min(self.zc_threshold, self.ssc_threshold, self.wamp_threshold) < 0:
            raise ValueError("feature thresholds must be >= 0")

    @classmethod
    def named(cls, feature_set: str, rate_hz: float, **kwargs: float) -> FeatureConfig:
        if feature_set not in FEATURE_SETS:
            raise ValueError(
                f"unknown feature set {feature_set!r}; known: {', '.join(FEATURE_SETS)}"
            )
        return cls(FEATURE_SETS[feature_set], rate_hz, **kwargs)  # type: ignore[arg-type]

    def width(self, n_channels: int) -> int:
        per = sum(self.ar_order if n == "ar" else 1 for n in self.names)
        return per * n_channels


@dataclass(frozen=True)
class _Plan:
    """Where each feature of a configuration goes in :func:`extract`'s output."""

    width: int
    codes: np.ndarray  # kernel codes of the time-domain features, (k,) int64
    columns: np.ndarray  # their first columns, (k,) int64
    log_spans: tuple[tuple[int, int], ...]  # column ranges holding log arguments
    others: tuple[tuple[str, int, int], ...]  # (name, first, end) of the rest


@lru_cache(maxsize=64)
def _plan(config: FeatureConfig, n_channels: int) -> _Plan:
    codes, columns, others = [], [], []
    spans: list[list[int]] = []
    col = 0
    for name in config.names:
        end = col + (config.ar_order if name == "ar" else 1) * n_channels
        if name in TD_CODES:
            codes.append(TD_CODES[name])
            columns.append(col)
            if name in LOG_FEATURES:
                if spans and spans[-1][1] == col:
                    spans[-1][1] = end  # adjacent logs: one np.log call
                else:
                    spans.append([col, end])
        else:
            others.append((name, col, end))
        col = end
    return _Plan(
        col,
        np.array(codes, dtype=np.int64),
        np.array(columns, dtype=np.int64),
        tuple((a, b) for a, b in spans),
        tuple(others),
    )


def extract(windows: np.ndarray, config: FeatureConfig) -> np.ndarray:
    """Feature matrix (n_windows, F): the features of ``config`` for every channel.

    Column order: for each feature name in order, its value per channel
    (AR: channel-major, ``order`` coefficients per channel).
    """
    w = _check(windows)
    n = w.shape[0]
    plan = _plan(config, w.shape[2])
    out = np.empty((n, plan.width))
    if plan.codes.size:
        kernels.time_domain_features(
            w,
            plan.codes,
            plan.columns,
            config.zc_threshold,
            config.ssc_threshold,
            config.wamp_threshold,
            LOG_FLOOR,
            out,
        )
    for a, b in plan.log_spans:
        block = out[:, a:b]
        np.log(block, out=block)
    for name, a, b in plan.others:
        if name == "ar":
            out[:, a:b] = ar_coefficients(w, config.ar_order).reshape(n, b - a)
        elif name == "mnf":
            out[:, a:b] = mean_frequency(w, config.rate_hz)
        elif name == "mdf":
            out[:, a:b] = median_frequency(w, config.rate_hz)
    return out


def feature_labels(config: FeatureConfig, n_channels: int) -> list[str]:
    """Column names of :func:`extract`'s output, e.g. ``mav[ch1]``, ``ar2[ch3]``."""
    out: list[str] = []
    for name in config.names:
        if name == "ar":
            out += [
                f"ar{k + 1}[ch{c + 1}]" for c in range(n_channels) for k in range(config.ar_order)
            ]
        else:
            out += [f"{name}[ch{c + 1}]" for c in range(n_channels)]
    return out
