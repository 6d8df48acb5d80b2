"""UDP backend: packet format, fake robot on loopback, garbage, a vanishing peer."""

from __future__ import annotations

import contextlib
import dataclasses
import math
import socket
import struct
import time
import zlib
from collections.abc import Callable

import numpy as np
import pytest
from devtest_helpers import Streamer, wait_for
from hypothesis import given
from hypothesis import strategies as st

from devices.base import Command, DeviceProfile, DeviceStatus
from devices.safety import SafetyLimits
from devices.udp import (
    HEADER,
    RESTART_RUN,
    PacketError,
    UDPDevice,
    decode_command,
    decode_sample,
    encode_command,
    encode_sample,
    seq_newer,
)
from game.runtime.loop import ManualClock

PROFILE = DeviceProfile(
    n_dof=2, max_force=3.0, max_force_rate=1e6, damping_range=(0.0, 1.0), safe_damping=0.2,
    stale_after_s=0.1, resume_ramp_s=0.0,
)  # fmt: skip


class FakeRobot:
    """The robot side: sends sample packets, receives command packets."""

    def __init__(self, device_addr: tuple[str, int]) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(2.0)
        self.dest = device_addr

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.dest)

    def sample(self, seq: int, t: float, pos=(0.1, 0.2), vel=(0.0, 0.0), frc=(1.0, -1.0), **kw):
        self.send(encode_sample(seq, t, pos, vel, frc, **kw))

    def commands(self, n: int) -> list[Command]:
        out = []
        while len(out) < n:
            data, _ = self.sock.recvfrom(4096)
            out.append(decode_command(data)[2])
        return out

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def rig():
    dev = UDPDevice(PROFILE, rate_hz=200.0)
    dev.open()
    robot = FakeRobot(dev.local_address)
    yield dev, robot
    dev.close()
    robot.close()


# ------------------------------------------------------------ packet format


def test_sample_packet_layout_matches_the_documented_bytes() -> None:
    # built by hand from docs/protocols.md, not with encode_sample
    body = b"MTRS" + bytes([1, 0x01, 2, 1]) + struct.pack("<I", 7) + struct.pack("<d", 1.5)
    body += struct.pack("<7d", 0.5, -0.5, 1.0, 2.0, 3.0, 4.0, 100.0)
    packet = body + struct.pack("<I", zlib.crc32(body))
    assert encode_sample(7, 1.5, [0.5, -0.5], [1, 2], [3, 4], emg=[100]) == packet
    pkt = decode_sample(packet, 2)
    assert (pkt.seq, pkt.t, pkt.valid) == (7, 1.5, True)
    assert pkt.position.tolist() == [0.5, -0.5] and pkt.emg.tolist() == [100.0]
    assert HEADER.size == 20


def test_command_packet_layout_matches_the_documented_bytes() -> None:
    cmd = Command(force=np.array([1.0, -2.0]), damping=np.array([0.25, 0.5]))
    body = b"MTRC" + bytes([1, 0x05, 2, 0]) + struct.pack("<I", 3) + struct.pack("<d", 9.0)
    body += struct.pack("<4d", 1.0, -2.0, 0.25, 0.5)
    packet = body + struct.pack("<I", zlib.crc32(body))
    assert encode_command(3, 9.0, cmd, 2) == packet
    seq, t, back = decode_command(packet)
    assert (seq, t) == (3, 9.0)
    assert back.force.tolist() == [1.0, -2.0] and back.damping.tolist() == [0.25, 0.5]
    assert back.position is None and back.stiffness is None
    assert decode_command(encode_command(0, 0.0, Command.safe(), 2))[2].is_safe()


@pytest.mark.parametrize(
    ("mutate", "reason"),
    [
        (lambda p: p[:10], "short"),
        (lambda p: p[:-1] + bytes([p[-1] ^ 1]), "crc"),
        (lambda p: b"XXXX" + p[4:], "crc"),
        (lambda p: p + b"\0", "crc"),
    ],
)
def test_corrupt_packets_raise_packet_error(mutate, reason: str) -> None:
    good = encode_sample(1, 0.0, [0, 0], [0, 0], [0, 0])
    with pytest.raises(PacketError) as info:
        decode_sample(mutate(good), 2)
    assert info.value.reason == reason


def _with_crc(body: bytes) -> bytes:
    return body + struct.pack("<I", zlib.crc32(body))


