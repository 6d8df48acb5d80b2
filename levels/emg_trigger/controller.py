"""Joint controllers for the EMG-trigger exoskeleton: adaptive fuzzy sliding mode vs PD.

Each joint is controlled on its own from the link angle q and velocity q̇
(rad, rad/s); the plant seen by the controller is second order with unknown
drift f and gain g (the harmonic drive, friction, gravity and the subject's
inertia are all unknown to it, :mod:`levels.emg_trigger.joint`):

    q̈ = f(q, q̇) + g(q, q̇) u + d                                  (10)

with u the joint output torque (N·m) and d a bounded disturbance.
The adaptive fuzzy sliding-mode controller (AFSMC, docs/emg-trigger.md):

    e = q − q_d,   s = ė + λ e                                    (12)
    f̂ = Θ_fᵀ ξ(x),   ĝ = Θ_gᵀ ξ(x),   x = (q, q̇)                  (13, 14)
    ξ_l(x) = Π_i μ_i^l(x_i) / Σ_l Π_i μ_i^l(x_i),  μ Gaussian       (15)
    Θ̇_f = γ_f s ξ(x)                                              (16)
    Θ̇_g = γ_g s ξ(x) u                                            (17)
    u = χ(ĝ) (−f̂ + q̈_d − λ ė − k s − u_r)                         (18)
    χ(ĝ) = ĝ / (ĝ² + τ₀)   (generalized inverse, τ₀ small)        (19)
    u_r = δ̂ sat(s/φ),   δ̂̇ = γ_δ |s|  while |s| > φ               (20)

The Lyapunov function V = s²/2 + |Θ̃_f|²/(2γ_f) + |Θ̃_g|²/(2γ_g) + δ̃²/(2γ_δ)
gives V̇ ≤ −k s² outside the boundary layer when δ* bounds the fuzzy
approximation error and d. Boundedness in practice (documented in the docs):
projection of Θ_f onto |θ| ≤ f_max and of Θ_g onto [g_min, g_max] (so ĝ > 0
and χ never blows up), δ̂ clipped to [0, δ_max] and adapted only outside the
boundary layer φ (inside it the sliding variable cannot be driven to zero by
a continuous law, and adapting there makes δ̂ drift up for ever), and all
adaptation frozen while the command saturates (conditional integration).
Adaptation is integrated with explicit Euler over the control period dt.

The source (paper 004) defines e = y_d − y, so its s is our −s; with that
substitution its eq 13–19 are the laws above term by term. Its robust term
(eq 20: u_r = sB/(σ0 s² + δ) with a δ that only falls) is replaced by ours;
:class:`SourceRobustAfsmc` runs the printed one for the measured comparison
in docs/emg-trigger.md.

Both controllers implement :class:`JointController`: ``reset()``,
``command(q, dq, q_d, dq_d, ddq_d, dt) -> torque`` (N·m, clipped to the
actuator's rated limit; NaN input gives 0) and ``state()`` (plain data, Θ for
plots). :class:`CosineTrajectory` is the triggered desired motion
q_d = ±A(1 − cos ωt).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from levels.emg_trigger import kernels
from levels.emg_trigger.kernels import afsmc_step, fuzzy_weights, pd_step

CONTROLLERS: tuple[str, ...] = ("adaptive", "pd")


class JointController(Protocol):
    """What the game needs from a joint controller."""

    name: str

    def reset(self) -> None: ...

    def retune(self, **fields: Any) -> None: ...

    def loop_args(self) -> tuple[Any, ...]: ...

    def command(
        self, q: float, dq: float, q_d: float, dq_d: float, ddq_d: float, dt: float
    ) -> float: ...

    def state(self) -> dict[str, Any]: ...


# -- fuzzy basis (eq 15) -----------------------------------------------------------


@dataclass(frozen=True)
class FuzzyBasis:
    """Product-inference fuzzy basis over a full grid of Gaussian sets (eq 15).

    ``q_centers`` (rad) and ``dq_centers`` (rad/s) the set centres per input;
    ``q_width`` and ``dq_width`` the Gaussian widths w in μ(x) = exp(−((x − c)/w)²).
    One rule per (q set, q̇ set) pair, rules ordered q-major.
    """

    q_centers: tuple[float, ...]
    q_width: float
    dq_centers: tuple[float, ...]
    dq_width: float
    _cq: np.ndarray = field(init=False, repr=False, compare=False)
    _cd: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not self.q_centers or not self.dq_centers or self.q_width <= 0 or self.dq_width <= 0:
            raise ValueError("fuzzy basis needs centres and positive widths")
        object.__setattr__(self, "_cq", np.asarray(self.q_centers, dtype=float))
        object.__setattr__(self, "_cd", np.asarray(self.dq_centers, dtype=float))

    @property
    def size(self) -> int:
        return len(self.q_centers) * len(self.dq_centers)

    def __call__(self, q: float, dq: float) -> np.ndarray:
        """ξ(x) at x = (q, q̇): non-negative, sums to 1, shape (size,)
        (:func:`levels.emg_trigger.kernels.fuzzy_weights`)."""
        xi = np.empty(self.size)
        fuzzy_weights(self._cq, self.q_width, self._cd, self.dq_width, float(q), float(dq), xi)
        return xi


def default_basis(q_span: float = 1.2, dq_span: float = 2.0, sets: int = 5) -> FuzzyBasis:
    """``sets`` evenly spaced Gaussian sets on [−q_span, q_span] rad and
    [−dq_span, dq_span] rad/s, each width one centre spacing."""
    cq = tuple(np.linspace(-q_span, q_span, sets).tolist())
    cd = tuple(np.linspace(-dq_span, dq_span, sets).tolist())
    return FuzzyBasis(cq, 2 * q_span / (sets - 1), cd, 2 * dq_span / (sets - 1))


# -- adaptive fuzzy sliding mode ---------------------------------------------------


@dataclass(frozen=True)
class AfsmcConfig:
    """Gains and bounds of the AFSMC (eq 12–20) for one joint.

    ``nominal_inertia`` J0 (kg·m²) is the designer's rough guess of the
    joint's total inertia at the output; it sets the initial gain estimate
    ĝ = 1/J0 and the projection range [g_lo, g_hi]/J0. ``lam`` λ (1/s, eq 12),
    ``k`` (1/s, eq 18), ``gamma_f`` (rad/s² per rad/s per s), ``gamma_g``,
    ``gamma_delta`` the adaptation rates; ``tau0`` τ₀ of eq 19 in (rad/s²/N·m)²;
    ``phi`` the boundary layer (rad/s); ``f_max`` (rad/s²) and ``delta_max``
    (rad/s²) the projection bounds, ``delta_init`` the initial δ̂ (rad/s²);
    ``leakage`` σ (1/s) pulls Θ_f toward 0, Θ_g toward 1/J0 and δ̂ toward
    ``delta_init`` (σ-modification against parameter drift and ratcheting);
    ``torque_limit`` the actuator's rated limit (N·m, a datasheet value, not a
    plant parameter).
    """

    nominal_inertia: float
    torque_limit: float
    lam: float = 20.0
    k: float = 20.0
    gamma_f: float = 8000.0
    gamma_g: float = 5.0
    gamma_delta: float = 50.0
    tau0: float = 1e-3
    phi: float = 0.5
    f_max: float = 200.0
    g_lo: float = 0.5
    g_hi: float = 4.0
    delta_init: float = 1.0
    delta_max: float = 10.0
    leakage: float = 0.1
    basis: FuzzyBasis = field(default_factory=default_basis)

    def __post_init__(self) -> None:
        positive = (
            self.nominal_inertia,
            self.torque_limit,
            self.lam,
            self.k,
            self.phi,
            self.f_max,
            self.g_lo,
            self.g_hi,
            self.delta_max,
        )
        if not all(v > 0 for v in positive) or self.g_lo >= self.g_hi:
            raise ValueError(f"AFSMC gains and bounds must be positive (g_lo < g_hi): {self}")
        if min(self.gamma_f, self.gamma_g, self.gamma_delta, self.tau0, self.delta_init) < 0:
            raise ValueError("AFSMC adaptation rates, tau0 and delta_init must be >= 0")


class AdaptiveFuzzySlidingMode:
    """The AFSMC of eq 12–20 for one joint (see the module docstring)."""

    name = "adaptive"

    def __init__(self, config: AfsmcConfig) -> None:
        self.config = config
        self._pack()
        self.reset()

    def retune(self, **fields: Any) -> None:
        """Replace config fields (e.g. ``k``) keeping Θ_f, Θ_g and δ̂: a therapist's gain
        change does not throw away what the controller has learnt."""
        self.config = dataclasses.replace(self.config, **fields)
        g0 = self._g0
        self._pack()
        if self._g0 != g0 or self._theta_f.size != self._xi.size:
            self.reset()  # a new nominal inertia or rule grid: nothing learnt still applies

    def _pack(self) -> None:
        """The config as the kernel's parameter vector."""
        config = self.config
        self._g0 = 1.0 / config.nominal_inertia
        c = np.zeros(kernels.AFSMC_PARAMS)
        c[kernels.C_LAM], c[kernels.C_K] = config.lam, config.k
        c[kernels.C_GAMMA_F], c[kernels.C_GAMMA_G] = config.gamma_f, config.gamma_g
        c[kernels.C_GAMMA_DELTA], c[kernels.C_TAU0] = config.gamma_delta, config.tau0
        c[kernels.C_PHI], c[kernels.C_FMAX] = config.phi, config.f_max
        c[kernels.C_GLO], c[kernels.C_GHI] = config.g_lo * self._g0, config.g_hi * self._g0
        c[kernels.C_DELTA_INIT], c[kernels.C_DELTA_MAX] = config.delta_init, config.delta_max
        c[kernels.C_LEAK], c[kernels.C_G0] = config.leakage, self._g0
        c[kernels.C_TLIM] = config.torque_limit
        c[kernels.C_QW], c[kernels.C_DQW] = config.basis.q_width, config.basis.dq_width
        self._c = c
        self._cq = np.asarray(config.basis.q_centers, dtype=float)
        self._cd = np.asarray(config.basis.dq_centers, dtype=float)
        if getattr(self, "_xi", None) is None or self._xi.size != config.basis.size:
            self._xi = np.zeros(config.basis.size)
            self._theta_f = np.zeros(0)  # a new rule grid: reset() must follow

    def reset(self) -> None:
        n = self.config.basis.size
        self._theta_f = np.zeros(n)
        self._theta_g = np.full(n, self._g0)
        self._out = np.zeros(kernels.AFSMC_OUT)
        self._out[kernels.O_GHAT] = self._g0
        self._out[kernels.O_DELTA] = float(self.config.delta_init)

    @property
    def delta(self) -> float:
        """δ̂ of eq 20, rad/s²."""
        return float(self._out[kernels.O_DELTA])

    @property
    def theta_f(self) -> np.ndarray:
        """Θ_f (rad/s²), one weight per rule (a copy)."""
        return self._theta_f.copy()

    @property
    def theta_g(self) -> np.ndarray:
        """Θ_g (rad/s² per N·m), one weight per rule (a copy)."""
        return self._theta_g.copy()

    def command(
        self, q: float, dq: float, q_d: float, dq_d: float, ddq_d: float, dt: float
    ) -> float:
        """Output torque u (N·m) of eq 18 for link state (q rad, dq rad/s) and
        desired (q_d, dq_d, ddq_d); adapts Θ_f, Θ_g, δ̂ over ``dt`` s (eq 16, 17, 20)
        in :func:`levels.emg_trigger.kernels.afsmc_step`."""
        if not (
            math.isfinite(q)
            and math.isfinite(dq)
            and math.isfinite(q_d)
            and math.isfinite(dq_d)
            and math.isfinite(ddq_d)
            and dt > 0
        ):
            self._out[kernels.O_U] = 0.0
            self._out[kernels.O_SAT] = 1.0
            return 0.0
        return afsmc_step(
            self._c,
            self._cq,
            self._cd,
            self._theta_f,
            self._theta_g,
            self._xi,
            self._out,
            q,
            dq,
            q_d,
            dq_d,
            ddq_d,
            dt,
        )

    def loop_args(self) -> tuple[Any, ...]:
        """What :func:`levels.emg_trigger.kernels.joint_loop` runs this controller with."""
        return (
            kernels.KIND_AFSMC, self._c, self._cq, self._cd, self._theta_f, self._theta_g,
            self._xi, self._out, _NO_PD,
        )  # fmt: skip

    def state(self) -> dict[str, Any]:
        """Θ_f (rad/s²), Θ_g (rad/s² per N·m), δ̂ (rad/s²) and the last step's
        s, f̂, ĝ, u, u_r, saturated."""
        o = self._out.tolist()
        return {
            "theta_f": self.theta_f,
            "theta_g": self.theta_g,
            "delta": o[kernels.O_DELTA],
            "s": o[kernels.O_S],
            "f_hat": o[kernels.O_FHAT],
            "g_hat": o[kernels.O_GHAT],
            "u": o[kernels.O_U],
            "u_r": o[kernels.O_UR],
            "saturated": o[kernels.O_SAT],
        }


