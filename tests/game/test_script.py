"""Scripted playthroughs: validation messages, timelines and their effect on a session."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "conformance"))
import probe_level  # noqa: E402

from game.runtime.build import build_session, run_headless
from game.runtime.options import SessionOptions
from game.runtime.script import ScriptCursor, ScriptError, load_script, parse_script  # noqa: E402
from game.store import SessionStore  # noqa: E402
from levels import base as levels_base  # noqa: E402
from levels.base import NO_INPUT, InputState  # noqa: E402

GAME = probe_level.NAME

EXAMPLE = """
end = 3.0

[[input]]
t = 0.0
until = 1.0
keys = ["right"]

[[input]]
t = 1.0
axes = { lx = -0.5 }
pointer = [0.25, 0.5]

[[action]]
t = 1.0
pin = "assistance"
value = 0.5

[[action]]
t = 1.5
set = "damping"
value = 8.0

[[action]]
t = 2.0
pause = "Therapist break"

[[action]]
t = 2.25
resume = true

[[action]]
t = 2.5
unpin = "assistance"
"""


def write(tmp_path: Path, text: str, name: str = "play.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_example_parses(tmp_path: Path) -> None:
    script = load_script(write(tmp_path, EXAMPLE))
    assert script.end == 3.0
    assert [a.kind for a in script.actions] == ["pin", "set", "pause", "resume", "unpin"]
    assert script.actions[0].values == (0.5,)
    assert script.inputs[0].start == 0.0 and script.inputs[0].end == 1.0
    assert script.inputs[1].end == float("inf")
    assert script.inputs[1].state.pointer == (0.25, 0.5)
    spec = levels_base.get(GAME)
    script.check_against(spec, spec.default_config())


def test_cursor_walks_the_timelines(tmp_path: Path) -> None:
    cursor = ScriptCursor(load_script(write(tmp_path, EXAMPLE)))
    assert cursor.inputs(0.5, NO_INPUT).keys == frozenset({"right"})
    assert cursor.due_actions(0.99) == []
    assert [a.kind for a in cursor.due_actions(1.0)] == ["pin"]
    assert cursor.due_actions(1.0) == []  # fired once
    assert [a.kind for a in cursor.due_actions(2.3)] == ["set", "pause", "resume"]
    live = InputState(keys=frozenset({"up"}), axes={"ly": 0.2})
    merged = cursor.inputs(1.2, live)
    assert merged.keys == frozenset({"up"}) and merged.axes == {"ly": 0.2, "lx": -0.5}
    assert merged.pointer == (0.25, 0.5)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[[action]]\npin = 'assistance'\nvalue = 1\n", r"action #1: missing t"),
        ("[[action]]\nt = 1\n", r"action #1 \(t = 1 s\): needs exactly one of pin"),
        (
            "[[action]]\nt = 1\npin = 'assistance'\nset = 'x'\nvalue = 1\n",
            "needs exactly one of",
        ),
        ("[[action]]\nt = 1\npin = 'speed'\nvalue = 1\n", "unknown channel 'speed'"),
        ("[[action]]\nt = 1\npin = 'assistance'\n", "pin needs either values"),
        ("[[action]]\nt = -1\nresume = true\n", "t must be >= 0"),
        ("[[action]]\nt = 1\nresume = false\n", "resume = true"),
        ("[[action]]\nt = 1\nunpin = 'damping'\nvalue = 2\n", r"unknown key\(s\) value"),
        ("[[action]]\nt = 'soon'\nresume = true\n", "t must be a number"),
        ("[[input]]\nt = 0\nkeys = 'w'\naxes = { lx = 2 }\n", r"axis lx = 2 is outside"),
        ("[[input]]\nt = 0\npointer = [0.5]\n", "pointer must be"),
        ("[[input]]\nt = 0\nkeyz = ['w']\n", r"input #1 \(t = 0 s\): unknown key\(s\) keyz"),
        ("[[input]]\nt = 0\nuntil = 2\n[[input]]\nt = 1\n", "overlaps input #2"),
        ("[[input]]\nt = 1\nuntil = 1\n", "must be after t"),
        ("speed = 3\n", r"unknown top-level key\(s\) speed"),
        ("end = 0\n", "end must be > 0"),
        ("[[action]\nt = 1\n", "not valid TOML"),
    ],
)
def test_errors_name_file_and_entry(tmp_path: Path, text: str, message: str) -> None:
    path = write(tmp_path, text, "bad.toml")
    with pytest.raises(ScriptError, match=message) as info:
        load_script(path)
    assert str(info.value).startswith(str(path))


def test_unreadable_script(tmp_path: Path) -> None:
    with pytest.raises(ScriptError, match="cannot read script"):
        load_script(tmp_path / "missing.toml")
    p = tmp_path / "binary.toml"
    p.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ScriptError, match="not a UTF-8"):
        load_script(p)


@pytest.mark.parametrize(
    ("action", "message"),
    [
        ("set = 'nope'\nvalue = 1", "unknown parameter 'nope'"),
        ("set = 'mass'\nvalue = 2", "cannot be changed while a session runs"),
        ("set = 'damping'\nvalue = 99", r"damping = 99 is out of range \[0, 50\]"),
        ("set = 'damping'\nvalue = 'soft'", "not a valid float"),
        ("pin = 'assistance'\nvalues = [0.1, 0.2]", r"takes 1 value\(s\)"),
        ("pin = 'difficulty'\nvalue = 0.05", r"difficulty.level = 0.05 is outside \[0.1, 1\]"),
        ("pin = 'damping'\nvalue = 0.05", "does not use damping"),
    ],
)
def test_checked_against_the_game(tmp_path: Path, action: str, message: str) -> None:
    script = load_script(write(tmp_path, f"[[action]]\nt = 1\n{action}\n", "game.toml"))
    spec = levels_base.get(GAME)
    with pytest.raises(ScriptError, match=message) as info:
        script.check_against(spec, spec.default_config())
    assert "game.toml: action #1 (t = 1 s)" in str(info.value)


def test_build_session_refuses_a_bad_script(tmp_path: Path) -> None:
    path = write(tmp_path, "[[action]]\nt = 1\nset = 'mass'\nvalue = 2\n")
    with pytest.raises(ScriptError, match="mass"):
        build_session(SessionOptions(game=GAME, script=path, record=False))


def test_script_effects_are_recorded(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    summary = run_headless(
        SessionOptions(
            game=GAME,
            seed=3,
            db=db,
            script=write(tmp_path, EXAMPLE),
            player="virtual",
            overrides={"session_s": "60"},
        )
    )
    assert summary["duration_s"] == pytest.approx(3.0)  # the script's end
    store = SessionStore(db)
    try:
        changes = store.read_param_changes(summary["session_id"])
        events = store.read_events(summary["session_id"])
        samples = store.read_samples(summary["session_id"])
    finally:
        store.close()
    pin = [c for c in changes if c.name == "assistance" and c.source == "script"]
    assert len(pin) == 1 and pin[0].t == pytest.approx(1.0) and pin[0].new == (0.5,)
    damping = [c for c in changes if c.name == "damping"]
    assert len(damping) == 1 and damping[0].t == pytest.approx(1.5)
    assert (damping[0].old, damping[0].new, damping[0].source) == ((2.0,), (8.0,), "script")
    kinds = {e.kind: e.t for e in events}
    assert kinds["pause"] == pytest.approx(2.0) and kinds["resume"] == pytest.approx(2.25)
    assert kinds["unpin"] == pytest.approx(2.5)
    assert not [s for s in samples if 2.0 + 1e-9 < s.t < 2.25 - 1e-9]


def test_scripted_keys_move_the_handle(tmp_path: Path) -> None:
    script = write(tmp_path, "end = 1.0\n[[input]]\nt = 0\nkeys = ['right']\n")
    pushed = build_session(SessionOptions(game=GAME, seed=1, script=script, record=False))
    idle = build_session(SessionOptions(game=GAME, seed=1, seconds=1.0, record=False))
    for s in (pushed, idle):
        while not s.done:
            s.tick()
    assert pushed.level.x > idle.level.x + 0.05
    assert pushed.t == pytest.approx(1.0)
    pushed.finish()
    idle.finish()


def test_parse_script_from_mapping() -> None:
    script = parse_script({"action": [{"t": 0.5, "pause": True}]}, "inline")
    assert script.actions[0].reason == "Paused by script"
    assert script.actions[0].describe() == "pause (Paused by script)"
