"""The gate's side of the wire: sample age from receive time, immutable hand-overs.

A sample's age counts from when it reached the machine (``Sample.rx`` on the
backend's receive clock), so a sample that waited in a queue is as old as it
is; everything the gate hands to a device is immutable memory; and a UDP
device stops the force on its own when the robot's samples stop, with the
game thread doing nothing at all (loopback, liveness waits only).
"""

from __future__ import annotations

import contextlib
import socket
import time

import numpy as np
import pytest
from devtest_helpers import Streamer, wait_for

from devices.base import Command, DeviceProfile, DeviceStatus, Sample, immutable
from devices.safety import FRESH_PERIODS, SafetyLimits, safe_command
from devices.udp import UDPDevice, decode_command, decode_sample, encode_command, encode_sample
from game.runtime.loop import ManualClock

PROFILE = DeviceProfile(
    n_dof=2, max_force=5.0, max_force_rate=1e6, damping_range=(0.0, 2.0), safe_damping=0.5,
    max_stiffness=50.0, stale_after_s=0.1, resume_ramp_s=0.0,
)  # fmt: skip
HZ = 240.0
PUSH = Command(force=np.array([1.0, -1.0]), stiffness=np.array([10.0, 10.0]))


class Stamped:
    """A backend whose samples carry receive stamps on a clock the test sets."""

    name = "stamped"
    profile = PROFILE
    control_period_s = 1.0 / HZ

    def __init__(self) -> None:
        self.rx_now = 0.0
        self.sample: Sample | None = None
        self.sent: list[Command] = []

    @property
    def status(self) -> DeviceStatus:
        return DeviceStatus.OK

    def open(self) -> None:
        pass

    def close(self) -> None:
        pass

    def receive_clock(self) -> float:
        return self.rx_now

    def read(self) -> Sample | None:
        return self.sample

    def command(self, cmd: Command) -> None:
        self.sent.append(cmd)

    def arrive(self, t: float, rx: float) -> None:
        z = [0.0, 0.0]
        self.sample = Sample.make(t, z, z, z, rx=rx)


def test_a_sample_that_waited_is_as_old_as_its_receive_time_says() -> None:
    dev = Stamped()
    clock = ManualClock()
    gate = SafetyLimits(dev, clock)
    gate.open()
    dt = 1.0 / HZ
    for k in range(1, 6):  # a steady stream, read at once
        clock.advance(dt)
        dev.rx_now = k * dt
        dev.arrive(k * dt, rx=k * dt)
        gate.read()
        assert gate.command(PUSH).force is not None
    # a sample handed out now that arrived 3 periods ago (it waited in a queue): the
    # gate's own clock says it is new, its receive time says it is too old for force
    clock.advance(dt)
    dev.rx_now = 6 * dt
    dev.arrive(6 * dt, rx=6 * dt - FRESH_PERIODS * dt)
    gate.read()
    assert gate.command(PUSH).force is None
    assert gate.counters["gap_safe_commands"] == 1 and gate.counters["fresh_samples"] == 6
    # one that waited two periods is still young enough
    clock.advance(dt)
    dev.rx_now = 7 * dt
    dev.arrive(7 * dt, rx=5 * dt)
    gate.read()
    assert gate.command(PUSH).force is not None


def test_what_the_gate_hands_over_can_never_be_made_writeable() -> None:
    dev = Stamped()
    clock = ManualClock()
    gate = SafetyLimits(dev, clock)
    gate.open()
    clock.advance(0.001)
    dev.rx_now = 0.001
    dev.arrive(0.001, rx=0.001)
    gate.read()
    sent = gate.command(Command(force=np.array([9.0, 1.0]), damping=np.array([1.0, 1.0]),
                                stiffness=np.array([5.0, 5.0]), position=np.zeros(2)))  # fmt: skip
    for arr in (sent.force, sent.damping, sent.stiffness, sent.position):
        with pytest.raises(ValueError):
            arr.flags.writeable = True
    assert sent.force.tolist() == [5.0, 1.0]
    safe = gate.command(Command.safe())
    with pytest.raises(ValueError):
        safe.damping.flags.writeable = True  # no one can zero the shared safe damping
    assert gate.command(Command.safe()).damping.tolist() == [0.5, 0.5]
    with pytest.raises(ValueError):
        safe_command(PROFILE).damping.flags.writeable = True
    with pytest.raises(ValueError):
        immutable([1.0, 2.0]).flags.writeable = True


