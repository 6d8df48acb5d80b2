"""Which robot samples are new (devices.udp.SampleOrder), without sockets or clocks.

Each test feeds (sequence number, robot time, receive time, checksum) as a
robot and a network would produce them and checks what the device accepts
and which time it gives the samples, against values worked out by hand:
a frozen or replayed datagram is never new, time never goes back, and a
restart or clock step is followed only when it looks like a live robot,
its time continued by the receive time elapsed (nothing invented).
"""

from __future__ import annotations

import collections

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from devices.udp import (
    RESTART_RUN,
    RESTART_SEQ_MAX,
    SPELL_QUIET_S,
    SampleOrder,
)

P = 1.0 / 300.0  # the control period and the robot's sample period, s
KEYS = ("duplicates", "out_of_order", "backward_time", "malformed", "resyncs")


class Robot:
    """Packets of a robot streaming at 300 Hz, with their receive times."""

    def __init__(self) -> None:
        self.counters = dict.fromkeys(KEYS, 0)
        self.reasons: dict[str, int] = {}
        self.events: collections.deque = collections.deque()
        self.order = SampleOrder(self.counters, self.reasons, self.events, P)
        self.rx = 100.0  # receive clock, s

    def admit(self, seq: int, t: float, *, dt: float = P, check: int | None = None):
        self.rx += dt
        return self.order.admit(seq, t, self.rx, seq * 7919 if check is None else check)

    def stream(self, first: int, n: int, t0: float) -> list[float | None]:
        return [self.admit(first + k, t0 + k * P) for k in range(n)]

    def kinds(self) -> list[str]:
        out = [k for k, _ in self.events]
        self.events.clear()
        return out


@pytest.fixture
def robot() -> Robot:
    return Robot()


def test_a_steady_stream_keeps_the_robots_own_times(robot: Robot) -> None:
    got = robot.stream(1, 10, 5.0)
    assert got == [5.0 + k * P for k in range(10)]
    assert robot.counters == dict.fromkeys(KEYS, 0)


def test_a_frozen_datagram_is_never_new(robot: Robot) -> None:
    robot.stream(1, 5, 0.0)
    frozen = [robot.admit(5, 4 * P, check=5 * 7919) for _ in range(50)]
    assert frozen == [None] * 50
    assert robot.counters["duplicates"] == 50 and robot.counters["resyncs"] == 0
    assert robot.kinds() == ["sample_repeated"]  # one event for the spell
    robot.admit(6, 5 * P, dt=SPELL_QUIET_S)  # the robot is back
    robot.order.check_spells(robot.rx + SPELL_QUIET_S)
    kinds = [(k, d.get("count")) for k, d in robot.events]
    assert kinds == [("sample_repeated_end", 50)]


def test_the_same_sequence_number_with_a_new_time_is_not_new(robot: Robot) -> None:
    robot.stream(1, 5, 0.0)
    assert robot.admit(5, 1.0, check=1) is None
    assert robot.counters["duplicates"] == 1


def test_a_burst_of_replayed_datagrams_never_gets_in(robot: Robot) -> None:
    robot.stream(1, 100, 0.0)
    # 20 of its datagrams from 60 periods ago, sent again within 20 microseconds
    replay = [robot.admit(40 + k, (39 + k) * P, dt=1e-6, check=(40 + k) * 7919) for k in range(20)]
    assert replay == [None] * 20
    assert robot.counters["resyncs"] == 0
    # low sequence numbers and increasing times, but far more robot time than receive time
    burst = [robot.admit(1 + k, k * P, dt=1e-6, check=k) for k in range(20)]
    assert burst == [None] * 20 and robot.counters["resyncs"] == 0


def test_a_replay_of_the_previous_run_after_a_restart_is_never_new(robot: Robot) -> None:
    first = [(1 + k, k * P) for k in range(100)]
    for seq, t in first:
        robot.admit(seq, t)
    robot.rx += 0.05  # the robot restarts: numbering and clock from the start
    for k in range(40):
        robot.admit(1 + k, k * P, check=10_000 + k)
    assert robot.counters["resyncs"] == 1
    # its first run's packets 41.. look newer than the new run's 40 and close in time
    replay = [robot.admit(seq, t, dt=1e-6) for seq, t in first[40:60]]
    assert replay == [None] * 20


