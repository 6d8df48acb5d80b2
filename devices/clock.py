"""Clocks that lower layers may be handed: the :class:`Clock` protocol and a manual clock.

Nothing inside an update reads the wall clock: time comes from a clock that
is passed in (the watchdog of :class:`devices.safety.SafetyLimits`, the
session). It lives here, below ``game/``, so that devices and levels can name
it without importing the app shell; ``game.runtime.loop`` re-exports both names and
adds the real clock and the fixed-step loop.
"""

from __future__ import annotations

from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Monotonic time in seconds."""
        ...


class ManualClock:
    """A clock that moves only when told to: headless runs and tests."""

    def __init__(self, start: float = 0.0) -> None:
        self._t = float(start)

    def now(self) -> float:
        return self._t

    def advance(self, dt: float) -> None:
        """Move time on by ``dt`` s (>= 0)."""
        if dt < 0:
            raise ValueError("a clock cannot go backwards")
        self._t += dt
