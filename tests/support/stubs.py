"""Stub devices, levels, players and views: the smallest things the session runs.

- :class:`StubDevice`: a simulated 1-DOF device with every method of the
  device protocol; a subclass says what sample each ``advance`` makes
  (:meth:`StubDevice.sample_at`).
- :class:`NoopDevice`, :class:`NoopLevel`, :class:`NoopPlayer`, :class:`NoopView`
  and :func:`noop_spec`: a test-only game that does nothing at a given control
  rate, the baseline that ``bench/headless.py`` measures the session's own
  overhead against.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from adaptation.engine import Performance
from adaptation.state import AdaptState, ChannelSpecs
from devices.base import Command, DeviceProfile, DeviceStatus, Sample
from levels import base as levels_base
from levels.base import InputState, Level, LevelSpec, StepResult


class StubDevice:
    """A simulated 1-DOF device: one fresh sample (:meth:`sample_at`) per ``advance``."""

    name = "stub"

    def __init__(self, config: Any = None) -> None:
        self.profile = DeviceProfile(n_dof=1)
        self.t = 0.0
        self._latest: Sample | None = None

    def open(self) -> None:
        self.t = 0.0

    def close(self) -> None:
        pass

    @property
    def status(self) -> DeviceStatus:
        return DeviceStatus.OK

    def drive(self, effort: np.ndarray) -> None:
        pass

    def command(self, cmd: Command) -> None:
        pass

    def sample_at(self, t: float) -> Sample:
        """The sample of session time ``t`` (s): position ``t``, at rest, no force."""
        return Sample.make(t, [t], [0.0], [0.0])

    def advance(self, dt: float) -> None:
        self.t += dt
        self._latest = self.sample_at(self.t)

    def read(self) -> Sample | None:
        return self._latest


@dataclass(frozen=True)
class NoopConfig:
    pass


class NoopDevice(StubDevice):
    """A 1-DOF device that only counts time: one fresh all-zero sample per advance."""

    name = "noop"

    def __init__(self, config: Any = None) -> None:
        super().__init__(config)
        self._z = np.zeros(1)
        self._z.setflags(write=False)

    def sample_at(self, t: float) -> Sample:
        z = self._z
        return Sample(t, z, z, z)


_RESULT = StepResult(Performance())
_SAFE = Command.safe()
_EFFORT = np.zeros(1)


class NoopLevel(Level):
    name = "bench-noop"

    def __init__(self, config: NoopConfig, protocol: str = "training") -> None:
        pass

    def reset(self, seed: int | None = None) -> None:
        pass

    def step(
        self, sample: Sample | None, inputs: InputState, adapt: AdaptState, dt: float
    ) -> StepResult:
        return _RESULT

    def device_command(self) -> Command:
        return _SAFE

    def human_effort(self, inputs: InputState, player: np.ndarray | None) -> np.ndarray:
        return _EFFORT

    def observation(self) -> Mapping[str, Any]:
        return {}

    def snapshot(self) -> dict[str, Any]:
        return {}

    def metrics(self) -> dict[str, Any]:
        return {}

    @property
    def score(self) -> float:
        return 0.0


class NoopPlayer:
    def __init__(self, config: NoopConfig, options: Mapping[str, str]) -> None:
        pass

    def reset(self, rng: np.random.Generator) -> None:
        pass

    def act(self, observation: Mapping[str, Any], dt: float) -> np.ndarray:
        return _EFFORT


class NoopView:
    def __init__(self, config: NoopConfig) -> None:
        pass

    def draw(self, surface: Any, snapshot: Mapping[str, Any], alpha: float) -> None:
        pass


def noop_spec(control_hz: int) -> LevelSpec:
    """A test-only level that does nothing, at ``control_hz``, registered once."""
    name = f"bench-noop-{control_hz}"
    existing = levels_base.registered(include_test_only=True).get(name)
    if existing is not None:
        return existing
    return levels_base.register(
        LevelSpec(
            name=name,
            title="no-op baseline",
            config_cls=NoopConfig,
            make_model=NoopLevel,
            make_view=NoopView,
            make_device=NoopDevice,
            channel_specs=lambda c: ChannelSpecs(),
            make_laws=lambda c, p, r: {},
            make_player=NoopPlayer,
            control_hz=control_hz,
            test_only=True,
        )
    )