# -- the source's robust term (eq 20 as printed), for comparison -------------------


@dataclass(frozen=True)
class SourceRobustTerm:
    """Constants of the source's robust term (paper 004, eq 20), which it does not give.

    ``eps_f`` ε̄_f (N·m) and ``eps_g`` ε̄_g (dimensionless) bound the fuzzy models'
    errors, ``eps0`` ε0 is the generalized inverse's regulariser of u_0 (as τ₀),
    ``sigma0`` σ0 (s/rad), ``eta0`` η0 (rad/s per N·m·s), ``delta0`` δ(0) (rad/s),
    ``delta_floor`` the smallest δ the step keeps (the printed law reaches 0 in
    finite time, and u_r = sB/(σ0 s² + δ) is then unbounded as s → 0).
    """

    eps_f: float = 1.5
    eps_g: float = 0.5
    eps0: float = 1e-3
    sigma0: float = 1.0
    eta0: float = 1.0
    delta0: float = 1.0
    delta_floor: float = 1e-6


class SourceRobustAfsmc(AdaptiveFuzzySlidingMode):
    """The AFSMC with the source's robust term in place of ours: a measurement aid.

    In the source's sign convention (e = y_d − y, so its s is our −s) eq 20 reads
    ``u = u_c + u_r``, ``u_r = s B / (σ0 s² + δ)``,
    ``B = ε̄_f + ε̄_g |u_c| + |u_0|``, ``u_0 = ε0 (ε0 + ĝ²)⁻¹ (−f̂ + ζ + K0 s)`` and
    ``δ̇ = −η0 |s B| / (σ0 s² + δ)``, δ(0) > 0. Everything else (eq 12–19, the
    projection, leakage of Θ and conditional integration) is as in
    :class:`AdaptiveFuzzySlidingMode`. Plain Python (not the game's kernel): it
    exists to measure the departure listed in docs/emg-trigger.md.
    """

    name = "adaptive-source-eq20"

    def __init__(self, config: AfsmcConfig, robust: SourceRobustTerm | None = None) -> None:
        self.robust = robust or SourceRobustTerm()
        super().__init__(config)

    def reset(self) -> None:
        super().reset()
        self._delta = float(self.robust.delta0)
        self._out[kernels.O_DELTA] = self._delta

    @property
    def delta(self) -> float:
        """δ of the source's eq 20, rad/s."""
        return self._delta

    def command(
        self, q: float, dq: float, q_d: float, dq_d: float, ddq_d: float, dt: float
    ) -> float:
        c, r = self.config, self.robust
        if not all(math.isfinite(v) for v in (q, dq, q_d, dq_d, ddq_d)) or dt <= 0:
            self._out[kernels.O_U], self._out[kernels.O_SAT] = 0.0, 1.0
            return 0.0
        s = (dq - dq_d) + c.lam * (q - q_d)  # ours; the source's is −s
        xi = self.config.basis(q, dq)
        f_hat = float(self._theta_f @ xi)
        g_hat = float(self._theta_g @ xi)
        v = -f_hat + ddq_d - c.lam * (dq - dq_d) - c.k * s  # −f̂ + ζ + K0 s_source
        u_c = g_hat / (g_hat * g_hat + c.tau0) * v  # eq 19
        u_0 = r.eps0 / (r.eps0 + g_hat * g_hat) * v
        b = r.eps_f + r.eps_g * abs(u_c) + abs(u_0)
        den = r.sigma0 * s * s + self._delta
        u_r = -s * b / den  # the source's s_source·B/(σ0 s² + δ)
        u = u_c + u_r
        lim = c.torque_limit
        saturated = abs(u) > lim
        u = max(-lim, min(lim, u))
        if not saturated:
            keep = 1.0 - c.leakage * dt
            g_lo, g_hi = c.g_lo * self._g0, c.g_hi * self._g0
            self._theta_f = np.clip(
                (self._theta_f + c.gamma_f * s * dt * xi) * keep, -c.f_max, c.f_max
            )
            self._theta_g = np.clip(
                self._theta_g * keep + c.leakage * dt * self._g0 + c.gamma_g * s * u * dt * xi,
                g_lo,
                g_hi,
            )
        self._delta = max(r.delta_floor, self._delta - r.eta0 * abs(s * b) / den * dt)
        o = self._out
        o[kernels.O_S], o[kernels.O_FHAT], o[kernels.O_GHAT] = s, f_hat, g_hat
        o[kernels.O_U], o[kernels.O_UR], o[kernels.O_SAT] = u, u_r, 1.0 if saturated else 0.0
        o[kernels.O_DELTA] = self._delta
        return u