@pytest.mark.parametrize(
    ("body", "reason"),
    [
        (b"XXXX" + bytes([1, 1, 2, 0]) + bytes(12) + bytes(48), "magic"),
        (b"MTRS" + bytes([9, 1, 2, 0]) + bytes(12) + bytes(48), "version"),
        (b"MTRS" + bytes([1, 1, 3, 0]) + bytes(12) + bytes(72), "n_dof"),
        (b"MTRS" + bytes([1, 1, 2, 0]) + bytes(12) + bytes(20), "size"),
        (
            b"MTRS" + bytes([1, 1, 2, 0]) + bytes(4) + struct.pack("<d", math.nan) + bytes(48),
            "timestamp",
        ),
    ],
)
def test_well_checksummed_but_invalid_packets(body: bytes, reason: str) -> None:
    with pytest.raises(PacketError) as info:
        decode_sample(_with_crc(body), 2)
    assert info.value.reason == reason


@given(st.binary(max_size=200))
def test_decoder_never_raises_anything_but_packet_error(data: bytes) -> None:
    with contextlib.suppress(PacketError):
        decode_sample(data, 2)
    with contextlib.suppress(PacketError):
        decode_command(data)


@given(
    st.integers(0, 2**32 - 1),
    st.floats(-1e9, 1e9),
    st.lists(st.floats(allow_nan=False), min_size=1, max_size=8),
)
def test_sample_round_trip(seq: int, t: float, pos: list[float]) -> None:
    n = len(pos)
    pkt = decode_sample(encode_sample(seq, t, pos, pos[::-1], [0.0] * n), n)
    assert pkt.seq == seq and pkt.t == t
    assert pkt.position.tolist() == pos and pkt.velocity.tolist() == pos[::-1]


def test_sequence_order_wraps() -> None:
    assert seq_newer(1, 0) and not seq_newer(0, 1) and not seq_newer(5, 5)
    assert seq_newer(0, 2**32 - 1) and not seq_newer(2**32 - 1, 0)


# ---------------------------------------------------------------- loopback


def test_constructor_binds_nothing() -> None:
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    dev = UDPDevice(PROFILE, port=port)
    assert dev.local_address is None and dev.status is DeviceStatus.CLOSED
    again = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    again.bind(("127.0.0.1", port))  # still free
    again.close()
    dev.close()  # closing a never-opened device is fine


def test_binds_loopback_by_default(rig) -> None:
    dev, _ = rig
    assert dev.local_address[0] == "127.0.0.1"


def test_samples_in_commands_out(rig) -> None:
    dev, robot = rig
    assert dev.status is DeviceStatus.WAITING and dev.read() is None
    robot.sample(1, 0.01, emg=[5.0, -5.0])
    wait_for(lambda: dev.read() is not None, "first sample")
    s = dev.read()
    assert s.t == 0.01 and s.valid and s.emg.tolist() == [5.0, -5.0]
    assert s.position.tolist() == pytest.approx([0.1, 0.2])
    assert s.rx is not None and 0.0 <= dev.receive_clock() - s.rx < 8.0  # stamped on receipt
    assert dev.status is DeviceStatus.OK
    with Streamer(robot.sock, robot.dest):  # the robot keeps streaming
        pushing = Command(force=np.array([0.5, -0.5]))

        def force_arrives() -> bool:
            dev.read()
            dev.command(pushing)  # as the game does every tick
            cmd = robot.commands(1)[0]
            return cmd.force is not None and cmd.force.tolist() == [0.5, -0.5]

        wait_for(force_arrives, "the force at the robot")
    # the robot stopped: the heartbeat stops the force once its sample is too old
    wait_for(lambda: dev.counters["age_stops"] + dev.counters["age_safe"] >= 1, "the stop")
    robot.sock.setblocking(False)
    with contextlib.suppress(BlockingIOError):
        while True:  # what went out before
            robot.sock.recvfrom(4096)
    robot.sock.settimeout(2.0)
    cmds = robot.commands(3)
    assert all(c.force is None and c.damping.tolist() == [0.2, 0.2] for c in cmds)


def test_keeps_only_latest_and_drops_out_of_order(rig) -> None:
    dev, robot = rig
    for seq in (1, 2, 5):
        robot.sample(seq, seq * 0.001)
    wait_for(lambda: dev.counters["accepted"] == 3, "three samples")
    robot.sample(3, 0.003)  # late
    robot.sample(5, 0.005)  # the same packet again
    robot.sample(6, 0.006)
    wait_for(lambda: dev.counters["packets"] == 6, "all packets")
    assert dev.counters["out_of_order"] == 1 and dev.counters["duplicates"] == 1
    assert dev.read().t == 0.006 and dev.read().extra["seq"] == 6.0


