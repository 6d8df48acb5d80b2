"""Session runner: tick order, stale-device pause/resume, therapist actions, seeds, summary."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "conformance"))
import probe_level  # noqa: E402

from game.runtime.build import build_session, run_headless
from game.runtime.options import SessionError, SessionOptions, parse_player
from game.runtime.session import STALE_MESSAGE
from game.store import SessionStore  # noqa: E402
from levels.base import NO_INPUT  # noqa: E402
from levels.params import ParameterError  # noqa: E402

GAME = probe_level.NAME
SUMMARY_KEYS = {
    "game",
    "session_id",
    "seed",
    "duration_s",
    "samples",
    "score",
    "metrics",
    "adaptation",
    "wall_s",
    "realtime_factor",
}


def opts(db: Path | None = None, **kw: object) -> SessionOptions:
    base: dict[str, object] = {"game": GAME, "seed": 11, "db": db, "record": db is not None}
    base.update(kw)
    return SessionOptions(**base)  # type: ignore[arg-type]


def test_parse_player() -> None:
    assert parse_player(None) is None
    assert parse_player("virtual") == ("virtual", {})
    assert parse_player("virtual:skill=0.3, learn=2") == ("virtual", {"skill": "0.3", "learn": "2"})
    with pytest.raises(SessionError, match="only player"):
        parse_player("robot")
    with pytest.raises(SessionError, match="key=value"):
        parse_player("virtual:skill")


def test_summary_keys_and_duration(tmp_path: Path) -> None:
    s = run_headless(opts(tmp_path / "s.db", seconds=1.5, player="virtual"))
    assert set(s) >= SUMMARY_KEYS
    assert "frame_ms" not in s
    assert s["game"] == GAME and s["seed"] == 11 and s["status"] == "complete"
    assert s["duration_s"] == pytest.approx(1.5)
    assert s["samples"] == 360  # 1.5 s at 240 Hz, a fresh sample every tick
    assert s["metrics"]["trials"] == 1
    assert set(s["adaptation"]) == {"difficulty", "transparency", "assistance", "damping"}
    store = SessionStore(tmp_path / "s.db")
    try:
        row = store.get_session(s["session_id"])
        assert row["status"] == "complete" and row["seed"] == 11
        assert row["config"]["params"]["amplitude"] == 0.05
        assert len(store.read_samples(s["session_id"])) == 360
    finally:
        store.close()


def test_protocol_end_stops_the_session() -> None:
    s = run_headless(opts(player="virtual", overrides={"session_s": "1.25", "trial_s": "0.5"}))
    assert s["duration_s"] == pytest.approx(1.25)
    assert s["metrics"]["trials"] == 2


def test_random_seed_is_drawn_and_reported() -> None:
    a = run_headless(opts(seed=None, seconds=0.2))
    b = run_headless(opts(seed=None, seconds=0.2))
    assert isinstance(a["seed"], int) and 0 <= a["seed"] < 2**63
    assert a["seed"] != b["seed"]


def test_same_seed_same_recording_other_seed_differs(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    ids = [
        run_headless(opts(db, seed=seed, seconds=1.0, player="virtual"))["session_id"]
        for seed in (5, 5, 6)
    ]
    store = SessionStore(db)
    try:
        assert store.first_difference(ids[0], ids[1]) is None
        assert store.first_difference(ids[0], ids[2]) is not None
    finally:
        store.close()


def test_stale_device_pauses_and_resumes_with_ramp(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    s = build_session(
        opts(
            db,
            seconds=3.0,
            player="virtual",
            overrides={"dropout_start_s": "1.0", "dropout_s": "0.5", "session_s": "10"},
        )
    )
    s.pin("assistance", (1.0,))
    inner = s.device.inner
    saw_stale_tick = saw_ramp = False
    level_t_at_stale = None
    while not s.done:
        result = s.tick(NO_INPUT)
        if s.paused is not None:
            assert s.paused == STALE_MESSAGE
            assert result is None
            assert inner.assist == 0.0, "a stale device must get the safe command"
            if level_t_at_stale is None:
                level_t_at_stale = s.level.t
            assert s.level.t == level_t_at_stale, "the level must not step while stale"
            saw_stale_tick = True
        elif saw_stale_tick and not saw_ramp:
            assert 0.0 <= s.device.assistance_scale < 1.0
            saw_ramp = True
    assert saw_stale_tick and saw_ramp
    assert s.device.assistance_scale == 1.0
    kinds = [(round(t, 3), k) for t, k, _ in s.events if k in ("device_stale", "device_ok")]
    assert [k for _, k in kinds] == ["device_stale", "device_ok"]
    t_stale, t_ok = kinds[0][0], kinds[1][0]
    assert 1.0 < t_stale <= 1.0 + 0.1 + 2 / 240  # watchdog timeout of the probe device
    assert t_ok == pytest.approx(1.5, abs=2 / 240)
    summary = s.finish()
    assert summary["safety"]["stale_episodes"] == 1
    assert summary["duration_s"] == pytest.approx(3.0)
    assert summary["samples"] < 3.0 * 240
    store = SessionStore(db)
    try:
        events = [e.kind for e in store.read_events(summary["session_id"])]
        assert "device_stale" in events and "device_ok" in events
        ts = [smp.t for smp in store.read_samples(summary["session_id"])]
        gaps = [b - a for a, b in zip(ts, ts[1:], strict=False)]
        assert max(gaps) > 0.3  # no samples recorded while paused
    finally:
        store.close()


def test_user_pause_keeps_time_but_not_the_level() -> None:
    s = build_session(opts(seconds=2.0, player="virtual"))
    s.run(0.5)
    s.pause("Break")
    assert s.paused == "Break"
    lt = s.level.t
    assert s.tick() is None
    s.run(0.25)
    assert s.level.t == lt and s.t == pytest.approx(0.75 + 1 / 240)
    s.resume()
    assert s.paused is None
    assert s.tick() is not None
    assert [k for _, k, _ in s.events if k in ("pause", "resume")] == ["pause", "resume"]
    s.finish()


def test_pin_and_parameter_changes_are_checked_and_logged(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    s = build_session(opts(db, seconds=2.0, player="virtual"))
    s.run(0.5)
    with pytest.raises(ParameterError, match=r"outside \[-1"):
        s.pin("assistance", (5.0,))
    with pytest.raises(ParameterError, match="channels are"):
        s.pin("speed", (1.0,))
    s.pin("assistance", (0.5,))
    assert s.engine.state.assistance == (0.5,)
    with pytest.raises(ParameterError, match=r"damping = 999 is out of range \[0, 50\]"):
        s.set_parameter("damping", "999")
    with pytest.raises(ParameterError, match="cannot be changed while a session runs"):
        s.set_parameter("mass", "2")
    with pytest.raises(ParameterError, match="unknown parameter"):
        s.set_parameter("nope", "2")
    assert s.level.damping == 2.0 and s.config.damping == 2.0  # old values stay
    assert s.set_parameter("damping", "5.5") == 5.5
    assert s.level.damping == 5.5 and s.config.damping == 5.5
    s.run(0.5)
    s.unpin("assistance")
    summary = s.finish()
    store = SessionStore(db)
    try:
        changes = store.read_param_changes(summary["session_id"])
    finally:
        store.close()
    therapist = [(c.name, c.new, c.source) for c in changes if c.source == "therapist"]
    assert ("assistance", (0.5,), "therapist") in therapist
    assert any(c.name == "damping" and c.new == (5.5,) and c.old == (2.0,) for c in changes)
    pin = next(c for c in changes if c.name == "assistance")
    assert pin.t == pytest.approx(0.5)
    assert any(c.source == "engine" and c.name == "difficulty" for c in changes)


def test_player_state_persists_per_subject(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    store = SessionStore(db)
    store.add_subject("S01")
    store.close()
    first = build_session(opts(db, subject="S01", seconds=1.0, player="virtual:skill=0.3,learn=60"))
    assert first.player.skill == 0.3
    first.run(1.0)
    learned = first.player.skill
    assert learned > 0.3
    first.finish()
    second = build_session(opts(db, subject="S01", seconds=1.0, player="virtual:learn=60"))
    assert second.player.skill == pytest.approx(learned)
    second.finish()
    explicit = build_session(opts(db, subject="S01", seconds=1.0, player="virtual:skill=0.1"))
    assert explicit.player.skill == 0.1  # an explicit option wins over the saved state
    explicit.finish()


def test_bad_options_are_refused(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    with pytest.raises(SessionError, match="unknown subject 'S99'.*subjects add S99"):
        build_session(opts(db, subject="S99"))
    with pytest.raises(SessionError, match="protocols: training, evaluation"):
        build_session(opts(protocol="warmup"))
    with pytest.raises(SessionError, match="--seconds"):
        build_session(opts(seconds=-1.0))
    with pytest.raises(SessionError, match="--player virtual:wobble=1: unknown virtual player"):
        build_session(opts(db, player="virtual:wobble=1"))
    with pytest.raises(KeyError, match="valid games"):
        build_session(SessionOptions(game="nope", record=False))
    with pytest.raises(ParameterError, match="trial_s"):
        build_session(opts(overrides={"trial_s": "9", "session_s": "4"}))
    store = SessionStore(db)
    try:
        assert store.list_sessions() == []  # nothing started for a refused session
    finally:
        store.close()


def test_exception_in_a_run_marks_the_session_aborted(tmp_path: Path, monkeypatch) -> None:
    from game.runtime.build import run_session

    db = tmp_path / "s.db"
    s = build_session(opts(db, seconds=1.0, player="virtual"))

    def boom(*_a: object) -> None:
        raise RuntimeError("boom")

    s.run(0.25)
    monkeypatch.setattr(s.level, "step", boom)
    with pytest.raises(RuntimeError, match="boom"):
        run_session(s)
    store = SessionStore(db)
    try:
        row = store.get_session(s.session_id)
        assert row["status"] == "aborted"
        assert len(store.read_samples(s.session_id)) == 60
    finally:
        store.close()


def test_render_times_every_frame() -> None:
    s = run_headless(opts(seconds=0.5, player="virtual"), render=True)
    assert s["frame_ms"]["frames"] == 30
    assert set(s["frame_ms"]) >= {"median", "p99"}


def test_evaluation_protocol_has_no_engine_changes() -> None:
    s = build_session(opts(protocol="evaluation", seconds=2.0, player="virtual"))
    s.run(2.0)
    assert not [c for c in s.param_changes if c.source == "engine"]
    s.finish()


class _FakeWallClock:
    """Wall clock for the paced loop: time moves only by the loop's sleeps."""

    def __init__(self) -> None:
        self.t = 100.0
        self.sleeps: list[float] = []

    def now(self) -> float:
        return self.t

    def sleep(self, s: float) -> None:
        self.sleeps.append(s)
        self.t += max(s, 1e-4)


