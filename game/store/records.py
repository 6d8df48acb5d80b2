"""Recorded rows: how a tick is packed into one ``samples`` row and decoded again.

A row's numbers are one float64 blob split by its :class:`Layout` (stored once
per session and layout); :class:`Record` and :class:`RecordedEvent` are what a
reader gets back (docs/data-format.md).
"""

from __future__ import annotations

import dataclasses
import json
import math
import struct
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any  # Any: JSON-like values and SQLite row values

import numpy as np

from adaptation.state import CHANNELS, AdaptState
from devices.base import Sample
from game.store.errors import CorruptStoreError

F64 = np.dtype("<f8")


#: the sample segments of a layout: what a ``sample_batches`` row packs per sample
_SAMPLE_SEGMENTS = ("position", "velocity", "force", "emg", "extra")


def parse_json(text: Any, where: str) -> Any:
    """A JSON column's value; damaged text raises :class:`CorruptStoreError` naming ``where``."""
    try:
        return json.loads(text)
    except (ValueError, TypeError) as exc:
        raise CorruptStoreError(f"{where}: damaged JSON in the session database ({exc})") from None


def json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (set, frozenset)):
        return sorted(obj, key=repr)
    if isinstance(obj, Path):
        return str(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.asdict(obj)
    if isinstance(obj, AdaptState):
        return obj.as_dict()
    raise TypeError(f"{type(obj).__name__} is not JSON serializable")


def dumps(obj: Any) -> str:
    """JSON text for the store: numpy scalars/arrays, tuples, sets and dataclasses allowed."""
    return json.dumps(obj, default=json_default, separators=(",", ":"), sort_keys=False)


_PACKERS: dict[int, Callable[..., bytes]] = {}


def packer(n: int) -> Callable[..., bytes]:
    pack = _PACKERS.get(n)
    if pack is None:
        pack = _PACKERS[n] = struct.Struct(f"<{n}d").pack
    return pack


def pack_floats(values: Iterable[float]) -> bytes:
    """Little-endian float64 blob of ``values`` (the store's array encoding)."""
    vals = tuple(values)
    return packer(len(vals))(*vals)


def array_blob(values: Any) -> bytes:
    """Slow path of the per-tick packing: anything array-like to a float64 blob."""
    return np.ascontiguousarray(values, dtype=F64).reshape(-1).tobytes()


def sample_blobs(sample: Sample) -> tuple[bytes, bytes, bytes, bytes, int | None]:
    """(position, velocity, force, emg) packed as float64 bytes, and the emg length in
    bytes (None without EMG): what a samples row and a sample_batches run store."""
    a = sample.position
    pb = a.tobytes() if type(a) is np.ndarray and a.dtype is F64 else array_blob(a)
    a = sample.velocity
    vb = a.tobytes() if type(a) is np.ndarray and a.dtype is F64 else array_blob(a)
    a = sample.force
    fb = a.tobytes() if type(a) is np.ndarray and a.dtype is F64 else array_blob(a)
    e = sample.emg
    if e is None:
        return pb, vb, fb, b"", None
    mb = e.tobytes() if type(e) is np.ndarray and e.dtype is F64 else array_blob(e)
    return pb, vb, fb, mb, len(mb)


def nan_if_none(value: float | None) -> float:
    return math.nan if value is None else value


@dataclass(frozen=True, eq=False)
class Record:
    """One recorded tick, read back from ``samples``.

    Attributes:
        seq: row number within the session, from 0.
        t: session time, s.
        sample: the device sample, or None when the device had none that tick.
        adapt: the adaptation state recorded with the tick.
        error: ``perf.error`` per joint, level unit.
        trial_outcome: ``perf.trial_outcome`` (set on the tick a trial ends).
        signals: ``perf.signals``.
        outputs: the level's ``StepResult.outputs``.
        batch: every sample the level got that tick, oldest first (a level with
            ``wants_batches``; ``sample`` is the newest, or the held one for an
            empty batch); None when the session recorded no batches.
    """

    seq: int
    t: float
    sample: Sample | None
    adapt: AdaptState
    error: tuple[float, ...] = ()
    trial_outcome: float | None = None
    signals: Mapping[str, float] = field(default_factory=dict)
    outputs: Mapping[str, float] = field(default_factory=dict)
    batch: tuple[Sample, ...] | None = None


@dataclass(frozen=True)
class RecordedEvent:
    """One row of ``events``: session time in s, kind and JSON data."""

    t: float
    kind: str
    data: Any


#: Segments of ``samples.data`` in the order they are packed.
SEGMENTS: tuple[str, ...] = (
    "position",
    "velocity",
    "force",
    "emg",
    "extra",
    "difficulty",
    "transparency",
    "assistance",
    "damping",
    "error",
    "signals",
    "outputs",
)


NAMED_SEGMENTS = ("extra", "signals", "outputs")


@dataclass(frozen=True)
class Layout:
    """How one ``samples.data`` blob splits into channels (see docs/data-format.md).

    Counts are float64 elements; named segments list their names in order.
    ``emg`` is None when the sample carried no EMG. With ``adapt_inherited``
    the four adaptation channels (widths as given) are not in the blob: the
    row has the adaptation state of the session's previous row (schema 3).
    """

    position: int = 0
    velocity: int = 0
    force: int = 0
    emg: int | None = None
    extra: tuple[str, ...] = ()
    difficulty: int = 0
    transparency: int = 0
    assistance: int = 0
    damping: int = 0
    error: int = 0
    signals: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    adapt_inherited: bool = False

    def to_json(self) -> str:
        d: dict[str, Any] = {k: getattr(self, k) for k in SEGMENTS}
        if self.adapt_inherited:  # only then: older layouts keep their exact text
            d["adapt_inherited"] = True
        return dumps(d)

    @classmethod
    def from_json(cls, text: str) -> Layout:
        d = json.loads(text)
        fields: dict[str, Any] = {
            k: tuple(d[k]) if k in NAMED_SEGMENTS else d[k] for k in SEGMENTS if k in d
        }
        return cls(**fields, adapt_inherited=bool(d.get("adapt_inherited", False)))

    def width(self, segment: str) -> int:
        """Values of ``segment`` per tick (CSV columns)."""
        v = getattr(self, segment)
        return len(v) if segment in NAMED_SEGMENTS else (v or 0)

    def stored(self, segment: str) -> int:
        """Values of ``segment`` in the data blob (0 for inherited adaptation channels)."""
        if self.adapt_inherited and segment in CHANNELS:
            return 0
        return self.width(segment)

    def bounds(self) -> dict[str, tuple[int, int]]:
        """``segment -> (start, stop)`` element offsets into the data blob."""
        out, i = {}, 0
        for k in SEGMENTS:
            n = self.stored(k)
            out[k] = (i, i + n)
            i += n
        return out

    @property
    def size(self) -> int:
        """float64 values in the data blob."""
        return sum(self.stored(k) for k in SEGMENTS)


SAMPLE_COLUMNS = "seq, t, sample_t, valid, trial_outcome, layout, data"


INSERT_EVENT = "INSERT INTO events (session_id, seq, t, kind, data) VALUES (?, ?, ?, ?, ?)"


INSERT_CHANGE = (
    "INSERT INTO param_changes (session_id, seq, t, name, source, old, new) "
    "VALUES (?, ?, ?, ?, ?, ?, ?)"
)


INSERT_LAYOUT = "INSERT INTO layouts (session_id, id, spec) VALUES (?, ?, ?)"


_UNCHECKED = object()


def row_decoder(layout: Layout, adapt_cache: dict[bytes, AdaptState]) -> Callable[..., Record]:
    """A row decoder for one layout (offsets computed once).

    ``adapt_cache`` is shared by the decoders of one read, so every tick with
    the same adaptation state gets the same :class:`AdaptState` object. A
    layout with ``adapt_inherited`` takes the state of the previous record.
    """
    b = layout.bounds()
    size = layout.size * 8
    p0, p1 = b["position"]
    v0, v1 = b["velocity"]
    f0, f1 = b["force"]
    m0, m1 = b["emg"]
    x0, x1 = b["extra"]
    a0, a1 = b["difficulty"][0], b["damping"][1]
    cuts = [(b[c][0] - a0, b[c][1] - a0) for c in CHANNELS]
    r0, r1 = b["error"]
    s0, s1 = b["signals"]
    o0, o1 = b["outputs"]
    has_emg = layout.emg is not None
    extra_names, signal_names, output_names = layout.extra, layout.signals, layout.outputs
    lens = b"".join(struct.pack("<I", j - i) for i, j in cuts)
    inherited = layout.adapt_inherited
    widths = tuple(layout.width(c) for c in CHANNELS)
    checked: object = _UNCHECKED

    def decode(
        seq: int,
        t: float | None,
        sample_t: float | None,
        valid: int | None,
        outcome: float | None,
        data: bytes,
        prev: Record | None,
    ) -> Record:
        if len(data) != size:
            raise CorruptStoreError(
                f"sample {seq}: data has {len(data)} bytes, its layout needs {size}"
            )
        arr = np.frombuffer(data, dtype=F64)
        sample = None
        if valid is not None:
            sample = Sample(
                nan_if_none(sample_t),
                arr[p0:p1],
                arr[v0:v1],
                arr[f0:f1],
                arr[m0:m1] if has_emg else None,
                dict(zip(extra_names, arr[x0:x1].tolist(), strict=True)),
                bool(valid),
            )
        if inherited:
            nonlocal checked
            adapt = None if prev is None else prev.adapt
            if adapt is not checked:  # a shape check once per distinct state
                if adapt is None or tuple(len(adapt.get(c)) for c in CHANNELS) != widths:
                    raise CorruptStoreError(
                        f"sample {seq}: inherits the adaptation state, but the previous row "
                        "has none of that shape"
                    )
                checked = adapt
        else:
            key = lens + data[a0 * 8 : a1 * 8]
            adapt = adapt_cache.get(key)
            if adapt is None:
                vals = arr[a0:a1].tolist()
                adapt = adapt_cache[key] = AdaptState(*(tuple(vals[i:j]) for i, j in cuts))
        return Record(
            seq=seq,
            t=nan_if_none(t),
            sample=sample,
            adapt=adapt,  # type: ignore[arg-type]  # never None: None fails the check above
            error=tuple(arr[r0:r1].tolist()),
            trial_outcome=outcome,
            signals=dict(zip(signal_names, arr[s0:s1].tolist(), strict=True)),
            outputs=dict(zip(output_names, arr[o0:o1].tolist(), strict=True)),
        )

    return decode


def decode_batch(
    layout: Layout, seq: int, n: int, times: bytes, valid: bytes, data: bytes
) -> list[Sample]:
    """The ``n`` samples of one ``sample_batches`` row (its layout's sample segments)."""
    b = layout.bounds()
    width = b["extra"][1]  # the sample segments come first in every layout
    if len(times) != 8 * n or len(valid) != n or len(data) != 8 * n * width:
        raise CorruptStoreError(
            f"batch of tick {seq}: {len(times)}/{len(valid)}/{len(data)} bytes of times, "
            f"flags and data do not hold {n} samples of {width} values"
        )
    ts = np.frombuffer(times, dtype=F64).tolist()
    arr = np.frombuffer(data, dtype=F64).reshape(n, width) if n else np.zeros((0, width))
    p0, p1 = b["position"]
    v0, v1 = b["velocity"]
    f0, f1 = b["force"]
    m0, m1 = b["emg"]
    x0, x1 = b["extra"]
    names = layout.extra
    has_emg = layout.emg is not None
    return [
        Sample(
            ts[i],
            row[p0:p1],
            row[v0:v1],
            row[f0:f1],
            row[m0:m1] if has_emg else None,
            dict(zip(names, row[x0:x1].tolist(), strict=True)),
            bool(valid[i]),
        )
        for i, row in enumerate(arr)
    ]
