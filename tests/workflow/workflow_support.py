"""Helpers of the therapist-workflow tests: short recorded sessions."""

from __future__ import annotations

from pathlib import Path

from game.runtime.build import build_session, run_session
from game.runtime.options import SessionOptions


def record(db: Path, game: str, subject: str | None = "S01", seconds: float = 2.0, **kw):
    """Run and record one short headless session with the virtual player; its summary."""
    if subject is not None:
        from game.store import SessionStore

        with SessionStore(db) as store:
            store.add_subject(subject)
    overrides = {k: str(v) for k, v in kw.pop("overrides", {}).items()}
    options = SessionOptions(
        game=game,
        subject=subject,
        db=db,
        seed=kw.pop("seed", 7),
        player="virtual",
        seconds=seconds,
        overrides=overrides,
        **kw,
    )
    return run_session(build_session(options))
