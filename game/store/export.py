"""CSV export of one session (``python main.py export``; columns in docs/data-format.md).

Exports leave the lab: addresses and free text are redacted
(:mod:`game.store.privacy`).
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any  # Any: JSON-like values and SQLite row values

import numpy as np

from adaptation.state import CHANNELS
from game.store import privacy
from game.store.db import StoreTables
from game.store.errors import CorruptStoreError
from game.store.records import (
    F64,
    NAMED_SEGMENTS,
    SAMPLE_COLUMNS,
    SEGMENTS,
    Layout,
    dumps,
    nan_if_none,
)
from game.store.schema import SCHEMA_VERSION


def _write_csv(path: Path, header: list[str], rows: Iterable[list[str]]) -> Path:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        writer.writerows(rows)
    return path


def batch_table(store: StoreTables, session_id: int) -> tuple[list[str], Iterator[list[str]]]:
    """Header and rows of ``batches.csv``: every sample of every recorded batch (the
    signal at its own rate, e.g. every EMG sample), in order (docs/data-format.md)."""
    layouts = store.layouts(session_id)
    width = {
        k: max((lay.width(k) for lay in layouts.values()), default=0)
        for k in ("position", "velocity", "force", "emg")
    }
    extra: dict[str, None] = {}
    for lay in layouts.values():
        extra.update(dict.fromkeys(lay.extra))
    header = ["tick", "t", "sample_t", "valid"]
    for k in ("position", "velocity", "force", "emg"):
        header += [f"{k}_{i}" for i in range(width[k])]
    header += [f"extra_{n}" for n in extra]
    tick_t = dict(
        store.conn.execute("SELECT seq, t FROM samples WHERE session_id=?", (session_id,))
    )

    def rows() -> Iterator[list[str]]:
        for seq, samples in store.iter_batches(session_id, layouts):
            t = tick_t.get(seq)
            for smp in samples:
                row = [str(seq), "" if t is None else repr(t), repr(smp.t)]
                row.append("1" if smp.valid else "0")
                for k in ("position", "velocity", "force", "emg"):
                    arr = getattr(smp, k)
                    vals = [] if arr is None else arr.tolist()
                    row += [repr(v) for v in vals] + [""] * (width[k] - len(vals))
                row += ["" if n not in smp.extra else repr(smp.extra[n]) for n in extra]
                yield row

    return header, rows()


def _note(store: StoreTables, session_id: int) -> str:
    """The session's therapist note ("" when none, or in a database without notes)."""
    row = store.conn.execute(
        "SELECT note FROM session_notes WHERE session_id=?", (int(session_id),)
    ).fetchone()
    return "" if row is None else str(row[0])


