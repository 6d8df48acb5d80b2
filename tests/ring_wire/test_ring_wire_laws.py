"""Assistance-as-needed across stored sessions: the reference schedule, the zero latch, state."""

from __future__ import annotations

import dataclasses
import json

import pytest

from adaptation.aan import intensity_schedule
from adaptation.engine import Performance
from adaptation.persistence import LawContext
from adaptation.state import AdaptState
from levels.ring_wire.config import RingWireConfig
from levels.ring_wire.laws import RingWireAssistanceLaw, make_laws, stored_session_index

STATE = AdaptState(assistance=(0.0,))
IDLE = Performance()


def _performances(n_sessions: int) -> list[list[float]]:
    """A virtual subject who improves within and across sessions, then slumps."""
    out = []
    for s in range(n_sessions):
        base = 0.25 + 0.08 * s if s < 8 else 0.2  # sessions 9-10: a bad spell
        out.append([min(1.0, base + 0.01 * r) for r in range(8)])
    return out


def _run_session(law: RingWireAssistanceLaw, perfs: list[float]) -> list[float]:
    used = []
    alpha = law.update(STATE, IDLE, 1 / 480)["assistance"][0]
    for p in perfs:
        used.append(alpha)
        for _ in range(3):  # ticks without an outcome change nothing
            assert law.update(STATE, IDLE, 1 / 480) == {}
        alpha = law.update(STATE, Performance(trial_outcome=p), 1 / 480)["assistance"][0]
    return used


def test_ten_stored_sessions_follow_the_reference_schedule_and_the_zero_latch() -> None:
    cfg = RingWireConfig()
    perfs = _performances(10)
    reference = intensity_schedule(perfs, n_reps=8, lam=0.8, m_full=2, s_max=10, s_min=5)
    stored = None
    used = []
    for s in range(10):
        law = RingWireAssistanceLaw(cfg)
        if stored is not None:
            law.restore_state(json.loads(stored))  # through JSON, as the store keeps it
        assert law.session_index == s + 1
        used.append(_run_session(law, perfs[s]))
        stored = json.dumps(law.end_session())
    expected = [list(row) for row in reference]
    expected[0][:3] = [0.0, 0.0, 0.0]  # the assisted group's unassisted baseline
    for got, want in zip(used, expected, strict=True):
        assert got == pytest.approx(want, abs=1e-12)
    # sessions 1-2 at full assistance (M = 2) after the baseline
    assert used[0][3:] == [1.0] * 5 and used[1] == [1.0] * 8
    # the latch: once α hit 0 it stays 0, even through the bad spell of sessions 9-10
    flat = [a for row in used[1:] for a in row]
    first_zero = flat.index(0.0)
    assert all(a == 0.0 for a in flat[first_zero:])
    assert first_zero < len(flat) - 16  # it latched before the bad spell


def test_session_three_first_repetition_by_hand() -> None:
    cfg = RingWireConfig()
    perfs = _performances(3)
    law = RingWireAssistanceLaw(cfg)
    for s in range(2):
        _run_session(law, perfs[s])
        state = law.end_session()
        law = RingWireAssistanceLaw(cfg)
        law.restore_state(state)
    alpha = law.update(STATE, IDLE, 1 / 480)["assistance"][0]
    p2 = sum(perfs[1]) / 8
    ffa3 = 1 - (3 - 2) / (10 - p2 * (10 - 5) - 2)  # eq. 6
    delta = ffa3 - 1.0  # FFA_2 = 1
    ftd = 1 - 0.8 * p2 - 0.2 * ffa3  # eq. 5, σ = p̄_2 before the first repetition
    assert alpha == pytest.approx(ffa3 - delta * (2 * ftd - 1))  # eq. 7


def test_null_group_is_never_assisted_but_counts_sessions() -> None:
    cfg = dataclasses.replace(RingWireConfig(), group="null")
    law = RingWireAssistanceLaw(cfg)
    assert _run_session(law, [0.5] * 8) == [0.0] * 8
    law2 = RingWireAssistanceLaw(cfg)
    law2.restore_state(law.end_session())
    assert law2.session_index == 2 and _run_session(law2, [0.5] * 8) == [0.0] * 8


