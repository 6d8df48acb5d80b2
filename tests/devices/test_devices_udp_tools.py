"""UDP v2 two-tool form: k tool poses with a grasp DOF each, in and wrenches out.

The layouts are checked against bytes packed by hand from docs/protocols.md;
round trips and hostile packets (wrong n_dof, a bad quaternion in either
tool, NaN, a grasp outside [0, 1], flags that do not go together) against
the decoder; and on loopback the device answers a two-tool robot in its
form (the device thread never goes LOST on it), with the safety gate's
per-DOF limits (N, N·m, nothing on the grasp DOF) what reaches the robot.
"""

from __future__ import annotations

import math
import socket
import struct
import sys
import zlib

import numpy as np
import pytest
from devtest_helpers import wait_for
from hypothesis import given, settings
from hypothesis import strategies as st

from devices.base import Command, DeviceProfile, DeviceStatus, rotvec_to_quat
from devices.clock import ManualClock
from devices.safety import SafetyLimits
from devices.udp import (
    COMMAND_GRASP,
    COMMAND_POSE,
    GRASP_TOL,
    SAMPLE_GRASP,
    SAMPLE_POSE,
    SWITCH_PERIODS,
    PacketError,
    UDPDevice,
    decode_command_info,
    decode_sample,
    encode_command,
    encode_sample,
    pose_fits,
    pose_grasp,
    pose_tools,
)
from levels.ring_wire.device import PER_DOF_MAX_FORCE, default_profile

N = 14  # two tools, [x, y, z, rx, ry, rz, grasp] each
RING = default_profile()


def body(version: int, flags: int, n: int, values: list[float], magic: bytes = b"MTRS") -> bytes:
    """A packet packed by hand: header, float64 values, CRC32 (no tag)."""
    head = magic + bytes([version, flags, n, 0]) + struct.pack("<Id", 7, 1.5)
    data = head + struct.pack(f"<{len(values)}d", *values)
    return data + struct.pack("<I", zlib.crc32(data))


def wire_pose(x: float, rv: tuple[float, float, float], g: float) -> list[float]:
    """One tool's position block as the wire carries it: x, y, z, quaternion, grasp."""
    return [x, 0.02, -0.01, *rotvec_to_quat(rv).tolist(), g]


def two_tool_values(g_right: float = 0.25, g_left: float = 1.0) -> list[float]:
    pos = wire_pose(0.1, (0.0, 0.0, 0.5), g_right) + wire_pose(-0.1, (0.3, 0.0, 0.0), g_left)
    vel = [0.01 * i for i in range(N)]
    frc = [0.0] * N
    return pos + vel + frc


# ------------------------------------------------------------------ the layout
def test_the_two_tool_sample_matches_the_documented_bytes() -> None:
    packet = body(2, 0x01 | 0x02 | 0x08, N, two_tool_values())
    assert len(packet) == 376  # 20 + 8·(16 + 14 + 14) + 4
    pkt = decode_sample(packet, N)
    assert (pkt.pose, pkt.grasp, pkt.tools, pkt.valid) == (True, True, 2, True)
    assert pkt.position.size == N
    # per tool x, y, z, rotation vector, grasp (right, then left)
    assert pkt.position[:7] == pytest.approx([0.1, 0.02, -0.01, 0.0, 0.0, 0.5, 0.25], abs=1e-15)
    assert pkt.position[7:] == pytest.approx([-0.1, 0.02, -0.01, 0.3, 0.0, 0.0, 1.0], abs=1e-15)
    assert pkt.velocity.tolist() == [0.01 * i for i in range(N)]
    # the project's encoder packs exactly these bytes
    again = encode_sample(7, 1.5, pkt.position, pkt.velocity, pkt.force, version=2, pose=True)
    assert decode_sample(again, N).position == pytest.approx(pkt.position, abs=1e-15)
    assert again[5] == 0x01 | SAMPLE_POSE | SAMPLE_GRASP
    assert (SAMPLE_GRASP, COMMAND_GRASP) == (0x08, 0x40)


