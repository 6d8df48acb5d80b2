"""The fast sizes of the reliability suite; ``make soak`` runs the full ones.

10⁴ hostile datagrams, 3 SIGKILLed recording sessions and 3 stale/resume
cycles of the stand-in robot, each judged by the same checks as the soak
(tests/soak/soak_suite.py). Loopback only, every wait bounded.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import soak_suite  # noqa: E402


def test_udp_fuzz_10k_datagrams_are_all_accounted_for_and_nothing_unsafe_is_sent() -> None:
    item = soak_suite.udp_fuzz(10_000)
    assert item.passed, item.figure


def test_three_sigkilled_recordings_stay_intact_and_are_marked_aborted(tmp_path: Path) -> None:
    item = soak_suite.sigkill_sessions(3, folder=tmp_path)
    assert item.passed, item.figure


def test_three_stale_resume_cycles_of_the_stand_in_robot() -> None:
    item = soak_suite.stale_resume(3)
    assert item.passed, item.figure


def test_the_table_has_one_row_per_item_and_says_fail() -> None:
    rows = soak_suite.table(
        [soak_suite.Item("a", "1 of 1", True), soak_suite.Item("b", "0 of 1", False)]
    ).splitlines()
    assert len(rows) == 4
    assert rows[2].endswith("| pass   |") and rows[3].endswith("| FAIL   |")
