"""SIGTERM is handled like Ctrl-C, headless and windowed: the session is finished as
``aborted`` with its data, the robot gets the final safe command, and the process exits
with the interrupt's code (130) and one line, no traceback.

Out of process: the game runs ``main.py``'s CLI in a subprocess on a UDP device, and a
robot in this test (the documented packet format, loopback only) streams samples at the
control rate and keeps every command it receives. The test game asks for force on every
tick (``tests/soak/wire_level.py``), so a command with force before the signal and a
safe one as the last command show that the safe command was sent on the way out.
"""

from __future__ import annotations

import contextlib
import os
import select
import signal
import socket
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from devices.base import Command
from devices.udp import PacketError, decode_command, encode_sample

ROOT = Path(__file__).resolve().parents[2]
HZ = 240
RUNNER = (
    "import sys\n"
    f"sys.path.insert(0, {str(ROOT / 'tests' / 'soak')!r})\n"
    "import wire_level\n"
    f"assert wire_level.game_name({HZ})\n"
    "from game import cli\n"
    "sys.exit(cli.main(sys.argv[1:]))\n"
)
GAME = f"wire-probe-{HZ}"


class Robot:
    """Streams samples to the game at the control rate and keeps the commands it gets:
    ``(receive time, command)``. Stops by itself after ``limit_s``."""

    def __init__(self, limit_s: float = 120.0) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.game_port = _free_port()
        self.commands: list[tuple[float, Command]] = []
        self._stop = threading.Event()
        self._limit = limit_s
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=10)
        self.sock.close()

    def _run(self) -> None:
        n = 2
        seq = 0
        period = 1.0 / HZ
        start = time.monotonic()
        due = start
        while not self._stop.is_set() and time.monotonic() - start < self._limit:
            now = time.monotonic()
            if now >= due:
                seq += 1
                packet = encode_sample(seq, now, np.zeros(n), np.zeros(n), np.zeros(n))
                with contextlib.suppress(OSError):  # the game's port is not bound yet
                    self.sock.sendto(packet, ("127.0.0.1", self.game_port))
                due += period
                if due < now:
                    due = now + period
            ready, _, _ = select.select([self.sock], [], [], max(0.0, due - time.monotonic()))
            if ready:
                try:
                    data = self.sock.recv(4096)
                except OSError:
                    continue
                try:
                    self.commands.append((time.monotonic(), decode_command(data)[2]))
                except PacketError:
                    continue


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _has_force(cmd: Command) -> bool:
    return cmd.force is not None and bool(np.any(np.asarray(cmd.force) != 0.0))


def _is_safe(cmd: Command) -> bool:
    return cmd.force is None and cmd.position is None and cmd.stiffness is None


def _wait(predicate, what: str, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > end:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.02)


def _session_rows(db: Path) -> list[tuple[int, str]]:
    if not db.exists():
        return []
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5) as raw:
            return raw.execute("SELECT id, status FROM sessions").fetchall()
    except sqlite3.Error:
        return []


@pytest.mark.skipif(not hasattr(signal, "SIGTERM"), reason="no SIGTERM on this platform")
@pytest.mark.parametrize("windowed", [False, True], ids=["headless", "windowed"])
def test_sigterm_finishes_the_session_as_aborted_and_sends_the_safe_command(
    tmp_path: Path, windowed: bool
) -> None:
    db = tmp_path / "sessions.db"
    robot = Robot()
    robot.start()
    argv = [
        sys.executable, "-c", RUNNER, "play", GAME, "--seconds", "600", "--db", str(db),
        "--device", f"udp:port={robot.game_port},robot=127.0.0.1:{robot.port}",
    ]  # fmt: skip
    if not windowed:
        argv.append("--headless")
    else:
        argv += ["--console", "off"]
    env = dict(os.environ, PYTHONPATH=str(ROOT), SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy")
    proc = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env
    )
    try:
        _wait(lambda: _session_rows(db) != [] or proc.poll() is not None, "the session row")
        assert proc.poll() is None, proc.communicate()[1]
        _wait(lambda: len(robot.commands) >= 20, "commands at the robot")
        if not windowed:  # headless ticks at once: force on the wire before the signal
            _wait(lambda: any(_has_force(c) for _, c in robot.commands), "a force command")
        sent_at = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
        time.sleep(0.05)  # the last datagram's way through the loopback
        robot.stop()
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1].endswith("terminated (SIGTERM)")
    assert [status for _, status in _session_rows(db)] == ["aborted"]
    after = [c for t, c in robot.commands if t >= sent_at]
    assert after, "no command reached the robot after the signal"
    assert _is_safe(robot.commands[-1][1]), "the last command was not the safe command"


def test_a_second_sigterm_does_not_cut_the_clean_up_short() -> None:
    """The handler raises once; a second signal during the unwinding is ignored."""
    from game.cli import Terminated, sigterm_as_interrupt

    caught = []
    previous = signal.getsignal(signal.SIGTERM)
    with sigterm_as_interrupt():
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1.0)  # the handler runs at the next bytecode
        except Terminated:
            os.kill(os.getpid(), signal.SIGTERM)  # during the clean-up: ignored
            time.sleep(0.05)
            caught.append("once")
    assert caught == ["once"]
    assert signal.getsignal(signal.SIGTERM) == previous  # put back as it was
