"""Make ``demo_flexion.csv``: a synthetic two-joint flexion-extension demonstration.

Run from anywhere: ``python assets/tunnels/make_demo.py`` (numpy only; seeded,
so the file is reproducible byte for byte).

The movement is a cyclic index-finger flexion-extension at about 0.5 Hz:

- phase θ(t) = ∫ 2π·f(t) dt with f(t) = 0.5·(1 + 0.03·sin(2π t / 12 s)) Hz (a
  slow ±3 % tempo drift, as a person keeping a rhythm by ear);
- MCP: q1 = 0.60 − 0.40·a(t)·cos θ + 0.05·sin 2θ rad (≈ 11°..57°, flexion faster
  than extension through the second harmonic);
- PIP: q2 = 0.75 − 0.50·a(t)·cos(θ − 0.6) + 0.05·sin 2(θ − 0.6) rad (≈ 14°..72°),
  lagging MCP by 0.6 rad of phase (≈ 0.19 s), the usual proximal-to-distal order
  of finger flexion;
- a(t) = 1 + 0.04·sin(2π t / 7 s): small cycle-to-cycle amplitude variation;
- white measurement noise, σ = 0.003 rad (a data-glove/encoder level).

Sampled at 100 Hz for 16 s (8 cycles). Header ``t_s,mcp_rad,pip_rad``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

FS = 100.0
DURATION = 16.0
SEED = 20240611


def make(fs: float = FS, duration: float = DURATION, seed: int = SEED) -> np.ndarray:
    """Rows (t, q_mcp, q_pip) in s and rad."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, 1.0 / fs)
    f = 0.5 * (1.0 + 0.03 * np.sin(2.0 * np.pi * t / 12.0))
    theta = 2.0 * np.pi * np.cumsum(f) / fs
    a = 1.0 + 0.04 * np.sin(2.0 * np.pi * t / 7.0)
    lag = 0.6
    mcp = 0.60 - 0.40 * a * np.cos(theta) + 0.05 * np.sin(2.0 * theta)
    pip = 0.75 - 0.50 * a * np.cos(theta - lag) + 0.05 * np.sin(2.0 * (theta - lag))
    mcp = mcp + rng.normal(0.0, 0.003, t.size)
    pip = pip + rng.normal(0.0, 0.003, t.size)
    return np.column_stack([t, mcp, pip])


def text(rows: np.ndarray | None = None) -> str:
    """The CSV file's text for ``rows`` (default: :func:`make`)."""
    rows = make() if rows is None else rows
    lines = ["# synthetic index-finger flexion-extension, see make_demo.py", "t_s,mcp_rad,pip_rad"]
    lines += [f"{t:.3f},{a:.5f},{b:.5f}" for t, a, b in rows]
    return "\n".join(lines) + "\n"


def main() -> None:
    out = Path(__file__).resolve().parent / "demo_flexion.csv"
    rows = make()
    with out.open("w", encoding="utf-8", newline="\n") as fh:
        fh.write(text(rows))
    print(f"wrote {out} ({len(rows)} samples)")


if __name__ == "__main__":
    main()
