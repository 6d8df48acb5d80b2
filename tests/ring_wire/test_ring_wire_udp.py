"""Ring-wire over UDP v2 against the stand-in robot in its own OS process.

``python -m devices.udp_robot --tools 2 --path demo.csv`` (two tools on springs
to the scripted demonstration, one repetition every 10.5 s, the wrenches it is
sent applied) plays a real ``--device udp`` session paced in wall-clock time,
with authenticated packets both ways. The ring must go along the wire from
the right end to the left by a hand-over, the repetition must finish, and the
robot must have obeyed the game's commands in the two-tool form. The figures
in wall-clock time are loose bounds (a loaded 2-core machine): what must hold
exactly is checked exactly.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "soak"))

import wire_harness  # noqa: E402
import wire_tools_harness  # noqa: E402

pytestmark = pytest.mark.slow


def test_the_ring_moves_along_the_wire_with_the_stand_in_robot_out_of_process(tmp_path) -> None:
    run = wire_tools_harness.play("stand-in", key_file=wire_harness.write_key(tmp_path))
    m = run.metrics
    # carried from before the start marker to past the end marker, both tools in turn
    assert run.carriers == {-1, 0, 1}, run.line()
    assert run.nearest_m < run.s_start and run.farthest_m > run.s_end, run.line()
    phases = [p for _t, p in run.phases]
    assert phases[:5] == ["approach", "carry_right", "handover", "carry_left", "done"], phases
    # the ring went forwards: its arc length while carried never fell back by more than 5 mm
    s = [x for _t, x in run.progress]
    assert all(b > a - 0.005 for a, b in zip(s, s[1:], strict=False)), run.line()
    assert m["repetitions"] == 1 and m["timed_out"] == [False], run.line()
    assert m["voided_repetitions"] == 0 and m["assistance"] == [1.0]
    # a steady pair of hands on springs with full assistance: inside Table II's worst
    assert m["translation_rmse_mm"][0] < 2.4 and m["rotation_rmse_deg"][0] < 20.0, run.line()
    # the carry is 0.32 m of wire at 60 mm/s and the hand-over (7.1 s in process);
    # a loose bound for wall-clock pacing on a loaded machine
    assert 5.0 < m["completion_time_s"][0] < 14.0, run.line()
    # the robot obeyed the game's commands, every one authenticated and in the v2 form
    counters = run.robot_counters
    assert counters["commands"] > 100 and counters["bad_commands"] == 0, counters
    assert counters["commands_v2"] == counters["commands"]
    safety = run.summary["safety"]
    assert safety["device.accepted"] > 1000, safety
    # every packet passed its tag; the only refusals allowed are a late-scheduled
    # robot's samples that ran ahead of their receive time (its own jitter)
    assert set(run.malformed_reasons) <= {"timestamp_jump"}, run.malformed_reasons
    assert safety["device.malformed"] < 0.01 * safety["device.accepted"], safety
    assert run.events.get("peer_pinned") == 1
