"""The level's world: pybullet contact at known distances; grasp, carry, hand-over, resets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from levels.ring_wire.geometry import IDENTITY, default_wire, frame_along, quat_axes, straight_wire
from levels.ring_wire.ring import GRASP_CLOSED, GRASP_OPEN, RingPhysics
from levels.ring_wire.world import RING_SEGMENTS, World, capsule_chain

DT = 1.0 / 480.0


@pytest.fixture
def straight_world():
    w = World(straight_wire((0.1, 0.0, 0.0), (-0.1, 0.0, 0.0)))
    w.open()
    yield w
    w.close()


def _offset_ring(world: World, d: float) -> None:
    """Ring at x = 0, axis along the wire, centre moved by d (m) towards a segment's middle."""
    q = frame_along((-1.0, 0.0, 0.0))
    ex, ey, _ = quat_axes(q)
    phi = 2.0 * math.pi * 2.5 / RING_SEGMENTS  # the middle of segment 2
    u = [math.cos(phi) * ex[k] + math.sin(phi) * ey[k] for k in range(3)]
    world.place_ring(tuple(-d * u[k] for k in range(3)), q)


@pytest.mark.parametrize(
    ("offset_mm", "expected_mm"),
    [(0.0, 4.0), (1.0, 3.0), (3.0, 1.0), (4.5, -0.5)],
)
def test_ring_wire_distance_at_known_offsets(straight_world, offset_mm, expected_mm) -> None:
    # free play: ring radius 6 mm − tube 1 mm − wire 1 mm = 4 mm at a segment's middle
    _offset_ring(straight_world, offset_mm / 1000.0)
    d = straight_world.ring_wire_distance()
    assert d * 1000.0 == pytest.approx(expected_mm, abs=0.02)
    assert (d <= 0.0) == (expected_mm < 0.0)  # contact detected, and its absence


def test_far_ring_reports_the_margin(straight_world) -> None:
    straight_world.place_ring((0.0, 0.05, 0.0), frame_along((-1.0, 0.0, 0.0)))
    assert straight_world.ring_wire_distance() == straight_world.contact_margin


def test_wire_capsules_are_per_link_and_follow_the_wire() -> None:
    wire = default_wire()
    chain = capsule_chain(wire)
    assert len(chain) > 16  # more than one compound shape could hold
    for a, b in chain:  # every capsule's ends lie on the centre line
        assert wire.distance(a) < 1e-7 and wire.distance(b) < 1e-7
        mid = (np.array(a) + np.array(b)) / 2
        assert wire.distance(mid) < 2.5e-4  # chord error of a 4 mm step on a 15 mm bend
    world = World(wire)
    world.open()
    try:
        import pybullet as pb

        children = [
            len(pb.getCollisionShapeData(b, -1, physicsClientId=world._cid)) for b in world.wire_ids
        ]
        assert max(children) <= 16 and sum(children) == len(chain)  # none silently dropped
    finally:
        world.close()


def test_a_world_frees_its_pybullet_client_when_closed_or_collected() -> None:
    import gc

    import pybullet as pb

    world = World(default_wire())
    world.open()
    cid = world._cid
    assert pb.isConnected(physicsClientId=cid)
    world.close()
    world.close()  # twice is harmless
    assert not pb.isConnected(physicsClientId=cid)
    # a level's world is never closed by the session: dropping it must free the client
    world = World(default_wire())
    world.open()
    cid = world._cid
    del world
    gc.collect()
    assert not pb.isConnected(physicsClientId=cid)


class Tools:
    """Both tools' state as a device would report it, moved by hand (right then left)."""

    def __init__(self) -> None:
        self.p = [(0.115, 0.025, 0.0), (-0.115, 0.025, 0.0)]
        self.q = [IDENTITY, IDENTITY]
        self.v = [(0.0, 0.0, 0.0)] * 2
        self.w = [(0.0, 0.0, 0.0)] * 2
        self.g = [0.0, 0.0]


