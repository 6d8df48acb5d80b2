"""Ring-wire from a device that only streams two tool poses: the level moves the ring itself.

``SpringTools`` is what a two-tool robot (or the stand-in robot) is to the game:
not the level's simulated device and not driven by the session, it streams
its tools' poses at the control rate, each tool on a spring-damper to the
scripted path (levels/ring_wire/path.py), and applies the wrench it is sent.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from devices.base import Command, Drivable, Sample
from devices.clock import ManualClock
from devices.safety import SafetyLimits
from game.runtime.build import make_engine
from game.runtime.options import SessionOptions
from game.runtime.session import Session
from levels import base as levels_base
from levels.ring_wire.device import N_DOF, N_TOOL_DOF, RingWireDevice
from levels.ring_wire.geometry import rotvec_to_quat
from levels.ring_wire.hand import HandModel
from levels.ring_wire.path import ToolPath, demonstration

HZ = 480
DT = 1.0 / HZ


class SpringTools:
    """Two tools on springs to a scripted path, streaming at ``HZ`` (module docstring).

    Each ``read()`` is one period of the device's own loop: the springs pull
    each tool towards the path's pose at the device's time, the wrench last
    commanded acts too, and the tools move by one step.
    """

    name = "spring-tools"

    def __init__(self, path: ToolPath) -> None:
        self._tools = RingWireDevice()  # the same two tool bodies, limits and jaws
        self.profile = self._tools.profile
        self.path = path
        self.springs = HandModel()  # 1000 N/m, 0.3 N·m/rad at the tool
        self.commands = 0
        self.max_wrench = 0.0

    def open(self) -> None:
        self._tools.open()

    def close(self) -> None:
        self._tools.close()

    @property
    def status(self):
        return self._tools.status

    def read(self) -> Sample | None:
        tools = self._tools
        target = self.path.targets(tools.time)
        effort = np.zeros(N_DOF)
        for k, tool in enumerate(tools.tools):
            o = k * N_TOOL_DOF
            hand_p = 2.0 * target[o : o + 3]  # the spring's far end (the hand model scales by 2)
            hand_q = rotvec_to_quat(target[o + 3 : o + 6].tolist())
            effort[o : o + 6] = self.springs.effort(hand_p, hand_q, tool.p, tool.q, tool.v, tool.w)
            effort[o + 6] = target[o + 6]
        tools.drive(effort)
        tools.advance(DT)
        return tools.read()

    def command(self, cmd: Command) -> None:
        self.commands += 1
        if cmd.force is not None:
            self.max_wrench = max(self.max_wrench, float(np.abs(cmd.force).max()))
        self._tools.command(cmd)


def _session(device: SpringTools, seconds: float, **overrides: str) -> Session:
    spec = levels_base.get("ring-wire")
    config = dataclasses.replace(
        spec.default_config(),
        **{k: type(getattr(spec.default_config(), k))(v) for k, v in overrides.items()},
    )
    clock = ManualClock()
    engine, challenge, settings = make_engine(spec, config, "training", np.random.default_rng(1))
    safety = SafetyLimits(device, clock)
    safety.open()
    options = SessionOptions(game=spec.name, seed=1, seconds=seconds, record=False)
    return Session(
        spec, config, safety, engine, options=options, seed=1, clock=clock,
        challenge=challenge, challenge_settings=settings,
    )  # fmt: skip


@pytest.fixture(scope="module")
def path() -> ToolPath:
    return demonstration()


def test_the_scripted_path_carries_a_ring_along_the_wire(path: ToolPath) -> None:
    assert path.poses.shape == (len(path.times), 2, 8)
    # it starts and ends at rest with open jaws, so it repeats without a jump
    assert np.allclose(path.poses[0], path.poses[-1])
    assert path.poses[0, :, 7].tolist() == [0.0, 0.0]
    # unit quaternions, continuous in sign from sample to sample
    q = path.poses[:, :, 3:7]
    assert np.allclose(np.linalg.norm(q, axis=2), 1.0)
    assert (np.einsum("nki,nki->nk", q[1:], q[:-1]) > 0.99).all()
    # both tools close once and open once per repetition; the right first
    closes = [np.flatnonzero(np.diff(path.poses[:, k, 7]) > 0) for k in range(2)]
    assert [len(c) for c in closes] == [1, 1] and closes[0][0] < closes[1][0]
    # in the device layout, the right tool's rest pose at t = 0 (and again a period later)
    rest = [0.115, 0.025, 0.0, 0.0, 0.0, 0.0, 0.0]
    assert path.targets(0.0)[:7].tolist() == pytest.approx(rest)
    assert path.targets(path.period_s)[:7].tolist() == pytest.approx(rest)


def test_csv_round_trip(tmp_path, path: ToolPath) -> None:
    f = tmp_path / "path.csv"
    path.write_csv(f)
    back = ToolPath.read_csv(f)
    assert back.times == pytest.approx(path.times, abs=1e-9)
    assert back.poses == pytest.approx(path.poses, abs=1e-8)
    f.write_text("t,x\n0,1\n")
    with pytest.raises(ValueError, match="columns"):
        ToolPath.read_csv(f)


def test_a_pose_streaming_device_plays_a_whole_repetition(path: ToolPath) -> None:
    device = SpringTools(path)
    assert not isinstance(device, Drivable)  # the session cannot step it: it runs itself
    session = _session(
        device, seconds=path.period_s + 5.0,
        repetitions="2", break_after="0", unassisted_first="0",
    )  # fmt: skip
    level = session.level
    ideal_s = []
    carriers = set()
    while not session.done:
        result = session.tick()
        if result is not None and level.ideal is not None:
            ideal_s.append(level.ideal.s)
        carriers.add(level.carrier)
    summary = session.finish()
    m = summary["metrics"]
    # the ring went along the whole wire, from the right tool to the left by a hand-over
    assert carriers == {-1, 0, 1}
    assert min(ideal_s) < level.s_start and max(ideal_s) > level.s_end
    assert m["repetitions"] >= 1 and m["timed_out"][0] is False
    # one repetition took the path's carrying time: 0.30 m of wire between the markers
    # at 10 mm/s, plus the hand-over (the left jaw's approach and two holds)
    assert 30.0 < m["completion_time_s"][0] < 40.0
    # a steady pair of hands on springs: errors well inside Table II's worst values
    assert m["translation_rmse_mm"][0] < 2.4 and m["rotation_rmse_deg"][0] < 20.0
    # the device got the assistance wrench (α = 1 from the first repetition) and felt it
    assert device.commands > 0 and device.max_wrench > 0.1
    assert m["assistance"][0] == 1.0
    assert m["ring_resets"] >= 1  # re-threaded after the repetition


def test_the_ring_stays_put_while_the_tool_readings_are_bad(path: ToolPath) -> None:
    device = SpringTools(path)
    session = _session(device, seconds=20.0)
    session.run(8.0)  # the right tool holds the ring and carries it
    level = session.level
    assert level.carrier == 0
    ring_before = level.ring_p
    tool = device._tools.tools[0]
    tool.p = (tool.p[0], 0.4, tool.p[2])  # 0.4 m up: out of the workspace
    kinds = [ev.kind for ev in session.tick().events]
    assert "invalid_pose" in kinds and level.ring_p == ring_before
    assert np.all(level.device_command().force == 0.0)
    assert math.isfinite(level.distance)
    session.finish()