class _HardwareLike:
    """A non-simulated device: a fresh sample whenever the wall clock moved."""

    name = "hw"

    def __init__(self, clock: _FakeWallClock) -> None:
        from devices.base import DeviceProfile, DeviceStatus

        self.clock = clock
        self.profile = DeviceProfile(n_dof=1, max_force=10.0, damping_range=(0.0, 50.0))
        self._status = DeviceStatus.OK
        self._last: object = None
        self.commands = 0

    def open(self) -> None:
        pass

    def close(self) -> None:
        pass

    @property
    def status(self):
        return self._status

    def command(self, cmd) -> None:
        self.commands += 1

    def read(self):
        from devices.base import Sample

        t = self.clock.now()
        if self._last is None or self._last.t != t:
            self._last = Sample.make(t, [0.0], [0.0], [0.0])
        return self._last


def test_real_hardware_headless_follows_the_wall_clock(monkeypatch) -> None:
    import game.runtime.build as session_mod

    clock = _FakeWallClock()
    monkeypatch.setattr(session_mod, "_make_device", lambda *a: _HardwareLike(clock))
    s = build_session(opts(seconds=0.5), clock=clock)
    assert not s.simulated
    summary = session_mod.run_session(s, wall_clock=clock, sleep=clock.sleep)
    assert summary["duration_s"] == pytest.approx(0.5)
    assert s.ticks == 120
    assert len(clock.sleeps) >= 29  # about one sleep per 1/60 s frame
    assert clock.t - 100.0 == pytest.approx(0.5, abs=0.05)
    assert summary["safety"]["stale_episodes"] == 0


