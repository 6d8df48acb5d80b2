"""Sample blocks: a source's packet of EMG samples handled as arrays.

A block must give the level, the safety gate's counters and the recording exactly
what the same samples handed over one by one give: the block is a faster path,
never a different result.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_devices_batches import BatchDevice, opened

from devices.base import Sample, SampleBatch, SampleBlock
from devices.safety import SafetyLimits

CH = 3


class BlockDevice(BatchDevice):
    """Hands over whatever the test queued: a block or a list of samples."""

    def read_batch(self):
        out, self.pending = self.pending, []
        return out


def _block(times, rows, force=0.0):
    return SampleBlock.make(times, [0.0], [0.0], [force], np.asarray(rows, dtype=float))


def test_make_flags_each_sample_like_sample_make():
    rows = [[1.0, 2.0, 3.0], [math.nan, 0.0, 0.0], [4.0, 5.0, 6.0]]
    b = _block([0.1, 0.2, math.inf], rows)
    assert b.valid.tolist() == [True, False, False] and not b.in_order
    assert [s.valid for s in b] == [
        Sample.make(t, [0.0], [0.0], [0.0], emg=r).valid
        for t, r in zip([0.1, 0.2, math.inf], rows, strict=True)
    ]
    good = _block([0.1, 0.2, 0.3], [[1.0] * CH] * 3)
    assert good.in_order and good.valid.all() and len(good) == 3
    assert not _block([0.1, 0.1], [[1.0] * CH] * 2).in_order  # times must increase
    for arr in (good.times, good.emg, good.valid, good.position):
        assert not arr.flags.writeable
    with pytest.raises(ValueError, match="emg needs shape"):
        _block([0.1], [[1.0] * CH] * 2)


def test_batch_of_a_block_gives_the_same_samples_and_latest():
    b = _block([0.1, 0.2, 0.3], np.arange(9.0).reshape(3, 3))
    batch = SampleBatch(block=b)
    latest = batch.latest
    assert len(batch) == 3 and latest.t == 0.3 and latest.emg.tolist() == [6.0, 7.0, 8.0]
    assert batch.samples[-1] is latest  # the object latest gave out
    assert [s.t for s in batch] == [0.1, 0.2, 0.3]
    assert SampleBatch(block=_block([], np.zeros((0, CH)))).latest is None
    with pytest.raises(ValueError):
        SampleBatch((latest,), block=b)


def _deliver(blocks, as_block: bool, stale_gap: int | None):
    """Hand the blocks to a gate as blocks or as lists of samples; the record of what
    came out (time, valid, EMG) and the gate's counters and events."""
    dev = BlockDevice()
    gate, clock = opened(dev)
    out = []
    for i, b in enumerate(blocks):
        dev.pending = b if as_block else b.samples()
        clock.advance(0.2 if stale_gap is not None and i == stale_gap else 0.01)
        batch = gate.read_batch()
        out.append(
            (
                [(s.t, s.valid, s.emg.tolist()) for s in batch.samples],
                None if batch.latest is None else (batch.latest.t, batch.latest.valid),
            )
        )
    events = [(k, {x: v for x, v in d.items() if x != "now"}) for k, d in gate.drain_events()]
    return out, dict(gate.counters), events


times_step = st.sampled_from([0.001, 0.002, 0.0, -0.001, math.nan])
row = st.lists(st.sampled_from([0.0, 1.0, -3.0, math.nan]), min_size=CH, max_size=CH)


@settings(max_examples=150, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.lists(st.tuples(times_step, row), min_size=0, max_size=5),
            st.sampled_from([0.0, 0.0, 0.0, 20.0, math.nan]),  # the block's force reading
        ),
        min_size=1,
        max_size=6,
    ),
    st.one_of(st.none(), st.integers(0, 5)),
)
def test_a_gate_passes_a_block_exactly_as_its_samples(spec, stale_gap):
    t = 0.0
    blocks = []
    for samples, force in spec:
        times, rows = [], []
        for dt, r in samples:
            t = t + dt if math.isfinite(dt) else t
            times.append(t if math.isfinite(dt) else math.nan)
            rows.append(r)
        blocks.append(_block(times, np.asarray(rows, dtype=float).reshape(-1, CH), force))
    as_blocks = _deliver(blocks, True, stale_gap)
    as_samples = _deliver(blocks, False, stale_gap)
    assert repr(as_blocks) == repr(as_samples)  # NaN-aware: equal text, equal values


