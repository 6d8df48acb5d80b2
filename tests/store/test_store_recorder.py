"""SessionRecorder: exact round trip, batching, failures and determinism support."""

from __future__ import annotations

import math
import sqlite3
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from storetest_helpers import check_tick, tick_row

from adaptation.engine import ParamChange, Performance
from adaptation.state import AdaptState
from devices.base import Sample
from game.runtime.loop import ManualClock
from game.store import (
    CorruptStoreError,
    Layout,
    RecordedEvent,
    SessionRecorder,
    SessionStore,
    StoreError,
)
from levels.base import StepResult


@pytest.fixture
def store(tmp_path: Path):
    s = SessionStore(tmp_path / "s.db")
    yield s
    s.close()


def new_session(store: SessionStore, seed: int = 1) -> int:
    return store.start_session("S01", "probe", "sim", "training", seed, {"p": 1})


def committed(store: SessionStore, sid: int) -> int:
    """Rows another connection can see, i.e. committed rows."""
    other = sqlite3.connect(store.path)
    try:
        return other.execute("SELECT count(*) FROM samples WHERE session_id=?", (sid,)).fetchone()[
            0
        ]
    finally:
        other.close()


def bits(x: float) -> bytes:
    return struct.pack("<d", x)


def test_round_trip_is_exact(store: SessionStore) -> None:
    sid = new_session(store)
    with SessionRecorder(store, sid) as rec:
        for i in range(1500):
            rec.record(*tick_row(i))
    records = store.read_records(sid)
    assert len(records) == 1500
    for i, r in enumerate(records):
        check_tick(r, i)
    samples = store.read_samples(sid)
    assert all(s.equals(r.sample) for s, r in zip(samples, records, strict=True))
    assert not samples[0].position.flags.writeable  # like Sample.make's arrays
    info = store.get_session(sid)
    assert (info["status"], info["n_samples"]) == ("complete", 1500)
    assert info["duration_s"] == tick_row(1499)[0]


finite_or_not = st.floats(allow_nan=True, allow_infinity=True, width=64)


@given(
    n_dof=st.integers(1, 4),
    values=st.lists(finite_or_not, min_size=40, max_size=40),
    emg=st.one_of(st.none(), st.lists(finite_or_not, min_size=0, max_size=8)),
    outputs=st.dictionaries(st.sampled_from(["a", "b", "score", "err x"]), finite_or_not),
    outcome=st.one_of(st.none(), finite_or_not),
    valid=st.booleans(),
)
def test_any_float_round_trips_bit_for_bit(
    tmp_path_factory: pytest.TempPathFactory,
    n_dof: int,
    values: list[float],
    emg: list[float] | None,
    outputs: dict[str, float],
    outcome: float | None,
    valid: bool,
) -> None:
    with SessionStore(tmp_path_factory.mktemp("h") / "s.db") as store:
        sid = new_session(store)
        v = iter(values)
        pos, vel, frc = ([next(v) for _ in range(n_dof)] for _ in range(3))
        sample = Sample(
            next(v),
            np.array(pos),
            np.array(vel),
            np.array(frc),
            None if emg is None else np.array(emg, dtype=float),
            {"m": next(v)},
            valid,
        )
        adapt = AdaptState((next(v), next(v)), (next(v),), (next(v),), (next(v), next(v)))
        perf = Performance(error=(next(v),), signals={"s": next(v)}, trial_outcome=outcome)
        t = next(v)
        with SessionRecorder(store, sid) as rec:
            rec.record(t, sample, adapt, StepResult(perf, outputs=outputs))
            rec.record(t, None, adapt, StepResult(Performance()))
        got, empty = store.read_records(sid)
        s = got.sample
        assert s is not None and empty.sample is None
        # t and sample_t are REAL columns: SQLite keeps NaN only as NULL (read back as NaN)
        for back, put in ((got.t, t), (s.t, sample.t)):
            assert (math.isnan(back) and math.isnan(put)) or bits(back) == bits(put)
        assert s.valid == valid
        for name in ("position", "velocity", "force"):
            assert getattr(s, name).tobytes() == getattr(sample, name).tobytes()
        assert (s.emg is None) == (emg is None)
        if emg is not None:
            assert s.emg.tobytes() == sample.emg.tobytes()
        assert [bits(x) for x in s.extra.values()] == [bits(sample.extra["m"])]
        for channel in ("difficulty", "transparency", "assistance", "damping"):
            assert [bits(x) for x in got.adapt.get(channel)] == [
                bits(x) for x in adapt.get(channel)
            ]
        assert list(got.outputs) == list(outputs)
        assert [bits(x) for x in got.outputs.values()] == [bits(x) for x in outputs.values()]
        if outcome is None:
            assert got.trial_outcome is None
        elif math.isnan(outcome):
            # SQLite stores a REAL NaN as NULL; the docs say so
            assert got.trial_outcome is None
        else:
            assert bits(got.trial_outcome) == bits(outcome)
        assert empty.adapt is got.adapt  # decoded once per distinct state
        assert empty.outputs == {} and empty.error == ()


