"""A loopback stand-in for a UDP robot, to try ``--device udp`` without hardware.

It speaks the protocol of docs/protocols.md from the robot's side, in
version 1 or 2 (it accepts command packets of either version): one unit
point mass per DOF, m·a = f_cmd + f_human − c·v (explicit Euler at the
sample rate), where ``f_cmd`` and ``c`` come from the game's command packets
and ``f_human`` is an optional sinusoidal push. With ``pose=True`` (version
2, 6 DOF) it is a free 6-DOF tool in the pose convention of devices/base.py:
a unit mass at x, y, z and a unit inertia whose orientation quaternion q
integrates the base-frame angular velocity ω as q ← exp(ω·dt) ⊗ q, with the
commanded wrench (f, τ) and per-DOF damping acting on v and ω; it sends its
pose with a quaternion on the wire. Like a real robot it runs
its own watchdog: without a command for ``watchdog_s`` it drops the force
and keeps only its safe damping.

With ``tools=K`` (:class:`ToolsRobot`, ``--tools K``; version 2, ``7·K`` DOF
in the pose form with a grasp DOF per tool) it is K tools, each a rigid body
(0.1 kg, 1e-4 kg·m²) on a spring-damper to a scripted path
(:class:`ScriptedPath`, ``--path FILE.csv``) with the wrench it is sent
applied; ring-wire plays against two of them.

With a key (``--key FILE``, the same file as the game's ``key=FILE``) it signs
its samples and accepts only commands with a valid HMAC-SHA256 tag (counter
``bad_commands`` for the rest, which it ignores).

Run (with the game listening on its default port)::

    python -m devices.udp_robot --game 127.0.0.1:50500 --dof 4 --rate 240
    python -m devices.udp_robot --game 127.0.0.1:50500 --pose --rate 500
    python -m devices.udp_robot --game 127.0.0.1:50500 --dof 4 --rate 240 --key robot.key
    python -m devices.udp_robot --game 127.0.0.1:50500 --tools 2 --path demo.csv
"""

from __future__ import annotations

import argparse
import bisect
import math
import select
import socket
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from devices.base import (
    quat_multiply,
    quat_normalize,
    quat_to_rotvec,
    rotvec_to_quat,
)
from devices.udp import (
    GRASP_DOF,
    POSE_DOF,
    VERSIONS,
    PacketError,
    decode_command_info,
    encode_sample,
    load_key,
)


