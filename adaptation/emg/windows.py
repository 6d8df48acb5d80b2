"""Sliding analysis windows, in seconds, offline and streaming.

A window is ``length`` samples long and a new one starts every ``step``
samples: window ``j`` covers samples ``[j·step, j·step + length)`` of the
stream. :class:`StreamingWindows` produces exactly the windows of
:func:`sliding_windows` on the concatenated stream, whatever the batch sizes.
Defaults: 200 ms windows with a 50 ms step (a decision every 50 ms).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view


def window_samples(rate_hz: float, length_s: float, step_s: float) -> tuple[int, int]:
    """(length, step) in samples, rounded; both at least 1 and step <= length."""
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
    if not (math.isfinite(length_s) and length_s > 0 and math.isfinite(step_s) and step_s > 0):
        raise ValueError("window length and step must be > 0 s")
    length = max(2, round(length_s * rate_hz))
    step = max(1, round(step_s * rate_hz))
    if step > length:
        raise ValueError(f"the step ({step_s} s) must not exceed the window length ({length_s} s)")
    return length, step


def sliding_windows(x: np.ndarray, length: int, step: int) -> np.ndarray:
    """Windows of ``x`` (n, channels) -> (n_windows, length, channels), a read-only view."""
    x = np.asarray(x)
    if x.ndim != 2:
        raise ValueError(f"expected (n, channels), got shape {x.shape}")
    if x.shape[0] < length:
        return np.empty((0, length, x.shape[1]), dtype=x.dtype)
    view = sliding_window_view(x, length, axis=0)[::step]  # (n_win, channels, length)
    return view.transpose(0, 2, 1)


def window_labels(labels: np.ndarray, length: int, step: int) -> tuple[np.ndarray, np.ndarray]:
    """Per window: the majority label and whether the window is pure (one label only)."""
    lab = np.asarray(labels, dtype=np.int64)
    if lab.shape[0] < length:
        return np.empty(0, dtype=np.int64), np.empty(0, dtype=bool)
    view = sliding_window_view(lab, length)[::step]  # (n_win, length)
    n_classes = int(lab.max()) + 1
    counts = np.stack([(view == k).sum(axis=1) for k in range(n_classes)], axis=1)
    majority = counts.argmax(axis=1)
    pure = counts.max(axis=1) == length
    return majority, pure


class StreamingWindows:
    """Cut a stream of sample batches into sliding windows.

    ``push(batch)`` returns the windows completed by that batch, shape
    (k, length, channels), k >= 0, as a new array the caller may keep.
    Samples go into a preallocated buffer that is compacted only when full
    (no concatenation per batch); it holds at most ``length + batch`` samples
    that are still needed.
    """

    def __init__(self, length: int, step: int, n_channels: int) -> None:
        if not (length >= 1 and 1 <= step <= length and n_channels >= 1):
            raise ValueError("need length >= step >= 1 and n_channels >= 1")
        self.length = length
        self.step = step
        self.n_channels = n_channels
        self.reset()

    def reset(self) -> None:
        # room for two windows and a step: compaction every ~length + step samples
        self._buf = np.empty((2 * self.length + self.step, self.n_channels))
        self._lo = 0  # _buf[_lo:_hi] holds the samples still needed
        self._hi = 0
        self._buffer_start = 0  # stream index of _buf[_lo]
        self._next_start = 0  # stream index where the next window starts
        self.samples_seen = 0

    def _make_room(self, n: int) -> None:
        """Move the kept samples to the front, growing the buffer if ``n`` more do not fit."""
        keep = self._hi - self._lo
        buf = self._buf
        if keep + n > buf.shape[0]:
            buf = np.empty((max(2 * buf.shape[0], keep + n + self.length), self.n_channels))
        buf[:keep] = self._buf[self._lo : self._hi]
        self._buf, self._lo, self._hi = buf, 0, keep

    def push(self, batch: np.ndarray) -> np.ndarray:
        x = np.asarray(batch, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.n_channels:
            raise ValueError(f"expected (n, {self.n_channels}) samples, got shape {x.shape}")
        n = x.shape[0]
        if self._hi + n > self._buf.shape[0]:
            self._make_room(n)
        self._buf[self._hi : self._hi + n] = x
        self._hi += n
        self.samples_seen += n
        end = self._buffer_start + self._hi - self._lo
        ready = end - self._next_start
        if ready < self.length:
            return np.empty((0, self.length, self.n_channels))
        n_new = (ready - self.length) // self.step + 1
        first = self._lo + self._next_start - self._buffer_start
        if n_new == 1:  # the usual case in a live stream: one window, one copy
            out = self._buf[None, first : first + self.length].copy()
        else:
            region = self._buf[first : first + (n_new - 1) * self.step + self.length]
            # a copy always (when step == length the view is already contiguous)
            out = sliding_windows(region, self.length, self.step).copy()
        self._next_start += n_new * self.step
        # keep from the next window's start (or the tail if it starts later)
        keep_from = min(self._next_start, end) - self._buffer_start
        self._lo += keep_from
        self._buffer_start += keep_from
        return out
