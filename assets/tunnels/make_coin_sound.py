"""Make ``coin.wav``: a short two-tone chime (numpy + the standard ``wave`` module).

Run ``python assets/tunnels/make_coin_sound.py``. 16-bit mono, 22 050 Hz,
0.18 s: 988 Hz (B5) for 60 ms then 1319 Hz (E6), each with an exponential
decay and 3 ms fades so that there is no click. Deterministic.
"""

from __future__ import annotations

import wave
from pathlib import Path

import numpy as np

RATE = 22050


def make(rate: int = RATE) -> np.ndarray:
    """The chime as int16 samples."""

    def tone(freq: float, dur: float, decay: float) -> np.ndarray:
        t = np.arange(int(rate * dur)) / rate
        y = np.sin(2.0 * np.pi * freq * t) * np.exp(-t / decay)
        fade = min(int(0.003 * rate), y.size // 2)
        ramp = np.linspace(0.0, 1.0, fade)
        y[:fade] *= ramp
        y[-fade:] *= ramp[::-1]
        return y

    y = np.concatenate([tone(988.0, 0.06, 0.05), tone(1319.0, 0.12, 0.06)])
    return (0.5 * 32767 * y).astype(np.int16)


def main() -> None:
    out = Path(__file__).resolve().parent / "coin.wav"
    data = make()
    with wave.open(str(out), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(RATE)
        w.writeframes(data.tobytes())
    print(f"wrote {out} ({data.size} samples)")


if __name__ == "__main__":
    main()