class LoopbackRobot:
    """A simulated robot on a UDP socket (bound to 127.0.0.1 by default in ``start()``).

    Args:
        game: (host, port) of the game's UDP device.
        n_dof: degrees of freedom.
        rate_hz: sample rate, Hz.
        safe_damping: damping used without a valid command, N·s/m.
        watchdog_s: command timeout of the robot's own watchdog, s.
        push: amplitude of a sinusoidal "human" push per DOF, N (0.5 Hz).
        host: local address to bind.
        version: protocol version of the sample packets it sends (1 or 2).
        pose: a 6-DOF tool sending its pose (needs version 2 and ``n_dof=6``).
        port: local port, 0 for any free one. A fixed port lets the robot
            restart as the same peer (the game pins the robot's address and port).
        key: the shared secret (:func:`devices.udp.load_key`): samples are
            signed and only commands with a valid tag are obeyed; None: none.
    """

    #: the DOF counts its pose form integrates (a single free tool)
    pose_dofs: tuple[int, ...] = (POSE_DOF,)

    def __init__(
        self,
        game: tuple[str, int],
        n_dof: int = 2,
        rate_hz: float = 500.0,
        safe_damping: float = 1.0,
        watchdog_s: float = 0.2,
        push: float = 0.0,
        host: str = "127.0.0.1",
        version: int = 1,
        pose: bool = False,
        port: int = 0,
        key: bytes | None = None,
    ) -> None:
        self.key = key
        if not 0 <= port <= 65535:
            raise ValueError(f"port {port} outside [0, 65535]")
        self.port = int(port)
        if not (1 <= n_dof <= 32 and rate_hz > 0 and watchdog_s > 0):
            raise ValueError("need 1 <= n_dof <= 32, rate_hz > 0 and watchdog_s > 0")
        if version not in VERSIONS:
            raise ValueError(f"version must be one of {VERSIONS}, got {version}")
        if pose and (version < 2 or n_dof not in self.pose_dofs):
            raise ValueError(f"a pose robot speaks version 2 with {POSE_DOF} DOF")
        self.version = version
        self.pose = pose
        self.quat = np.array([1.0, 0.0, 0.0, 0.0])  # pose robot: orientation (w, x, y, z)
        self.game = game
        self.n_dof = n_dof
        self.rate_hz = float(rate_hz)
        self.safe_damping = float(safe_damping)
        self.watchdog_s = float(watchdog_s)
        self.push = float(push)
        self.host = host
        self.x = [0.0] * n_dof
        self.v = [0.0] * n_dof
        self.force = [0.0] * n_dof
        self.damping = [self.safe_damping] * n_dof
        self.counters = {
            "sent": 0,
            "commands": 0,
            "bad_commands": 0,
            "watchdog_trips": 0,
            "commands_v1": 0,
            "commands_v2": 0,
        }
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    @property
    def address(self) -> tuple[str, int] | None:
        return self._sock.getsockname()[:2] if self._sock is not None else None

    def start(self) -> None:
        if self._thread is not None:
            return
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind((self.host, self.port))
        sock.setblocking(False)
        self._sock = sock
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="udp-robot", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        if self._thread is not None:
            self._stop.set()
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def _apply(self, data: bytes) -> bool:
        try:
            _seq, _t, cmd, version, _pose = decode_command_info(data, self.key)
        except PacketError:
            self.counters["bad_commands"] += 1
            return False
        self.counters[f"commands_v{version}"] += 1
        n = self.n_dof
        if cmd.force is not None and cmd.force.size == n:
            self.force = cmd.force.tolist()
        else:
            self.force = [0.0] * n
        if cmd.damping is not None and cmd.damping.size == n:
            self.damping = cmd.damping.tolist()
        elif cmd.is_safe():
            self.damping = [self.safe_damping] * n
        self.counters["commands"] += 1
        return True

    def step(self, dt: float, human: float = 0.0) -> None:
        """Integrate the robot by ``dt`` s with the ``human`` push (N or N·m) on every DOF."""
        for i in range(self.n_dof):
            a = self.force[i] + human - self.damping[i] * self.v[i]
            self.v[i] += a * dt
            if not self.pose or i < 3:
                self.x[i] += self.v[i] * dt
        if self.pose:
            # orientation: q <- exp(omega dt) (x) q, omega about the base-frame axes
            turn = rotvec_to_quat([w * dt for w in self.v[3:]])
            self.quat = quat_normalize(quat_multiply(turn, self.quat))
            self.x[3:] = quat_to_rotvec(self.quat).tolist()

    def _tick(self, now: float, t: float, dt: float) -> None:
        """One sample period: ``now`` (s, monotonic), ``t`` (s since the start)."""
        self.step(dt, self.push * math.sin(2.0 * math.pi * 0.5 * t))

    def _run(self) -> None:
        sock = self._sock
        assert sock is not None
        dt = 1.0 / self.rate_hz
        t0 = time.monotonic()
        next_tick = t0
        last_cmd = t0
        tripped = False
        seq = 0
        while not self._stop.is_set():
            ready, _, _ = select.select([sock], [], [], max(0.0, next_tick - time.monotonic()))
            if ready:
                for _ in range(64):
                    try:
                        data = sock.recv(4096)
                    except (BlockingIOError, InterruptedError):
                        break
                    except ConnectionRefusedError:
                        continue  # the game is not listening (yet)
                    if self._apply(data):
                        last_cmd = time.monotonic()
                        tripped = False
            now = time.monotonic()
            if now < next_tick:
                continue
            next_tick += dt
            if next_tick < now:
                next_tick = now + dt
            if now - last_cmd > self.watchdog_s and not tripped:
                # the robot's own watchdog: no commands, no force
                tripped = True
                self.counters["watchdog_trips"] += 1
                self.force = [0.0] * self.n_dof
                self.damping = [self.safe_damping] * self.n_dof
            t = now - t0
            self._tick(now, t, dt)
            seq += 1
            try:
                packet = encode_sample(
                    seq,
                    t,
                    self.x,
                    self.v,
                    self.force,
                    version=self.version,
                    pose=self.pose,
                    key=self.key,
                )
                sock.sendto(packet, self.game)
                self.counters["sent"] += 1
            except OSError:
                pass  # the game is gone; keep simulating until stopped