def test_corrupted_state_is_refused_and_the_law_stays_at_session_one() -> None:
    law = RingWireAssistanceLaw(RingWireConfig())
    for bad in ({"kind": "ring-wire-aan", "aan": {"format": "x"}}, {"nonsense": 1}, [1, 2]):
        with pytest.raises(ValueError, match="session 1"):
            law.restore_state(bad)  # type: ignore[arg-type]
        assert law.session_index == 1
        assert stored_session_index(bad) == 1


def test_a_session_cut_short_does_not_advance_the_schedule() -> None:
    cfg = RingWireConfig()
    law = RingWireAssistanceLaw(cfg)
    _run_session(law, [0.4] * 8)
    done = law.end_session()
    law = RingWireAssistanceLaw(cfg)
    law.restore_state(done)
    assert law.session_index == 2
    _run_session(law, [0.9] * 3)
    cut = law.end_session(completed=False)
    again = RingWireAssistanceLaw(cfg)
    again.restore_state(cut)
    assert again.session_index == 2  # session 2 again
    assert cut["aan"]["session_means"] == done["aan"]["session_means"]


class _Store:
    def __init__(self, data: dict | None) -> None:
        self.data = data

    def load_state(self, subject: str, game: str, key: str) -> dict | None:
        assert (game, key) == ("ring-wire", "law:assistance")
        return self.data

    def save_state(self, subject: str, game: str, key: str, data: dict) -> None:
        self.data = data


def test_make_laws_builds_on_the_stored_state_and_evaluation_is_unassisted() -> None:
    cfg = RingWireConfig()
    first = make_laws(cfg, "training", None)["assistance"]  # type: ignore[arg-type]
    assert first.session_index == 1
    _run_session(first, [0.5] * 8)
    ctx = LawContext("ring-wire", "S01", _Store(first.end_session()))
    second = make_laws(cfg, "training", None, context=ctx)["assistance"]  # type: ignore[arg-type]
    assert second.session_index == 2 == stored_session_index(ctx.load("law:assistance"))
    bad = LawContext("ring-wire", "S01", _Store({"kind": "ring-wire-aan", "aan": 3}))
    fresh = make_laws(cfg, "training", None, context=bad)["assistance"]  # type: ignore[arg-type]
    assert fresh.session_index == 1
    ev = make_laws(RingWireConfig(), "evaluation", None)  # type: ignore[arg-type]
    assert ev["assistance"].update(STATE, IDLE, 0.01) == {"assistance": (0.0,)}
    assert ev["assistance"].update(STATE, Performance(trial_outcome=0.1), 0.01) == {}


def test_a_session_with_fewer_repetitions_than_planned_does_not_advance() -> None:
    law = RingWireAssistanceLaw(RingWireConfig())
    _run_session(law, [0.7] * 5)
    state = law.end_session()  # the engine's call: no argument
    assert stored_session_index(state) == 1 and state["aan"]["session_means"] == []


REQUIRED_METRICS = (
    "repetitions",
    "completion_time_s",
    "translation_rmse_mm",
    "translation_max_mm",
    "rotation_rmse_deg",
    "performance",
    "assistance",
    "session_index",
    "contacts",
)


def test_session_metrics_and_group_option() -> None:
    from game.runtime.build import build_session, run_session
    from game.runtime.options import SessionOptions
    from levels.params import ParameterError

    opts = SessionOptions(
        game="ring-wire",
        seed=2,
        seconds=1.0,
        record=False,
        player="virtual",
        overrides={"group": "null"},
    )
    summary = run_session(build_session(opts))
    m = summary["metrics"]
    assert set(REQUIRED_METRICS) <= set(m)
    assert m["group"] == "null" and m["session_index"] == 1
    assert summary["adaptation"]["assistance"] == [0.0]
    bad = SessionOptions(game="ring-wire", seconds=1.0, record=False, overrides={"group": "x"})
    with pytest.raises(ParameterError, match="group"):
        build_session(bad)