def test_decoded_packets_are_views_of_immutable_bytes() -> None:
    z = [0.0, 0.0]
    pkt = decode_sample(bytearray(encode_sample(1, 0.0, [0.1, 0.2], z, z)), 2)
    for arr in (pkt.position, pkt.velocity, pkt.force):
        with pytest.raises(ValueError):
            arr.flags.writeable = True
    packet = encode_command(1, 0.0, Command(force=np.array([1.0, 2.0])), 2)
    cmd = decode_command(bytearray(packet))[2]
    with pytest.raises(ValueError):
        cmd.force.flags.writeable = True


def test_the_gate_hands_on_the_backends_events_and_counters() -> None:
    class Eventful(Stamped):
        counters = {"packets": 3}

        def __init__(self) -> None:
            super().__init__()
            self.pending = [("peer_pinned", {"source": "first sender"})]

        def drain_events(self) -> list[tuple[str, dict]]:
            out, self.pending = self.pending, []
            return out

    dev = Eventful()
    clock = ManualClock()
    gate = SafetyLimits(dev, clock)
    gate.open()
    gate.read()
    clock.advance(1.0)
    gate.read()  # waiting for the first sample long enough: the gate's event
    kinds = [k for k, _ in gate.drain_events()]
    assert kinds == ["peer_pinned", "device_waiting"]  # the backend's first
    assert gate.drain_events() == []
    assert gate.counters["device.packets"] == 3 and "reads" in gate.counters


def _robot() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(2.0)
    return sock


def test_the_device_thread_stops_the_force_while_the_game_thread_sleeps() -> None:
    # the game reads once and commands force once, then never runs again; the robot
    # streams for a while and stops: the force must stop without any game call
    robot = _robot()
    dev = UDPDevice(PROFILE, robot=robot.getsockname(), rate_hz=HZ, control_hz=HZ)
    dev.open()
    try:
        with Streamer(robot, dev.local_address):
            wait_for(lambda: dev.read() is not None and dev.receive_clock() - dev.read().rx < 0.002,
                     "a young sample")  # fmt: skip
            dev.command(PUSH)

            def force_at_robot() -> bool:
                return decode_command(robot.recvfrom(4096)[0])[2].force is not None

            wait_for(force_at_robot, "the force at the robot")
        # the stream stopped; the game thread is "late" for good
        while decode_command(robot.recvfrom(4096)[0])[2].force is not None:
            pass
        later = [decode_command(robot.recvfrom(4096)[0])[2] for _ in range(5)]
        assert all(c.force is None and c.stiffness is None for c in later)
        assert later[-1].damping.tolist() == [0.5, 0.5]
        assert dev.counters["age_stops"] + dev.counters["age_safe"] >= 1
    finally:
        dev.close()
        robot.close()


def test_a_frozen_robot_gets_the_safe_command_and_keeps_getting_it() -> None:
    robot = _robot()
    dev = UDPDevice(PROFILE, robot=robot.getsockname(), rate_hz=HZ, control_hz=HZ)
    clock = ManualClock()
    gate = SafetyLimits(dev, clock)
    gate.open()
    z = [0.0, 0.0]
    try:
        with Streamer(robot, dev.local_address) as stream:
            wait_for(lambda: (gate.read() is not None and gate.command(PUSH).force is not None),
                     "force while the robot streams")  # fmt: skip
        seq = stream.sent + 10
        wait_for(lambda: dev.counters["packets"] >= stream.sent, "the stream")
        dev.read_batch()
        last = encode_sample(seq, dev.read().t + 0.001, z, z, z)
        robot.sendto(last, dev.local_address)
        wait_for(lambda: dev.read().extra.get("seq") == seq, "the last datagram")
        for _ in range(200):  # the robot repeats it, byte for byte
            robot.sendto(last, dev.local_address)
        wait_for(lambda: dev.counters["duplicates"] >= 200, "the frozen datagrams")
        time.sleep(10 * FRESH_PERIODS / HZ)  # well past 3 periods since the last new sample
        robot.setblocking(False)
        with contextlib.suppress(BlockingIOError):
            while True:  # what went out before
                robot.recvfrom(4096)
        robot.settimeout(2.0)
        later = [decode_command(robot.recvfrom(4096)[0])[2] for _ in range(10)]
        assert all(c.force is None for c in later)
        for _ in range(3):
            clock.advance(1.0 / HZ)
            gate.read()
            assert gate.command(PUSH).force is None  # the gate agrees: nothing fresh
    finally:
        gate.close()
        robot.close()