PATH_COLUMNS_PER_TOOL = ("x", "y", "z", "qw", "qx", "qy", "qz", "grip")
#: the tools robot catches up at most this many sample periods at once
CATCH_UP = 8


class ScriptedPath:
    """Target poses of ``k`` tools over time, repeating (the ``--path`` file).

    Args:
        times: sample times, s: from 0, strictly increasing; the last is the period.
        poses: ``(n, k, 8)``: per tool x, y, z (m), qw, qx, qy, qz, grip (0..1).

    Between two rows the targets are a linear blend, the quaternion renormalised;
    the rows are made sign-continuous per tool first (q and −q are the same
    orientation, but a blend between them is not), so a blend never passes
    through a zero quaternion.

    Raises:
        ValueError: one line naming the problem (shape, times, a quaternion of
            norm 0, a non-finite value, a grip outside [0, 1]).
    """

    def __init__(self, times: np.ndarray, poses: np.ndarray) -> None:
        times = np.asarray(times, dtype=np.float64).reshape(-1)
        poses = np.array(poses, dtype=np.float64)
        if poses.ndim != 3 or poses.shape[2] != 8 or poses.shape[0] != times.size:
            raise ValueError("a path has one row of 8 values per tool for every time")
        if times.size < 2:
            raise ValueError("a path needs two rows or more")
        if not (np.isfinite(times).all() and np.isfinite(poses).all()):
            raise ValueError("a path holds only finite numbers")
        if times[0] != 0.0 or not (np.diff(times) > 0).all():
            raise ValueError("path times must start at 0 and increase")
        norms = np.linalg.norm(poses[:, :, 3:7], axis=2)
        if not (norms > 1e-6).all():
            raise ValueError("a path quaternion has norm 0")
        grip = poses[:, :, 7]
        if not ((grip >= 0.0) & (grip <= 1.0)).all():
            raise ValueError("a path grip is in [0, 1]")
        poses[:, :, 3:7] /= norms[:, :, None]
        for i in range(1, len(poses)):  # sign-continuous, for the blend
            flip = np.einsum("kj,kj->k", poses[i, :, 3:7], poses[i - 1, :, 3:7]) < 0.0
            poses[i, flip, 3:7] *= -1.0
        self.times = times
        self.poses = poses
        self._times: list[float] = times.tolist()
        self._rows: list[list[list[float]]] = poses.tolist()

    @property
    def tools(self) -> int:
        return int(self.poses.shape[1])

    @property
    def period_s(self) -> float:
        return float(self.times[-1])

    @classmethod
    def rest(cls, tools: int) -> ScriptedPath:
        """Tools held still, open, side by side on the x axis (0.2 m apart for two)."""
        xs = [0.0] if tools == 1 else np.linspace(0.1, -0.1, tools).tolist()
        row = [[x, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0] for x in xs]
        return cls(np.array([0.0, 1.0]), np.array([row, row]))

    @classmethod
    def read_csv(cls, path: str | Path, tools: int | None = None) -> ScriptedPath:
        """A path from CSV: columns ``t``, then per tool ``x y z qw qx qy qz grip``; an
        optional header line first. ValueError (one line) for anything else."""
        name = Path(path).name
        try:
            text = Path(path).read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError) as exc:
            raise ValueError(f"path {name!r} cannot be read: {exc}") from None
        first = text[0].split(",")[0].strip() if text else ""
        try:
            float(first)
            skip = 0
        except ValueError:
            skip = 1  # a header line
        try:
            rows = np.loadtxt(text, delimiter=",", skiprows=skip, ndmin=2)
        except ValueError as exc:
            raise ValueError(f"path {name!r} is not a CSV of numbers: {exc}") from None
        columns = rows.shape[1] if rows.size else 0
        if columns < 9 or (columns - 1) % 8:
            raise ValueError(f"path {name!r}: {columns} columns; t and 8 per tool are needed")
        k = (columns - 1) // 8
        if tools is not None and k != tools:
            raise ValueError(f"path {name!r} holds {k} tools, not {tools}")
        try:
            return cls(rows[:, 0], rows[:, 1:].reshape(len(rows), k, 8))
        except ValueError as exc:
            raise ValueError(f"path {name!r}: {exc}") from None

    def at(self, t: float) -> np.ndarray:
        """The targets at ``t`` s (repeating every period) as ``(k, 8)``."""
        return np.array(self.targets(t))

    def targets(self, t: float) -> list[list[float]]:
        """:meth:`at` as lists (per tool x, y, z, qw, qx, qy, qz, grip)."""
        times = self._times
        period = times[-1]
        tau = math.fmod(float(t), period)
        if tau < 0.0:
            tau += period
        i = min(max(bisect.bisect_right(times, tau) - 1, 0), len(times) - 2)
        a = (tau - times[i]) / (times[i + 1] - times[i])
        b = 1.0 - a
        out = []
        for r0, r1 in zip(self._rows[i], self._rows[i + 1], strict=True):
            row = [b * x0 + a * x1 for x0, x1 in zip(r0, r1, strict=True)]
            n = math.sqrt(row[3] * row[3] + row[4] * row[4] + row[5] * row[5] + row[6] * row[6])
            row[3:7] = [row[3] / n, row[4] / n, row[5] / n, row[6] / n]
            out.append(row)
        return out


