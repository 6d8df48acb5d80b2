"""Batch recording: a 2 kHz batched device under a 240 Hz level, recorded, then replayed.

The session records every sample of every batch (table ``sample_batches``),
and the replay device hands the level the same batches on the same ticks:
every sample back, in order, none twice.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from adaptation.engine import Performance
from adaptation.state import AdaptState, ChannelSpecs
from devices.base import Command, DeviceProfile, DeviceStatus, Sample, SampleBatch
from devices.replay import Recording, ReplayDevice
from game.runtime.build import build_session, run_session
from game.runtime.options import SessionOptions
from game.store import MIGRATIONS, SessionStore
from levels import base as levels_base
from levels.base import InputState, Level, LevelSpec, StepResult

RATE_HZ = 2000  # the fast sensor
CONTROL_HZ = 240  # the game: 2000/240 = 8.33 samples per tick, batches of 8 and 9
EMG = 3  # channels


@dataclass(frozen=True)
class FastConfig:
    pass


class FastDevice:
    """A simulated 2 kHz sensor with EMG: ``advance`` makes every sample that falls due.

    Sample ``k`` has ``t = k / 2000`` s and channel values that depend on ``k``
    alone (a position ramp and three EMG sines), so any loss, repeat or
    reordering shows.
    """

    name = "fast"

    def __init__(self, config: Any = None) -> None:
        self.profile = DeviceProfile(n_dof=1)
        self._k = 0
        self._t = 0.0
        self._pending: list[Sample] = []
        self._latest: Sample | None = None

    def open(self) -> None:
        self._k, self._t, self._pending, self._latest = 0, 0.0, [], None

    def close(self) -> None:
        pass

    @property
    def status(self) -> DeviceStatus:
        return DeviceStatus.OK

    def drive(self, effort: np.ndarray) -> None:
        pass

    def command(self, cmd: Command) -> None:
        pass

    @staticmethod
    def sample(k: int) -> Sample:
        t = k / RATE_HZ
        emg = [math.sin(2 * math.pi * (40 + 30 * c) * t) for c in range(EMG)]
        return Sample.make(t, [1e-3 * k], [0.0], [0.0], emg=emg)

    def advance(self, dt: float) -> None:
        self._t += dt
        while (self._k + 1) / RATE_HZ <= self._t + 1e-12:
            self._k += 1
            self._latest = self.sample(self._k)
            self._pending.append(self._latest)

    def read(self) -> Sample | None:
        return self._latest

    def read_batch(self) -> list[Sample]:
        out, self._pending = self._pending, []
        return out


class WindowLevel(Level):
    """Wants batches; notes every sample it gets and outputs each batch's size and mean."""

    name = "batch-window"
    wants_batches = True

    def __init__(self, config: FastConfig, protocol: str = "training") -> None:
        self.reset(0)

    def reset(self, seed: int | None = None) -> None:
        self.seen: list[Sample] = []
        self.sizes: list[int] = []

    def step(self, sample, inputs: InputState, adapt: AdaptState, dt: float) -> StepResult:
        raise AssertionError("a level with wants_batches is stepped by step_batch")

    def step_batch(
        self, batch: SampleBatch, inputs: InputState, adapt: AdaptState, dt: float
    ) -> StepResult:
        self.seen.extend(batch)
        self.sizes.append(len(batch))
        emg = [float(s.emg[0]) for s in batch if s.emg is not None]
        mean = sum(emg) / len(emg) if emg else 0.0
        return StepResult(Performance(), outputs={"n": float(len(batch)), "emg0_mean": mean})

    def device_command(self) -> Command:
        return Command.safe()

    def human_effort(self, inputs: InputState, player: np.ndarray | None) -> np.ndarray:
        return np.zeros(1)

    def observation(self) -> Mapping[str, Any]:
        return {}

    def snapshot(self) -> dict[str, Any]:
        return {}

    def metrics(self) -> dict[str, Any]:
        return {"samples_seen": len(self.seen)}

    @property
    def score(self) -> float:
        return 0.0


