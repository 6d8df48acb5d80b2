"""UDP backend for a real robot (packet format: docs/protocols.md).

A device thread owns the socket. It keeps the latest ``queue`` samples
(for :meth:`UDPDevice.read`) and a bounded backlog of every accepted sample
(for :meth:`UDPDevice.read_batch`: every sample once, in order),
counts malformed, repeated, out-of-order and backward packets (never raising
on them), and sends one command per period at the device rate: the next
queued one, or the latest again as a heartbeat when the game sent nothing
new. The game thread only swaps references and appends to bounded deques
(``read`` pops the next sample, ``command`` queues the next command), so it
never blocks on I/O.

The socket is bound in :meth:`UDPDevice.open` only, to 127.0.0.1 unless a
host is given; a host that is not loopback needs ``robot=`` or a ``key``
(else the constructor refuses it).

Sample age on the wire: every sample is stamped with its receive time
(``Sample.rx``, :func:`devices.base.receive_clock`), from the kernel's
receive time stamp where the socket has one (``SO_TIMESTAMPNS``), so a
device thread that woke late does not make a sample look younger than it
is. As the last step before it sends a command with force, position or
stiffness (both datagrams already encoded) the thread checks the age of the
robot's newest valid sample against :attr:`UDPDevice.wire_limit_s` (3
control periods less half a period); past it, the safe command goes
instead (counter ``age_safe``), as it does for a command the game issued
before it had read any sample. And when that age passes while the last
command sent carried force, it sends the safe command at once, not at the
next send slot (counter ``age_stops``), whether or not the game thread has
noticed. So no command with force reaches the robot more than 3 control
periods after the robot's last sample, however late the game thread runs
(docs/protocols.md has the figures measured at a robot's socket). A new
command from the game wakes the thread, which sends it at once.

The thread's check-to-send window also needs the GIL: while a device is
open the interpreter's thread switch interval is at most
:data:`SWITCH_PERIODS` control periods (:class:`_SwitchInterval`), so a game
thread that computes for long stretches cannot keep the device thread
waiting past the wire limit's margin (CPython's default is 5 ms).

Version 2's pose form carries k tools (``n_dof = 6·k``, or ``7·k`` with a
grasp DOF per tool: :func:`pose_tools`, :func:`pose_grasp`), each tool's
position block as x, y, z and a unit quaternion (and the grasp in [0, 1]);
commands answer a robot in the form of its samples (ring-wire's two tools:
14 DOF, a wrench per tool).

Peer pinning: samples are accepted from one address and port only, the
robot's: ``robot=(host, port)`` when given, else the sender of the first
well-formed sample after :meth:`UDPDevice.open` (logged, and reported once
as the event ``peer_pinned``). Datagrams from anyone else are counted
(``foreign``) and dropped before they are decoded, so a spoofed packet
cannot redirect commands and a flood from another port cannot displace the
robot's samples. Commands go to the pinned peer only.

Authentication: with a ``key`` (a shared secret, :func:`load_key`) every
packet in both directions carries an HMAC-SHA256 tag; a packet without a
valid tag is malformed (``unauthenticated``, ``tag``), so a packet spoofed
from the robot's own address is refused.

Which samples are new (:class:`SampleOrder`): a sample is accepted when its
sequence number is newer than the last accepted one and its time later.
An identical sequence number is never new (``duplicates``: a robot that
freezes its datagram gets no fresh sample, hence the safe command, and keeps
getting it), an older one is ``out_of_order``, a newer one with a time not
later than the last is ``backward_time`` (time only moves forward), one whose
time runs ahead of the last accepted by more than twice the wall time since
plus two control periods is malformed (``timestamp_jump``: a burst of datagrams
spans far more robot time than receive time), and a datagram the device
accepted before (the same sequence number and checksum among the last
:data:`SEEN_MAX`) is a ``duplicates`` however its number compares, so even a
replay of a robot's previous run after it restarted is never new. A robot that
restarted (sequence numbers counting again from below
:data:`RESTART_SEQ_MAX`) or whose clock stepped forward is followed only
after :data:`RESTART_RUN` such packets in a row that look like a live robot:
each one's sequence number 1 to :data:`RESTART_MAX_STEP` after the last, its
time later, and the robot's time over the run advancing no more than twice
the receive time (plus two control periods), so a burst of replayed datagrams
never passes. Its time is then mapped to continue the session's by the
receive time elapsed since the last accepted sample (counter ``resyncs``,
event ``robot_restart``): nothing is invented.
"""

from __future__ import annotations

import collections
import errno
import hmac
import ipaddress
import logging
import math
import os
import select
import socket
import stat
import struct
import sys
import threading
import time
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from devices.base import (
    ROTATIONAL,
    TRANSLATIONAL,
    Command,
    DeviceProfile,
    DeviceStatus,
    Sample,
    immutable,
    pose_from_wire,
    pose_to_wire,
)
from devices.safety import FRESH_PERIODS, safe_command

VERSION = 2  # the newest protocol version; every version in VERSIONS is accepted
VERSIONS = (1, 2)
SAMPLE_MAGIC = b"MTRS"
COMMAND_MAGIC = b"MTRC"
MAX_DOF = 32
MAX_EMG = 64
# magic, version, flags, n_dof, n_emg|reserved, sequence, timestamp
HEADER = struct.Struct("<4sBBBBId")
CRC = struct.Struct("<I")
SAMPLE_VALID = 0x01
# version 2: the DOF are k 6-DOF tool poses (devices.base pose convention); each
# tool's position block goes out as 7 values x, y, z, qw, qx, qy, qz (unit quaternion)
SAMPLE_POSE = 0x02
COMMAND_POSE = 0x10
#: sample flags bit 2 / command field-mask bit 5: an HMAC-SHA256 tag follows the values
SAMPLE_AUTH = 0x04
COMMAND_AUTH = 0x20
#: sample flags bit 3 / command field-mask bit 6 (version 2, with the pose flag only):
#: every tool has a grasp DOF after its pose, ``[x, y, z, rx, ry, rz, grasp]``
SAMPLE_GRASP = 0x08
COMMAND_GRASP = 0x40
TAG_SIZE = 32
POSE_DOF = 6  # DOF of a tool without a grasp DOF
GRASP_DOF = 7  # DOF of a tool with one
# a finite grasp reading this far outside [0, 1] is a sender bug; closer, it is clipped
GRASP_TOL = 1e-3
FIELD_BITS = (("force", 0x01), ("position", 0x02), ("damping", 0x04), ("stiffness", 0x08))
# the largest datagram: 3 blocks of 32 DOF, a quaternion's extra value for each of at
# most 5 tools, EMG, the tag and the CRC
MAX_PACKET = HEADER.size + 8 * (3 * MAX_DOF + 5 + MAX_EMG) + TAG_SIZE + CRC.size
# a pose quaternion further than this from unit norm is a sender bug, not rounding
QUAT_NORM_TOL = 1e-3
#: a restart (or a clock step) is followed after this many consistent packets in a row
RESTART_RUN = 8
#: a restarted robot numbers its packets from below this
RESTART_SEQ_MAX = 1024
#: within a restart run, each sequence number is 1 to this many after the last
RESTART_MAX_STEP = 16
# a sample may run ahead of the last one by twice the receive time since, plus this
# many control periods (at least T_JUMP_SLACK_MIN_S): a robot's own jitter, not a burst
T_JUMP_SLACK_PERIODS = 2.0
T_JUMP_SLACK_MIN_S = 0.004
#: packets remembered (sequence number and checksum) so that a replay is never new
SEEN_MAX = 4096
#: the device thread's age limit is FRESH_PERIODS control periods less this many (time
#: for the thread to wake and the safe command to reach the robot within 3 periods)
WIRE_MARGIN_PERIODS = 0.5
#: read() passes over a queued sample this many control periods old for a newer one
LATE_SAMPLE_PERIODS = 2.0
#: while a device is open the interpreter's thread switch interval is at most this many
#: control periods: how long a busy game thread can hold the device thread off the GIL
#: between its age check and the send (CPython's default is 5 ms, 2.4 periods at 480 Hz)
SWITCH_PERIODS = 0.2
#: the realtime−monotonic offset for the kernel's receive stamps is measured again after
#: this long, s, in up to OFFSET_TRIES tries for a bracket of OFFSET_BRACKET_S or less
OFFSET_REFRESH_S = 0.05  # an NTP slew (at most 500 ppm) moves the offset by 25 µs in it
OFFSET_TRIES = 5
OFFSET_BRACKET_S = 20e-6
#: a spell of backward or repeated packets ends after this long without one, s
SPELL_QUIET_S = 1.0
#: a key file holds at least this many bytes of secret (as hexadecimal text)
KEY_MIN_BYTES = 16
KEY_FILE_MAX = 4096
# the kernel's receive time stamp of a datagram (Linux; CLOCK_REALTIME)
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35 if sys.platform.startswith("linux") else None)
TIMESPEC = struct.Struct("@ll")

