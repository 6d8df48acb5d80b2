"""Performance measures: kinematic features, dissimilarity, SPARC, normalized metrics.

Pure numpy/scipy. Equation numbers refer to ``docs/adaptation.md`` (section 1).
Every function raises :class:`ValueError` with a clear message on empty, NaN or
inf input instead of returning NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from adaptation._common import check_finite, finite_array

#: fraction of the maximum peak a speed peak must exceed to be counted (eq. 1.1)
PEAK_FRACTION = 0.10


def _local_maxima(s: np.ndarray) -> np.ndarray:
    """Indices of interior local maxima; a flat top counts once (its first sample)."""
    n = s.size
    if n < 3:
        return np.empty(0, dtype=np.intp)
    d = np.diff(s)
    # drop flat steps so a plateau between a rise and a fall counts as one peak
    nz = np.flatnonzero(d)
    if nz.size < 2:
        return np.empty(0, dtype=np.intp)
    sign = np.sign(d[nz])
    turn = np.flatnonzero((sign[:-1] > 0) & (sign[1:] < 0))
    return nz[turn] + 1


def kinematic_features(speed: np.ndarray, fs: float) -> tuple[float, float, int]:
    """Kinematic features of one window of speed samples (eq. 1.1).

    Args:
        speed: speed samples over the window, any unit (mm/s in the mirror game);
            signed values are taken as magnitudes ``|v|``.
        fs: sampling rate in Hz (> 0).

    Returns:
        ``(mean speed, maximum peak speed, number of peaks)``: the mean of ``|v|``;
        the maximum of ``|v|`` over the window (a window cut from a movement may
        hold its highest speed at an edge); the number of interior local maxima
        (a flat top counts once) strictly above ``PEAK_FRACTION`` times that maximum.
    """
    check_finite(fs, "fs", lo=math.ulp(0.0))
    s = np.abs(finite_array(speed, "speed"))
    peak = float(s.max())
    # mean of s/peak, rescaled: a plain sum of speeds near the float limit overflows to inf
    mean = min(float((s / peak).mean()) * peak, peak) if peak > 0.0 else 0.0
    idx = _local_maxima(s)
    n_peaks = int(np.count_nonzero(s[idx] > PEAK_FRACTION * peak)) if idx.size else 0
    return mean, peak, n_peaks


def dissimilarity(x_impaired: np.ndarray, x_healthy: np.ndarray) -> float:
    """Dissimilarity ``L = Σ_i (x_i^I − x_i^H)²`` of two normalized feature vectors (eq. 1.2).

    Both vectors must have the same length (dimensionless normalized features).
    ValueError when L overflows (features that are not normalized).
    """
    xi = finite_array(x_impaired, "x_impaired")
    xh = finite_array(x_healthy, "x_healthy")
    if xi.shape != xh.shape:
        raise ValueError(f"feature vectors differ in length: {xi.shape} vs {xh.shape}")
    d = xi - xh
    with np.errstate(over="ignore", invalid="ignore"):
        out = float(d @ d)
    if not math.isfinite(out):
        raise ValueError("dissimilarity overflows: are the features normalized?")
    return out


def sparc(
    speed: np.ndarray,
    fs: float,
    padlevel: int = 4,
    fc: float = 10.0,
    amp_th: float = 0.05,
) -> float:
    """Spectral arc length smoothness (SPARC, Balasubramanian et al. 2012), eq. 1.3.

    The speed profile is zero-padded to ``2^(ceil(log2 n) + padlevel)`` points,
    its magnitude spectrum normalized by its maximum, cut at ``fc`` Hz and then
    to the band between the first and last frequencies whose magnitude reaches
    ``amp_th``; SPARC is minus the arc length of that curve with the frequency
    axis normalized by the band width. It is ≤ 0; closer to 0 is smoother. A
    spectrum with a single point in the band gives 0. ValueError when the
    profile is zero everywhere, or when no frequency up to ``fc`` reaches
    ``amp_th`` (a signed velocity oscillating faster than ``fc``: SPARC takes a
    speed, ``|v|``, whose largest spectral component is at 0 Hz).

    Args:
        speed: speed samples (any unit; the measure is scale free).
        fs: sampling rate in Hz.
        padlevel: zero-padding level (≥ 0).
        fc: cut-off frequency in Hz (> 0).
        amp_th: amplitude threshold in (0, 1].
    """
    s = finite_array(speed, "speed")
    check_finite(fs, "fs", lo=math.ulp(0.0))
    check_finite(fc, "fc", lo=math.ulp(0.0))
    check_finite(amp_th, "amp_th", lo=math.ulp(0.0), hi=1.0)
    if int(padlevel) != padlevel or not 0 <= padlevel <= 12:
        raise ValueError(f"padlevel must be an integer in [0, 12], got {padlevel}")
    scale = float(np.abs(s).max())
    if scale <= 0.0:
        raise ValueError("speed is zero everywhere: SPARC is undefined")
    s = s / scale  # scale free; keeps the FFT of speeds near the float limit finite
    nfft = 1 << (math.ceil(math.log2(s.size)) + int(padlevel))
    full = np.abs(np.fft.fft(s, nfft)) if fc >= fs / 2 else np.abs(np.fft.rfft(s, nfft))
    top = full.max()
    if top <= 0.0:
        raise ValueError("speed has no spectral content: SPARC is undefined")
    mag = full / top
    freq = np.arange(mag.size) * (fs / nfft)
    keep = freq <= fc
    f_sel, m_sel = freq[keep], mag[keep]
    above = np.flatnonzero(m_sel >= amp_th)
    if above.size == 0:
        raise ValueError(
            f"no spectral magnitude up to fc = {fc} Hz reaches amp_th = {amp_th}: "
            "SPARC needs a speed profile (|v|), not a signed velocity"
        )
    f_sel = f_sel[above[0] : above[-1] + 1]
    m_sel = m_sel[above[0] : above[-1] + 1]
    if f_sel.size < 2:
        return 0.0
    df = np.diff(f_sel) / (f_sel[-1] - f_sel[0])
    dm = np.diff(m_sel)
    return float(-np.sum(np.sqrt(df * df + dm * dm)))


def normalized_metric(x: float, best: float, worst: float) -> float:
    """Normalized metric ``x* = sat(0, (x_worst − x)/(x_worst − x_best), 1)`` (eq. 1.4).

    1 at (or beyond) ``best``, 0 at (or beyond) ``worst``; works for
    smaller-is-better (best < worst) and larger-is-better (best > worst)
    measures. ``x`` may be ±inf (saturates); NaN or best == worst raise.
    """
    b = check_finite(best, "best")
    w = check_finite(worst, "worst")
    if b == w:
        raise ValueError("best and worst must differ")
    xv = float(x)
    if math.isnan(xv):
        raise ValueError("x is NaN")
    if math.isinf(xv):
        # the sign of (w - x)/(w - b) decides the end it saturates at
        return 1.0 if (xv > 0) == (b > w) else 0.0
    return min(max((w - xv) / (w - b), 0.0), 1.0)


@dataclass(frozen=True)
class SteadyHandBounds:
    """Best/worst values for the steady-hand repetition measures (eq. 1.4, 1.5).

    Attributes (best, worst) pairs, all smaller-is-better:
        translation_rmse: translation RMSE, mm.
        translation_max: maximum translation error, mm (reported, not in eq. 1.5).
        rotation_rmse: rotation RMSE, degrees.
        time: completion time, s.
    """

    translation_rmse: tuple[float, float] = (1.0, 2.4)
    translation_max: tuple[float, float] = (2.8, 4.0)
    rotation_rmse: tuple[float, float] = (20.0, 57.0)
    time: tuple[float, float] = (54.0, 121.0)


def repetition_performance(
    translation_rmse_mm: float,
    rotation_rmse_deg: float,
    time_s: float,
    bounds: SteadyHandBounds | None = None,
) -> float:
    """Performance of one steady-hand repetition in [0, 1] (eq. 1.5).

    The mean of the normalized translation RMSE (mm), rotation RMSE (degrees)
    and completion time (s), each normalized by eq. 1.4.
    """
    b = bounds or SteadyHandBounds()
    parts = (
        normalized_metric(translation_rmse_mm, *b.translation_rmse),
        normalized_metric(rotation_rmse_deg, *b.rotation_rmse),
        normalized_metric(time_s, *b.time),
    )
    return sum(parts) / 3.0
