"""A robot on the wire, written from docs/protocols.md alone (standard library only).

It imports nothing of the project: it packs its samples and unpacks the
game's commands by the documented byte layout (header, float64 values,
optional HMAC-SHA256 tag, CRC32), so a test that measures the game with it
measures what a robot built from the documentation would see.

Every time stamp is wall-clock time (``CLOCK_REALTIME``) taken *at its own
socket* by the kernel where Linux offers it: a sample's send time from the
transmit time stamp (``SO_TIMESTAMPING``, software, one id per datagram), a
command's arrival from the receive time stamp (``SO_TIMESTAMPNS``). Without
them it falls back to ``time.time()`` just before ``sendto`` (a sample looks
older, never younger) and just after ``recvmsg`` (a command looks later,
never earlier): the figures can only get worse.

It follows a *plan*, a comma-separated list of ``kind:seconds`` phases:

- ``stream``: a new sample every period (its own monotonic clock, +1 sequence);
- ``silent``: nothing (a pulled cable, a crashed controller);
- ``freeze``: the last datagram again, byte for byte, every period;
- ``replay``: a burst of 20 of its earlier datagrams at once, then nothing;
- ``restart``: starts over (sequence from 1, clock from 0) and streams;
- ``backward``: streams with new sequence numbers, its clock 1 s behind.

and writes a JSON log (``--log``): every datagram it sent (``[send time,
sequence, kind]`` with kind ``new``, ``repeat``, ``replay`` or ``backward``),
every command that arrived intact (``[arrival time, field mask, sequence]``),
the phases (``[kind, start, end]``) and how the times were taken.

Run: ``python wire_robot.py --game 127.0.0.1:PORT --dof 2 --rate 300
--plan stream:0.3,silent:0.1,stream:0.3 --log robot.json [--key FILE]``.
"""

from __future__ import annotations

import argparse
import hmac
import json
import math
import select
import socket
import struct
import sys
import time
import zlib

# --- the packet format (docs/protocols.md, "UDP robot protocol") -----------------
HEADER = struct.Struct("<4sBBBBId")  # magic, version, flags, n_dof, n_emg, sequence, time
CRC = struct.Struct("<I")
TAG = 32  # HMAC-SHA256
SAMPLE_VALID = 0x01
SAMPLE_AUTH = 0x04  # sample flags bit 2: a tag follows the values
COMMAND_AUTH = 0x20  # command field-mask bit 5
COMMAND_FIELDS = 0x0F  # force, position, damping, stiffness
ACTIVE = 0x01 | 0x02 | 0x08  # force, position target, stiffness
REPLAY_BURST = 20

# --- Linux socket time stamps (linux/net_tstamp.h, asm-generic/socket.h) ---------
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
SO_TIMESTAMPING = getattr(socket, "SO_TIMESTAMPING", 37)
SOF_TX_SOFTWARE = 1 << 1
SOF_SOFTWARE = 1 << 4
SOF_OPT_ID = 1 << 7
SOF_OPT_TSONLY = 1 << 11
MSG_ERRQUEUE = getattr(socket, "MSG_ERRQUEUE", 0x2000)
IP_RECVERR = getattr(socket, "IP_RECVERR", 11)
TIMESPEC = struct.Struct("@ll")
EXTENDED_ERR = struct.Struct("@IBBBBII")  # ee_errno, origin, type, code, pad, info, data


def read_key(path: str) -> bytes:
    with open(path, "rb") as f:
        return bytes.fromhex(b"".join(f.read().split()).decode("ascii"))


def seal(body: bytes, key: bytes | None) -> bytes:
    if key is not None:
        body += hmac.digest(key, body, "sha256")
    return body + CRC.pack(zlib.crc32(body))


def sample_packet(seq: int, t: float, values: list[float], n: int, key: bytes | None) -> bytes:
    flags = SAMPLE_VALID | (SAMPLE_AUTH if key is not None else 0)
    body = HEADER.pack(b"MTRS", 1, flags, n, 0, seq & 0xFFFFFFFF, t)
    return seal(body + struct.pack(f"<{3 * n}d", *values), key)


def command_mask(data: bytes, n: int, key: bytes | None) -> tuple[int, int] | None:
    """(field mask, sequence) of an intact command, None for anything else."""
    if len(data) < HEADER.size + CRC.size:
        return None
    (crc,) = CRC.unpack_from(data, len(data) - CRC.size)
    if zlib.crc32(data[: -CRC.size]) != crc:
        return None
    magic, version, mask, n_dof, _reserved, seq, _t = HEADER.unpack_from(data)
    if magic != b"MTRC" or version not in (1, 2) or n_dof != n:
        return None
    fields = bin(mask & COMMAND_FIELDS).count("1")
    end = HEADER.size + 8 * n * fields
    tagged = bool(mask & COMMAND_AUTH)
    if len(data) != end + (TAG if tagged else 0) + CRC.size or tagged != (key is not None):
        return None
    if key is not None and not hmac.compare_digest(
        hmac.digest(key, data[:end], "sha256"), data[end : end + TAG]
    ):
        return None
    return mask & COMMAND_FIELDS, seq


