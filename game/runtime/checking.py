"""The session side of the level checker (``python main.py check GAME``).

``levels.checker`` may not import ``game/``, but its replay check needs real
sessions: :class:`SessionRunner` records a short headless session and
replays it through the replay device, and :func:`check_game` hands it to
:func:`levels.checker.check_level`. This file is the checker's only
dependency on the session runner and the store.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from pathlib import Path

from game.runtime.build import build_session, run_session
from game.runtime.options import SessionOptions
from game.store import Record, SessionStore
from levels import base as levels_base
from levels.base import LevelSpec
from levels.checker import Problem, check_level


class SessionRunner:
    """Records and replays short headless sessions (``levels.checker.SessionRunner``)."""

    def record_and_replay(
        self, spec: LevelSpec, *, seed: int, seconds: float, directory: Path
    ) -> tuple[Sequence[Record], Sequence[Record]]:
        db = Path(directory) / "check.db"
        player = "virtual" if spec.make_player is not None else None
        with _registered(spec):
            recorded = run_session(
                build_session(
                    SessionOptions(game=spec.name, seed=seed, seconds=seconds, db=db, player=player)
                )
            )
            replayed = run_session(
                build_session(
                    SessionOptions(
                        game=spec.name,
                        seed=seed,
                        db=db,
                        device="replay",
                        device_options={"session": str(recorded["session_id"])},
                    )
                )
            )
        store = SessionStore(db)
        try:
            return (
                store.read_records(recorded["session_id"]),
                store.read_records(replayed["session_id"]),
            )
        finally:
            store.close()


@contextlib.contextmanager
def _registered(spec: LevelSpec) -> Iterator[None]:
    """Sessions look games up by name: register ``spec`` for the run if it is not."""
    known = levels_base.registered(include_test_only=True).get(spec.name)
    if known is spec:
        yield
        return
    if known is not None:
        raise ValueError(f"another level is registered as {spec.name!r}")
    levels_base.register(spec)
    try:
        yield
    finally:
        levels_base.unregister(spec.name)


def check_game(name: str) -> list[Problem]:
    """Every problem of the registered game ``name`` (KeyError lists the valid names)."""
    return check_level(levels_base.get(name), runner=SessionRunner())


__all__ = ["SessionRunner", "check_game"]
