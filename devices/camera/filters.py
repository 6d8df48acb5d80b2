"""The One Euro filter (Casiez, Roussel & Vogel 2012) for positions and orientations.

"1€ Filter: A Simple Speed-based Low-pass Filter for Noisy Input in
Interactive Systems" (CHI 2012). A first-order low-pass filter whose cutoff
rises with the speed of the signal: at rest a low cutoff removes jitter, in
motion a high cutoff removes lag. For a sample X_i at time t_i, with
T_e = t_i − t_{i−1}:

    α(f_c) = 1 / (1 + τ/T_e),   τ = 1/(2π f_c)                 (smoothing factor)
    Ẋ_i   = (X_i − X̂_{i−1}) / T_e,   Ẋ̂_i = α(f_d) Ẋ_i + (1 − α(f_d)) Ẋ̂_{i−1}
    f_c   = f_min + β |Ẋ̂_i|
    X̂_i   = α(f_c) X_i + (1 − α(f_c)) X̂_{i−1}

Parameters: ``min_cutoff`` f_min (Hz) sets the jitter left at rest,
``beta`` β (Hz per unit/s) how fast the cutoff opens with speed, and
``d_cutoff`` f_d (Hz) smooths the speed estimate. The paper's tuning: with
β = 0, lower f_min until the jitter at rest is acceptable; then raise β
until the lag in quick motion is.

Vectors (a position): one cutoff for all coordinates, from the norm of the
filtered velocity, so a movement is smoothed the same in every direction.
Orientations (unit quaternions): the velocity is the angular velocity
ω_i = log(q_i q̂_{i−1}*) / T_e (rad/s, the rotation vector of the step from
the estimate to the sample, base frame), filtered as a vector like Ẋ, and
the update is the spherical interpolation q̂_i = slerp(q̂_{i−1}, q_i, α(f_c)),
the rotation analogue of the first-order filter. About a fixed axis this
is exactly the scalar filter of the angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from devices.base import quat_conjugate, quat_multiply, quat_to_rotvec


def smoothing_factor(cutoff_hz: float, dt: float) -> float:
    """α = 1 / (1 + τ/T_e) with τ = 1/(2π f_c); in (0, 1] for f_c > 0, T_e > 0."""
    tau = 1.0 / (2.0 * math.pi * cutoff_hz)
    return 1.0 / (1.0 + tau / dt)


@dataclass(frozen=True)
class OneEuroParams:
    """Parameters of one One Euro filter.

    Attributes:
        min_cutoff: f_min, Hz (> 0): the cutoff at rest.
        beta: β, Hz per (unit/s) (>= 0): cutoff added per unit of speed.
        d_cutoff: f_d, Hz (> 0): cutoff of the speed estimate.
    """

    min_cutoff: float
    beta: float
    d_cutoff: float = 1.0

    def __post_init__(self) -> None:
        for name in ("min_cutoff", "d_cutoff"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 < v <= 1000.0):
                raise ValueError(f"{name} must be a frequency in (0, 1000] Hz, got {v!r}")
        if not (math.isfinite(self.beta) and 0.0 <= self.beta <= 1000.0):
            raise ValueError(f"beta must be in [0, 1000], got {self.beta!r}")


#: positions in mm: 1 Hz at rest, +1 Hz per 20 mm/s (11 Hz at 200 mm/s); docs/camera.md
#: gives the jitter and lag measured with these on synthetic video
POSITION_PARAMS = OneEuroParams(min_cutoff=1.0, beta=0.05, d_cutoff=1.0)
#: orientations in rad: 1 Hz at rest, +2 Hz per rad/s (3 Hz at 57 °/s)
ROTATION_PARAMS = OneEuroParams(min_cutoff=1.0, beta=2.0, d_cutoff=1.0)


class OneEuroVector:
    """One Euro filter of a vector signal (one shared cutoff, from the speed's norm)."""

    def __init__(self, params: OneEuroParams) -> None:
        self.params = params
        self.reset()

    def reset(self) -> None:
        self._t: float | None = None
        self._x: np.ndarray | None = None
        self._dx: np.ndarray | None = None
        self.cutoff = self.params.min_cutoff

    @property
    def value(self) -> np.ndarray | None:
        return None if self._x is None else self._x.copy()

    def __call__(self, t: float, x: object) -> np.ndarray:
        """Filter sample ``x`` taken at time ``t`` (s, increasing); returns X̂.

        The first sample (or one at a time not after the previous one) passes
        unchanged and restarts the speed estimate at zero.
        """
        v = np.asarray(x, dtype=np.float64).reshape(-1)
        if self._x is None or self._t is None or not t > self._t or self._x.shape != v.shape:
            self._t, self._x, self._dx = float(t), v.copy(), np.zeros_like(v)
            self.cutoff = self.params.min_cutoff
            return v.copy()
        p = self.params
        dt = float(t) - self._t
        dx = (v - self._x) / dt
        ad = smoothing_factor(p.d_cutoff, dt)
        prev_dx = self._dx if self._dx is not None else np.zeros_like(v)
        self._dx = ad * dx + (1.0 - ad) * prev_dx
        self.cutoff = p.min_cutoff + p.beta * float(np.linalg.norm(self._dx))
        a = smoothing_factor(self.cutoff, dt)
        self._x = a * v + (1.0 - a) * self._x
        self._t = float(t)
        return self._x.copy()


def slerp(q0: np.ndarray, q1: np.ndarray, u: float) -> np.ndarray:
    """Spherical interpolation of unit quaternions (w, x, y, z), u in [0, 1], shortest arc."""
    d = float(np.dot(q0, q1))
    if d < 0.0:
        q1, d = -q1, -d
    theta = math.acos(min(1.0, d))
    s = math.sin(theta)
    if s < 1e-9:  # the same rotation to rounding: linear interpolation, renormalised
        q = q0 + u * (q1 - q0)
        return q / np.linalg.norm(q)
    return (math.sin((1.0 - u) * theta) * q0 + math.sin(u * theta) * q1) / s


class OneEuroRotation:
    """One Euro filter of an orientation given as a unit quaternion (w, x, y, z)."""

    def __init__(self, params: OneEuroParams) -> None:
        self.params = params
        self.reset()

    def reset(self) -> None:
        self._t: float | None = None
        self._q: np.ndarray | None = None
        self._w = np.zeros(3)
        self.cutoff = self.params.min_cutoff

    @property
    def value(self) -> np.ndarray | None:
        return None if self._q is None else self._q.copy()

    def __call__(self, t: float, q: object) -> np.ndarray:
        """Filter the orientation ``q`` at time ``t`` (s); returns q̂ (a unit quaternion)."""
        v = np.asarray(q, dtype=np.float64).reshape(4)
        v = v / np.linalg.norm(v)
        if self._q is None or self._t is None or not t > self._t:
            self._t, self._q, self._w = float(t), v.copy(), np.zeros(3)
            self.cutoff = self.params.min_cutoff
            return v.copy()
        p = self.params
        dt = float(t) - self._t
        omega = quat_to_rotvec(quat_multiply(v, quat_conjugate(self._q))) / dt
        ad = smoothing_factor(p.d_cutoff, dt)
        self._w = ad * omega + (1.0 - ad) * self._w
        self.cutoff = p.min_cutoff + p.beta * float(np.linalg.norm(self._w))
        a = smoothing_factor(self.cutoff, dt)
        self._q = slerp(self._q, v, a)
        self._t = float(t)
        return self._q.copy()


class PoseFilter:
    """One Euro filters of one marker's position (mm) and orientation (quaternion)."""

    def __init__(
        self,
        position: OneEuroParams = POSITION_PARAMS,
        rotation: OneEuroParams = ROTATION_PARAMS,
    ) -> None:
        self.position = OneEuroVector(position)
        self.rotation = OneEuroRotation(rotation)

    def reset(self) -> None:
        self.position.reset()
        self.rotation.reset()

    def __call__(self, t: float, position: object, quat: object) -> tuple[np.ndarray, np.ndarray]:
        return self.position(t, position), self.rotation(t, quat)