def test_the_two_tool_command_matches_the_documented_bytes() -> None:
    wrench = np.array([1.0, -2.0, 3.0, 0.01, 0.02, -0.03, 0.0] * 2)
    target = np.array([0.1, 0.0, 0.0, 0.0, 0.0, math.pi / 2, 1.0] + [-0.1, 0, 0, 0, 0, 0, 0.0])
    packet = encode_command(3, 0.5, Command(force=wrench, position=target), N, 2, pose=True)
    s = math.sqrt(0.5)
    # force first (14 values), then the position target: 8 per tool
    values = wrench.tolist() + [0.1, 0, 0, s, 0, 0, s, 1.0] + [-0.1, 0, 0, 1.0, 0, 0, 0, 0.0]
    head = b"MTRC" + bytes([2, 0x01 | 0x02 | 0x10 | 0x40, N, 0]) + struct.pack("<Id", 3, 0.5)
    data = head + struct.pack(f"<{len(values)}d", *values)
    expected = data + struct.pack("<I", zlib.crc32(data))
    # the header and the force block byte for byte; the quaternion to rounding
    assert len(packet) == len(expected) == 20 + 8 * (14 + 16) + 4
    assert packet[: 20 + 8 * 14] == expected[: 20 + 8 * 14]
    seq, t, cmd, version, pose = decode_command_info(packet)
    assert (seq, t, version, pose) == (3, 0.5, 2, True)
    assert cmd.force.tolist() == wrench.tolist()
    assert cmd.position == pytest.approx(target, abs=1e-12)
    back = decode_command_info(expected)[2]
    assert back.position == pytest.approx(target, abs=1e-12)
    # a wrench only (what ring-wire sends): 20 + 8·14 + 4 bytes
    only = encode_command(4, 0.5, Command(force=wrench), N, 2, pose=True)
    assert len(only) == 136 and only[5] == 0x01 | COMMAND_POSE | COMMAND_GRASP


def test_the_form_follows_from_n_dof() -> None:
    assert [pose_tools(n) for n in (6, 12, 7, 13)] == [1, 2, 0, 0]
    assert [pose_tools(n, grasp=True) for n in (7, 14, 6, 15)] == [1, 2, 0, 0]
    # the multiples of 6 and of 7 up to 32 DOF are disjoint: n decides
    assert [pose_grasp(n) for n in (6, 12, 18, 24, 30)] == [False] * 5
    assert [pose_grasp(n) for n in (7, 14, 21, 28)] == [True] * 4
    for n in (1, 5, 13, 35):
        with pytest.raises(ValueError, match="6 DOF per tool"):
            pose_grasp(n)
    assert pose_fits(RING) and pose_fits(DeviceProfile.six_dof(5.0, 0.5, 1e3, 1e3))
    assert not pose_fits(DeviceProfile(n_dof=14, dof_kinds=("translational",) * 14))
    assert pose_fits(DeviceProfile(n_dof=14))  # kinds not declared: the wire decides
    assert not pose_fits(DeviceProfile(n_dof=4))


finite = st.floats(-1e6, 1e6, allow_nan=False)
small = st.floats(-3.0, 3.0, allow_nan=False)


@settings(max_examples=150, deadline=None)
@given(
    st.integers(1, 4),
    st.booleans(),
    st.data(),
)
def test_k_tools_round_trip(k: int, grasp: bool, data) -> None:
    per = 7 if grasp else 6
    n = per * k
    if n > 32:
        return
    pos: list[float] = []
    for _ in range(k):
        pos += data.draw(st.lists(finite, min_size=3, max_size=3))
        rv = data.draw(st.lists(small, min_size=3, max_size=3))
        if np.linalg.norm(rv) > 3.1:  # θ < π: the rotation vector comes back as it was
            rv = [0.0, 0.0, 0.0]
        pos += rv
        if grasp:
            pos.append(data.draw(st.floats(0.0, 1.0)))
    vel = data.draw(st.lists(finite, min_size=n, max_size=n))
    frc = data.draw(st.lists(finite, min_size=n, max_size=n))
    packet = encode_sample(9, 2.0, pos, vel, frc, version=2, pose=True)
    assert len(packet) == 20 + 8 * (n + k + 2 * n) + 4
    pkt = decode_sample(packet, n)
    assert (pkt.tools, pkt.grasp) == (k, grasp)
    assert pkt.position == pytest.approx(pos, abs=1e-9)
    assert pkt.velocity.tolist() == vel and pkt.force.tolist() == frc
    cmd = encode_command(1, 0.0, Command(force=np.array(frc), position=np.array(pos)), n, 2, True)
    back = decode_command_info(cmd)[2]
    assert back.force.tolist() == frc and back.position == pytest.approx(pos, abs=1e-9)


