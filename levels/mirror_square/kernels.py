"""Compiled inner loops of mirror-square (numba, docs/mirror-square.md "Speed").

Every 240 Hz tick the simulated device moves both handles (device.py: the
exact first-order velocity update, the position step and the end stops) and
builds its reading, and the model derives its per-tick features from the
sample (model.py: hand speeds and their low-pass, the mirror error, the force
difference, each hand's progress around its square, strokes and laps). In
plain Python, with pymunk moving two free bodies, that was most of the game's
own tick.

These functions are the only implementation of those loops:
:class:`levels.mirror_square.device.MirrorHandlesDevice` and
:class:`levels.mirror_square.model.MirrorSquareLevel` pack their state into
float arrays (the slot constants below) and call them. ``NUMBA_DISABLE_JIT=1``
runs them as plain Python. Each has an explicit signature: it is compiled (or
loaded from numba's cache) at import, never at a live session's first tick.
Every operation follows the Python expressions it replaced in the same order
(numba's default arithmetic, not ``fastmath``), so sessions record the same
bytes as before.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# -- the two handles (device.py) --------------------------------------------------------

#: slots of the device state vector: positions then velocities, per DOF (H_x, H_y, I_x, I_y)
S_PX, S_VX, HANDLE_STATE = 0, 4, 8


@njit(
    "void(float64[::1], float64[::1], float64[::1], float64[::1], float64, float64)",
    cache=True,
)
def handles_advance(
    decay: np.ndarray,
    gain: np.ndarray,
    force: np.ndarray,
    st: np.ndarray,
    workspace: float,
    dt: float,
) -> None:
    """One step of ``dt`` s of both handles, ``st`` (positions m, velocities m/s) in place.

    Per DOF the exact solution of M v̇ + K v = F over the step, v' = v·decay + F·gain
    (``decay`` = e^{−K dt/M}, ``gain`` = (1 − decay)/K); no velocity further out once a
    handle touches its workspace edge (± ``workspace`` m); then the position step
    p' = p + v'·dt, which stops at the edge (the robot's end stop: there the
    position is the edge and the velocity 0).

    The additions of 0.0 are the free bodies' step as pymunk computed it (a bias
    velocity of 0, a velocity update v·1 + 0·dt): they turn a −0.0 into +0.0, and
    sessions record the same bytes as with pymunk.
    """
    w = workspace
    for h in range(2):
        i = 2 * h
        px, py = st[S_PX + i], st[S_PX + i + 1]
        vx = st[S_VX + i] * decay[i] + force[i] * gain[i]
        vy = st[S_VX + i + 1] * decay[i + 1] + force[i + 1] * gain[i + 1]
        if (px >= w and vx > 0.0) or (px <= -w and vx < 0.0):
            vx = 0.0
        if (py >= w and vy > 0.0) or (py <= -w and vy < 0.0):
            vy = 0.0
        px = px + (vx + 0.0) * dt
        py = py + (vy + 0.0) * dt
        vx = vx + 0.0
        vy = vy + 0.0
        if px > w or px < -w:
            px = w if px > w else -w
            vx = 0.0
        if py > w or py < -w:
            py = w if py > w else -w
            vy = 0.0
        st[S_PX + i], st[S_PX + i + 1] = px, py
        st[S_VX + i], st[S_VX + i + 1] = vx, vy


@njit("boolean(float64[::1], float64[::1], float64[::1])", cache=True)
def handles_reading(st: np.ndarray, force: np.ndarray, out: np.ndarray) -> bool:
    """The reading (positions, velocities, hand forces: 12 values) into ``out``;
    whether it is finite (the sum of the state plus the sum of the forces)."""
    s = 0.0
    for i in range(8):
        out[i] = st[i]
        s += st[i]
    f = 0.0
    for i in range(4):
        out[8 + i] = force[i]
        f += force[i]
    return math.isfinite(s + f)


# -- the model's per-tick features (model.py) ---------------------------------------------

#: slots of the feature state vector (``MirrorSquareLevel``)
(
    F_A,  # half side a of the square, m
    F_TOL,  # symmetry tolerance, mm
    F_LP_ON,  # 1.0: the hand speeds pass the low-pass, 0.0: raw
    F_LP_A,  # speed low-pass factor 1 − exp(−2π f_c dt)
    F_LP0,  # the two cascaded low-pass states per hand, mm/s (h1, h2, i1, i2)
    F_LP1,
    F_LP2,
    F_LP3,
    F_SPEED_H,  # this tick's (filtered) hand speeds, mm/s
    F_SPEED_I,
    F_ERR,  # this tick's mirror error, mm
    F_IN_SYM,  # 1.0 when the error is within the tolerance
    F_TIS,  # time in symmetry, s
    F_SUM_ERR,  # Σ mirror error, mm
    F_SUM_FDIFF,  # Σ | |F_H| − |F_I| |, N
    F_S_H,  # progress along each hand's own path at the last tick, m
    F_S_I,
    F_CUM_H,  # unwrapped progress, m
    F_CUM_I,
    F_STROKE_H,  # strokes (sides of the square) begun
    F_STROKE_I,
    F_LAPS_H,  # laps completed
    F_LAPS_I,
    FEATURES,
) = range(24)
#: bits of ``features_step``'s result: a new stroke or lap of either hand this tick
NEW_STROKE_H, NEW_STROKE_I, NEW_LAP_H, NEW_LAP_I = 1, 2, 4, 8


@njit("float64(float64, float64)", cache=True)
def _pymin(a: float, b: float) -> float:
    """``min(a, b)`` as Python computes it (``b`` only when ``b < a``)."""
    return b if b < a else a


@njit("float64(float64, float64)", cache=True)
def _pymax(a: float, b: float) -> float:
    """``max(a, b)`` as Python computes it (``b`` only when ``b > a``)."""
    return b if b > a else a


@njit("float64(float64, float64, float64)", cache=True)
def progress(x: float, y: float, a: float) -> float:
    """Arc length in [0, 8a) of the path point nearest to (x, y), clockwise path
    (geometry.py ``progress``)."""
    dl, dt, dr, db = abs(x + a), abs(y - a), abs(x - a), abs(y + a)
    m = _pymin(_pymin(_pymin(dl, dt), dr), db)
    two = 2.0 * a
    if m == dl:
        return _pymin(_pymax(y + a, 0.0), two)
    if m == dt:
        return two + _pymin(_pymax(x + a, 0.0), two)
    if m == dr:
        return 2.0 * two + _pymin(_pymax(a - y, 0.0), two)
    return (3.0 * two + _pymin(_pymax(a - x, 0.0), two)) % (4.0 * two)


@njit("float64(float64, float64)", cache=True)
def wrap_delta(ds: float, length: float) -> float:
    """A progress difference wrapped into [-length/2, length/2) (geometry.py)."""
    half = 0.5 * length
    return (ds + half) % length - half


@njit(
    "int64(float64[::1], float64, float64, float64, float64, float64, float64, float64,"
    " float64, float64, float64, float64, float64, float64)",
    cache=True,
)
def features_step(
    m: np.ndarray,
    hx: float,
    hy: float,
    ix: float,
    iy: float,
    hvx: float,
    hvy: float,
    ivx: float,
    ivy: float,
    fhx: float,
    fhy: float,
    fix: float,
    fiy: float,
    dt: float,
) -> int:
    """One valid tick's features from positions (m), velocities (m/s) and hand forces
    (N) of both handles, into the state ``m`` (slots ``F_*``): the hand speeds in mm/s
    (through two cascaded first-order low-passes when ``m[F_LP_ON]``), the mirror
    error ‖mirror(p_I) − p_H‖ in mm and its running sum, the force difference sum, the
    time in symmetry, and each hand's unwrapped progress with its strokes and laps.
    Returns the ``NEW_*`` bits of the strokes and laps begun this tick."""
    sh = math.sqrt(hvx * hvx + hvy * hvy) * 1000.0
    si = math.sqrt(ivx * ivx + ivy * ivy) * 1000.0
    if m[F_LP_ON] != 0.0:
        al = m[F_LP_A]
        m[F_LP0] += al * (sh - m[F_LP0])
        m[F_LP1] += al * (m[F_LP0] - m[F_LP1])
        m[F_LP2] += al * (si - m[F_LP2])
        m[F_LP3] += al * (m[F_LP2] - m[F_LP3])
        sh, si = m[F_LP1], m[F_LP3]
    m[F_SPEED_H], m[F_SPEED_I] = sh, si
    ex, ey = -ix - hx, iy - hy
    err = math.sqrt(ex * ex + ey * ey) * 1000.0
    m[F_ERR] = err
    m[F_SUM_ERR] += err
    m[F_SUM_FDIFF] += abs(math.sqrt(fhx * fhx + fhy * fhy) - math.sqrt(fix * fix + fiy * fiy))
    in_sym = err <= m[F_TOL]
    m[F_IN_SYM] = 1.0 if in_sym else 0.0
    if in_sym:
        m[F_TIS] += dt
    # laps: unwrapped progress along each side's own path (the impaired one mirrored)
    a = m[F_A]
    per = 8.0 * a
    s = progress(hx, hy, a)
    m[F_CUM_H] += wrap_delta(s - m[F_S_H], per)
    m[F_S_H] = s
    s = progress(-ix, iy, a)
    m[F_CUM_I] += wrap_delta(s - m[F_S_I], per)
    m[F_S_I] = s
    side = 0.25 * per
    nh = int(_pymax(m[F_CUM_H], 0.0) // side)
    ni = int(_pymax(m[F_CUM_I], 0.0) // side)
    out = 0
    if nh > m[F_STROKE_H]:  # a corner passed: a new stroke (one side of the square)
        m[F_STROKE_H] = nh
        out |= NEW_STROKE_H
    if ni > m[F_STROKE_I]:
        m[F_STROKE_I] = ni
        out |= NEW_STROKE_I
    lh = nh // 4
    li = ni // 4
    if lh > m[F_LAPS_H]:
        m[F_LAPS_H] = lh
        out |= NEW_LAP_H
    if li > m[F_LAPS_I]:
        m[F_LAPS_I] = li
        out |= NEW_LAP_I
    return out
