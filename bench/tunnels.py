"""Per-tick cost of the tunnels game's own parts: virtual player, simulated device, level.

Runs the level's loop (player → effort → device physics → level step →
command) for ``--seconds`` of session time at the game's control rate with a fixed adaptation
state, timing each part separately, and prints µs per tick next to a
baseline measured in the same run: the same loop shape calling no-op
functions (the cost of the timing and the calls themselves). The whole
session, safety wrapper, engine and recorder included, is measured by
``bench/headless.py --game tunnels``.

    python bench/tunnels.py [--seconds S]

Figures to read, not timed tests.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from adaptation.state import AdaptState  # noqa: E402
from levels.base import NO_INPUT  # noqa: E402
from levels.tunnels import SPEC  # noqa: E402

HZ = SPEC.control_hz
DT = 1.0 / HZ


def measure(seconds: float) -> dict[str, float]:
    cfg = SPEC.default_config()
    level = SPEC.make_model(cfg)
    dev = SPEC.make_device(cfg)
    dev.reseed(np.random.default_rng(1))
    dev.open()
    player = SPEC.make_player(cfg, {"skill": "0.5"})
    player.reset(np.random.default_rng(2))
    level.reset(3)
    state = AdaptState((1.0, level.task.k_demo), (0.8, 0.8), (0.3, 0.3), ())
    n = int(seconds * HZ)
    pc = time.perf_counter
    tp = td = tl = 0.0
    for _ in range(n):
        t0 = pc()
        effort = level.human_effort(NO_INPUT, player.act(level.observation(), DT))
        t1 = pc()
        dev.drive(effort)
        dev.advance(DT)
        sample = dev.read()
        t2 = pc()
        level.step(sample, NO_INPUT, state, DT)
        dev.command(level.device_command())
        t3 = pc()
        tp += t1 - t0
        td += t2 - t1
        tl += t3 - t2
    return {"player": tp / n * 1e6, "device": td / n * 1e6, "level": tl / n * 1e6}


def baseline(seconds: float) -> float:
    def noop(*_args):
        return None

    n = int(seconds * HZ)
    pc = time.perf_counter
    total = 0.0
    for _ in range(n):
        t0 = pc()
        noop(noop(noop()), noop())
        t1 = pc()
        noop(None)
        noop(DT)
        noop()
        t2 = pc()
        noop(None, None, None, DT)
        noop(noop())
        t3 = pc()
        total += (t1 - t0) + (t2 - t1) + (t3 - t2)
    return total / n * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    args = ap.parse_args()
    SPEC.make_model(SPEC.default_config())  # learn the task once, outside the timing
    base = baseline(args.seconds)
    parts = measure(args.seconds)
    total = sum(parts.values())
    print(f"tunnels per-tick cost over {args.seconds:g} s at {HZ} Hz")
    print(f"  baseline (no-op calls + timers) {base:7.2f} µs/tick")
    for name, us in parts.items():
        print(f"  {name:<30} {us:7.2f} µs/tick  ({us / base:5.1f}x baseline)")
    print(
        f"  {'player + device + level':<30} {total:7.2f} µs/tick  ({total / base:5.1f}x baseline)"
    )
    print(f"  bare loop alone would run at {1e6 / (total * HZ):.0f}x real time")


if __name__ == "__main__":
    main()
