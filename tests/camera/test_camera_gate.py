"""Tracking loss: hold the pose, pause after 0.5 s, resume after a countdown."""

from __future__ import annotations

import math

from devices.camera.hands import PAUSE_AFTER_S, RESUME_COUNTDOWN_S, TrackingGate

DT = 1.0 / 240.0


def run(gate: TrackingGate, lost: dict[str, float], seconds: float) -> list:
    return [gate.update(lost, DT) for _ in range(round(seconds / DT))]


def test_constants_are_the_issue_s() -> None:
    assert PAUSE_AFTER_S == 0.5
    assert RESUME_COUNTDOWN_S > 0


def test_never_seen_pauses_with_a_plain_message() -> None:
    gate = TrackingGate(labels={"right": "right hand (marker 0)", "left": "left hand (marker 1)"})
    st = gate.update({"right": math.inf, "left": 0.0}, DT)
    assert st.state == "paused" and st.paused and st.lost == ("right",)
    assert "right hand (marker 0)" in st.message and "\n" not in st.message


def test_a_short_dropout_does_not_pause() -> None:
    gate = TrackingGate()
    states = [gate.update({"right": t, "left": 0.0}, DT).state for t in (0.0, 0.1, 0.3, 0.49, 0.0)]
    assert states == ["playing"] * 5


def test_pause_at_half_a_second_then_countdown_then_play() -> None:
    gate = TrackingGate(countdown_s=3.0)
    assert gate.update({"right": 0.499, "left": 0.0}, DT).state == "playing"
    st = gate.update({"right": 0.5, "left": 0.0}, DT)
    assert st.state == "paused" and st.lost == ("right",)
    # still gone: stays paused however long
    assert {s.state for s in run(gate, {"right": 2.0, "left": 0.0}, 1.0)} == {"paused"}
    # back: a countdown of 3 s, counting 3, 2, 1, then play
    states = run(gate, {"right": 0.0, "left": 0.0}, 3.0 + 2 * DT)
    assert states[0].state == "countdown" and states[0].countdown_s == 3.0
    shown = [s.message for s in states if s.state == "countdown"]
    assert [m for i, m in enumerate(shown) if i == 0 or m != shown[i - 1]] == [
        "Tracking is back. Resuming in 3...",
        "Tracking is back. Resuming in 2...",
        "Tracking is back. Resuming in 1...",
    ]
    assert states[-1].state == "playing" and states[-1].message == ""
    n_countdown = sum(s.state == "countdown" for s in states)
    assert abs(n_countdown * DT - 3.0) <= 2 * DT


def test_paused_waits_until_every_needed_hand_is_visible() -> None:
    gate = TrackingGate()
    gate.update({"right": 1.0, "left": 1.0}, DT)
    # right back, left just under the threshold but not visible: no countdown yet
    assert gate.update({"right": 0.0, "left": 0.2}, DT).state == "paused"
    assert gate.update({"right": 0.0, "left": 0.0}, DT).state == "countdown"


def test_lost_again_during_the_countdown_pauses_again() -> None:
    gate = TrackingGate()
    gate.update({"right": 1.0, "left": 0.0}, DT)
    run(gate, {"right": 0.0, "left": 0.0}, 1.0)
    assert gate.state.state == "countdown"
    # a flicker shorter than the pause threshold keeps counting down
    assert gate.update({"right": 0.1, "left": 0.0}, DT).state == "countdown"
    assert gate.update({"right": 0.0, "left": 0.6}, DT).state == "paused"


def test_only_the_needed_hands_count() -> None:
    gate = TrackingGate(needed=("right",))
    assert gate.update({"right": 0.0, "left": math.inf}, DT).state == "playing"