def test_backward_time_with_newer_numbers_is_rejected_counted_and_never_a_restart(
    robot: Robot,
) -> None:
    robot.stream(1, 50, 10.0)
    last = 10.0 + 49 * P
    back = [robot.admit(51 + k, last - 1.0 + k * P) for k in range(3 * RESTART_RUN)]
    assert back == [None] * (3 * RESTART_RUN)
    assert robot.counters["backward_time"] == 3 * RESTART_RUN
    assert robot.counters["resyncs"] == 0
    events = list(robot.events)
    assert [k for k, _ in events] == ["time_backward"]
    assert events[0][1]["by_s"] == pytest.approx(1.0)  # the first one: 1 s behind
    # the robot's clock is right again: accepted, time moving forward
    t = robot.admit(51 + 3 * RESTART_RUN, last + P)
    assert t == pytest.approx(last + P)


def test_a_restart_is_followed_after_a_paced_run_and_continues_by_receive_time(
    robot: Robot,
) -> None:
    robot.stream(1, 200, 50.0)
    last_t, last_rx = robot.order.last_t, robot.order.last_rx
    robot.rx += 0.1  # 0.1 s without samples, then a restart from 1 at robot time 0
    got = [robot.admit(1 + k, k * P, check=-k) for k in range(RESTART_RUN + 2)]
    assert got[: RESTART_RUN - 1] == [None] * (RESTART_RUN - 1)
    assert robot.counters["out_of_order"] == RESTART_RUN - 1
    assert robot.counters["resyncs"] == 1
    # the confirming packet (the 8th) lands at the last time plus the receive time since
    rx_8th = last_rx + 0.1 + RESTART_RUN * P
    assert got[RESTART_RUN - 1] == pytest.approx(last_t + (rx_8th - last_rx), abs=1e-9)
    # then the robot's own steps
    assert got[RESTART_RUN] - got[RESTART_RUN - 1] == pytest.approx(P, abs=1e-12)
    assert [k for k, _ in robot.events] == ["robot_restart"]


def test_a_restart_must_number_from_a_low_value(robot: Robot) -> None:
    robot.stream(RESTART_SEQ_MAX + 5000, 100, 0.0)
    high = [robot.admit(RESTART_SEQ_MAX + k, k * P, check=-k) for k in range(3 * RESTART_RUN)]
    assert high == [None] * (3 * RESTART_RUN) and robot.counters["resyncs"] == 0


def test_a_clock_step_forward_is_followed_after_a_paced_run(robot: Robot) -> None:
    robot.stream(1, 20, 0.0)
    last_t = robot.order.last_t
    step = [robot.admit(21 + k, 1000.0 + k * P) for k in range(RESTART_RUN + 1)]
    assert step[: RESTART_RUN - 1] == [None] * (RESTART_RUN - 1)
    assert robot.reasons["timestamp_jump"] == RESTART_RUN - 1
    # re-based: RESTART_RUN periods of receive time after the last accepted sample
    assert step[RESTART_RUN - 1] == pytest.approx(last_t + RESTART_RUN * P, abs=1e-9)
    assert step[RESTART_RUN] == pytest.approx(last_t + (RESTART_RUN + 1) * P, abs=1e-9)


def test_one_datagram_from_the_far_future_is_malformed_and_changes_nothing(robot: Robot) -> None:
    robot.stream(1, 10, 0.0)
    assert robot.admit(11, 1e300) is None
    assert robot.reasons == {"timestamp_jump": 1}
    assert robot.admit(12, 10 * P) == pytest.approx(10 * P)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(0, 3000),  # sequence number
            st.floats(-10.0, 10.0, allow_nan=False),  # robot time
            st.floats(0.0, 0.02),  # receive time step
            st.integers(0, 3),  # checksum
        ),
        max_size=120,
    )
)
def test_accepted_times_only_move_forward_and_no_packet_is_new_twice(packets) -> None:
    r = Robot()
    times: list[float] = []
    taken: set[tuple[int, int]] = set()
    for seq, t, dt, check in packets:
        before = r.counters["resyncs"]
        got = r.admit(seq, t, dt=dt, check=check)
        if got is None:
            continue
        assert (seq, check) not in taken
        taken.add((seq, check))
        if times:
            assert got > times[-1]
        # the robot's time plus an offset that moves only at a re-base
        if r.counters["resyncs"] == before:
            assert got - t == pytest.approx(r.order.offset, abs=1e-9)
        times.append(got)
