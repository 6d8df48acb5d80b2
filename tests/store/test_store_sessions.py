"""Subjects, subject state and the session rows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from game.store import SessionStore, StoreError, SubjectIdError, validate_subject_id


@pytest.fixture
def store(tmp_path: Path):
    times = iter(f"2026-01-01T00:00:{i:02d}.000+00:00" for i in range(60))
    s = SessionStore(tmp_path / "s.db", now=lambda: next(times))
    yield s
    s.close()


@pytest.mark.parametrize("good", ["S01", "p-7", "a_b1", "X" * 31 + "1", "00", "2024_S3"])
def test_pseudonymous_ids_are_accepted(good: str) -> None:
    assert validate_subject_id(good) == good


@pytest.mark.parametrize(
    "bad, why",
    [
        ("Jane Doe", "spaces"),
        (" S01", "spaces"),
        ("", "empty"),
        ("X" * 33, "longer than 32"),
        ("Müller", "characters"),
        ("a.b@c", "characters"),
        ("S01\n", "spaces"),
        ("Anna", "no digit"),
        ("JaneDoe", "no digit"),
        ("jane_doe", "no digit"),
        ("7", "shorter than 2"),
        ("-S01", "starts with"),
    ],
)
def test_names_and_odd_ids_are_refused(store: SessionStore, bad: str, why: str) -> None:
    with pytest.raises(SubjectIdError, match=why):
        store.add_subject(bad)
    assert store.list_subjects() == []


def test_non_string_id_is_refused() -> None:
    with pytest.raises(SubjectIdError):
        validate_subject_id(14)


def test_subjects_and_state(store: SessionStore) -> None:
    store.add_subject("S02")
    store.add_subject("S01")
    store.add_subject("S01")  # idempotent
    assert store.list_subjects() == ["S01", "S02"]
    assert store.has_subject("S01") and not store.has_subject("S03")
    assert store.get_subject_state("S01", "skill") is None
    assert store.get_subject_state("S01", "skill", 0.3) == 0.3
    store.set_subject_state("S01", "skill", 0.42)
    store.set_subject_state("S01", "aan", {"reps": [1, 2], "s": np.float64(7.5)})
    store.set_subject_state("S01", "skill", 0.5)  # overwrite
    assert store.get_subject_state("S01", "skill") == 0.5
    assert store.get_subject_state("S01", "aan") == {"reps": [1, 2], "s": 7.5}
    assert store.subject_state("S01") == {"aan": {"reps": [1, 2], "s": 7.5}, "skill": 0.5}
    assert store.get_subject_state("S02", "skill") is None
    store.set_subject_state("S03", "bls_model", "models/s03.npz")  # creates the subject
    assert store.list_subjects() == ["S01", "S02", "S03"]
    with pytest.raises(TypeError, match="not JSON"):
        store.set_subject_state("S01", "bad", object())
    with pytest.raises(SubjectIdError):
        store.set_subject_state("John Smith", "skill", 1.0)


def test_session_lifecycle(store: SessionStore) -> None:
    cfg = {"params": {"k": 0.5, "arr": np.arange(2)}, "overrides": {}}
    a = store.start_session("S01", "tunnels", "sim", "training", 12, cfg)
    b = store.start_session(None, "mirror-square", "udp", "evaluation", 2**100, {})
    c = store.start_session("S01", "tunnels", "sim", "training", None, {})
    assert store.list_subjects() == ["S01"]
    info = store.get_session(a)
    assert info["status"] == "running" and info["ended_at"] is None
    assert info["config"] == {"params": {"k": 0.5, "arr": [0, 1]}, "overrides": {}}
    assert store.get_session(b)["seed"] == 2**100
    assert store.get_session(c)["seed"] is None
    store.end_session(a, "complete", 10.0, 60.0, {"hits": 3})
    store.end_session(c, "aborted", 2.0, 5.0, {})
    info = store.get_session(a)
    assert (info["status"], info["score"], info["duration_s"], info["metrics"]) == (
        "complete",
        10.0,
        60.0,
        {"hits": 3},
    )
    assert info["started_at"] < info["ended_at"]
    with pytest.raises(StoreError, match="already complete"):
        store.end_session(a, "complete", 1.0, 1.0, {})
    with pytest.raises(ValueError, match="status"):
        store.end_session(b, "running", 1.0, 1.0, {})
    with pytest.raises(KeyError):
        store.get_session(999)
    assert [s["id"] for s in store.list_sessions()] == [a, b, c]
    assert [s["id"] for s in store.list_sessions("S01")] == [a, c]
    assert store.list_sessions("S09") == []


def test_scores_are_complete_sessions_of_one_subject(store: SessionStore) -> None:
    ids = []
    for game, score in [("tunnels", 5.0), ("mirror-square", 1.0), ("tunnels", 7.5)]:
        sid = store.start_session("S01", game, "sim", "training", 1, {})
        store.end_session(sid, "complete", score, 10.0, {})
        ids.append(sid)
    aborted = store.start_session("S01", "tunnels", "sim", "training", 1, {})
    store.end_session(aborted, "aborted", 99.0, 1.0, {})
    store.start_session("S01", "tunnels", "sim", "training", 1, {})  # still running
    other = store.start_session("S02", "tunnels", "sim", "training", 1, {})
    store.end_session(other, "complete", 3.0, 1.0, {})
    all_scores = store.scores("S01")
    assert [(i, s) for i, _, s in all_scores] == [(ids[0], 5.0), (ids[1], 1.0), (ids[2], 7.5)]
    assert all(isinstance(ts, str) and ts.startswith("2026-") for _, ts, _ in all_scores)
    assert [s for _, _, s in store.scores("S01", "tunnels")] == [5.0, 7.5]
    assert store.scores("S01", "emg-trigger") == []


def test_bad_session_arguments(store: SessionStore) -> None:
    with pytest.raises(ValueError, match="game"):
        store.start_session("S01", "", "sim", "training", 1, {})
    with pytest.raises(TypeError, match="config"):
        store.start_session("S01", "tunnels", "sim", "training", 1, {"x": object()})
    with pytest.raises(SubjectIdError):
        store.start_session("Ann Smith", "tunnels", "sim", "training", 1, {})
    assert store.list_sessions() == []


def test_closed_store_refuses_use(tmp_path: Path) -> None:
    s = SessionStore(tmp_path / "s.db")
    s.close()
    s.close()
    with pytest.raises(StoreError, match="closed"):
        s.list_subjects()


def test_a_subject_stored_under_the_older_id_rule_can_still_play(store: SessionStore) -> None:
    # version 1 of the rule allowed IDs without a digit; such rows must stay usable
    store.conn.execute("INSERT INTO subjects (id, created_at) VALUES ('ab', 'x')")
    sid = store.start_session("ab", "probe", "sim", "training", 1, {})
    assert store.get_session(sid)["subject_id"] == "ab"
    with pytest.raises(SubjectIdError, match="no digit"):
        store.start_session("cd", "probe", "sim", "training", 1, {})  # a new one is refused
