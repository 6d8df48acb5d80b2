"""Learning the rhythmic task from a demonstration (docs/tunnels.md, "Learning").

- :class:`RLS`: recursive least squares with forgetting, shared by all outputs
  (the regressor Ψ(ϕ) is the same for every joint).
- :func:`load_demonstration` (:mod:`levels.tunnels.demonstration`): the
  joint-angle CSV the task is learnt from.
- :func:`phase_from_cycles`: the demonstration's phase, uniform within each
  cycle between upward mean crossings of the first joint (handles a slowly
  drifting frequency of a real recording).
- :func:`learn_task`: w from f_target = ẏ_demo·k_demo/ϕ̇ − β(y_m − y_demo) (L1)
  and the steady-state cycle v from z_target = y_demo − y_m (L2), both by RLS.
- :func:`torque_task`: the two-step pipeline: run the learned joint angles on
  the simulated exoskeleton in impedance mode with a passive finger, record the
  SEA torques, and learn the torque task from them (L3).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from levels.tunnels.demonstration import (
    DEFAULT_DEMO,
    Demonstration,
    DemonstrationError,
    _uniform,
    load_demonstration,
    phase_from_cycles,
)
from levels.tunnels.oscillator import TWO_PI, Kernels, TaskGenerator, TaskModel

__all__ = [
    "DEFAULT_DEMO",
    "RLS",
    "Demonstration",
    "DemonstrationError",
    "TaskBundle",
    "angle_task",
    "learn_task",
    "load_demonstration",
    "phase_from_cycles",
    "record_torques",
    "torque_task",
]


class RLS:
    """Recursive least squares ``y ≈ φᵀ W`` for several outputs at once.

    P starts at ``delta·I``; ``lam`` in (0, 1] is the forgetting factor.
    """

    def __init__(self, n_features: int, n_outputs: int, lam: float = 1.0, delta: float = 1e3):
        if not 0.0 < lam <= 1.0:
            raise ValueError(f"forgetting factor must be in (0, 1], got {lam}")
        self.W = np.zeros((n_features, n_outputs))
        self.P = np.eye(n_features) * delta
        self.lam = lam
        self.n = 0

    def update(self, phi: np.ndarray, y: np.ndarray) -> None:
        """One RLS step with regressor ``phi`` (n_features,) and target ``y`` (n_outputs,)."""
        P = self.P
        Pphi = P @ phi
        gain = Pphi / (self.lam + phi @ Pphi)
        self.W += np.outer(gain, y - phi @ self.W)
        self.P = (P - np.outer(gain, Pphi)) / self.lam
        self.n += 1

    def predict(self, phi: np.ndarray) -> np.ndarray:
        """``phiᵀ W``: shape (..., n_outputs)."""
        return phi @ self.W


def learn_task(
    t: np.ndarray,
    y: np.ndarray,
    phase: np.ndarray,
    k_demo: float,
    *,
    n_kernels: int = 30,
    kernel_width: float = 1.0,
    beta: float = 2.0,
    unit: str = "",
    passes: int = 1,
) -> TaskModel:
    """Learn w (L1) and v (L2) by RLS from samples on a known phase.

    ``t`` s, ``y`` shape (n, n_joints), ``phase`` unwrapped rad (increasing).
    """
    y = np.asarray(y, dtype=float)
    y_m = y.mean(axis=0)
    ydot = np.gradient(y, t, axis=0)
    rate = np.gradient(phase, t)
    if not np.all(rate > 0):
        raise ValueError("the phase must increase")
    f_target = ydot * (k_demo / rate)[:, None] - beta * (y_m - y)  # (L1)
    z_target = y - y_m  # (L2)
    kernels = Kernels(n_kernels, kernel_width)
    psi = kernels(np.mod(phase, TWO_PI))
    rls = RLS(n_kernels, 2 * y.shape[1])
    targets = np.hstack([f_target, z_target])
    for _ in range(passes):
        for i in range(psi.shape[0]):
            rls.update(psi[i], targets[i])
    n = y.shape[1]
    return TaskModel(
        kernels=kernels,
        w=rls.W[:, :n].copy(),
        v=rls.W[:, n:].copy(),
        y_m=y_m,
        k_demo=float(k_demo),
        beta=float(beta),
        unit=unit,
    )


def angle_task(
    demo: Demonstration, *, n_kernels: int = 30, kernel_width: float = 1.0, beta: float = 2.0
) -> tuple[TaskModel, dict]:
    """Step 1: the joint-angle task and fit statistics (normalised RMSE per joint)."""
    t, q = _uniform(demo)
    phase, k_demo, sel = phase_from_cycles(t, q)
    ts, qs, ps = t[sel], q[sel], phase[sel]
    model = learn_task(
        ts, qs, ps, k_demo, n_kernels=n_kernels, kernel_width=kernel_width, beta=beta, unit="rad"
    )
    fit = model.y_m + model.shape(np.mod(ps, TWO_PI))
    span = qs.max(axis=0) - qs.min(axis=0)
    nrmse = np.sqrt(np.mean((fit - qs) ** 2, axis=0)) / span
    return model, {
        "k_demo": k_demo,
        "cycles": int(round((ps[-1] - ps[0]) / TWO_PI)),
        "nrmse_fit": nrmse.tolist(),
    }


def record_torques(
    angle_model: TaskModel,
    device,
    *,
    stiffness: float,
    damping: float,
    periods: int,
    control_hz: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Step 2: drive a passive finger along the angle task in impedance mode.

    Returns (t, phase unwrapped, τ shape (n, 2)) of the last ``periods − 2``
    periods (the first two are the start-up transient).
    """
    from devices.base import Command

    dt = 1.0 / control_hz
    gen = TaskGenerator(angle_model, kappa=0.0)
    n_dof = angle_model.n_joints
    kvec = np.full(n_dof, float(stiffness))
    bvec = np.full(n_dof, float(damping))
    zero = np.zeros(n_dof)
    device.open()
    q0 = np.array(gen.y)
    device.set_state(q0)
    n = int(round(periods * TWO_PI / angle_model.k_demo / dt))
    skip = int(round(2 * TWO_PI / angle_model.k_demo / dt))
    ts, ph, tau = [], [], []
    unwrapped = 0.0
    for i in range(n):
        yd = gen.step(1.0, angle_model.k_demo, 0.0, dt)
        unwrapped += gen.phase_rate * dt
        device.command(Command(position=np.array(yd), stiffness=kvec, damping=bvec))
        device.drive(zero)
        device.advance(dt)
        s = device.read()
        if i >= skip:
            ts.append(s.t)
            ph.append(unwrapped)
            tau.append(s.force.tolist())
    device.close()
    return np.asarray(ts), np.asarray(ph), np.asarray(tau)