log = logging.getLogger(__name__)


def load_key(path: str | os.PathLike[str]) -> bytes:
    """The shared secret of a key file: hexadecimal text (whitespace ignored).

    Raises:
        ValueError: one line naming the problem: not a regular file, larger
            than 4 KiB, readable or writable by group or others (POSIX; fix
            with ``chmod 600``), not hexadecimal, or shorter than
            :data:`KEY_MIN_BYTES` bytes (32 hex digits).
    """
    p = Path(path)
    try:
        info = p.stat()
    except OSError as exc:
        raise ValueError(f"key file {p.name!r} cannot be read: {exc.strerror or exc}") from None
    if not stat.S_ISREG(info.st_mode):
        raise ValueError(f"key file {p.name!r} is not a regular file")
    if info.st_size > KEY_FILE_MAX:
        raise ValueError(f"key file {p.name!r} is larger than {KEY_FILE_MAX} bytes")
    if os.name == "posix" and info.st_mode & 0o077:
        raise ValueError(f"key file {p.name!r} is open to group or others (chmod 600 it)")
    try:
        with open(p, "rb") as f:
            raw = f.read(KEY_FILE_MAX + 1)
    except OSError as exc:
        raise ValueError(f"key file {p.name!r} cannot be read: {exc.strerror or exc}") from None
    text = b"".join(raw.split())
    try:
        key = bytes.fromhex(text.decode("ascii"))
    except (UnicodeDecodeError, ValueError):
        raise ValueError(f"key file {p.name!r} must hold the key as hexadecimal text") from None
    if len(key) < KEY_MIN_BYTES:
        raise ValueError(
            f"key file {p.name!r} holds {len(key)} bytes; at least {KEY_MIN_BYTES} are needed "
            f"({2 * KEY_MIN_BYTES} hex digits)"
        )
    return key


def _check_key(key: bytes | None) -> bytes | None:
    if key is None:
        return None
    if not isinstance(key, bytes) or len(key) < KEY_MIN_BYTES:
        raise ValueError(f"a key needs at least {KEY_MIN_BYTES} bytes")
    return key


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and the addresses 127.0.0.0/8 (a name that merely
    resolves to loopback is not taken for one)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.IPv4Address(host).is_loopback
    except ValueError:
        return False


def check_host(host: str, what: str = "host") -> str:
    """Validate an IPv4 address or host name; returns it unchanged.

    Raises:
        ValueError: for an invalid dotted address (``256.1.1.1``), an empty
            name or one that is not a valid host name (RFC 1123 labels).
    """
    if not isinstance(host, str) or not host:
        raise ValueError(f"{what} must not be empty")
    if all(c.isdigit() or c == "." for c in host):
        try:
            ipaddress.IPv4Address(host)
        except ValueError:
            raise ValueError(f"{what} {host!r} is not a valid IPv4 address") from None
        return host
    labels = host.rstrip(".").split(".")
    ok = len(host) <= 253 and all(
        0 < len(label) <= 63
        and label[0] != "-"
        and label[-1] != "-"
        and all(c.isascii() and (c.isalnum() or c == "-") for c in label)
        for label in labels
    )
    if not ok:
        raise ValueError(f"{what} {host!r} is not a valid IPv4 address or host name")
    return host


