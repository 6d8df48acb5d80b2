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

With a key (``--key FILE``, the same file as the game's ``key=FILE``) it signs
its samples and accepts only commands with a valid HMAC-SHA256 tag (counter
``bad_commands`` for the rest, which it ignores).

Run (with the game listening on its default port)::

    python -m devices.udp_robot --game 127.0.0.1:50500 --dof 4 --rate 240
    python -m devices.udp_robot --game 127.0.0.1:50500 --pose --rate 500
    python -m devices.udp_robot --game 127.0.0.1:50500 --dof 4 --rate 240 --key robot.key
"""

from __future__ import annotations

import argparse
import math
import select
import socket
import threading
import time

import numpy as np

from devices.base import quat_multiply, quat_normalize, quat_to_rotvec, rotvec_to_quat
from devices.udp import (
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
        if pose and (version < 2 or n_dof != POSE_DOF):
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
            self.step(dt, self.push * math.sin(2.0 * math.pi * 0.5 * t))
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


def _address(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return host, int(port)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description="Loopback UDP robot for --device udp.")
    p.add_argument("--game", type=_address, default=("127.0.0.1", 50500), help="HOST:PORT")
    p.add_argument("--dof", type=int, default=2)
    p.add_argument("--rate", type=float, default=500.0, help="sample rate, Hz")
    p.add_argument("--push", type=float, default=0.5, help="sinusoidal push amplitude, N")
    p.add_argument("--seconds", type=float, default=None, help="stop after this long")
    p.add_argument("--version", type=int, choices=VERSIONS, default=1, help="protocol version")
    p.add_argument("--pose", action="store_true", help="a 6-DOF tool (version 2, --dof 6)")
    p.add_argument("--port", type=int, default=0, help="local port (0: any free one)")
    p.add_argument("--key", default=None, help="key file (hex): sign samples, check commands")
    args = p.parse_args(argv)
    version = 2 if args.pose else args.version
    dof = POSE_DOF if args.pose else args.dof
    try:
        key = load_key(args.key) if args.key else None
    except ValueError as exc:
        p.error(str(exc))
    robot = LoopbackRobot(
        args.game,
        dof,
        args.rate,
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
