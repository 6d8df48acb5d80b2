"""Active constraint: eq. 2-3 against hand-computed values, saturation, filter, stability."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from adaptation.aan import active_constraint
from levels.ring_wire.constraint import (
    TABLE_I,
    TABLE_I_PRINTED_B_R,
    ActiveConstraint,
    desired_tool_pose,
    stability,
)
from levels.ring_wire.geometry import IDENTITY, quat_mul, quat_rotate, rotvec_to_quat

DT = 1.0 / 480.0
EYE = IDENTITY
ZERO = np.zeros(3)


def _engaged(tau: float = 0.0) -> ActiveConstraint:
    c = ActiveConstraint(filter_tau_s=tau)
    c.grasp(ZERO, EYE)
    return c


def test_translation_below_saturation() -> None:
    c = _engaged()
    f, tau = c.update(ZERO, EYE, ZERO, ZERO, np.array([0.002, 0, 0]), EYE, 0.5, DT)
    # f = α K_T Δp = 0.5 * 1000 N/m * 2 mm = 1 N along x
    assert f == pytest.approx((1.0, 0.0, 0.0))
    assert tau == pytest.approx((0.0, 0.0, 0.0))


def test_translation_with_damping_and_saturation() -> None:
    c = _engaged()
    pd = np.array([0.002, 0, 0])
    # K_T Δp − B_T v = (2, −3, 0) N, |.| = 3.61 N < f_max = 4 N: unsaturated
    f, _ = c.update(ZERO, EYE, np.array([0, 0.1, 0]), ZERO, pd, EYE, 1.0, DT)
    assert f == pytest.approx((2.0, -3.0, 0.0))
    # (2, −6, 0) N, |.| = 6.32 N: scaled to 4 N keeping the direction
    f, _ = c.update(ZERO, EYE, np.array([0, 0.2, 0]), ZERO, pd, EYE, 1.0, DT)
    n = math.hypot(2.0, 6.0)
    assert f == pytest.approx((4 * 2 / n, -4 * 6 / n, 0.0))
    # far away: saturated at f_max, then scaled by α
    f, _ = c.update(ZERO, EYE, ZERO, ZERO, np.array([0.0, 0.0, -0.05]), EYE, 0.25, DT)
    assert f == pytest.approx((0.0, 0.0, -1.0))


def test_rotation_in_the_world_frame() -> None:
    c = _engaged()
    r_tool = rotvec_to_quat([math.pi / 2, 0, 0])  # tool turned 90° about x
    r_d = quat_mul(rotvec_to_quat([0, 0, 0.5]), r_tool)  # a further 0.5 rad about world z
    _, tau = c.update(ZERO, r_tool, ZERO, ZERO, ZERO, r_d, 1.0, DT)
    # τ = K_R · 0.5 rad = 0.015 N·m about world z (below τ_max = 0.03)
    assert tau == pytest.approx((0.0, 0.0, 0.015), abs=1e-12)
    # angular velocity 1 rad/s about world z: −B_R ω = −0.002 N·m
    _, tau = c.update(ZERO, r_tool, ZERO, np.array([0, 0, 1.0]), ZERO, r_d, 1.0, DT)
    assert tau == pytest.approx((0.0, 0.0, 0.013), abs=1e-12)
    # 1.5 rad: K_R · 1.5 = 0.045 N·m, saturated at 0.03 N·m
    r_d = quat_mul(rotvec_to_quat([0, 0, 1.5]), r_tool)
    _, tau = c.update(ZERO, r_tool, ZERO, ZERO, ZERO, r_d, 1.0, DT)
    assert tau == pytest.approx((0.0, 0.0, 0.03), abs=1e-12)


def test_matches_the_adaptation_function() -> None:
    rng = np.random.default_rng(3)
    c = _engaged()
    for _ in range(20):
        r_tool = rotvec_to_quat(rng.normal(size=3))
        r_d = quat_mul(rotvec_to_quat(rng.normal(scale=0.3, size=3)), r_tool)
        p, v, w = rng.normal(scale=0.003, size=(3, 3))
        pd = p + rng.normal(scale=0.002, size=3)
        f, tau = c.update(p, r_tool, v, w, pd, r_d, 0.7, DT)
        w_local = quat_rotate((r_tool[0], *(-v for v in r_tool[1:])), w)
        f2, t2 = active_constraint(p, v, r_tool, w_local, pd, r_d, 0.7)
        assert f == pytest.approx(f2)
        assert tau == pytest.approx(quat_rotate(r_tool, t2))


def test_grasp_filter_ramps_the_desired_pose() -> None:
    tau_s = 0.25
    c = _engaged(tau_s)
    pd = np.array([0.003, 0, 0])
    f, _ = c.update(ZERO, EYE, ZERO, ZERO, pd, EYE, 1.0, DT)
    k = 1.0 - math.exp(-DT / tau_s)
    assert f[0] == pytest.approx(1000.0 * k * 0.003)
    for _ in range(int(2.0 / DT)):  # 8 time constants later: the full pose
        f, _ = c.update(ZERO, EYE, ZERO, ZERO, pd, EYE, 1.0, DT)
    assert f[0] == pytest.approx(3.0, rel=1e-3)


def test_released_and_bad_input_give_zero() -> None:
    c = ActiveConstraint()
    assert c.update(ZERO, EYE, ZERO, ZERO, np.ones(3), EYE, 1.0, DT) == ((0, 0, 0), (0, 0, 0))
    c.grasp(ZERO, EYE)
    bad = np.array([math.nan, 0.0, 0.0])
    assert c.update(ZERO, EYE, ZERO, ZERO, bad, EYE, 1.0, DT) == ((0, 0, 0), (0, 0, 0))
    c.release()
    assert not c.engaged


def test_desired_tool_pose_keeps_the_grasp() -> None:
    p_tool = np.array([0.01, 0.0, 0.0])
    p_ring = np.array([0.01, 0.006, 0.0])  # ring centre 6 mm above the jaws
    corr = rotvec_to_quat([0, 0, math.pi / 2])
    p_d, r_d = desired_tool_pose(p_tool, EYE, p_ring, np.array([0.0, 0.0, 0.0]), corr)
    # turning the ring 90° about z moves the jaws from below it to its +x side
    assert p_d == pytest.approx((0.006, 0.0, 0.0))
    assert r_d == pytest.approx(corr)


# -- stability at the game's loop rate ----------------------------------------------

MASS, INERTIA = 0.1, 1e-4  # the simulated tool (levels.ring_wire.device)


def test_code_gains_stable_printed_table_unstable_at_480_hz() -> None:
    ok = stability(480.0, MASS, INERTIA, TABLE_I, 1000.0, 14.0, 0.3, 0.008)
    assert ok.stable and ok.translation < 1.0 and ok.rotation < 1.0
    printed = dataclasses.replace(TABLE_I, b_r=TABLE_I_PRINTED_B_R)
    bad = stability(480.0, MASS, INERTIA, printed, 1000.0, 14.0, 0.3, 0.008)
    assert not bad.stable and bad.rotation > 1.0


def _turn(b_r: float, seconds: float = 3.0) -> tuple[float, list[float]]:
    """1-DOF tool rotation under the saturated eq. 3 at 480 Hz, semi-implicit Euler."""
    gains = dataclasses.replace(TABLE_I, b_r=b_r)
    theta, omega = 0.0, 0.0
    target = 0.5
    ws = []
    for _ in range(int(seconds * 480)):
        q_c = (math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2))
        q_d = (math.cos(target / 2), 0.0, 0.0, math.sin(target / 2))
        _, tau = active_constraint(ZERO, ZERO, q_c, (0, 0, omega), ZERO, q_d, 1.0, gains)
        omega += tau[2] / INERTIA * DT
        theta += omega * DT
        ws.append(omega)
    return target - theta, ws


def test_simulated_turn_converges_with_code_gain_and_chatters_with_table_gain() -> None:
    err, _ = _turn(TABLE_I.b_r)
    assert abs(err) < 0.01  # reached the target
    err, ws = _turn(TABLE_I_PRINTED_B_R)
    assert abs(err) > 0.4  # never turns towards it
    tail = ws[-100:]
    flips = sum(1 for a, b in zip(tail, tail[1:], strict=False) if a * b < 0)
    assert flips > 90  # sign flips every tick: Nyquist chatter


def test_every_corner_of_the_parameter_ranges_is_stable_at_480_hz() -> None:
    """The therapist cannot make the loop unstable: gains and hand model at their range ends."""
    import itertools

    from levels.params import table
    from levels.ring_wire.config import RingWireConfig

    rows = table(RingWireConfig)
    names = ("k_t", "b_t", "k_r", "b_r", "hand_k", "hand_b", "hand_kr", "hand_br")
    for corner in itertools.product(*[(rows[n].min, rows[n].max) for n in names]):
        v = dict(zip(names, corner, strict=True))
        gains = dataclasses.replace(TABLE_I, k_t=v["k_t"], b_t=v["b_t"], k_r=v["k_r"], b_r=v["b_r"])
        st = stability(
            480.0, MASS, INERTIA, gains, v["hand_k"], v["hand_b"], v["hand_kr"], v["hand_br"]
        )
        assert st.stable, v
