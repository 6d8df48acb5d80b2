"""The generic challenge-point law in a session: its target and step are the therapist's."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "conformance"))
import probe_level  # noqa: E402

from adaptation.challenge import ChallengePointLaw  # noqa: E402
from game.runtime.build import build_session
from game.runtime.options import SessionOptions
from game.store import SessionStore  # noqa: E402
from levels.base import register, registered  # noqa: E402
from levels.params import ParameterError  # noqa: E402

# the probe level without a difficulty law of its own: the session adds the generic one
GENERIC = "probe-generic"
if GENERIC not in registered(include_test_only=True):
    register(dataclasses.replace(probe_level.SPEC, name=GENERIC, make_laws=lambda c, p, r: {}))


def opts(game: str = GENERIC, **kw: object) -> SessionOptions:
    base: dict[str, object] = {"game": game, "seed": 5, "record": False, "seconds": 30.0}
    base.update(kw)
    return SessionOptions(**base)  # type: ignore[arg-type]


def test_the_generic_law_drives_difficulty_with_its_defaults() -> None:
    s = build_session(opts(overrides={"trial_s": "0.5"}))
    try:
        assert isinstance(s.challenge, ChallengePointLaw)
        assert (s.challenge.target, s.challenge.step) == (0.7, 0.05)
        assert {"challenge_target", "challenge_step"} <= set(s.live_parameters())
        s.run(10.0)
        moved = [c for c in s.param_changes if c.name == "difficulty" and c.source == "engine"]
        assert moved  # trial outcomes moved the difficulty
    finally:
        s.finish()


def test_set_on_the_command_line_reaches_the_law_and_the_record(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    s = build_session(
        opts(db=db, record=True, overrides={"challenge_target": "0.8", "challenge_step": "0.1"})
    )
    try:
        assert (s.challenge.target, s.challenge.step) == (0.8, 0.1)
        assert s.parameter_value("challenge_target") == 0.8
    finally:
        summary = s.finish()
    store = SessionStore(db)
    try:
        config = store.get_session(summary["session_id"])["config"]
    finally:
        store.close()
    assert config["challenge"] == {"challenge_target": 0.8, "challenge_step": 0.1}


def test_the_therapist_changes_target_and_step_live() -> None:
    s = build_session(opts())
    try:
        s.run(1.0)
        assert s.set_parameter("challenge_step", "0.2") == 0.2
        assert s.challenge.step == 0.2
        with pytest.raises(ParameterError, match=r"challenge_target = 1 is out of range"):
            s.set_parameter("challenge_target", "1")
        assert s.challenge.target == 0.7  # the old value stays
        logged = [(c.name, c.old, c.new, c.source) for c in s.param_changes]
        assert ("challenge_step", (0.05,), (0.2,), "therapist") in logged
    finally:
        s.finish()


def test_refused_where_the_generic_law_does_not_run() -> None:
    # the probe has a difficulty law of its own; evaluation runs without adaptation
    with pytest.raises(ParameterError, match="generic challenge law does not run"):
        build_session(opts(game=probe_level.NAME, overrides={"challenge_target": "0.6"}))
    s = build_session(opts(protocol="evaluation"))
    try:
        assert s.challenge is None
        assert "challenge_target" not in s.live_parameters()
        with pytest.raises(ParameterError, match="does not run"):
            s.set_parameter("challenge_target", "0.6")
    finally:
        s.finish()
