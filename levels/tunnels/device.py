"""Simulated two-joint finger in a series-elastic exoskeleton (docs/tunnels.md, "Device").

Joints j = MCP, PIP (angles q in rad, flexion positive). Per joint an SEA
with a motor pulley r_m, a joint pulley r_j and two antagonistic cable springs
of stiffness k_j transmits the torque (D1)

    τ_j = 2·k_j·r_j·(r_m·θ_m,j − r_j·q_j)                    N·m, the measured output.

The finger plus exoskeleton links form a planar two-link chain (D2)

    M(q)·q̈ + C(q, q̇) = τ − e − k_p·(q − q_0) − b_p·q̇ + τ_stop(q)
    M = [[I1 + I2 + 2c·cos q2, I2 + c·cos q2], [I2 + c·cos q2, I2]]
    C = [−c·sin q2·(2 q̇1 q̇2 + q̇2²), c·sin q2·q̇1²]

with passive joint stiffness k_p about the rest posture q_0, damping b_p,
stiff end stops τ_stop outside the range of motion, gravity neglected (the
hand lies flat). ``e`` is the subject's effort: the muscle torque the finger
applies to the exoskeleton (N·m, extension positive, so e > 0 loads the SEA
positively).

The embedded low-level controller runs at the physics step and sets the motor
position targets from impedance control plus the feed-forward term (D3, D4):

    τ_imp = K·(q_ref + τ_a / k̂_p − q) − B·q̇                   impedance about the
                                                                 assisted posture
    θ_m* = [r_j·q + τ_imp / (2 k_j r_j)] / r_m + θ_m,ff
    θ_m,ff = (1/r_m) · τ_a / (2 k_j r_j),  τ_a = k_ff · y_d        (eq. 2.5)

``Command`` fields: ``position`` = the impedance reference posture q_ref
(rad), ``stiffness`` = K (N·m/rad), ``damping`` = B (N·m·s/rad), ``force`` =
the assistance torque τ_a = k_ff·y_d (N·m, signed). The posture shift
τ_a/k̂_p moves the finger to where its passive stiffness (calibrated
estimate k̂_p) carries τ_a, so at equilibrium (D5)

    y = τ = k_ff·y_d + a·e,   a = K / (K + k_p)

(gain 1, passive finger: y = y_d; gain 0: only the subject's torque; gain < 0:
the subject must supply (1 − k_ff)·y_d / a). Without a position target (the
safe command) K = 0: the motor follows the joint (transparent) with the safe
damping. The motors are first-order position servos (time constant τ_m) with
a speed limit.

The sub-steps run compiled (:func:`levels.tunnels.kernels.exo_advance`).

The torque sensor reads ±``sensor_range`` N·m (the game's ``torque_valid_max``):
a reading beyond it, or any non-finite state, is flagged ``valid=False`` so the
safety wrapper counts it and its watchdog pauses the session if it persists.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from devices.base import ROTATIONAL, Command, DeviceProfile, DeviceStatus, Sample
from levels.tunnels import kernels as K

NAME = "tunnels-finger-sea"
SENSOR_RANGE = 2.0  # N·m, torque sensor range without a config


@dataclass(frozen=True)
class FingerExoParams:
    """Physical constants of the simulated finger and exoskeleton (per joint: MCP, PIP).

    Attributes:
        k_spring: SEA cable spring stiffness k_j, N/m.
        r_joint: joint pulley radius r_j, m.
        r_motor: motor pulley radius r_m, m.
        inertia: link inertias I1, I2 (finger + exoskeleton link), kg·m².
        coupling: two-link coupling c = m2·l1·lc2, kg·m².
        k_passive: passive joint stiffness k_p, N·m/rad.
        b_passive: passive joint damping b_p, N·m·s/rad.
        rest: rest posture q_0, rad.
        rom: range of motion per joint (min, max), rad.
        k_stop: end-stop stiffness, N·m/rad; b_stop its damping, N·m·s/rad.
        motor_tau: motor position-servo time constant τ_m, s.
        motor_speed: motor speed limit, rad/s.
        substeps: physics sub-steps per control step.
    """

    k_spring: tuple[float, float] = (30000.0, 30000.0)
    r_joint: tuple[float, float] = (0.010, 0.009)
    r_motor: tuple[float, float] = (0.010, 0.010)
    inertia: tuple[float, float] = (4.0e-4, 2.0e-4)
    coupling: float = 2.0e-5
    k_passive: tuple[float, float] = (0.25, 0.15)
    b_passive: tuple[float, float] = (0.010, 0.006)
    rest: tuple[float, float] = (0.35, 0.45)
    rom: tuple[tuple[float, float], tuple[float, float]] = ((-0.35, 1.57), (0.0, 1.75))
    k_stop: float = 20.0
    b_stop: float = 0.1
    motor_tau: float = 0.004
    motor_speed: float = 40.0
    substeps: int = 2


PROFILE = DeviceProfile(
    n_dof=2,
    max_force=0.6,  # N·m assistance torque
    max_force_rate=3.0,  # N·m/s, ~10x the fastest task torque rate
    damping_range=(0.0, 0.1),
    damping_unit="N·m·s/rad",
    safe_damping=0.01,
    position_range=(-0.35, 1.75),  # rad, joint posture targets within the range of motion
    max_stiffness=6.0,  # N·m/rad
    stale_after_s=0.1,
    resume_ramp_s=1.0,
    max_reading=20.0,  # N·m: beyond the torque sensor's hard range a reading is a fault
    dof_kinds=(ROTATIONAL, ROTATIONAL),  # MCP and PIP joint torques, N·m
)


class FingerExoSim:
    """The simulated exoskeleton (a :class:`~devices.base.SimulatedDevice`), see module doc.

    The physics runs in :func:`levels.tunnels.kernels.exo_advance` on float arrays
    this class packs: the constants (per ``dt``), the held command and the state.
    """

    name = NAME
    profile = PROFILE

    def __init__(
        self,
        config=None,
        params: FingerExoParams | None = None,
        sensor_noise: float | None = None,
    ) -> None:
        self.params = params or FingerExoParams()
        noise = getattr(config, "sensor_noise", 0.0) if sensor_noise is None else sensor_noise
        self.sensor_noise = float(noise)
        self.sensor_range = float(getattr(config, "torque_valid_max", SENSOR_RANGE))
        self.k_hat = self.params.k_passive  # calibrated finger stiffness estimate k̂_p
        self._rng = np.random.default_rng(0)
        self._noise: list[float] = []
        self._ni = 0
        self._const_dt = -1.0
        self._c = np.zeros(K.EXO_CONST)
        self._cmd = np.zeros(K.EXO_CMD)
        self._st = np.zeros(K.EXO_STATE)
        self._status = DeviceStatus.CLOSED
        self._reset()

    # -- lifecycle -------------------------------------------------------
    def _reset(self) -> None:
        p = self.params
        self.t = 0.0
        self.set_state(p.rest)
        self._e0 = self._e1 = 0.0
        self.tau = [0.0, 0.0]
        self._safe_damping = (float(PROFILE.safe_damping or 0.0),) * 2
        self._cmd[:] = 0.0
        self._cmd[K.C_B0 : K.C_B1 + 1] = self._safe_damping
        self._latest: Sample | None = None
        self.steps = 0

    def reseed(self, rng: np.random.Generator) -> None:
        """Use ``rng`` for the sensor noise (the session spawns it from its seed)."""
        self._rng = rng
        self._noise = []
        self._ni = 0

    def open(self) -> None:
        self._reset()
        self._status = DeviceStatus.OK

    def close(self) -> None:
        self._status = DeviceStatus.CLOSED

    @property
    def status(self) -> DeviceStatus:
        return self._status

    def set_state(self, q, qd=(0.0, 0.0)) -> None:
        """Place the joints at ``q`` (rad) with motors at zero spring deflection."""
        p = self.params
        q = [float(v) for v in q]
        st = self._st
        st[K.S_Q0], st[K.S_Q1] = q
        st[K.S_V0], st[K.S_V1] = (float(v) for v in qd)
        st[K.S_M0], st[K.S_M1] = (p.r_joint[j] * q[j] / p.r_motor[j] for j in range(2))

    @property
    def q(self) -> list[float]:
        """Joint angles (MCP, PIP), rad."""
        return self._st[K.S_Q0 : K.S_Q1 + 1].tolist()

    @property
    def qd(self) -> list[float]:
        """Joint rates, rad/s."""
        return self._st[K.S_V0 : K.S_V1 + 1].tolist()

    @property
    def theta(self) -> list[float]:
        """Motor angles, rad."""
        return self._st[K.S_M0 : K.S_M1 + 1].tolist()

    @property
    def effort(self) -> list[float]:
        """The subject's effort last driven, N·m per joint."""
        return [self._e0, self._e1]

    # -- protocol --------------------------------------------------------
    def drive(self, effort: np.ndarray) -> None:
        """Subject effort e per joint, N·m (non-finite entries count as 0)."""
        a, b = effort.tolist() if hasattr(effort, "tolist") else effort
        self._e0 = a if math.isfinite(a) else 0.0
        self._e1 = b if math.isfinite(b) else 0.0

    def command(self, cmd: Command) -> None:
        """Hold the latest command: posture, impedance gains, assistance torque."""
        pos, stiff, damp, force = cmd.position, cmd.stiffness, cmd.damping, cmd.force
        if pos is None:  # no posture target: transparent, K = 0
            r0 = r1 = k0 = k1 = has_ref = 0.0
        else:
            r0, r1 = pos.tolist()
            k0, k1 = (0.0, 0.0) if stiff is None else stiff.tolist()
            has_ref = 1.0
        b0, b1 = self._safe_damping if damp is None else damp.tolist()
        ta0, ta1 = (0.0, 0.0) if force is None else force.tolist()
        # one store of the whole vector (slots C_K0 .. C_HAS_REF)
        self._cmd[:] = (k0, k1, b0, b1, ta0, ta1, r0, r1, has_ref)

    def read(self) -> Sample | None:
        return self._latest

    def _constants(self, dt: float) -> None:
        p = self.params
        h = dt / p.substeps
        (lo0, hi0), (lo1, hi1) = p.rom
        self._c[:] = (
            h,
            1.0 - math.exp(-h / p.motor_tau),
            p.motor_speed * h,
            *p.k_spring,
            *p.r_joint,
            *p.r_motor,
            *p.k_passive,
            *p.b_passive,
            *p.rest,
            lo0,
            hi0,
            lo1,
            hi1,
            *p.inertia,
            p.coupling,
            p.k_stop,
            p.b_stop,
            *self.k_hat,
            self.sensor_noise,
            self.sensor_range,
        )
        self._const_dt = dt

    def advance(self, dt: float) -> None:
        """Integrate (D1)–(D4) by ``dt`` s (semi-implicit Euler, ``substeps`` per call)."""
        if dt != self._const_dt:
            self._constants(dt)
        z0 = z1 = 0.0
        if self.sensor_noise > 0.0:
            i = self._ni
            if i + 2 > len(self._noise):
                self._noise = self._rng.standard_normal(4096).tolist()
                i = 0
            z0 = self._noise[i]
            z1 = self._noise[i + 1]
            self._ni = i + 2
        buf = np.empty(K.EXO_READING)
        ok = K.exo_advance(
            self._c, self._cmd, self._st, buf, self._e0, self._e1, z0, z1, self.params.substeps
        )
        self.t += dt
        self.steps += 1
        _, _, _, _, t0, t1, m0, m1 = buf.tolist()
        self.tau = [t0, t1]
        # one read-only buffer, three views: cheaper than three small arrays
        buf.setflags(write=False)
        # bool(): without the JIT the kernel's comparisons give numpy booleans
        self._latest = Sample(
            self.t, buf[0:2], buf[2:4], buf[4:6], None, {"motor_mcp": m0, "motor_pip": m1}, bool(ok)
        )
