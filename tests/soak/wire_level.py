"""A test-only game for the wire measurements: it asks for force every tick.

``wire-probe-<hz>`` (registered with ``test_only=True``) has a 2-DOF
simulated device whose profile is the one the UDP device takes over, and a
level that, on every tick with a valid sample, commands a constant force
(``FORCE`` N) and stiffness (``STIFFNESS`` N/m) and nothing otherwise. So
every command of the session carries force unless the safety chain replaced
it: any force that reaches the robot more than 3 control periods after its
last sample is the chain's doing, never the level's choice.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from adaptation.engine import Performance
from adaptation.state import AdaptState, ChannelSpec, ChannelSpecs
from devices.base import Command, DeviceProfile, DeviceStatus, Sample
from levels.base import InputState, Level, LevelSpec, StepResult, register, registered

N_DOF = 2
FORCE = 1.0
STIFFNESS = 20.0
PROFILE = DeviceProfile(
    n_dof=N_DOF,
    max_force=5.0,
    max_force_rate=1e5,  # no rate ramp: force is back at once when samples are
    damping_range=(0.0, 2.0),
    safe_damping=0.5,
    max_stiffness=100.0,
    stale_after_s=0.1,
    resume_ramp_s=0.05,
)


def _vec(value: float) -> np.ndarray:
    arr = np.full(N_DOF, value)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True)
class WireConfig:
    """No parameters: the probe always asks for the same force."""


class WireDevice:
    """The simulated device (never used on the wire: the session plays ``--device udp``)."""

    name = "wire-sim"
    profile = PROFILE

    def __init__(self, config: WireConfig) -> None:
        self._status = DeviceStatus.CLOSED
        self.t = 0.0

    @property
    def status(self) -> DeviceStatus:
        return self._status

    def open(self) -> None:
        self._status = DeviceStatus.OK

    def close(self) -> None:
        self._status = DeviceStatus.CLOSED

    def drive(self, effort: np.ndarray) -> None:
        pass

    def advance(self, dt: float) -> None:
        self.t += dt

    def read(self) -> Sample | None:
        z = _vec(0.0)
        return Sample(self.t, z, z, z) if self.t > 0 else None

    def command(self, cmd: Command) -> None:
        pass


class WireLevel(Level):
    """Force and stiffness every tick with a valid sample; the safe command otherwise."""

    def __init__(self, config: WireConfig, protocol: str = "training") -> None:
        self.reset(0)

    def reset(self, seed: int | None = None) -> None:
        self.t = 0.0
        self.ticks = 0
        self.valid = 0
        self.cmd = Command.safe()
        self._push = Command(force=_vec(FORCE), stiffness=_vec(STIFFNESS))

    def step(
        self, sample: Sample | None, inputs: InputState, adapt: AdaptState, dt: float
    ) -> StepResult:
        self.t += dt
        self.ticks += 1
        if sample is None or not sample.valid:
            self.cmd = Command.safe()
            return StepResult(Performance(valid=False))
        self.valid += 1
        self.cmd = self._push
        return StepResult(Performance(error=(0.0,)))

    def device_command(self) -> Command:
        return self.cmd

    def human_effort(self, inputs: InputState, player: np.ndarray | None) -> np.ndarray:
        return _vec(0.0)

    def observation(self) -> Mapping[str, Any]:
        return {"t": self.t}

    def snapshot(self) -> dict[str, Any]:
        return {"t": self.t}

    def metrics(self) -> dict[str, Any]:
        return {"ticks": self.ticks, "valid_ticks": self.valid}

    @property
    def score(self) -> float:
        return 0.0


class _View:
    def __init__(self, config: WireConfig) -> None:
        pass

    def draw(self, surface: Any, snapshot: Mapping[str, Any], alpha: float) -> None:
        surface.fill((0, 0, 0))


def _channels(config: WireConfig) -> ChannelSpecs:
    return ChannelSpecs(difficulty=ChannelSpec(("level",), (0.0,), (1.0,), (0.5,)))


def _laws(config: WireConfig, protocol: str, rng: np.random.Generator) -> dict[str, Any]:
    return {"difficulty": _Still()}


class _Still:
    """A difficulty law that changes nothing."""

    def reset(self) -> None:
        pass

    def update(self, state: AdaptState, perf: Performance, dt: float) -> Mapping[str, Any]:
        return {}


def game_name(hz: int) -> str:
    """The registered name of the probe at ``hz`` (a multiple of 60), registering it once."""
    if hz % 60 or not 60 <= hz <= 1200 or not math.isfinite(hz):
        raise ValueError(f"the probe's rate must be a multiple of 60 Hz, got {hz}")
    name = f"wire-probe-{hz}"
    if name not in registered(include_test_only=True):
        register(
            LevelSpec(
                name=name,
                title=f"Wire probe at {hz} Hz (tests only)",
                config_cls=WireConfig,
                make_model=WireLevel,
                make_view=_View,
                make_device=WireDevice,
                channel_specs=_channels,
                make_laws=_laws,
                control_hz=hz,
                test_only=True,
            )
        )
    return name