# -- PD ----------------------------------------------------------------------------


@dataclass(frozen=True)
class PdConfig:
    """Plain PD u = −kp e − kd ė: ``kp`` N·m/rad, ``kd`` N·m·s/rad, clipped to
    ``torque_limit`` N·m. No model, no gravity compensation (the source's
    comparison)."""

    kp: float
    kd: float
    torque_limit: float

    def __post_init__(self) -> None:
        if self.kp < 0 or self.kd < 0 or self.torque_limit <= 0:
            raise ValueError(f"PD needs kp, kd >= 0 and torque_limit > 0: {self}")


class PdController:
    """The comparison controller (:func:`levels.emg_trigger.kernels.pd_step`)."""

    name = "pd"

    def __init__(self, config: PdConfig) -> None:
        self.config = config
        self._pack()
        self.reset()

    def _pack(self) -> None:
        pd = np.zeros(kernels.PD_PARAMS)
        pd[kernels.PD_KP], pd[kernels.PD_KD] = self.config.kp, self.config.kd
        pd[kernels.PD_TLIM] = self.config.torque_limit
        self._pd = pd

    def retune(self, **fields: Any) -> None:
        """Replace config fields (e.g. ``kp``, ``kd``)."""
        self.config = dataclasses.replace(self.config, **fields)
        self._pack()

    def reset(self) -> None:
        self._out = np.zeros(kernels.AFSMC_OUT)

    def command(
        self, q: float, dq: float, q_d: float, dq_d: float, ddq_d: float, dt: float
    ) -> float:
        if not (
            math.isfinite(q) and math.isfinite(dq) and math.isfinite(q_d) and math.isfinite(dq_d)
        ):
            self._out[kernels.O_U], self._out[kernels.O_SAT] = 0.0, 1.0
            return 0.0
        return pd_step(self._pd, self._out, q, dq, q_d, dq_d)

    def loop_args(self) -> tuple[Any, ...]:
        """What :func:`levels.emg_trigger.kernels.joint_loop` runs this controller with."""
        return (kernels.KIND_PD, _NO_AFSMC, _NO_GRID, _NO_GRID, _NO_GRID, _NO_GRID, _NO_GRID,
                self._out, self._pd)  # fmt: skip

    def state(self) -> dict[str, Any]:
        """No adaptive parameters: empty Θ arrays, plus the last e, u."""
        o = self._out.tolist()
        return {
            "theta_f": np.zeros(0),
            "theta_g": np.zeros(0),
            "delta": 0.0,
            "u": o[kernels.O_U],
            "e": o[kernels.O_S],
            "saturated": o[kernels.O_SAT],
        }


