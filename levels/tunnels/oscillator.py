"""Rhythmic task model: a limit-cycle oscillator driving a learned periodic output.

Equations (numbered as in docs/tunnels.md, section "Task model"):

(O1) ẋ1 = −(μ/r0)(r − r0)·x1 − k²·x2
(O2) ẋ2 = [−(μ/r0)(r − r0)·x2 + x1] / (1 + κ·‖y − y_d‖²)
(O3) r  = x1²/2 + k²·x2²/2                  energy, converges to r0
(O4) φ  = atan2(x1, k·x2)                   the phase as written turns at −k (clockwise);
     ϕ  = atan2(k·x2, x1) = π/2 − φ         the phase we use turns at +k, ϕ ∈ [0, 2π)
(O5) ψ_i(ϕ) = exp(−d(ϕ, c_i)² / σ²),  d = periodic distance in (−π, π]
     Ψ_i = ψ_i / Σ_j ψ_j                    normalised kernels, c_i = 2π i / N
(O6) dy_d/dt = (ϕ̇ / k_demo) · [ √r0 · Ψ(ϕ)·w + β (y_m − y_d) ] + κ_y (y − y_d)

Without output feedback ϕ̇ = k exactly, so (O6) is the issue's
ẏ_d = f(ϕ) + β(y_m − y_d) with f = Ψ·w·√r0, both terms scaled by k/k_demo.
Scaling the β term too makes (O6) a pure function of the phase: its periodic
solution is y_d(ϕ) = y_m + √r0 · z(ϕ), with z the demonstrated cycle, at
*every* frequency. Hence the amplitude law (A1):

    A(r0) = √r0 · A_demo        (peak-to-peak about y_m, any k)

and the period law 2π/k. While the tracking error is large, (O2) slows the
phase and with it the whole trajectory. The source's output coupling κ_y (its
eq. 2) pulls y_d towards the measured output y at rate κ_y (1/s); it is
applied as a separate implicit step, ``y_d ← (y_d + dt·κ_y·y)/(1 + dt·κ_y)``,
so any κ_y is stable. The game leaves it at 0 by default (docs/tunnels.md,
"Departures from the source").

Per tick, Ψ(ϕ)·w is looked up in a table on a fine phase grid (linear
interpolation; the table is a cache of the learned weights), and the step and
the preview run compiled (:func:`levels.tunnels.kernels.task_step`,
:func:`~levels.tunnels.kernels.task_preview`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from levels.tunnels import kernels as K

TWO_PI = 2.0 * math.pi
TABLE_BINS = 2048


def periodic_distance(phi: np.ndarray | float, c: np.ndarray | float) -> np.ndarray:
    """Signed distance ``phi − c`` wrapped into (−π, π], rad."""
    d = np.asarray(phi, dtype=float) - np.asarray(c, dtype=float)
    return (d + math.pi) % TWO_PI - math.pi


@dataclass(frozen=True)
class Kernels:
    """N Gaussian phase kernels (O5): centres ``2π i/N``, common width σ (rad)."""

    n: int
    width: float = 1.0  # σ in units of the spacing 2π/N

    @property
    def centres(self) -> np.ndarray:
        """c_i = 2π i / N, rad."""
        return np.arange(self.n) * (TWO_PI / self.n)

    @property
    def sigma(self) -> float:
        """Kernel width σ, rad."""
        return self.width * TWO_PI / self.n

    def __call__(self, phi: np.ndarray | float) -> np.ndarray:
        """Normalised activations Ψ, shape ``(..., N)``, each row summing to 1."""
        d = periodic_distance(np.asarray(phi, dtype=float)[..., None], self.centres)
        psi = np.exp(-(d * d) / (self.sigma**2))
        return psi / psi.sum(axis=-1, keepdims=True)


@dataclass
class TaskModel:
    """A learned periodic task for ``n_joints`` outputs (O5, O6).

    Attributes:
        kernels: the phase kernels.
        w: forcing weights, shape (N, n_joints), output unit/s at k_demo.
        v: steady-state shape weights z(ϕ) = Ψ(ϕ)·v, output unit, about y_m.
        y_m: centre of the oscillation per joint (output unit).
        k_demo: frequency of the demonstration, rad/s.
        beta: output attractor gain β, 1/s.
        unit: output unit ("rad" or "N·m").
        labels: joint names.
    """

    kernels: Kernels
    w: np.ndarray
    v: np.ndarray
    y_m: np.ndarray
    k_demo: float
    beta: float
    unit: str = ""
    labels: tuple[str, ...] = ("mcp", "pip")
    _tables: tuple[list[list[float]], list[list[float]]] | None = field(
        default=None, repr=False, compare=False
    )

    @property
    def n_joints(self) -> int:
        return int(self.w.shape[1])

    def forcing(self, phi: np.ndarray | float) -> np.ndarray:
        """Ψ(ϕ)·w at r0 = 1 and k = k_demo, shape (..., n_joints)."""
        return self.kernels(phi) @ self.w

    def shape(self, phi: np.ndarray | float) -> np.ndarray:
        """Steady-state cycle z(ϕ) = Ψ(ϕ)·v about y_m, shape (..., n_joints)."""
        return self.kernels(phi) @ self.v

    def amplitude(self, r0: float = 1.0) -> np.ndarray:
        """Peak-to-peak amplitude per joint at energy r0 (A1): √r0 · A_demo."""
        z = self.shape(np.linspace(0.0, TWO_PI, 720, endpoint=False))
        return math.sqrt(r0) * (z.max(axis=0) - z.min(axis=0))

    def tables(self) -> tuple[list[list[float]], list[list[float]]]:
        """(forcing, shape) tabulated per joint on TABLE_BINS + 1 phase points."""
        if self._tables is None:
            grid = np.linspace(0.0, TWO_PI, TABLE_BINS + 1)
            f = self.forcing(grid)
            z = self.shape(grid)
            self._tables = (
                [f[:, j].tolist() for j in range(self.n_joints)],
                [z[:, j].tolist() for j in range(self.n_joints)],
            )
        return self._tables


def _state_slot(i: int, doc: str) -> property:
    """A float property stored at index ``i`` of the generator's state vector ``_g``."""

    def get(self: TaskGenerator) -> float:
        return float(self._g[i])

    def put(self: TaskGenerator, value: float) -> None:
        self._g[i] = value

    return property(get, put, doc=doc)


