"""The session store as its users see it: the tables, plus recording, export and digests.

:class:`SessionStore` is the tables (:class:`~game.store.db.StoreTables` and
:class:`~game.store.therapy.TherapyTables`) with the operations
that build on the tables' public interface: a recorder for a running session
(:mod:`game.store.recorder`), CSV export (:mod:`game.store.export`) and the
determinism digests (:mod:`game.store.digest`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any  # Any: the recorder's keyword options (as SessionRecorder's)

from game.store import digest, export
from game.store.recorder import SessionRecorder
from game.store.therapy import TherapyTables


class SessionStore(TherapyTables):
    """One SQLite session database (see ``docs/data-format.md``, :class:`StoreTables` and
    :class:`TherapyTables`)."""

    def recorder(self, session_id: int, **options: Any) -> SessionRecorder:
        """A :class:`SessionRecorder` for ``session_id`` (options as its constructor)."""
        return SessionRecorder(self, session_id, **options)

    def export_csv(
        self, session_id: int, out_dir: str | os.PathLike[str], *, free_text: bool = False
    ) -> list[Path]:
        """The session as CSV files in ``out_dir`` (:func:`game.store.export.export_csv`)."""
        return export.export_csv(self, session_id, out_dir, free_text=free_text)

    def session_digest(self, session_id: int) -> str:
        """SHA-256 over everything the session recorded
        (:func:`game.store.digest.session_digest`)."""
        return digest.session_digest(self, session_id)

    def first_difference(self, session_a: int, session_b: int) -> str | None:
        """Where two sessions' recordings first differ, or None
        (:func:`game.store.digest.first_difference`)."""
        return digest.first_difference(self, session_a, session_b)
