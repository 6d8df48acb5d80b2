from __future__ import annotations

import math

import pytest

from adaptation.engine import AdaptationEngine, Performance
from adaptation.state import AdaptState, ChannelSpec, ChannelSpecs


class RampLaw:
    """Raises difficulty by rate*dt each update and sets assistance to -difficulty."""

    def __init__(self, rate: float) -> None:
        self.rate = rate
        self.calls = 0

    def update(self, state: AdaptState, perf: Performance, dt: float):
        self.calls += 1
        d = state.difficulty[0] + self.rate * dt
        return {"difficulty": (d,), "assistance": (-d,)}

    def reset(self) -> None:
        self.calls = 0


class NanLaw:
    def update(self, state, perf, dt):
        return {"difficulty": (math.nan,)}

    def reset(self) -> None:
        pass


def specs() -> ChannelSpecs:
    return ChannelSpecs(
        difficulty=ChannelSpec(("level",), (0.0,), (1.0,), (0.5,)),
        assistance=ChannelSpec(("gain",), (-0.8,), (1.0,), (0.0,)),
    )


def test_one_law_many_channels_is_stepped_once() -> None:
    law = RampLaw(1.0)
    eng = AdaptationEngine(specs(), {"difficulty": law, "assistance": law})
    state = eng.update(Performance(), 0.1)
    assert law.calls == 1
    assert state.difficulty == pytest.approx((0.6,))
    assert state.assistance == pytest.approx((-0.6,))


def test_outputs_are_clamped_to_bounds() -> None:
    law = RampLaw(10.0)
    eng = AdaptationEngine(specs(), {"difficulty": law, "assistance": law})
    for _ in range(5):
        state = eng.update(Performance(), 0.1)
    assert state.difficulty == (1.0,)
    assert state.assistance == (-0.8,)  # -1.0 clamped to the lower bound


def test_pin_overrides_law_until_unpinned_and_is_logged() -> None:
    law = RampLaw(1.0)
    eng = AdaptationEngine(specs(), {"difficulty": law})
    eng.update(Performance(), 0.1)
    eng.pin("difficulty", (0.2,))
    assert eng.driver("difficulty") == "pinned"
    assert eng.update(Performance(), 0.1).difficulty == (0.2,)
    eng.unpin("difficulty")
    assert eng.update(Performance(), 0.1).difficulty == pytest.approx((0.3,))
    sources = [c.source for c in eng.drain_changes()]
    assert sources == ["engine", "therapist", "engine"]
    assert eng.drain_changes() == []


def test_pin_refuses_out_of_range_and_keeps_old_value() -> None:
    eng = AdaptationEngine(specs())
    with pytest.raises(ValueError, match=r"assistance.gain = 2.0 is outside \[-0.8, 1.0\]"):
        eng.pin("assistance", (2.0,))
    with pytest.raises(ValueError, match="takes 1 value"):
        eng.pin("assistance", (0.1, 0.2))
    with pytest.raises(KeyError, match="unknown channel"):
        eng.pin("speed", (0.1,))
    assert eng.state.assistance == (0.0,)
    assert not eng.is_pinned("assistance")


def test_nan_from_a_law_never_reaches_the_state() -> None:
    eng = AdaptationEngine(specs(), {"difficulty": NanLaw()})
    assert eng.update(Performance(), 0.1).difficulty == (0.5,)


def test_fixed_value_and_reset() -> None:
    law = RampLaw(1.0)
    eng = AdaptationEngine(specs(), {"difficulty": law}, fixed={"assistance": (0.4,)})
    assert eng.state.assistance == (0.4,)
    eng.update(Performance(), 0.1)
    eng.reset()
    assert eng.state.difficulty == (0.5,) and eng.time == 0.0 and law.calls == 0