class TaskGenerator:
    """Integrates (O1)–(O6) with a fixed step (compiled: :mod:`levels.tunnels.kernels`).

    ``step(r0, k, err_sq, dt)`` advances by ``dt`` s with the live amplitude
    ``r0`` (energy, (0, 1]), frequency ``k`` (rad/s, > 0) and the squared
    tracking error ``err_sq = ‖y − y_d‖²`` (output unit²) that slows the phase.
    Changing ``k`` rescales x2 so that the energy r and the phase ϕ stay
    continuous; y_d is an integrated state, so it never jumps.

    The state lives in a float vector (slots ``G_*`` of the kernels module);
    ``x1``, ``x2``, ``k``, ``r0``, ``phase``, ``phase_rate`` and ``y`` read and
    write it as plain floats.
    """

    def __init__(
        self, model: TaskModel, mu: float = 2.0, kappa: float = 0.0, kappa_y: float = 0.0
    ) -> None:
        self.model = model
        self.mu = float(mu)
        self.kappa = float(kappa)
        self.kappa_y = float(kappa_y)
        ftab, ztab = model.tables()
        self._f = np.ascontiguousarray(ftab, dtype=np.float64)
        self._z = np.ascontiguousarray(ztab, dtype=np.float64)
        self._ztab = ztab
        self._ym = np.array([float(v) for v in model.y_m])
        n = len(self._ym)
        self._y = np.zeros(n)
        self._ahead = np.zeros(n)
        self._no_meas = np.zeros(n)
        self._meas = np.zeros(n)
        g = self._g = np.zeros(K.GEN)
        g[K.G_MU] = self.mu
        g[K.G_KAPPA] = self.kappa
        g[K.G_KAPPA_Y] = self.kappa_y
        g[K.G_INV_KD] = 1.0 / model.k_demo
        g[K.G_BETA] = float(model.beta)
        g[K.G_SCALE] = TABLE_BINS / TWO_PI
        self.reset()

    def reset(self, r0: float = 1.0, k: float | None = None, phase: float = 0.0, y=None) -> None:
        """Start on the limit cycle at phase ``phase`` (rad); y_d on its cycle unless given."""
        k = self.model.k_demo if k is None else float(k)
        g = self._g
        r0 = float(r0)
        amp = math.sqrt(2.0 * r0)
        # ϕ = atan2(k x2, x1): x1 = √(2r)·cos ϕ, k·x2 = √(2r)·sin ϕ  -> r = r0
        g[K.G_K] = k
        g[K.G_R0] = r0
        g[K.G_X1] = amp * math.cos(phase)
        g[K.G_X2] = amp * math.sin(phase) / k
        g[K.G_PHASE] = phase = phase % TWO_PI
        g[K.G_RATE] = k
        if y is None:
            sr = math.sqrt(r0)
            ym = self._ym.tolist()
            self.y = [ym[j] + sr * self._lookup(self._ztab[j], phase) for j in range(len(ym))]
        else:
            self.y = y

    x1 = _state_slot(K.G_X1, "Oscillator state x1 of (O1).")
    x2 = _state_slot(K.G_X2, "Oscillator state x2 of (O2).")
    k = _state_slot(K.G_K, "Frequency k, rad/s.")
    r0 = _state_slot(K.G_R0, "Energy target r0 of the last step.")
    phase = _state_slot(K.G_PHASE, "Phase ϕ of (O4), rad in [0, 2π).")
    phase_rate = _state_slot(K.G_RATE, "Phase rate over the last step, rad/s.")

    @property
    def y(self) -> list[float]:
        """y_d per joint (a new list)."""
        return self._y.tolist()

    @y.setter
    def y(self, values) -> None:
        self._y[:] = [float(v) for v in values]

    @property
    def energy(self) -> float:
        """r of (O3)."""
        x1, x2, k = self.x1, self.x2, self.k
        return 0.5 * (x1 * x1 + k * k * x2 * x2)

    @property
    def written_phase(self) -> float:
        """φ = atan2(x1, k·x2) of (O4) as written in the source; it decreases at rate k."""
        return math.atan2(self.x1, self.k * self.x2)

    def _lookup(self, tab: list[float], phi: float) -> float:
        u = phi * (TABLE_BINS / TWO_PI)
        i = int(u)
        if i >= TABLE_BINS:
            i = TABLE_BINS - 1
        a = tab[i]
        return a + (u - i) * (tab[i + 1] - a)

    def preview(self, horizon: float) -> list[float]:
        """y_d about ``horizon`` s ahead (or behind, < 0) on the current cycle, no slowing."""
        out = self._ahead
        K.task_preview(self._g, self._ym, self._z, horizon, out)
        return out.tolist()

    def step(self, r0: float, k: float, err_sq: float, dt: float, y_meas=None) -> list[float]:
        """Advance (O1)–(O6) by ``dt`` s and return y_d per joint (a new list).

        ``y_meas`` (the measured output per joint, or None: no coupling this tick) feeds
        the κ_y term of (O6).
        """
        if y_meas is None:
            meas = self._no_meas
        else:
            meas = self._meas
            meas[:] = y_meas
        coupled = y_meas is not None
        K.task_step(self._g, self._y, self._ym, self._f, r0, k, err_sq, dt, meas, coupled)
        return self._y.tolist()
