"""End to end: a game session on a UDP robot that vanishes and comes back.

The session must pause with its stale message, the robot must receive only
safe commands while paused, and the game resumes (assistance ramping up)
once samples flow again. Nothing raises.
"""

from __future__ import annotations

import socket
import time

import numpy as np

# imported by name: levels/__init__.py registers the games only when imported itself
import levels.mirror_square  # noqa: E402, F401
from devices.udp import decode_command, encode_sample
from game.runtime.build import build_session
from game.runtime.loop import ManualClock
from game.runtime.options import SessionOptions
from game.runtime.session import STALE_MESSAGE
from levels.base import NO_INPUT  # noqa: E402


def drain(sock: socket.socket) -> list:
    out = []
    sock.setblocking(False)
    try:
        while True:
            out.append(decode_command(sock.recv(4096))[2])
    except BlockingIOError:
        pass
    return out


def test_session_pauses_on_a_lost_robot_and_resumes() -> None:
    clock = ManualClock()
    options = SessionOptions(
        game="mirror-square",
        device="udp",
        device_options={"port": "0", "rate": "240"},
        record=False,
        seed=3,
    )
    session = build_session(options, clock=clock)
    dev = session.device.inner
    n = dev.profile.n_dof
    dt = session.dt
    robot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    robot.bind(("127.0.0.1", 0))
    seq = 0

    def robot_tick(send: bool) -> None:
        nonlocal seq
        if send:
            seq += 1
            x = 0.01 * np.sin(seq * dt * np.ones(n))
            robot.sendto(encode_sample(seq, seq * dt, x, np.zeros(n), np.zeros(n)),
                         dev.local_address)  # fmt: skip
            end = time.monotonic() + 5.0
            while dev.counters["accepted"] < seq:  # liveness wait for the device thread
                assert time.monotonic() < end, "sample did not arrive"
                time.sleep(0.001)
        clock.advance(dt)
        session.tick(NO_INPUT)

    try:
        for _ in range(60):
            robot_tick(True)
        assert session.paused is None and session.samples > 0
        # the robot vanishes (cable pulled): no samples for 0.5 s
        for _ in range(120):
            robot_tick(False)
        assert session.paused == STALE_MESSAGE
        assert session.device.stale
        time.sleep(0.05)  # let the device thread send a few heartbeats
        cmds = drain(robot)
        assert cmds, "the robot got no commands"
        assert all(c.force is None and c.position is None for c in cmds[-3:])
        # it comes back
        for _ in range(10):
            robot_tick(True)
        assert session.paused is None and not session.device.stale
        assert 0.0 <= session.device.assistance_scale < 1.0  # the resume ramp is running
        summary = session.finish("complete")
        assert summary["game"] == "mirror-square"
    finally:
        robot.close()
    assert dev.status.value == "closed"


def test_a_burst_of_ticks_gets_one_fresh_sample_each_by_default() -> None:
    # the app runs a frame's ticks back to back; a 240 Hz robot's 4 samples of that
    # frame must reach the 4 ticks in order, not the newest one 4 times
    clock = ManualClock()
    options = SessionOptions(
        game="mirror-square", device="udp", device_options={"port": "0"}, record=False, seed=3
    )
    session = build_session(options, clock=clock)
    dev = session.device.inner
    assert dev.queue == session.steps_per_frame == 4
    n, dt = dev.profile.n_dof, session.dt
    robot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    robot.bind(("127.0.0.1", 0))
    try:
        seq = 0
        for _frame in range(5):
            for _ in range(4):  # the robot streams at the control rate
                seq += 1
                z = np.zeros(n)
                robot.sendto(encode_sample(seq, seq * dt, z, z, z), dev.local_address)
            end = time.monotonic() + 5.0
            while dev.counters["accepted"] < seq:  # liveness wait for the device thread
                assert time.monotonic() < end, "samples did not arrive"
                time.sleep(0.001)
            for _ in range(session.steps_per_frame):  # one frame's burst of ticks
                clock.advance(dt)
                session.tick(NO_INPUT)
        session.finish("complete")
    finally:
        robot.close()
    # every tick read the next sample in order (latest-only would give 5 fresh ones:
    # one per burst), unless it had waited 2 control periods (a loaded machine)
    counters = session.device.counters
    assert counters["fresh_samples"] + counters["device.late_samples"] == 20
    assert counters["fresh_samples"] > 5
    assert session.samples == 20
