"""A subject's programme in the session database: presets, therapist notes, plan assignments.

These tables (schema 4) record what the therapist decided for a subject; the
session tables themselves are in :class:`~game.store.db.StoreTables`.

Therapist notes are stored by default (:attr:`~game.store.db.StoreTables.keep_notes`,
the setting ``app.store_notes``): they stay in the lab's database, next to the
sessions they describe, and leave it only when asked (an export with
``--with-free-text``, the subject's PDF report). Wherever a note is typed the
screen shows :data:`NOTE_REMINDER`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any  # Any: JSON-like values and SQLite row values

from game.store.db import StoreTables
from game.store.errors import FreeTextRefused
from game.store.records import dumps

#: shown wherever a note is typed: the note is kept, so it must not identify anyone
NOTE_REMINDER = "No names, birth dates or other details that identify the person"
#: the longest note kept, characters
MAX_NOTE_CHARS = 4000


class TherapyTables(StoreTables):
    """:class:`~game.store.db.StoreTables` with presets, notes and plans."""

    # -- per-subject presets (schema 4) ----------------------------------------------
    def save_preset(
        self, subject_id: str, game: str, values: Mapping[str, Any], source: str = "therapist"
    ) -> int:
        """Store the subject's whole parameter preset for ``game``; returns its version.

        Every change is a new row, so the history of a preset stays readable
        (:meth:`preset_history`); an unchanged preset adds no row. ``values``
        maps parameter names to JSON-able values (validate them before).
        """
        if not isinstance(game, str) or not game:
            raise ValueError("game must be a non-empty string")
        try:
            text = dumps(dict(values))
        except (TypeError, ValueError) as exc:
            raise TypeError(f"preset values are not JSON-serializable: {exc}") from exc
        sid = self.add_subject(subject_id) if not self.has_subject(subject_id) else subject_id
        last = self.conn.execute(
            "SELECT seq, preset_values FROM presets WHERE subject_id=? AND game=? "
            "ORDER BY seq DESC LIMIT 1",
            (sid, game),
        ).fetchone()
        if last is not None and json.loads(last[1]) == json.loads(text):
            return int(last[0])
        seq = 1 if last is None else int(last[0]) + 1
        self._write(
            "INSERT INTO presets (subject_id, game, seq, changed_at, source, preset_values) "
            "VALUES (?, ?, ?, ?, ?, ?)",
            (sid, game, seq, self._now(), str(source), text),
        )
        return seq

    def preset(self, subject_id: str, game: str) -> dict[str, Any]:
        """The subject's current preset for ``game`` (empty when none was saved)."""
        row = self.conn.execute(
            "SELECT preset_values FROM presets WHERE subject_id=? AND game=? "
            "ORDER BY seq DESC LIMIT 1",
            (subject_id, game),
        ).fetchone()
        return {} if row is None else dict(json.loads(row[0]))

    def preset_history(self, subject_id: str, game: str) -> list[dict[str, Any]]:
        """Every version of the preset, oldest first: seq, changed_at, source, values,
        and ``changed`` (name -> (old, new)) against the version before."""
        out: list[dict[str, Any]] = []
        before: dict[str, Any] = {}
        for seq, at, source, text in self.conn.execute(
            "SELECT seq, changed_at, source, preset_values FROM presets "
            "WHERE subject_id=? AND game=? ORDER BY seq",
            (subject_id, game),
        ):
            values = dict(json.loads(text))
            changed = {
                k: (before.get(k), values.get(k))
                for k in sorted(set(before) | set(values))
                if before.get(k) != values.get(k)
            }
            out.append(
                {"seq": seq, "changed_at": at, "source": source, "values": values,
                 "changed": changed}
            )  # fmt: skip
            before = values
        return out

    # -- therapist notes (schema 4) ---------------------------------------------------
    def set_note(self, session_id: int, note: str) -> None:
        """Keep the therapist's note of a session (an empty note deletes it).

        Notes are stored unless :attr:`keep_notes` is off (the setting
        ``app.store_notes = false``); then :class:`FreeTextRefused` says so and
        nothing is written. A note longer than :data:`MAX_NOTE_CHARS` is refused
        (ValueError), as is text with control characters other than newlines and tabs.
        """
        self.get_session(session_id)  # KeyError for an unknown session
        if not isinstance(note, str):
            raise TypeError("a note is text")
        note = note.strip()
        if note and not self.keep_notes:
            raise FreeTextRefused(
                "notes are not stored on this computer "
                "(store_notes = false in the settings file's [app])"
            )
        if len(note) > MAX_NOTE_CHARS:
            raise ValueError(
                f"a note is at most {MAX_NOTE_CHARS} characters, this one has {len(note)}"
            )
        if any(not c.isprintable() and c not in "\n\t" for c in note):
            raise ValueError("a note may not contain control characters")
        if not note:
            self._write("DELETE FROM session_notes WHERE session_id=?", (int(session_id),))
            return
        self._write(
            "INSERT INTO session_notes (session_id, note, updated_at) VALUES (?, ?, ?) "
            "ON CONFLICT (session_id) DO UPDATE SET note=excluded.note, "
            "updated_at=excluded.updated_at",
            (int(session_id), note, self._now()),
        )

    def note(self, session_id: int) -> str:
        """The session's note, "" when none."""
        row = self.conn.execute(
            "SELECT note FROM session_notes WHERE session_id=?", (int(session_id),)
        ).fetchone()
        return "" if row is None else str(row[0])

    def notes(self, subject_id: str) -> dict[int, str]:
        """session id -> note, for every noted session of the subject."""
        return {
            int(i): str(n)
            for i, n in self.conn.execute(
                "SELECT n.session_id, n.note FROM session_notes n JOIN sessions s "
                "ON s.id = n.session_id WHERE s.subject_id=? ORDER BY n.session_id",
                (subject_id,),
            )
        }

    # -- session plans (schema 4) -----------------------------------------------------
    def assign_plan(self, subject_id: str, name: str, plan: Mapping[str, Any]) -> int:
        """Give the subject a plan (its JSON kept as assigned); the previous one ends."""
        sid = self.add_subject(subject_id) if not self.has_subject(subject_id) else subject_id
        text = dumps(dict(plan))
        self._write("UPDATE plan_assignments SET active=0 WHERE subject_id=?", (sid,))
        cur = self._write(
            "INSERT INTO plan_assignments (subject_id, plan_name, plan, assigned_at, active) "
            "VALUES (?, ?, ?, ?, 1)",
            (sid, str(name), text, self._now()),
        )
        assert cur.lastrowid is not None
        return int(cur.lastrowid)

    def revise_plan(
        self, subject_id: str, name: str, plan: Mapping[str, Any], carry_steps: int
    ) -> int:
        """Give the subject a changed plan, keeping what was done of its first steps.

        A new assignment replaces the active one (whose JSON stays as it was
        assigned), and the attempts at steps ``0 .. carry_steps - 1`` of the old
        one are copied to the new one: the caller vouches that those steps are
        unchanged. Returns the new assignment's id.
        """
        old = self.active_plan(subject_id)
        new_id = self.assign_plan(subject_id, name, plan)
        if old is None or carry_steps <= 0:
            return new_id
        self._write(
            "INSERT INTO plan_steps (assignment_id, step, attempt, session_id, started_at) "
            "SELECT ?, step, attempt, session_id, started_at FROM plan_steps "
            "WHERE assignment_id=? AND step < ?",
            (new_id, int(old["id"]), int(carry_steps)),
        )
        return new_id

    def active_plan(self, subject_id: str) -> dict[str, Any] | None:
        """The subject's current plan assignment: id, plan_name, plan, assigned_at; or None."""
        row = self.conn.execute(
            "SELECT id, plan_name, plan, assigned_at FROM plan_assignments "
            "WHERE subject_id=? AND active=1 ORDER BY id DESC LIMIT 1",
            (subject_id,),
        ).fetchone()
        if row is None:
            return None
        return {"id": row[0], "plan_name": row[1], "plan": json.loads(row[2]),
                "assigned_at": row[3]}  # fmt: skip

    def start_plan_step(self, assignment_id: int, step: int, session_id: int) -> int:
        """Record that ``session_id`` runs step ``step`` of the assignment; returns the attempt."""
        n = self.conn.execute(
            "SELECT coalesce(max(attempt), 0) FROM plan_steps WHERE assignment_id=? AND step=?",
            (int(assignment_id), int(step)),
        ).fetchone()[0]
        self._write(
            "INSERT INTO plan_steps (assignment_id, step, attempt, session_id, started_at) "
            "VALUES (?, ?, ?, ?, ?)",
            (int(assignment_id), int(step), int(n) + 1, int(session_id), self._now()),
        )
        return int(n) + 1

    def plan_attempts(self, assignment_id: int) -> list[dict[str, Any]]:
        """Every attempt at a step, in order: step, attempt, session_id, started_at and
        the session's status, started_at/ended_at and duration_s (the session is the
        one source of truth: a crashed attempt is ``aborted`` once :meth:`recover` ran)."""
        rows = self.conn.execute(
            "SELECT p.step, p.attempt, p.session_id, p.started_at, s.status, s.ended_at, "
            "s.duration_s FROM plan_steps p LEFT JOIN sessions s ON s.id = p.session_id "
            "WHERE p.assignment_id=? ORDER BY p.step, p.attempt",
            (int(assignment_id),),
        )
        keys = ("step", "attempt", "session_id", "started_at", "status", "ended_at",
                "duration_s")  # fmt: skip
        return [dict(zip(keys, r, strict=True)) for r in rows]