# ------------------------------------------------------------------ hostile packets
def reason(packet: bytes, n: int | None = N) -> str:
    with pytest.raises(PacketError) as err:
        decode_sample(packet, n)
    return err.value.reason


def test_wrong_n_dof_and_flags_that_do_not_go_together_are_refused() -> None:
    v = two_tool_values()
    pose_grasp_flags = 0x01 | 0x02 | 0x08
    cases = [
        # the grasp flag needs 7 DOF per tool: 13 or 12 DOF are no such form
        (body(2, pose_grasp_flags, 13, v[: 16 + 26]), None, "n_dof"),
        (body(2, pose_grasp_flags, 12, v[: 14 + 24]), None, "n_dof"),
        # 14 DOF without the grasp flag: 6 DOF per tool does not divide 14
        (body(2, 0x01 | 0x02, 14, v[:15] + v[16:44]), None, "n_dof"),
        # the grasp flag without the pose flag, or in version 1
        (body(2, 0x01 | 0x08, N, [0.0] * 42), None, "flags"),
        (body(1, pose_grasp_flags, N, v), None, "flags"),
        # a good two-tool packet to a game with another n_dof
        (body(2, pose_grasp_flags, N, v), 7, "n_dof"),
        # one value short or long
        (body(2, pose_grasp_flags, N, v[:-1]), None, "size"),
        (body(2, pose_grasp_flags, N, [*v, 0.0]), None, "size"),
    ]
    for packet, n, why in cases:
        assert reason(packet, n) == why, why


@pytest.mark.parametrize("tool", [0, 1])
def test_a_bad_quaternion_in_either_tool_is_malformed(tool: int) -> None:
    v = two_tool_values()
    o = 8 * tool + 3  # that tool's qw
    for bad in ([2.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.1]):
        v[o : o + 4] = bad
        assert reason(body(2, 0x0B, N, v)) == "quaternion"
    # within 1e-3 of unit norm: rounding, accepted (and normalised)
    v[o : o + 4] = [1.0 + 5e-4, 0.0, 0.0, 0.0]
    pkt = decode_sample(body(2, 0x0B, N, v), N)
    assert pkt.position[7 * tool + 3 : 7 * tool + 6] == pytest.approx([0.0, 0.0, 0.0])


@pytest.mark.parametrize("g", [1.5, -0.2, 1.0 + 2 * GRASP_TOL, -2 * GRASP_TOL, 1e300])
def test_a_grasp_outside_0_1_is_malformed(g: float) -> None:
    assert reason(body(2, 0x0B, N, two_tool_values(g_left=g))) == "grasp"
    assert reason(body(2, 0x0B, N, two_tool_values(g_right=g))) == "grasp"


def test_a_grasp_within_rounding_of_0_1_is_clipped_into_it() -> None:
    pkt = decode_sample(body(2, 0x0B, N, two_tool_values(1.0 + 0.5 * GRASP_TOL, -1e-4)), N)
    assert (pkt.position[6], pkt.position[13]) == (1.0, 0.0)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):  # the encoder refuses to send one
        encode_sample(1, 0.0, [0.0] * 6 + [1.2] + [0.0] * 7, [0.0] * N, [0.0] * N,
                      version=2, pose=True)  # fmt: skip
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        encode_command(1, 0.0, Command(position=np.array([0.0] * 13 + [-0.5])), N, 2, True)


@pytest.mark.parametrize("where", ["position", "quaternion", "grasp", "velocity", "force"])
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_values_are_an_invalid_sample_not_a_malformed_packet(where, bad) -> None:
    v = two_tool_values()
    index = {"position": 8 + 1, "quaternion": 8 + 3, "grasp": 8 + 7, "velocity": 16 + 9,
             "force": 30 + 2}[where]  # fmt: skip
    v[index] = bad
    pkt = decode_sample(body(2, 0x0B, N, v), N)
    values = np.concatenate([pkt.position, pkt.velocity, pkt.force])
    assert not np.isfinite(values).all()  # the device and the gate take it for invalid


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 375), st.integers(0, 255), st.booleans())
def test_a_corrupted_two_tool_packet_raises_only_packet_errors(at: int, byte: int, fix_crc):
    good = bytearray(encode_sample(5, 1.0, [0.05] * 6 + [0.5] + [-0.05] * 6 + [0.0],
                                   [0.0] * N, [0.0] * N, version=2, pose=True))  # fmt: skip
    good[at] = byte
    if fix_crc:
        good[-4:] = struct.pack("<I", zlib.crc32(bytes(good[:-4])))
    try:
        pkt = decode_sample(bytes(good), N)
    except PacketError:
        return
    pos = pkt.position
    assert pos.size == N and pkt.velocity.size == N and pkt.force.size == N
    grasps = pos[[6, 13]]
    ok = np.isfinite(grasps)
    assert ((grasps[ok] >= 0.0) & (grasps[ok] <= 1.0)).all()


