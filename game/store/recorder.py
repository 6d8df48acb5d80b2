"""Recording a running session: its per-tick rows buffered and committed in batches.

A killed process loses at most the last batch (WAL, ``synchronous=NORMAL``).
"""

from __future__ import annotations

import logging
import math
import sqlite3
import struct
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any  # Any: JSON-like values and SQLite row values

import numpy as np

from adaptation.engine import ParamChange
from adaptation.state import CHANNELS, AdaptState
from devices.base import Sample, SampleBatch, SampleBlock
from devices.clock import Clock
from game.store import privacy
from game.store.db import StoreTables
from game.store.errors import StoreError
from game.store.records import (
    F64,
    Layout,
    array_blob,
    dumps,
    pack_floats,
    packer,
    sample_blobs,
)
from levels.base import StepResult

log = logging.getLogger(__name__)


class SessionRecorder:
    """Buffers one session's rows and commits them in batches.

    A batch commits when ``max_interval_s`` of wall-clock time (from
    ``clock``) has passed since the last commit, or when ``max_rows`` rows are
    pending, whichever comes first; so a headless run faster than real time
    still commits every ``max_rows`` rows and a real-time run at least
    ``1 / max_interval_s`` times per second while rows arrive. A failed
    commit triggered from :meth:`record` (database locked, disk full) is
    logged and retried after ``retry_after_s``; such automatic commits wait at
    most ``busy_timeout_s`` for another process's lock, so a busy database
    never stalls the game loop for long. :meth:`flush` and :meth:`close` wait
    the store's full timeout and raise.

    A row whose adaptation state is bit for bit the previous row's leaves the
    state out (layout ``adapt_inherited``, docs/data-format.md); the first
    row a recorder writes always carries it.

    Args:
        store: the open store.
        session_id: a ``running`` session of ``store``.
        clock: wall-clock seconds (a callable or an object with ``now()``).
        max_interval_s: longest time between commits while rows arrive, s (> 0).
        max_rows: most rows (samples + events + changes) per batch (>= 1).
        max_pending: rows kept across failed commits; beyond that :meth:`record`
            raises :class:`StoreError` rather than grow without bound.
        busy_timeout_s: lock wait of an automatic commit, s.
        retry_after_s: pause after a failed automatic commit before the next try, s.
    """

    def __init__(
        self,
        store: StoreTables,
        session_id: int,
        *,
        clock: Callable[[], float] | Clock = time.monotonic,
        max_interval_s: float = 0.05,
        max_rows: int = 2000,
        max_pending: int = 200_000,
        busy_timeout_s: float = 0.25,
        retry_after_s: float = 0.5,
    ) -> None:
        if not max_interval_s > 0:
            raise ValueError("max_interval_s must be > 0")
        if max_rows < 1:
            raise ValueError("max_rows must be >= 1")
        self.store = store
        self.session_id = int(session_id)
        status = store.get_session(self.session_id)["status"]
        if status != "running":
            raise StoreError(f"{store.path}: session {session_id} is {status}, not running")
        self._clock: Callable[[], float] = clock.now if hasattr(clock, "now") else clock
        self.max_interval_s = float(max_interval_s)
        self.max_rows = int(max_rows)
        self.max_pending = int(max_pending)
        self._busy_ms = max(0, int(busy_timeout_s * 1000))
        self.retry_after_s = float(retry_after_s)
        self._retry_at = -math.inf
        self._seq, self._event_seq, self._change_seq = store.next_seqs(self.session_id)
        self._layouts: dict[Layout, int] = {v: k for k, v in store.layouts(self.session_id).items()}
        self._layout_rows: list[tuple[Any, ...]] = []
        self._key_ids: dict[tuple[Any, ...], int] = {}
        self._key: tuple[Any, ...] = ()
        self._layout = -1
        self._adapt_obj: AdaptState | None = None
        self._adapt_blob = b""
        self._adapt_lens: tuple[int, ...] = ()
        # the first row of a recorder carries its state (a resumed session included)
        self._has_prev = False
        self._samples: list[tuple[Any, ...]] = []
        self._batches: list[tuple[Any, ...]] = []
        self._events: list[tuple[Any, ...]] = []
        self._changes: list[tuple[Any, ...]] = []
        self._pending = 0
        self._last_commit = self._clock()
        self._last_t: float | None = None
        self.closed = False
        #: committed batches, committed sample rows, failed commit attempts
        self.commits = 0
        self.rows_committed = 0
        self.failed_commits = 0
        self.last_error: Exception | None = None

    # -- hot path -------------------------------------------------------------
    def _layout_for(self, key: tuple[Any, ...]) -> int:
        """Layout id for a key of byte lengths and names (see :meth:`record`)."""
        layout = self._key_ids.get(key)
        if layout is not None:  # a level switching between output sets stays cheap
            return layout
        lp, lv, lf, le, ek, (ld, lt, la, lm), lerr, sk, ok, inherit = key
        lay = Layout(
            lp // 8, lv // 8, lf // 8, None if le is None else le // 8, ek,
            ld // 8, lt // 8, la // 8, lm // 8, lerr // 8, sk, ok, inherit,
        )  # fmt: skip
        layout = self._layouts.get(lay)
        if layout is None:
            layout = max(self._layouts.values(), default=-1) + 1
            self._layouts[lay] = layout
            self._layout_rows.append((layout, lay.to_json()))
        self._key_ids[key] = layout
        return layout

    def record(
        self,
        t: float,
        sample: Sample | None,
        adapt: AdaptState,
        result: StepResult,
        batch: Sequence[Sample] | SampleBatch | None = None,
    ) -> None:
        """Buffer one tick: the sample, the adaptation state and the level's outputs.

        ``batch``: every sample the level got this tick, oldest first (a level
        with ``wants_batches``; ``sample`` is then the batch's newest or held
        one); stored in ``sample_batches``, an empty batch too, so a replay
        hands the level the same batches again. ``result.events`` are not
        written here: the shell passes them, with its own events (pause,
        device stale), to :meth:`event`. Values are packed now, so later
        mutation of the inputs cannot change the recording.
        """
        if self.closed:
            raise StoreError(f"session {self.session_id}: the recorder is closed")
        t = float(t)
        if sample is None:
            sample_t = valid = None
            pb = vb = fb = mb = xb = b""
            le = None
            ek: tuple[str, ...] = ()
        else:
            sample_t = float(sample.t)
            valid = 1 if sample.valid else 0
            # sample_blobs, inline: float64 arrays are their own bytes
            a = sample.position
            pb = a.tobytes() if type(a) is np.ndarray and a.dtype is F64 else array_blob(a)
            a = sample.velocity
            vb = a.tobytes() if type(a) is np.ndarray and a.dtype is F64 else array_blob(a)
            a = sample.force
            fb = a.tobytes() if type(a) is np.ndarray and a.dtype is F64 else array_blob(a)
            e = sample.emg
            if e is None:
                mb, le = b"", None
            else:
                mb = e.tobytes() if type(e) is np.ndarray and e.dtype is F64 else array_blob(e)
                le = len(mb)
            x = sample.extra
            if x:
                ek = tuple(x)
                try:
                    xb = packer(len(ek))(*x.values())
                except (struct.error, TypeError):
                    xb = self._pack_named(x, ek, "sample.extra")  # raises, naming the values
            else:
                ek, xb = (), b""
        # the state mostly holds for many ticks: a row repeating the previous row's
        # state leaves it out (layout "adapt_inherited"), ~48 B of a 2-DOF tick
        if adapt is not self._adapt_obj:
            blobs = [pack_floats(adapt.get(c)) for c in CHANNELS]
            blob = b"".join(blobs)
            lens = tuple(len(b) for b in blobs)
            inherit = self._has_prev and blob == self._adapt_blob and lens == self._adapt_lens
            self._adapt_obj = adapt
            self._adapt_blob = blob
            self._adapt_lens = lens
        else:
            inherit = self._has_prev
        perf = result.perf
        error = perf.error
        outcome = perf.trial_outcome
        if outcome is not None:
            outcome = float(outcome)
        signals = perf.signals
        outputs = result.outputs
        try:
            rb = packer(len(error))(*error) if error else b""
            if signals:
                sk = tuple(signals)
                sb = packer(len(sk))(*signals.values())
            else:
                sk, sb = (), b""
            if outputs:
                ok = tuple(outputs)
                ob = packer(len(ok))(*outputs.values())
            else:
                ok, ob = (), b""
        except (struct.error, TypeError):  # say which values are not numbers
            if error:
                pack_floats(error)
            if signals:
                self._pack_named(signals, tuple(signals), "perf.signals")
            self._pack_named(outputs, tuple(outputs), "outputs")
            raise
        key = (len(pb), len(vb), len(fb), le, ek, self._adapt_lens, len(rb), sk, ok, inherit)
        if key != self._key:
            self._key = key
            self._layout = self._layout_for(key)
        seq = self._seq
        self._seq = seq + 1
        self._samples.append(
            (seq, t, sample_t, valid, outcome, self._layout,
             b"".join((pb, vb, fb, mb, xb, b"" if inherit else self._adapt_blob, rb, sb, ob)))
        )  # fmt: skip
        if batch is not None:
            self._add_batch(seq, batch)
        self._has_prev = True
        self._last_t = t
        self._pending += 1
        if self._pending >= self.max_rows or (
            self._clock() - self._last_commit >= self.max_interval_s
        ):
            self._flush(raise_errors=False)

    def _add_block(self, seq: int, block: SampleBlock) -> None:
        """Buffer one tick's block as one row, packed as arrays: the same bytes as its
        samples one by one (position, velocity, force, EMG per sample)."""
        n = len(block)
        head = block.position.tobytes() + block.velocity.tobytes() + block.force.tobytes()
        emg = block.emg.tobytes()
        width = len(emg) // n
        data = b"".join([head + emg[i : i + width] for i in range(0, len(emg), width)])
        key = (
            block.position.size * 8, block.velocity.size * 8, block.force.size * 8,
            width, (), (0, 0, 0, 0), 0, (), (), False,
        )  # fmt: skip
        valid = b"\x01" * n if block.in_order else block.valid.astype(np.uint8).tobytes()
        self._batches.append(
            (seq, 0, n, self._layout_for(key), block.times.astype(F64).tobytes(), valid, data)
        )
        self._pending += 1

    def _add_batch(self, seq: int, batch: Sequence[Sample] | SampleBatch) -> None:
        """Buffer the rows of one tick's batch: a run of samples of one shape per row."""
        if isinstance(batch, SampleBatch):
            block = batch.block
            if block is not None and len(block) and block.emg.ndim == 2:
                self._add_block(seq, block)
                return
            batch = batch.samples
        runs: list[tuple[tuple[Any, ...], list[float], bytearray, list[bytes]]] = []
        for s in batch:
            pb, vb, fb, mb, le = sample_blobs(s)
            x = s.extra
            ek = tuple(x) if x else ()
            xb = self._pack_named(x, ek, "sample.extra") if x else b""
            key = (len(pb), len(vb), len(fb), le, ek, (0, 0, 0, 0), 0, (), (), False)
            if not runs or runs[-1][0] != key:
                runs.append((key, [], bytearray(), []))
            run = runs[-1]
            run[1].append(float(s.t))
            run[2].append(1 if s.valid else 0)
            run[3].append(b"".join((pb, vb, fb, mb, xb)))
        if not runs:  # an empty batch is a row too: the replay gives an empty batch back
            runs.append(((0, 0, 0, None, (), (0, 0, 0, 0), 0, (), (), False), [], bytearray(), []))
        for part, (key, times, valid, blobs) in enumerate(runs):
            self._batches.append(
                (seq, part, len(times), self._layout_for(key),
                 pack_floats(times), bytes(valid), b"".join(blobs))
            )  # fmt: skip
        self._pending += len(runs)

    @staticmethod
    def _pack_named(values: Mapping[str, float], names: tuple[str, ...], what: str) -> bytes:
        try:
            return packer(len(names))(*values.values())
        except (struct.error, TypeError) as exc:
            bad = [k for k, v in values.items() if not isinstance(v, (int, float, np.number))]
            raise TypeError(f"{what} must be numeric scalars; not numeric: {bad}") from exc

    # -- other rows -------------------------------------------------------------
    def _add_event(self, t: float, kind: str, data: Any) -> None:
        if not isinstance(kind, str) or not kind:
            raise ValueError("event kind must be a non-empty string")
        try:
            if isinstance(data, Mapping):
                data = privacy.scrub_paths(dict(data))
                if privacy.has_free_text(data):
                    data = privacy.redact_free_text(data, self.store.keep_free_text)
            text = dumps(data)
        except (TypeError, ValueError):
            # never lose an event (or crash the game) over one odd value
            text = dumps({"repr": repr(data)})
        self._events.append((self._event_seq, float(t), kind, text))
        self._event_seq += 1
        self._pending += 1

    def event(self, t: float, kind: str, data: Mapping[str, Any] | None = None) -> None:
        """Buffer a shell event (``pause``, ``device_stale``, ...) at session time ``t`` s."""
        if self.closed:
            raise StoreError(f"session {self.session_id}: the recorder is closed")
        self._add_event(t, kind, {} if data is None else data)
        self.maybe_flush()

    def param_change(self, change: ParamChange) -> None:
        """Buffer a logged channel or parameter change (engine, therapist or script)."""
        if self.closed:
            raise StoreError(f"session {self.session_id}: the recorder is closed")

        def text(v: Any) -> str:
            try:
                return dumps(v)
            except (TypeError, ValueError):
                return dumps(repr(v))

        self._changes.append(
            (self._change_seq, float(change.t), str(change.name),
             str(change.source), text(change.old), text(change.new))
        )  # fmt: skip
        self._change_seq += 1
        self._pending += 1
        self.maybe_flush()

    # -- committing -------------------------------------------------------------
    @property
    def pending(self) -> int:
        """Rows buffered but not committed yet."""
        return self._pending

    @property
    def rows_recorded(self) -> int:
        """Sample rows recorded so far (committed or pending)."""
        return self._seq

    def maybe_flush(self) -> bool:
        """Commit if rows are pending and the interval has passed (call once per frame)."""
        if self._pending and (
            self._pending >= self.max_rows
            or self._clock() - self._last_commit >= self.max_interval_s
        ):
            return self._flush(raise_errors=False)
        return False

    def flush(self) -> None:
        """Commit every pending row now; raises on database errors."""
        self._flush(raise_errors=True)

    def _flush(self, raise_errors: bool) -> bool:
        if not self._pending and not self._layout_rows:
            self._last_commit = self._clock()
            return False
        if not raise_errors and self._clock() < self._retry_at:
            if self._pending > self.max_pending:
                raise StoreError(
                    f"{self.store.path}: cannot commit session {self.session_id} "
                    f"({self._pending} rows pending): {self.last_error}"
                )
            return False  # backing off after a failed commit
        samples, batches, events, changes, layouts = (
            self._samples,
            self._batches,
            self._events,
            self._changes,
            self._layout_rows,
        )
        try:
            self.store.append_rows(
                self.session_id,
                layouts=layouts,
                samples=samples,
                batches=batches,
                events=events,
                changes=changes,
                busy_timeout_ms=None if raise_errors else self._busy_ms,
            )
        except sqlite3.OperationalError as exc:
            self.failed_commits += 1
            self.last_error = exc
            self._last_commit = self._clock()
            self._retry_at = self._last_commit + self.retry_after_s
            if raise_errors or self._pending > self.max_pending:
                raise StoreError(
                    f"{self.store.path}: cannot commit session {self.session_id} "
                    f"({self._pending} rows pending): {exc}"
                ) from exc
            log.warning(
                "%s: commit failed (%s); retrying with the next batch", self.store.path, exc
            )
            return False
        self._samples, self._batches, self._events = [], [], []
        self._changes, self._layout_rows = [], []
        self._retry_at = -math.inf
        self.rows_committed += len(samples)
        self.commits += 1
        self._pending = 0
        self._last_commit = self._clock()
        return True

    def close(
        self,
        status: str = "complete",
        score: float | None = None,
        duration_s: float | None = None,
        metrics: Mapping[str, Any] | None = None,
    ) -> None:
        """Commit what is pending and end the session (``duration_s`` defaults to the last t)."""
        if self.closed:
            raise StoreError(f"session {self.session_id}: the recorder is already closed")
        self.flush()
        if duration_s is None:
            duration_s = self._last_t
        self.store.end_session(self.session_id, status, score, duration_s, metrics)
        self.closed = True

    def __enter__(self) -> SessionRecorder:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if not self.closed:
            self.close("aborted" if exc_type is not None else "complete")