def test_changing_channels_mid_session_get_new_layouts(store: SessionStore) -> None:
    sid = new_session(store)
    adapt = AdaptState()
    s2 = Sample.make(0.0, [1, 2], [0, 0], [0, 0])
    s3 = Sample.make(0.0, [1, 2, 3], [0, 0, 0], [0, 0, 0], emg=[5, 6], extra={"x": 1.0})
    rows = [
        (s2, {"a": 1.0}),
        (s2, {"a": 2.0, "b": 3.0}),
        (s3, {"b": 4.0, "a": 5.0}),
        (None, {}),
        (s2, {"a": 6.0}),
        (s2, {"a": 7.0}),
    ]
    with SessionRecorder(store, sid) as rec:
        for i, (s, out) in enumerate(rows):
            rec.record(i, s, adapt, StepResult(Performance(), outputs=out))
    got = store.read_records(sid)
    assert [r.outputs for r in got] == [out for _, out in rows]
    assert [None if r.sample is None else r.sample.n_dof for r in got] == [2, 2, 3, None, 2, 2]
    assert got[2].sample.emg.tolist() == [5.0, 6.0] and got[2].sample.extra == {"x": 1.0}
    n_layouts = store.conn.execute(
        "SELECT count(*) FROM layouts WHERE session_id=?", (sid,)
    ).fetchone()[0]
    # row 0 carries the (unchanged) state, the others inherit it: row 4 needs a
    # layout of its own (row 0's with the state inherited), row 5 reuses row 4's
    assert n_layouts == 5
    used = [r[0] for r in store.conn.execute("SELECT layout FROM samples ORDER BY seq")]
    assert used[5] == used[4] != used[0]


def test_size_based_batches(store: SessionStore) -> None:
    sid = new_session(store)
    clock = ManualClock()  # never advances: only the size rule can commit
    rec = SessionRecorder(store, sid, clock=clock, max_rows=10)
    for i in range(9):
        rec.record(*tick_row(i))
    assert committed(store, sid) == 0 and rec.pending == 9
    rec.record(*tick_row(9))
    assert committed(store, sid) == 10 and rec.commits == 1 and rec.pending == 0
    for i in range(10, 35):
        rec.record(*tick_row(i))
    assert committed(store, sid) == 30 and rec.rows_committed == 30
    rec.close()
    assert committed(store, sid) == 35


def test_time_based_batches_at_least_ten_per_second(store: SessionStore) -> None:
    """Real time at 600 Hz: the injected wall clock moves 1/600 s per tick."""
    sid = new_session(store)
    clock = ManualClock()
    rec = SessionRecorder(store, sid, clock=clock, max_rows=10_000)
    seen = []
    for i in range(600):  # one wall-clock second
        rec.record(*tick_row(i))
        clock.advance(1 / 600)
        seen.append(committed(store, sid)) if i % 60 == 59 else None
    assert rec.commits >= 10
    # a committed prefix that never lags by more than one interval (30 ticks)
    assert all(n >= 60 * (k + 1) - 31 for k, n in enumerate(seen))
    rec.close()