class PacketError(ValueError):
    """A packet that does not follow the protocol; ``reason`` is a short counter key."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


@dataclass(frozen=True)
class SamplePacket:
    """A decoded sample. With ``pose``, ``position`` is per tool x, y, z, rotation
    vector (converted from the wire's quaternion) and, with ``grasp``, the jaw
    closure in [0, 1]; ``velocity`` the twist (and the grasp rate) and ``force``
    the wrench (and the grasp force), devices.base pose convention. ``tools``:
    how many tools (0 without the pose flag)."""

    seq: int
    t: float
    position: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    emg: np.ndarray | None
    valid: bool
    version: int = 1
    pose: bool = False
    tools: int = 0
    grasp: bool = False


def _check_crc(data: bytes) -> None:
    if len(data) < HEADER.size + CRC.size:
        raise PacketError("short", f"{len(data)} bytes")
    (crc,) = CRC.unpack_from(data, len(data) - CRC.size)
    if zlib.crc32(data[: -CRC.size]) != crc:
        raise PacketError("crc")


def _tag(key: bytes, body: bytes) -> bytes:
    """HMAC-SHA256 of the header and values (every byte before the tag)."""
    return hmac.digest(key, body, "sha256")


def _check_tag(data: bytes, end: int, tagged: bool, key: bytes | None) -> None:
    """Check the tag at ``data[end : end + 32]`` (``end``: the byte after the values)."""
    if key is None:
        if tagged:
            raise PacketError("unexpected_tag", "an authenticated packet, but no key is set")
        return
    if not tagged:
        raise PacketError("unauthenticated")
    if not hmac.compare_digest(_tag(key, data[:end]), data[end : end + TAG_SIZE]):
        raise PacketError("tag")


def _seal(body: bytes, key: bytes | None) -> bytes:
    """``body`` (header and values) with its tag (when keyed) and CRC32 appended."""
    if key is not None:
        body += _tag(key, body)
    return body + CRC.pack(zlib.crc32(body))


def _header(data: bytes, magic: bytes) -> tuple[int, int, int, int, int, float]:
    """Check CRC, magic and version; return (version, flags, n_dof, n_emg/reserved, seq, t)."""
    _check_crc(data)
    got, version, flags, n, n_extra, seq, t = HEADER.unpack_from(data, 0)
    if got != magic:
        raise PacketError("magic", repr(got))
    if version not in VERSIONS:
        raise PacketError("version", str(version))
    return version, flags, n, n_extra, seq, t


def pose_tools(n_dof: int, grasp: bool = False) -> int:
    """How many tools ``n_dof`` DOF are in the pose form: ``n_dof = 6·k`` (``7·k``
    with a grasp DOF per tool) gives k; 0 when ``n_dof`` is no such multiple."""
    per = GRASP_DOF if grasp else POSE_DOF
    return n_dof // per if n_dof >= per and n_dof % per == 0 else 0


def pose_grasp(n_dof: int) -> bool:
    """Whether ``n_dof`` DOF in the pose form have a grasp DOF per tool (``7·k``).

    Within :data:`MAX_DOF` the multiples of 6 and of 7 are disjoint, so ``n_dof``
    decides the form. Raises ValueError when it is neither.
    """
    if 1 <= n_dof <= MAX_DOF and pose_tools(n_dof):
        return False
    if 1 <= n_dof <= MAX_DOF and pose_tools(n_dof, grasp=True):
        return True
    raise ValueError(
        f"a pose needs {POSE_DOF} DOF per tool ({GRASP_DOF} with a grasp DOF), got {n_dof}"
    )


def pose_fits(profile: DeviceProfile) -> bool:
    """Whether the pose form fits ``profile``: its ``n_dof`` is 6·k or 7·k and, when
    it declares ``dof_kinds``, each tool's first three DOF are translational and
    the next three rotational (where the rotation vectors land)."""
    try:
        grasp = pose_grasp(int(profile.n_dof))
    except ValueError:
        return False
    kinds = profile.dof_kinds
    if not kinds:
        return True
    per = GRASP_DOF if grasp else POSE_DOF
    tool = (TRANSLATIONAL,) * 3 + (ROTATIONAL,) * 3
    return all(tuple(kinds[o : o + 6]) == tool for o in range(0, len(kinds), per))


def _check_version(version: int, pose: bool, n: int) -> bool:
    """Check a packet form; returns whether it has a grasp DOF per tool."""
    if version not in VERSIONS:
        raise ValueError(f"protocol version must be one of {VERSIONS}, got {version}")
    if not pose:
        return False
    if version < 2:
        raise ValueError(f"a pose needs protocol version 2 and {POSE_DOF} DOF per tool")
    return pose_grasp(n)


def _check_grasp(g: float) -> float:
    """A grasp reading clipped into [0, 1]; PacketError beyond :data:`GRASP_TOL`."""
    if not math.isfinite(g):
        return g  # non-finite: an invalid sample, not a bad packet
    if not -GRASP_TOL <= g <= 1.0 + GRASP_TOL:
        raise PacketError("grasp", f"{g:.6g} outside [0, 1]")
    return min(max(g, 0.0), 1.0)


def _wire_quat(values: np.ndarray) -> np.ndarray:
    """The 7 wire values of a pose as 6 (x, y, z, rotation vector); PacketError if bad."""
    q = values[3:].tolist()
    norm = math.hypot(*q)  # no overflow: a huge finite quaternion is a bad one
    if not math.isfinite(norm):
        return np.full(6, np.nan)  # non-finite values: an invalid sample, not a bad packet
    if abs(norm - 1.0) > QUAT_NORM_TOL:
        raise PacketError("quaternion", f"norm {norm:.6g}")
    return pose_from_wire(values)


def _from_wire(values: np.ndarray, grasp: bool) -> list[float]:
    """A pose block off the wire (per tool 7 values, 8 with a grasp) as the DOF values
    (per tool 6, or 7: x, y, z, rotation vector, grasp); PacketError if bad."""
    per = GRASP_DOF + 1 if grasp else POSE_DOF + 1
    out: list[float] = []
    for o in range(0, values.size, per):
        out += _wire_quat(values[o : o + 7]).tolist()
        if grasp:
            out.append(_check_grasp(float(values[o + 7])))
    return out


def _to_wire(values: np.ndarray, grasp: bool) -> np.ndarray:
    """The DOF values of a pose form (per tool 6, or 7 with a grasp) as the wire's
    pose block (per tool x, y, z, qw, qx, qy, qz, and the grasp).

    Raises ValueError for a non-finite pose or a grasp outside [0, 1].
    """
    per = GRASP_DOF if grasp else POSE_DOF
    parts = []
    for o in range(0, values.size, per):
        parts.append(pose_to_wire(values[o : o + 6]))
        if grasp:
            g = float(values[o + 6])
            if not 0.0 <= g <= 1.0:
                raise ValueError(f"a grasp is in [0, 1], got {g!r}")
            parts.append(np.array([g]))
    return np.concatenate(parts)


def encode_sample(
    seq: int,
    t: float,
    position: object,
    velocity: object,
    force: object,
    emg: object | None = None,
    valid: bool = True,
    version: int = 1,
    pose: bool = False,
    key: bytes | None = None,
) -> bytes:
    """Pack one robot sample (robot → game). Arrays go out as little-endian float64.

    ``pose=True`` (version 2, k tools: ``6·k`` DOF, or ``7·k`` with a grasp
    DOF per tool): per tool ``position`` is x, y, z (m) and a rotation vector
    (rad), sent as x, y, z and a unit quaternion (w, x, y, z), then the grasp
    (0..1; ValueError outside); ``velocity`` the twist (m/s, rad/s) and the
    grasp rate (1/s); ``force`` the wrench (N, N·m) and the grasp force.
    ``key``: sign it (flag bit 2 and an HMAC-SHA256 tag before the CRC).
    """
    pos = np.asarray(position, dtype=np.float64).reshape(-1)
    n = pos.size
    vel = np.asarray(velocity, dtype=np.float64).reshape(-1)
    frc = np.asarray(force, dtype=np.float64).reshape(-1)
    em = np.zeros(0) if emg is None else np.asarray(emg, dtype=np.float64).reshape(-1)
    if not 1 <= n <= MAX_DOF or vel.size != n or frc.size != n or em.size > MAX_EMG:
        raise ValueError("bad sample shape for the UDP protocol")
    grasp = _check_version(version, pose, n)
    key = _check_key(key)
    flags = (SAMPLE_VALID if valid else 0) | (SAMPLE_POSE if pose else 0)
    flags |= (SAMPLE_GRASP if grasp else 0) | (SAMPLE_AUTH if key is not None else 0)
    if pose:
        k = pose_tools(n, grasp)
        width = k * (GRASP_DOF + 1 if grasp else POSE_DOF + 1)
        pos = _to_wire(pos, grasp) if np.isfinite(pos).all() else np.full(width, np.nan)
    body = HEADER.pack(SAMPLE_MAGIC, version, flags, n, em.size, seq & 0xFFFFFFFF, float(t))
    values = np.concatenate([pos, vel, frc, em]).astype("<f8").tobytes()
    return _seal(body + values, key)


def decode_sample(data: bytes, n_dof: int | None = None, key: bytes | None = None) -> SamplePacket:
    """Unpack a robot sample; raises :class:`PacketError` for anything malformed.

    With ``key`` the packet must carry a valid tag (``unauthenticated``,
    ``tag``); without one a tagged packet is refused (``unexpected_tag``).
    The arrays are read-only views of the packet's immutable bytes.
    """
    if type(data) is not bytes:
        data = bytes(data)  # the arrays are views of it: it must be immutable
    version, flags, n, n_emg, seq, t = _header(data, SAMPLE_MAGIC)
    if not math.isfinite(t):
        raise PacketError("timestamp", repr(t))
    if not 1 <= n <= MAX_DOF or n_emg > MAX_EMG or (n_dof is not None and n != n_dof):
        raise PacketError("n_dof", f"n_dof={n} n_emg={n_emg}")
    known = SAMPLE_VALID | SAMPLE_AUTH | (SAMPLE_POSE | SAMPLE_GRASP if version >= 2 else 0)
    if flags & ~known or (flags & SAMPLE_GRASP and not flags & SAMPLE_POSE):
        raise PacketError("flags", f"{flags:#x} in version {version}")
    pose = bool(flags & SAMPLE_POSE)
    grasp = bool(flags & SAMPLE_GRASP)
    tools = pose_tools(n, grasp) if pose else 0
    if pose and not tools:
        per = f"{GRASP_DOF} DOF per tool (with grasp)" if grasp else f"{POSE_DOF} DOF per tool"
        raise PacketError("n_dof", f"a pose sample has {per}, got {n}")
    tagged = bool(flags & SAMPLE_AUTH)
    n_pos = n + tools
    count = n_pos + 2 * n + n_emg
    end = HEADER.size + 8 * count
    if len(data) != end + (TAG_SIZE if tagged else 0) + CRC.size:
        raise PacketError("size", f"{len(data)} bytes for n_dof={n} n_emg={n_emg}")
    _check_tag(data, end, tagged, key)
    vals = np.frombuffer(data, dtype="<f8", count=count, offset=HEADER.size)
    position = immutable(_from_wire(vals[:n_pos], grasp)) if pose else vals[:n]
    return SamplePacket(
        seq=seq,
        t=t,
        position=position,
        velocity=vals[n_pos : n_pos + n],
        force=vals[n_pos + n : n_pos + 2 * n],
        emg=vals[n_pos + 2 * n :] if n_emg else None,
        valid=bool(flags & SAMPLE_VALID),
        version=version,
        pose=pose,
        tools=tools,
        grasp=grasp,
    )


def encode_command(
    seq: int,
    t: float,
    cmd: Command,
    n_dof: int,
    version: int = 1,
    pose: bool = False,
    key: bytes | None = None,
) -> bytes:
    """Pack one command (game → robot). No field set means the safe command.

    ``pose=True`` (version 2, ``6·k`` DOF, or ``7·k`` with a grasp DOF per
    tool, mask bit 6): per tool the position target is a pose (x, y, z,
    rotation vector) sent as x, y, z and a unit quaternion, then the grasp
    target (0..1); force is a wrench per tool (and a grasp force).
    ``key``: sign it (mask bit 5 and an HMAC-SHA256 tag before the CRC).
    """
    grasp = _check_version(version, pose, n_dof)
    key = _check_key(key)
    fields = (COMMAND_POSE if pose else 0) | (COMMAND_GRASP if grasp else 0)
    fields |= COMMAND_AUTH if key is not None else 0
    parts = []
    for name, bit in FIELD_BITS:
        v = getattr(cmd, name)
        if v is not None:
            if v.size != n_dof:
                raise ValueError(f"command {name} needs {n_dof} values")
            fields |= bit
            if pose and name == "position":
                # ValueError for a non-finite pose or a grasp outside [0, 1]: the caller
                # sends the safe command
                v = _to_wire(np.asarray(v, dtype=np.float64), grasp)
            parts.append(np.asarray(v, dtype="<f8").tobytes())
    body = HEADER.pack(COMMAND_MAGIC, version, fields, n_dof, 0, seq & 0xFFFFFFFF, float(t))
    return _seal(body + b"".join(parts), key)


def decode_command(data: bytes, key: bytes | None = None) -> tuple[int, float, Command]:
    """Unpack a command packet (the robot side; used by tests and fake robots).

    A version-2 pose command's position target comes back as 6 values (x, y, z,
    rotation vector); :func:`decode_command_info` also says which version and form.
    ``key``: as for :func:`decode_sample`.
    """
    seq, t, cmd, _version, _pose = decode_command_info(data, key)
    return seq, t, cmd


def decode_command_info(
    data: bytes, key: bytes | None = None
) -> tuple[int, float, Command, int, bool]:
    """:func:`decode_command` plus the packet's protocol version and pose flag."""
    if type(data) is not bytes:
        data = bytes(data)
    version, fields, n, _reserved, seq, t = _header(data, COMMAND_MAGIC)
    known = 0x0F | COMMAND_AUTH | (COMMAND_POSE | COMMAND_GRASP if version >= 2 else 0)
    if not 1 <= n <= MAX_DOF or fields & ~known:
        raise PacketError("n_dof", f"n_dof={n} fields={fields:#x}")
    pose = bool(fields & COMMAND_POSE)
    grasp = bool(fields & COMMAND_GRASP)
    if grasp and not pose:
        raise PacketError("flags", f"{fields:#x}: a grasp DOF needs the pose flag")
    tools = pose_tools(n, grasp) if pose else 0
    if pose and not tools:
        per = GRASP_DOF if grasp else POSE_DOF
        raise PacketError("n_dof", f"a pose command has {per} DOF per tool, got {n}")
    tagged = bool(fields & COMMAND_AUTH)
    present = [name for name, bit in FIELD_BITS if fields & bit]
    widths = [n + tools if name == "position" else n for name in present]
    end = HEADER.size + 8 * sum(widths)
    if len(data) != end + (TAG_SIZE if tagged else 0) + CRC.size:
        raise PacketError("size", f"{len(data)} bytes")
    _check_tag(data, end, tagged, key)
    out = {}
    offset = HEADER.size
    for name, width in zip(present, widths, strict=True):
        arr = np.frombuffer(data, dtype="<f8", count=width, offset=offset)
        if width != n:
            arr = immutable(_from_wire(arr, grasp))
        out[name] = arr
        offset += 8 * width
    return seq, t, Command(**out), version, pose