def test_snapshot_carries_adaptation_and_pause_state() -> None:
    s = build_session(opts(seconds=1.0, player="virtual", device="keyboard"))
    s.run(0.25)
    s.pin("difficulty", (0.8,))
    snap = s.snapshot()
    assert {"x", "target", "adapt", "drivers", "t", "paused", "score"} <= set(snap)
    assert snap["adapt"]["difficulty"] == [0.8] and snap["drivers"]["difficulty"] == "pinned"
    assert snap["drivers"]["assistance"] == "none" and snap["paused"] is None
    assert snap["t"] == pytest.approx(0.25)
    s.pause("Break")
    assert s.snapshot()["paused"] == "Break"
    s.finish()


def test_a_device_that_cannot_open_records_nothing(tmp_path: Path, monkeypatch) -> None:
    import game.runtime.build as session_mod

    class Broken(probe_level.ProbeDevice):
        def open(self) -> None:
            raise OSError("port 50500 is in use")

    monkeypatch.setattr(session_mod, "_make_device", lambda name, spec, cfg, o: Broken(cfg))
    db = tmp_path / "s.db"
    with pytest.raises(OSError, match="in use"):
        build_session(opts(db))
    store = SessionStore(db)
    try:
        assert store.list_sessions() == []
    finally:
        store.close()