@dataclass(frozen=True)
class TaskBundle:
    """Both models of the pipeline and the recorded torques (for docs and tests)."""

    angle: TaskModel
    torque: TaskModel
    angle_stats: dict
    recorded_t: np.ndarray
    recorded_phase: np.ndarray
    recorded_tau: np.ndarray
    source: str


def torque_task(config) -> TaskBundle:
    """The full pipeline for a config (cached on the fields it depends on)."""
    path = Path(config.demo_path) if config.demo_path else DEFAULT_DEMO
    demo = load_demonstration(path)
    key = (
        demo.source,
        demo.digest,
        config.n_kernels,
        config.kernel_width,
        config.beta,
        config.pipeline_periods,
        config.pipeline_stiffness,
        config.pipeline_damping,
    )
    return _torque_task_cached(key, demo, config)


_BUNDLES: dict[tuple, TaskBundle] = {}


def _torque_task_cached(key: tuple, demo: Demonstration, config) -> TaskBundle:
    hit = _BUNDLES.get(key)
    if hit is not None:
        return hit
    from levels.tunnels.config import CONTROL_HZ
    from levels.tunnels.device import FingerExoSim

    angle, stats = angle_task(
        demo, n_kernels=config.n_kernels, kernel_width=config.kernel_width, beta=config.beta
    )
    dev = FingerExoSim(config, sensor_noise=0.0)
    t, ph, tau = record_torques(
        angle,
        dev,
        stiffness=config.pipeline_stiffness,
        damping=config.pipeline_damping,
        periods=config.pipeline_periods,
        control_hz=CONTROL_HZ,  # the game's control rate (the device sub-steps inside)
    )
    torque = learn_task(
        t,
        tau,
        ph,
        angle.k_demo,
        n_kernels=config.n_kernels,
        kernel_width=config.kernel_width,
        beta=config.beta,
        unit="N·m",
    )
    bundle = TaskBundle(angle, torque, stats, t, ph, tau, demo.source)
    if len(_BUNDLES) > 8:
        _BUNDLES.clear()
    _BUNDLES[key] = bundle
    return bundle