def _scaled(cmd: Command, scale: float) -> Command:
    """``cmd`` with force and stiffness multiplied by ``scale`` (0..1)."""
    if cmd.force is None and cmd.stiffness is None:
        return cmd
    return Command(
        force=None if cmd.force is None else cmd.force * scale,
        position=cmd.position,
        damping=cmd.damping,
        stiffness=None if cmd.stiffness is None else cmd.stiffness * scale,
    )


def seq_newer(seq: int, last: int) -> bool:
    """Serial-number order (RFC 1982 style) on 32 bits: is ``seq`` after ``last``?"""
    diff = (seq - last) & 0xFFFFFFFF
    return 0 < diff < 0x80000000


class _Spells:
    """Runs of one kind of rejected packet (``kind``): one event when a spell starts
    and one (``kind + "_end"``, with ``count``) after :data:`SPELL_QUIET_S` without one."""

    def __init__(self, kind: str, events: collections.deque) -> None:
        self.kind = kind
        self.events = events
        self.spell: list[float] | None = None  # [count, first rx, last rx]

    def hit(self, rx: float, data: dict[str, Any]) -> None:
        spell = self.spell
        if spell is None:
            self.spell = [1, rx, rx]
            self.events.append((self.kind, data))
        else:
            spell[0] += 1
            spell[2] = rx

    def check(self, now: float) -> None:
        spell = self.spell
        if spell is not None and now - spell[2] >= SPELL_QUIET_S:
            self.spell = None
            data = {"count": int(spell[0]), "since_s": spell[2] - spell[1]}
            self.events.append((self.kind + "_end", data))