class ToolsRobot(LoopbackRobot):
    """``tools`` 6-DOF tools with a grasp DOF each, on springs to a scripted path.

    Version 2, ``7·tools`` DOF in the pose form with a grasp DOF per tool
    (docs/protocols.md): per tool ``[x, y, z, rx, ry, rz, grasp]`` in the
    game's tool space. Each tool is a rigid body of mass ``mass`` and inertia
    ``inertia`` on a spring-damper to the path's pose at the path's time::

        m v̇ = K (p_path − p) − B v + f_cmd,    I ω̇ = K_r log(q_path q*) − B_r ω + τ_cmd

    (semi-implicit Euler at the sample rate; q ← exp(ω·dt) ⊗ q, ω about the
    base-frame axes), and its jaws follow the path's grip with the time
    constant ``jaw_tau_s``. Of each tool's 7 commanded values it applies the
    first 6, the wrench (f, τ), clamped to ``±max_force`` N and
    ``±max_torque`` N·m (counter ``clamped``); a command with another number
    of values or a non-finite one applies none, and so does its own watchdog
    when commands stop for ``watchdog_s``. Position targets, damping and
    stiffness are ignored. A sample's force block is the wrench it applied
    (0 on the grasp DOF), not a measured one.

    The path's clock starts at the first command the robot obeys; until
    then the tools hold the path's first pose. ``path`` None: the tools held
    still (:meth:`ScriptedPath.rest`).
    """

    pose_dofs = tuple(GRASP_DOF * k for k in range(1, 5))

    def __init__(
        self,
        game: tuple[str, int],
        path: ScriptedPath | None = None,
        tools: int = 2,
        rate_hz: float = 480.0,
        watchdog_s: float = 0.2,
        host: str = "127.0.0.1",
        port: int = 0,
        key: bytes | None = None,
        mass: float = 0.1,
        inertia: float = 1e-4,
        stiffness: float = 1000.0,
        damping: float = 14.0,
        rot_stiffness: float = 0.3,
        rot_damping: float = 0.008,
        jaw_tau_s: float = 0.06,
        max_force: float = 4.0,
        max_torque: float = 0.03,
    ) -> None:
        if not 1 <= tools <= 4:
            raise ValueError(f"tools must be in [1, 4], got {tools}")
        n = GRASP_DOF * tools
        super().__init__(
            game, n, rate_hz, safe_damping=0.0, watchdog_s=watchdog_s, host=host,
            version=2, pose=True, port=port, key=key,
        )  # fmt: skip
        self.path = path if path is not None else ScriptedPath.rest(tools)
        if self.path.tools != tools:
            raise ValueError(f"the path holds {self.path.tools} tools, not {tools}")
        for name, value in (("mass", mass), ("inertia", inertia), ("jaw_tau_s", jaw_tau_s)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be > 0")
        self.tools = tools
        self.mass, self.inertia = float(mass), float(inertia)
        self.gains = (float(stiffness), float(damping), float(rot_stiffness), float(rot_damping))
        self.jaw_tau_s = float(jaw_tau_s)
        self.limits = (float(max_force),) * 3 + (float(max_torque),) * 3
        self.path_t: float | None = None  # the path's clock, s (None: not started)
        self.counters["clamped"] = 0
        start = self.path.at(0.0)
        self.p = [start[k, :3].tolist() for k in range(tools)]
        self.q: list[Sequence[float]] = [tuple(start[k, 3:7].tolist()) for k in range(tools)]
        self.lin = [[0.0] * 3 for _ in range(tools)]  # v, m/s
        self.ang = [[0.0] * 3 for _ in range(tools)]  # ω, rad/s (base frame)
        self.g = [float(start[k, 7]) for k in range(tools)]
        self._sim_at: float | None = None  # monotonic time the tools are integrated to
        self.gdot = [0.0] * tools
        self._publish()

    def _apply(self, data: bytes) -> bool:
        try:
            _seq, _t, cmd, version, _pose = decode_command_info(data, self.key)
        except PacketError:
            self.counters["bad_commands"] += 1
            return False
        self.counters[f"commands_v{version}"] += 1
        self.counters["commands"] += 1
        n = self.n_dof
        wrench = [0.0] * n
        f = cmd.force
        if f is not None and f.size == n and bool(np.isfinite(f).all()):
            values = f.tolist()
            for k in range(self.tools):
                o = k * GRASP_DOF
                for j, lim in enumerate(self.limits):
                    x = values[o + j]
                    if abs(x) > lim:
                        self.counters["clamped"] += 1
                        x = math.copysign(lim, x)
                    wrench[o + j] = x
        self.force = wrench
        if self.path_t is None:
            self.path_t = 0.0  # the path starts with the first command
        return True

    def _tick(self, now: float, t: float, dt: float) -> None:
        """Integrate up to ``now`` in steps of ``dt`` (at most :data:`CATCH_UP` of them:
        a robot process that was not scheduled for a while catches up), so the
        tools and the path keep wall-clock time."""
        last = self._sim_at
        steps = 1 if last is None else min(max(int((now - last) / dt), 1), CATCH_UP)
        self._sim_at = now if last is None or steps == CATCH_UP else last + steps * dt
        for _ in range(steps):
            self.step(dt)

    def step(self, dt: float, human: float = 0.0) -> None:
        """Integrate every tool by ``dt`` s towards the path (``human`` is unused)."""
        if self.path_t is not None:
            self.path_t += dt
        target = self.path.targets(self.path_t or 0.0)
        k_t, b_t, k_r, b_r = self.gains
        jaw = 1.0 - math.exp(-dt / self.jaw_tau_s)
        km, ki = dt / self.mass, dt / self.inertia
        force = self.force
        for k in range(self.tools):
            o = k * GRASP_DOF
            tp = target[k]
            p, v, w = self.p[k], self.lin[k], self.ang[k]
            for j in range(3):
                v[j] += (k_t * (tp[j] - p[j]) - b_t * v[j] + force[o + j]) * km
                p[j] += v[j] * dt
            q = self.q[k]
            err = _qlog(_qmul(tp[3:7], (q[0], -q[1], -q[2], -q[3])))
            for j in range(3):
                w[j] += (k_r * err[j] - b_r * w[j] + force[o + 3 + j]) * ki
            self.q[k] = _qunit(_qmul(_qexp((w[0] * dt, w[1] * dt, w[2] * dt)), q))
            g_old = self.g[k]
            self.g[k] = g_old + jaw * (tp[7] - g_old)
            self.gdot[k] = (self.g[k] - g_old) / dt
        self._publish()

    def _publish(self) -> None:
        """The state in the wire's DOF layout: x (pose, grasp), v (twist, grasp rate)."""
        x: list[float] = []
        v: list[float] = []
        for k in range(self.tools):
            x += [*self.p[k], *_qlog(self.q[k]), self.g[k]]
            v += [*self.lin[k], *self.ang[k], self.gdot[k]]
        self.x, self.v = x, v


Quat = tuple[float, float, float, float]


def _qmul(a: Sequence[float], b: Sequence[float]) -> Quat:
    """Hamilton product a ⊗ b of quaternions (w, x, y, z) (devices.base.quat_multiply)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def _qunit(q: Sequence[float]) -> Quat:
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def _qexp(r: Sequence[float]) -> Quat:
    """The unit quaternion of the rotation vector ``r`` (devices.base.rotvec_to_quat)."""
    th = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    k = 0.5 - th * th / 48.0 if th < 1e-6 else math.sin(0.5 * th) / th
    return (math.cos(0.5 * th), k * r[0], k * r[1], k * r[2])


def _qlog(q: Sequence[float]) -> tuple[float, float, float]:
    """The rotation vector, angle in [0, π], of a unit quaternion (devices.base.quat_to_rotvec)."""
    w, x, y, z = q
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    scale = 2.0 / w * (1.0 - s * s / (3.0 * w * w)) if s < 1e-6 else 2.0 * math.atan2(s, w) / s
    return (x * scale, y * scale, z * scale)


def _address(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return host, int(port)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description="Loopback UDP robot for --device udp.")
    p.add_argument("--game", type=_address, default=("127.0.0.1", 50500), help="HOST:PORT")
    p.add_argument("--dof", type=int, default=2)
    p.add_argument(
        "--rate", type=float, default=None, help="sample rate, Hz (500; 480 with --tools)"
    )
    p.add_argument("--push", type=float, default=0.5, help="sinusoidal push amplitude, N")
    p.add_argument("--seconds", type=float, default=None, help="stop after this long")
    p.add_argument("--version", type=int, choices=VERSIONS, default=1, help="protocol version")
    p.add_argument("--pose", action="store_true", help="a 6-DOF tool (version 2, --dof 6)")
    p.add_argument("--port", type=int, default=0, help="local port (0: any free one)")
    p.add_argument("--key", default=None, help="key file (hex): sign samples, check commands")
    p.add_argument(
        "--tools",
        type=int,
        default=None,
        help="K tools with a grasp DOF each on springs to --path (version 2, 7K DOF, 480 Hz)",
    )
    p.add_argument(
        "--path",
        default=None,
        help="with --tools: CSV of t, then per tool x y z qw qx qy qz grip (repeats)",
    )
    args = p.parse_args(argv)
    version = 2 if args.pose else args.version
    dof = POSE_DOF if args.pose else args.dof
    try:
        key = load_key(args.key) if args.key else None
    except ValueError as exc:
        p.error(str(exc))
    robot: LoopbackRobot
    if args.tools is not None:
        if not 1 <= args.tools <= 4:
            p.error("--tools must be in [1, 4]")
        if args.pose:
            p.error("--tools is a pose form of its own: leave out --pose")
        try:
            path = ScriptedPath.read_csv(args.path, args.tools) if args.path else None
        except ValueError as exc:
            p.error(str(exc))
        rate = 480.0 if args.rate is None else args.rate
        robot = ToolsRobot(args.game, path, args.tools, rate, port=args.port, key=key)
    else:
        if args.path:
            p.error("--path needs --tools")
        robot = LoopbackRobot(
            args.game,
            dof,
            500.0 if args.rate is None else args.rate,
            push=args.push,
            version=version,
            pose=args.pose,
            port=args.port,
            key=key,
        )
    robot.start()
    print(f"robot on {robot.address}, sending to {args.game}; Ctrl+C stops")
    try:
        end = None if args.seconds is None else time.monotonic() + args.seconds
        while end is None or time.monotonic() < end:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        robot.stop()
        print(robot.counters)


if __name__ == "__main__":
    main()