def test_maybe_flush_commits_pending_rows_while_no_ticks_arrive(store: SessionStore) -> None:
    sid = new_session(store)
    clock = ManualClock()
    rec = SessionRecorder(store, sid, clock=clock)
    rec.record(*tick_row(0))
    assert rec.maybe_flush() is False  # interval not over
    clock.advance(0.2)
    assert rec.maybe_flush() is True
    assert committed(store, sid) == 1
    rec.close()


def test_events_and_param_changes(store: SessionStore) -> None:
    sid = new_session(store)
    with SessionRecorder(store, sid) as rec:
        rec.event(0.0, "session_start", {"seed": 1})
        rec.record(*tick_row(0))
        rec.event(0.5, "coin", {"value": np.float64(2.0), "pos": np.array([1.0, 2.0])})
        rec.event(0.6, "odd", {"obj": object()})  # kept as a repr, never crashes
        rec.event(0.7, "pause")
        rec.param_change(ParamChange(1.0, "assistance", (0.0, 0.0), (0.5, 0.25), "therapist"))
        rec.param_change(ParamChange(2.0, "damping_healthy", 0.008, 0.01, "script"))
        with pytest.raises(ValueError):
            rec.event(0.8, "", {})
    events = store.read_events(sid)
    assert events[:2] == [
        RecordedEvent(0.0, "session_start", {"seed": 1}),
        RecordedEvent(0.5, "coin", {"value": 2.0, "pos": [1.0, 2.0]}),
    ]
    assert events[2].kind == "odd" and "object" in events[2].data["repr"]
    assert events[3] == RecordedEvent(0.7, "pause", {})
    assert store.read_param_changes(sid) == [
        ParamChange(1.0, "assistance", (0.0, 0.0), (0.5, 0.25), "therapist"),
        ParamChange(2.0, "damping_healthy", 0.008, 0.01, "script"),
    ]


def test_locked_database_is_retried_not_fatal(tmp_path: Path) -> None:
    store = SessionStore(tmp_path / "s.db", busy_timeout_s=0)
    sid = new_session(store)
    clock = ManualClock()
    rec = SessionRecorder(store, sid, clock=clock, max_rows=5, busy_timeout_s=0)
    blocker = sqlite3.connect(store.path, isolation_level=None)
    blocker.execute("BEGIN IMMEDIATE")  # another writer holds the lock
    for i in range(12):
        rec.record(*tick_row(i))  # commits fail quietly; rows stay buffered
    # one failed try at row 5, then it backs off instead of retrying every tick
    assert (rec.failed_commits, rec.pending, rec.commits) == (1, 12, 0)
    clock.advance(rec.retry_after_s)
    rec.record(*tick_row(12))
    assert rec.failed_commits == 2
    with pytest.raises(StoreError, match="cannot commit"):
        rec.flush()
    blocker.execute("ROLLBACK")
    blocker.close()
    rec.record(*tick_row(13))  # still backing off
    assert rec.pending == 14
    clock.advance(rec.retry_after_s)
    rec.record(*tick_row(14))
    assert rec.pending == 0 and committed(store, sid) == 15
    rec.close()
    for i, r in enumerate(store.read_records(sid)):
        check_tick(r, i)
    store.close()


def test_automatic_commits_use_the_short_lock_wait(store: SessionStore) -> None:
    sid = new_session(store)
    rec = SessionRecorder(store, sid, clock=ManualClock(), max_rows=2, busy_timeout_s=0.125)
    seen = []
    store.conn.set_trace_callback(seen.append)
    rec.record(*tick_row(0))
    rec.record(*tick_row(1))
    store.conn.set_trace_callback(None)
    assert seen[0] == "PRAGMA busy_timeout = 125" and seen[-1] == "PRAGMA busy_timeout = 5000"
    assert rec.commits == 1
    rec.close()


