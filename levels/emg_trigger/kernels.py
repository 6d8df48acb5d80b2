"""Compiled inner loops of the emg-trigger exoskeleton (numba, docs/emg-trigger.md).

The exoskeleton's joint loop runs at 600 Hz (5 control steps inside each
120 Hz game tick), each step integrating two harmonic-drive joints over 4
sub-steps and updating two 25-rule AFSMCs: thousands of scalar operations a
tick, ~100 µs in plain Python against a session budget of ~140 µs a tick
(60× real time at 120 Hz). These functions are the only implementation of those
loops; :mod:`levels.emg_trigger.joint` and :mod:`levels.emg_trigger.controller`
pack their parameters into float arrays and call them. ``NUMBA_DISABLE_JIT=1``
runs them as plain Python (same results, slower), which is how a debugger or a
coverage tool sees them. Each has an explicit signature: it is compiled (or
loaded from numba's cache) at import, never at a live session's first tick, and
an int argument is converted rather than compiled for.

Every operation follows the Python expressions of the equations it cites in
the same order, so results do not depend on whether the JIT is on.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# -- harmonic-drive joint (joint.py J1-J6) -----------------------------------------

#: slots of the joint parameter vector (``joint_params``)
(
    P_N,  # reduction ratio N
    P_JM,  # motor inertia J_m, kg·m² (motor side)
    P_JL,  # link + segment inertia J_l, kg·m²
    P_GRAV,  # M g σ, N·m
    P_HANG,  # φ0, rad
    P_K1,  # N·m/rad
    P_K3,  # N·m/rad³
    P_CS,  # flexspline damping, N·m·s/rad
    P_QMIN,  # end stops, rad
    P_QMAX,
    P_KSTOP,  # end-stop stiffness, N·m/rad
    P_CSTOP,  # end-stop damping, N·m·s/rad
    P_FM,  # motor friction: coulomb, static, viscous, stribeck velocity, smoothing (5 slots)
    _FM1,
    _FM2,
    _FM3,
    _FM4,
    P_FO,  # output friction, same 5 slots
    _FO1,
    _FO2,
    _FO3,
    _FO4,
    JOINT_PARAMS,
) = range(23)
#: slots of the joint state vector
S_THM, S_WM, S_Q, S_DQ = range(4)


@njit("UniTuple(float64, 2)(float64[::1], int64, float64)", cache=True)
def _friction(p: np.ndarray, i: int, w: float) -> tuple[float, float]:
    """(F(ω), bound of dF/dω) of (J6) for the friction at slots i..i+4 of ``p``."""
    fc, fs, b, ws, eps = p[i], p[i + 1], p[i + 2], p[i + 3], p[i + 4]
    level = fc + (fs - fc) * math.exp(-((w / ws) ** 2))
    th = math.tanh(w / eps)
    return level * th + b * w, level * (1.0 - th * th) / eps + b


@njit(
    "boolean(float64[::1], float64[::1], float64[::1], float64[::1], float64, float64, float64,"
    " int64)",
    cache=True,
)
def joint_step(
    p: np.ndarray,
    amps: np.ndarray,
    phases: np.ndarray,
    st: np.ndarray,
    tau: float,
    ext: float,
    h: float,
    substeps: int,
) -> bool:
    """Integrate (J1)-(J6) ``substeps`` semi-implicit Euler steps of ``h`` s with
    output torque ``tau`` N·m and external link torque ``ext`` N·m held; updates
    ``st`` = (θ_m, ω_m, q, q̇) in place and returns whether it stayed finite.

    ``amps``/``phases`` the kinematic-error harmonics a_i (rad), φ_i (rad) of (J5).
    """
    n, jm, jl = p[P_N], p[P_JM], p[P_JL]
    k1, k3, cs = p[P_K1], p[P_K3], p[P_CS]
    grav, hang = p[P_GRAV], p[P_HANG]
    qmin, qmax, kstop, cstop_c = p[P_QMIN], p[P_QMAX], p[P_KSTOP], p[P_CSTOP]
    thm, wm, q, dq = st[S_THM], st[S_WM], st[S_Q], st[S_DQ]
    tau_m = tau / n
    for _ in range(substeps):
        ke = 0.0
        dke = 0.0
        for i in range(amps.shape[0]):
            arg = 2.0 * (i + 1) * thm + phases[i]
            ke += amps[i] * math.sin(arg)
            dke += 2.0 * (i + 1) * amps[i] * math.cos(arg)
        jac = 1.0 / n + dke  # ∂Δ/∂θ_m
        delta = thm / n + ke - q  # (J3)
        ddelta = wm * jac - dq
        ts = k1 * delta + k3 * delta * delta * delta + cs * ddelta  # (J4)
        # motor body (J1): linearly implicit in its own friction
        fm, sm = _friction(p, P_FM, wm)
        am = (tau_m - fm - ts * jac) / jm
        wm += h * am / (1.0 + h * sm / jm)
        # link body (J2)
        stop = 0.0
        cstop = 0.0
        if q > qmax:
            stop = -kstop * (q - qmax)
            if dq > 0.0:
                stop -= cstop_c * dq
                cstop = cstop_c
        elif q < qmin:
            stop = -kstop * (q - qmin)
            if dq < 0.0:
                stop -= cstop_c * dq
                cstop = cstop_c
        fo, so = _friction(p, P_FO, dq)
        al = (ts - fo - grav * math.sin(q + hang) + stop + ext) / jl
        dq += h * al / (1.0 + h * (so + cstop) / jl)
        # positions with the new velocities (symplectic Euler)
        thm += h * wm
        q += h * dq
    ok = math.isfinite(thm) and math.isfinite(wm) and math.isfinite(q) and math.isfinite(dq)
    if ok:
        st[S_THM], st[S_WM], st[S_Q], st[S_DQ] = thm, wm, q, dq
    return ok


# -- fuzzy basis and AFSMC (controller.py eq 12-20) -------------------------------

#: slots of the AFSMC configuration vector (``afsmc_params``)
(
    C_LAM,
    C_K,
    C_GAMMA_F,
    C_GAMMA_G,
    C_GAMMA_DELTA,
    C_TAU0,
    C_PHI,
    C_FMAX,
    C_GLO,  # lower bound of Θ_g, rad/s² per N·m (g_lo / J0)
    C_GHI,  # upper bound of Θ_g (g_hi / J0)
    C_DELTA_INIT,
    C_DELTA_MAX,
    C_LEAK,
    C_G0,  # 1 / J0
    C_TLIM,  # rated torque, N·m
    C_QW,  # fuzzy set widths (rad, rad/s)
    C_DQW,
    AFSMC_PARAMS,
) = range(18)
#: slots of the AFSMC read-out vector: the last step's s, f̂, ĝ, u, u_r, saturated, δ̂
(O_S, O_FHAT, O_GHAT, O_U, O_UR, O_SAT, O_DELTA, AFSMC_OUT) = range(8)


@njit(
    "void(float64[::1], float64, float64[::1], float64, float64, float64, float64[::1])",
    cache=True,
)
def fuzzy_weights(
    cq: np.ndarray, qw: float, cd: np.ndarray, dqw: float, q: float, dq: float, xi: np.ndarray
) -> None:
    """ξ(x) of eq 15 at x = (q, q̇) into ``xi`` (rules q-major): Gaussian sets
    exp(−((x − c)/w)²) with centres ``cq`` (rad), ``cd`` (rad/s), product
    inference, normalised; far outside every set the nearest rule takes it all."""
    nq, nd = cq.shape[0], cd.shape[0]
    iq, idq = 1.0 / qw, 1.0 / dqw
    mq = np.empty(nq)
    md = np.empty(nd)
    sq = 0.0
    for i in range(nq):
        mq[i] = math.exp(-(((q - cq[i]) * iq) ** 2))
        sq += mq[i]
    sd = 0.0
    for j in range(nd):
        md[j] = math.exp(-(((dq - cd[j]) * idq) ** 2))
        sd += md[j]
    total = sq * sd  # Σ_l Π_i μ = product of the per-input sums on a full grid
    if not total > 1e-300:
        xi[:] = 0.0
        bi, bj = 0, 0
        for i in range(nq):
            if abs(cq[i] - q) < abs(cq[bi] - q):
                bi = i
        for j in range(nd):
            if abs(cd[j] - dq) < abs(cd[bj] - dq):
                bj = j
        xi[bi * nd + bj] = 1.0
        return
    inv = 1.0 / total
    for i in range(nq):
        for j in range(nd):
            xi[i * nd + j] = mq[i] * md[j] * inv


@njit(
    "float64(float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64[::1],"
    " float64[::1], float64, float64, float64, float64, float64, float64)",
    cache=True,
)
def afsmc_step(
    c: np.ndarray,
    cq: np.ndarray,
    cd: np.ndarray,
    theta_f: np.ndarray,
    theta_g: np.ndarray,
    xi: np.ndarray,
    out: np.ndarray,
    q: float,
    dq: float,
    q_d: float,
    dq_d: float,
    ddq_d: float,
    dt: float,
) -> float:
    """One AFSMC step (eq 12-20): returns u (N·m, clipped to the rated torque) and
    adapts Θ_f, Θ_g (in place) and δ̂ (``out[O_DELTA]``) over ``dt`` s unless u
    saturated (conditional integration), with projection and σ-leakage.
    ``xi`` is scratch of the rule count; ``out`` receives the read-outs."""
    lam, k, phi = c[C_LAM], c[C_K], c[C_PHI]
    e = q - q_d
    de = dq - dq_d
    s = de + lam * e  # eq 12
    fuzzy_weights(cq, c[C_QW], cd, c[C_DQW], q, dq, xi)  # eq 15
    f_hat = 0.0
    g_hat = 0.0
    for i in range(xi.shape[0]):
        f_hat += theta_f[i] * xi[i]  # eq 13
    for i in range(xi.shape[0]):
        g_hat += theta_g[i] * xi[i]  # eq 14
    chi = g_hat / (g_hat * g_hat + c[C_TAU0])  # eq 19
    sat = s / phi
    sat = 1.0 if sat > 1.0 else (-1.0 if sat < -1.0 else sat)
    delta = out[O_DELTA]
    u_r = delta * sat  # eq 20, robust term
    u = chi * (-f_hat + ddq_d - lam * de - k * s - u_r)  # eq 18
    lim = c[C_TLIM]
    saturated = abs(u) > lim
    u = max(-lim, min(lim, u))
    if not saturated:
        leak = c[C_LEAK]
        kf = c[C_GAMMA_F] * s * dt  # eq 16
        kg = c[C_GAMMA_G] * s * u * dt  # eq 17
        keep = 1.0 - leak * dt  # σ-modification toward the initial Θ
        pull = leak * dt * c[C_G0]
        fmax, glo, ghi = c[C_FMAX], c[C_GLO], c[C_GHI]
        for i in range(xi.shape[0]):
            theta_f[i] = min(fmax, max(-fmax, (theta_f[i] + kf * xi[i]) * keep))
            theta_g[i] = min(ghi, max(glo, theta_g[i] * keep + pull + kg * xi[i]))
        d = delta + leak * dt * (c[C_DELTA_INIT] - delta)
        if abs(s) > phi:  # eq 20 outside the boundary layer only
            d += c[C_GAMMA_DELTA] * abs(s) * dt
        out[O_DELTA] = min(c[C_DELTA_MAX], max(0.0, d))
    out[O_S], out[O_FHAT], out[O_GHAT] = s, f_hat, g_hat
    out[O_U], out[O_UR], out[O_SAT] = u, u_r, 1.0 if saturated else 0.0
    return u


# -- EMG signal check (model.py, "Bad input") -----------------------------------------


@njit(
    "int64(float64[:, ::1], int64, float64[:, ::1], float64, float64[::1], float64[::1])",
    cache=True,
)
def ring_check(
    ring: np.ndarray,
    at: int,
    x: np.ndarray,
    saturation: float,
    spread: np.ndarray,
    saturated: np.ndarray,
) -> int:
    """Write the newest ``min(len(x), len(ring))`` rows of ``x`` into the ring buffer
    ``ring`` (n, channels) from row ``at`` on (wrapping), then per channel over the
    whole ring: ``spread`` = max − min (counts) and ``saturated`` = the share of
    samples with |x| ≥ ``saturation`` (0..1). Returns the next write row."""
    n, ch = ring.shape
    k = min(x.shape[0], n)
    first = x.shape[0] - k
    for j in range(k):
        r = (at + j) % n
        for c in range(ch):
            ring[r, c] = x[first + j, c]
    for c in range(ch):
        lo = ring[0, c]
        hi = ring[0, c]
        count = 0
        for r in range(n):
            v = ring[r, c]
            if v < lo:
                lo = v
            if v > hi:
                hi = v
            if abs(v) >= saturation:
                count += 1
        spread[c] = hi - lo
        saturated[c] = count / n
    return (at + k) % n


# -- one joint's control loop over a game tick (model.py "_control") -------------------

#: controller kinds of ``joint_loop``
KIND_AFSMC, KIND_PD, KIND_OFF = 0, 1, 2
#: slots of the PD parameter vector: kp (N·m/rad), kd (N·m·s/rad), rated torque (N·m)
PD_KP, PD_KD, PD_TLIM, PD_PARAMS = range(4)


@njit(
    "float64(float64[::1], float64[::1], float64, float64, float64, float64)",
    cache=True,
)
def pd_step(pd: np.ndarray, out: np.ndarray, q: float, dq: float, q_d: float, dq_d: float) -> float:
    """The comparison PD u = −kp e − kd ė, e = q − q_d, clipped to the rated torque;
    ``out`` gets u, e (slot O_S) and whether it saturated."""
    e = q - q_d
    u = -pd[PD_KP] * e - pd[PD_KD] * (dq - dq_d)
    lim = pd[PD_TLIM]
    saturated = abs(u) > lim
    u = max(-lim, min(lim, u))
    out[O_U], out[O_S], out[O_SAT] = u, e, 1.0 if saturated else 0.0
    return u


@njit(
    "float64(int64, float64, int64, float64, float64[::1], float64[::1], float64[::1],"
    " float64[::1], float64[::1], float64, int64, float64[::1], float64[::1], float64[::1],"
    " float64[::1], float64[::1], float64[::1], float64[::1], float64[::1], float64[::1])",
    cache=True,
)
def joint_loop(
    n: int,
    h: float,
    substeps: int,
    t0: float,
    traj: np.ndarray,
    p: np.ndarray,
    amps: np.ndarray,
    phases: np.ndarray,
    st: np.ndarray,
    torque_limit: float,
    kind: int,
    c: np.ndarray,
    cq: np.ndarray,
    cd: np.ndarray,
    theta_f: np.ndarray,
    theta_g: np.ndarray,
    xi: np.ndarray,
    out: np.ndarray,
    pd: np.ndarray,
    acc: np.ndarray,
) -> float:
    """``n`` control steps of ``h`` s from time ``t0`` s: the desired motion of ``traj``,
    the controller (``kind``: AFSMC with ``c``..``out``, PD with ``pd``, or off: zero
    torque), the torque saturated to ± ``torque_limit`` (NaN: 0), then ``substeps``
    joint sub-steps (:func:`joint_step`). Returns the last torque applied (N·m), NaN
    if the joint diverged (its state then stays where it was).

    ``traj`` = (start s, direction ±1 or 0 idle, A rad, ω rad/s) of the cosine
    movement q_d = d·A(1 − cos ωτ), τ = t − start ∈ [0, 2π/ω) (controller.py
    ``CosineTrajectory``). While it runs, ``acc`` += ((q − q_d)², 1) per step.
    """
    start, direction, amp, w = traj[0], traj[1], traj[2], traj[3]
    u = 0.0
    for i in range(n):
        t = t0 + i * h
        q, dq = st[S_Q], st[S_DQ]
        q_d = dq_d = ddq_d = 0.0
        active = False
        if direction != 0.0:
            tau = t - start
            if 0.0 <= tau < 2.0 * math.pi / w:
                active = True
                wt = w * tau
                q_d = direction * amp * (1.0 - math.cos(wt))
                dq_d = direction * amp * w * math.sin(wt)
                ddq_d = direction * amp * w * w * math.cos(wt)
        if kind == KIND_AFSMC:
            u = afsmc_step(c, cq, cd, theta_f, theta_g, xi, out, q, dq, q_d, dq_d, ddq_d, h)
        elif kind == KIND_PD:
            u = pd_step(pd, out, q, dq, q_d, dq_d)
        else:
            u = 0.0
        if not math.isfinite(u):
            u = 0.0
        u = max(-torque_limit, min(torque_limit, u))
        if not joint_step(p, amps, phases, st, u, 0.0, h / substeps, substeps):
            return math.nan
        if active:
            acc[0] += (q - q_d) ** 2
            acc[1] += 1.0
    return u