class Robot:
    def __init__(self, game: tuple[str, int], n: int, rate_hz: float, key: bytes | None) -> None:
        self.game = game
        self.n = n
        self.dt = 1.0 / rate_hz
        self.key = key
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.rx_kernel = self._try(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        self.tx_kernel = self._try(
            socket.SOL_SOCKET,
            SO_TIMESTAMPING,
            SOF_TX_SOFTWARE | SOF_SOFTWARE | SOF_OPT_ID | SOF_OPT_TSONLY,
        )
        self.sent: list[list] = []  # [send time, seq, kind]; kernel stamps fill in later
        self.commands: list[list] = []  # [arrival, mask, seq]
        self.bad_commands = 0
        self.seq = 0
        self.t0 = time.monotonic()
        self.history: list[bytes] = []  # its own datagrams, for a replay
        self.last: bytes | None = None

    def _try(self, level: int, name: int, value: int) -> bool:
        try:
            self.sock.setsockopt(level, name, value)
            return True
        except OSError:
            return False

    # --- sending -------------------------------------------------------------
    def send(self, packet: bytes, seq: int, kind: str) -> None:
        before = time.time()
        try:
            self.sock.sendto(packet, self.game)
        except OSError:
            return  # the game is not there (yet or any more)
        self.sent.append([before, seq, kind])

    def new_sample(self, kind: str = "new", t_shift: float = 0.0) -> None:
        self.seq += 1
        t = time.monotonic() - self.t0
        x = [0.01 * math.sin(2 * math.pi * 0.5 * t)] * self.n
        packet = sample_packet(self.seq, t + t_shift, x + [0.0] * (2 * self.n), self.n, self.key)
        self.last = packet
        self.history.append(packet)
        del self.history[:-400]
        self.send(packet, self.seq, kind)

    def restart(self) -> None:
        self.seq = 0
        self.t0 = time.monotonic()

    # --- receiving -------------------------------------------------------------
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
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(raw) >= 16:
                    sec, nsec = TIMESPEC.unpack_from(raw)
                    at = sec + nsec * 1e-9
            got = command_mask(data, self.n, self.key)
            if got is None:
                self.bad_commands += 1
            else:
                self.commands.append([at, got[0], got[1]])
        if self.tx_kernel:
            self._drain_tx()

    def _drain_tx(self) -> None:
        while True:
            try:
                _data, anc, _flags, _addr = self.sock.recvmsg(64, 512, MSG_ERRQUEUE)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.tx_kernel = False
                return
            stamp = ident = None
            for level, kind, raw in anc:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPING and len(raw) >= 16:
                    sec, nsec = TIMESPEC.unpack_from(raw)
                    stamp = sec + nsec * 1e-9
                elif (
                    level == socket.IPPROTO_IP
                    and kind == IP_RECVERR
                    and len(raw) >= EXTENDED_ERR.size
                ):
                    ident = EXTENDED_ERR.unpack_from(raw)[6]
            if stamp is not None and ident is not None and ident < len(self.sent):
                self.sent[ident][0] = stamp  # the time the datagram left, by the kernel
                self.sent[ident].append("k")

    # --- the plan ------------------------------------------------------------------
    def run(self, plan: list[tuple[str, float]]) -> list[list]:
        phases = []
        next_tick = time.monotonic()
        for kind, seconds in plan:
            start_wall = time.time()
            end = time.monotonic() + seconds
            if kind == "restart":
                self.restart()
            if kind == "replay" and self.history:
                old = self.history[-REPLAY_BURST - 40 : -40] or self.history[:REPLAY_BURST]
                for packet in old:
                    seq = HEADER.unpack_from(packet)[5]
                    self.send(packet, seq, "replay")
            while True:
                now = time.monotonic()
                if now >= end:
                    break
                wait = max(0.0, min(next_tick, end) - now)
                ready, _, _ = select.select([self.sock], [], [], wait)
                if ready:
                    self.drain()
                now = time.monotonic()
                if now < next_tick:
                    continue
                next_tick += self.dt
                if next_tick < now:
                    next_tick = now + self.dt
                if kind in ("stream", "restart"):
                    self.new_sample()
                elif kind == "backward":
                    self.new_sample("backward", t_shift=-1.0)
                elif kind == "freeze" and self.last is not None:
                    self.send(self.last, self.seq, "repeat")
            phases.append([kind, start_wall, time.time()])
        end = time.monotonic() + 0.05
        while time.monotonic() < end:  # the last stamps and commands in flight
            select.select([self.sock], [], [], 0.005)
            self.drain()
        return phases


def parse_plan(text: str) -> list[tuple[str, float]]:
    kinds = ("stream", "silent", "freeze", "replay", "restart", "backward")
    plan = []
    for part in text.split(","):
        kind, _, seconds = part.partition(":")
        if kind not in kinds:
            raise SystemExit(f"wire_robot: unknown phase {kind!r}; phases: {', '.join(kinds)}")
        plan.append((kind, float(seconds)))
    return plan


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--game", required=True, help="HOST:PORT of the game's UDP device")
    p.add_argument("--dof", type=int, default=2)
    p.add_argument("--rate", type=float, required=True, help="sample rate, Hz")
    p.add_argument("--plan", required=True)
    p.add_argument("--log", required=True)
    p.add_argument("--key", default=None, help="key file (hexadecimal), both directions")
    args = p.parse_args(argv)
    host, _, port = args.game.rpartition(":")
    key = read_key(args.key) if args.key else None
    robot = Robot((host, int(port)), args.dof, args.rate, key)
    print(f"robot on port {robot.sock.getsockname()[1]}", flush=True)
    phases = robot.run(parse_plan(args.plan))
    log = {
        "rate_hz": args.rate,
        "samples": robot.sent,
        "commands": robot.commands,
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
