"""Test-only devices and helpers for the device tests."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from devices.base import Command, DeviceProfile, DeviceStatus, Sample


class PointMassDevice:
    """A small SimulatedDevice: one unit point mass per DOF with viscous damping.

    m·a = effort + command force − c·v, explicit Euler with step ``dt`` (s).
    Units: m, m/s, N; damping in N·s/m.
    """

    def __init__(self, profile: DeviceProfile | None = None, name: str = "pointmass") -> None:
        self.profile = profile or DeviceProfile(
            n_dof=2,
            max_force=5.0,
            max_force_rate=100.0,
            damping_range=(0.0, 2.0),
            safe_damping=0.5,
            position_range=(-1.0, 1.0),
            max_stiffness=50.0,
            stale_after_s=0.05,
            resume_ramp_s=0.5,
        )
        self.name = name
        n = self.profile.n_dof
        self._status = DeviceStatus.CLOSED
        self.t = 0.0
        self.x = [0.0] * n
        self.v = [0.0] * n
        self.effort = [0.0] * n
        self.force = [0.0] * n
        self.damping = [0.0] * n
        self.commands: list[Command] = []
        self._sample: Sample | None = None

    @property
    def status(self) -> DeviceStatus:
        return self._status

    def open(self) -> None:
        self._status = DeviceStatus.WAITING

    def close(self) -> None:
        self._status = DeviceStatus.CLOSED

    def read(self) -> Sample | None:
        return self._sample if self._status is not DeviceStatus.CLOSED else None

    def command(self, cmd: Command) -> None:
        self.commands.append(cmd)
        n = self.profile.n_dof
        self.force = cmd.force.tolist() if cmd.force is not None else [0.0] * n
        if cmd.damping is not None:
            self.damping = cmd.damping.tolist()
        elif cmd.is_safe():
            sd = self.profile.safe_damping or 0.0
            self.damping = [sd] * n

    def drive(self, effort: np.ndarray) -> None:
        self.effort = [float(e) for e in effort]

    def advance(self, dt: float) -> None:
        for i in range(self.profile.n_dof):
            a = self.effort[i] + self.force[i] - self.damping[i] * self.v[i]
            self.v[i] += a * dt
            self.x[i] += self.v[i] * dt
        self.t += dt
        if self._status is not DeviceStatus.CLOSED:
            self._status = DeviceStatus.OK
            self._sample = Sample.make(self.t, self.x, self.v, self.force)


def make_samples(n: int, dt: float = 0.01, n_dof: int = 2, seed: int = 1) -> list[Sample]:
    """A deterministic recording of ``n`` samples ``dt`` s apart."""
    rng = np.random.default_rng(seed)
    return [
        Sample.make(
            (k + 1) * dt,
            rng.normal(size=n_dof),
            rng.normal(size=n_dof),
            rng.normal(size=n_dof),
            extra={"k": float(k)},
        )
        for k in range(n)
    ]


def wait_for(cond: Callable[[], bool], what: str, timeout: float = 8.0) -> None:
    """Liveness wait for device threads (a generous bound, not a speed check)."""
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.002)


class Streamer:
    """A robot's sample stream from ``sock`` to ``dest`` in a thread (loopback tests).

    Sends ``encode_sample(seq, t, ...)`` every ``period_s`` (robot time ``t`` =
    the thread's monotonic time since start) until :meth:`stop`, so a device
    always has a young sample; ``stop`` is idempotent. Used as a context manager.
    """

    def __init__(self, sock: Any, dest: tuple[str, int], n_dof: int = 2,
                 period_s: float = 0.001) -> None:  # fmt: skip
        self.sock = sock
        self.dest = dest
        self.n_dof = n_dof
        self.period_s = period_s
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        from devices.udp import encode_sample

        z = [0.0] * self.n_dof
        t0 = time.monotonic()
        seq = 0
        while not self._stop.is_set():
            seq += 1
            try:
                self.sock.sendto(encode_sample(seq, time.monotonic() - t0, z, z, z), self.dest)
                self.sent += 1
            except OSError:
                return
            self._stop.wait(self.period_s)

    def __enter__(self) -> Streamer:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
