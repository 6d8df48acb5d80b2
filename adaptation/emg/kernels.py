"""Compiled inner loops of the sEMG decoder (numba; docs/emg-trigger.md).

The emg-trigger game decodes a window every 50 ms (60 samples at 1200 Hz)
inside a 300 Hz tick whose whole budget is ~55 µs. The same work in numpy
costs ~140 µs, almost all of it per-call overhead of a dozen small array
operations. These two loops do it in one pass each:

- :func:`sos_cascade`: the stateful second-order-section filter of
  :class:`adaptation.emg.filters.EmgFilter` (the recursion of
  ``scipy.signal.sosfilt``, in the same order of operations);
- :func:`time_domain_features`: the time-domain features of
  :mod:`adaptation.emg.features` (whose numpy functions stay the readable,
  hand-tested reference), for every window and channel at once.

``NUMBA_DISABLE_JIT=1`` runs them as plain Python (same results, slower).
Each has an explicit signature: it is compiled (or loaded from numba's cache)
at import, never at a live session's first decision, and an int argument is
converted rather than compiled for. No ``fastmath``: the filter's output is
``sosfilt``'s to the last bit, and every feature sum runs over a window's
samples in order (numpy's order on C-ordered windows; where numpy sums
pairwise the two agree to rounding, ~1e-15 relative).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

# inputs are read-only arrays of any layout: a writable or contiguous array
# converts to them, and windows can be strided views of a recording
_SAMPLES_IN = types.Array(types.float64, 2, "A", readonly=True)
_WINDOWS_IN = types.Array(types.float64, 3, "A", readonly=True)
_F64_C2 = types.Array(types.float64, 2, "C")
_F64_C3 = types.Array(types.float64, 3, "C")
_I64_C1 = types.Array(types.int64, 1, "C")

# feature codes of time_domain_features (features.TD_CODES maps names to them)
(
    TD_MAV,  # (1/N) Σ |x_i|
    TD_RMS,  # sqrt((1/N) Σ x_i²)
    TD_WL,  # Σ |x_{i+1} − x_i|
    TD_ZC,  # #{x_i·x_{i+1} < 0 and |x_i − x_{i+1}| >= thr}
    TD_SSC,  # #{(x_i − x_{i−1})·(x_i − x_{i+1}) > thr}
    TD_WAMP,  # #{|x_i − x_{i+1}| >= thr}
    TD_LOGMAV_ARG,  # MAV + floor (the caller takes the log)
    TD_LOGRMS_ARG,  # RMS + floor
    TD_LOGWL_ARG,  # WL / (N − 1) + floor
) = range(9)


@njit(types.int64(_F64_C2, _F64_C3, _SAMPLES_IN, _F64_C2), cache=True)
def sos_cascade(sos: np.ndarray, zi: np.ndarray, x: np.ndarray, y: np.ndarray) -> int:
    """Filter ``x`` (n, channels) through the sections ``sos`` into ``y``; return
    the number of non-finite inputs, each filtered as 0.

    ``sos`` (S, 6) rows ``b0 b1 b2 1 a1 a2``; ``zi`` (S, 2, channels) the
    direct-form-II-transposed state, updated in place so the next batch
    continues this one. Per sample and section, with input u and output v:

        v = b0·u + z0;  z0 = b1·u − a1·v + z1;  z1 = b2·u − a2·v

    (scipy.signal.sosfilt's recursion, operations in its order).
    """
    n, channels = x.shape
    bad = 0
    for i in range(n):
        for c in range(channels):
            u = x[i, c]
            if not math.isfinite(u):
                u = 0.0
                bad += 1
            y[i, c] = u
        # channel innermost: independent recursions, which the compiler vectorises
        for s in range(sos.shape[0]):
            b0, b1, b2, a1, a2 = sos[s, 0], sos[s, 1], sos[s, 2], sos[s, 4], sos[s, 5]
            for c in range(channels):
                u = y[i, c]
                v = b0 * u + zi[s, 0, c]
                zi[s, 0, c] = b1 * u - a1 * v + zi[s, 1, c]
                zi[s, 1, c] = b2 * u - a2 * v
                y[i, c] = v
    return bad


@njit(
    types.void(
        _WINDOWS_IN,
        _I64_C1,
        _I64_C1,
        types.float64,
        types.float64,
        types.float64,
        types.float64,
        _F64_C2,
    ),
    cache=True,
)
def time_domain_features(
    w: np.ndarray,
    codes: np.ndarray,
    columns: np.ndarray,
    zc_threshold: float,
    ssc_threshold: float,
    wamp_threshold: float,
    log_floor: float,
    out: np.ndarray,
) -> None:
    """Fill ``out[j, columns[k] + c]`` with feature ``codes[k]`` (``TD_*``) of
    channel c of window j, for windows ``w`` (n_windows, N >= 2, channels).

    Counts are stored as floats; the ``*_ARG`` codes store the argument of the
    log feature (the caller applies ``np.log``, so the log is numpy's own).
    Columns of other features are left untouched.
    """
    n_win, n, channels = w.shape
    for j in range(n_win):
        for c in range(channels):
            prev = w[j, 0, c]
            s_abs = abs(prev)
            s_sq = prev * prev
            s_wl = 0.0
            zc = 0
            ssc = 0
            wamp = 0
            rise = 0.0  # x_{i-1} − x_{i-2}
            for i in range(1, n):
                cur = w[j, i, c]
                s_abs += abs(cur)
                s_sq += cur * cur
                rise_next = cur - prev
                d = abs(rise_next)  # |x_{i-1} − x_i|, the same value either way round
                s_wl += d
                if prev * cur < 0.0 and d >= zc_threshold:
                    zc += 1
                if d >= wamp_threshold:
                    wamp += 1
                # SSC at x_{i-1}: (x_{i-1} − x_{i-2})·(x_{i-1} − x_i), where
                # x_{i-1} − x_i = −rise_next exactly (rounding is symmetric)
                if i >= 2 and rise * -rise_next > ssc_threshold:
                    ssc += 1
                rise = rise_next
                prev = cur
            for k in range(codes.size):
                code = codes[k]
                if code == TD_MAV:
                    v = s_abs / n
                elif code == TD_RMS:
                    v = math.sqrt(s_sq / n)
                elif code == TD_WL:
                    v = s_wl
                elif code == TD_ZC:
                    v = float(zc)
                elif code == TD_SSC:
                    v = float(ssc)
                elif code == TD_WAMP:
                    v = float(wamp)
                elif code == TD_LOGMAV_ARG:
                    v = s_abs / n + log_floor
                elif code == TD_LOGRMS_ARG:
                    v = math.sqrt(s_sq / n) + log_floor
                elif code == TD_LOGWL_ARG:
                    v = s_wl / (n - 1) + log_floor
                else:
                    continue
                out[j, columns[k] + c] = v
