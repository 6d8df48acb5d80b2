"""What a real device says reaches the session's record and the person running it.

- :meth:`Session.finish` records the events the device gives once it is closed (the
  gate ends an open spell of invalid samples at ``close()``);
- without ``robot=`` the first sender is pinned as the robot: said once on screen
  (``App.notify``), once on stderr headless, and kept in the session's events;
- before its first sample the device is *waiting*, and the pause says so instead of
  "signal lost".

A robot on loopback in this test sends the documented packets; the session's gate
runs on a manual clock, so the waiting and stale spells fall on known ticks.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from test_app_gui_support import frame, make_app

# imported by name: levels/__init__.py registers the games only when imported itself
import levels.mirror_square  # noqa: F401
from devices.udp import encode_sample
from game import cli
from game.runtime.build import build_session
from game.runtime.loop import ManualClock
from game.runtime.options import SessionOptions
from game.runtime.session import STALE_MESSAGE, WAITING_MESSAGE, Session
from game.store import SessionStore
from game.ui.scenes import Scene
from levels.base import NO_INPUT

GAME = "mirror-square"


class Robot:
    """A robot on loopback that sends one sample per call of :meth:`send`."""

    def __init__(self, session: Session) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.dev = session.device.unwrapped
        self.n = self.dev.profile.n_dof
        self.dt = session.dt
        self.seq = 0

    def send(self, valid: bool = True) -> None:
        self.seq += 1
        z = np.zeros(self.n)
        self.sock.sendto(
            encode_sample(self.seq, self.seq * self.dt, z, z, z, valid=valid),
            self.dev.local_address,
        )
        end = time.monotonic() + 5.0
        while self.dev.counters["accepted"] < self.seq:  # liveness wait for the device thread
            assert time.monotonic() < end, "the sample did not arrive"
            time.sleep(0.001)


@pytest.fixture
def udp_session(tmp_path: Path) -> Iterator[tuple[Session, Robot, ManualClock, Path]]:
    clock = ManualClock()
    db = tmp_path / "sessions.db"
    options = SessionOptions(
        game=GAME, device="udp", device_options={"port": "0"}, db=db, seed=3
    )
    session = build_session(options, clock=clock)
    robot = Robot(session)
    try:
        yield session, robot, clock, db
    finally:
        session.finish("aborted")
        robot.sock.close()


def tick(session: Session, clock: ManualClock, robot: Robot | None = None, **send: bool) -> None:
    if robot is not None:
        robot.send(**send)
    clock.advance(session.dt)
    session.tick(NO_INPUT)


def stored_events(db: Path, session_id: int) -> list[tuple[str, dict]]:
    with SessionStore(db, read_only=True) as store:
        return [(e.kind, e.data) for e in store.read_events(session_id)]


def test_finish_records_the_events_closing_the_device_gave(udp_session) -> None:
    session, robot, clock, db = udp_session
    for _ in range(20):
        tick(session, clock, robot)
    for _ in range(3):  # a spell of invalid samples still open when the session ends
        tick(session, clock, robot, valid=False)
    session.finish("complete")
    kinds = [(k, d.get("count")) for k, d in stored_events(db, session.session_id)]
    assert ("invalid_sample", None) in kinds
    # the gate ends the spell in close(): recorded, with its count, before the recorder closed
    assert ("invalid_sample_end", 3) in kinds
    assert kinds.index(("invalid_sample_end", 3)) > kinds.index(("invalid_sample", None))


def test_the_first_sender_pinned_is_said_once_and_recorded(udp_session) -> None:
    session, robot, clock, db = udp_session
    for _ in range(30):
        tick(session, clock, robot)
    notices = session.take_notices()
    assert len(notices) == 1 and "first sender" in notices[0] and "robot=HOST:PORT" in notices[0]
    assert session.take_notices() == []  # once
    session.finish("complete")
    pinned = [d for k, d in stored_events(db, session.session_id) if k == "peer_pinned"]
    assert len(pinned) == 1 and pinned[0]["message"] == notices[0]
    assert "127.0.0.1" not in str(pinned[0])  # the robot's address is not recorded


class Holder(Scene):
    """A stepped scene that carries a session, as the play scene does."""

    control_hz = 240

    def __init__(self, session: Session) -> None:
        super().__init__()
        self.session = session


def test_the_app_shows_the_pinning_once(tmp_path: Path, udp_session) -> None:
    session, robot, clock, _ = udp_session
    for _ in range(30):
        tick(session, clock, robot)
    app = make_app(tmp_path)
    try:
        app.stack.push(Holder(session))
        for _ in range(3):
            frame(app)
        texts = [n.text for n in app.notices]
        assert len(texts) == 1 and "first sender" in texts[0]
    finally:
        app.close()


def test_a_headless_run_says_the_pinning_once_on_stderr(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    port_probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    port_probe.bind(("127.0.0.1", 0))
    port = port_probe.getsockname()[1]
    port_probe.close()
    stop = threading.Event()

    def stream() -> None:  # 240 Hz for at most 10 s, from one port
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.bind(("127.0.0.1", 0))
            z = np.zeros(4)
            for seq in range(1, 2400):
                if stop.is_set():
                    return
                sock.sendto(encode_sample(seq, seq / 240, z, z, z), ("127.0.0.1", port))
                time.sleep(1 / 240)

    thread = threading.Thread(target=stream, daemon=True)
    thread.start()
    try:
        code = cli.main([
            "play", GAME, "--headless", "--seconds", "1", "--no-record",
            "--device", f"udp:port={port}",
        ])  # fmt: skip
    finally:
        stop.set()
        thread.join(timeout=10)
    out, err = capsys.readouterr()
    assert code == 0, err
    notes = [line for line in err.splitlines() if "note:" in line]
    assert len(notes) == 1 and "first sender" in notes[0]


def test_before_the_first_sample_the_pause_says_waiting_not_lost(udp_session) -> None:
    session, robot, clock, _ = udp_session
    stale_after = session.device.profile.stale_after_s
    for _ in range(int(stale_after / session.dt) + 5):  # no robot yet
        tick(session, clock)
    assert session.paused == WAITING_MESSAGE
    assert "signal lost" not in session.paused.lower()
    for _ in range(10):  # the robot starts
        tick(session, clock, robot)
    assert session.paused is None
    for _ in range(int(stale_after / session.dt) + 5):  # and stops: now it was lost
        tick(session, clock)
    assert session.paused == STALE_MESSAGE