# ------------------------------------------------------------------ on loopback
class TwoToolRobot:
    """The robot side on a socket: two-tool samples out, commands in."""

    def __init__(self, dest: tuple[str, int]) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(2.0)
        self.dest = dest
        self.seq = 0
        self.t = 0.0

    def send(self, pos=None, **kw) -> None:
        self.seq += 1
        self.t += 0.002
        pos = [0.1, 0, 0, 0, 0, 0, 0.0, -0.1, 0, 0, 0, 0, 0, 0.0] if pos is None else pos
        self.sock.sendto(
            encode_sample(self.seq, self.t, pos, [0.0] * N, [0.0] * N, version=2, pose=True, **kw),
            self.dest,
        )

    def raw(self, packet: bytes) -> None:
        self.sock.sendto(packet, self.dest)

    def command(self):
        data, _ = self.sock.recvfrom(4096)
        return decode_command_info(data), data

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def device():
    dev = UDPDevice(RING, port=0, rate_hz=480.0, queue=1)
    dev.open()
    robot = TwoToolRobot(dev.local_address)
    yield dev, robot
    robot.close()
    dev.close()


def test_the_device_answers_a_two_tool_robot_in_its_form(device) -> None:
    dev, robot = device
    robot.send()
    wait_for(lambda: dev.read() is not None, "the first sample")
    assert dev.peer_pose and dev.read().position.size == N
    wrench = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.01, 0.0] * 2)
    for _ in range(20):  # a young sample for every command
        robot.send()
        dev.read()
        dev.command(Command(force=wrench))
        (_seq, _t, cmd, version, pose), data = robot.command()
        assert (version, pose, data[6]) == (2, True, N)
        assert data[5] & (COMMAND_POSE | COMMAND_GRASP) == COMMAND_POSE | COMMAND_GRASP
        if cmd.force is not None:
            break
    assert cmd.force.tolist() == wrench.tolist()
    # the heartbeat and the safe command go out in the same form; the thread stays alive
    assert dev.status is not DeviceStatus.LOST and dev.error is None


def test_a_bad_pose_target_falls_back_to_the_safe_command(device) -> None:
    dev, robot = device
    robot.send()
    wait_for(lambda: dev.read() is not None, "the first sample")
    bad = np.array([0.0] * 6 + [2.0] + [0.0] * 7)  # a grasp target beyond 1: cannot be sent
    got = None
    for _ in range(20):
        robot.send()
        dev.read()
        dev.command(Command(position=bad))
        (_s, _t, got, _v, pose), _ = robot.command()
        assert pose
        if got.is_safe():
            break
    assert got is not None and got.is_safe()
    assert dev.status is not DeviceStatus.LOST and dev.error is None


def test_hostile_two_tool_packets_are_counted_and_dropped(device) -> None:
    dev, robot = device
    robot.send()
    wait_for(lambda: dev.read() is not None, "the first sample")
    good = dev.counters["accepted"]
    v = two_tool_values(g_left=1.7)
    robot.raw(body(2, 0x0B, N, v))  # grasp out of range
    v = two_tool_values()
    v[3:7] = [3.0, 0.0, 0.0, 0.0]
    robot.raw(body(2, 0x0B, N, v))  # quaternion
    robot.raw(body(2, 0x0B, 13, two_tool_values()[:-3]))  # n_dof
    robot.raw(body(2, 0x09, N, [0.0] * 42))  # grasp flag without the pose flag
    wait_for(lambda: dev.counters["malformed"] >= 4, "the malformed packets")
    assert dev.malformed_reasons == {"grasp": 1, "quaternion": 1, "n_dof": 1, "flags": 1}
    assert dev.counters["accepted"] == good
    robot.send(pos=[0.1, 0, 0, 0, 0, 0, 0.0, -0.1, 0, math.nan, 0, 0, 0, 0.0])
    wait_for(lambda: dev.counters["accepted"] == good + 1, "the NaN sample")
    assert not dev.read().valid  # passed on, flagged invalid
    assert dev.status is not DeviceStatus.LOST


