"""The compiled ring-wire kernels against their references.

- ``ring_wire_distance``: against pybullet's own ``getClosestPoints`` on the same
  world (the figure it replaces), at random ring poses near the wire (contact,
  penetration, free play and out of reach), and against its Python source.
- ``ideal_pose``: against the Python ideal pose (``geometry.ideal_pose_py``), bit
  for bit, and against its own Python source.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from levels.ring_wire import kernels as K
from levels.ring_wire.geometry import (
    DEFAULT_RING_RADIUS,
    default_wire,
    ideal_pose,
    ideal_pose_py,
    rotvec_to_quat,
    straight_wire,
)
from levels.ring_wire.world import World


@pytest.fixture(scope="module")
def world():
    w = World(default_wire())
    w.open()
    yield w
    w.close()


def _random_pose(rng: np.random.Generator, wire, spread: float):
    c = wire.point_tuple(rng.uniform(0.0, wire.length))
    p = tuple((np.asarray(c) + rng.normal(0.0, spread, 3)).tolist())
    q = rotvec_to_quat(tuple(rng.normal(0.0, 1.5, 3).tolist()))
    return p, q


def test_ring_wire_distance_is_pybullets_figure(world) -> None:
    rng = np.random.default_rng(7)
    seen = {"contact": 0, "near": 0, "far": 0}
    for _ in range(3000):
        p, q = _random_pose(rng, world.wire, 0.005)
        world.place_ring(p, q)
        ref = world.ring_wire_distance_pybullet()
        got = world.ring_wire_distance()
        assert got == pytest.approx(ref, abs=1e-15)
        assert (got <= 0.0) == (ref <= 0.0)
        seen["contact" if ref <= 0.0 else "near" if ref < world.contact_margin else "far"] += 1
    assert all(n > 50 for n in seen.values()), seen  # every regime was exercised


def test_ring_wire_distance_on_a_straight_wire_by_hand() -> None:
    # a ring centred on a straight wire, its axis along it: every ring capsule's axis is
    # a chord at ring_radius from the wire's axis, so the gap is r - tube - wire radius
    w = World(straight_wire((0.1, 0.0, 0.0), (-0.1, 0.0, 0.0)))
    inf = math.inf
    half = np.array([0.0, 0.7071067811865476, 0.0, 0.7071067811865476])  # x, y, z, w: local z to x
    d = K.ring_wire_distance(
        0.0, 0.0, 0.0, *half.tolist(),
        w._ring_c, w._ring_d, w._ring_h, w._wire_c, w._wire_d, w._wire_h, w._wire_box,
        w.ring_tube + w.wire_radius, inf, inf,
    )  # fmt: skip
    assert d == pytest.approx(w.ring_radius - w.ring_tube - w.wire_radius, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), spread=st.floats(0.0005, 0.02))
def test_ring_wire_distance_kernel_is_its_python_source(world, seed: int, spread: float) -> None:
    p, q = _random_pose(np.random.default_rng(seed), world.wire, spread)
    args = (
        *p, q[1], q[2], q[3], q[0],
        world._ring_c, world._ring_d, world._ring_h,
        world._wire_c, world._wire_d, world._wire_h, world._wire_box,
        world.ring_tube + world.wire_radius, world.contact_margin, world._reach,
    )  # fmt: skip
    assert K.ring_wire_distance(*args) == K.ring_wire_distance.py_func(*args)


def test_compiled_ideal_pose_is_the_python_one_bit_for_bit() -> None:
    wire = default_wire()
    rng = np.random.default_rng(3)
    far = 0
    for _ in range(3000):
        s = rng.uniform(0.0, wire.length)
        p, q = _random_pose(rng, wire, 0.003)
        hint = s + rng.normal(0.0, 0.004)
        a = ideal_pose(wire, p, q, s_hint=hint)
        b = ideal_pose_py(wire, p, q, DEFAULT_RING_RADIUS, hint)
        assert a == b  # every field, exactly
        out = np.zeros(K.IDEAL_OUT)
        status = K.ideal_pose(
            wire._pts_c, wire._tan_c, wire._s_c, *p, *q,
            DEFAULT_RING_RADIUS, hint, DEFAULT_RING_RADIUS + 0.006, out,
        )  # fmt: skip
        far += status == K.IDEAL_FAR
    assert far > 0  # the global search (in Python) was taken too


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31))
def test_ideal_pose_kernel_is_its_python_source(seed: int) -> None:
    wire = default_wire()
    rng = np.random.default_rng(seed)
    p, q = _random_pose(rng, wire, 0.002)
    hint = rng.uniform(0.0, wire.length)
    outs = []
    for fn in (K.ideal_pose, K.ideal_pose.py_func):
        out = np.zeros(K.IDEAL_OUT)
        status = fn(
            wire._pts_c, wire._tan_c, wire._s_c, *p, *q,
            DEFAULT_RING_RADIUS, hint, DEFAULT_RING_RADIUS + 0.006, out,
        )  # fmt: skip
        outs.append((int(status), out.tobytes()))
    assert outs[0] == outs[1]


def test_ideal_pose_refuses_a_zero_quaternion_as_before() -> None:
    wire = default_wire()
    with pytest.raises(ValueError, match="quaternion"):
        ideal_pose(wire, wire.point_tuple(0.05), (0.0, 0.0, 0.0, 0.0), s_hint=0.05)


def _view_parts():
    from levels.ring_wire.view import RingWireView

    return RingWireView()._parts


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    yaw=st.floats(-0.6, 0.6),
    pitch=st.floats(-0.3, 0.9),
    hidden=st.integers(0, 5),
)
def test_projected_parts_match_the_numpy_pipeline(seed, yaw, pitch, hidden):
    """The compiled pass of the view's moving parts against render3d's numpy version: the
    same faces in the same order, the same colours, depths to 1e-15 m; a corner may land
    on the other whole pixel only where numpy's matmul adds the products in another order
    and the point sits on a pixel's half (never more than 1 px)."""
    from levels.ring_wire.render3d import Camera

    rng = np.random.default_rng(seed)
    parts = _view_parts()
    poses = []
    for k in range(parts.n_parts):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        w, x, y, z = q
        rot = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )
        poses.append(None if k == hidden else (rot, rng.uniform(-0.05, 0.05, 3)))
    colours = rng.uniform(0.0, 255.0, (parts.n_parts, 3))
    cam = Camera(yaw=yaw, pitch=pitch)
    p_c, c_c, d_c = parts.shade_and_sort(poses, colours, cam)
    p_n, c_n, d_n = parts.shade_and_sort_numpy(poses, colours, cam)
    assert len(p_c) == len(p_n) > 0
    assert c_c == c_n
    assert np.allclose(d_c, d_n, rtol=0, atol=1e-15)
    assert np.abs(np.array(p_c) - np.array(p_n)).max() <= 1
