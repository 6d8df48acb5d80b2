"""Ring-wire rules: grasp, carry, hand-over, release; metrics and performance (eq. 1.5)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from adaptation.performance import repetition_performance
from adaptation.state import AdaptState
from levels.base import NO_INPUT
from levels.ring_wire.config import RingWireConfig
from levels.ring_wire.device import N_DOF, N_TOOL_DOF, RingWireDevice
from levels.ring_wire.geometry import (
    align_quat,
    quat_axes,
    quat_conj,
    quat_mul,
    quat_rotate,
)
from levels.ring_wire.model import RingWireLevel

DT = 1.0 / 480.0
NO_ASSIST = AdaptState(assistance=(0.0,))


class Rig:
    """Level + simulated tools placed by hand (no hand model) for exact set-ups; the level
    moves the ring from the tool poses it reads."""

    def __init__(self, config: RingWireConfig | None = None) -> None:
        self.config = config or RingWireConfig()
        self.dev = RingWireDevice()
        self.dev.open()
        self.level = RingWireLevel(self.config)
        self.level.reset(seed=1)
        self.grip = [0.0, 0.0]
        self.events: list = []
        self.outcomes: list[float] = []

    def tick(self, n: int = 1, adapt: AdaptState = NO_ASSIST) -> None:
        for _ in range(n):
            e = np.zeros(N_DOF)
            e[N_TOOL_DOF - 1], e[2 * N_TOOL_DOF - 1] = self.grip
            for tool in self.dev.tools:  # held in place: no hand force, no motion
                tool.v = tool.w = (0.0, 0.0, 0.0)
            self.dev.drive(e)
            self.dev.advance(DT)
            r = self.level.step(self.dev.read(), NO_INPUT, adapt, DT)
            self.events += [ev.kind for ev in r.events]
            if r.perf.trial_outcome is not None:
                self.outcomes.append(r.perf.trial_outcome)

    def jaw_on_ring(self, k: int) -> None:
        rp = self.level.ring.ring_p  # the ring as the level moves it
        if k == 0:
            self.dev.tools[0].p = (rp[0], rp[1] - 0.006, rp[2])
        else:  # opposite the right jaw across the ring
            rj = self.dev.tools[0].p
            self.dev.tools[1].p = tuple(2 * rp[i] - rj[i] for i in range(3))

    def ring_to(self, s: float, offset: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """Move the carrying tool so that the ring sits at arc length s (+ offset, m)."""
        ring = self.level.ring
        k = ring.carrier
        p_off, q_off = ring.offsets[k]
        wire = ring.wire
        axis = quat_axes(ring.ring_q)[2]
        t = wire.tangent_tuple(s)
        if sum(a * b for a, b in zip(axis, t, strict=True)) < 0:
            t = tuple(-v for v in t)
        q_ring = quat_mul(align_quat(axis, t), ring.ring_q)
        c = wire.point_tuple(s)
        p_ring = tuple(c[i] + offset[i] for i in range(3))
        q_tool = quat_mul(q_ring, quat_conj(q_off))
        r = quat_rotate(q_tool, p_off)
        self.dev.tools[k].q = q_tool
        self.dev.tools[k].p = tuple(p_ring[i] - r[i] for i in range(3))


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.dev.close()
    r.level.close()


def _grasp_right_and_start(rig: Rig) -> None:
    rig.tick()
    assert rig.level.phase == "approach" and not rig.level.recording
    rig.jaw_on_ring(0)
    rig.grip = [1.0, 0.0]
    rig.tick(100)
    assert rig.level.carrier == 0 and rig.level.phase == "approach"
    rig.ring_to(rig.level.s_start + 0.001)
    rig.tick()
    assert rig.level.phase == "carry_right" and rig.level.recording
    assert "recording_start" in rig.events


def test_grasp_carry_hand_over_release_and_next_repetition(rig: Rig) -> None:
    lv = rig.level
    _grasp_right_and_start(rig)
    rig.ring_to(lv.s_middle)
    rig.tick()
    assert lv.phase == "carry_right"
    rig.jaw_on_ring(1)
    rig.grip = [1.0, 1.0]
    rig.tick(100)
    assert lv.phase == "handover" and lv.held == [True, True]
    rig.grip = [0.0, 1.0]
    rig.tick(100)
    assert lv.phase == "carry_left" and lv.carrier == 1
    ticks_before = len(rig.outcomes)
    rig.ring_to(lv.s_end + 0.001)
    rig.tick()
    assert len(rig.outcomes) == ticks_before + 1
    assert lv.phase == "return" and "trial_end" in rig.events
    # released at the left end: the ring is re-threaded at the start, the next repetition begins
    rig.grip = [0.0, 0.0]
    rig.tick(int(2.0 / DT))
    assert lv.phase == "approach" and lv.rep_index == 1
    assert rig.events.count("trial_start") == 2


def test_perfect_repetition_scores_one_and_times_from_start_marker(rig: Rig) -> None:
    lv = rig.level
    _grasp_right_and_start(rig)
    t0 = lv.t
    rig.ring_to(lv.s_middle)
    rig.tick(200)
    rig.jaw_on_ring(1)
    rig.grip = [1.0, 1.0]
    rig.tick(100)
    rig.grip = [0.0, 1.0]
    rig.tick(100)
    rig.ring_to(lv.s_end + 0.001)
    rig.tick()
    res = lv.results[0]
    # from the tick the held ring crossed the start marker to the one it reached the end
    assert res["completion_time_s"] == pytest.approx(lv.t - t0, abs=1e-9)
    assert res["completion_time_s"] == pytest.approx(401 * DT, abs=1e-9)
    assert res["translation_rmse_mm"] < 0.05 and res["rotation_rmse_deg"] < 0.5
    assert res["performance"] == pytest.approx(1.0)
    assert rig.outcomes == [res["performance"]]


def test_errors_are_measured_on_the_held_ring(rig: Rig) -> None:
    lv = rig.level
    _grasp_right_and_start(rig)
    rep = lv._rep
    n_start, sum_start = rep.n, rep.sum_t2
    s = 0.015  # on the first straight piece (tangent −x), clear of the bend at 25 mm
    rig.ring_to(s, offset=(0.0, 0.002, 0.0))  # 2 mm above the centre line
    rig.tick(200)
    rig.ring_to(s, offset=(0.0, 0.0, -0.003))  # then 3 mm away from the subject
    rig.tick(100)
    assert rep.n - n_start == 300
    # Σ e² = 200 · (2 mm)² + 100 · (3 mm)², max 3 mm, no rotation error
    assert rep.sum_t2 - sum_start == pytest.approx(200 * 4.0 + 100 * 9.0, rel=1e-6)
    assert rep.max_t == pytest.approx(3.0, rel=1e-6)
    assert rep.sum_r2 == pytest.approx(0.0, abs=1e-6)
    assert lv.trans_err_mm == pytest.approx(3.0, rel=1e-6)


def test_contact_onsets_are_counted_once_each(rig: Rig) -> None:
    lv = rig.level
    _grasp_right_and_start(rig)
    s = 0.015
    for _ in range(2):
        rig.ring_to(s, offset=(0.0, -0.0048, 0.0))  # the ring's top touches the wire
        rig.tick(20)
        assert lv.contact
        rig.ring_to(s)
        rig.tick(20)
        assert not lv.contact
    assert lv._rep.contacts == 2
    assert lv._rep.contact_s == pytest.approx(40 * DT)
    assert rig.events.count("collision") == 2


def test_assistance_pulls_the_carrying_tool_towards_the_ideal(rig: Rig) -> None:
    lv = rig.level
    _grasp_right_and_start(rig)
    rig.ring_to(0.015, offset=(0.0, 0.002, 0.0))
    rig.tick(480, adapt=AdaptState(assistance=(1.0,)))  # 2 s: the filter has caught up
    f = lv.device_command().force
    # 2 mm above the ideal: K_T · 2 mm = 2 N downwards on the right tool, nothing on the left
    assert f[1] == pytest.approx(-2.0, abs=0.05)
    assert np.all(f[N_TOOL_DOF:] == 0.0)
    rig.tick(1, adapt=AdaptState(assistance=(0.5,)))
    assert lv.device_command().force[1] == pytest.approx(-1.0, abs=0.03)


def test_break_after_repetition_and_session_end() -> None:
    cfg = dataclasses.replace(RingWireConfig(), repetitions=2, break_after=1, break_s=1.0)
    rig = Rig(cfg)
    lv = rig.level
    try:
        for rep in range(2):
            _grasp_right_and_start(rig)
            rig.ring_to(lv.s_middle)
            rig.tick()
            rig.jaw_on_ring(1)
            rig.grip = [1.0, 1.0]
            rig.tick(100)
            rig.grip = [0.0, 1.0]
            rig.tick(100)
            rig.ring_to(lv.s_end + 0.001)
            rig.tick()
            if rep == 0:
                rig.grip = [0.0, 0.0]
                for _ in range(int(3.0 / DT)):  # released: wait for the re-threaded ring
                    rig.tick()
                    if lv.phase != "return":
                        break
                assert lv.phase == "break" and lv.snapshot()["break_left_s"] > 0.99
                rig.tick(int(1.0 / DT))
                assert lv.phase == "approach"
                # the tools go back to their start: move the left one out of the way
                rig.dev.tools[1].p = (-0.115, 0.025, 0.0)
        assert lv.phase == "done" and "protocol_end" in rig.events
        m = lv.metrics()
        assert m["repetitions"] == 2 and len(m["performance"]) == 2
        for key in ("completion_time_s", "translation_rmse_mm", "translation_max_mm"):
            assert len(m[key]) == 2
    finally:
        rig.dev.close()
        rig.level.close()


def test_performance_uses_table_ii_corrected() -> None:
    lv = RingWireLevel(RingWireConfig())
    b = lv.bounds
    assert b.rotation_rmse == (20.0, 57.0)
    # midway on each measure: each normalised part is 0.5
    mid = repetition_performance(1.7, 38.5, 87.5, b)
    assert mid == pytest.approx(0.5)


def test_invalid_sample_gives_zero_wrench(rig: Rig) -> None:
    _grasp_right_and_start(rig)
    r = rig.level.step(None, NO_INPUT, AdaptState(assistance=(1.0,)), DT)
    assert not r.perf.valid
    assert np.all(rig.level.device_command().force == 0.0)


def test_a_tool_out_of_the_workspace_is_a_bad_reading(rig: Rig) -> None:
    _grasp_right_and_start(rig)
    rig.dev.tools[1].p = (0.0, 0.5, 0.0)  # 0.5 m up: beyond the 0.3 m workspace
    rig.tick(adapt=AdaptState(assistance=(1.0,)))
    assert "invalid_pose" in rig.events
    assert rig.level.snapshot()["message"].startswith("left tool is out of the workspace")
    assert np.all(rig.level.device_command().force == 0.0)
    rig.dev.tools[1].p = (-0.115, 0.025, 0.0)
    rig.tick()
    assert "valid_pose" in rig.events and rig.level.snapshot()["message"] is None
