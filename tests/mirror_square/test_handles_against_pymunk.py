"""The compiled handle step against pymunk moving two free bodies, as the device did
before it was compiled: pymunk is the independent oracle of ``handles_advance``.

Away from the workspace edges the two must agree to the last bit (the kernel
repeats pymunk's free-body arithmetic); pymunk's contact with the end stops is
the one documented difference (docs/mirror-square.md, "Until the handles were
compiled") and is kept out of the drawn states.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from levels.mirror_square import kernels as K

MASS = 1.0  # kg, the device's default handle mass
WORKSPACE = 0.25  # m
DT = 1.0 / 240.0


def _pymunk_step(state: np.ndarray, decay: np.ndarray, gain: np.ndarray, force: np.ndarray):
    """One step as the pymunk device took it: the exact velocity update set on each
    free body, then ``Space.step`` moves them (no walls: the states stay inside)."""
    space = pymunk.Space()
    space.gravity = (0.0, 0.0)
    bodies = []
    for h in range(2):
        body = pymunk.Body(MASS, math.inf)
        body.position = (state[2 * h], state[2 * h + 1])
        space.add(body)  # no shape: the handles never touch each other
        i = 2 * h
        vx = state[4 + i] * decay[i] + force[i] * gain[i]
        vy = state[5 + i] * decay[i + 1] + force[i + 1] * gain[i + 1]
        body.velocity = (vx, vy)
        bodies.append(body)
    space.step(DT)
    (hx, hy), (ix, iy) = bodies[0].position, bodies[1].position
    (hvx, hvy), (ivx, ivy) = bodies[0].velocity, bodies[1].velocity
    return np.array([hx, hy, ix, iy, hvx, hvy, ivx, ivy])


positions = st.floats(-0.15, 0.15, allow_nan=False)
velocities = st.floats(-0.5, 0.5, allow_nan=False)
forces = st.floats(-20.0, 20.0, allow_nan=False)
dampings = st.floats(0.001, 0.015)  # N·s/mm, the device's range


@settings(max_examples=300)
@given(
    p=st.lists(positions, min_size=4, max_size=4),
    v=st.lists(velocities, min_size=4, max_size=4),
    f=st.lists(forces, min_size=4, max_size=4),
    k=st.lists(dampings, min_size=4, max_size=4),
)
def test_a_step_inside_the_workspace_is_pymunks_to_the_bit(p, v, f, k) -> None:
    k_si = np.array(k) * 1000.0  # N·s/m
    decay = np.exp(-k_si * DT / MASS)
    gain = (1.0 - decay) / k_si
    force = np.array(f)
    state = np.array(p + v, dtype=np.float64)
    expected = _pymunk_step(state, decay, gain, force)
    got = state.copy()
    K.handles_advance(decay, gain, force, got, WORKSPACE, DT)
    assert got.tobytes() == expected.tobytes()


def test_a_held_force_follows_the_exact_first_order_response() -> None:
    # M v̇ + K v = F from rest: v(t) = F/K·(1 − e^{−K t/M}); 3 N against 5 N·s/m
    # (0.005 N·s/mm) over 1 s: 0.6·(1 − e^{−5}) = 0.595957 m/s, exact in every step
    k_si = np.full(4, 5.0)
    decay = np.exp(-k_si * DT / MASS)
    gain = (1.0 - decay) / k_si
    force = np.array([3.0, 0.0, -3.0, 0.0])
    state = np.zeros(8)
    for _ in range(240):
        state[:4] = 0.0  # stay far from the edges
        K.handles_advance(decay, gain, force, state, WORKSPACE, DT)
    expected = 0.6 * (1.0 - math.exp(-5.0))
    assert state[4] == pytest.approx(expected, rel=1e-12)
    assert state[6] == pytest.approx(-expected, rel=1e-12)
    assert state[5] == 0.0 and state[7] == 0.0