def test_rendered_frames_can_be_exported(tmp_path: Path) -> None:
    import pygame

    from game.runtime.build import run_session

    frames: list[int] = []

    def save(surface, index: int) -> None:
        assert surface.get_size() == (1280, 720)
        frames.append(index)
        if index == 10:
            pygame.image.save(surface, str(tmp_path / "frame10.png"))

    s = build_session(opts(seconds=0.25, player="virtual"))
    summary = run_session(s, render=True, on_frame=save)
    assert frames == list(range(15)) and summary["frame_ms"]["frames"] == 15
    assert (tmp_path / "frame10.png").stat().st_size > 0


def test_real_hardware_headless_reads_one_fresh_sample_per_tick(monkeypatch) -> None:
    """Ticks are spread at the control rate, so a 240 Hz device is seen at 240 Hz, not 60 Hz."""
    import game.runtime.build as session_mod

    clock = _FakeWallClock()
    device = _HardwareLike(clock)
    reads: list[float] = []
    real_read = device.read
    device.read = lambda: reads.append(clock.now()) or real_read()
    monkeypatch.setattr(session_mod, "_make_device", lambda *a: device)
    s = build_session(opts(seconds=0.5), clock=clock)
    session_mod.run_session(s, wall_clock=clock, sleep=clock.sleep)
    assert len(reads) == s.ticks == 120
    assert len(set(reads)) == len(reads)  # no two ticks read the device at the same instant
    gaps = sorted(b - a for a, b in zip(reads, reads[1:], strict=False))
    assert gaps[len(gaps) // 2] == pytest.approx(1 / 240, rel=0.05)


@pytest.mark.parametrize(("protocol", "seconds"), [("training", 30.0), ("evaluation", 30.0)])
def test_time_left_never_exceeds_the_session_end(protocol, seconds) -> None:
    """tunnels' "time left" (protocol time, 900 s) is capped at --seconds; trial counts are not."""
    s = build_session(SessionOptions(game="tunnels", seed=3, record=False, protocol=protocol,
                                     seconds=seconds))  # fmt: skip
    full = build_session(SessionOptions(game="tunnels", seed=3, record=False, protocol=protocol))
    s.run(1.0)
    full.run(1.0)
    snap, ref = s.snapshot(), full.snapshot()
    assert s.end_t == seconds and full.end_t is None
    assert snap["session_left_s"] == pytest.approx(seconds - 1.0)
    assert "session_left_s" not in ref
    if protocol == "training":
        assert ref["remaining_s"] > 800  # the protocol's own 15 minutes
        assert snap["remaining_s"] == pytest.approx(seconds - 1.0)
    else:  # trials left, not seconds: left alone
        assert snap["remaining_s"] == ref["remaining_s"]
    s.finish()
    full.finish()


def test_script_end_is_the_session_end(tmp_path: Path) -> None:
    script = tmp_path / "s.toml"
    script.write_text("end = 2.5\n", encoding="utf-8")
    assert build_session(opts(script=script)).end_t == 2.5
    assert build_session(opts(script=script, seconds=1.0)).end_t == 1.0


@pytest.mark.parametrize("pinned", [False, True])
def test_a_live_start_value_moves_its_channel_too(pinned: bool) -> None:
    """mirror-square's healthy_damping is damping[0]: level, engine and recording agree."""
    s = build_session(
        SessionOptions(game="mirror-square", seed=2, record=False, seconds=5, player="virtual")
    )
    s.run(0.5)
    impaired = s.engine.state.damping[1]
    if pinned:
        s.pin("damping", (0.008, impaired))
    s.set_parameter("healthy_damping", "0.0045")
    assert s.engine.state.damping == (0.0045, impaired)
    assert s.engine.is_pinned("damping") is pinned
    s.run(0.5)
    assert s.level.k_healthy == 0.0045 and s.engine.state.damping[0] == 0.0045
    assert s.snapshot()["adapt"]["damping"][0] == 0.0045  # what the recorder and overlay see
    changes = [(c.name, c.source) for c in s.param_changes]
    assert ("healthy_damping", "therapist") in changes and ("damping", "therapist") in changes
    s.finish()


def test_virtual_player_is_refused_with_a_replay(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    recorded = run_headless(opts(db, seconds=0.2))
    replay = {"session": str(recorded["session_id"])}
    with pytest.raises(SessionError, match="with --device replay the recording plays"):
        build_session(opts(db, device="replay", device_options=replay, player="virtual"))
    s = build_session(opts(db, device="replay", device_options=replay))  # db from options
    assert s.simulated
    s.finish()


def test_a_replay_ends_the_session_when_its_recording_ends(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    recorded = run_headless(opts(db, seconds=0.5, player="virtual"))
    replay = {"session": str(recorded["session_id"])}
    s = build_session(opts(db, device="replay", device_options=replay, seconds=5.0))
    ticks = s.run(5.0)
    assert s.done and s.paused is None  # ended, not paused with "signal lost"
    assert ticks == recorded["samples"]
    kinds = [kind for _t, kind, _d in s.events]
    assert "replay_end" in kinds and "device_stale" not in kinds
    summary = s.finish()
    assert summary["samples"] == recorded["samples"]
    store = SessionStore(db)
    try:
        played = store.read_samples(summary["session_id"])
        original = store.read_samples(recorded["session_id"])
    finally:
        store.close()
    assert all(a.equals(b) for a, b in zip(played, original, strict=True))


class _Flaky:
    """A 1-DOF device that sends fresh samples, falls silent, reports itself lost, recovers."""

    def __init__(self) -> None:
        from devices.base import DeviceProfile, DeviceStatus

        self.profile = DeviceProfile(n_dof=1, stale_after_s=0.05)
        self.status = DeviceStatus.OK
        self.t = 0.0
        self.sending = True
        self.latest = None

    def open(self) -> None:
        pass

    def close(self) -> None:
        pass

    def command(self, cmd) -> None:
        pass

    def read(self):
        from devices.base import Sample

        if self.sending:
            self.t += 0.01
            self.latest = Sample.make(self.t, [0.0], [0.0], [0.0])
        return self.latest


def test_the_gate_announces_every_change_of_stale_with_an_event() -> None:
    """Session.tick looks at ``stale`` only when the gate had events: each change has one."""
    from devices.base import DeviceStatus
    from devices.clock import ManualClock
    from devices.safety import SafetyLimits

    clock, device = ManualClock(), _Flaky()
    gate = SafetyLimits(device, clock)
    gate.open()
    phases = [("fresh", 20), ("silent", 20), ("fresh", 20), ("lost", 5), ("fresh", 20)]
    changes = 0
    for phase, ticks in phases:
        device.sending = phase != "silent"
        device.status = DeviceStatus.LOST if phase == "lost" else DeviceStatus.OK
        for _ in range(ticks):
            was = gate.stale
            clock.advance(0.01)
            gate.read()
            events = gate.drain_events()
            if gate.stale != was:
                changes += 1
                assert events, (phase, gate.stale)
    assert changes >= 3  # silent -> stale, back, lost -> stale (and back)


def test_gate_events_of_a_command_are_recorded_at_the_next_tick() -> None:
    # the session drains the gate only while it holds events: those a command
    # raises (here a clamp) are taken at the next tick, as before
    import numpy as np

    from devices.base import Command

    s = build_session(opts(seconds=2.0))
    n = s.device.profile.n_dof
    real = s.level.device_command
    s.level.device_command = lambda: Command(force=np.full(n, 1e6))  # type: ignore[method-assign]
    s.tick(NO_INPUT)
    assert not [k for _, k, _ in s.events if k == "clamp"]  # raised, not drained yet
    s.tick(NO_INPUT)
    clamps = [(t, d["field"]) for t, k, d in s.events if k == "clamp"]
    assert clamps and all(t == pytest.approx(s.dt * 2) for t, _ in clamps)
    assert "force" in {f for _, f in clamps}
    s.level.device_command = real  # type: ignore[method-assign]
    for _ in range(400):
        s.tick(NO_INPUT)
    assert "clamp_end" in [k for _, k, _ in s.events]
    s.finish()
