"""Compiled inner loops of the tunnels game (numba, docs/tunnels.md "Speed").

Two loops run every 300 Hz control tick: the simulated exoskeleton's physics
sub-steps (device.py D1-D4, two semi-implicit Euler steps of both joints with
the embedded impedance controller) and the task generator (oscillator.py
O1-O6: the limit cycle, its phase and the tabulated forcing of y_d), plus the
generator's preview of y_d ahead, which the virtual player reads every tick.
In plain Python they cost about as much as the rest of the game tick together.

These functions are the only implementation of those loops:
:class:`levels.tunnels.device.FingerExoSim` and
:class:`levels.tunnels.oscillator.TaskGenerator` pack their constants and
state into float arrays (the slot constants below) and call them.
``NUMBA_DISABLE_JIT=1`` runs them as plain Python, which is how a debugger or
a coverage tool sees them. Each has an explicit signature: it is compiled (or
loaded from numba's cache) at import, never at a live session's first tick.

Every operation follows the Python expressions it replaced in the same order
(no fused multiply-adds, no reassociation: numba's default, not ``fastmath``),
so a session records the same bytes with or without the JIT, and the same as
before these loops were compiled.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi

# -- the finger exoskeleton (device.py D1-D4) ------------------------------------------

#: slots of the exoskeleton constant vector (``FingerExoSim._constants``)
(
    X_H,  # sub-step, s
    X_ALPHA,  # motor servo factor 1 - exp(-h / τ_m)
    X_VMAX,  # motor speed limit times h, rad per sub-step
    X_KJ0,  # SEA spring stiffness k_j, N/m (MCP, PIP)
    X_KJ1,
    X_RJ0,  # joint pulley r_j, m
    X_RJ1,
    X_RM0,  # motor pulley r_m, m
    X_RM1,
    X_KP0,  # passive stiffness k_p, N·m/rad
    X_KP1,
    X_BP0,  # passive damping b_p, N·m·s/rad
    X_BP1,
    X_Q00,  # rest posture q_0, rad
    X_Q01,
    X_LO0,  # range of motion, rad
    X_HI0,
    X_LO1,
    X_HI1,
    X_I1,  # link inertias, kg·m²
    X_I2,
    X_CC,  # two-link coupling c, kg·m²
    X_KS,  # end-stop stiffness, N·m/rad
    X_BS,  # end-stop damping, N·m·s/rad
    X_KH0,  # calibrated stiffness estimate k̂_p, N·m/rad
    X_KH1,
    X_NOISE,  # torque sensor noise σ, N·m (0: none)
    X_RANGE,  # torque sensor range, N·m
    EXO_CONST,
) = range(29)
#: slots of the held command vector (``FingerExoSim.command``)
(
    C_K0,  # impedance stiffness K, N·m/rad (0 without a posture target)
    C_K1,
    C_B0,  # impedance damping B, N·m·s/rad
    C_B1,
    C_TA0,  # assistance torque τ_a, N·m
    C_TA1,
    C_REF0,  # posture target q_ref, rad
    C_REF1,
    C_HAS_REF,  # 1.0 with a posture target, 0.0 without (transparent)
    EXO_CMD,
) = range(10)
#: slots of the state vector: joint angles, joint rates, motor angles
S_Q0, S_Q1, S_V0, S_V1, S_M0, S_M1, EXO_STATE = range(7)
#: slots of the reading vector ``exo_advance`` fills: the Sample's fields, then the motors
R_Q0, R_Q1, R_V0, R_V1, R_T0, R_T1, R_M0, R_M1, EXO_READING = range(9)


@njit(
    "boolean(float64[::1], float64[::1], float64[::1], float64[::1], float64, float64, float64,"
    " float64, int64)",
    cache=True,
)
def exo_advance(
    c: np.ndarray,
    cmd: np.ndarray,
    st: np.ndarray,
    out: np.ndarray,
    e0: float,
    e1: float,
    z0: float,
    z1: float,
    substeps: int,
) -> bool:
    """Integrate (D1)-(D4) over ``substeps`` semi-implicit Euler steps of ``c[X_H]`` s.

    ``c`` the constants, ``cmd`` the held command, ``st`` the state (updated in
    place), ``e0``, ``e1`` the subject's effort per joint (N·m), ``z0``, ``z1`` the
    standard-normal draws of the sensor noise (used when ``c[X_NOISE] > 0``).
    Fills ``out`` with the reading (q, q̇, measured τ, motor angles) and returns
    whether it is valid: finite, and each torque within ± the sensor range.
    """
    h, alpha, vmax = c[X_H], c[X_ALPHA], c[X_VMAX]
    kj0, kj1, rj0, rj1, rm0, rm1 = c[X_KJ0], c[X_KJ1], c[X_RJ0], c[X_RJ1], c[X_RM0], c[X_RM1]
    kp0, kp1, bp0, bp1, q00, q01 = c[X_KP0], c[X_KP1], c[X_BP0], c[X_BP1], c[X_Q00], c[X_Q01]
    lo0, hi0, lo1, hi1 = c[X_LO0], c[X_HI0], c[X_LO1], c[X_HI1]
    I1, I2, cc, ks, bs = c[X_I1], c[X_I2], c[X_CC], c[X_KS], c[X_BS]
    kh0, kh1 = c[X_KH0], c[X_KH1]
    K0, K1, B0, B1 = cmd[C_K0], cmd[C_K1], cmd[C_B0], cmd[C_B1]
    ta0, ta1 = cmd[C_TA0], cmd[C_TA1]
    has_ref = cmd[C_HAS_REF] != 0.0
    r0, r1 = cmd[C_REF0], cmd[C_REF1]
    q0, q1, v0, v1, m0, m1 = st[S_Q0], st[S_Q1], st[S_V0], st[S_V1], st[S_M0], st[S_M1]
    s0 = 2.0 * kj0 * rj0
    s1 = 2.0 * kj1 * rj1
    for _ in range(substeps):
        # (D3, D4) embedded impedance + feed-forward controller
        if not has_ref:
            ti0 = -B0 * v0
            ti1 = -B1 * v1
        else:
            # assisted posture, kept inside the range of motion
            p0 = r0 + ta0 / kh0
            p1 = r1 + ta1 / kh1
            p0 = hi0 if p0 > hi0 else (lo0 if p0 < lo0 else p0)
            p1 = hi1 if p1 > hi1 else (lo1 if p1 < lo1 else p1)
            ti0 = K0 * (p0 - q0) - B0 * v0
            ti1 = K1 * (p1 - q1) - B1 * v1
        d0 = alpha * ((rj0 * q0 + (ti0 + ta0) / s0) / rm0 - m0)
        d1 = alpha * ((rj1 * q1 + (ti1 + ta1) / s1) / rm1 - m1)
        m0 += vmax if d0 > vmax else (-vmax if d0 < -vmax else d0)
        m1 += vmax if d1 > vmax else (-vmax if d1 < -vmax else d1)
        # (D1) SEA torques, (D2) finger + links
        u0 = s0 * (rm0 * m0 - rj0 * q0) - e0 - kp0 * (q0 - q00) - bp0 * v0
        u1 = s1 * (rm1 * m1 - rj1 * q1) - e1 - kp1 * (q1 - q01) - bp1 * v1
        if q0 < lo0:
            u0 += ks * (lo0 - q0) - bs * v0
        elif q0 > hi0:
            u0 -= ks * (q0 - hi0) + bs * v0
        if q1 < lo1:
            u1 += ks * (lo1 - q1) - bs * v1
        elif q1 > hi1:
            u1 -= ks * (q1 - hi1) + bs * v1
        cq = math.cos(q1)
        sq = cc * math.sin(q1)
        u0 += sq * (2.0 * v0 * v1 + v1 * v1)
        u1 -= sq * v0 * v0
        a11 = I1 + I2 + 2.0 * cc * cq
        a12 = I2 + cc * cq
        det = a11 * I2 - a12 * a12
        v0 += h * (I2 * u0 - a12 * u1) / det
        v1 += h * (a11 * u1 - a12 * u0) / det
        q0 += h * v0
        q1 += h * v1
    st[S_Q0], st[S_Q1], st[S_V0], st[S_V1], st[S_M0], st[S_M1] = q0, q1, v0, v1, m0, m1
    t0 = s0 * (rm0 * m0 - rj0 * q0)
    t1 = s1 * (rm1 * m1 - rj1 * q1)
    sn = c[X_NOISE]
    if sn > 0.0:
        t0 += sn * z0
        t1 += sn * z1
    out[R_Q0], out[R_Q1], out[R_V0], out[R_V1] = q0, q1, v0, v1
    out[R_T0], out[R_T1], out[R_M0], out[R_M1] = t0, t1, m0, m1
    lim = c[X_RANGE]
    # also False for NaN: a comparison with NaN is False
    return math.isfinite(q0 + q1 + v0 + v1) and -lim <= t0 <= lim and -lim <= t1 <= lim


# -- the task generator (oscillator.py O1-O6) ---------------------------------------------

#: slots of the generator vector (``TaskGenerator``): its state, then its constants
(
    G_X1,  # oscillator state x1
    G_X2,  # oscillator state x2
    G_K,  # frequency k, rad/s
    G_R0,  # energy target r0
    G_PHASE,  # phase ϕ, rad in [0, 2π)
    G_RATE,  # phase rate over the last step, rad/s
    G_MU,  # energy convergence μ
    G_KAPPA,  # phase slowing κ, 1/(output unit)²
    G_KAPPA_Y,  # output coupling κ_y, 1/s
    G_INV_KD,  # 1 / k_demo, s/rad
    G_BETA,  # output attractor β, 1/s
    G_SCALE,  # table bins per rad
    GEN,
) = range(13)


@njit(
    "void(float64[::1], float64[::1], float64[::1], float64[:, ::1], float64, float64, float64,"
    " float64, float64[::1], boolean)",
    cache=True,
)
def task_step(
    g: np.ndarray,
    y: np.ndarray,
    ym: np.ndarray,
    ftab: np.ndarray,
    r0: float,
    k: float,
    err_sq: float,
    dt: float,
    y_meas: np.ndarray,
    coupled: bool,
) -> None:
    """Advance (O1)-(O6) by ``dt`` s with amplitude ``r0``, frequency ``k`` (rad/s) and
    the squared tracking error ``err_sq``; updates ``g`` and y_d (``y``) in place.

    ``ym`` the centre per joint, ``ftab`` (joints, bins + 1) the tabulated forcing;
    ``y_meas`` the measured output per joint, used by the κ_y term when ``coupled``.
    """
    if k != g[G_K]:
        g[G_X2] *= g[G_K] / k  # keep r and ϕ continuous (O3, O4)
        g[G_K] = k
    x1 = g[G_X1]
    x2 = g[G_X2]
    kk = k * k
    a = g[G_MU] / r0 * (0.5 * (x1 * x1 + kk * x2 * x2) - r0)
    # semi-implicit (symplectic) Euler keeps the cycle's energy bounded
    x1 = x1 + dt * (-a * x1 - kk * x2)
    x2 = x2 + dt * (-a * x2 + x1) / (1.0 + g[G_KAPPA] * err_sq)
    g[G_X1] = x1
    g[G_X2] = x2
    phi = math.atan2(k * x2, x1)
    if phi < 0.0:
        phi += TWO_PI
    old = g[G_PHASE]
    dphi = phi - old
    if dphi < -math.pi:
        dphi += TWO_PI
    elif dphi > math.pi:
        dphi -= TWO_PI
    if dphi < 0.0:
        dphi = 0.0  # a large perturbation never runs the trajectory backwards
    mid = old + 0.5 * dphi
    if mid >= TWO_PI:
        mid -= TWO_PI
    g[G_PHASE] = phi
    g[G_RATE] = dphi / dt
    h = dphi * g[G_INV_KD]
    sr = math.sqrt(r0)
    g[G_R0] = r0
    hb = h * g[G_BETA]
    inv = 1.0 / (1.0 + hb)
    u = mid * g[G_SCALE]
    bins = ftab.shape[1] - 1
    i = int(u)
    if i >= bins:
        i = bins - 1
    fr = u - i
    for j in range(y.shape[0]):
        # (O6) in the phase domain, implicit in the β term
        a0 = ftab[j, i]
        f = sr * (a0 + fr * (ftab[j, i + 1] - a0))
        y[j] = (y[j] + h * f + hb * ym[j]) * inv
    ky = g[G_KAPPA_Y]
    if ky > 0.0 and coupled:
        # (O6) κ_y term, implicit: y_d ← (y_d + dt κ_y y)/(1 + dt κ_y)
        cy = dt * ky
        ic = 1.0 / (1.0 + cy)
        for j in range(y.shape[0]):
            y[j] = (y[j] + cy * y_meas[j]) * ic


@njit("void(float64[::1], float64[::1], float64[:, ::1], float64, float64[::1])", cache=True)
def task_preview(
    g: np.ndarray, ym: np.ndarray, ztab: np.ndarray, horizon: float, out: np.ndarray
) -> None:
    """y_d ``horizon`` s ahead on the current cycle (no slowing) into ``out``: the centre
    ``ym`` plus √r0 times the shape table ``ztab`` (joints, bins + 1) at ϕ + k·horizon."""
    bins = ztab.shape[1] - 1
    u = ((g[G_PHASE] + g[G_K] * horizon) % TWO_PI) * g[G_SCALE]
    i = int(u)
    if i >= bins:
        i = bins - 1
    fr = u - i
    sr = math.sqrt(g[G_R0])
    for j in range(out.shape[0]):
        a = ztab[j, i]
        out[j] = ym[j] + sr * (a + fr * (ztab[j, i + 1] - a))


# -- the virtual player (player.py P1-P6) ----------------------------------------------

#: slots of the player's constant vector (``TorqueTrackerPlayer._kv``), refreshed when
#: the skill, the gains or the amplitudes change (session start, each learning trial)
(
    P_AN,  # AR(1) noise pole dt / τ_n
    P_SN,  # AR(1) noise input sqrt(2·an)
    P_AA,  # activation low-pass dt / τ_a
    P_KI_DT,  # integral gain times dt
    P_KP,  # proportional gain
    P_LIM,  # effort limit, N·m
    P_SIGMA0,  # motor noise floor
    P_SIGMA_SD,  # signal-dependent motor noise
    P_BREAKDOWN,  # challenge-point noise factor n_b >= 1
    P_M0,  # internal model amplitudes m_j
    P_M1,
    P_WP,  # weight of the online correction with the cursor hidden
    P_CONST,
) = range(13)
#: slots of the player's state vector: PI integrators, AR(1) noise, activations
PS_I0, PS_I1, PS_N0, PS_N1, PS_U0, PS_U1, P_STATE = range(7)


@njit(
    "boolean(float64[::1], float64[::1], float64[:, ::1], int64, float64[::1], int64,"
    " float64[::1], float64[::1], float64, float64, float64, float64, float64, float64,"
    " float64, float64, boolean, float64, float64, float64, float64)",
    cache=True,
)
def player_act(
    kv: np.ndarray,
    st: np.ndarray,
    buf: np.ndarray,
    bi: int,
    nz: np.ndarray,
    ni: int,
    tr: np.ndarray,
    out: np.ndarray,
    yd0: float,
    yd1: float,
    y0: float,
    y1: float,
    vis0: float,
    vis1: float,
    tg0: float,
    tg1: float,
    in_run: bool,
    g0: float,
    g1: float,
    dt: float,
    trial_s: float,
) -> bool:
    """One tick of the tunnels player (player.py P1-P5, and P6's sums during a run).

    ``kv`` the constants (slots ``P_*``), ``st`` the state (``PS_*``, updated),
    ``buf`` the perception delay line (rows y_d0, y_d1, perceived y0, y1; row
    ``bi`` is read, then overwritten with this tick's), ``nz`` standard-normal
    draws of which ``nz[ni:ni + 4]`` are this tick's, ``tr`` the trial's sums
    (player.py ``_trial``, updated while ``in_run``), ``out`` the effort per joint
    (N·m, filled). ``yd``, ``y`` the observed torques (N·m), ``vis`` the cursor
    visibility, ``tg`` y_d at the anticipation horizon, ``g`` the applied gains,
    ``dt`` s. Returns True when the trial reached ``trial_s`` (time to learn).
    """
    # (P1) perception with noise when the cursor is faint, then the delay line
    o0, o1, o2, o3 = buf[bi, 0], buf[bi, 1], buf[bi, 2], buf[bi, 3]
    buf[bi, 0] = yd0
    buf[bi, 1] = yd1
    buf[bi, 2] = y0 + 0.01 * (1.0 - vis0) * nz[ni]
    buf[bi, 3] = y1 + 0.01 * (1.0 - vis1) * nz[ni + 1]
    an, sn, aa, ki_dt, kp = kv[P_AN], kv[P_SN], kv[P_AA], kv[P_KI_DT], kv[P_KP]
    lim, breakdown = kv[P_LIM], kv[P_BREAKDOWN]
    sigma0, sigma_sd = kv[P_SIGMA0], kv[P_SIGMA_SD]
    wp = kv[P_WP]
    w0 = wp + (1.0 - wp) * vis0
    w1 = wp + (1.0 - wp) * vis1
    for j in range(2):
        if j == 0:
            v, g, ydj, yj, tj, mj = w0, nz[ni + 2], o0, o2, tg0, kv[P_M0]
        else:
            v, g, ydj, yj, tj, mj = w1, nz[ni + 3], o1, o3, tg1, kv[P_M1]
        err = v * (ydj - yj)
        # (P3) PI feedback
        ij = st[PS_I0 + j] + ki_dt * err
        ij = lim if ij > lim else (-lim if ij < -lim else ij)
        st[PS_I0 + j] = ij
        # (P4) signal-dependent AR(1) motor noise, (P5) activation low-pass
        uj = st[PS_U0 + j]
        sigma = (sigma0 + sigma_sd * (uj if uj > 0.0 else -uj)) * breakdown
        n = st[PS_N0 + j]
        n += -an * n + sn * sigma * g
        st[PS_N0 + j] = n
        uj += aa * (mj * tj + kp * err + ij + n - uj)
        uj = lim if uj > lim else (-lim if uj < -lim else uj)
        st[PS_U0 + j] = uj
        out[j] = uj
    if not in_run:
        return False
    # (P6) what this tick of the trial taught; rests teach nothing
    for j in range(2):
        if j == 0:
            ydj, yj, gj, vj = yd0, y0, g0, vis0
        else:
            ydj, yj, gj, vj = yd1, y1, g1, vis1
        e = ydj - yj
        tr[1 + j] += e if ydj >= 0.0 else -e
        tr[3 + j] += ydj if ydj >= 0.0 else -ydj
        own = (1.0 - gj) * ydj - (1.0 - (gj if gj > 0.0 else 0.0)) * (yj - gj * ydj)
        tr[5] += own * own
        tr[6] += ydj * ydj
        tr[7 + j] += gj
        tr[9 + j] += vj
    tr[11] += 1.0
    tr[0] += dt
    return tr[0] >= trial_s - 1e-9
