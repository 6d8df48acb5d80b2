"""The per-tick objects (Sample, Command, Performance, StepResult, IdealPose) build
their instances without the dataclass __init__: they must still be frozen
dataclasses with the same fields, defaults and behaviour."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from adaptation.engine import Performance
from devices.base import Command, Sample
from levels.base import Event, StepResult
from levels.ring_wire.geometry import IdealPose


def _z() -> np.ndarray:
    return np.zeros(2)


@pytest.mark.parametrize(
    "obj",
    [
        Sample(0.5, _z(), _z(), _z()),
        Command(force=_z()),
        Performance((0.1,), {"a": 1.0}, 0.5, False),
        StepResult(Performance()),
        IdealPose(
            0.0,
            (0.0, 0.0, 0.0),
            (1.0, 0.0, 0.0),
            (1.0, 0.0, 0.0, 0.0),
            (1.0, 0.0, 0.0, 0.0),
            0.0,
            0.0,
        ),  # fmt: skip
    ],
)
def test_still_frozen_dataclasses(obj: object) -> None:
    assert dataclasses.is_dataclass(obj)
    name = dataclasses.fields(obj)[0].name
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(obj, name, None)
    with pytest.raises(dataclasses.FrozenInstanceError):
        delattr(obj, name)
    # replace() builds through __init__ with every field by keyword
    again = dataclasses.replace(obj)
    assert all(getattr(again, f.name) is getattr(obj, f.name) for f in dataclasses.fields(obj))


def test_defaults_are_the_declared_ones_and_mutable_ones_are_fresh() -> None:
    s, t = Sample(1.0, _z(), _z(), _z()), Sample(2.0, _z(), _z(), _z())
    assert (s.emg, s.extra, s.valid, s.rx) == (None, {}, True, None)
    assert s.extra is not t.extra
    assert Command().is_safe() and Command.safe().is_safe()
    p, q = Performance(), Performance()
    assert (p.error, p.signals, p.trial_outcome, p.valid) == ((), {}, None, True)
    assert p.signals is not q.signals
    assert p == q  # eq=True kept for Performance
    r = StepResult(p)
    assert (r.events, r.outputs, r.done) == ((), {}, False)
    assert r.outputs is not StepResult(p).outputs
    ev = (Event("coin", {"n": 1}),)
    assert StepResult(p, ev, {"x": 1.0}, True) == StepResult(p, ev, {"x": 1.0}, True)


def test_positional_and_keyword_arguments_are_the_fields_in_order() -> None:
    pos = np.array([1.0, 2.0])
    s = Sample(0.1, pos, pos, pos, None, {"m": 3.0}, False, 4.0)
    k = Sample(t=0.1, position=pos, velocity=pos, force=pos, extra={"m": 3.0}, valid=False, rx=4.0)
    assert [getattr(s, f.name) for f in dataclasses.fields(Sample)] == [
        getattr(k, f.name) for f in dataclasses.fields(Sample)
    ]
    c = Command(None, pos, None, pos)
    assert c.force is None and c.position is pos and c.damping is None and c.stiffness is pos
    assert dataclasses.replace(s, valid=True).valid and not s.valid