def test_recorder_refuses_closed_or_finished_sessions(store: SessionStore) -> None:
    sid = new_session(store)
    rec = SessionRecorder(store, sid)
    rec.record(*tick_row(0))
    rec.close("aborted", score=1.0, metrics={"why": "quit"})
    info = store.get_session(sid)
    assert (info["status"], info["score"], info["metrics"]) == ("aborted", 1.0, {"why": "quit"})
    with pytest.raises(StoreError, match="closed"):
        rec.record(*tick_row(1))
    with pytest.raises(StoreError, match="closed"):
        rec.close()
    with pytest.raises(StoreError, match="not running"):
        SessionRecorder(store, sid)
    with pytest.raises(KeyError):
        SessionRecorder(store, 12345)
    with pytest.raises(ValueError):
        SessionRecorder(store, new_session(store), max_interval_s=0)


def test_context_manager_aborts_on_exception(store: SessionStore) -> None:
    sid = new_session(store)
    with pytest.raises(RuntimeError), SessionRecorder(store, sid) as rec:
        rec.record(*tick_row(0))
        raise RuntimeError("level crashed")
    assert store.get_session(sid)["status"] == "aborted"
    assert len(store.read_samples(sid)) == 1


def test_non_numeric_outputs_get_a_clear_error(store: SessionStore) -> None:
    sid = new_session(store)
    rec = SessionRecorder(store, sid)
    t, s, a, _ = tick_row(0)
    with pytest.raises(TypeError, match="'label'"):
        rec.record(t, s, a, StepResult(Performance(), outputs={"ok": 1.0, "label": "x"}))


def inherited_rows(store: SessionStore, sid: int) -> list[bool]:
    layouts = {
        i: Layout.from_json(spec)
        for i, spec in store.conn.execute("SELECT id, spec FROM layouts WHERE session_id=?", (sid,))
    }
    rows = store.conn.execute("SELECT layout FROM samples WHERE session_id=? ORDER BY seq", (sid,))
    return [layouts[r[0]].adapt_inherited for r in rows]


def test_a_repeated_adaptation_state_is_stored_once_and_reads_back_exactly(
    store: SessionStore,
) -> None:
    nan = math.nan
    a = AdaptState((0.5,), (1.0,), (0.2, -0.1), (0.01, 0.02))
    states = [
        a,
        a,  # the same object
        AdaptState((0.5,), (1.0,), (0.2, -0.1), (0.01, 0.02)),  # equal values, new object
        AdaptState((0.5,), (1.0,), (0.2, -0.1), (0.01, -0.0)),  # -0.0 differs from 0.0 bitwise
        AdaptState((0.5,), (1.0,), (0.2, -0.1), (0.01, 0.0)),
        AdaptState((nan,), (1.0,), (0.2, -0.1), (0.01, 0.0)),
        AdaptState((nan,), (1.0,), (0.2, -0.1), (0.01, 0.0)),  # NaN repeats bitwise
        AdaptState((0.5, 0.5), (1.0,), (0.2,), (0.01, 0.0)),  # other shape, same floats
        a,
    ]
    sid = new_session(store)
    with SessionRecorder(store, sid) as rec:
        for i, adapt in enumerate(states):
            t, sample, _, result = tick_row(i)
            rec.record(t, sample, adapt, result)
    want = [False, True, True, False, False, False, True, False, False]
    assert inherited_rows(store, sid) == want
    sizes = [r[0] for r in store.conn.execute("SELECT length(data) FROM samples ORDER BY seq")]
    assert sizes[0] - sizes[1] == 6 * 8  # the six channel values are left out
    for r, want in zip(store.read_records(sid), states, strict=True):
        for channel in ("difficulty", "transparency", "assistance", "damping"):
            assert [bits(v) for v in r.adapt.get(channel)] == [bits(v) for v in want.get(channel)]