class SampleOrder:
    """Which of a robot's samples are new, and their session time (module docstring).

    Args:
        counters: where to count rejections (``duplicates``, ``out_of_order``,
            ``backward_time``, ``malformed``, ``resyncs``); the keys must exist.
        reasons: malformed reasons (``timestamp_jump``) by name.
        events: a deque for ``robot_restart``, ``time_backward`` (and ``_end``)
            and ``sample_repeated`` (and ``_end``) events.
        control_period_s: the game's control period, s (the pacing slack of a
            sample, and of a restart run, is two of them).

    :meth:`admit` takes a packet's sequence number, the robot's timestamp, the
    receive time (s, any monotonic clock) and the packet's checksum, and returns
    the sample's time (the robot's, plus a fixed offset after a restart or a
    clock step), or None when the sample is not new. Pure bookkeeping: no I/O,
    no clock.
    """

    def __init__(
        self,
        counters: dict[str, int],
        reasons: dict[str, int],
        events: collections.deque,
        control_period_s: float,
    ) -> None:
        self.counters = counters
        self.reasons = reasons
        self.events = events
        self.slack_s = max(T_JUMP_SLACK_PERIODS * control_period_s, T_JUMP_SLACK_MIN_S)
        self.seen: set[tuple[int, int]] = set()  # (seq, checksum) of accepted packets
        self.seen_order: collections.deque[tuple[int, int]] = collections.deque()
        self.last_seq: int | None = None
        self.last_t = -math.inf  # session time of the last accepted sample, s
        self.last_rx = -math.inf
        self.offset = 0.0  # session time = robot time + offset
        self.run: list[tuple[int, float, float]] = []  # (seq, robot t, rx) of a re-base run
        self.backward = _Spells("time_backward", events)
        self.repeated = _Spells("sample_repeated", events)

    def admit(self, seq: int, t: float, rx: float, check: int = 0) -> float | None:
        last_seq = self.last_seq
        key = (seq, check)
        if last_seq is None:  # the first sample: its time as it is
            self._accept(seq, t, rx, key)
            return t
        mapped = t + self.offset
        if seq == last_seq or key in self.seen:
            verdict = "duplicates"  # a packet accepted before (a frozen robot, a replay)
        elif not seq_newer(seq, last_seq):
            verdict = "out_of_order"
        elif mapped <= self.last_t:
            verdict = "backward_time"
        elif mapped - self.last_t > 2.0 * (rx - self.last_rx) + self.slack_s:
            verdict = "timestamp_jump"
        else:
            self.run.clear()  # the robot's stream goes on: no restart is under way
            self._accept(seq, mapped, rx, key)
            return mapped
        if self._rebase_run(seq, t, rx, verdict):
            # a live robot restarted or stepped its clock: continue our time by the
            # receive time since the last accepted sample (never by a guess)
            gap = rx - self.last_rx
            mapped = self.last_t + gap if gap > 0 else math.nextafter(self.last_t, math.inf)
            self.offset = mapped - t
            self.run.clear()
            self.counters["resyncs"] += 1
            self.events.append(("robot_restart", {"seq": seq, "gap_s": max(gap, 0.0)}))
            self._accept(seq, mapped, rx, key)
            return mapped
        if verdict == "timestamp_jump":
            self.counters["malformed"] += 1
            self.reasons["timestamp_jump"] = self.reasons.get("timestamp_jump", 0) + 1
        else:
            self.counters[verdict] += 1
            if verdict == "backward_time":
                self.backward.hit(rx, {"seq": seq, "by_s": self.last_t - mapped})
            elif verdict == "duplicates":
                self.repeated.hit(rx, {"seq": seq})
        return None

    def check_spells(self, now: float) -> None:
        """End the spells of backward and repeated packets that have been quiet long enough."""
        self.backward.check(now)
        self.repeated.check(now)

    def _accept(self, seq: int, t: float, rx: float, key: tuple[int, int]) -> None:
        self.last_seq = seq
        self.last_t = t
        self.last_rx = rx
        seen = self.seen
        if key not in seen:
            seen.add(key)
            order = self.seen_order
            order.append(key)
            if len(order) > SEEN_MAX:
                seen.discard(order.popleft())

    def _rebase_run(self, seq: int, t: float, rx: float, verdict: str) -> bool:
        """Extend (or start) the run of packets that may be a restart or a clock
        step; True when its last :data:`RESTART_RUN` packets look like a live robot."""
        run = self.run
        if run:
            pseq, pt, _ = run[-1]
            step = (seq - pseq) & 0xFFFFFFFF
            if 1 <= step <= RESTART_MAX_STEP and t > pt:
                run.append((seq, t, rx))
                if len(run) > RESTART_RUN:
                    del run[0]
                if len(run) < RESTART_RUN:
                    return False
                t_span = run[-1][1] - run[0][1]
                rx_span = run[-1][2] - run[0][2]
                # a burst of old datagrams spans far more robot time than receive time
                return rx_span > 0.0 and t_span <= 2.0 * rx_span + self.slack_s
        # a restart numbers again from a low value (older than the last); a clock step
        # keeps the numbering and jumps ahead; a newer packet with an older time is neither
        if verdict == "timestamp_jump" or (verdict == "out_of_order" and seq < RESTART_SEQ_MAX):
            run[:] = [(seq, t, rx)]
        return False


def _active(cmd: Command) -> bool:
    """A command that asks for something: force, a position target or stiffness."""
    return cmd.force is not None or cmd.position is not None or cmd.stiffness is not None


