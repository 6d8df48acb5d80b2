from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from devices.base import Command, DeviceProfile, Sample


def test_make_builds_read_only_arrays() -> None:
    s = Sample.make(1.0, (0.1, 0.2), (0.0, 0.0), (1.0, -1.0))
    assert s.valid and s.n_dof == 2
    with pytest.raises(ValueError):
        s.position[0] = 3.0


def test_length_mismatch_is_an_error() -> None:
    with pytest.raises(ValueError, match="same length"):
        Sample.make(0.0, (0.0, 0.0), (0.0,), (0.0, 0.0))


@given(
    st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=3, max_size=3),
)
def test_non_finite_values_flag_the_sample(values: list[float]) -> None:
    s = Sample.make(0.0, values[:1], values[1:2], values[2:])
    finite = all(math.isfinite(v) for v in values) and math.isfinite(sum(values))
    assert s.valid == finite


def test_equals_is_exact_and_nan_aware() -> None:
    a = Sample.make(0.5, (np.nan,), (1.0,), (2.0,))
    b = Sample.make(0.5, (np.nan,), (1.0,), (2.0,))
    c = Sample.make(0.5, (np.nan,), (1.0,), (2.0000001,))
    assert a.equals(b) and not a.equals(c)


def test_safe_command_and_profile_checks() -> None:
    assert Command.safe().is_safe()
    assert not Command(force=np.zeros(2)).is_safe()
    with pytest.raises(ValueError):
        DeviceProfile(n_dof=2, damping_range=(0.01, 0.001))
    with pytest.raises(ValueError):
        DeviceProfile(n_dof=2, damping_range=(0.001, 0.015), safe_damping=0.02)
