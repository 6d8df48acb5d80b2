"""The wire measurement, short (``make soak`` runs 100 stops per rate, quiet and loaded).

A real session (``--device udp``, a game that asks for force every tick)
against ``wire_robot.py`` in its own process, which knows only
docs/protocols.md and time-stamps at its socket. Six stops per rate: silence,
a frozen datagram, a replayed burst, backward time stamps, then a long
silence and a frozen datagram again; two of the resumes are restarts.

What must hold by construction, whatever the machine's load: no command with
force or stiffness reaches the robot more than 3 control periods after its
last new sample. The rest (the safe command arriving in each stop, the
counters and events the session records) is checked for presence only, not
for timing.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import wire_harness  # noqa: E402

STOPS = 6


def _check(res: wire_harness.WireResult) -> None:
    assert res.late == 0, res.line()
    assert res.stops == STOPS, res.line()
    assert res.active > 0, res.line()  # force did flow while the robot streamed
    assert len(res.safe_periods) >= STOPS - 2, res.line()  # the safe command came
    assert res.bad_commands == 0  # every command was intact (and tagged when keyed)


@pytest.mark.parametrize("hz", [240, 300, 480])
def test_no_force_reaches_the_robot_3_periods_after_its_last_sample(hz: int) -> None:
    res = wire_harness.measure(hz, STOPS)
    _check(res)
    safety = res.summary["safety"]
    # what the device saw is in the session's summary and events
    assert safety["device.duplicates"] > 0  # the frozen datagrams
    assert safety["device.backward_time"] > 0  # time only moves forward
    assert safety["device.out_of_order"] > 0  # the replayed burst
    assert safety["device.resyncs"] >= 1  # the restarts
    assert res.event_kinds.get("peer_pinned") == 1
    assert res.event_kinds.get("time_backward", 0) >= 1
    assert res.event_kinds.get("robot_restart", 0) >= 1


def test_the_same_holds_with_authenticated_packets(tmp_path: Path) -> None:
    res = wire_harness.measure(300, STOPS, key_file=wire_harness.write_key(tmp_path))
    _check(res)
    assert res.summary["safety"]["device.malformed"] == res.malformed_reasons.get(
        "timestamp_jump", 0
    )  # no packet failed its tag


def test_the_analysis_counts_late_force_and_the_safe_command() -> None:
    # a hand-made log at 100 Hz: samples at 0..0.5 s; a stop from 0.5 s
    samples = [[k * 0.01, k, "new"] for k in range(51)] + [[0.52, 50, "repeat"]]
    commands = [
        [0.505, 0x01, 1],  # force, 0.5 periods after the last sample
        [0.529, 0x08, 2],  # stiffness, 2.9 periods after
        [0.531, 0x01, 3],  # force, 3.1 periods after: late
        [0.54, 0x04, 4],  # damping only: the safe command, 4 periods after
        [0.55, 0x00, 5],
    ]
    log = {"samples": samples, "commands": commands,
           "phases": [["stream", 0.0, 0.5], ["freeze", 0.5, 0.6]]}  # fmt: skip
    res = wire_harness.analyse(log, 100)
    assert (res.active, res.late, res.stops) == (3, 1, 1)
    assert res.worst_active_periods == pytest.approx(3.1)
    assert res.safe_periods == [pytest.approx(4.0)]
