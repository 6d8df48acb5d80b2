"""The level's close hook: the session frees ring-wire's pybullet world when it finishes."""

from __future__ import annotations

from game.runtime.build import build_session
from game.runtime.options import SessionOptions
from levels.base import Level


def test_finishing_a_session_closes_the_ring_wire_world() -> None:
    session = build_session(
        SessionOptions(game="ring-wire", player="virtual", record=False, seed=3, seconds=0.5)
    )
    session.run(0.2)
    level = session.level
    assert level.ring.is_open  # opened on the first good sample
    summary = session.finish()
    assert not level.ring.is_open
    assert summary["status"] == "complete" and "repetitions" in summary["metrics"]
    # what the results screen reads still answers; a new session opens a new world
    assert level.snapshot()["phase"] and level.metrics()["repetitions"] == 0
    level.reset(4)
    assert not level.ring.is_open


def test_the_default_hook_does_nothing() -> None:
    session = build_session(
        SessionOptions(game="tunnels", player="virtual", record=False, seed=3, seconds=0.5)
    )
    assert type(session.level).close is Level.close  # tunnels holds nothing to free
    summary = session.finish()
    level = session.level
    before = level.metrics()
    level.close()  # again: nothing happens
    assert level.metrics() == before and summary["status"] == "complete"