def test_garbage_never_crashes_and_is_counted(rig) -> None:
    dev, robot = rig
    rng = np.random.default_rng(3)
    good = encode_sample(1, 0.01, [0, 0], [0, 0], [0, 0])
    garbage = [rng.bytes(int(rng.integers(0, 120))) for _ in range(20)]
    garbage += [
        good[:-1],
        good[:-4] + b"\0\0\0\0",
        b"",
        encode_sample(1, 0.0, [0, 0, 0], *[[0] * 3] * 2),
    ]
    for g in garbage:
        robot.send(g)
    robot.sample(2, 0.02)
    wait_for(lambda: dev.counters["accepted"] == 1, "the good packet")
    wait_for(lambda: dev.counters["packets"] == len(garbage) + 1, "all packets")
    assert dev.counters["malformed"] == len(garbage)
    assert sum(dev.malformed_reasons.values()) == len(garbage)
    assert dev.read().t == 0.02 and dev.status is DeviceStatus.OK


def test_nan_values_arrive_as_an_invalid_sample(rig) -> None:
    dev, robot = rig
    robot.sample(1, 0.01, pos=(math.nan, 0.0))
    wait_for(lambda: dev.read() is not None, "sample")
    assert not dev.read().valid


def test_peer_restart_resyncs_and_time_keeps_increasing(rig) -> None:
    dev, robot = rig
    robot.sample(1000, 50.0)
    wait_for(lambda: dev.counters["accepted"] == 1, "first")
    first_rx = dev.read().rx
    for k in range(20):  # the robot restarted: seq and clock from zero, at its own pace
        robot.sample(k, 0.01 * k)
        time.sleep(0.01)
    wait_for(lambda: dev.counters["packets"] == 21, "all")
    assert dev.counters["resyncs"] == 1
    assert dev.counters["accepted"] == 1 + 20 - (RESTART_RUN - 1)  # a run of 8 confirmed it
    last = dev.read()
    assert last.extra["seq"] == 19.0
    # our time continues by the receive time since the last sample (sample 7 of the new
    # run), then by the robot's own clock (12 more samples, 0.01 s apart)
    gap = last.t - 50.0 - 12 * 0.01
    assert 0.07 <= gap <= last.rx - first_rx - 0.12 + 1e-6


def test_peer_that_disappears_goes_stale_through_safety(rig) -> None:
    dev, robot = rig
    clock = ManualClock()
    safety = SafetyLimits(dev, clock)  # already open: the watchdog starts at first use
    for k in range(1, 4):
        robot.sample(k, 0.01 * k)
        wait_for(lambda k=k: dev.counters["accepted"] == k, "sample")
        clock.advance(0.01)
        safety.read()
    sent = safety.command(Command(force=np.array([9.0, 0.0])))
    assert sent.force.tolist() == [3.0, 0.0]
    robot.close()  # the robot is gone
    for _ in range(20):
        clock.advance(0.01)
        safety.read()
    assert safety.stale
    sent = safety.command(Command(force=np.array([1.0, 1.0])))
    assert sent.force is None and sent.damping.tolist() == [0.2, 0.2]
    wait_for(lambda: dev.status is DeviceStatus.STALE, "device-side stale status")
    assert dev._cmd[0] is sent  # the thread now repeats the safe command


def test_close_is_idempotent_and_sends_safe_command(rig) -> None:
    dev, robot = rig
    robot.sample(1, 0.01)
    wait_for(lambda: dev.counters["accepted"] == 1, "sample")
    dev.command(Command(force=np.array([1.0, 1.0])))
    dev.close()
    dev.close()
    assert dev.status is DeviceStatus.CLOSED and dev.local_address is None
    seen = []
    robot.sock.settimeout(0.2)
    try:
        while True:
            seen.append(decode_command(robot.sock.recvfrom(4096)[0])[2])
    except TimeoutError:
        pass
    except OSError:
        pass
    assert seen and seen[-1].force is None and seen[-1].damping.tolist() == [0.2, 0.2]