def test_a_row_inheriting_from_nothing_is_reported_as_corrupt(
    store: SessionStore, tmp_path: Path
) -> None:
    sid = new_session(store)
    with SessionRecorder(store, sid) as rec:
        for i in range(3):
            rec.record(*tick_row(i))
    store.conn.execute("DELETE FROM samples WHERE session_id=? AND seq=0", (sid,))
    with pytest.raises(CorruptStoreError, match="inherits"):
        store.read_records(sid)
    with pytest.raises(CorruptStoreError, match="inherits"):
        store.export_csv(sid, tmp_path / "out")


def test_resumed_recorder_continues_the_sequence(store: SessionStore) -> None:
    sid = new_session(store)
    rec = SessionRecorder(store, sid)
    for i in range(5):
        rec.record(*tick_row(i))
    rec.event(0.0, "a")
    rec.flush()
    rec2 = SessionRecorder(store, sid)  # e.g. after the app rebuilt its recorder
    for i in range(5, 8):
        rec2.record(*tick_row(i))
    rec2.event(1.0, "b")
    rec2.close()
    for i, r in enumerate(store.read_records(sid)):
        check_tick(r, i)
    # each recorder's first row carries the state: rows never inherit across recorders
    assert inherited_rows(store, sid) == [False, True, True, True, True, False, True, True]
    assert [e.kind for e in store.read_events(sid)] == ["a", "b"]


def record_run(store: SessionStore, seed: int, tweak_at: int | None = None) -> int:
    sid = new_session(store, seed)
    with SessionRecorder(store, sid, max_rows=64) as rec:
        for i in range(300):
            t, s, a, r = tick_row(i)
            if i == tweak_at:
                s = Sample.make(s.t, s.position + 1e-12, s.velocity, s.force, extra=s.extra)
            rec.record(t, s, a, r)
            if i % 50 == 0:
                rec.event(t, "trial_start", {"n": i // 50})
    return sid


def test_digest_and_first_difference(store: SessionStore) -> None:
    a, b = record_run(store, 1), record_run(store, 2)
    c = record_run(store, 3, tweak_at=123)
    assert store.session_digest(a) == store.session_digest(b)
    assert store.first_difference(a, b) is None
    assert store.session_digest(a) != store.session_digest(c)
    diff = store.first_difference(a, c)
    assert diff is not None and "seq 123" in diff and "position" in diff
    short = new_session(store)
    with SessionRecorder(store, short) as rec:
        rec.record(*tick_row(0))
    assert store.first_difference(a, short) == f"session {a} has more samples (from seq 1)"
    assert store.first_difference(short, a) == f"session {a} has more samples (from seq 1)"


def test_pending_rows_are_bounded_while_commits_fail(tmp_path: Path) -> None:
    store = SessionStore(tmp_path / "s.db", busy_timeout_s=0)
    sid = new_session(store)
    rec = SessionRecorder(
        store, sid, clock=ManualClock(), max_rows=4, max_pending=10, busy_timeout_s=0
    )
    blocker = sqlite3.connect(store.path, isolation_level=None)
    blocker.execute("BEGIN IMMEDIATE")
    try:
        with pytest.raises(StoreError, match="11 rows pending"):
            for i in range(20):
                rec.record(*tick_row(i))
        assert rec.rows_recorded == 11  # nothing was dropped silently
    finally:
        blocker.execute("ROLLBACK")
        blocker.close()
    rec.close()
    assert len(store.read_samples(sid)) == 11
    store.close()


def test_first_difference_covers_events_and_changes(store: SessionStore) -> None:
    def run(coin: float, source: str) -> int:
        sid = new_session(store)
        with SessionRecorder(store, sid) as rec:
            rec.record(*tick_row(0))
            rec.event(0.0, "coin", {"value": coin})
            rec.param_change(ParamChange(0.0, "difficulty", (0.5,), (0.6,), source))
        return sid

    a, b, c = run(1.0, "engine"), run(2.0, "engine"), run(1.0, "script")
    assert store.first_difference(a, run(1.0, "engine")) is None
    assert (store.first_difference(a, b) or "").startswith("event 0:")
    assert (store.first_difference(a, c) or "").startswith("param change 0:")
    assert len({store.session_digest(s) for s in (a, b, c)}) == 3
