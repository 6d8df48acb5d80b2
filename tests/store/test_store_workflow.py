"""Schema 4: presets with history, session notes, plan steps; a schema-3 file migrates."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from game.store import MIGRATIONS, SCHEMA_VERSION, FreeTextRefused, SessionStore, migrate


def test_a_schema_3_file_gains_the_workflow_tables_and_keeps_its_sessions(tmp_path: Path):
    db = tmp_path / "old.db"
    conn = sqlite3.connect(db, isolation_level=None)
    migrate(conn, target=3)
    conn.execute("INSERT INTO subjects VALUES ('S01', '2026-01-01T00:00:00+00:00')")
    conn.execute(
        "INSERT INTO sessions (subject_id, game, device, protocol, seed, config, started_at, "
        "status) VALUES ('S01', 'tunnels', 'sim', 'training', 1, '{}', "
        "'2026-01-01T00:00:00+00:00', 'complete')"
    )
    conn.close()
    with SessionStore(db) as store:
        assert store.schema_version == SCHEMA_VERSION == len(MIGRATIONS) >= 4
        (row,) = store.list_sessions("S01")
        assert not store.keep_free_text and store.keep_notes  # notes are kept by default
        store.keep_notes = False  # a lab that keeps none (app.store_notes = false)
        with pytest.raises(FreeTextRefused, match="store_notes = false"):
            store.set_note(row["id"], "first session")
        assert store.note(row["id"]) == ""
        store.keep_notes = True
        with pytest.raises(ValueError, match="at most 4000 characters"):
            store.set_note(row["id"], "x" * 4001)
        with pytest.raises(ValueError, match="control characters"):
            store.set_note(row["id"], "bell\x07")
        store.set_note(row["id"], "  first session  ")
        assert store.note(row["id"]) == "first session"
        assert store.notes("S01") == {row["id"]: "first session"}
        store.set_note(row["id"], "")
        assert store.note(row["id"]) == "" and store.notes("S01") == {}


def test_presets_keep_every_version(tmp_path: Path) -> None:
    with SessionStore(tmp_path / "s.db") as store:
        assert store.preset("S01", "tunnels") == {}
        assert store.save_preset("S01", "tunnels", {"rest_s": 2.0}, source="cli") == 1
        assert store.save_preset("S01", "tunnels", {"rest_s": 2.0}) == 1  # unchanged: no row
        assert store.save_preset("S01", "tunnels", {"rest_s": 3.0, "k0": 2.0}) == 2
        assert store.preset("S01", "tunnels") == {"rest_s": 3.0, "k0": 2.0}
        assert store.preset("S01", "mirror-square") == {}  # per game
        assert store.preset("S02", "tunnels") == {}  # per subject
        h = store.preset_history("S01", "tunnels")
        assert [v["seq"] for v in h] == [1, 2] and h[0]["source"] == "cli"
        assert h[1]["changed"] == {"k0": (None, 2.0), "rest_s": (2.0, 3.0)}


def test_subject_presets_are_validated_and_drop_defaults(tmp_path: Path) -> None:
    from game.programs.presets import save_subject_preset, subject_values
    from levels.base import registered
    from levels.params import ParameterError

    spec = registered()["mirror-square"]
    with SessionStore(tmp_path / "s.db") as store:
        save_subject_preset(store, "S01", spec, {"condition": "fixed-step", "window_s": "1.0"})
        assert store.preset("S01", spec.name) == {"condition": "fixed-step"}  # default dropped
        with pytest.raises((ParameterError, ValueError), match="window_s"):
            save_subject_preset(store, "S01", spec, {"window_s": "99"})
        assert len(store.preset_history("S01", spec.name)) == 1  # the refused change left none
        assert subject_values(store, "S01", spec) == {"condition": "fixed-step"}


def test_plan_attempts_follow_their_sessions(tmp_path: Path) -> None:
    with SessionStore(tmp_path / "s.db") as store:
        a = store.assign_plan("S01", "p", {"name": "p", "step": []})
        s1 = store.start_session("S01", "tunnels", "sim", "training", 1, {})
        assert store.start_plan_step(a, 0, s1) == 1
        store.end_session(s1, "aborted")
        s2 = store.start_session("S01", "tunnels", "sim", "training", 2, {})
        assert store.start_plan_step(a, 0, s2) == 2
        store.end_session(s2, "complete")
        rows = store.plan_attempts(a)
        assert [(r["attempt"], r["status"]) for r in rows] == [(1, "aborted"), (2, "complete")]
        b = store.assign_plan("S01", "q", {"name": "q", "step": []})
        assert store.active_plan("S01")["id"] == b != a
