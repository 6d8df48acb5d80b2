"""UDP peer pinning, timestamp jumps, floods and address checks.

All traffic is loopback and bounded: a few hundred datagrams per test, with
liveness waits (never timing assertions).
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable

import numpy as np
import pytest

from devices.base import Command, DeviceProfile
from devices.registry import DeviceOptionError, device_entry
from devices.safety import SafetyLimits
from devices.udp import RESTART_RUN, UDPDevice, check_host, encode_sample
from game.runtime.loop import ManualClock

PROFILE = DeviceProfile(
    n_dof=2, max_force=3.0, max_force_rate=1e6, damping_range=(0.0, 1.0), safe_damping=0.2,
    stale_after_s=0.1, resume_ramp_s=0.0,
)  # fmt: skip
DT = 1.0 / 200.0
Z = np.zeros(2)


def wait_for(cond: Callable[[], bool], what: str, timeout: float = 5.0) -> None:
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, f"timed out waiting for {what}"
        time.sleep(0.001)


def endpoint() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    return sock


def sample(seq: int, t: float, x: float = 0.0) -> bytes:
    return encode_sample(seq, t, [x, -x], Z, Z)


def received(sock: socket.socket, wait_s: float = 0.1, most: int = 10) -> int:
    """How many datagrams (up to ``most``) reach ``sock`` within ``wait_s`` each."""
    sock.settimeout(wait_s)
    count = 0
    try:
        while count < most:
            sock.recvfrom(4096)
            count += 1
    except TimeoutError:
        pass
    return count


class Rig:
    """A UDP device behind the safety gate on a manual clock, plus a robot socket."""

    def __init__(self, robot_option: bool = False) -> None:
        self.robot = endpoint()
        robot = self.robot.getsockname() if robot_option else None
        self.dev = UDPDevice(PROFILE, rate_hz=200.0, control_hz=200.0, robot=robot)
        self.clock = ManualClock()
        self.gate = SafetyLimits(self.dev, self.clock)
        self.gate.open()
        self.seq = 0

    @property
    def address(self) -> tuple[str, int]:
        return self.dev.local_address

    def tick(
        self, t: float | None = None, extra: Callable[[], None] | None = None, pace: bool = False
    ) -> Command:
        """The robot sends its next sample (time ``t``), the game ticks once on it;
        ``pace``: one sample period (``DT``) of wall time after the last one, as a live
        robot does."""
        self.seq += 1
        before = self.dev.counters["packets"]
        if pace:
            time.sleep(DT)
        if extra is not None:
            extra()
        self.robot.sendto(sample(self.seq, self.seq * DT if t is None else t), self.address)
        wait_for(lambda: self.dev.counters["packets"] > before and self._seen(), "the sample")
        self.clock.advance(DT)
        self.gate.read_batch()
        return self.gate.command(Command(force=np.array([1.0, 1.0])))

    def _seen(self) -> bool:
        c = self.dev.counters
        done = c["accepted"] + c["malformed"] + c["out_of_order"]
        return done + c["duplicates"] + c["backward_time"] >= self.seq

    def close(self) -> None:
        self.gate.close()
        self.robot.close()


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def test_the_first_sender_is_pinned_and_a_spoofer_is_counted_and_dropped(rig: Rig) -> None:
    spoofer = endpoint()
    try:
        for _ in range(5):
            rig.tick()
        assert rig.dev.peer == rig.robot.getsockname()
        assert rig.dev.peer_source == "first sender"
        # well-formed samples from another port, with newer sequence numbers and times
        for k in range(20):
            spoofer.sendto(sample(10_000 + k, 1000.0 + k, x=0.9), rig.address)
        wait_for(lambda: rig.dev.counters["foreign"] == 20, "the spoofed datagrams")
        for _ in range(5):
            rig.tick()
        assert rig.dev.counters["accepted"] == 10
        assert rig.gate.counters["fresh_samples"] == 10
        assert rig.dev.read().position.tolist() == [0.0, 0.0]  # never the spoofer's
        assert rig.dev.peer == rig.robot.getsockname()
        # the commands keep going to the robot, none to the spoofer
        assert received(spoofer) == 0
        assert received(rig.robot) > 0
    finally:
        spoofer.close()


def test_the_robot_option_pins_samples_to_that_address_before_any_sample() -> None:
    r = Rig(robot_option=True)
    other = endpoint()
    try:
        assert r.dev.peer_source == "robot option"
        for k in range(10):
            other.sendto(sample(k + 1, (k + 1) * DT), r.address)
        wait_for(lambda: r.dev.counters["foreign"] == 10, "the foreign datagrams")
        assert r.dev.counters["accepted"] == 0 and r.dev.read() is None
        for _ in range(3):
            r.tick()
        assert r.dev.counters["accepted"] == 3
    finally:
        other.close()
        r.close()


def test_a_robot_host_name_resolves_to_the_address_samples_come_from() -> None:
    robot = endpoint()
    dev = UDPDevice(PROFILE, robot=("localhost", robot.getsockname()[1]))
    dev.open()
    try:
        assert dev.peer == ("127.0.0.1", robot.getsockname()[1])
        robot.sendto(sample(1, 0.01), dev.local_address)
        wait_for(lambda: dev.counters["accepted"] == 1, "the robot's sample")
    finally:
        dev.close()
        robot.close()


def test_one_datagram_from_the_far_future_is_malformed_not_a_lost_signal(rig: Rig) -> None:
    for _ in range(20):
        rig.tick()
    rig.tick(t=1e300)
    after = [rig.tick() for _ in range(40)]
    assert rig.dev.malformed_reasons.get("timestamp_jump") == 1
    assert rig.gate.counters["fresh_samples"] == 60
    assert rig.gate.counters["stale_episodes"] == 0
    assert all(c.force is not None for c in after)  # no safe command: the data kept flowing


def test_a_real_clock_step_of_the_robot_is_followed_after_a_run(rig: Rig) -> None:
    for _ in range(20):
        rig.tick(pace=True)
    base = rig.seq * DT
    last_rx = rig.dev.read().rx
    for k in range(1, 3 * RESTART_RUN):
        rig.tick(t=base + 1000.0 + k * DT, pace=True)  # the robot's clock stepped by 1000 s
    assert rig.dev.malformed_reasons["timestamp_jump"] == RESTART_RUN - 1
    assert rig.dev.counters["resyncs"] == 1
    first = rig.dev.counters["accepted"]
    assert first == 20 + 3 * RESTART_RUN - 1 - (RESTART_RUN - 1)
    newest = rig.dev.read()
    assert newest.t < base + 1.0  # re-based: our time continues where it was
    # by the receive time elapsed (at least the RESTART_RUN paced periods of the run),
    # then by the robot's clock
    after = 2 * RESTART_RUN  # samples after the one that confirmed the step
    gap = newest.t - base - after * DT
    assert RESTART_RUN * DT <= gap <= newest.rx - last_rx - after * DT + 1e-6
    # everything from the re-base on was fresh again
    assert rig.gate.counters["fresh_samples"] == first


def test_a_burst_of_jumped_samples_is_never_taken_for_a_clock_step(rig: Rig) -> None:
    for _ in range(20):
        rig.tick()
    base = rig.seq * DT
    for k in range(1, 3 * RESTART_RUN):
        rig.tick(t=base + 1000.0 + k * 0.1)  # 0.1 s of robot time per sample, sent at once
    assert rig.dev.counters["resyncs"] == 0
    assert rig.dev.malformed_reasons["timestamp_jump"] == 3 * RESTART_RUN - 1
    assert rig.gate.counters["fresh_samples"] == 20


def test_a_flood_from_a_foreign_port_does_not_pause_the_session(rig: Rig) -> None:
    flooder = endpoint()
    counter = [0]

    def flood() -> None:
        for _ in range(50):
            counter[0] += 1
            flooder.sendto(sample(counter[0], 1e6 + counter[0]), rig.address)

    try:
        rig.tick()  # the robot is pinned first
        late_before = rig.gate.counters["gap_safe_commands"]
        sent = [rig.tick(extra=flood) for _ in range(200)]  # 10^4 flood datagrams
        wait_for(lambda: rig.dev.counters["foreign"] == counter[0], "the flood")
        assert counter[0] == 10_000
        assert rig.gate.counters["stale_episodes"] == 0
        assert rig.gate.counters["fresh_samples"] == 201
        # force on every tick, except where this test process itself was slow between
        # the sample's arrival and the command (wall-clock age past 3 periods on a
        # loaded machine): the gate's sample-age check, never the flood
        safe = sum(c.force is None for c in sent)
        assert safe == rig.gate.counters["gap_safe_commands"] - late_before <= 10, safe
    finally:
        flooder.close()


@pytest.mark.parametrize(
    "raw",
    ["robot=256.1.1.1:5", "robot=1.2.3:5", "robot=bad_host!:5", "robot=-x:5", "host=999.0.0.1"],
)
def test_invalid_addresses_are_refused(raw: str) -> None:
    key, _, value = raw.partition("=")
    with pytest.raises(DeviceOptionError, match="not a valid"):
        device_entry("udp").parse_options({key: value})


def test_valid_addresses_pass() -> None:
    opts = device_entry("udp").parse_options({"robot": "localhost:5", "host": "0.0.0.0"})
    assert opts["robot"] == ("localhost", 5)
    assert check_host("192.168.1.20") == "192.168.1.20"
    assert check_host("robot-1.lab.example") == "robot-1.lab.example"
    with pytest.raises(ValueError, match="robot host"):
        UDPDevice(PROFILE, robot=("256.0.0.1", 5))