def test_fixed_robot_address_gets_commands_before_any_sample() -> None:
    robot_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    robot_sock.bind(("127.0.0.1", 0))
    robot_sock.settimeout(2.0)
    dev = UDPDevice(PROFILE, robot=robot_sock.getsockname(), rate_hz=200.0)
    dev.open()
    try:
        seq, _, cmd = decode_command(robot_sock.recvfrom(4096)[0])
        assert cmd.is_safe()
    finally:
        dev.close()
        robot_sock.close()


def test_loopback_robot_follows_commands_and_trips_its_own_watchdog() -> None:
    from devices.udp_robot import LoopbackRobot

    dev = UDPDevice(PROFILE, rate_hz=200.0)
    dev.open()
    robot = LoopbackRobot(dev.local_address, n_dof=2, rate_hz=200.0, watchdog_s=0.05)
    try:
        robot.start()
        wait_for(lambda: dev.read() is not None, "robot samples")
        push = Command(force=np.array([1.0, -1.0]), damping=np.array([0.1, 0.1]))

        def moving() -> bool:
            dev.read()  # as the game does every tick: read, then command
            dev.command(push)
            return robot.x[0] > 0.001 and robot.x[1] < -0.001

        wait_for(moving, "the robot moving")
        assert dev.read().position[0] > 0.0
        assert robot.damping == [0.1, 0.1]
        dev.close()  # the game goes away: the robot's watchdog stops the force
        wait_for(lambda: robot.counters["watchdog_trips"] >= 1, "robot watchdog")
        assert robot.force == [0.0, 0.0] and robot.damping == [1.0, 1.0]
    finally:
        robot.stop()
        dev.close()


def test_queue_hands_samples_out_in_order_and_drops_the_oldest() -> None:
    dev = UDPDevice(PROFILE, rate_hz=100.0, queue=4)
    dev.open()
    robot = FakeRobot(dev.local_address)
    try:
        for seq in range(1, 7):
            robot.sample(seq, seq * 0.01)
        wait_for(lambda: dev.counters["accepted"] == 6, "six samples")
        got = [dev.read().extra["seq"] for _ in range(6)]
        assert got == [3.0, 4.0, 5.0, 6.0, 6.0, 6.0]  # a burst of ticks, then repeats
    finally:
        dev.close()
        robot.close()
    with pytest.raises(ValueError, match="queue"):
        UDPDevice(PROFILE, queue=0)


def _robot_socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(2.0)
    return sock


def _drain(sock: socket.socket) -> None:
    """Throw away every datagram already waiting at ``sock``."""
    sock.setblocking(False)
    with contextlib.suppress(BlockingIOError):
        while True:
            sock.recvfrom(4096)
    sock.settimeout(2.0)


def _forces_until(sock: socket.socket, stop: Callable[[Command], bool]) -> list[Command]:
    out = []
    while True:
        cmd = decode_command(sock.recvfrom(4096)[0])[2]
        out.append(cmd)
        if stop(cmd):
            return out


def _fresh(dev: UDPDevice) -> None:
    """Read until a young sample is the one the next command is computed from."""
    wait_for(lambda: dev.read() is not None and dev.receive_clock() - dev.read().rx < 0.002,
             "a young sample")  # fmt: skip


def test_queued_commands_each_go_out_in_order() -> None:
    # a frame's burst of 4 ticks sets 4 commands within microseconds; with
    # queue=4 every one of them reaches the robot, oldest first (the command rate
    # is 5 control rates here, so that the last one still leaves young enough)
    robot = _robot_socket()
    dev = UDPDevice(PROFILE, robot=robot.getsockname(), rate_hz=1000.0, control_hz=200.0, queue=4)
    dev.open()
    try:
        with Streamer(robot, dev.local_address):
            _fresh(dev)
            burst = [Command(force=np.array([0.1 * k, 0.0])) for k in range(1, 5)]
            for cmd in burst:
                dev.command(cmd)
            got = _forces_until(robot, lambda c: c.force is not None and c.force[0] == 0.4)
        forces = [round(c.force[0], 3) for c in got if c.force is not None]
        distinct = [f for i, f in enumerate(forces) if i == 0 or f != forces[i - 1]]
        assert distinct == [0.1, 0.2, 0.3, 0.4]
    finally:
        dev.close()
        robot.close()


