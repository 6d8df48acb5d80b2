"""Wire safety on the two-tool path: ring-wire against a two-tool robot in its own process.

The measurement of ``test_soak_wire.py`` for ring-wire's real path (UDP v2,
two tool poses with a grasp DOF each in, a wrench per tool out, 480 Hz):
``wire_tools_robot.py`` (standard library only, written from
docs/protocols.md, time-stamping at its socket) follows the scripted
demonstration on springs and stops six times while the right tool carries
the ring (silence, a frozen datagram, a replayed burst, backward time
stamps, a long silence, a frozen datagram again; two resumes are restarts),
with authenticated packets both ways.

What must hold whatever the machine's load: no command with force reaches
the robot more than 3 control periods after its last new sample, every
command is intact and in the two-tool form, and the level still carries the
ring along the wire. The rest is checked for presence, not timing.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import wire_harness  # noqa: E402
import wire_tools_harness  # noqa: E402

STOPS = 6
pytestmark = pytest.mark.slow


def test_no_force_reaches_the_two_tool_robot_3_periods_after_its_last_sample(tmp_path) -> None:
    run = wire_tools_harness.play(
        "wire", stops=STOPS, seconds=11.0, key_file=wire_harness.write_key(tmp_path)
    )
    res = run.wire
    assert res is not None
    assert res.late == 0, res.line()
    assert res.stops == STOPS, res.line()
    assert res.active > 0, res.line()
    assert len(res.safe_periods) >= STOPS - 2, res.line()  # the safe command came
    assert res.bad_commands == 0  # every command intact, tagged and in the two-tool form
    # the assistance wrench reached the robot (up to the 4 N saturation)
    assert max(w for _at, w in run.wrench) > 0.5
    # the stops did not stop the game: the ring went along the wire, a hand-over on the way
    assert run.carriers == {-1, 0, 1}, run.line()
    assert run.farthest_m > run.s_end and run.metrics["repetitions"] >= 1, run.line()
    safety = run.summary["safety"]
    assert safety["device.duplicates"] > 0  # the frozen datagrams
    assert safety["device.backward_time"] > 0  # time only moves forward
    assert safety["device.out_of_order"] > 0  # the replayed burst
    assert safety["device.resyncs"] >= 1  # the restarts
    assert set(run.malformed_reasons) <= {"timestamp_jump"}, run.malformed_reasons
    assert run.events.get("peer_pinned") == 1
    assert run.events.get("time_backward", 0) >= 1
    assert run.events.get("robot_restart", 0) >= 1
