"""Whole-frame times of the app's frames and the frames it dropped, for the console and ``--json``.

A frame's time is everything the app does for it: events, the fixed steps,
the game's drawing, the flip of the game window, and the therapist console's
share (its sampling, UI update, drawing and the flip of its window). A frame
is *dropped* when the next one starts more than half a period late: at
60 Hz a frame that starts 25 ms or more after the one before leaves a
display refresh without a new picture (a gap of ``k`` periods drops
``k - 1`` frames).
"""

from __future__ import annotations

from collections import deque

#: a frame starting later than this many periods after the one before dropped one or more
LATE_PERIODS = 1.5


class FrameStats:
    """Rolling frame times (ms) with median and p99 over the last ``n`` frames, and the
    frames dropped since :meth:`restart`.

    Args:
        n: frames in the rolling window.
        frame_hz: the app's frame rate, Hz (what "late" is measured against).
    """

    def __init__(self, n: int = 600, frame_hz: float = 60.0) -> None:
        self._ms: deque[float] = deque(maxlen=n)
        #: frames added since the app started (never reset: a frame counter)
        self.frames = 0
        self.period_s = 1.0 / float(frame_hz)
        #: frames dropped since the last :meth:`restart` (see the module docstring)
        self.dropped = 0
        self._last_start: float | None = None

    def add(self, ms: float) -> None:
        self._ms.append(ms)
        self.frames += 1

    def start(self, t: float, *, count: bool = True) -> int:
        """Note that a frame starts at ``t`` (s, a monotonic clock); returns the frames it
        dropped. ``count`` False: a gap not to count (the screen changed, a session was
        being built)."""
        last, self._last_start = self._last_start, t
        if last is None or not count:
            return 0
        gap = (t - last) / self.period_s
        if gap <= LATE_PERIODS:
            return 0
        missed = max(1, round(gap) - 1)
        self.dropped += missed
        return missed

    def restart(self) -> None:
        """Forget the window's times and the dropped count (a new session begins)."""
        self._ms.clear()
        self.dropped = 0
        self._last_start = None

    def __len__(self) -> int:
        return len(self._ms)

    def percentile(self, q: float) -> float:
        """The ``q``-th percentile (0..100, nearest rank) in ms; NaN before any frame."""
        if not self._ms:
            return float("nan")
        data = sorted(self._ms)
        k = min(len(data) - 1, max(0, round(q / 100.0 * (len(data) - 1))))
        return data[k]

    @property
    def median(self) -> float:
        return self.percentile(50.0)

    @property
    def p99(self) -> float:
        return self.percentile(99.0)

    def summary(self) -> dict[str, float]:
        return {
            "median": self.median,
            "p99": self.p99,
            "frames": float(self.frames),
            "dropped": float(self.dropped),
        }
