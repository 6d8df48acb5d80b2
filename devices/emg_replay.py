"""Replay of sEMG recordings from files as a device (``--device emgfile:path=...``).

:class:`EmgFileDevice` plays a recording read by :mod:`devices.emg_files` (a
session folder of the shared layout, whose files 0, 1, 2 play one after the
other, or one plain CSV / ``.txt`` file) at the recording's rate: each
``advance(dt)`` releases the samples whose time has come, ``read_batch()``
hands every one over once, oldest first (``Batched``), ``read()`` the latest.
At the end the last sample is held (its time stops, so the watchdog goes
stale) and ``finished`` turns True (``Finite``), unless ``loop``.

Samples carry the EMG channels; position, velocity and force are zero per
DOF of the game's profile (an EMG-only source). Commands are counted and
kept (``last_command``) but go nowhere. Parsing errors (wrong column count,
non-numeric cells) are :class:`devices.emg_files.EmgFileError`, naming the
file and line.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from devices.base import Command, DeviceProfile, DeviceStatus, Sample
from devices.emg_files import MYO_RATE_HZ, EmgFileError, read_recording, read_session_dir


def load_emg(
    path: str | Path, rate_hz: float = MYO_RATE_HZ
) -> tuple[np.ndarray, np.ndarray | None]:
    """Samples (n, channels) and labels (n,) or None of a session folder or one file.

    Raises:
        EmgFileError: a file that cannot be read (names the file and line).
    """
    p = Path(path)
    if p.is_dir():
        recs = read_session_dir(p, rate_hz)
    elif p.is_file():
        recs = [read_recording(p, rate_hz)]
    else:
        raise EmgFileError(f"{p}: no such file or session folder")
    x = np.concatenate([r.samples for r in recs])
    labels = None
    if all(r.labels is not None for r in recs):
        labels = np.concatenate([r.labels for r in recs])
    return x, labels


class EmgFileDevice:
    """A recording played at ``rate_hz`` (module docstring)."""

    def __init__(
        self,
        samples: np.ndarray,
        rate_hz: float,
        profile: DeviceProfile,
        source: str = "",
        loop: bool = False,
    ) -> None:
        x = np.asarray(samples, dtype=np.float64)
        if x.ndim != 2 or x.shape[0] == 0:
            raise ValueError("an EMG recording needs (n >= 1, channels) samples")
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate must be > 0 Hz, got {rate_hz}")
        self.name = "emgfile"
        self.profile = profile
        self.samples = x
        self.rate_hz = float(rate_hz)
        self.source = source
        self.loop = loop
        self.commands = 0
        self.last_command: Command | None = None
        self._zero = (0.0,) * profile.n_dof
        self._status = DeviceStatus.CLOSED
        self._rewind()

    def _rewind(self) -> None:
        self._due = 0.0
        self._i = 0  # next sample to release
        self._k = 0  # samples released in all (loops continue the time)
        self._pending: list[Sample] = []
        self._latest: Sample | None = None

    @property
    def status(self) -> DeviceStatus:
        return self._status

    @property
    def finished(self) -> bool:
        return not self.loop and self._i >= self.samples.shape[0]

    @property
    def duration_s(self) -> float:
        return self.samples.shape[0] / self.rate_hz

    def open(self) -> None:
        self._rewind()
        self._status = DeviceStatus.OK

    def close(self) -> None:
        self._status = DeviceStatus.CLOSED

    def read(self) -> Sample | None:
        return self._latest

    def read_batch(self) -> list[Sample]:
        out, self._pending = self._pending, []
        return out

    def command(self, cmd: Command) -> None:
        self.commands += 1
        self.last_command = cmd

    def drive(self, effort: np.ndarray) -> None:
        """Ignored: the recorded muscles already acted."""

    def advance(self, dt: float) -> None:
        if not (math.isfinite(dt) and dt >= 0):
            raise ValueError(f"dt must be finite and >= 0, got {dt}")
        if self._status is DeviceStatus.CLOSED:
            return
        self._due += dt * self.rate_hz
        n = int(self._due + 1e-9)
        if n <= 0:
            return
        self._due -= n
        total = self.samples.shape[0]
        rows = []
        for _ in range(n):
            if self._i >= total:
                if not self.loop:
                    break
                self._i = 0
            rows.append(self._i)
            self._i += 1
        if not rows:
            return
        z = self._zero
        rate = self.rate_hz
        k0 = self._k
        x = self.samples
        batch = [Sample.make((k0 + j + 1) / rate, z, z, z, emg=x[r]) for j, r in enumerate(rows)]
        self._k += len(rows)
        self._pending.extend(batch)
        self._latest = batch[-1]
