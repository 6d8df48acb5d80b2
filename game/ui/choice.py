"""What screens hand each other: the menu's selection and a plan step's way back.

Plain data: a screen gets it as an argument and passes it on through
:class:`~game.ui.scenes.Navigation`, never by setting attributes on another screen.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class MenuChoice:
    """The menu's current selection (kept across rebuilds and resizes)."""

    subject: str | None = None
    game: str | None = None
    device: str = "sim"
    device_options: str = ""
    protocol: str = "training"
    player: str = "human"
    overrides: dict[str, dict[str, str]] = field(default_factory=dict)


@dataclass(frozen=True)
class PlanReturn:
    """Where the results of a plan step lead: back to the subject's plan screen.

    Args:
        subject: the subject whose plan it is.
        rest_s: the rest before the next step, s (>= 0); only after a complete step.
        choice: the menu selection the plan screen returns to.
    """

    subject: str
    rest_s: float = 0.0
    choice: MenuChoice | None = None
