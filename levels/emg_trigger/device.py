"""The emg-trigger game's simulated device: 8-channel forearm sEMG from activations.

:class:`EmgSimDevice` is a ``Drivable``, ``Batched`` and ``Reseedable``
device. ``drive(effort)`` takes the human effort of this game, the muscle
activations (flexor, extensor) in [0, 1] (from the keyboard, gamepad
triggers or the virtual player, mapped by the level); ``advance(dt)``
generates the samples that fall due in ``dt`` s at ``rate_hz`` (activation
held over the tick) with :class:`devices.emg_sim.EmgSimulator` during that
tick (:data:`BLOCK_S` = 0: a replay that places samples by their time then
sees the same ticks; the simulator filters its noise in 0.25 s blocks, so a
call per tick is cheap); ``read_batch()`` hands every sample over, oldest first.

The two DOFs of the samples and commands are the exoskeleton's joints
(wrist, elbow; rad, N·m). The joints themselves are simulated by the level
(:mod:`levels.emg_trigger.model`), the same for every EMG source (this
device, a file replay, an LSL stream), so a sample's position, velocity and
force are zero here and a command's torques are counted and kept
(``last_command``).
"""

from __future__ import annotations

import math

import numpy as np

from devices.base import ROTATIONAL, Command, DeviceProfile, DeviceStatus, Sample, SampleBlock
from devices.emg_sim import CHANNELS as N_CHANNELS
from devices.emg_sim import EmgSimulator, EmgSubject
from levels.emg_trigger.controller import RATED_TORQUE

#: the exoskeleton's limits: rated torque per joint (wrist, elbow), N·m
PROFILE = DeviceProfile(
    n_dof=2,
    max_force=(RATED_TORQUE["wrist"], RATED_TORQUE["elbow"]),
    max_force_rate=(4000.0, 15000.0),  # N·m/s: the AFSMC's switching term moves fast
    position_range=(-1.6, 1.6),
    dof_kinds=(ROTATIONAL, ROTATIONAL),
    stale_after_s=0.2,
    resume_ramp_s=1.0,
    # the armband's 8 sEMG channels: a real stream (LSL) with another count is refused
    emg_channels=N_CHANNELS,
)
_F64 = np.dtype(np.float64)
_ZERO2 = np.zeros(2)  # the samples' position, velocity and force: the joints live in the level
_ZERO2.flags.writeable = False
#: deliver samples in blocks of this length, s (like an amplifier's packets; a block
#: adds up to its length of latency). 0: every tick, which a time-placed replay reproduces
BLOCK_S = 0.0
MAX_PENDING = 65536


class EmgSimDevice:
    """Simulated sEMG (module docstring). ``rate_hz`` 200..2000; ``seed`` the subject."""

    def __init__(self, rate_hz: float = 1200.0, seed: int = 0, quantize: bool = False) -> None:
        self.name = "emg-sim"
        self.profile = PROFILE
        self.rate_hz = float(rate_hz)
        self.quantize = quantize
        self._seed = int(seed)
        self._status = DeviceStatus.CLOSED
        self.commands = 0
        self.last_command: Command | None = None
        self.reseed(np.random.default_rng(seed))

    def reseed(self, rng: np.random.Generator) -> None:
        """A new subject pattern and session noise from ``rng`` (the session seed)."""
        self.subject = EmgSubject.draw(rng)
        self.sim = EmgSimulator(self.subject, self.rate_hz, rng, quantize=self.quantize)
        self._activation = (0.0, 0.0)
        self._due = 0.0  # samples owed (fractional)
        self._k = 0
        self._pending: list[SampleBlock] = []
        self._pending_n = 0
        self._last: SampleBlock | None = None  # the newest block (read() is its last sample)
        self._latest: Sample | None = None
        self._owed: list[tuple[int, tuple[float, float]]] = []
        self._owed_n = 0
        self._block = max(1, int(round(self.rate_hz * BLOCK_S)))

    # -- Device -----------------------------------------------------------------
    @property
    def status(self) -> DeviceStatus:
        return self._status

    def open(self) -> None:
        self._status = DeviceStatus.OK

    def close(self) -> None:
        self._status = DeviceStatus.CLOSED

    def read(self) -> Sample | None:
        if self._latest is None and self._last is not None:
            self._latest = self._last.sample(-1)
        return self._latest

    def read_batch(self) -> SampleBlock | list[Sample]:
        """Every sample since the last call as one block, oldest first ([] if none)."""
        pending, self._pending, self._pending_n = self._pending, [], 0
        if not pending:
            return []
        return SampleBlock.concat(pending)

    def command(self, cmd: Command) -> None:
        self.commands += 1
        self.last_command = cmd

    # -- Drivable ---------------------------------------------------------------
    def drive(self, effort: np.ndarray) -> None:
        """Activations (flexor, extensor) in [0, 1]; NaN is rest."""
        if type(effort) is np.ndarray and effort.shape == (2,) and effort.dtype == _F64:
            f, e = effort.tolist()  # the level's own pair (human_effort), every tick
        else:
            a = np.asarray(effort, dtype=float).reshape(-1)[:2].tolist()
            a += [0.0] * (2 - len(a))
            f, e = a
        self._activation = (
            min(1.0, max(0.0, f)) if math.isfinite(f) else 0.0,
            min(1.0, max(0.0, e)) if math.isfinite(e) else 0.0,
        )

    def advance(self, dt: float) -> None:
        """Owe the samples of ``dt`` s at the current activation; emit a block when due."""
        if not (math.isfinite(dt) and dt >= 0):
            raise ValueError(f"dt must be finite and >= 0, got {dt}")
        self._due += dt * self.rate_hz
        n = int(self._due + 1e-9)
        if n <= 0:
            return
        self._due -= n
        self._owed.append((n, self._activation))
        self._owed_n += n
        if self._owed_n >= self._block or self._last is None:  # the first at once
            self._emit()

    def _emit(self) -> None:
        """Generate every owed sample in one call, each with the activation of its tick."""
        owed, n = self._owed, self._owed_n
        self._owed, self._owed_n = [], 0
        if len(owed) == 1:
            act: object = owed[0][1]
        else:
            act = np.repeat(np.array([a for _, a in owed]), [k for k, _ in owed], axis=0)
        x = self.sim.generate(act, n)
        rate = self.rate_hz
        k0 = self._k
        times = np.arange(k0 + 1, k0 + 1 + n) / rate  # (k0 + 1 + arange(n)) / rate
        block = SampleBlock.make(times, _ZERO2, _ZERO2, _ZERO2, x, copy=False)  # ours alone
        self._k += n
        pending = self._pending
        pending.append(block)
        self._pending_n += n
        while self._pending_n - len(pending[0]) >= MAX_PENDING:
            # nobody collects batches: keep the newest blocks only
            self._pending_n -= len(pending.pop(0))
        self._last, self._latest = block, None
