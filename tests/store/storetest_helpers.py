"""Shared helpers for the store tests: deterministic rows and expected values."""

from __future__ import annotations

from adaptation.engine import Performance
from adaptation.state import AdaptState
from devices.base import Sample
from levels.base import StepResult

DT = 1.0 / 600.0


def tick_row(i: int) -> tuple[float, Sample, AdaptState, StepResult]:
    """The i-th tick of the synthetic session used by the crash writer and tests.

    Every value is a function of ``i`` so a reader can check any row exactly.
    """
    t = i * DT
    sample = Sample.make(
        t,
        [i * 1e-3, -i * 1e-3],
        [0.5 * i, -0.5 * i],
        [float(i % 7), float(i % 11)],
        extra={"motor": i * 0.25},
    )
    adapt = AdaptState(
        difficulty=(0.5, float(i // 600)),
        transparency=(1.0, 0.5),
        assistance=(0.1, -0.2),
        damping=(),
    )
    result = StepResult(
        Performance(error=(i * 1e-4, -i * 1e-4), signals={"speed": float(i)}),
        outputs={"i": float(i), "half": i / 2},
    )
    return t, sample, adapt, result


def check_tick(record: object, i: int) -> None:
    """Assert that a read-back :class:`game.store.Record` equals ``tick_row(i)`` exactly."""
    t, sample, adapt, result = tick_row(i)
    assert record.seq == i  # type: ignore[attr-defined]
    assert record.t == t  # type: ignore[attr-defined]
    assert record.sample.equals(sample)  # type: ignore[attr-defined]
    assert record.adapt == adapt  # type: ignore[attr-defined]
    assert record.error == result.perf.error  # type: ignore[attr-defined]
    assert record.signals == dict(result.perf.signals)  # type: ignore[attr-defined]
    assert record.outputs == dict(result.outputs)  # type: ignore[attr-defined]
