"""Frame-work times of the app's frames, for the therapist controls and ``--json``."""

from __future__ import annotations

from collections import deque


class FrameStats:
    """Rolling frame-work times (ms) with median and p99 over the last ``n`` frames."""

    def __init__(self, n: int = 600) -> None:
        self._ms: deque[float] = deque(maxlen=n)
        self.frames = 0

    def add(self, ms: float) -> None:
        self._ms.append(ms)
        self.frames += 1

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
        return {"median": self.median, "p99": self.p99, "frames": float(self.frames)}
