"""Harmonic-drive exoskeleton joints: wrist and elbow flexion/extension (docs/emg-trigger.md).

Each joint is a motor driving a harmonic drive (wave generator on the motor
shaft, flexspline on the output) that moves the exoskeleton link and the
subject's limb segment. Two bodies, one nonlinear spring between them:

    motor:  J_m θ̈_m = τ/N − F_m(θ̇_m) − τ_s (1/N + κ'(θ_m))               (J1)
    link:   J_l q̈   = τ_s − F_o(q̇) − M g σ sin(q + φ0) − τ_stop(q, q̇) + τ_h  (J2)
    twist:  Δ = θ_m/N + κ(θ_m) − q                                       (J3)
    spring: τ_s = k1 Δ + k3 Δ³ + c_s Δ̇                                   (J4)
    kinematic error: κ(θ_m) = Σ_i a_i sin(2 i θ_m + φ_i)                   (J5)
    friction: F(ω) = [F_c + (F_s − F_c) exp(−(ω/ω_s)²)] tanh(ω/ε) + b ω    (J6)

Symbols and units: τ is the commanded torque referred to the joint output
(N·m; the motor produces τ/N), N the reduction ratio, J_m the motor-side
inertia (rotor + wave generator, kg·m²), θ_m the motor angle (rad, motor
side), q the link angle (rad, 0 = the joint's neutral posture, flexion
positive), J_l = exoskeleton link + subject segment inertia about the axis
(kg·m²), M their mass moment (kg·m), φ0 the link's angle from hanging
straight down at q = 0 and σ ∈ [0, 1] the cosine of the motion plane's tilt
(0: horizontal plane, no gravity torque), τ_h an external torque on the link
(the subject's muscles, a disturbance; N·m). The flexspline twist Δ (rad at
the output) includes the kinematic error κ, the harmonic drive's
position error of two cycles per wave-generator turn; the factor
(1/N + κ') in (J1) is ∂Δ/∂θ_m, which keeps the spring conservative.
F_m acts on the motor side (N·m at rad/s of the motor), F_o on the output
side (tooth mesh, bearings). ``tanh(ω/ε)`` smooths the Coulomb sign so the
integrator stays stable; at rest friction is zero, so static equilibrium is
exactly the spring and gravity balance.

Integration: ``step(τ, dt)`` holds τ over dt (one control period, e.g.
1/600 s) and integrates ``substeps`` semi-implicit Euler steps inside
(600 Hz control × 4 = 2.4 kHz physics by default). Dissipative
velocity-dependent terms (friction slope, viscous, end-stop damping) are
treated linearly implicitly, so a stiff Coulomb smoothing cannot make the
step unstable; the spring is symplectic. The sub-steps are compiled
(:func:`levels.emg_trigger.kernels.joint_step`). The constructor checks that the
stiffest spring mode (tangent stiffness at the rated torque) satisfies
ω·dt_sub ≤ 1 at the rate given by ``min_control_hz``.

The controller never reads these parameters: they are the plant "unknown to
the controller". The subject's arm (per-subject inertia and mass moment)
comes from :class:`SubjectArm`, drawn per subject from anthropometric tables.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from levels.emg_trigger import kernels
from levels.emg_trigger.kernels import joint_loop, joint_step

GRAVITY = 9.81  # m/s²

JOINT_NAMES: tuple[str, str] = ("wrist", "elbow")


@dataclass(frozen=True)
class FrictionParams:
    """Coulomb + viscous + Stribeck friction (J6) on one side of a drive.

    ``coulomb`` F_c and ``static`` F_s in N·m (F_s ≥ F_c ≥ 0), ``viscous`` b in
    N·m·s/rad, ``stribeck_velocity`` ω_s and ``smoothing_velocity`` ε in rad/s
    (both > 0), all on the side where the friction acts.
    """

    coulomb: float
    static: float
    viscous: float
    stribeck_velocity: float
    smoothing_velocity: float

    def __post_init__(self) -> None:
        if not (0.0 <= self.coulomb <= self.static):
            raise ValueError(f"friction needs 0 <= coulomb <= static, got {self}")
        if self.viscous < 0.0 or self.stribeck_velocity <= 0.0 or self.smoothing_velocity <= 0.0:
            raise ValueError(f"friction needs viscous >= 0 and positive velocities, got {self}")

    def torque(self, w: float) -> float:
        """Friction torque F(ω) in N·m at velocity ``w`` rad/s (J6); F(ω)·ω ≥ 0."""
        level = self.coulomb + (self.static - self.coulomb) * math.exp(
            -((w / self.stribeck_velocity) ** 2)
        )
        return level * math.tanh(w / self.smoothing_velocity) + self.viscous * w

    def slope(self, w: float) -> float:
        """A non-negative bound of dF/dω (N·m·s/rad) for the linearly implicit step.

        The Stribeck term's negative slope is left out: it only reduces damping
        and is treated explicitly.
        """
        level = self.coulomb + (self.static - self.coulomb) * math.exp(
            -((w / self.stribeck_velocity) ** 2)
        )
        th = math.tanh(w / self.smoothing_velocity)
        return level * (1.0 - th * th) / self.smoothing_velocity + self.viscous


@dataclass(frozen=True)
class DriveParams:
    """Motor and harmonic drive of one joint.

    ``ratio`` N (dimensionless, > 1); ``motor_inertia`` J_m in kg·m² (motor side);
    ``k1`` N·m/rad and ``k3`` N·m/rad³ the flexspline's cubic stiffness (J4),
    ``flex_damping`` c_s in N·m·s/rad, all referred to the output; kinematic
    error harmonics ``ke_amplitude`` a_i (rad at the output) and ``ke_phase``
    φ_i (rad) of (J5); ``torque_limit`` the saturation of the commanded output
    torque in N·m (the motor's peak torque times N).
    """

    ratio: float
    motor_inertia: float
    k1: float
    k3: float
    flex_damping: float
    ke_amplitude: tuple[float, ...]
    ke_phase: tuple[float, ...]
    motor_friction: FrictionParams
    output_friction: FrictionParams
    torque_limit: float

    def __post_init__(self) -> None:
        if self.ratio <= 1.0 or self.motor_inertia <= 0.0 or self.k1 <= 0.0 or self.k3 < 0.0:
            raise ValueError(f"drive needs ratio > 1, J_m > 0, k1 > 0, k3 >= 0, got {self}")
        if self.torque_limit <= 0.0 or self.flex_damping < 0.0:
            raise ValueError("drive needs torque_limit > 0 and flex_damping >= 0")
        if len(self.ke_amplitude) != len(self.ke_phase):
            raise ValueError("ke_amplitude and ke_phase need the same length")

    def spring_torque(self, twist: float) -> float:
        """Elastic flexspline torque k1 Δ + k3 Δ³ in N·m at twist Δ rad (J4, no damping)."""
        return self.k1 * twist + self.k3 * twist**3

    def twist_at(self, torque: float) -> float:
        """The twist Δ (rad) whose elastic torque is ``torque`` N·m (inverse of J4)."""
        x = torque / self.k1
        for _ in range(60):  # Newton on a monotone cubic; converges in a handful of steps
            f = self.k1 * x + self.k3 * x**3 - torque
            x -= f / (self.k1 + 3.0 * self.k3 * x * x)
        return x

    def tangent_stiffness(self, torque: float) -> float:
        """dτ_s/dΔ in N·m/rad at the twist carrying ``torque`` N·m."""
        x = self.twist_at(torque)
        return self.k1 + 3.0 * self.k3 * x * x

    def kinematic_error(self, motor_angle: float) -> tuple[float, float]:
        """(κ, dκ/dθ_m) of (J5) at motor angle θ_m rad: rad and rad/rad."""
        k = 0.0
        dk = 0.0
        for i, (a, ph) in enumerate(zip(self.ke_amplitude, self.ke_phase, strict=True), 1):
            arg = 2.0 * i * motor_angle + ph
            k += a * math.sin(arg)
            dk += 2.0 * i * a * math.cos(arg)
        return k, dk


@dataclass(frozen=True)
class LinkParams:
    """The exoskeleton link of one joint and the plane it moves in.

    ``inertia`` kg·m² and ``mass_moment`` kg·m of the exoskeleton's own link
    about the joint axis; ``hang_angle`` φ0 (rad) the link's angle from
    hanging straight down at q = 0; ``gravity_scale`` σ ∈ [0, 1] the cosine of
    the motion plane's tilt from vertical; end stops at ``q_min`` < 0 < ``q_max``
    (rad) modelled as a spring ``stop_stiffness`` N·m/rad with damping
    ``stop_damping`` N·m·s/rad.
    """

    inertia: float
    mass_moment: float
    hang_angle: float
    gravity_scale: float
    q_min: float
    q_max: float
    stop_stiffness: float
    stop_damping: float

    def __post_init__(self) -> None:
        if self.inertia < 0.0 or self.mass_moment < 0.0 or not (0.0 <= self.gravity_scale <= 1.0):
            raise ValueError(f"link needs inertia, mass_moment >= 0 and scale in [0, 1]: {self}")
        if not (self.q_min < 0.0 < self.q_max):
            raise ValueError(f"link needs q_min < 0 < q_max, got {self.q_min}, {self.q_max}")


@dataclass(frozen=True)
class JointParams:
    """One joint: its name, drive and link."""

    name: str
    drive: DriveParams
    link: LinkParams


@dataclass(frozen=True)
class ArmSegment:
    """The subject's limb carried by one joint: inertia (kg·m²) and mass moment (kg·m)
    about the joint axis."""

    inertia: float
    mass_moment: float

    def __post_init__(self) -> None:
        if not (self.inertia >= 0.0 and self.mass_moment >= 0.0):
            raise ValueError(f"arm segment needs inertia and mass_moment >= 0, got {self}")


# Winter (2009), Biomechanics and Motor Control of Human Movement, table 4.1:
# (mass fraction of body mass, length fraction of height, COM from the proximal
# joint as a fraction of length, radius of gyration about the COM / length)
FOREARM_TABLE = (0.016, 0.146, 0.430, 0.303)
HAND_TABLE = (0.006, 0.108, 0.506, 0.297)


@dataclass(frozen=True)
class SubjectArm:
    """A subject's forearm + hand as seen by the two joints (per-subject inertia).

    ``wrist`` carries the hand; ``elbow`` carries forearm and hand (wrist held
    at neutral). Built from body mass (kg) and height (m) with Winter's
    segment tables, or drawn for a virtual subject.
    """

    body_mass: float
    height: float
    wrist: ArmSegment
    elbow: ArmSegment

    @classmethod
    def from_anthropometry(cls, body_mass: float, height: float) -> SubjectArm:
        """Segments for body mass ``body_mass`` kg (30..200) and ``height`` m (1.2..2.2)."""
        if not (30.0 <= body_mass <= 200.0 and 1.2 <= height <= 2.2):
            raise ValueError(f"body mass {body_mass} kg / height {height} m out of range")
        mf, lf, cf, rf = FOREARM_TABLE
        mh, lh, ch, rh = HAND_TABLE
        m_fa, l_fa = mf * body_mass, lf * height
        m_h, l_h = mh * body_mass, lh * height
        c_fa, c_h = cf * l_fa, ch * l_h
        i_fa = m_fa * (rf * l_fa) ** 2
        i_h = m_h * (rh * l_h) ** 2
        wrist = ArmSegment(inertia=i_h + m_h * c_h**2, mass_moment=m_h * c_h)
        r_h = l_fa + c_h  # hand COM from the elbow axis
        elbow = ArmSegment(
            inertia=i_fa + m_fa * c_fa**2 + i_h + m_h * r_h**2,
            mass_moment=m_fa * c_fa + m_h * r_h,
        )
        return cls(body_mass, height, wrist, elbow)

    @classmethod
    def draw(cls, rng: np.random.Generator) -> SubjectArm:
        """A virtual adult: mass ~ N(72, 12) kg in [45, 110], height ~ N(1.72, 0.09) m
        in [1.50, 1.95]."""
        mass = float(np.clip(rng.normal(72.0, 12.0), 45.0, 110.0))
        height = float(np.clip(rng.normal(1.72, 0.09), 1.50, 1.95))
        return cls.from_anthropometry(mass, height)

    def segment(self, joint: str) -> ArmSegment:
        if joint not in JOINT_NAMES:
            raise ValueError(f"unknown joint {joint!r}; known: {', '.join(JOINT_NAMES)}")
        return self.wrist if joint == "wrist" else self.elbow


DEFAULT_ARM = SubjectArm.from_anthropometry(72.0, 1.72)


def default_joint_params(name: str) -> JointParams:
    """The default drive and link of ``name`` ("wrist" or "elbow"); see the docs table.

    Elbow: size-20-class harmonic drive, N = 100, 30 N·m peak; sagittal plane
    with the forearm horizontal at q = 0. Wrist: size-14-class drive, N = 100,
    8 N·m peak; horizontal plane (forearm in neutral rotation, no gravity torque).
    """
    if name == "elbow":
        drive = DriveParams(
            ratio=100.0,
            motor_inertia=1.2e-5,
            k1=1.3e4,
            k3=1.5e9,
            flex_damping=5.0,
            ke_amplitude=(1.5e-4, 4.0e-5),
            ke_phase=(0.3, 1.1),
            motor_friction=FrictionParams(4.0e-3, 6.0e-3, 2.0e-5, 10.0, 0.5),
            output_friction=FrictionParams(1.0, 1.5, 0.3, 0.05, 0.005),
            torque_limit=30.0,
        )
        link = LinkParams(0.03, 0.10, math.pi / 2, 1.0, -1.4, 1.4, 300.0, 3.0)
    elif name == "wrist":
        drive = DriveParams(
            ratio=100.0,
            motor_inertia=3.0e-6,
            k1=4.7e3,
            k3=5.0e8,
            flex_damping=1.1,
            ke_amplitude=(2.0e-4, 5.0e-5),
            ke_phase=(0.7, 2.0),
            motor_friction=FrictionParams(1.0e-3, 1.5e-3, 5.0e-6, 10.0, 0.5),
            output_friction=FrictionParams(0.25, 0.4, 0.05, 0.05, 0.01),
            torque_limit=8.0,
        )
        link = LinkParams(0.003, 0.02, math.pi / 2, 0.0, -1.3, 1.3, 60.0, 0.5)
    else:
        raise ValueError(f"unknown joint {name!r}; known: {', '.join(JOINT_NAMES)}")
    return JointParams(name, drive, link)


@dataclass(frozen=True)
class JointState:
    """Snapshot of one joint: link q (rad), dq (rad/s), motor angle/velocity
    (motor side, rad, rad/s), twist Δ (rad), spring torque τ_s (N·m), last
    applied torque (N·m, after saturation) and whether it saturated."""

    q: float
    dq: float
    motor_angle: float
    motor_velocity: float
    twist: float
    spring_torque: float
    applied_torque: float
    saturated: bool


class HarmonicDriveJoint:
    """One motor + harmonic drive + link + subject segment (J1–J6), fixed-step.

    ``substeps`` inner steps per ``step`` call; ``min_control_hz`` the slowest
    control rate the joint is validated for (the inner step is then at most
    1/(min_control_hz·substeps) s).
    """

    def __init__(
        self,
        params: JointParams,
        arm: ArmSegment,
        substeps: int = 4,
        min_control_hz: float = 600.0,
    ) -> None:
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self.params = params
        self.arm = arm
        self.substeps = int(substeps)
        d, lk = params.drive, params.link
        self._n = d.ratio
        self._jm = d.motor_inertia
        self._jl = lk.inertia + arm.inertia
        self._grav = (lk.mass_moment + arm.mass_moment) * GRAVITY * lk.gravity_scale
        if self._jl <= 0.0:
            raise ValueError("the link and the arm together need a positive inertia")
        self.max_dt = 1.0 / min_control_hz * 1.000001  # the longest control period, s
        p = np.zeros(kernels.JOINT_PARAMS)
        p[kernels.P_N], p[kernels.P_JM], p[kernels.P_JL] = self._n, self._jm, self._jl
        p[kernels.P_GRAV], p[kernels.P_HANG] = self._grav, lk.hang_angle
        p[kernels.P_K1], p[kernels.P_K3], p[kernels.P_CS] = d.k1, d.k3, d.flex_damping
        p[kernels.P_QMIN], p[kernels.P_QMAX] = lk.q_min, lk.q_max
        p[kernels.P_KSTOP], p[kernels.P_CSTOP] = lk.stop_stiffness, lk.stop_damping
        for slot, f in ((kernels.P_FM, d.motor_friction), (kernels.P_FO, d.output_friction)):
            p[slot : slot + 5] = (
                f.coulomb,
                f.static,
                f.viscous,
                f.stribeck_velocity,
                f.smoothing_velocity,
            )
        self._p = p
        self._amps = np.array(d.ke_amplitude, dtype=float)
        self._phases = np.array(d.ke_phase, dtype=float)
        w = self.stiffest_mode()
        if w / (min_control_hz * self.substeps) > 1.0:
            raise ValueError(
                f"{params.name}: spring mode {w:.0f} rad/s too stiff for "
                f"{min_control_hz:g} Hz x {self.substeps} substeps; add substeps"
            )
        self.reset()

    # -- physics --------------------------------------------------------------
    def stiffest_mode(self) -> float:
        """Highest natural frequency (rad/s) of the two-body spring mode at the rated torque."""
        d = self.params.drive
        k = d.tangent_stiffness(d.torque_limit)
        jm_out = self._jm * self._n**2  # motor inertia seen at the output
        return math.sqrt(k * (1.0 / jm_out + 1.0 / self._jl))

    @property
    def link_inertia(self) -> float:
        """J_l: exoskeleton link + subject segment, kg·m² (not for controllers)."""
        return self._jl

    def reset(self, q: float = 0.0, dq: float = 0.0) -> None:
        """Rest at link angle ``q`` rad and velocity ``dq`` rad/s, spring untwisted
        apart from the kinematic error."""
        if not (math.isfinite(q) and math.isfinite(dq)):
            raise ValueError("reset needs finite q and dq")
        self._q = float(q)
        self._dq = float(dq)
        self._thm = float(q) * self._n
        self._wm = float(dq) * self._n
        self._st = np.array([self._thm, self._wm, self._q, self._dq])
        self._applied = 0.0
        self._saturated = False

    def twist(self) -> tuple[float, float]:
        """(Δ rad, dΔ/dt rad/s) of (J3)."""
        ke, dke = self.params.drive.kinematic_error(self._thm)
        delta = self._thm / self._n + ke - self._q
        ddelta = self._wm * (1.0 / self._n + dke) - self._dq
        return delta, ddelta

    def saturate(self, torque: float) -> tuple[float, bool]:
        """The torque the joint will apply for command ``torque`` N·m: clipped to
        ± torque_limit; NaN/inf become 0 (safe)."""
        lim = self.params.drive.torque_limit
        if not math.isfinite(torque):
            return 0.0, True
        if torque > lim:
            return lim, True
        if torque < -lim:
            return -lim, True
        return float(torque), False

    def step(self, torque: float, dt: float, external: float = 0.0) -> float:
        """Advance ``dt`` s (≤ the validated control period) with output torque
        command ``torque`` N·m held constant and external link torque
        ``external`` N·m; returns the applied (saturated) torque.

        The sub-steps run in :func:`levels.emg_trigger.kernels.joint_step`."""
        if not (dt > 0.0 and dt <= self.max_dt):
            raise ValueError(f"dt must be in (0, {self.max_dt:.6g}] s, got {dt}")
        tau, sat = self.saturate(torque)
        ext = float(external) if math.isfinite(external) else 0.0
        self._applied, self._saturated = tau, sat
        st = self._st
        if not joint_step(
            self._p, self._amps, self._phases, st, tau, ext, dt / self.substeps, self.substeps
        ):
            raise FloatingPointError(f"{self.params.name}: joint state diverged")
        self._thm, self._wm, self._q, self._dq = st.tolist()
        return tau

    def control_loop(
        self,
        controller: Any,
        steps: int,
        dt: float,
        t0: float,
        trajectory: np.ndarray,
        tracking: np.ndarray,
        off: bool = False,
    ) -> float:
        """``steps`` control steps of ``dt`` s (≤ the validated control period) from
        time ``t0`` s, ``controller`` (its ``loop_args()``) tracking ``trajectory``
        (``CosineTrajectory.params()``), each step holding its torque over the
        sub-steps; ``off``: zero torque. Adds ((q − q_d)², 1) per step of a running
        movement to ``tracking``. Returns the last applied torque (N·m).

        One compiled call (:func:`levels.emg_trigger.kernels.joint_loop`): the same
        as ``controller.command`` then :meth:`step` per control step."""
        if not (dt > 0.0 and dt <= self.max_dt) or steps < 1:
            raise ValueError(f"dt must be in (0, {self.max_dt:.6g}] s and steps >= 1")
        kind, c, cq, cd, tf, tg, xi, out, pd = controller.loop_args()
        if off:
            kind = kernels.KIND_OFF
        st = self._st
        u = joint_loop(
            steps, dt, self.substeps, t0, trajectory, self._p, self._amps, self._phases, st,
            self.params.drive.torque_limit, kind, c, cq, cd, tf, tg, xi, out, pd, tracking,
        )  # fmt: skip
        if not math.isfinite(u):
            raise FloatingPointError(f"{self.params.name}: joint state diverged")
        self._thm, self._wm, self._q, self._dq = st.tolist()
        self._applied = u
        self._saturated = abs(u) >= self.params.drive.torque_limit
        return u

    # -- read-out -------------------------------------------------------------
    @property
    def q(self) -> float:
        """Link angle, rad (flexion positive)."""
        return self._q

    @property
    def dq(self) -> float:
        """Link velocity, rad/s."""
        return self._dq

    def spring_torque(self) -> float:
        """Flexspline torque τ_s (J4, damping included), N·m."""
        delta, ddelta = self.twist()
        d = self.params.drive
        return d.spring_torque(delta) + d.flex_damping * ddelta

    def energy(self) -> float:
        """Mechanical energy (J): kinetic + spring + gravity + end stop; gravity zero at q = 0."""
        d, lk = self.params.drive, self.params.link
        delta, _ = self.twist()
        kin = 0.5 * self._jm * self._wm**2 + 0.5 * self._jl * self._dq**2
        spring = 0.5 * d.k1 * delta**2 + 0.25 * d.k3 * delta**4
        grav = self._grav * (math.cos(lk.hang_angle) - math.cos(self._q + lk.hang_angle))
        stop = 0.0
        if self._q > lk.q_max:
            stop = 0.5 * lk.stop_stiffness * (self._q - lk.q_max) ** 2
        elif self._q < lk.q_min:
            stop = 0.5 * lk.stop_stiffness * (self._q - lk.q_min) ** 2
        return kin + spring + grav + stop

    def state(self) -> JointState:
        delta, _ = self.twist()
        return JointState(
            q=self._q,
            dq=self._dq,
            motor_angle=self._thm,
            motor_velocity=self._wm,
            twist=delta,
            spring_torque=self.spring_torque(),
            applied_torque=self._applied,
            saturated=self._saturated,
        )


class ExoArm:
    """The two joints, wrist then elbow (:data:`JOINT_NAMES`), stepped together.

    ``arm`` the subject's segments; ``params`` overrides per joint name;
    ``substeps`` and ``min_control_hz`` as in :class:`HarmonicDriveJoint`.
    """

    def __init__(
        self,
        arm: SubjectArm = DEFAULT_ARM,
        params: dict[str, JointParams] | None = None,
        substeps: int = 4,
        min_control_hz: float = 600.0,
    ) -> None:
        params = dict(params or {})
        unknown = set(params) - set(JOINT_NAMES)
        if unknown:
            raise ValueError(f"unknown joints {sorted(unknown)}; known: {', '.join(JOINT_NAMES)}")
        self.arm = arm
        self.joints: tuple[HarmonicDriveJoint, ...] = tuple(
            HarmonicDriveJoint(
                params.get(name, default_joint_params(name)),
                arm.segment(name),
                substeps=substeps,
                min_control_hz=min_control_hz,
            )
            for name in JOINT_NAMES
        )

    def reset(self, q: tuple[float, float] = (0.0, 0.0)) -> None:
        for j, qi in zip(self.joints, q, strict=True):
            j.reset(qi)

    def step(
        self,
        torques: tuple[float, float] | np.ndarray,
        dt: float,
        external: tuple[float, float] = (0.0, 0.0),
    ) -> tuple[float, ...]:
        """Advance both joints by ``dt`` s; returns the applied torques (N·m)."""
        joints = self.joints
        if len(torques) != len(joints) or len(external) != len(joints):
            raise ValueError(f"need {len(joints)} torques and external torques")
        wrist, elbow = joints
        return (
            wrist.step(float(torques[0]), dt, float(external[0])),
            elbow.step(float(torques[1]), dt, float(external[1])),
        )

    @property
    def q(self) -> tuple[float, float]:
        """Link angles (wrist, elbow), rad."""
        wrist, elbow = self.joints
        return wrist._q, elbow._q

    @property
    def dq(self) -> tuple[float, float]:
        """Link velocities (wrist, elbow), rad/s."""
        wrist, elbow = self.joints
        return wrist._dq, elbow._dq

    def joint(self, name: str) -> HarmonicDriveJoint:
        if name not in JOINT_NAMES:
            raise ValueError(f"unknown joint {name!r}; known: {', '.join(JOINT_NAMES)}")
        return self.joints[JOINT_NAMES.index(name)]


def with_arm(params: JointParams, **link_changes: float) -> JointParams:
    """A copy of ``params`` with fields of its link replaced (e.g. ``gravity_scale=0``)."""
    return dataclasses.replace(params, link=dataclasses.replace(params.link, **link_changes))