def test_a_queued_command_whose_sample_got_old_gives_way_to_a_newer_one() -> None:
    # at the control rate, the 4th command of a burst would leave 3-4 periods after
    # its sample: the thread skips what is too old and sends the newest instead
    robot = _robot_socket()
    dev = UDPDevice(PROFILE, robot=robot.getsockname(), rate_hz=200.0, queue=8)
    dev.open()
    try:
        with Streamer(robot, dev.local_address):
            _fresh(dev)
            for k in range(1, 9):
                dev.command(Command(force=np.array([0.1 * k, 0.0])))
            wait_for(lambda: not dev._cmds, "the queue sent or skipped")
        assert dev.counters["skipped"] >= 1
    finally:
        dev.close()
        robot.close()


def test_a_passive_command_pre_empts_queued_forces() -> None:
    robot = _robot_socket()
    dev = UDPDevice(PROFILE, robot=robot.getsockname(), rate_hz=50.0, queue=8)
    dev.open()
    try:
        with Streamer(robot, dev.local_address):
            _fresh(dev)
            for k in range(1, 9):
                dev.command(Command(force=np.array([0.1 * k, 0.0])))
            dev.command(Command(damping=np.array([0.2, 0.2])))  # e.g. the gate's safe command
            got = _forces_until(robot, lambda c: c.force is None and c.damping is not None)
        # at most the one force popped before the passive command arrived went out
        assert len([c for c in got if c.force is not None]) <= 2
        later = [decode_command(robot.recvfrom(4096)[0])[2] for _ in range(3)]
        assert all(c.force is None and c.damping.tolist() == [0.2, 0.2] for c in later)
    finally:
        dev.close()
        robot.close()


def test_a_silent_game_gets_the_safe_command_not_its_last_force() -> None:
    # a hung game loop while the robot streams on: the device thread's heartbeat
    # must not keep the force alive (the game watchdog, stale_after_s)
    robot = _robot_socket()
    dev = UDPDevice(PROFILE, robot=robot.getsockname(), rate_hz=200.0)  # stale_after 0.1 s
    dev.open()
    try:
        with Streamer(robot, dev.local_address):
            _fresh(dev)
            dev.command(Command(force=np.array([1.0, 0.0])))
            _forces_until(robot, lambda c: c.force is not None)  # it went out
            wait_for(lambda: dev.counters["game_silent"] == 1, "the game watchdog")
            _drain(robot)  # what went out before the game watchdog tripped
            later = [decode_command(robot.recvfrom(4096)[0])[2] for _ in range(3)]
            assert all(c.force is None for c in later)
            assert later[-1].damping.tolist() == [0.2, 0.2]  # the profile's safe command
            _fresh(dev)
            dev.command(Command(force=np.array([0.5, 0.0])))  # the game is back
            back = _forces_until(robot, lambda c: c.force is not None)
        assert back[-1].force.tolist() == [0.5, 0.0]  # PROFILE has no resume ramp
    finally:
        dev.close()
        robot.close()


def test_after_a_silent_spell_the_force_ramps_up_from_zero() -> None:
    robot = _robot_socket()
    profile = dataclasses.replace(PROFILE, resume_ramp_s=30.0)  # far longer than the test
    dev = UDPDevice(profile, robot=robot.getsockname(), rate_hz=200.0)
    dev.open()
    push = Command(force=np.array([2.0, -1.0]))
    try:
        streamer = Streamer(robot, dev.local_address).__enter__()
        _fresh(dev)
        dev.command(push)
        first = _forces_until(robot, lambda c: c.force is not None)[-1]
        assert first.force.tolist() == [2.0, -1.0]  # no spell yet: no ramp
        wait_for(lambda: dev.counters["game_silent"] == 1, "the game falls silent")
        _drain(robot)  # the commands sent before it
        ramped = []
        while len(ramped) < 5:  # the game is back, reading and commanding every tick
            dev.read()
            dev.command(push)
            cmd = decode_command(robot.recvfrom(4096)[0])[2]
            if cmd.force is not None:
                ramped.append(cmd.force.tolist())
        streamer.stop()
        assert all(0.0 <= f[0] < 2.0 and f[1] == -f[0] / 2 for f in ramped)
        assert [f[0] for f in ramped] == sorted(f[0] for f in ramped)
    finally:
        dev.close()
        robot.close()


def test_repeated_timestamps_are_never_new(rig) -> None:
    dev, robot = rig
    for seq in range(1, 6):
        robot.sample(seq, 1.0)  # a robot clock that stands still
    wait_for(lambda: dev.counters["packets"] == 5, "samples")
    assert dev.counters["accepted"] == 1 and dev.counters["backward_time"] == 4
    assert dev.read().t == 1.0  # not advanced: the watchdog sees no fresh data
