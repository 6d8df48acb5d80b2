from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from game.runtime.loop import FixedStepLoop, ManualClock, RateError, validate_rates


def test_rates_must_divide() -> None:
    assert validate_rates(600, 60) == 10
    assert validate_rates(240, 60) == 4
    with pytest.raises(RateError, match="integer multiple"):
        validate_rates(500, 60)
    with pytest.raises(RateError):
        validate_rates(0, 60)


def test_one_frame_gives_steps_per_frame() -> None:
    loop = FixedStepLoop(600, 60)
    steps, alpha = loop.advance(1 / 60)
    assert steps == 10
    assert alpha == pytest.approx(0.0, abs=1e-6)


def test_fractional_time_accumulates() -> None:
    loop = FixedStepLoop(240, 60)
    dt = 1 / 240
    assert loop.advance(dt * 0.5) == (0, pytest.approx(0.5))
    steps, alpha = loop.advance(dt * 0.75)
    assert steps == 1
    assert alpha == pytest.approx(0.25)


def test_stall_is_capped_and_counted() -> None:
    loop = FixedStepLoop(240, 60, max_frames_behind=5)
    steps, _ = loop.advance(10.0)
    assert steps == 20
    assert loop.dropped_steps == 2400 - 20
    # after the stall the loop is back to normal
    assert loop.advance(1 / 60)[0] == 4


@given(st.lists(st.floats(min_value=0, max_value=0.05), min_size=1, max_size=200))
def test_steps_never_exceed_elapsed_time(frames: list[float]) -> None:
    loop = FixedStepLoop(600, 60, max_frames_behind=1000)
    total_steps = 0
    for elapsed in frames:
        steps, alpha = loop.advance(elapsed)
        assert 0 <= alpha <= 1
        total_steps += steps
    assert total_steps * loop.dt <= sum(frames) + 1e-9
    assert sum(frames) - total_steps * loop.dt < loop.dt + 1e-9


def test_manual_clock() -> None:
    clock = ManualClock()
    clock.advance(0.25)
    assert clock.now() == 0.25
    with pytest.raises(ValueError):
        clock.advance(-1)


def test_until_next_step_counts_down_to_the_next_step() -> None:
    loop = FixedStepLoop(240, 60)
    assert loop.until_next_step() == pytest.approx(1 / 240)
    assert loop.advance(0.6 / 240) == (0, pytest.approx(0.6))
    assert loop.until_next_step() == pytest.approx(0.4 / 240)
    steps, _ = loop.advance(loop.until_next_step())
    assert steps == 1 and loop.until_next_step() == pytest.approx(1 / 240)
