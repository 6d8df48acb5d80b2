"""Clocks and the fixed-step loop.

Game logic, adaptation and physics advance in fixed steps of ``1/control_hz``
seconds; rendering happens once per frame and interpolates with ``alpha``.
Nothing inside an update reads the wall clock: time comes from a
:class:`Clock`, which is real in the app and manual in headless runs and tests.
"""

from __future__ import annotations

import time

from devices.clock import Clock, ManualClock

__all__ = ["Clock", "ManualClock", "RealClock", "RateError", "validate_rates", "FixedStepLoop"]


class RealClock:
    """Wall-clock time (``time.perf_counter``); only the app shell uses it."""

    def now(self) -> float:
        return time.perf_counter()


class RateError(ValueError):
    """The control rate is not a positive integer multiple of the frame rate."""


def validate_rates(control_hz: int, frame_hz: int) -> int:
    """Return control steps per frame; refuse rates that do not divide evenly."""
    if frame_hz <= 0 or control_hz <= 0:
        raise RateError(f"rates must be positive (control {control_hz} Hz, frame {frame_hz} Hz)")
    if control_hz % frame_hz:
        raise RateError(
            f"control rate {control_hz} Hz must be an integer multiple of the frame rate "
            f"{frame_hz} Hz"
        )
    return control_hz // frame_hz


class FixedStepLoop:
    """Accumulate elapsed time and hand out whole fixed steps.

    ``advance(elapsed)`` returns ``(steps, alpha)``: how many fixed steps to run
    now and how far (0..1) the render time lies between the last two steps.
    At most ``max_steps`` are returned per call; the surplus is dropped so a
    stall (a debugger, a slow disk) never turns into a spiral of catch-up.
    """

    def __init__(self, control_hz: int, frame_hz: int = 60, max_frames_behind: int = 5) -> None:
        self.steps_per_frame = validate_rates(control_hz, frame_hz)
        self.control_hz = control_hz
        self.frame_hz = frame_hz
        self.dt = 1.0 / control_hz
        self.max_steps = self.steps_per_frame * max_frames_behind
        self._acc = 0.0
        self.dropped_steps = 0

    def advance(self, elapsed: float) -> tuple[int, float]:
        if elapsed < 0:
            raise ValueError("elapsed time cannot be negative")
        self._acc += elapsed
        steps = int(self._acc / self.dt + 1e-9)
        self._acc -= steps * self.dt
        if steps > self.max_steps:
            self.dropped_steps += steps - self.max_steps
            steps = self.max_steps
        self._acc = max(self._acc, 0.0)
        return steps, min(self._acc / self.dt, 1.0)

    def until_next_step(self) -> float:
        """Seconds (0..dt) of further elapsed time before :meth:`advance` hands out a step."""
        return max(0.0, self.dt - self._acc)