@pytest.fixture
def rig():
    ring = RingPhysics(default_wire())
    tools = Tools()
    ring.start(tools.p, tools.q)
    yield ring, tools
    ring.close()


def _run(ring: RingPhysics, tools: Tools, seconds: float) -> None:
    for _ in range(max(1, round(seconds / DT))):
        ring.update(tools.p, tools.q, tools.v, tools.w, tools.g, DT)


def _put_jaw_on_ring(ring: RingPhysics, tools: Tools, i: int) -> None:
    # the ring's bottom rim: the ring's centre minus its radius along world −y
    rp = ring.ring_p
    tools.p[i] = (rp[0], rp[1] - ring.world.ring_radius, rp[2])


def test_the_ring_starts_hanging_on_the_wire_without_pybullet_before_start() -> None:
    ring = RingPhysics(default_wire())
    assert not ring.is_open  # construction opens nothing
    tools = Tools()
    ring.start(tools.p, tools.q)
    try:
        c = ring.wire.point_tuple(ring.start_s)
        # hanging: the centre 4 mm (the free play) below the wire, the top of the hole on it
        assert ring.ring_p == pytest.approx((c[0], c[1] - 0.004, c[2]), abs=1e-12)
        assert ring.distance == pytest.approx(0.0, abs=2e-4)
        assert ring.holding == [False, False] and ring.carrier == -1
    finally:
        ring.close()


def test_grasp_carry_hand_over_and_release(rig) -> None:
    ring, tools = rig
    _put_jaw_on_ring(ring, tools, 0)
    tools.g[0] = 1.0
    _run(ring, tools, DT)
    assert ring.holding == [True, False] and ring.carrier == 0
    # the ring moves rigidly with the tool: 10 mm along −x, then a quarter turn about z
    before = ring.ring_p
    tools.p[0] = (tools.p[0][0] - 0.01, tools.p[0][1], tools.p[0][2])
    _run(ring, tools, DT)
    assert ring.ring_p == pytest.approx((before[0] - 0.01, before[1], before[2]), abs=1e-12)
    jaw = tools.p[0]
    centre = ring.ring_p
    tools.q[0] = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))
    _run(ring, tools, DT)
    # the centre was 6 mm above the jaw (+y); a quarter turn about z puts it 6 mm along −x
    assert ring.ring_p == pytest.approx((jaw[0] - 0.006, jaw[1], jaw[2]), abs=1e-12)
    assert centre[1] - jaw[1] == pytest.approx(0.006, abs=1e-12)
    # the left jaw takes it too (opposite the right jaw), then the right lets go
    tools.p[1] = tuple(2.0 * ring.ring_p[k] - tools.p[0][k] for k in range(3))
    tools.g[1] = 1.0
    _run(ring, tools, DT)
    assert ring.holding == [True, True] and ring.carrier == 0
    tools.g[0] = GRASP_OPEN - 0.01
    _run(ring, tools, DT)
    assert ring.holding == [False, True] and ring.carrier == 1
    held = ring.ring_p
    tools.p[1] = (tools.p[1][0], tools.p[1][1] + 0.002, tools.p[1][2])
    _run(ring, tools, DT)  # the left tool carries it now
    assert ring.ring_p == pytest.approx((held[0], held[1] + 0.002, held[2]), abs=1e-12)
    tools.g[1] = 0.0
    _run(ring, tools, DT)
    assert ring.holding == [False, False] and ring.carrier == -1


def test_the_grasp_has_hysteresis_between_open_and_closed(rig) -> None:
    ring, tools = rig
    _put_jaw_on_ring(ring, tools, 0)
    tools.g[0] = GRASP_CLOSED - 0.01
    _run(ring, tools, 0.1)
    assert not ring.holding[0]  # not closed far enough
    tools.g[0] = GRASP_CLOSED
    _run(ring, tools, DT)
    assert ring.holding[0]
    tools.g[0] = GRASP_OPEN  # opening a little keeps the hold
    _run(ring, tools, 0.1)
    assert ring.holding[0]