# -- CSV export ------------------------------------------------------------------
def export_csv(
    store: StoreTables,
    session_id: int,
    out_dir: str | os.PathLike[str],
    *,
    free_text: bool = False,
) -> list[Path]:
    """Write ``samples.csv``, ``events.csv``, ``param_changes.csv`` and ``session.json``,
    and ``batches.csv`` for a session with sample batches (every EMG sample).

    Exports leave the lab: IP addresses other than loopback are replaced
    by ``[address]``, and free text that a setting allowed to be stored is
    replaced by a placeholder unless ``free_text`` is True
    (:mod:`game.store.privacy`). The therapist's note of the session is
    written (as ``note`` in ``session.json``) only with ``free_text``.

    Columns are documented in ``docs/data-format.md``. All files are
    written under temporary names of their own (``.samples.csv.XXXX.tmp``)
    and renamed only once every one is complete, all or none (a rename that
    fails puts back the files it replaced), so a reader never sees half a
    file and a failed export (a damaged row, a full disk, a name taken by a
    directory) leaves the directory as it was, without ``*.tmp`` files; a
    directory the export created is removed again. Returns the paths written.
    """
    session = store.get_session(session_id)
    out = Path(out_dir)
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    layouts = [lay for _, lay in sorted(store.layouts(session_id).items())]
    width = {k: max((lay.width(k) for lay in layouts), default=0) for k in SEGMENTS}
    names: dict[str, dict[str, None]] = {k: {} for k in NAMED_SEGMENTS}
    for lay in layouts:
        for k in NAMED_SEGMENTS:
            names[k].update(dict.fromkeys(getattr(lay, k)))
    prefix = {"extra": "extra_", "signals": "signal_", "outputs": "out_"}
    header = ["t", "sample_t", "valid"]
    for k in SEGMENTS:
        if k in NAMED_SEGMENTS:
            header += [prefix[k] + n for n in names[k]]
        else:
            col = f"adapt_{k}" if k in CHANNELS else k
            header += [f"{col}_{i}" for i in range(width[k])]
        if k == "error":
            header.append("trial_outcome")

    column = {name: i for i, name in enumerate(header)}
    i_outcome = column["trial_outcome"]

    def placement(lay: Layout) -> tuple[list[tuple[int, int]], list[tuple[int, int]], bool]:
        """(CSV column, index into the row's values) for every value of a layout.

        Returns the pairs of the stored values other than the adaptation
        state, those of the adaptation state (empty when inherited), and
        whether the row inherits the previous row's adaptation cells.
        """
        pairs: list[tuple[int, int]] = []
        adapt: list[tuple[int, int]] = []
        for k, (start, _) in lay.bounds().items():
            if k in NAMED_SEGMENTS:
                cols = [prefix[k] + n for n in getattr(lay, k)]
            else:
                col = f"adapt_{k}" if k in CHANNELS else k
                cols = [f"{col}_{i}" for i in range(lay.stored(k))]
            (adapt if k in CHANNELS else pairs).extend(
                (column[c], start + j) for j, c in enumerate(cols)
            )
        return pairs, adapt, lay.adapt_inherited

    places = {i: placement(lay) for i, lay in store.layouts(session_id).items()}
    sizes = {i: lay.size * 8 for i, lay in store.layouts(session_id).items()}
    n_cols = len(header)

    first_seq = store.conn.execute(
        "SELECT min(seq) FROM samples WHERE session_id=?", (session_id,)
    ).fetchone()[0]

    def sample_rows() -> Iterator[list[str]]:
        cur = store.conn.execute(
            f"SELECT {SAMPLE_COLUMNS} FROM samples WHERE session_id=? ORDER BY seq",
            (session_id,),
        )
        adapt_cells: list[tuple[int, str]] = []  # the last row's adaptation columns
        for seq, t, sample_t, valid, outcome, layout, data in cur:
            if layout not in sizes or not isinstance(data, bytes) or len(data) != sizes[layout]:
                raise CorruptStoreError(
                    f"{store.path}: session {session_id} sample {seq}: its data does not "
                    "match its layout (the row is damaged); nothing was exported"
                )
            row = [""] * n_cols
            row[0] = repr(nan_if_none(t))
            if valid is not None:
                row[1] = repr(nan_if_none(sample_t))
                row[2] = "1" if valid else "0"
            if outcome is not None:
                row[i_outcome] = repr(outcome)
            text = list(map(repr, np.frombuffer(data, dtype=F64).tolist()))
            pairs, adapt_pairs, inherited = places[layout]
            for c, v in pairs:
                row[c] = text[v]
            if inherited:
                if seq == first_seq:
                    raise CorruptStoreError(
                        f"{store.path}: session {session_id} sample {seq} inherits an "
                        "adaptation state but is the first row"
                    )
            else:
                adapt_cells = [(c, text[v]) for c, v in adapt_pairs]
            for c, cell in adapt_cells:
                row[c] = cell
            yield row

    def event_data(data: Any) -> Any:
        return data if free_text else privacy.strip_free_text(data)

    has_batches = (
        store.conn.execute(
            "SELECT 1 FROM sample_batches WHERE session_id=? LIMIT 1", (session_id,)
        ).fetchone()
        is not None
    )
    names_out: tuple[str, ...] = ("samples.csv", "events.csv", "param_changes.csv", "session.json")
    if has_batches:
        names_out += ("batches.csv",)
    finals = [out / name for name in names_out]
    for final in finals:
        if final.is_dir() or (final.is_symlink() and not final.exists()):
            raise OSError(
                f"{final}: is a directory or a symbolic link to nothing; the export "
                "was not written"
            )
    tmps: list[Path] = []

    def temporary(final: Path) -> Path:
        # a name of its own (never a file of the user's that happens to be called *.tmp)
        fd, name = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=out)
        os.close(fd)
        tmps.append(Path(name))
        return tmps[-1]

    try:
        written: dict[Path, Path] = {}
        written[finals[0]] = _write_csv(temporary(finals[0]), header, sample_rows())
        if has_batches:
            written[finals[4]] = _write_csv(temporary(finals[4]), *batch_table(store, session_id))
        written[finals[1]] = _write_csv(
            temporary(finals[1]),
            ["t", "kind", "data"],
            (
                [repr(e.t), e.kind, dumps(privacy.redact_addresses(event_data(e.data)))]
                for e in store.read_events(session_id)
            ),
        )
        written[finals[2]] = _write_csv(
            temporary(finals[2]),
            ["t", "name", "source", "old", "new"],
            (
                [
                    repr(c.t),
                    c.name,
                    c.source,
                    *(dumps(privacy.redact_addresses(v)) for v in (c.old, c.new)),
                ]
                for c in store.read_param_changes(session_id)
            ),
        )
        meta: dict[str, Any] = {**session, "schema_version": SCHEMA_VERSION}
        note = _note(store, session_id) if free_text else ""
        if note:
            meta["note"] = note
        meta = privacy.redact_addresses(meta)
        written[finals[3]] = temporary(finals[3])
        with open(written[finals[3]], "w", encoding="utf-8") as fh:
            fh.write(json.dumps(meta, indent=2, default=str) + "\n")
        _replace_all(written)
    except BaseException:
        for tmp in tmps:
            with contextlib.suppress(OSError):  # keep the export's own error
                tmp.unlink(missing_ok=True)
        if created:
            with contextlib.suppress(OSError):  # only when nothing else is in it
                out.rmdir()
        raise
    return finals


def _replace_all(files: dict[Path, Path]) -> None:
    """Rename every temporary file over its final name, all or none.

    A rename that fails (a full directory, a file another program holds open on
    some systems) puts back the files already replaced, as they were, so a
    failed export never leaves one session's samples beside another's events.
    """
    backups: dict[Path, Path] = {}
    done: list[Path] = []
    try:
        for final, tmp in files.items():
            if final.exists():  # kept aside as a second name: the final name never goes away
                fd, name = tempfile.mkstemp(
                    prefix=f".{final.name}.", suffix=".old.tmp", dir=final.parent
                )
                os.close(fd)
                backup = backups[final] = Path(name)
                backup.unlink()
                try:
                    os.link(final, backup)
                except OSError:  # a file system without hard links
                    shutil.copy2(final, backup)
            os.replace(tmp, final)
            done.append(final)
    except BaseException:
        for final in done:
            if final not in backups:  # new in this export: it goes again
                with contextlib.suppress(OSError):
                    final.unlink()
        for final, backup in backups.items():
            with contextlib.suppress(OSError):
                if final in done:
                    os.replace(backup, final)
                else:  # never replaced: the backup is a second name of the same file
                    backup.unlink()
        raise
    for backup in backups.values():
        with contextlib.suppress(OSError):
            backup.unlink()
