"""A two-tool robot on the wire, written from docs/protocols.md alone (standard library only).

The robot of ``wire_robot.py`` (same plan of stops and resumes, same socket
time stamps, same log), but its samples are version-2 packets in the pose
form with a grasp DOF per tool: 14 DOF, per tool ``[x, y, z, rx, ry, rz,
grasp]`` in the game's tool space, each tool's pose block sent as ``x, y,
z, qw, qx, qy, qz, grasp`` (376 bytes without a tag). It imports nothing of
the project: it packs its samples and reads the game's wrenches by the
documented byte layout.

Each tool is a rigid body (0.1 kg, 1e-4 kg·m²) on a spring-damper to a
scripted path (``--path``: CSV of ``t`` and per tool ``x y z qw qx qy qz
grip``; repeats), with the commanded wrench applied (clamped to ±4 N and
±0.03 N·m; none without a command for 0.1 s), integrated by semi-implicit
Euler in wall-clock time, whatever the plan does with the samples: the
tools move on while the robot is silent or frozen, as a person's hands do.
The path's clock starts at the first intact command. A sample's force block
is the wrench the robot applied.

Besides ``wire_robot.py``'s log it writes ``wrench``: ``[arrival, largest
|value| of the force block]`` per command with a force block.

Run: ``python wire_tools_robot.py --game 127.0.0.1:PORT --rate 480 --path demo.csv
--plan stream:2,silent:0.05,stream:6 --log robot.json [--key FILE]``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import struct
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import wire_robot as wr  # noqa: E402  (standard library only, like this file)

# --- the two-tool form (docs/protocols.md, "Version 2: poses and wrenches") --------
SAMPLE_POSE = 0x02
SAMPLE_GRASP = 0x08
COMMAND_FORCE = 0x01
COMMAND_POSITION = 0x02
COMMAND_POSE = 0x10
COMMAND_GRASP = 0x40
TOOLS = 2
TOOL_DOF = 7  # x, y, z, rx, ry, rz, grasp
N_DOF = TOOLS * TOOL_DOF
# the tools (the stand-in robot's figures)
MASS, INERTIA = 0.1, 1e-4
K_T, B_T, K_R, B_R = 1000.0, 14.0, 0.3, 0.008
JAW_TAU_S = 0.06
MAX_FORCE, MAX_TORQUE = 4.0, 0.03
WATCHDOG_S = 0.1
STEP_S = 1.0 / 960.0  # physics step, s (2 per period at 480 Hz)


# --- quaternions (w, x, y, z), Hamilton product ---------------------------------
def qmul(a: list[float], b: list[float]) -> list[float]:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]


def qnorm(q: list[float]) -> list[float]:
    n = math.sqrt(sum(c * c for c in q))
    return [c / n for c in q]


def qexp(r: list[float]) -> list[float]:
    """The unit quaternion of the rotation vector ``r``."""
    th = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    k = 0.5 - th * th / 48.0 if th < 1e-6 else math.sin(0.5 * th) / th
    return [math.cos(0.5 * th), k * r[0], k * r[1], k * r[2]]


def qlog(q: list[float]) -> list[float]:
    """The rotation vector (angle in [0, π]) of the unit quaternion ``q``."""
    if q[0] < 0.0:
        q = [-c for c in q]
    s = math.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    scale = 2.0 / q[0] if s < 1e-9 else 2.0 * math.atan2(s, q[0]) / s
    return [q[1] * scale, q[2] * scale, q[3] * scale]


# --- the path ----------------------------------------------------------------------
def read_path(path: str) -> tuple[list[float], list[list[list[float]]]]:
    """Times and per row, per tool ``[x, y, z, qw, qx, qy, qz, grip]`` (sign-continuous)."""
    times: list[float] = []
    rows: list[list[list[float]]] = []
    with open(path, newline="", encoding="utf-8") as f:
        for line in csv.reader(f):
            try:
                values = [float(v) for v in line]
            except ValueError:
                continue  # the header
            times.append(values[0])
            row = [values[1 + 8 * k : 9 + 8 * k] for k in range(TOOLS)]
            if rows:
                for k in range(TOOLS):
                    last = rows[-1][k]
                    if sum(row[k][3 + j] * last[3 + j] for j in range(4)) < 0.0:
                        row[k][3:7] = [-c for c in row[k][3:7]]
            rows.append(row)
    return times, rows


class ToolsRobot(wr.Robot):
    def __init__(self, game: tuple[str, int], rate_hz: float, key: bytes | None, path: str):
        super().__init__(game, N_DOF, rate_hz, key)
        self.times, self.rows = read_path(path)
        self.period = self.times[-1]
        first = self.rows[0]
        self.p = [list(first[k][:3]) for k in range(TOOLS)]
        self.q = [qnorm(list(first[k][3:7])) for k in range(TOOLS)]
        self.v = [[0.0] * 3 for _ in range(TOOLS)]
        self.w = [[0.0] * 3 for _ in range(TOOLS)]
        self.g = [first[k][7] for k in range(TOOLS)]
        self.gdot = [0.0] * TOOLS
        self.wrench = [0.0] * N_DOF
        self.path_t: float | None = None
        self.sim_at = time.monotonic()
        self.command_at = -math.inf
        self.wrenches: list[list[float]] = []

    # --- the tools ------------------------------------------------------------------
    def target(self, t: float) -> list[list[float]]:
        tau = math.fmod(t, self.period)
        times = self.times
        lo, hi = 0, len(times) - 1
        while hi - lo > 1:  # the row at or before tau
            mid = (lo + hi) // 2
            if times[mid] <= tau:
                lo = mid
            else:
                hi = mid
        a = (tau - times[lo]) / (times[hi] - times[lo])
        out = []
        for k in range(TOOLS):
            r0, r1 = self.rows[lo][k], self.rows[hi][k]
            row = [(1.0 - a) * x0 + a * x1 for x0, x1 in zip(r0, r1, strict=True)]
            row[3:7] = qnorm(row[3:7])
            out.append(row)
        return out

    def advance(self) -> None:
        """Integrate the tools up to now, in steps of STEP_S."""
        now = time.monotonic()
        if now - self.command_at > WATCHDOG_S:
            self.wrench = [0.0] * N_DOF  # its own watchdog: no commands, no wrench
        jaw = 1.0 - math.exp(-STEP_S / JAW_TAU_S)
        while self.sim_at + STEP_S <= now:
            self.sim_at += STEP_S
            if self.path_t is not None:
                self.path_t += STEP_S
            target = self.target(self.path_t or 0.0)
            for k in range(TOOLS):
                o = k * TOOL_DOF
                tp, p, v, w = target[k], self.p[k], self.v[k], self.w[k]
                err = qlog(qmul(tp[3:7], [self.q[k][0], *(-c for c in self.q[k][1:])]))
                for j in range(3):
                    v[j] += (K_T * (tp[j] - p[j]) - B_T * v[j] + self.wrench[o + j]) * (
                        STEP_S / MASS
                    )
                    p[j] += v[j] * STEP_S
                    w[j] += (K_R * err[j] - B_R * w[j] + self.wrench[o + 3 + j]) * (
                        STEP_S / INERTIA
                    )
                self.q[k] = qnorm(qmul(qexp([c * STEP_S for c in w]), self.q[k]))
                g_old = self.g[k]
                self.g[k] = g_old + jaw * (tp[7] - g_old)
                self.gdot[k] = (self.g[k] - g_old) / STEP_S

    # --- the wire -------------------------------------------------------------------
    def new_sample(self, kind: str = "new", t_shift: float = 0.0) -> None:
        self.advance()
        self.seq += 1
        t = time.monotonic() - self.t0
        pose: list[float] = []
        vel: list[float] = []
        for k in range(TOOLS):
            pose += [*self.p[k], *self.q[k], self.g[k]]
            vel += [*self.v[k], *self.w[k], self.gdot[k]]
        values = pose + vel + self.wrench
        flags = wr.SAMPLE_VALID | SAMPLE_POSE | SAMPLE_GRASP
        flags |= wr.SAMPLE_AUTH if self.key is not None else 0
        body = wr.HEADER.pack(b"MTRS", 2, flags, N_DOF, 0, self.seq & 0xFFFFFFFF, t + t_shift)
        packet = wr.seal(body + struct.pack(f"<{len(values)}d", *values), self.key)
        self.last = packet
        self.history.append(packet)
        del self.history[:-400]
        self.send(packet, self.seq, kind)

    def command(self, data: bytes) -> tuple[int, int, list[float] | None] | None:
        """(field mask, sequence, force block or None) of an intact command, else None."""
        if len(data) < wr.HEADER.size + wr.CRC.size:
            return None
        (crc,) = wr.CRC.unpack_from(data, len(data) - wr.CRC.size)
        if wr.zlib.crc32(data[: -wr.CRC.size]) != crc:
            return None
        magic, version, mask, n, _reserved, seq, _t = wr.HEADER.unpack_from(data)
        if magic != b"MTRC" or version != 2 or n != N_DOF:
            return None
        if mask & (COMMAND_POSE | COMMAND_GRASP) != COMMAND_POSE | COMMAND_GRASP:
            return None  # it streams the two-tool form: the game answers in it
        fields = bin(mask & wr.COMMAND_FIELDS).count("1")
        # a position target has 8 values per tool (a quaternion and the grasp)
        count = n * fields + (TOOLS if mask & COMMAND_POSITION else 0)
        end = wr.HEADER.size + 8 * count
        tagged = bool(mask & wr.COMMAND_AUTH)
        if len(data) != end + (wr.TAG if tagged else 0) + wr.CRC.size:
            return None
        if tagged != (self.key is not None):
            return None
        if self.key is not None and not wr.hmac.compare_digest(
            wr.hmac.digest(self.key, data[:end], "sha256"), data[end : end + wr.TAG]
        ):
            return None
        force = None
        if mask & COMMAND_FORCE:  # the first block
            force = list(struct.unpack_from(f"<{n}d", data, wr.HEADER.size))
        return mask & wr.COMMAND_FIELDS, seq, force

    def drain(self) -> None:
        while True:
            try:
                data, anc, _flags, _addr = self.sock.recvmsg(4096, 256)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:
                continue
            at = time.time()
            for level, kind, raw in anc:
                if level == wr.socket.SOL_SOCKET and kind == wr.SO_TIMESTAMPNS and len(raw) >= 16:
                    sec, nsec = wr.TIMESPEC.unpack_from(raw)
                    at = sec + nsec * 1e-9
            got = self.command(data)
            if got is None:
                self.bad_commands += 1
                continue
            mask, seq, force = got
            self.commands.append([at, mask, seq])
            self.advance()  # the tools up to now under the wrench so far
            self.command_at = time.monotonic()
            if self.path_t is None:
                self.path_t = 0.0
            wrench = [0.0] * N_DOF
            if force is not None and all(math.isfinite(x) for x in force):
                self.wrenches.append([at, max(abs(x) for x in force)])
                for k in range(TOOLS):
                    o = k * TOOL_DOF
                    for j in range(6):
                        lim = MAX_FORCE if j < 3 else MAX_TORQUE
                        wrench[o + j] = max(-lim, min(lim, force[o + j]))
            self.wrench = wrench
        if self.tx_kernel:
            self._drain_tx()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--game", required=True, help="HOST:PORT of the game's UDP device")
    p.add_argument("--rate", type=float, required=True, help="sample rate, Hz")
    p.add_argument("--path", required=True, help="CSV: t, then per tool x y z qw qx qy qz grip")
    p.add_argument("--plan", required=True)
    p.add_argument("--log", required=True)
    p.add_argument("--key", default=None, help="key file (hexadecimal), both directions")
    args = p.parse_args(argv)
    host, _, port = args.game.rpartition(":")
    key = wr.read_key(args.key) if args.key else None
    robot = ToolsRobot((host, int(port)), args.rate, key, args.path)
    print(f"robot on port {robot.sock.getsockname()[1]}", flush=True)
    phases = robot.run(wr.parse_plan(args.plan))
    log = {
        "rate_hz": args.rate,
        "samples": robot.sent,
        "commands": robot.commands,
        "wrench": robot.wrenches,
        "phases": phases,
        "bad_commands": robot.bad_commands,
        "tx_stamps": "kernel" if robot.tx_kernel else "user",
        "rx_stamps": "kernel" if robot.rx_kernel else "user",
    }
    with open(args.log, "w", encoding="ascii") as f:
        json.dump(log, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