def test_pose_samples_for_a_profile_whose_dof_are_no_poses_are_refused() -> None:
    flat = DeviceProfile(n_dof=N, dof_kinds=("translational",) * N)
    dev = UDPDevice(flat, port=0, rate_hz=480.0)
    dev.open()
    robot = TwoToolRobot(dev.local_address)
    try:
        robot.send()
        wait_for(lambda: dev.counters["malformed"] == 1, "the refused sample")
        assert dev.malformed_reasons == {"layout": 1} and dev.read() is None
        # the same 14 values as plain DOF (version 1) are taken
        robot.raw(encode_sample(50, 1.0, [0.0] * N, [0.0] * N, [0.0] * N))
        wait_for(lambda: dev.read() is not None, "the plain sample")
    finally:
        robot.close()
        dev.close()


def test_the_gate_applies_the_profiles_per_dof_limits_on_the_wire(device) -> None:
    dev, robot = device
    clock = ManualClock()
    gate = SafetyLimits(dev, clock)
    huge = np.array([100.0, -100.0, 100.0, 5.0, -5.0, 5.0, 1.0] * 2)
    got = None
    for _ in range(200):  # the force-rate limit: 4 N at 400 N/s in 10 ms
        robot.send()
        wait_for(lambda: dev.read() is not None, "a sample")
        clock.advance(1.0 / 480.0)
        gate.read()
        gate.command(Command(force=huge))
        (_s, _t, cmd, _v, _p), _ = robot.command()
        if cmd.force is not None and abs(cmd.force[0]) >= 4.0 and abs(cmd.force[3]) >= 0.03:
            got = cmd.force
            break
    assert got is not None
    limits = np.array(PER_DOF_MAX_FORCE)
    assert np.abs(got).tolist() == pytest.approx(limits.tolist())  # 4 N, 0.03 N·m, 0 on grasp
    assert np.sign(got[:6]).tolist() == np.sign(huge[:6]).tolist()
    assert gate.counters["clamped_force"] > 0


def test_an_open_device_bounds_the_interpreters_switch_interval() -> None:
    before = sys.getswitchinterval()
    dev = UDPDevice(RING, port=0, rate_hz=480.0, control_hz=480.0)
    other = UDPDevice(RING, port=0, rate_hz=240.0, control_hz=240.0)
    dev.open()
    other.open()
    bound = pytest.approx(min(before, SWITCH_PERIODS / 480.0), abs=1e-6)  # µs resolution
    try:
        assert sys.getswitchinterval() == bound
        other.close()  # the other one still open: still bounded
        assert sys.getswitchinterval() == bound
    finally:
        dev.close()
        other.close()
    assert sys.getswitchinterval() == before


def test_receive_stamps_use_the_tightest_realtime_offset(monkeypatch) -> None:
    """A thread preempted between its clock readings must not make a datagram look older
    than the next by the preemption: of a few tries the tightest bracket wins, and it
    is the side that makes stamps early (older), never late."""
    import devices.udp as udp

    true_offset = 1000.0  # realtime = monotonic + 1000 s
    # (monotonic, the monotonic instant realtime is read at, monotonic) per try; try 1 is
    # preempted for 5 ms between its first two readings
    tries = [(10.0, 10.005, 10.005001), (10.006, 10.006001, 10.006002),
             (10.1, 10.100001, 10.100002)]  # fmt: skip
    mono = iter([x for m0, _r, m1 in tries for x in (m0, m1)])
    real = iter([r + true_offset for _m0, r, _m1 in tries])
    monkeypatch.setattr(udp.time, "monotonic", lambda: next(mono))
    monkeypatch.setattr(udp.time, "time", lambda: next(real))
    dev = UDPDevice(RING, port=0)
    offset = dev._realtime_offset(10.0)
    # try 2 (2 µs bracket) won over try 1 (5 ms, which would put stamps 5 ms early):
    # within 1 µs of the truth, and not below it (stamps early, never late)
    assert true_offset <= offset <= true_offset + 2e-6
    assert dev._realtime_offset(10.0 + 0.5 * udp.OFFSET_REFRESH_S) == offset  # cached
    again = dev._realtime_offset(10.1)  # measured again after OFFSET_REFRESH_S
    assert true_offset <= again <= true_offset + 2e-6
