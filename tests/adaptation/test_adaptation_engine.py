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


def test_bad_dt_is_refused_and_state_kept():
    law = Scripted([{"difficulty": (0.9,)}])
    eng = AdaptationEngine(SPECS, laws={"difficulty": law})
    for dt in (0.0, -0.01, math.nan, math.inf):
        with pytest.raises(ValueError, match="dt"):
            eng.update(Performance(), dt)
    assert law.calls == 0 and eng.time == 0.0 and eng.state.difficulty == (0.5,)


def test_pin_source_is_validated():
    eng = AdaptationEngine(SPECS)
    with pytest.raises(ValueError, match="source"):
        eng.pin("difficulty", (0.2,), source="somebody")
    assert eng.state.difficulty == (0.5,) and not eng.is_pinned("difficulty")
    eng.pin("difficulty", (0.2,), source="script")
    assert eng.drain_changes()[0].source == "script"


def test_law_keeps_observing_while_its_channels_are_pinned():
    # the assistance-as-needed law records the repetitions done under a therapist pin, so
    # after unpinning the assistance is the alpha of the next repetition of the schedule
    from adaptation.aan import AssistanceAsNeeded, AssistanceAsNeededLaw, intensity_schedule

    perf = [[0.5] * 8, [0.6] * 8, [0.7, 0.8, 0.9]]
    aan = AssistanceAsNeeded()
    for row in perf[:2]:
        aan.start_session()
        for p in row:
            aan.record(p)
        aan.end_session()
    law = AssistanceAsNeededLaw(aan)
    eng = AdaptationEngine(ChannelSpecs(), laws={"assistance": law})
    eng.pin("assistance", (0.3,))
    for p in perf[2][:2]:
        assert eng.update(Performance(trial_outcome=p), 0.01).assistance == (0.3,)
    assert aan.current == [0.7, 0.8]
    eng.unpin("assistance")
    law.reset()  # re-emit the current alpha on the next tick
    # alpha before repetition 3 of session 3 (0.7326336, see test_adaptation_aan)
    assert eng.update(Performance(), 0.01).assistance == pytest.approx(
        (intensity_schedule(perf)[2][2],)
    )


def test_pinned_challenge_law_still_counts_trials_and_resumes_from_pin():
    law = ChallengePointLaw(step=0.1)
    eng = AdaptationEngine(ChannelSpecs(), laws={"difficulty": law})
    eng.pin("difficulty", (0.4,))
    for o in (1.0, 0.0, 1.0):
        eng.update(Performance(trial_outcome=o), 0.01)
    assert eng.state.difficulty == (0.4,)
    assert law.trials == 3 and law.success_rate == pytest.approx(2 / 3)
    eng.unpin("difficulty")
    # 0.4 + 0.1 * (1 - 0.7) = 0.43
    assert eng.update(Performance(trial_outcome=1.0), 0.01).difficulty == pytest.approx((0.43,))


def test_laws_see_the_state_before_the_update():
    # two laws on two channels: each reads the other's channel as it was before this tick
    seen = []

    class Reader:
        def __init__(self, channel, value):
            self.channel, self.value = channel, value

        def update(self, state, perf, dt):
            seen.append((self.channel, state.difficulty, state.transparency))
            return {self.channel: (self.value,)}

        def reset(self):
            pass

    eng = AdaptationEngine(
        ChannelSpecs(),
        laws={"difficulty": Reader("difficulty", 0.9), "transparency": Reader("transparency", 0.1)},
    )
    eng.update(Performance(), 0.01)
    assert seen == [("difficulty", (0.5,), (1.0,)), ("transparency", (0.5,), (1.0,))]
    assert (eng.state.difficulty, eng.state.transparency) == ((0.9,), (0.1,))


def test_set_law_refuses_a_non_law():
    eng = AdaptationEngine(SPECS)
    with pytest.raises(TypeError, match="update"):
        eng.set_law("difficulty", lambda state, perf, dt: {})
    assert eng.driver("difficulty") == "none"


def test_reconfiguring_mid_run_takes_effect_at_the_next_update():
    # the engine works out which driver each channel has once per configuration:
    # every change of law, fixed value or pin must be seen at the next update
    a = Scripted([{"assistance": (0.1, 0.1)}] * 10)
    b = Scripted([{"assistance": (0.2, 0.2)}] * 10)
    eng = AdaptationEngine(SPECS, laws={"assistance": a})
    assert eng.update(Performance(), 0.01).assistance == (0.1, 0.1)
    eng.set_law("assistance", b)
    assert eng.update(Performance(), 0.01).assistance == (0.2, 0.2)
    eng.pin("assistance", (0.5, 0.5))
    assert eng.update(Performance(), 0.01).assistance == (0.5, 0.5)
    eng.set_fixed("assistance", (0.3, 0.3))
    assert eng.update(Performance(), 0.01).assistance == (0.5, 0.5)  # the pin wins
    eng.unpin("assistance")
    assert eng.update(Performance(), 0.01).assistance == (0.3, 0.3)  # then the fixed value
    eng.set_fixed("assistance", None)
    assert eng.update(Performance(), 0.01).assistance == (0.2, 0.2)  # then the law
    eng.set_law("assistance", None)
    assert eng.update(Performance(), 0.01).assistance == (0.2, 0.2)  # nothing: it holds
    assert b.calls == 5 and a.calls == 1  # a law is stepped while pinned or fixed too
