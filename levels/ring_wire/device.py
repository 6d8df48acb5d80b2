"""Simulated bimanual device of ring-wire: two 6-DOF tools with a grasp DOF each.

Like a real pair of tools, this device only moves its tools and applies the
wrenches it is sent; the ring, the wire and the grasp rules belong to the
game (:mod:`levels.ring_wire.ring`), which reads the tool poses from any
device that streams this layout.

DOF layout (14): per tool, right then left, ``[x, y, z, rx, ry, rz, grasp]``:
tool position in tool space (m), orientation as a rotation vector (rad),
the platform's pose convention (devices/base.py) with the tool space as the
base frame (x to the subject's right, y up, z towards the subject, origin at
the middle of the wire's span), and jaw closure in [0, 1] (0 open, 1
closed). ``Sample.velocity`` holds linear (m/s) and angular (rad/s,
tool-space axes) velocity and the jaw rate (1/s); ``Sample.force`` the
assistance wrench the device applied (N, N·m; 0 on the grasp DOF).
``Sample.extra`` is empty.

Dynamics: each tool is a mass ``m`` / inertia ``I`` under the human effort
``(f_h, τ_h)`` (``drive``; the hand model of :mod:`levels.ring_wire.hand`)
and the assistance wrench ``(f_a, τ_a)`` (``command``)::

    m p̈ = f_h + f_a − b₀ ṗ,    I ω̇ = τ_h + τ_a − b₀ᵣ ω         (semi-implicit Euler)

so the assistance really moves the tool against the hand's stiffness (4 N
against K_h = 1000 N/m is 4 mm, 0.03 N·m against K_hr = 0.3 N·m/rad is 6°:
felt and followed, not overpowering). The jaws follow the grip command
(``drive``'s grasp DOF, in [0, 1]) with time constant ``JAW_TAU_S``.

Limits: :func:`default_profile` gives the platform's ``DeviceProfile`` the
per-DOF limits :data:`PER_DOF_MAX_FORCE` (Table I's saturations: 4 N on x, y,
z and 0.03 N·m on the wrist of each tool, nothing on the grasp DOF), with the
DOF kinds that name their units; ``SafetyLimits`` clamps and logs a command
above them. The device clamps to its profile's ``max_force`` again before
applying a wrench (counted in ``clamped``), so nothing beyond them moves a
tool even without the safety wrapper; a command with a NaN applies none.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from devices.base import (
    ROTATIONAL,
    TRANSLATIONAL,
    Command,
    DeviceProfile,
    DeviceStatus,
    Sample,
)
from levels.ring_wire.geometry import (
    IDENTITY,
    Quat,
    Vec3,
    quat_mul,
    quat_normalize,
    quat_to_rotvec_tuple,
    rotvec_to_quat,
)

N_TOOL_DOF = 7
N_DOF = 2 * N_TOOL_DOF
TOOLS = ("right", "left")
DOF_NAMES = tuple(
    f"{tool}_{name}" for tool in TOOLS for name in ("x", "y", "z", "rx", "ry", "rz", "grasp")
)
#: device limits per DOF (N for x y z, N·m for rx ry rz, grasp: none); Table I's saturations
PER_DOF_MAX_FORCE: tuple[float, ...] = (4.0, 4.0, 4.0, 0.03, 0.03, 0.03, 0.0) * 2
TOOL_MASS = 0.1  # kg
TOOL_INERTIA = 1e-4  # kg·m²
PASSIVE_DAMPING = 0.5  # N·s/m, b₀
PASSIVE_ROT_DAMPING = 1e-4  # N·m·s/rad, b₀ᵣ
JAW_TAU_S = 0.06  # jaw closing time constant, s
#: tool start positions, m (tool space): beside the two ends, above the wire
START_POSITIONS: tuple[Vec3, Vec3] = ((0.115, 0.025, 0.0), (-0.115, 0.025, 0.0))


def default_profile() -> DeviceProfile:
    """Limits of the simulated tools: per DOF, N (x, y, z) and N·m (wrist) (module docstring).

    The grasp DOF has no force (limit 0) and counts as translational.
    """
    kinds = (TRANSLATIONAL,) * 3 + (ROTATIONAL,) * 3 + (TRANSLATIONAL,)
    rate = (400.0,) * 3 + (30.0,) * 3 + (1.0,)  # full saturation in 10 ms or 1 ms
    return DeviceProfile(
        n_dof=N_DOF,
        max_force=PER_DOF_MAX_FORCE,
        max_force_rate=rate * 2,
        damping_range=(0.0, 0.0),
        position_range=(-0.5, 0.5),
        max_stiffness=0.0,
        stale_after_s=0.2,
        resume_ramp_s=1.0,
        max_reading=tuple(2.5 * f if f > 0 else 1.0 for f in PER_DOF_MAX_FORCE),
        dof_kinds=kinds * 2,
    )


class _Tool:
    __slots__ = ("p", "q", "v", "w", "g", "gdot", "f_h", "tau_h", "grip", "f_a", "tau_a")

    def __init__(self, p: Vec3) -> None:
        self.p = p
        self.q: Quat = IDENTITY
        self.v: Vec3 = (0.0, 0.0, 0.0)
        self.w: Vec3 = (0.0, 0.0, 0.0)
        self.g = 0.0
        self.gdot = 0.0
        self.f_h: Vec3 = (0.0, 0.0, 0.0)
        self.tau_h: Vec3 = (0.0, 0.0, 0.0)
        self.grip = 0.0
        self.f_a: Vec3 = (0.0, 0.0, 0.0)
        self.tau_a: Vec3 = (0.0, 0.0, 0.0)


class RingWireDevice:
    """Two simulated tools (a :class:`~devices.base.SimulatedDevice`; module docstring).

    Args:
        profile: device limits (default :func:`default_profile`); the device
            applies no wrench beyond its ``max_force``.
    """

    name = "ring-wire-sim"

    def __init__(self, profile: DeviceProfile | None = None) -> None:
        self.profile = profile or default_profile()
        if self.profile.n_dof != N_DOF:
            n = self.profile.n_dof
            raise ValueError(f"a ring-wire device has {N_DOF} DOF, the profile gives {n}")
        self._max_force = tuple(float(f) for f in self.profile.per_dof("max_force"))
        self._status = DeviceStatus.CLOSED
        self._reset_state()

    def _reset_state(self) -> None:
        self._t = 0.0
        self.tools = [_Tool(START_POSITIONS[0]), _Tool(START_POSITIONS[1])]
        self._last_cmd: Command | None = None
        self.clamped = 0  # wrench components clamped to the profile's max_force

    # -- Device protocol --------------------------------------------------------
    def open(self) -> None:
        self._reset_state()
        self._status = DeviceStatus.OK

    def close(self) -> None:
        self._status = DeviceStatus.CLOSED

    @property
    def status(self) -> DeviceStatus:
        return self._status

    def read(self) -> Sample | None:
        if self._status is not DeviceStatus.OK:
            return None
        pos: list[float] = []
        vel: list[float] = []
        frc: list[float] = []
        for tool in self.tools:
            pos += [*tool.p, *quat_to_rotvec_tuple(tool.q), tool.g]
            vel += [*tool.v, *tool.w, tool.gdot]
            frc += [*tool.f_a, *tool.tau_a, 0.0]
        arr = np.array(pos + vel + frc)
        arr.flags.writeable = False
        valid = math.isfinite(sum(pos) + sum(vel) + sum(frc))
        n = N_DOF
        return Sample(self._t, arr[0:n], arr[n : 2 * n], arr[2 * n :], None, {}, valid)

    def command(self, cmd: Command) -> None:
        """Apply the assistance wrench ``cmd.force`` (14 values); none or NaN: no wrench."""
        if cmd is self._last_cmd:
            return  # the same (immutable) command as last tick
        self._last_cmd = cmd
        f = cmd.force
        vals = [0.0] * N_DOF
        if f is not None and len(f) == N_DOF:
            limits = self._max_force
            for i, x in enumerate(f.tolist()):
                if not math.isfinite(x):
                    vals = [0.0] * N_DOF  # an unsafe command: nothing reaches the tools
                    break
                lim = limits[i]
                if abs(x) > lim:
                    self.clamped += 1
                    x = math.copysign(lim, x)
                vals[i] = x
        for k, tool in enumerate(self.tools):
            o = k * N_TOOL_DOF
            tool.f_a = (vals[o], vals[o + 1], vals[o + 2])
            tool.tau_a = (vals[o + 3], vals[o + 4], vals[o + 5])

    # -- SimulatedDevice --------------------------------------------------------
    def drive(self, effort: np.ndarray | Sequence[float]) -> None:
        """Hand effort per DOF: ``(f_h N, τ_h N·m, grip 0..1)`` per tool; NaN counts as 0."""
        raw = effort.tolist() if isinstance(effort, np.ndarray) else [float(x) for x in effort]
        e = [x if x - x == 0.0 else 0.0 for x in raw]  # NaN and ±inf count as no effort
        if len(e) != N_DOF:
            raise ValueError(f"effort needs {N_DOF} values, got {len(e)}")
        for k, tool in enumerate(self.tools):
            o = k * N_TOOL_DOF
            tool.f_h = (e[o], e[o + 1], e[o + 2])
            tool.tau_h = (e[o + 3], e[o + 4], e[o + 5])
            tool.grip = min(max(e[o + 6], 0.0), 1.0)

    def advance(self, dt: float) -> None:
        """Integrate both tools and their jaws by ``dt`` s."""
        if self._status is not DeviceStatus.OK:
            raise RuntimeError("open() the device before advancing it")
        if not dt > 0:
            return
        jaw_k = 1.0 - math.exp(-dt / JAW_TAU_S)
        for tool in self.tools:
            self._integrate(tool, dt)
            g_old = tool.g
            tool.g = g_old + jaw_k * (tool.grip - g_old)
            tool.gdot = (tool.g - g_old) / dt
        self._t += dt

    def _integrate(self, tool: _Tool, dt: float) -> None:
        km = dt / TOOL_MASS
        ki = dt / TOOL_INERTIA
        (vx, vy, vz), (wx, wy, wz) = tool.v, tool.w
        fh, fa, th, ta = tool.f_h, tool.f_a, tool.tau_h, tool.tau_a
        b0, b0r = PASSIVE_DAMPING, PASSIVE_ROT_DAMPING
        vx += (fh[0] + fa[0] - b0 * vx) * km
        vy += (fh[1] + fa[1] - b0 * vy) * km
        vz += (fh[2] + fa[2] - b0 * vz) * km
        wx += (th[0] + ta[0] - b0r * wx) * ki
        wy += (th[1] + ta[1] - b0r * wy) * ki
        wz += (th[2] + ta[2] - b0r * wz) * ki
        p = tool.p
        tool.p = (p[0] + vx * dt, p[1] + vy * dt, p[2] + vz * dt)
        tool.v, tool.w = (vx, vy, vz), (wx, wy, wz)
        tool.q = quat_normalize(quat_mul(rotvec_to_quat((wx * dt, wy * dt, wz * dt)), tool.q))

    # -- helpers ------------------------------------------------------------------
    @property
    def time(self) -> float:
        return self._t
