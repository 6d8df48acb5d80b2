"""Mirror-square trials through the one session (headless, unrecorded) for the tests."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from game.runtime.build import headless_session, run_session
from game.runtime.session import Session
from levels.mirror_square.config import MirrorSquareConfig


@dataclass
class Trial:
    """A finished session and its summary (``metrics`` as the ``--json`` summary has them)."""

    session: Session
    summary: dict[str, Any]

    @property
    def level(self) -> Any:
        return self.session.level

    @property
    def events(self) -> list[tuple[float, str, dict[str, Any]]]:
        return self.session.events

    @property
    def ticks(self) -> int:
        return self.session.ticks

    @property
    def metrics(self) -> dict[str, Any]:
        return self.summary["metrics"]


def run_trial(
    config: MirrorSquareConfig,
    *,
    player: Mapping[str, str] | None = None,
    seed: int = 0,
    seconds: float | None = None,
    overrides: Mapping[str, Any] | None = None,
    laws: Mapping[str, Any] | None = None,
) -> Trial:
    """Run one mirror-square session to its end (or ``seconds``) with the virtual pair;
    ``laws`` replace the condition's own (to read their history afterwards)."""
    session = headless_session(
        "mirror-square",
        config,
        player=player,
        seed=seed,
        seconds=seconds,
        overrides=overrides,
        laws=laws,
    )
    return Trial(session, run_session(session))
