"""ReplayDevice: play a recorded session back as if it were the device.

The device plays a :class:`Recording` handed to it (the session loads it from
its store: ``SessionStore.load_recording``); this module never opens a store.

The replay is a :class:`~devices.base.SimulatedDevice` so the session loop
steps it like a simulation: ``advance(dt)`` moves the replay time and
``drive()`` is ignored (the recorded human already acted). Commands are
counted and kept (``last_command``) but change nothing.

Timing: the first ``advance`` after ``open()`` lands on the first recorded
sample; each later ``advance(dt)`` moves the replay time by ``dt`` s and
``read()`` returns the last sample whose ``t`` is not later than the replay
time. Stepping with the recording's own ``dt`` therefore returns every
recorded sample once, in order. At the end the last sample is held (its
``t`` stops advancing, so the safety watchdog reports the device stale) and
``finished`` turns True, unless ``loop=True``.

Batches: :meth:`ReplayDevice.read_batch` returns every recorded sample that
the replay time passed since the previous call, oldest first, so a level
that asks for signal windows gets each sample of a 2 kHz EMG recording once
even when it ticks at 240 Hz (``read()`` still gives the latest only). A
recording of a level with ``wants_batches`` carries each tick's whole batch
(``Recording.batches``) and the session time of each tick
(``Recording.tick_times``): the replay then runs on those tick times, and
passing tick ``i`` hands over batch ``i`` (every sample of it, an empty one
included) while ``read()`` gives that tick's sample, so a replay at the
recording's rate gives the level the same batches on the same ticks.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from devices.base import Command, DeviceProfile, DeviceStatus, Sample

# recorded times are sums of dt; allow for the rounding of that sum
_T_TOL = 1e-7
# samples kept for read_batch when nobody collects them (a read()-only consumer)
BATCH_BACKLOG = 65536


@dataclass(frozen=True, eq=False)
class Recording:
    """A recorded session, as a replay needs it.

    Attributes:
        samples: the device samples in recording order (non-decreasing ``t``, s).
        game: the game that recorded it ("" when unknown).
        session_id: the store's session id, if it came from a store.
        device: the device name it was recorded with (e.g. "sim", "udp").
        control_hz: the control rate of the recording session, Hz (None: unknown).
        config: the stored session config (plain data), for reference.
        batches: per entry of ``samples``, every sample the level got on that
            tick, oldest first (a level with ``wants_batches``); None otherwise.
        tick_times: per entry of ``samples``, the session time of its tick, s
            (non-decreasing); given with ``batches``.
    """

    samples: tuple[Sample, ...]
    game: str = ""
    session_id: int | None = None
    device: str = ""
    control_hz: float | None = None
    config: Mapping[str, Any] = field(default_factory=dict)
    batches: tuple[tuple[Sample, ...], ...] | None = None
    tick_times: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "samples", tuple(self.samples))
        if (self.batches is None) != (self.tick_times is None):
            raise ValueError("a recording gives batches and tick_times together, or neither")
        if self.batches is not None and self.tick_times is not None:
            batches = tuple(tuple(b) for b in self.batches)
            times = tuple(float(t) for t in self.tick_times)
            if not len(batches) == len(times) == len(self.samples):
                raise ValueError(
                    f"{len(self.samples)} samples, {len(batches)} batches and {len(times)} "
                    "tick times: one of each per recorded tick"
                )
            object.__setattr__(self, "batches", batches)
            object.__setattr__(self, "tick_times", times)

    @property
    def n_dof(self) -> int:
        """DOF count of the recorded samples (0 for an empty recording)."""
        return self.samples[0].n_dof if self.samples else 0

    @property
    def times(self) -> tuple[float, ...]:
        """Sample times, s."""
        return tuple(s.t for s in self.samples)


class ReplayDevice:
    """Replay a recording (samples in recording order, non-decreasing ``t``).

    Args:
        recording: the :class:`Recording` to play, or its samples; at least one.
        profile: device profile; default one built from the samples' DOF count.
        name: device name.
        loop: restart from the first sample after the last one (times keep
            increasing by the recording's length so that the watchdog stays happy).
    """

    def __init__(
        self,
        recording: Recording | Sequence[Sample],
        profile: DeviceProfile | None = None,
        name: str = "replay",
        loop: bool = False,
    ) -> None:
        if not isinstance(recording, Recording):
            recording = Recording(tuple(recording))
        self.recording = recording
        samples = recording.samples
        if len(samples) == 0:
            raise ValueError("a replay needs at least one recorded sample")
        self._samples = list(samples)
        # a batched recording runs on its tick times, hands over each tick's batch
        self._batches = list(recording.batches) if recording.batches is not None else None
        if recording.tick_times is not None:
            self._times = list(recording.tick_times)
        else:
            self._times = [s.t for s in self._samples]
        if any(b < a for a, b in zip(self._times, self._times[1:], strict=False)):
            what = "tick" if self._batches is not None else "sample"
            raise ValueError(f"recorded {what} times must not decrease")
        n = self._samples[0].n_dof
        if any(s.n_dof != n for s in self._samples):
            raise ValueError("all recorded samples need the same number of DOF")
        self.profile = profile if profile is not None else DeviceProfile(n_dof=n)
        if self.profile.n_dof != n:
            raise ValueError(f"profile has {self.profile.n_dof} DOF, recording has {n}")
        self.name = name
        self.loop = loop
        self._status = DeviceStatus.CLOSED
        self._rewind()
        self.commands = 0
        self.last_command: Command | None = None

    def _rewind(self) -> None:
        self._t: float | None = None
        self._i = -1
        self._lap = 0
        self._current: Sample | None = None
        self._passed: collections.deque[Sample] = collections.deque(maxlen=BATCH_BACKLOG)

    @property
    def duration(self) -> float:
        """Length of the recording, s."""
        return self._times[-1] - self._times[0]

    @property
    def finished(self) -> bool:
        return not self.loop and self._i == len(self._samples) - 1 and self._t is not None

    @property
    def time(self) -> float | None:
        """Replay time in recording time, s (None before the first advance)."""
        return self._t

    @property
    def status(self) -> DeviceStatus:
        if self._status is DeviceStatus.CLOSED:
            return self._status
        if self._current is None:
            return DeviceStatus.WAITING
        t = self._t  # not None once finished
        if self.finished and t is not None and t > self._times[-1] + _T_TOL:
            return DeviceStatus.STALE
        return DeviceStatus.OK

    def open(self) -> None:
        self._rewind()
        self._status = DeviceStatus.OK

    def close(self) -> None:
        self._status = DeviceStatus.CLOSED

    def read(self) -> Sample | None:
        return self._current if self._status is not DeviceStatus.CLOSED else None

    def read_batch(self) -> list[Sample]:
        """Every sample the replay time passed since the last call, oldest first."""
        if self._status is DeviceStatus.CLOSED:
            return []
        out = list(self._passed)
        self._passed.clear()
        return out

    def command(self, cmd: Command) -> None:
        self.commands += 1
        self.last_command = cmd

    def drive(self, effort: np.ndarray) -> None:
        """Ignored: the recorded human already acted."""

    def advance(self, dt: float) -> None:
        if self._status is DeviceStatus.CLOSED:
            return
        if not (math.isfinite(dt) and dt >= 0):
            raise ValueError(f"dt must be finite and >= 0, got {dt}")
        times = self._times
        if self._t is None:
            self._t = times[0]
        else:
            self._t += dt
        last = len(times) - 1
        lap_len = self._lap_length()
        moved = False
        passed = self._passed
        samples = self._samples
        batches = self._batches
        while True:
            offset = self._lap * lap_len
            while self._i < last and times[self._i + 1] + offset <= self._t + _T_TOL:
                self._i += 1
                moved = True
                s = samples[self._i]
                if batches is None:
                    passed.append(replace(s, t=s.t + offset) if self._lap else s)
                    continue
                for b in batches[self._i]:
                    passed.append(replace(b, t=b.t + offset) if self._lap else b)
                self._current = replace(s, t=s.t + offset) if self._lap else s
            if self.loop and self._i == last and times[0] + offset + lap_len <= self._t + _T_TOL:
                self._lap += 1
                self._i = -1
                continue
            break
        if moved and batches is None:
            self._current = passed[-1]

    def _lap_length(self) -> float:
        # one recorded step between the last sample and the first one of the next lap
        times = self._times
        step = (times[1] - times[0]) if len(times) > 1 else 0.0
        return (times[-1] - times[0]) + (step if step > 0 else 1.0)
