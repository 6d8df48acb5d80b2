"""Compiled per-sample mixing of the simulated EMG (numba; :mod:`devices.emg_sim`).

A control tick asks for a handful of samples (4 at 1200 Hz and 300 Hz); doing
(S1)-(S5) with numpy on such short arrays costs ~100 µs of per-call overhead,
so the activation-dependent part runs here, one sample at a time, on the noise
block that :class:`devices.emg_sim.EmgSimulator` prefetched. Fatigue advances by
its exact per-sample recursion, so a block split anywhere gives the same signal.
``NUMBA_DISABLE_JIT=1`` runs the same code as plain Python. The explicit
signature compiles (or loads from numba's cache) at import, not at a live
session's first tick.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: slots of the mixing parameter vector
(
    M_RATE,  # samples per second
    M_MAINS,  # mains frequency, Hz
    M_NORM_LO,  # 1 / RMS of the low sub-band filter for unit white noise
    M_NORM_HI,
    M_ROOT_C,  # √ρ and √(1 − ρ) of (S3)
    M_ROOT_I,
    M_T_FATIGUE,  # T_f, s
    M_T_RECOVER,  # T_r, s
    M_AMP_GAIN,  # c_A
    M_BETA0,  # β_0, β_1 of (S4)
    M_BETA1,
    MIX_PARAMS,
) = range(12)


@njit(
    "void(float64[::1], float64[:, ::1], float64[:, ::1], int64, float64[:, ::1], float64[::1],"
    " int64, float64[:, ::1])",
    cache=True,
)
def mix_samples(
    p: np.ndarray,
    chan: np.ndarray,
    blk: np.ndarray,
    start: int,
    act: np.ndarray,
    fatigue: np.ndarray,
    k0: int,
    out: np.ndarray,
) -> None:
    """Fill ``out`` (n, channels) with (S1) from block columns ``start``..``start + n``.

    ``chan`` (channels, groups + 2): per channel the mixing W of (S2) (one
    column per group), the hum amplitude (counts) and phase (rad) of (S6).
    ``blk`` rows: the unit-variance low and high sub-band muscle noise of
    ``groups·(1 + channels)`` streams each (per group the common stream first,
    S3), then sensor noise and baseline drift (channels rows each, counts).
    ``act`` (1 or n, groups) activations in [0, 1] (one row: held);
    ``fatigue`` F_g, advanced in place by (S5), exact for an activation held
    over each sample period; ``k0`` the session's sample index of the first
    output sample (hum phase).
    """
    n, channels = out.shape
    groups = chan.shape[1] - 2
    per = 1 + channels
    streams = groups * per
    hi0, sensor0, drift0 = streams, 2 * streams, 2 * streams + channels
    rate = p[M_RATE]
    dt = 1.0 / rate
    omega = 2.0 * math.pi * p[M_MAINS]
    b0, b1 = p[M_BETA0], p[M_BETA1]
    root_c, root_i = p[M_ROOT_C], p[M_ROOT_I]
    t_f, t_r = p[M_T_FATIGUE], p[M_T_RECOVER]
    held = act.shape[0] == 1
    for k in range(n):
        col = start + k
        row = 0 if held else k
        t = (k0 + k) / rate
        for c in range(channels):
            out[k, c] = blk[sensor0 + c, col]
        for g in range(groups):
            a = act[row, g]
            f = fatigue[g]  # the value this sample uses
            rate_g = a / t_f + (1.0 - a) / t_r  # (S5), 1/s
            alpha = math.exp(-rate_g * dt)
            fatigue[g] = min(1.0, max(0.0, alpha * f + (1.0 - alpha) * (a / t_f) / rate_g))
            low = b0 + (b1 - b0) * f  # β_g of (S4)
            w_lo = math.sqrt(low) * p[M_NORM_LO]
            w_hi = math.sqrt(1.0 - low) * p[M_NORM_HI]
            envelope = a * (1.0 + p[M_AMP_GAIN] * f)
            base = g * per
            common = w_lo * blk[base, col] + w_hi * blk[hi0 + base, col]  # (S3)
            for c in range(channels):
                r = base + 1 + c
                own = w_lo * blk[r, col] + w_hi * blk[hi0 + r, col]
                out[k, c] += envelope * (root_c * common + root_i * own) * chan[c, g]
        for c in range(channels):  # hum and drift (S6)
            hum = chan[c, groups] * math.sin(omega * t + chan[c, groups + 1])
            out[k, c] += hum + blk[drift0 + c, col]
