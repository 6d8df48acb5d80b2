"""Feature windows are time windows: missing samples count, so they stay with the law's."""

from __future__ import annotations

import math

from adaptation.state import AdaptState
from devices.base import Sample
from levels.base import NO_INPUT
from levels.mirror_square.config import MirrorSquareConfig
from levels.mirror_square.model import MirrorSquareLevel

HZ = 240
DT = 1.0 / HZ
ADAPT = AdaptState(damping=(0.008, 0.005))


def sample(k: int, valid: bool) -> Sample:
    t = k * DT
    v = 0.1 + 0.05 * math.sin(2 * math.pi * t)  # m/s, both handles
    pos = (0.0, 0.0, 0.0, 0.0)
    vel = (v, 0.0, -v, 0.0)
    return Sample.make(t, pos, vel, (1.0, 0.0, 1.0, 0.0), valid=valid)


def run(invalid: range) -> MirrorSquareLevel:
    level = MirrorSquareLevel(MirrorSquareConfig(condition="unassisted", duration_s=60.0))
    level.reset(0)
    for k in range(5 * HZ):
        level.step(sample(k, k not in invalid), NO_INPUT, ADAPT, DT)
    return level


def test_windows_end_every_window_s_even_with_missing_samples() -> None:
    level = run(range(300, 360))  # a quarter second of invalid data inside window 2
    assert [w["t"] for w in level.windows] == [1.0, 2.0, 3.0, 4.0, 5.0]


def test_a_window_of_mostly_missing_data_gives_no_features() -> None:
    level = run(range(240, 420))  # 0.75 s of window 2 invalid
    assert [w["t"] for w in level.windows] == [1.0, 3.0, 4.0, 5.0]