def test_the_fast_path_is_taken_for_a_clean_block():
    dev = BlockDevice()
    gate, clock = opened(dev)
    dev.pending = _block([0.01, 0.02], np.ones((2, CH)))
    clock.advance(0.01)
    batch = gate.read_batch()
    assert batch.block is not None and gate.counters["fresh_samples"] == 2
    dev.pending = _block([0.03, 0.04], [[1.0] * CH, [math.nan] * CH])
    clock.advance(0.01)
    slow = gate.read_batch()
    assert slow.block is None and [s.valid for s in slow] == [True, False]
    assert isinstance(gate, SafetyLimits)


def _recorded_rows(tmp_path, name, batches):
    from adaptation.engine import Performance
    from adaptation.state import AdaptState
    from game.store import SessionRecorder, SessionStore
    from levels.base import StepResult

    with SessionStore(tmp_path / f"{name}.db") as store:
        sid = store.start_session(None, "blocks", "sim", "training", 1, {})
        rec = SessionRecorder(store, sid)
        adapt = AdaptState((), (), (), ())
        for k, batch in enumerate(batches):
            rec.record(k / 300, batch.latest, adapt, StepResult(Performance()), batch)
        rec.flush()
        rows = store.conn.execute(
            "SELECT seq, part, n, layout, times, valid, data FROM sample_batches ORDER BY seq"
        ).fetchall()
        layouts = store.conn.execute("SELECT spec FROM layouts ORDER BY id").fetchall()
        replayed = [[(s.t, s.valid, s.emg.tolist()) for s in b] for _, b in store.iter_batches(
            sid, store.layouts(sid)
        )]  # fmt: skip
    return rows, layouts, replayed


def test_a_recorded_block_is_the_same_bytes_as_its_samples_and_replays_them(tmp_path):
    rng = np.random.default_rng(7)
    blocks = [
        SampleBlock.make(
            (4 * k + 1 + np.arange(4)) / 1200.0, np.zeros(2), np.zeros(2), np.zeros(2),
            rng.normal(0.0, 20.0, (4, 8)),
        )
        for k in range(5)
    ]  # fmt: skip
    as_blocks = _recorded_rows(tmp_path, "blocks", [SampleBatch(block=b) for b in blocks])
    as_samples = _recorded_rows(
        tmp_path, "samples", [SampleBatch(b.samples(), None) for b in blocks]
    )
    assert as_blocks[0] == as_samples[0] and as_blocks[1] == as_samples[1]
    assert as_blocks[2] == [[(s.t, s.valid, s.emg.tolist()) for s in b] for b in blocks]


def test_a_hostile_block_is_refused_without_stopping_the_gate():
    """Arrays that do not match, a writable EMG array, a block that claims to be in order
    but is not: never the fast path; what cannot be read at all is dropped and counted."""
    dev = BlockDevice()
    gate, clock = opened(dev)
    good = _block([0.01, 0.02], np.ones((2, CH)))
    mismatched = SampleBlock(good.times, good.position, good.velocity, good.force,
                             np.ones((3, CH)), good.valid, True)  # fmt: skip
    dev.pending = mismatched
    clock.advance(0.01)
    batch = gate.read_batch()
    assert len(batch) == 0 and gate.counters["device_errors"] == 1
    writable = np.ones((2, CH))
    liar = SampleBlock(np.array([0.03, 0.03]), good.position, good.velocity, good.force,
                       writable, good.valid, True)  # fmt: skip
    dev.pending = liar
    clock.advance(0.01)
    batch = gate.read_batch()
    assert batch.block is None  # checked sample by sample: the repeated time is not fresh
    assert [s.t for s in batch] == [0.03, 0.03]
    assert gate.counters["fresh_samples"] == 1