class _SwitchInterval:
    """The interpreter's thread switch interval, lowered while any UDP device is open.

    CPython hands the GIL to a waiting thread only when the holder blocks or
    after the switch interval (5 ms by default), so a device thread that has
    checked a sample's age could otherwise wait up to 5 ms behind a busy game
    thread before its ``sendto``. The first :meth:`lower` saves the interval,
    each one sets at most its own limit; the last :meth:`restore` puts the saved
    one back unless someone else changed it meanwhile.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._users: dict[int, float] = {}
        self._saved: float | None = None
        self._set: float | None = None

    def lower(self, owner: int, limit_s: float) -> None:
        with self._lock:
            if not self._users:
                self._saved = sys.getswitchinterval()
            self._users[owner] = limit_s
            self._apply()

    def restore(self, owner: int) -> None:
        with self._lock:
            if self._users.pop(owner, None) is None:
                return
            if self._users:
                self._apply()
            elif self._saved is not None and sys.getswitchinterval() == self._set:
                sys.setswitchinterval(self._saved)
                self._saved = self._set = None

    def _apply(self) -> None:
        assert self._saved is not None
        value = min(self._saved, *self._users.values())
        sys.setswitchinterval(value)
        self._set = sys.getswitchinterval()


_SWITCH = _SwitchInterval()


class UDPDevice:
    """A robot that streams samples over UDP and takes commands back.

    Args:
        profile: the robot's hard limits (usually the level's simulated
            device profile, which models this robot); ``n_dof`` must match
            the packets.
        host: local address to bind, loopback by default. Any other address
            needs ``robot`` or ``key`` (ValueError otherwise): on a network,
            "whoever sends first" must not be the robot.
        port: local port; 0 picks a free one (see ``local_address``).
        robot: (host, port) of the robot: samples are accepted only from it
            and commands go to it; default: the sender of the first
            well-formed sample after :meth:`open`, pinned until :meth:`close`
            (module docstring).
        rate_hz: command rate, Hz.
        name: device name.
        queue: samples (and commands) kept in order, 1..1024. 1 keeps only
            the latest. The game runs its ticks in bursts, one burst per
            rendered frame, so with ``queue`` = ticks per frame (the
            registry's default for ``--device udp``) each tick gets the next
            sample in order and each tick's command goes out in its own
            period, at most one frame (``queue`` samples) late; older ones
            are dropped. A passive command (no force, position or stiffness,
            e.g. the safety gate's safe command) skips the queue and goes
            out at the next period.
        version: protocol version of the command packets (1 or 2); None
            answers in the version (and pose form) of the robot's latest sample.
        backlog: samples kept for :meth:`read_batch`, >= 1; when full the
            oldest go first (counter ``dropped``).
        control_hz: the game's control rate, Hz; default ``rate_hz``. It
            sets ``control_period_s``, from which the safety gate's
            sample-age check counts its 3 periods (devices/safety.py), and
            :attr:`wire_limit_s`.
        key: the shared secret (>= 16 bytes, :func:`load_key`): every packet
            both ways carries an HMAC-SHA256 tag, and untagged or badly
            tagged samples are malformed. None: no authentication.

    Game watchdog: when the game has not called :meth:`command` for more
    than ``profile.stale_after_s`` (wall clock; a hung or stalled game loop),
    the thread sends the safe command instead of repeating the last one, so
    the heartbeat never keeps a force alive on the robot for a game that
    stopped (counter ``game_silent``, once per silent spell). When commands
    come back, force and stiffness ramp up from zero over
    ``profile.resume_ramp_s`` (wall clock), as after a stale device. The
    sample-age check on the wire (module docstring) stops force far sooner
    when the robot's samples stop: 3 control periods after the last one.
    """

    def __init__(
        self,
        profile: DeviceProfile,
        host: str = "127.0.0.1",
        port: int = 0,
        robot: tuple[str, int] | None = None,
        rate_hz: float = 500.0,
        name: str = "udp",
        queue: int = 1,
        version: int | None = None,
        backlog: int = 4096,
        control_hz: float | None = None,
        key: bytes | None = None,
    ) -> None:
        if not rate_hz > 0:
            raise ValueError("rate_hz must be > 0")
        if control_hz is not None and not 0 < control_hz < float("inf"):
            raise ValueError("control_hz must be > 0")
        if not 1 <= int(queue) <= 1024:
            raise ValueError("queue must be in [1, 1024]")
        if not 0 <= int(port) <= 65535:
            raise ValueError(f"port {port} out of range")
        if not int(backlog) >= 1:
            raise ValueError("backlog must be >= 1")
        if version is not None and version not in VERSIONS:
            raise ValueError(f"protocol version must be one of {VERSIONS}, got {version}")
        check_host(host)
        if robot is not None:
            check_host(robot[0], "robot host")
            if not 1 <= int(robot[1]) <= 65535:
                raise ValueError(f"robot port {robot[1]} outside [1, 65535]")
        self._key = _check_key(key)
        if robot is None and self._key is None and not is_loopback(host):
            raise ValueError(
                f"binding {host} (not loopback) needs robot=HOST:PORT or key=FILE: "
                "otherwise whoever sends first on the network is taken for the robot"
            )
        #: the command packets' protocol version; None: answer in the robot's (1 until it sends)
        self.version = version
        # the form of the robot's latest accepted sample: commands answer in it
        self.peer_version = 1
        self.peer_pose = False
        self.profile = profile
        #: the pose form fits the profile (:func:`pose_fits`); else a pose sample is
        #: malformed (``layout``)
        self.pose_fits = pose_fits(profile)
        self.name = name
        self.host = host
        self.port = int(port)
        self.robot = robot
        self.rate_hz = float(rate_hz)
        #: the game's control period, s (the safety gate's sample-age unit)
        self.control_period_s = 1.0 / float(rate_hz if control_hz is None else control_hz)
        #: the device thread sends force, position or stiffness only while the robot's
        #: newest valid sample is younger than this, s
        self.wire_limit_s = (FRESH_PERIODS - WIRE_MARGIN_PERIODS) * self.control_period_s
        self._late_s = LATE_SAMPLE_PERIODS * self.control_period_s
        self.counters: dict[str, int] = {
            "packets": 0,
            "accepted": 0,
            "malformed": 0,
            "out_of_order": 0,
            "duplicates": 0,
            "backward_time": 0,
            "resyncs": 0,
            "sent": 0,
            "send_errors": 0,
            "game_silent": 0,
            "age_safe": 0,
            "age_stops": 0,
            "skipped": 0,
            "late_samples": 0,
            "dropped": 0,
            "foreign": 0,
        }
        self.malformed_reasons: dict[str, int] = {}
        self._events: collections.deque[tuple[str, dict]] = collections.deque(maxlen=1024)
        self._sock: socket.socket | None = None
        # command() pokes the thread through this pair, so a new command leaves at once
        self._wake_r: socket.socket | None = None
        self._wake_w: socket.socket | None = None
        self._kernel_stamps = False
        self._offset = 0.0  # realtime − monotonic, s (:meth:`_realtime_offset`)
        self._offset_at = -math.inf
        self._safe = safe_command(profile)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._latest: Sample | None = None
        self.queue = int(queue)
        # filled by the device thread, emptied by read(); deque ops are atomic
        self._queue: collections.deque[Sample] = collections.deque(maxlen=self.queue)
        # every accepted sample for read_batch(), oldest first (a signal window)
        self._backlog: collections.deque[Sample] = collections.deque(maxlen=int(backlog))
        self._batching = False  # read_batch() called: a full backlog now means lost samples
        # the latest command and the receive time of the sample the game had read when it
        # issued it (None: none), swapped as one reference: the heartbeat
        self._cmd: tuple[Command, float | None] = (Command.safe(), None)
        self._cmd_count = 0  # command() calls: the thread sees the game is alive
        # commands not sent yet, oldest first (appended by command(), popped by the thread)
        self._cmds: collections.deque[tuple[Command, float | None]] = collections.deque(
            maxlen=self.queue
        )
        self._status = DeviceStatus.CLOSED
        self._peer: tuple[str, int] | None = None
        #: how the peer was chosen: "robot option" or "first sender" (None before)
        self.peer_source: str | None = None
        self.error: str | None = None

    # ----------------------------------------------------------- protocol
    @property
    def status(self) -> DeviceStatus:
        return self._status

    @property
    def peer(self) -> tuple[str, int] | None:
        """(host, port) of the robot: samples come only from it, commands go only to it."""
        return self._peer

    @property
    def authenticated(self) -> bool:
        """True when packets carry HMAC-SHA256 tags (a key was given)."""
        return self._key is not None

    @property
    def local_address(self) -> tuple[str, int] | None:
        """(host, port) actually bound, once open."""
        return self._sock.getsockname()[:2] if self._sock is not None else None

    def receive_clock(self) -> float:
        """The clock of the samples' ``rx`` stamps, s (:func:`devices.base.receive_clock`)."""
        return time.monotonic()

    def drain_events(self) -> list[tuple[str, dict]]:
        """The device's events since the last call, oldest first: ``peer_pinned``
        (``source``, ``port``, ``message``; once, for a first sender),
        ``robot_restart`` (``seq``, ``gap_s``), ``time_backward`` (``seq``,
        ``by_s``) and ``time_backward_end`` (``count``, ``since_s``),
        ``sample_repeated`` (``seq``) and ``sample_repeated_end`` (``count``, ``since_s``)."""
        events = self._events
        if not events:
            return []
        pop = events.popleft
        return [pop() for _ in range(len(events))]  # popleft is atomic; the thread may append

    def open(self) -> None:
        """Bind the socket and start the device thread.

        Raises:
            OSError: the address cannot be bound, or the ``robot`` host name
                does not resolve to an IPv4 address.
        """
        if self._thread is not None:
            return
        peer = None
        if self.robot is not None:
            host, port = self.robot
            try:
                infos = socket.getaddrinfo(host, int(port), socket.AF_INET, socket.SOCK_DGRAM)
            except socket.gaierror as exc:
                raise OSError(f"robot host {host!r} does not resolve: {exc}") from None
            peer = infos[0][4][:2]  # the numeric address recvfrom reports
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((self.host, self.port))
        except OSError:
            sock.close()
            raise
        sock.setblocking(False)
        self._kernel_stamps = False
        self._offset_at = -math.inf  # measure the realtime offset afresh
        if SO_TIMESTAMPNS is not None and hasattr(sock, "recvmsg"):
            try:
                sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
                self._kernel_stamps = True
            except OSError:  # no kernel stamps here: the thread stamps on receipt
                pass
        self._sock = sock
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._stop.clear()
        self._latest = None
        self._queue.clear()
        self._backlog.clear()
        self._batching = False
        self._cmds.clear()
        self._cmd = (Command.safe(), None)
        self._events.clear()
        self._peer = peer
        self.peer_source = None if peer is None else "robot option"
        if peer is not None:
            log.info("%s: robot pinned to %s:%d (robot option)", self.name, *peer)
        self.peer_version, self.peer_pose = 1, False
        self._status = DeviceStatus.WAITING
        _SWITCH.lower(id(self), SWITCH_PERIODS * self.control_period_s)
        self._thread = threading.Thread(target=self._run, name=f"{self.name}-io", daemon=True)
        self._thread.start()

    def read(self) -> Sample | None:
        """The next queued sample (the latest one with ``queue=1``), or the last one read.

        A queued sample that has waited :data:`LATE_SAMPLE_PERIODS` control periods
        or longer is passed over for the next one (counter ``late_samples``), so
        that a queue kept full by a robot streaming at the game's rate does not turn
        into a standing latency of ``queue`` periods: each tick reads the oldest
        sample younger than that, else the newest.
        """
        queue = self._queue
        if queue:
            try:
                s = queue.popleft()
                if queue:
                    oldest = time.monotonic() - self._late_s
                    while queue and s.rx < oldest:
                        self.counters["late_samples"] += 1
                        s = queue.popleft()
                self._latest = s
            except IndexError:  # emptied between the check and the pop
                pass
        return self._latest

    def read_batch(self) -> list[Sample]:
        """Every sample accepted since the last call, oldest first (never blocks)."""
        self._batching = True
        backlog = self._backlog
        pop = backlog.popleft
        out = [pop() for _ in range(len(backlog))]  # popleft is atomic; the thread may append
        if out:
            self._latest = out[-1]
            self._queue.clear()  # read() after a batch continues from the newest
        return out

    def command(self, cmd: Command) -> None:
        """Queue ``cmd`` for the device thread; a passive command pre-empts the queue.

        The command goes with the receive time of the sample the game read last
        (None before any: then it never carries force, a target or stiffness onto
        the wire), and the thread is woken to send it at once.
        """
        latest = self._latest
        entry = (cmd, None if latest is None else latest.rx)
        self._cmd = entry  # set first: the thread falls back to it when the queue is empty
        self._cmd_count += 1
        if cmd.force is None and cmd.position is None and cmd.stiffness is None:
            self._cmds.clear()  # going passive must not wait behind queued forces
        else:
            self._cmds.append(entry)
        wake = self._wake_w
        if wake is not None:
            try:  # noqa: SIM105 (per tick) the thread sends it now, not at its next period
                wake.send(b"\0")
            except OSError:  # full (the thread is behind anyway) or closed
                pass

    def close(self) -> None:
        """Stop the thread (it sends one last safe command) and free the socket."""
        thread = self._thread
        if thread is not None:
            self._stop.set()
            thread.join(timeout=2.0)
            self._thread = None
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        for end in (self._wake_w, self._wake_r):
            if end is not None:
                end.close()
        self._wake_r = self._wake_w = None
        _SWITCH.restore(id(self))
        self._status = DeviceStatus.CLOSED

    # -------------------------------------------------------------- thread
    def _realtime_offset(self, now: float) -> float:
        """``time.time() − time.monotonic()``, s, to turn the kernel's stamps (realtime)
        into the monotonic clock: measured between two monotonic readings, the
        tightest of a few tries, again every :data:`OFFSET_REFRESH_S`.

        It is the upper bound ``realtime − (monotonic before it)``, so a stamp
        can only come out early (a sample looks older, never younger), by at most
        the bracket. Measured per datagram instead, a thread preempted between
        the two readings (a loaded machine, a busy game thread holding the GIL)
        made a datagram look milliseconds older than the one before it.
        """
        if now - self._offset_at < OFFSET_REFRESH_S:
            return self._offset
        best = math.inf
        offset = self._offset
        for _ in range(OFFSET_TRIES):
            m0 = time.monotonic()
            r = time.time()
            m1 = time.monotonic()
            if m1 - m0 < best:
                best, offset = m1 - m0, r - m0
            if best <= OFFSET_BRACKET_S:
                break
        self._offset, self._offset_at = offset, now
        return offset

    def _receive(self, sock: socket.socket) -> tuple[bytes, Any, float]:
        """One datagram, its sender and its receive time (s, monotonic): the kernel's
        stamp when there is one (never later than now), else now."""
        if self._kernel_stamps:
            data, anc, _flags, addr = sock.recvmsg(MAX_PACKET + 1, 64)
            now = time.monotonic()
            rx = now
            for level, kind, raw in anc:
                if (
                    level == socket.SOL_SOCKET
                    and kind == SO_TIMESTAMPNS
                    and len(raw) >= TIMESPEC.size
                ):
                    sec, nsec = TIMESPEC.unpack_from(raw)
                    stamp = sec + nsec * 1e-9 - self._realtime_offset(now)
                    if stamp < rx:
                        rx = stamp
            return data, addr, rx
        data, addr = sock.recvfrom(MAX_PACKET + 1)
        return data, addr, time.monotonic()

    def _run(self) -> None:
        sock = self._sock
        assert sock is not None
        n = self.profile.n_dof
        pose_ok = self.pose_fits
        period = 1.0 / self.rate_hz
        stale_after = self.profile.stale_after_s
        limit = self.wire_limit_s
        key = self._key
        counters = self.counters
        order = SampleOrder(counters, self.malformed_reasons, self._events, self.control_period_s)
        fresh_rx: float | None = None  # receive time of the newest valid sample
        last_rx: float | None = None  # receive time of the newest accepted sample
        send_seq = 0
        next_send = time.monotonic()
        safe = self._safe = safe_command(self.profile)
        seen_count = self._cmd_count
        count_at = next_send  # when the game last called command()
        silent = False
        ramp_s = self.profile.resume_ramp_s
        resume_at: float | None = None  # end of the last silent spell (ramp start)
        live = False  # the last command sent asked for force, a target or stiffness
        poke = self._wake_r
        assert poke is not None
        watch = [sock, poke]
        sent_at = -math.inf  # when the last command went out
        try:
            while not self._stop.is_set():
                wake = next_send
                if live and fresh_rx is not None and fresh_rx + limit < wake:
                    wake = fresh_rx + limit  # the robot's newest sample gets too old then
                timeout = max(0.0, wake - time.monotonic())
                ready, _, _ = select.select(watch, [], [], timeout)
                poked = False
                if poke in ready:
                    poked = True
                    try:
                        while poke.recv(4096):
                            pass
                    except (BlockingIOError, InterruptedError):
                        pass
                if sock in ready:
                    for _ in range(256):  # drain what has queued up, keep the newest
                        try:
                            data, addr, rx = self._receive(sock)
                        except (BlockingIOError, InterruptedError):
                            break
                        except ConnectionRefusedError:
                            continue  # ICMP from a peer that went away; the watchdog handles it
                        # "packets" counts a datagram once it is handled (every exit below),
                        # so a reader that saw N packets sees all that they did
                        pinned = self._peer
                        if pinned is not None and addr != pinned:
                            counters["foreign"] += 1  # not the robot: never decoded
                            counters["packets"] += 1
                            continue
                        try:
                            pkt = decode_sample(data, n, key)
                            if pkt.pose and not pose_ok:
                                raise PacketError("layout", "the profile's DOF are no tool poses")
                        except PacketError as exc:
                            counters["malformed"] += 1
                            self.malformed_reasons[exc.reason] = (
                                self.malformed_reasons.get(exc.reason, 0) + 1
                            )
                            counters["packets"] += 1
                            continue
                        t = order.admit(pkt.seq, pkt.t, rx, CRC.unpack_from(data, len(data) - 4)[0])
                        if t is None:
                            counters["packets"] += 1
                            continue
                        finite = bool(np.isfinite(pkt.position).all()) and (
                            bool(np.isfinite(pkt.velocity).all())
                            and bool(np.isfinite(pkt.force).all())
                            and (pkt.emg is None or bool(np.isfinite(pkt.emg).all()))
                        )
                        valid = pkt.valid and finite
                        sample = Sample(
                            t,
                            pkt.position,
                            pkt.velocity,
                            pkt.force,
                            pkt.emg,
                            {"seq": float(pkt.seq)},
                            valid,
                            rx,
                        )
                        self._queue.append(sample)
                        backlog = self._backlog
                        if len(backlog) == backlog.maxlen and self._batching:
                            counters["dropped"] += 1
                        backlog.append(sample)
                        counters["accepted"] += 1
                        self.peer_version, self.peer_pose = pkt.version, pkt.pose
                        last_rx = rx
                        if valid:
                            fresh_rx = rx
                        if pinned is None:
                            self._pin(addr)
                        counters["packets"] += 1
                now = time.monotonic()
                order.check_spells(now)
                if last_rx is not None:
                    stale = now - last_rx > stale_after
                    self._status = DeviceStatus.STALE if stale else DeviceStatus.OK
                if live and (fresh_rx is None or now - fresh_rx >= limit):
                    # the robot's newest sample is 3 periods old (less the margin): the
                    # safe command now, not at the next send slot, however late the game is
                    counters["age_stops"] += 1
                    send_seq, live = self._send(sock, send_seq, safe, n)
                    sent_at = now
                # the game's new command goes out at once (at most two per period), else
                # the heartbeat at the device rate
                if now >= next_send or (poked and now - sent_at >= 0.5 * period):
                    cmd, basis = self._cmd
                    queued = self._cmds
                    if queued:
                        try:
                            cmd, basis = queued.popleft()
                            # a queued command whose sample is too old by now gives way to
                            # the next one (the newest is the freshest)
                            while queued and (basis is None or now - basis >= limit):
                                counters["skipped"] += 1
                                cmd, basis = queued.popleft()
                        except IndexError:  # cleared by a passive command meanwhile
                            cmd, basis = self._cmd
                    count = self._cmd_count
                    if count != seen_count:
                        if silent:
                            resume_at = now
                        seen_count, count_at, silent = count, now, False
                    elif now - count_at > stale_after:
                        # the game loop stopped commanding (hung, stalled): the heartbeat
                        # must not keep its last force alive on the robot
                        if not silent:
                            silent = True
                            counters["game_silent"] += 1
                            self._cmds.clear()
                        cmd = safe
                    if resume_at is not None and not silent:
                        # back from a silent spell: ramp force and stiffness up from zero
                        scale = (now - resume_at) / ramp_s if ramp_s > 0 else 1.0
                        if scale >= 1.0:
                            resume_at = None
                        else:
                            cmd = _scaled(cmd, scale)
                    # force, a target or stiffness only while the robot's newest sample is
                    # young (and for a command computed from a sample at all)
                    young = None if basis is None or fresh_rx is None else fresh_rx + limit
                    send_seq, live = self._send(sock, send_seq, cmd, n, young)
                    sent_at = now
                    next_send += period
                    if next_send < now or poked:  # behind, or sent early: a period from now
                        next_send = now + period
            self._send(sock, send_seq, safe, n)
        except OSError as exc:
            if exc.errno != errno.EBADF or not self._stop.is_set():
                self.error = repr(exc)
                self._status = DeviceStatus.LOST
        except Exception as exc:  # a bug must not pass silently: the watchdog sees LOST
            self.error = repr(exc)
            self._status = DeviceStatus.LOST

    def _safe_packet(self, seq: int, t: float, version: int, pose: bool) -> bytes:
        """The safe command in the robot's form; in the plain form of the same version
        should that form refuse it (the safe command must always go out)."""
        try:
            return encode_command(seq, t, self._safe, self.profile.n_dof, version, pose, self._key)
        except ValueError:
            return encode_command(seq, t, self._safe, self.profile.n_dof, version, False, self._key)

    def _pin(self, addr: tuple[str, int]) -> None:
        """Pin the first sender: the robot until :meth:`close` (logged, one event)."""
        self._peer = addr
        self.peer_source = "first sender"
        log.info("%s: robot pinned to %s:%d (first sender)", self.name, *addr)
        where = "this machine" if is_loopback(addr[0]) else "the network"
        message = (
            f"UDP robot: the first sender (port {addr[1]} on {where}) is taken for the robot "
            "until the session ends; name it with robot=HOST:PORT"
        )
        self._events.append(
            (
                "peer_pinned",
                {"source": "first sender", "port": addr[1], "loopback": where == "this machine",
                 "message": message},
            )
        )  # fmt: skip

    def _send(
        self, sock: socket.socket, seq: int, cmd: Command, n: int, young: float | None = None
    ) -> tuple[int, bool]:
        """Send ``cmd`` to the peer; returns the next sequence number and whether what
        went out asks for force, a target or stiffness.

        Such a command goes out only while ``time.monotonic() < young`` (None: never),
        checked after both datagrams are encoded, as the last step before the send,
        so nothing but the send itself lies between the check and the wire; else the
        safe command goes (counter ``age_safe``).
        """
        peer = self._peer
        if peer is None:
            return seq, False
        version = self.version if self.version is not None else self.peer_version
        # the pose form (k tools, with a grasp DOF each when n = 7k) of the robot's samples
        pose = self.peer_pose and version >= 2 and self.pose_fits
        key = self._key
        safe = self._safe
        t = time.monotonic()
        try:
            packet = encode_command(seq, t, cmd, n, version, pose, key)
        except ValueError:  # e.g. a non-finite pose target, a grasp target outside [0, 1]
            cmd = safe
            packet = self._safe_packet(seq, t, version, pose)
        active = _active(cmd)
        if active:
            fallback = self._safe_packet(seq, t, version, pose)
            if young is None or time.monotonic() >= young:
                packet, active = fallback, False
                self.counters["age_safe"] += 1
        try:
            sock.sendto(packet, peer)
            self.counters["sent"] += 1
        except (BlockingIOError, ConnectionRefusedError, OSError) as exc:
            if isinstance(exc, OSError) and exc.errno == errno.EBADF:
                raise
            self.counters["send_errors"] += 1
        return (seq + 1) & 0xFFFFFFFF, active
