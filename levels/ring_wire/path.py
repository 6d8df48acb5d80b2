"""A scripted two-tool path: one repetition as an ideal, steady pair of hands plays it.

The path gives both tools' target poses over time, in the layout any
ring-wire device reports (:mod:`levels.ring_wire.device`): tool space, m;
orientations as unit quaternions (w, x, y, z); grip in [0, 1]. It is built
from the geometry alone (no physics, no randomness):

1. the right tool goes from its rest pose to the ring's lowest rim point at
   the start (``approach_speed``) and closes (``hold_s``);
2. it lifts the hanging ring onto the wire's centre line (``lift_s``) and
   carries it to the middle at ``speed`` along the wire, the ring's axis
   turned onto the tangent by the smallest rotation at each step (the
   grasp kept as it was: tool = ring ⊗ offset⁻¹);
3. the left tool comes to the rim opposite the right jaw and closes; the
   right opens and goes back to rest while the left carries the ring to
   ``end_gap`` before the left end;
4. the left opens and goes back to rest; both wait (``wait_s``) while the
   game re-threads the ring at the start. Then the path repeats.

A device that follows it (a robot's tools on springs to the targets, the
stand-in robot, a synthetic camera video) plays whole repetitions. The
rotations are sign-continuous from sample to sample, so targets between two
samples are a linear blend (quaternions renormalised).

CSV form (:meth:`ToolPath.write_csv`): a header line, then one row per
sample: ``t`` (s) and per tool, right then left, ``x y z`` (m), ``qw qx qy
qz``, ``grip``: 17 columns; the last row's time is the period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from levels.ring_wire.device import START_POSITIONS
from levels.ring_wire.geometry import (
    IDENTITY,
    Quat,
    Vec3,
    Wire,
    align_quat,
    default_wire,
    quat_axes,
    quat_conj,
    quat_mul,
    quat_nlerp,
    quat_normalize,
    quat_rotate,
    quat_to_rotvec_tuple,
)
from levels.ring_wire.ring import START_S, ring_start_pose
from levels.ring_wire.world import World

COLUMNS = ("t",) + tuple(
    f"{tool}_{name}"
    for tool in ("right", "left")
    for name in ("x", "y", "z", "qw", "qx", "qy", "qz", "grip")
)


@dataclass(frozen=True)
class ToolPath:
    """Both tools' targets at ``times`` (module docstring).

    Attributes:
        times: sample times, s, from 0, evenly spaced; the last one is the period.
        poses: ``(n, 2, 8)``: per tool (right, left) x, y, z (m), qw, qx, qy, qz, grip.
    """

    times: np.ndarray
    poses: np.ndarray

    @property
    def period_s(self) -> float:
        """The path repeats after this many seconds."""
        return float(self.times[-1])

    def at(self, t: float) -> np.ndarray:
        """The targets at time ``t`` (s, repeating every period) as ``(2, 8)``."""
        period = self.period_s
        tau = math.fmod(float(t), period)
        if tau < 0.0:
            tau += period
        step = float(self.times[1] - self.times[0])
        i = min(int(tau / step), len(self.times) - 2)
        k = (tau - float(self.times[i])) / step
        out = (1.0 - k) * self.poses[i] + k * self.poses[i + 1]
        for tool in range(2):
            q = out[tool, 3:7]
            out[tool, 3:7] = q / math.sqrt(float(q @ q))
        return out

    def targets(self, t: float) -> np.ndarray:
        """The targets at ``t`` in the device layout: 14 values, per tool
        ``[x, y, z, rx, ry, rz, grip]`` (m, rotation vector in rad, 0..1)."""
        pose = self.at(t)
        out = np.empty(14)
        for tool in range(2):
            o = 7 * tool
            out[o : o + 3] = pose[tool, :3]
            out[o + 3 : o + 6] = quat_to_rotvec_tuple(tuple(pose[tool, 3:7].tolist()))
            out[o + 6] = pose[tool, 7]
        return out

    def write_csv(self, path: str | Path) -> None:
        """Write the path as CSV (module docstring)."""
        rows = np.column_stack([self.times, self.poses.reshape(len(self.times), 16)])
        np.savetxt(path, rows, delimiter=",", header=",".join(COLUMNS), comments="", fmt="%.9g")

    @classmethod
    def read_csv(cls, path: str | Path) -> ToolPath:
        """Read a path written by :meth:`write_csv`; ValueError if it is not one."""
        rows = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        if rows.shape[1] != len(COLUMNS) or rows.shape[0] < 2:
            raise ValueError(f"{path}: a tool path has {len(COLUMNS)} columns and two rows or more")
        times = rows[:, 0]
        steps = np.diff(times)
        if times[0] != 0.0 or not np.allclose(steps, steps[0], rtol=1e-6) or steps[0] <= 0:
            raise ValueError(f"{path}: times must start at 0 and be evenly spaced")
        return cls(times, rows[:, 1:].reshape(-1, 2, 8))


class _Script:
    """Builds the samples: both tools' pose and grip, one row per step."""

    def __init__(self, rate_hz: float) -> None:
        self.dt = 1.0 / rate_hz
        self.p: list[Vec3] = [START_POSITIONS[0], START_POSITIONS[1]]
        self.q: list[Quat] = [IDENTITY, IDENTITY]
        self.grip = [0.0, 0.0]
        self.rows: list[list[float]] = []
        self._last_q: list[Quat] = [IDENTITY, IDENTITY]
        self.emit()

    def emit(self) -> None:
        row: list[float] = []
        for k in range(2):
            q = self.q[k]
            last = self._last_q[k]
            if q[0] * last[0] + q[1] * last[1] + q[2] * last[2] + q[3] * last[3] < 0.0:
                q = (-q[0], -q[1], -q[2], -q[3])  # sign-continuous for the linear blend
            self._last_q[k] = q
            row += [*self.p[k], *q, self.grip[k]]
        self.rows.append(row)

    def toward(self, k: int, target: Vec3, speed: float) -> bool:
        """Move tool ``k`` one step towards ``target`` at ``speed`` (m/s); True on arrival."""
        p = self.p[k]
        d = (target[0] - p[0], target[1] - p[1], target[2] - p[2])
        n = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        step = speed * self.dt
        if n <= step:
            self.p[k] = target
            return True
        self.p[k] = (p[0] + d[0] * step / n, p[1] + d[1] * step / n, p[2] + d[2] * step / n)
        return False


