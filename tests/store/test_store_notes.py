"""Therapist notes: kept by default in the lab's database, out of exports unless asked."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from game.store import FreeTextRefused, SessionStore
from game.store.therapy import MAX_NOTE_CHARS, NOTE_REMINDER

NOTE = "Reached the corners without help today; tired after 10 min"


@pytest.fixture
def private_dirs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """No real settings file, no real data directory, no environment overrides."""
    monkeypatch.setenv("MOTORTRAIN_SETTINGS", str(tmp_path / "settings.toml"))
    monkeypatch.setenv("MOTORTRAIN_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.delenv("MOTORTRAIN_STORE_NOTES", raising=False)
    monkeypatch.delenv("MOTORTRAIN_STORE_FREE_TEXT", raising=False)
    return tmp_path


def one_session(store: SessionStore) -> int:
    store.add_subject("S01")
    sid = store.start_session("S01", "tunnels", "sim", "training", 1, {"params": {}})
    store.end_session(sid, "complete", score=1.0, duration_s=1.0)
    return sid


def test_notes_are_stored_by_default_through_the_lab_policy(private_dirs: Path) -> None:
    from game.runtime.settings import open_store

    with open_store(private_dirs / "s.db") as store:
        assert store.keep_notes and not store.keep_free_text  # other free text unchanged
        sid = one_session(store)
        store.set_note(sid, f"  {NOTE}\n")
        assert store.note(sid) == NOTE
        assert store.notes("S01") == {sid: NOTE}


@pytest.mark.parametrize("how", ["settings-file", "environment"])
def test_a_lab_can_refuse_notes(private_dirs: Path, monkeypatch: pytest.MonkeyPatch, how: str):
    from game.runtime.settings import open_store

    if how == "environment":
        monkeypatch.setenv("MOTORTRAIN_STORE_NOTES", "0")
    else:
        (private_dirs / "settings.toml").write_text("[app]\nstore_notes = false\n")
    with open_store(private_dirs / "s.db") as store:
        sid = one_session(store)
        with pytest.raises(FreeTextRefused, match="store_notes = false"):
            store.set_note(sid, NOTE)
        assert store.note(sid) == ""
        store.set_note(sid, "")  # removing is always allowed


def test_bad_notes_are_refused_and_nothing_is_written(tmp_path: Path) -> None:
    with SessionStore(tmp_path / "s.db") as store:
        sid = one_session(store)
        store.set_note(sid, "kept")
        for bad, match in (("x" * (MAX_NOTE_CHARS + 1), "at most"), ("a\x1b[2Jb", "control")):
            with pytest.raises(ValueError, match=match):
                store.set_note(sid, bad)
        assert store.note(sid) == "kept"
        store.set_note(sid, "two\nlines\tand a tab")  # newlines and tabs are text
        assert store.note(sid) == "two\nlines\tand a tab"
        with pytest.raises(KeyError):
            store.set_note(sid + 1, "no such session")


def test_exports_leave_the_note_out_unless_asked(tmp_path: Path) -> None:
    with SessionStore(tmp_path / "s.db") as store:
        sid = one_session(store)
        store.set_note(sid, NOTE + " (robot at 10.0.0.7)")
        store.export_csv(sid, tmp_path / "plain")
        store.export_csv(sid, tmp_path / "asked", free_text=True)
    for path in (tmp_path / "plain").iterdir():
        assert "corners" not in path.read_text(encoding="utf-8"), path.name
    meta = json.loads((tmp_path / "asked" / "session.json").read_text(encoding="utf-8"))
    assert meta["note"] == NOTE + " (robot at [address])"  # addresses still leave out


def test_the_reminder_names_what_not_to_type() -> None:
    assert "names" in NOTE_REMINDER and "birth" in NOTE_REMINDER
