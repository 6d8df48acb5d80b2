"""AdaptationEngine: law / fixed / pinned drivers, clamping, change log."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from adaptation.challenge import ChallengePointLaw
from adaptation.engine import AdaptationEngine, Performance
from adaptation.state import AdaptState, ChannelSpec, ChannelSpecs


class Scripted:
    """A law returning preset outputs, counting its calls."""

    def __init__(self, outputs):
        self.outputs = list(outputs)
        self.calls = 0
        self.resets = 0

    def update(self, state: AdaptState, perf: Performance, dt: float):
        self.calls += 1
        return self.outputs.pop(0) if self.outputs else {}

    def reset(self) -> None:
        self.resets += 1


SPECS = ChannelSpecs(
    assistance=ChannelSpec(("mcp", "pip"), (-1.0, -1.0), (1.0, 1.0), (0.0, 0.0)),
)


def test_clamps_and_logs_with_source():
    law = Scripted([{"difficulty": (1.7,), "assistance": (-3.0, 0.25)}])
    eng = AdaptationEngine(SPECS, laws={"difficulty": law, "assistance": law})
    st_ = eng.update(Performance(), 0.01)
    assert st_.difficulty == (1.0,)
    assert st_.assistance == (-1.0, 0.25)
    assert law.calls == 1  # one law for two channels is stepped once
    changes = eng.drain_changes()
    assert {(c.name, c.new, c.source) for c in changes} == {
        ("difficulty", (1.0,), "engine"),
        ("assistance", (-1.0, 0.25), "engine"),
    }
    assert all(c.t == pytest.approx(0.01) for c in changes)
    assert eng.drain_changes() == []


def test_nan_output_is_ignored():
    law = Scripted([{"difficulty": (math.nan,)}, {"difficulty": (math.inf,)}])
    eng = AdaptationEngine(SPECS, laws={"difficulty": law})
    assert eng.update(Performance(), 0.01).difficulty == (0.5,)
    assert eng.update(Performance(), 0.01).difficulty == (0.5,)


def test_pin_unpin_live():
    law = ChallengePointLaw(step=0.1)
    eng = AdaptationEngine(ChannelSpecs(), laws={"difficulty": law})
    eng.pin("difficulty", (0.9,))
    assert eng.driver("difficulty") == "pinned"
    assert eng.update(Performance(trial_outcome=0.0), 0.01).difficulty == (0.9,)
    with pytest.raises(ValueError, match="outside"):
        eng.pin("difficulty", (1.5,))
    assert eng.state.difficulty == (0.9,)  # the old value stays
    eng.unpin("difficulty")
    assert eng.driver("difficulty") == "law"
    # law resumes from the pinned value: 0.9 + 0.1 * (0 - 0.7) = 0.83
    assert eng.update(Performance(trial_outcome=0.0), 0.01).difficulty == pytest.approx((0.83,))
    sources = [c.source for c in eng.drain_changes()]
    assert sources == ["therapist", "engine"]


def test_fixed_and_errors():
    eng = AdaptationEngine(SPECS, fixed={"transparency": (0.4,)})
    assert eng.state.transparency == (0.4,)
    assert eng.driver("transparency") == "fixed"
    assert eng.driver("difficulty") == "none"
    with pytest.raises(KeyError):
        eng.pin("volume", (1.0,))
    with pytest.raises(ValueError, match="takes 2"):
        eng.pin("assistance", (0.1,))


def test_reset_resets_laws_once():
    law = Scripted([])
    eng = AdaptationEngine(SPECS, laws={"difficulty": law, "assistance": law})
    eng.update(Performance(), 0.01)
    eng.reset()
    assert law.resets == 1
    assert eng.time == 0.0


@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=1, max_size=30))
def test_state_always_within_bounds(values):
    law = Scripted([{"assistance": (v, -v)} for v in values])
    eng = AdaptationEngine(SPECS, laws={"assistance": law})
    for _ in values:
        a = eng.update(Performance(), 0.01).assistance
        assert all(math.isfinite(x) and -1.0 <= x <= 1.0 for x in a)