#: placeholders for the arrays of the controller kind ``joint_loop`` does not run
_NO_PD = np.zeros(kernels.PD_PARAMS)
_NO_AFSMC = np.zeros(kernels.AFSMC_PARAMS)
_NO_GRID = np.zeros(1)


# -- defaults per joint ------------------------------------------------------------

# The designer's guesses (kg·m² at the output): the exoskeleton alone with its
# motor, no arm. The true totals (0.223 elbow, 0.038 wrist for the default
# subject) are larger, which the adaptation has to find.
NOMINAL_INERTIA = {"elbow": 0.15, "wrist": 0.033}
RATED_TORQUE = {"elbow": 30.0, "wrist": 8.0}  # N·m, actuator datasheet limits
# Per-joint AFSMC gains (the rest are AfsmcConfig's defaults).
AFSMC_GAINS: dict[str, dict[str, float]] = {"elbow": {}, "wrist": {"lam": 30.0, "k": 30.0}}
# PD gains tuned on the default joints by the rule of docs/emg-trigger.md
# (bench/emg_joint.py --tune-pd): kp = (kd / 2ζ)² / J0 with ζ = 0.7 on the
# nominal inertia, and the largest kd on the grid that does not chatter even
# with a 1.5x actuator gain error (the margin the AFSMC defaults also meet).
PD_GAINS = {"elbow": (666.7, 14.0), "wrist": (313.1, 4.5)}
PD_ZETA = 0.7