def demonstration(
    wire: Wire | None = None,
    *,
    speed: float = 0.01,
    approach_speed: float = 0.04,
    hold_s: float = 0.3,
    lift_s: float = 0.3,
    return_s: float = 1.0,
    wait_s: float = 2.5,
    end_gap: float = 0.015,
    rate_hz: float = 100.0,
) -> ToolPath:
    """One repetition of ring-wire as a scripted path (module docstring).

    Args:
        wire: the wire (default :func:`~levels.ring_wire.geometry.default_wire`).
        speed: along the wire while carrying, m/s (0.01: about 34 s per repetition).
        approach_speed: of a free tool towards a grasp or its rest, m/s.
        hold_s: each close and open is held this long, s (the jaws need about 0.07 s).
        lift_s: lifting the hanging ring onto the centre line, s.
        return_s: a tool that let go turns back to its rest orientation in this time, s.
        wait_s: both at rest after the last release, s (the game re-threads the
            ring 1.25 s after it comes to rest at the end).
        end_gap: the left tool lets go this far before the wire's left end, m (the
            repetition ends 20 mm before it).
        rate_hz: samples per second.
    """
    for name, value in (("speed", speed), ("approach_speed", approach_speed),
                        ("rate_hz", rate_hz), ("return_s", return_s)):  # fmt: skip
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be > 0, got {value!r}")
    wire = wire or default_wire()
    world = World(wire)  # geometry only: nothing is opened
    sc = _Script(rate_hz)
    dt = sc.dt
    ring_p, ring_q = ring_start_pose(wire, world, START_S)
    radius = world.ring_radius

    def hold(seconds: float) -> None:
        for _ in range(max(1, round(seconds / dt))):
            sc.emit()

    def carried(k: int, p_ring: Vec3, q_ring: Quat, off: tuple[Vec3, Quat]) -> None:
        p_off, q_off = off
        q_t = quat_normalize(quat_mul(q_ring, quat_conj(q_off)))
        r = quat_rotate(q_t, p_off)
        sc.p[k] = (p_ring[0] - r[0], p_ring[1] - r[1], p_ring[2] - r[2])
        sc.q[k] = q_t

    def offset(k: int) -> tuple[Vec3, Quat]:
        qc = quat_conj(sc.q[k])
        d = (ring_p[0] - sc.p[k][0], ring_p[1] - sc.p[k][1], ring_p[2] - sc.p[k][2])
        return quat_rotate(qc, d), quat_normalize(quat_mul(qc, ring_q))

    def turn_to_tangent(q: Quat, s: float) -> Quat:
        axis = quat_axes(q)[2]
        t = wire.tangent_tuple(s)
        if axis[0] * t[0] + axis[1] * t[1] + axis[2] * t[2] < 0.0:
            t = (-t[0], -t[1], -t[2])
        return quat_normalize(quat_mul(align_quat(axis, t), q))

    returning: dict[int, tuple[Quat, int]] = {}  # tool -> (orientation at release, steps since)

    def step_returns() -> None:
        for k, (q0, n) in list(returning.items()):
            sc.toward(k, START_POSITIONS[k], approach_speed)
            k_turn = (n + 1) * dt / return_s
            sc.q[k] = IDENTITY if k_turn >= 1.0 else quat_nlerp(q0, IDENTITY, k_turn)
            returning[k] = (q0, n + 1)

    # 1. the right jaw to the ring's lowest rim point, and close
    rim = quat_rotate(ring_q, (0.0, -radius, 0.0))
    grasp_at = (ring_p[0] + rim[0], ring_p[1] + rim[1], ring_p[2] + rim[2])
    while not sc.toward(0, grasp_at, approach_speed):
        sc.emit()
    sc.emit()
    sc.grip[0] = 1.0
    hold(hold_s)
    off_right = offset(0)
    # 2. lift onto the centre line, carry to the middle
    s = START_S
    lifted = wire.point_tuple(s)
    start_p = ring_p
    n_lift = max(1, round(lift_s / dt))
    for i in range(1, n_lift + 1):
        a = i / n_lift
        ring_p = tuple(start_p[j] + a * (lifted[j] - start_p[j]) for j in range(3))  # type: ignore[assignment]
        carried(0, ring_p, ring_q, off_right)
        sc.emit()
    s_middle = wire.length / 2.0
    while s < s_middle:
        s = min(s + speed * dt, s_middle)
        ring_q = turn_to_tangent(ring_q, s)
        ring_p = wire.point_tuple(s)
        carried(0, ring_p, ring_q, off_right)
        sc.emit()
    # 3. the left jaw to the rim opposite the right jaw; close; the right lets go
    opposite = tuple(2.0 * ring_p[j] - sc.p[0][j] for j in range(3))
    while not sc.toward(1, opposite, approach_speed):  # type: ignore[arg-type]
        sc.emit()
    sc.emit()
    sc.grip[1] = 1.0
    hold(hold_s)
    off_left = offset(1)
    sc.grip[0] = 0.0
    hold(hold_s)
    returning[0] = (sc.q[0], 0)
    s_release = wire.length - end_gap
    while s < s_release:
        s = min(s + speed * dt, s_release)
        ring_q = turn_to_tangent(ring_q, s)
        ring_p = wire.point_tuple(s)
        carried(1, ring_p, ring_q, off_left)
        step_returns()
        sc.emit()
    # 4. the left lets go; both back to rest and wait for the ring to be re-threaded
    sc.grip[1] = 0.0
    for _ in range(max(1, round(hold_s / dt))):
        step_returns()
        sc.emit()
    returning[1] = (sc.q[1], 0)
    n_wait = max(1, round(wait_s / dt))
    i = 0
    while i < n_wait or any(sc.p[k] != START_POSITIONS[k] or sc.q[k] != IDENTITY for k in range(2)):
        step_returns()
        sc.emit()
        i += 1
    poses = np.array(sc.rows).reshape(-1, 2, 8)
    times = np.arange(len(poses)) * dt
    return ToolPath(times, poses)
