"""Ten stored sessions of a virtual subject through real Session runs: α by hand, the zero latch.

Short sessions (2 repetitions that end at 10 s) keep the test quick; the
schedule's equations (docs/adaptation.md eq. 3.1-3.4, the source's eq. 4-7)
are written out again here, independently of adaptation/aan.py, and applied
to the performances the sessions stored.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from game.runtime.build import run_headless
from game.runtime.options import SessionOptions
from game.store import SessionStore
from levels.ring_wire.laws import stored_session_index

LAM, M_FULL, S_MAX, S_MIN = 0.8, 2, 10.0, 5.0
N_REPS = 2
FAST = {"repetitions": str(N_REPS), "break_after": "0", "repetition_timeout_s": "10"}


def reference_alphas(perfs: list[list[float]], n_reps: int) -> list[list[float]]:
    """α per repetition by eq. 4-7 with the zero latch, p̄_0 = 0 (the schedule's α)."""
    means: list[float] = []
    latched = False
    out = []

    def ffa(s: int) -> float:  # eq. 6 with p̄_{s-1} the last session's mean
        if s <= M_FULL:
            return 1.0
        prev = means[s - 2] if s >= 2 else 0.0
        return 1.0 - (s - M_FULL) / (S_MAX - prev * (S_MAX - S_MIN) - M_FULL)

    for s0, session in enumerate(perfs):
        s = s0 + 1
        prev = means[-1] if means else 0.0
        row: list[float] = []
        for r in range(len(session) + 1):  # α before each repetition (and after the last)
            if latched:
                a = 0.0
            elif s <= M_FULL:
                a = 1.0
            else:
                done = session[:r]
                sigma = (
                    prev
                    if not done
                    else (n_reps * prev + 2 * r * (sum(done) / r)) / (n_reps + 2 * r)
                )  # eq. 4
                a_prev = row[-1] if row else ffa(s)
                ftd = 1.0 - LAM * sigma - (1.0 - LAM) * a_prev  # eq. 5
                f = ffa(s)
                a = min(max(f - (f - ffa(s - 1)) * (2.0 * ftd - 1.0), 0.0), 1.0)  # eq. 7
            if a == 0.0:
                latched = True
            row.append(a)
        out.append(row[:-1])
        means.append(sum(session) / len(session))
    return out


@pytest.fixture(scope="module")
def ten_sessions(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[dict], Path]:
    db = tmp_path_factory.mktemp("rw") / "sessions.db"
    store = SessionStore(db)
    store.add_subject("S01")
    store.close()
    runs = []
    for i in range(10):
        out = run_headless(
            SessionOptions(
                game="ring-wire",
                subject="S01",
                db=db,
                seed=100 + i,
                player="virtual",
                overrides=dict(FAST),
            )
        )
        assert out["status"] == "complete"
        runs.append(out["metrics"])
    return runs, db


def test_alpha_follows_the_hand_computed_schedule_over_ten_stored_sessions(ten_sessions) -> None:
    runs, _ = ten_sessions
    assert [m["session_index"] for m in runs] == list(range(1, 11))
    perfs = [m["performance"] for m in runs]
    assert all(len(p) == N_REPS for p in perfs)
    schedule = reference_alphas(perfs, N_REPS)
    schedule[0] = [0.0] * N_REPS  # the assisted group's first 3 repetitions run unassisted
    for got, want in zip((m["assistance"] for m in runs), schedule, strict=True):
        assert got == pytest.approx(want, abs=1e-9)
    assert runs[1]["assistance"] == [1.0, 1.0]  # session 2 <= M: full assistance
    flat = [a for m in runs[1:] for a in m["assistance"]]
    assert 0.0 in flat, "with these performances α reaches 0 within 10 sessions"
    first_zero = flat.index(0.0)
    assert all(a == 0.0 for a in flat[first_zero:])  # the zero latch


def test_the_stored_state_is_the_schedule_of_the_stored_performances(ten_sessions) -> None:
    runs, db = ten_sessions
    store = SessionStore(db)
    try:
        state = store.load_state("S01", "ring-wire", "law:assistance")
    finally:
        store.close()
    assert state is not None
    means = state["aan"]["session_means"]
    assert means == pytest.approx([sum(m["performance"]) / N_REPS for m in runs], abs=1e-12)
    json.dumps(state)  # JSON-able as stored


def test_a_cut_short_or_corrupted_session_does_not_advance(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    store = SessionStore(db)
    store.add_subject("S02")
    store.close()

    def run(**kw) -> dict:
        return run_headless(
            SessionOptions(game="ring-wire", subject="S02", db=db, seed=1, player="virtual", **kw)
        )

    first = run(overrides=dict(FAST))
    assert first["metrics"]["session_index"] == 1
    cut = run(overrides=dict(FAST), seconds=5.0)  # complete, but no repetition finished
    assert cut["status"] == "complete" and cut["metrics"]["repetitions"] < N_REPS
    assert cut["metrics"]["session_index"] == 2
    again = run(overrides=dict(FAST), seconds=5.0)
    assert again["metrics"]["session_index"] == 2  # the cut-short session did not count
    store = SessionStore(db)
    try:
        store.save_state("S02", "ring-wire", "law:assistance", {"kind": "ring-wire-aan", "aan": 7})
    finally:
        store.close()
    bad = run(overrides=dict(FAST), seconds=2.0)
    assert bad["metrics"]["session_index"] == 1  # the damaged schedule: back to session 1
    store = SessionStore(db)
    try:
        events = store.read_events(bad["session_id"])
        notices = [e.data["message"] for e in events if e.kind == "notice"]
        state = store.load_state("S02", "ring-wire", "law:assistance")
    finally:
        store.close()
    assert len(notices) == 1 and "session 1" in notices[0]  # recorded (the app shows it)
    # the damaged entry is replaced by a readable schedule, still before session 1 (cut short)
    assert stored_session_index(state) == 1 and state["aan"]["session_means"] == []