def make_controller(kind: str, joint: str, **overrides: Any) -> JointController:
    """The default ``kind`` ("adaptive" or "pd") controller for ``joint``
    ("wrist" or "elbow"); ``overrides`` replace config fields."""
    if joint not in NOMINAL_INERTIA:
        raise ValueError(f"unknown joint {joint!r}; known: {', '.join(NOMINAL_INERTIA)}")
    if kind == "adaptive":
        cfg: dict[str, Any] = dict(
            nominal_inertia=NOMINAL_INERTIA[joint], torque_limit=RATED_TORQUE[joint]
        )
        cfg.update(AFSMC_GAINS[joint])
        cfg.update(overrides)
        return AdaptiveFuzzySlidingMode(AfsmcConfig(**cfg))
    if kind == "pd":
        kp, kd = PD_GAINS[joint]
        pd: dict[str, Any] = dict(kp=kp, kd=kd, torque_limit=RATED_TORQUE[joint])
        pd.update(overrides)
        return PdController(PdConfig(**pd))
    raise ValueError(f"unknown controller {kind!r}; known: {', '.join(CONTROLLERS)}")


# -- desired trajectory ------------------------------------------------------------


class CosineTrajectory:
    """The triggered desired motion q_d = d·A(1 − cos ωτ), τ = t − t0 ∈ [0, 2π/ω].

    ``amplitude`` A (rad, > 0; the peak is 2A at τ = π/ω), ``omega`` ω (rad/s;
    the source's ω = 1 gives a 2π s movement), direction d = +1 flexion,
    −1 extension. A movement starts on :meth:`start` and ends on its own after
    one period, back at q_d = 0; between movements q_d = q̇_d = q̈_d = 0. A
    trigger during a movement is refused (``start`` returns False), so the
    reference never jumps. Amplitude and ω are read at the start of a movement,
    so changing them mid-movement takes effect from the next one. The profile's
    acceleration steps from 0 to d·Aω² at the start and back at the end
    (position and velocity are continuous).
    """

    def __init__(self, amplitude: float, omega: float = 1.0) -> None:
        self.amplitude = amplitude
        self.omega = omega
        self._check(amplitude, omega)
        self._t0 = 0.0
        self._dir = 0
        self._a = 0.0
        self._w = omega

    @staticmethod
    def _check(amplitude: float, omega: float) -> None:
        if not (amplitude > 0 and math.isfinite(amplitude) and omega > 0 and math.isfinite(omega)):
            raise ValueError(
                f"trajectory needs amplitude > 0 and omega > 0, got {amplitude}, {omega}"
            )

    @property
    def duration(self) -> float:
        """Length of one movement at the current ω, s."""
        return 2.0 * math.pi / self.omega

    def active(self, t: float) -> bool:
        return self._dir != 0 and t < self._t0 + 2.0 * math.pi / self._w

    @property
    def direction(self) -> int:
        """+1 flexion, −1 extension, 0 idle (as of the last ``sample``/``start``)."""
        return self._dir

    def start(self, direction: int, t: float) -> bool:
        """Begin a movement at time ``t`` s in ``direction`` (+1 flex, −1 extend).
        Returns False (and changes nothing) if one is still running."""
        if direction not in (1, -1):
            raise ValueError(f"direction must be +1 or -1, got {direction}")
        if self.active(t):
            return False
        self._check(self.amplitude, self.omega)
        self._t0, self._dir = float(t), int(direction)
        self._a, self._w = float(self.amplitude), float(self.omega)
        return True

    def params(self) -> np.ndarray:
        """(start s, direction ±1 or 0 idle, A rad, ω rad/s) of the current movement, as
        :func:`levels.emg_trigger.kernels.joint_loop` takes them."""
        return np.array([self._t0, float(self._dir), self._a, self._w])

    def sample(self, t: float) -> tuple[float, float, float]:
        """(q_d rad, q̇_d rad/s, q̈_d rad/s²) at time ``t`` s."""
        if self._dir == 0:
            return 0.0, 0.0, 0.0
        tau = t - self._t0
        if tau < 0.0 or tau >= 2.0 * math.pi / self._w:
            if tau >= 0.0:
                self._dir = 0  # the movement is over
            return 0.0, 0.0, 0.0
        a, w, d = self._a, self._w, self._dir
        wt = w * tau
        return d * a * (1.0 - math.cos(wt)), d * a * w * math.sin(wt), d * a * w * w * math.cos(wt)


# -- tracking metrics --------------------------------------------------------------


class TrackingMetrics:
    """RMS, maximum and final tracking error (rad) of one movement."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._n = 0
        self._sq = 0.0
        self._max = 0.0
        self._last = 0.0

    def add(self, error: float) -> None:
        """Record one control step's error q − q_d (rad); NaN is skipped."""
        if not math.isfinite(error):
            return
        self._n += 1
        self._sq += error * error
        self._max = max(self._max, abs(error))
        self._last = error

    @property
    def count(self) -> int:
        return self._n

    def result(self) -> dict[str, float]:
        """``rms_rad``, ``max_rad``, ``final_rad`` (|last error|); zeros if empty."""
        if self._n == 0:
            return {"rms_rad": 0.0, "max_rad": 0.0, "final_rad": 0.0}
        return {
            "rms_rad": math.sqrt(self._sq / self._n),
            "max_rad": self._max,
            "final_rad": abs(self._last),
        }
