"""Per-call cost of SafetyLimits.read/command against bare device calls, same run.

A 2-DOF and a 4-DOF device return a fresh sample per tick; the level asks for
a force within limits (pass-through, the common case), a force above the
limit (clamped: a new Command each tick), damping only, and an impedance
command (a new force each tick with the same posture, damping and stiffness,
as tunnels sends it). Prints µs per call
and the ratio to the bare ``device.read()`` / ``device.command()`` calls.
Target: a few µs per call for 2–4 DOF (the whole tick budget is ≈ 25 µs at
600 Hz).

Run: ``python bench/safety.py [CALLS]``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from devices.base import Command, DeviceProfile, DeviceStatus, Sample, as_vector  # noqa: E402
from devices.safety import SafetyLimits  # noqa: E402
from game.runtime.loop import ManualClock  # noqa: E402


class TickDevice:
    """Returns a prepared fresh sample per tick; commands are dropped."""

    def __init__(self, n_dof: int, n: int) -> None:
        self.name = "bench"
        self.profile = DeviceProfile(n_dof=n_dof, max_force=5.0, max_force_rate=1e6)
        z = [0.0] * n_dof
        self.samples = [Sample.make(k / 600.0, z, z, z) for k in range(1, n + 1)]
        self.k = 0
        self.status = DeviceStatus.OK

    def open(self) -> None:
        self.k = 0

    def close(self) -> None:
        pass

    def read(self) -> Sample:
        s = self.samples[self.k]
        self.k += 1
        return s

    def command(self, cmd: Command) -> None:
        pass


def per_call(fn, n: int, repeats: int = 5) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(n)
        best = min(best, time.perf_counter() - t0)
    return best / n * 1e6


def bench(n_dof: int, n: int) -> None:
    dev = TickDevice(n_dof, n)
    clock = ManualClock()
    safety = SafetyLimits(dev, clock)
    # read-only arrays, as the levels build them (devices.base.as_vector)
    ok = Command(force=as_vector(np.full(n_dof, 1.0)))
    big = Command(force=as_vector(np.full(n_dof, 9.0)))
    damp = Command(damping=as_vector(np.full(n_dof, 0.5)))
    # a writeable buffer is copied before it is sent (it could change after the check)
    writeable = Command(force=np.full(n_dof, 1.0))
    # an impedance command as tunnels sends it: a new force each tick, the same
    # posture, damping and stiffness arrays every tick
    posture = as_vector(np.full(n_dof, 0.1))
    damping = as_vector(np.full(n_dof, 0.5))
    stiffness = as_vector(np.full(n_dof, 2.0))
    forces = [as_vector(np.full(n_dof, 1.0 + 1e-3 * (k % 100))) for k in range(100)]
    impedance = [Command(f, posture, damping, stiffness) for f in forces]
    dt = 1.0 / 600.0

    def bare_read(m: int) -> None:
        dev.k = 0
        r = dev.read
        for _ in range(m):
            r()

    def bare_command(m: int) -> None:
        c = dev.command
        for _ in range(m):
            c(ok)

    def safe_read(m: int) -> None:
        safety.open()
        dev.k = 0
        r = safety.read
        adv = clock.advance
        for _ in range(m):
            adv(dt)
            r()

    def safe_command(cmd: Command):
        def run(m: int) -> None:
            safety.open()
            dev.k = 0
            r, c, adv = safety.read, safety.command, clock.advance
            for _ in range(m):
                adv(dt)
                r()
                c(cmd)

        return run

    def safe_impedance(m: int) -> None:
        safety.open()
        dev.k = 0
        r, c, adv = safety.read, safety.command, clock.advance
        cmds = impedance
        for k in range(m):
            adv(dt)
            r()
            c(cmds[k % 100])

    def clock_only(m: int) -> None:
        adv = clock.advance
        for _ in range(m):
            adv(dt)

    base_r = per_call(bare_read, n)
    base_c = per_call(bare_command, n)
    base_clock = per_call(clock_only, n)
    sr = per_call(safe_read, n) - base_clock
    pairs = {
        "pass-through": per_call(safe_command(ok), n) - base_clock - sr,
        "clamped": per_call(safe_command(big), n) - base_clock - sr,
        "damping only": per_call(safe_command(damp), n) - base_clock - sr,
        "writeable": per_call(safe_command(writeable), n) - base_clock - sr,
        "impedance": per_call(safe_impedance, n) - base_clock - sr,
    }
    print(f"{n_dof} DOF, {n} calls (best of 5)")
    print(
        f"  bare read     {base_r:6.2f} µs   SafetyLimits.read  {sr:6.2f} µs  ({sr / base_r:5.1f}x)"
    )
    for name, us in pairs.items():
        print(
            f"  bare command  {base_c:6.2f} µs   command {name:13s}{us:6.2f} µs  "
            f"({us / base_c:5.1f}x)"
        )


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 50_000
    for n_dof in (2, 4):
        bench(n_dof, n)


if __name__ == "__main__":
    main()
