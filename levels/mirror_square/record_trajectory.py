"""Record the healthy virtual player's path as the shipped replay trajectory.

Usage::

    python -m levels.mirror_square.record_trajectory [--out PATH] [--laps N] [--rate HZ]

The healthy virtual player drives the healthy handle of the simulated device
(240 Hz, healthy damping from the default config) for ``laps`` laps; the
handle position is written every ``1/rate`` s as ``t_s,x_mm,y_mm`` (healthy
frame) to ``assets/mirror_square/healthy_trajectory.csv``. The recording
starts and ends at the start corner, so a looped replay is continuous.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from levels.mirror_square.config import MirrorSquareConfig
from levels.mirror_square.device import MirrorHandlesDevice
from levels.mirror_square.model import start_positions
from levels.mirror_square.player import DEFAULT_TRAJECTORY, HealthyPlayer, save_trajectory


def record(
    laps: int = 2, rate_hz: float = 100.0, seed: int = 7, config: MirrorSquareConfig | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run the healthy player for ``laps`` laps; returns (t s, x m, y m) at ``rate_hz``."""
    cfg = config or MirrorSquareConfig()
    hz = 240
    dt = 1.0 / hz
    a = cfg.half_side_m
    k = cfg.healthy_damping
    dev = MirrorHandlesDevice(cfg.mass_kg, (k, k, k, k), start_positions(a))
    dev.open()
    player = HealthyPlayer()
    player.reset(np.random.default_rng(seed))
    every = max(1, round(hz / rate_hz))
    ts, xs, ys = [], [], []
    n = 0
    while player.phase < 4 * laps:
        s = dev.read()
        assert s is not None
        if n % every == 0:
            ts.append(s.t)
            xs.append(float(s.position[0]))
            ys.append(float(s.position[1]))
        p, v = s.position, s.velocity
        fx, fy = player.force((p[0], p[1], v[0], v[1]), a, dt)
        dev.drive((fx, fy, 0.0, 0.0))
        dev.advance(dt)
        n += 1
    return np.array(ts), np.array(xs), np.array(ys)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_TRAJECTORY)
    ap.add_argument("--laps", type=int, default=2)
    ap.add_argument("--rate", type=float, default=100.0, help="samples per second written")
    args = ap.parse_args(argv)
    t, x, y = record(args.laps, args.rate)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    save_trajectory(args.out, t, x, y)
    print(f"{args.out}: {t.size} rows, {t[-1]:.2f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
