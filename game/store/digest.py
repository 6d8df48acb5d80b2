"""Determinism support: a digest of everything a session recorded, and where two differ.

Wall-clock columns and the session id are left out, so two runs with the same
seed, script and config give the same digest.
"""

from __future__ import annotations

import dataclasses
import hashlib
import struct
from collections.abc import Iterator, Mapping
from typing import Any  # Any: JSON-like values and SQLite row values

import numpy as np

from adaptation.state import CHANNELS
from game.store.db import StoreTables
from game.store.records import SAMPLE_COLUMNS, Record, dumps


def _canonical(obj: Any) -> Any:
    """Comparable form in which NaN equals NaN and -0.0 differs from 0.0 (bitwise)."""
    if isinstance(obj, float):
        return ("f", struct.pack("<d", obj))
    if isinstance(obj, (list, tuple)):
        return tuple(_canonical(x) for x in obj)
    if isinstance(obj, Mapping):
        return tuple((k, _canonical(v)) for k, v in obj.items())
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return tuple(_canonical(getattr(obj, f.name)) for f in dataclasses.fields(obj))
    if isinstance(obj, np.ndarray):
        return ("a", obj.dtype.str, obj.shape, obj.tobytes())
    return obj


def _record_difference(a: Record, b: Record) -> str | None:
    if _canonical(a.t) != _canonical(b.t):
        return f"t {a.t!r} != {b.t!r}"
    if (a.sample is None) != (b.sample is None):
        return "one run had no device sample"
    if a.sample is not None and b.sample is not None:
        for name in ("t", "valid", "position", "velocity", "force", "emg", "extra"):
            va, vb = getattr(a.sample, name), getattr(b.sample, name)
            if _canonical(va) != _canonical(vb):
                return f"sample.{name} {va!r} != {vb!r}"
    for channel in CHANNELS:
        va, vb = a.adapt.get(channel), b.adapt.get(channel)
        if _canonical(va) != _canonical(vb):
            return f"adapt.{channel} {va!r} != {vb!r}"
    for name in ("error", "trial_outcome", "signals", "outputs"):
        va, vb = getattr(a, name), getattr(b, name)
        if _canonical(va) != _canonical(vb):
            return f"{name} {va!r} != {vb!r}"
    if (a.batch is None) != (b.batch is None):
        return "one run recorded a sample batch"
    if a.batch is not None and b.batch is not None:
        if len(a.batch) != len(b.batch):
            return f"batch of {len(a.batch)} samples != {len(b.batch)}"
        for i, (x, y) in enumerate(zip(a.batch, b.batch, strict=True)):
            if not x.equals(y):
                return f"batch sample {i} differs"
    return None


def _zip_longest(a: Iterator[Any], b: Iterator[Any], fill: object) -> Iterator[tuple[Any, Any]]:
    while True:
        x, y = next(a, fill), next(b, fill)
        if x is fill and y is fill:
            return
        yield x, y


# -- determinism support -----------------------------------------------------
def session_digest(store: StoreTables, session_id: int) -> str:
    """SHA-256 over everything recorded in the session (samples, events, changes).

    Wall-clock columns and the session id are left out, so two runs with the
    same seed, script and config give the same digest.
    """
    store.get_session(session_id)
    h = hashlib.sha256()

    def feed(table: str, cols: str, order: str = "seq") -> None:
        h.update(table.encode())
        for row in store.conn.execute(
            f"SELECT {cols} FROM {table} WHERE session_id=? ORDER BY {order}", (session_id,)
        ):
            for v in row:
                if v is None:
                    h.update(b"N")
                elif isinstance(v, float):
                    h.update(b"F" + struct.pack("<d", v))
                elif isinstance(v, int):
                    h.update(b"I" + str(v).encode() + b";")
                elif isinstance(v, bytes):
                    h.update(b"B" + str(len(v)).encode() + b":" + v)
                else:
                    s = str(v).encode()
                    h.update(b"S" + str(len(s)).encode() + b":" + s)

    layouts = store.layouts(session_id)
    h.update(dumps([(i, lay.to_json()) for i, lay in sorted(layouts.items())]).encode())
    feed("samples", SAMPLE_COLUMNS)
    if store.conn.execute(
        "SELECT 1 FROM sample_batches WHERE session_id=? LIMIT 1", (session_id,)
    ).fetchone():  # only then: a session without batches keeps its digest
        feed("sample_batches", "seq, part, n, layout, times, valid, data", "seq, part")
    feed("events", "seq, t, kind, data")
    feed("param_changes", "seq, t, name, source, old, new")
    return h.hexdigest()


def first_difference(store: StoreTables, session_a: int, session_b: int) -> str | None:
    """None if two sessions recorded the same thing, else where they first differ."""
    ra, rb = store.iter_records(session_a), store.iter_records(session_b)
    sentinel = object()
    for a, b in _zip_longest(ra, rb, sentinel):
        if a is sentinel or b is sentinel:
            longer, first = (session_b, b) if a is sentinel else (session_a, a)
            return f"session {longer} has more samples (from seq {first.seq})"
        why = _record_difference(a, b)
        if why:
            return f"sample seq {a.seq} (t={a.t!r} s): {why}"
    for what, read in (("event", store.read_events), ("param change", store.read_param_changes)):
        xa, xb = read(session_a), read(session_b)
        for i, (a, b) in enumerate(zip(xa, xb, strict=False)):
            if _canonical(a) != _canonical(b):
                return f"{what} {i}: {a!r} != {b!r}"
        if len(xa) != len(xb):
            return f"{what} count differs: {len(xa)} != {len(xb)}"
    return None
