"""Per-DOF limits: a scalar means every DOF, a tuple one value per DOF (N and N·m)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from devtest_helpers import PointMassDevice
from hypothesis import given, settings
from hypothesis import strategies as st

from devices.base import (
    ROTATIONAL,
    TOOL_6DOF_KINDS,
    TRANSLATIONAL,
    Command,
    DeviceProfile,
    Sample,
    as_vector,
)
from devices.safety import SafetyLimits, check_profile, safe_command
from game.runtime.loop import ManualClock

DT = 0.01
TOOL = DeviceProfile.six_dof(
    max_force=20.0,  # N on x, y, z
    max_torque=2.0,  # N·m about x, y, z
    max_force_rate=1000.0,  # N/s
    max_torque_rate=10.0,  # N·m/s
    workspace=(-0.5, 0.5),  # m
    max_torque_reading=5.0,  # N·m: the torque sensor's range
    damping_range=((0, 50),) * 3 + ((0, 0.5),) * 3,
    safe_damping=(5.0,) * 3 + (0.05,) * 3,
    resume_ramp_s=0.0,
)


def gate(profile: DeviceProfile) -> tuple[SafetyLimits, PointMassDevice, ManualClock]:
    dev = PointMassDevice(profile)
    clock = ManualClock()
    safety = SafetyLimits(dev, clock)
    safety.open()
    clock.advance(DT)
    dev.advance(DT)
    safety.read()
    return safety, dev, clock


def test_six_dof_profile_declares_n_and_n_m() -> None:
    assert TOOL.n_dof == 6 and TOOL.dof_kinds == TOOL_6DOF_KINDS
    assert TOOL.per_dof("max_force") == (20.0,) * 3 + (2.0,) * 3
    assert [TOOL.force_unit(i) for i in (0, 5)] == ["N", "N·m"]
    assert TOOL.per_dof("position_range")[0] == (-0.5, 0.5)
    assert TOOL.per_dof("position_range")[3] == (-math.pi, math.pi)
    assert DeviceProfile(n_dof=2).force_unit(0) == "N or N·m"  # not declared


def test_scalar_limits_mean_every_dof() -> None:
    p = DeviceProfile(n_dof=3, max_force=4.0, damping_range=(0.1, 2.0), safe_damping=0.5)
    assert p.per_dof("max_force") == (4.0, 4.0, 4.0)
    assert p.per_dof("damping_range") == ((0.1, 2.0),) * 3
    assert p.per_dof("safe_damping") == (0.5, 0.5, 0.5)
    assert DeviceProfile(n_dof=2).per_dof("safe_damping") == ()
    # a list is the same profile as a tuple (and stays hashable)
    assert DeviceProfile(n_dof=2, max_force=[1, 2]) == DeviceProfile(n_dof=2, max_force=(1.0, 2.0))
    hash(DeviceProfile(n_dof=2, max_force=np.array([1.0, 2.0])))


@pytest.mark.parametrize(
    "change, why",
    [
        ({"max_force": (1.0, 2.0, 3.0)}, "max_force needs 1 or 2 values"),
        ({"max_force": (1.0, -2.0)}, "inconsistent"),
        ({"damping_range": ((0, 1), (2, 1))}, "inconsistent"),
        ({"damping_range": ((0, 1),) * 3}, "damping_range needs one"),
        ({"position_range": ((0, 1), (1, 0))}, "position_range"),
        ({"max_stiffness": (1.0, -1.0)}, "max_stiffness"),
        ({"safe_damping": (0.5, 5.0), "damping_range": ((0, 1), (0, 2))}, "safe_damping"),
        ({"max_reading": (1.0, 0.0)}, "max_reading"),
        ({"dof_kinds": (TRANSLATIONAL,)}, "dof_kinds"),
        ({"dof_kinds": (TRANSLATIONAL, "angular")}, "dof_kinds"),
    ],
)
def test_bad_per_dof_profiles_are_refused(change: dict, why: str) -> None:
    with pytest.raises(ValueError, match=why):
        DeviceProfile(n_dof=2, **change)


def test_force_and_torque_are_clamped_each_to_its_own_limit() -> None:
    safety, dev, clock = gate(dataclasses.replace(TOOL, max_force_rate=1e9))
    clock.advance(DT)
    sent = safety.command(Command(force=as_vector([30.0, -30.0, 5.0, 3.0, -3.0, 1.0])))
    assert sent.force.tolist() == [20.0, -20.0, 5.0, 2.0, -2.0, 1.0]
    assert safety.counters["clamped_force"] == 1


def test_force_rate_is_per_dof() -> None:
    safety, dev, clock = gate(TOOL)
    clock.advance(DT)
    sent = safety.command(Command(force=as_vector([20.0] * 3 + [2.0] * 3)))
    # rate · Δt since the gate opened (2 DT): 1000 N/s · 0.02 s and 10 N·m/s · 0.02 s
    assert sent.force == pytest.approx([20.0] * 3 + [0.2] * 3)


def test_position_damping_and_stiffness_are_clamped_per_dof() -> None:
    profile = dataclasses.replace(TOOL, max_stiffness=(800.0,) * 3 + (4.0,) * 3)
    safety, dev, clock = gate(profile)
    clock.advance(DT)
    sent = safety.command(
        Command(
            position=as_vector([0.9, -0.9, 0.1, 4.0, -4.0, 0.5]),
            damping=as_vector([60.0, 10.0, -1.0, 0.6, 0.2, 0.9]),
            stiffness=as_vector([900.0, 10.0, 0.0, 5.0, 1.0, -2.0]),
        )
    )
    assert sent.position.tolist() == [0.5, -0.5, 0.1, math.pi, -math.pi, 0.5]
    assert sent.damping.tolist() == [50.0, 10.0, 0.0, 0.5, 0.2, 0.5]
    assert sent.stiffness.tolist() == [800.0, 10.0, 0.0, 4.0, 1.0, 0.0]


def test_safe_command_holds_per_dof_safe_damping() -> None:
    assert safe_command(TOOL).damping.tolist() == [5.0] * 3 + [0.05] * 3


def test_sensor_range_is_per_dof() -> None:
    safety, dev, clock = gate(TOOL)
    z = [0.0] * 6
    # 15 N on x is a normal force reading; 15 N·m about x is beyond the 5 N·m torque sensor
    dev._sample = Sample.make(1.0, z, z, [15.0, 0, 0, 0, 0, 0])
    clock.advance(DT)
    assert safety.read().valid
    dev._sample = Sample.make(1.1, z, z, [0, 0, 0, 15.0, 0, 0])
    clock.advance(DT)
    assert not safety.read().valid and safety.counters["invalid_samples"] == 1


def test_a_tighter_profile_may_lower_one_dof_and_never_raise_one() -> None:
    torque_only = dataclasses.replace(TOOL, max_force=(20.0,) * 3 + (1.0,) * 3)
    check_profile(torque_only, TOOL)
    SafetyLimits(PointMassDevice(TOOL), ManualClock(), torque_only)
    for loosened in (
        dataclasses.replace(TOOL, max_force=(20.0,) * 3 + (2.0, 2.0, 2.5)),
        dataclasses.replace(TOOL, max_force_rate=20.0),  # a scalar: 20 N·m/s on rotations
        dataclasses.replace(TOOL, position_range=((-0.5, 0.6),) + ((-0.5, 0.5),) * 5),
        dataclasses.replace(TOOL, dof_kinds=(ROTATIONAL,) * 6),
    ):
        with pytest.raises(ValueError, match="raises device limits"):
            check_profile(loosened, TOOL)


limits = st.floats(0.1, 50.0)


@settings(max_examples=100, deadline=None)
@given(
    st.lists(st.floats(-100, 100), min_size=3, max_size=3),
    limits,
    limits,
    st.lists(st.floats(-5, 5), min_size=3, max_size=3),
)
def test_a_scalar_limit_and_the_same_limit_per_dof_send_the_same(force, fmax, kmax, pos) -> None:
    scalar = DeviceProfile(
        n_dof=3, max_force=fmax, max_force_rate=5000.0, max_stiffness=kmax,
        position_range=(-1.0, 2.0), resume_ramp_s=0.0,
    )  # fmt: skip
    per = dataclasses.replace(
        scalar, max_force=(fmax,) * 3, max_force_rate=(5000.0,) * 3,
        max_stiffness=[kmax] * 3, position_range=((-1.0, 2.0),) * 3,
    )  # fmt: skip
    cmd = Command(force=as_vector(force), position=as_vector(pos), stiffness=as_vector(force))
    sent = []
    for profile in (scalar, per):
        safety, dev, clock = gate(profile)
        clock.advance(DT)
        sent.append(safety.command(cmd))
    a, b = sent
    for name in ("force", "position", "stiffness"):
        assert getattr(a, name).tolist() == getattr(b, name).tolist()
    assert (np.abs(a.force) <= fmax).all()


def test_level_profiles_declare_their_dof_kinds() -> None:
    from levels.mirror_square.device import default_profile
    from levels.tunnels.device import PROFILE

    assert PROFILE.dof_kinds == (ROTATIONAL, ROTATIONAL)
    assert default_profile().dof_kinds == (TRANSLATIONAL,) * 4
    assert PROFILE.per_dof("max_force") == (0.6, 0.6)  # their scalar limits keep working