SPEC = LevelSpec(
    name="batch-window",
    title="batch window (tests only)",
    config_cls=FastConfig,
    make_model=WindowLevel,
    make_view=lambda c: None,
    make_device=FastDevice,
    channel_specs=lambda c: ChannelSpecs(),
    make_laws=lambda c, p, r: {},
    control_hz=CONTROL_HZ,
    test_only=True,
)


@pytest.fixture(autouse=True, scope="module")
def _registered():
    """Registered only while these tests run (the conformance suite checks every level)."""
    levels_base.register(SPEC)
    yield
    levels_base.unregister(SPEC.name)


def _run(db: Path, **options: Any) -> tuple[dict[str, Any], WindowLevel]:
    session = build_session(SessionOptions(game=SPEC.name, db=db, seed=3, **options))
    level = session.level
    assert isinstance(level, WindowLevel)
    return run_session(session), level


def test_a_recorded_2khz_session_replays_every_sample_in_order(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    seconds = 2.0
    recorded, original = _run(db, seconds=seconds)
    n = round(seconds * RATE_HZ)
    # the live session itself lost nothing: samples 1..n in order, batches of 8 and 9
    assert [round(s.t * RATE_HZ) for s in original.seen] == list(range(1, n + 1))
    assert set(original.sizes) == {8, 9} and sum(original.sizes) == n
    sid = recorded["session_id"]
    with SessionStore(db) as store:
        records = store.read_records(sid)
        recording = store.load_recording(sid)
    assert [len(r.batch or ()) for r in records] == original.sizes
    stored = [s for r in records for s in r.batch or ()]
    assert len(stored) == n
    assert all(a.equals(b) for a, b in zip(stored, original.seen, strict=True))
    # every stored sample is the device's, bit for bit (EMG included)
    assert all(s.equals(FastDevice.sample(k)) for k, s in enumerate(stored, start=1))
    assert recording.batches is not None and len(recording.batches) == len(records)

    replayed, again = _run(db, device="replay", device_options={"session": str(sid)})
    assert again.sizes == original.sizes  # the same batches on the same ticks
    assert len(again.seen) == n
    assert all(a.equals(b) for a, b in zip(again.seen, original.seen, strict=True))
    with SessionStore(db) as store:
        again_records = store.read_records(replayed["session_id"])
    # the replay's own recording: the same batches, samples and outputs, tick by tick
    assert len(again_records) == len(records)
    for a, b in zip(records, again_records, strict=True):
        assert a.outputs == b.outputs and a.sample.equals(b.sample)
        assert len(a.batch) == len(b.batch)
        assert all(x.equals(y) for x, y in zip(a.batch, b.batch, strict=True))


def test_an_empty_batch_is_recorded_and_replayed_as_one() -> None:
    """Ticks without a new sample: an empty batch each, given back empty by the replay."""
    held = FastDevice.sample(1)
    batches = ((held,), (), (), (FastDevice.sample(2), FastDevice.sample(3)))
    latest = (held, held, held, FastDevice.sample(3))
    dt = 1.0 / CONTROL_HZ
    recording = Recording(latest, batches=batches, tick_times=tuple(dt * (i + 1) for i in range(4)))
    replay = ReplayDevice(recording)
    replay.open()
    got = []
    for _ in range(4):
        replay.advance(dt)
        got.append((tuple(replay.read_batch()), replay.read()))
    assert [b for b, _ in got] == [tuple(b) for b in batches]
    assert [s for _, s in got] == list(latest)


def test_batches_and_tick_times_come_together_one_per_sample() -> None:
    s = FastDevice.sample(1)
    with pytest.raises(ValueError, match="together"):
        Recording((s,), batches=((s,),))
    with pytest.raises(ValueError, match="one of each per recorded tick"):
        Recording((s,), batches=((s,), ()), tick_times=(0.0, 0.1))


def test_the_batch_table_is_a_schema_migration() -> None:
    assert any("sample_batches" in stmt for stmt in MIGRATIONS[4 - 1])  # migration 4
    text = (Path(__file__).resolve().parents[2] / "docs" / "data-format.md").read_text("utf-8")
    assert "`sample_batches`" in text and f"| {len(MIGRATIONS)} |" in text