def test_jaws_closed_on_nothing_do_not_pick_the_ring_up_later(rig) -> None:
    ring, tools = rig
    tools.g[0] = 1.0  # the right jaw closes in the air
    _run(ring, tools, 0.1)
    assert ring.holding == [False, False]
    _put_jaw_on_ring(ring, tools, 0)
    _run(ring, tools, 0.1)
    assert ring.holding == [False, False]  # must open and close again
    tools.g[0] = 0.0
    _run(ring, tools, DT)
    tools.g[0] = 1.0
    _run(ring, tools, DT)
    assert ring.holding == [True, False]


def test_a_dropped_ring_falls_and_is_put_back_at_the_start(rig) -> None:
    ring, tools = rig
    start = ring.ring_p
    _put_jaw_on_ring(ring, tools, 0)
    tools.g[0] = 1.0
    _run(ring, tools, DT)
    # carry it off the wire's right end (x > 0.1 m), then let go
    tools.p[0] = (tools.p[0][0] + 0.12, tools.p[0][1], tools.p[0][2])
    _run(ring, tools, DT)
    assert ring.distance == ring.world.contact_margin
    tools.g[0] = 0.0
    _run(ring, tools, 0.3)
    assert ring.carrier == -1 and ring.ring_p[1] < start[1] - 0.05  # it fell (g t²/2 = 0.44 m)
    assert ring.ring_resets == 0
    _run(ring, tools, 1.0)
    assert ring.ring_resets == 1  # 1 s after it left the wire
    assert ring.ring_p == pytest.approx(start, abs=1e-3)  # back (and settling on the wire)


def test_free_ring_rests_on_the_wire(rig) -> None:
    ring, tools = rig
    start = ring.ring_p
    _run(ring, tools, 1.0)
    assert ring.ring_p == pytest.approx(start, abs=3e-4)
    assert ring.distance < 2e-4  # hanging on the wire
    assert ring.ring_resets == 0


def test_a_ring_let_go_at_the_left_end_is_rethreaded(rig) -> None:
    ring, tools = rig
    wire = ring.wire
    _put_jaw_on_ring(ring, tools, 0)
    tools.g[0] = 1.0
    _run(ring, tools, DT)
    # carry it (by hand, straight) to the wire's last straight piece and let go there
    s = wire.length - 0.01
    c = wire.point_tuple(s)
    d = tuple(c[k] - ring.ring_p[k] for k in range(3))
    tools.p[0] = tuple(tools.p[0][k] + d[k] for k in range(3))
    tools.q[0] = IDENTITY
    _run(ring, tools, DT)
    assert ring.ring_p == pytest.approx(c, abs=1e-12)
    tools.g[0] = 0.0
    _run(ring, tools, 0.5)
    assert ring.ring_resets == 0  # resting on the end zone, not yet re-threaded
    _run(ring, tools, 1.5)
    assert ring.ring_resets == 1 and ring.ring_p[0] > 0.08  # back at the right end


def test_held_ring_distance_is_a_lower_bound_and_contact_is_exact(rig) -> None:
    ring, tools = rig
    _put_jaw_on_ring(ring, tools, 0)
    tools.g[0] = 1.0
    _run(ring, tools, DT)
    assert ring.holding[0]
    rng = np.random.default_rng(5)
    contacts = 0
    for _ in range(600):
        step = rng.normal(scale=0.0004, size=3)  # a jittery hand, up to a few mm away
        tools.p[0] = tuple(float(v) for v in np.array(tools.p[0]) + step)
        _run(ring, tools, DT)
        true = ring.world.ring_wire_distance()
        assert ring.distance <= true + 1e-9
        assert ring.contact == (true <= 0.0)
        contacts += true <= 0.0
    assert contacts > 0  # the walk did reach the wire
