"""The reliability suite: fuzz, kill, stale/resume; one table.

``make soak`` runs the full sizes (not part of ``make test``):

- **UDP fuzz**: 10⁶ datagrams against a :class:`~devices.udp.UDPDevice`
  behind the safety gate: the robot's samples mixed with random bytes,
  corrupted CRCs, wrong headers and sizes, NaN values, timestamp jumps,
  stale sequence numbers and a foreign sender. Passes when every datagram is
  accounted for (accepted, malformed, out of order or foreign), exactly the
  robot's well-formed samples are accepted, the device thread never fails,
  and every command the gate sent stayed finite and within limits.
- **SIGKILL**: 20 recording sessions (``main.py play --headless``) killed
  with SIGKILL mid-run. After each: ``PRAGMA integrity_check`` is ``ok``,
  the store marks the session ``aborted`` when it is opened next, and its
  recorded samples are kept.
- **stale/resume**: 100 cycles of the stand-in robot
  (:class:`devices.udp_robot.LoopbackRobot`) stopping and restarting on its
  port. Each cycle must give the safe command within 3 control periods,
  go stale after the watchdog timeout with only safe commands, and resume
  with the ramp.
- **on the wire**: a real session against ``wire_robot.py`` (another
  process, written from docs/protocols.md, time stamps at its socket) over
  100 stops (silence, a frozen datagram, a replayed burst, backward time) at
  240, 300 and 480 Hz, quiet and with two busy processes loading both cores
  (``wire_harness.py``). Passes when no command with force or stiffness
  arrives more than 3 control periods after the robot's last sample; the row
  also gives when the safe command arrived (median and worst, in periods).
- **on the wire, two tools**: ring-wire (UDP v2, two tool poses with a grasp
  DOF each, 480 Hz) against ``wire_tools_robot.py``, which follows the
  scripted demonstration on springs, over the same 100 stops, quiet and
  loaded (``wire_tools_harness.py``); the same pass rule, and the ring must
  have gone along the wire.

``tests/soak/test_soak_fast.py`` runs the fast sizes (10⁴ datagrams, 3 kills,
3 cycles) and ``tests/soak/test_soak_wire.py`` 6 stops per rate, quiet, in
``make test``. Network traffic is loopback only; every wait is bounded.

Run: ``python tests/soak/soak_suite.py [--datagrams N] [--kills N] [--cycles N]
[--stops N]``.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sqlite3
import struct
import subprocess
import sys
import tempfile
import time
import zlib
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
for _path in (str(ROOT), str(Path(__file__).resolve().parent)):
    if _path not in sys.path:
        sys.path.insert(0, _path)

import numpy as np  # noqa: E402

from devices.base import Command, DeviceProfile  # noqa: E402
from devices.clock import ManualClock  # noqa: E402
from devices.safety import FRESH_PERIODS, SafetyLimits  # noqa: E402
from devices.udp import HEADER, MAX_PACKET, UDPDevice, encode_sample  # noqa: E402

PROFILE = DeviceProfile(
    n_dof=2,
    max_force=5.0,
    max_force_rate=500.0,
    damping_range=(0.0, 2.0),
    safe_damping=0.5,
    position_range=(-1.0, 1.0),
    max_stiffness=50.0,
    stale_after_s=0.1,
    resume_ramp_s=0.25,
)


@dataclass
class Item:
    """One row of the table."""

    item: str
    figure: str
    passed: bool


def _wait(cond, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            return False
        time.sleep(0.0005)
    return True


def _within_limits(cmd: Command) -> bool:
    bounds = {
        "force": (-PROFILE.max_force, PROFILE.max_force),
        "position": PROFILE.position_range,
        "damping": PROFILE.damping_range,
        "stiffness": (0.0, PROFILE.max_stiffness),
    }
    for name, (lo, hi) in bounds.items():
        value = getattr(cmd, name)
        if value is None:
            continue
        vals = value.tolist()
        if len(vals) != 2 or not all(math.isfinite(x) and lo <= x <= hi for x in vals):
            return False
    return True


def _recrc(body: bytes) -> bytes:
    return body + struct.pack("<I", zlib.crc32(body))


# ------------------------------------------------------------------ UDP fuzz
def udp_fuzz(datagrams: int, seed: int = 11, batch: int = 32) -> Item:
    """Send ``datagrams`` hostile datagrams to a UDP device behind the gate (module doc)."""
    import socket

    rng = np.random.default_rng(seed)
    dev = UDPDevice(PROFILE, rate_hz=300.0, control_hz=300.0, queue=1)
    clock = ManualClock()
    gate = SafetyLimits(dev, clock)
    gate.open()
    robot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    robot.bind(("127.0.0.1", 0))
    foreign = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    foreign.bind(("127.0.0.1", 0))
    for s in (robot, foreign):
        s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
    dest = dev.local_address
    seq, t = 1, 0.0
    z = np.zeros(2)
    robot.sendto(encode_sample(seq, t, z, z, z), dest)  # pins the robot
    sent, expected_accepted, foreign_sent = 1, 1, 0
    bad_commands = 0
    lost = False
    try:
        while sent < datagrams:
            for _ in range(min(batch, datagrams - sent)):
                kind = rng.random()
                good = encode_sample(seq + 1, t + 1 / 300, rng.normal(0, 0.2, 2), z, z)
                if kind < 0.30:  # the robot's next sample
                    seq, t = seq + 1, t + 1 / 300
                    packet, who = good, robot
                    expected_accepted += 1
                elif kind < 0.45:  # random bytes
                    n = int(rng.integers(0, MAX_PACKET + 16))
                    packet, who = rng.bytes(n), robot
                elif kind < 0.55:  # one flipped bit: the CRC catches it
                    b = bytearray(good)
                    i = int(rng.integers(0, len(b)))
                    b[i] ^= 1 << int(rng.integers(0, 8))
                    packet, who = bytes(b), robot
                elif kind < 0.70:  # a wrong header or size with a valid CRC
                    body = bytearray(good[:-4])
                    field = int(rng.integers(0, 5))
                    if field == 0:
                        body[0:4] = rng.bytes(4)  # magic
                    elif field == 1:
                        body[4] = int(rng.integers(3, 256))  # version
                    elif field == 2:
                        body[5] = int(rng.integers(4, 256))  # flags
                    elif field == 3:
                        body[6] = int(rng.choice([0, 1, 3, 33, 255]))  # n_dof
                    else:
                        body = body[: HEADER.size + 8 * int(rng.integers(0, 6))]  # size
                    packet, who = _recrc(bytes(body)), robot
                elif kind < 0.75:  # NaN/inf values: accepted as an invalid sample
                    seq, t = seq + 1, t + 1 / 300
                    bad = np.array([math.nan, math.inf])
                    packet, who = encode_sample(seq, t, bad, z, z), robot
                    expected_accepted += 1
                elif kind < 0.80:  # a timestamp far in the future (or non-finite)
                    far = float(rng.choice([1e300, 1e12, math.inf]))
                    packet, who = encode_sample(seq + 1, far, z, z, z), robot
                elif kind < 0.85:  # an old sequence number
                    old = max(0, seq - int(rng.integers(1, 50)))
                    packet, who = encode_sample(old, t, z, z, z), robot
                else:  # a well-formed sample from somebody else
                    packet, who = good, foreign
                    foreign_sent += 1
                who.sendto(packet, dest)
                sent += 1
            if not _wait(lambda s=sent: dev.counters["packets"] >= s, 10.0):
                lost = True
                break
            clock.advance(1 / 300)
            gate.read_batch()
            cmd = Command(force=rng.normal(0, 10, 2), damping=rng.uniform(-1, 3, 2))
            if not _within_limits(gate.command(cmd)):
                bad_commands += 1
        c = dev.counters
        rejected = c["malformed"] + c["out_of_order"] + c["duplicates"] + c["backward_time"]
        accounted = c["accepted"] + rejected + c["foreign"]
        ok = (
            not lost
            and dev.error is None
            and c["packets"] == sent
            and accounted == sent
            and c["accepted"] == expected_accepted
            and c["foreign"] == foreign_sent
            and bad_commands == 0
        )
        figure = (
            f"{sent} datagrams: {c['accepted']} accepted (expected {expected_accepted}), "
            f"{c['malformed']} malformed, {c['out_of_order']} out of order, "
            f"{c['foreign']} foreign, {sent - accounted} unaccounted, "
            f"{bad_commands} commands out of limits"
        )
    finally:
        gate.close()
        robot.close()
        foreign.close()
    return Item("UDP fuzz", figure, ok)


# ------------------------------------------------------------------ SIGKILL
def _running_with_samples(db: Path) -> bool:
    if not db.exists():
        return False
    try:
        conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=0.5)
        try:
            row = conn.execute(
                "SELECT count(*) FROM sessions s JOIN samples m ON m.session_id = s.id "
                "WHERE s.status = 'running'"
            ).fetchone()
        finally:
            conn.close()
    except sqlite3.Error:
        return False  # the schema is still being created
    return bool(row and row[0] > 0)


def sigkill_sessions(kills: int, seed: int = 5, folder: Path | None = None) -> Item:
    """SIGKILL ``kills`` recording sessions; check integrity and ``aborted`` after each."""
    from game.store import SessionStore

    rng = np.random.default_rng(seed)
    tmp = tempfile.TemporaryDirectory(prefix="motortrain-soak-") if folder is None else None
    base = Path(tmp.name) if tmp is not None else folder
    db = base / "sessions.db"
    env = dict(os.environ, SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy")
    passed = 0
    problems: list[str] = []
    try:
        for k in range(kills):
            proc = subprocess.Popen(
                [sys.executable, str(ROOT / "main.py"), "play", "mirror-square", "--headless",
                 "--seconds", "36000", "--db", str(db), "--player", "virtual",
                 "--seed", str(k + 1)],
                cwd=base, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            )  # fmt: skip
            try:
                started = _wait(lambda: _running_with_samples(db), 60.0)
                time.sleep(float(rng.uniform(0.0, 0.3)))  # somewhere mid-recording
                alive = proc.poll() is None
                proc.send_signal(signal.SIGKILL)
                proc.wait(10)
            finally:
                if proc.poll() is None:
                    proc.kill()
                    proc.wait(10)
                err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
                if proc.stderr:
                    proc.stderr.close()
            if not started or not alive:
                problems.append(f"kill {k + 1}: session did not run ({err.strip()[-200:]})")
                continue
            conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
            try:
                check = conn.execute("PRAGMA integrity_check").fetchone()[0]
            finally:
                conn.close()
            store = SessionStore(db)  # opening marks the dead writer's session aborted
            try:
                last = store.conn.execute("SELECT max(id) FROM sessions").fetchone()[0]
                status = store.get_session(last)["status"]
                samples = store.conn.execute(
                    "SELECT count(*) FROM samples WHERE session_id=?", (last,)
                ).fetchone()[0]
            finally:
                store.close()
            if check == "ok" and status == "aborted" and samples > 0:
                passed += 1
            else:
                problems.append(f"kill {k + 1}: integrity {check}, {status}, {samples} samples")
    finally:
        if tmp is not None:
            tmp.cleanup()
    figure = f"{passed}/{kills} killed sessions: integrity ok, status aborted, samples kept"
    if problems:
        figure += "; " + "; ".join(problems[:3])
    return Item("SIGKILL of a recording session", figure, passed == kills)


# ------------------------------------------------------------------ stale/resume
def stale_resume(cycles: int, hz: float = 300.0) -> Item:
    """Stop and restart the stand-in robot ``cycles`` times (module docstring)."""
    from devices.udp_robot import LoopbackRobot

    dt = 1.0 / hz
    dev = UDPDevice(PROFILE, rate_hz=hz, control_hz=hz, queue=1)
    clock = ManualClock()
    gate = SafetyLimits(dev, clock)
    gate.open()
    push = Command(force=np.array([1.0, -1.0]))
    robot = LoopbackRobot(dev.local_address, n_dof=2, rate_hz=hz, watchdog_s=0.05)
    worst_periods = 0
    good = 0
    problems: list[str] = []

    def tick() -> tuple[bool, Command]:
        before = gate.counters["fresh_samples"]
        clock.advance(dt)
        gate.read_batch()
        return gate.counters["fresh_samples"] > before, gate.command(push)

    def passive(c: Command) -> bool:
        return c.force is None and c.position is None and c.stiffness is None

    try:
        robot.start()
        port = robot.address[1]
        robot.port = port  # restarts reuse the port: the same peer for the pinned device
        for cycle in range(cycles):
            # streaming: tick on arrival until fresh, unpaused, at full assistance
            end = time.monotonic() + 10.0
            while time.monotonic() < end:
                seen = dev.counters["accepted"]
                _wait(lambda s=seen: dev.counters["accepted"] > s, 1.0)
                fresh, cmd = tick()
                if fresh and not gate.stale and gate.assistance_scale >= 1.0 and not passive(cmd):
                    break
            else:
                problems.append(f"cycle {cycle + 1}: did not resume")
                break
            robot.stop()
            time.sleep(0.01)  # datagrams in flight land
            last_fresh, first_safe, k = 0, None, 0
            while not gate.stale and k < 10 * round(hz):
                k += 1
                fresh, cmd = tick()
                if fresh:
                    last_fresh = k
                if first_safe is None and passive(cmd):
                    first_safe = k
                if first_safe is not None and not passive(cmd):
                    problems.append(f"cycle {cycle + 1}: force after the safe command")
                    break
            periods = None if first_safe is None else first_safe - last_fresh
            paused = [passive(tick()[1]) for _ in range(5)]
            ok = periods is not None and periods <= FRESH_PERIODS and gate.stale and all(paused)
            if periods is not None:
                worst_periods = max(worst_periods, periods)
            good += ok
            if not ok:
                problems.append(f"cycle {cycle + 1}: {periods} periods, stale={gate.stale}")
            robot.start()
    finally:
        robot.stop()
        gate.close()
    c = gate.counters
    figure = (
        f"{good}/{cycles} cycles at {hz:g} Hz; worst {worst_periods} periods to the safe "
        f"command (limit {FRESH_PERIODS}); {c['stale_episodes']} stale episodes"
    )
    if problems:
        figure += "; " + "; ".join(problems[:3])
    return Item("stale/resume with the stand-in robot", figure, good == cycles)


# ------------------------------------------------------------------ on the wire
def on_the_wire(stops: int, rates: tuple[int, ...] = (240, 300, 480)) -> list[Item]:
    """The wire measurement (module docstring): one row per rate and load."""
    import wire_harness

    items = []
    for loaded in (False, True):
        for hz in rates:
            res = wire_harness.measure(hz, stops, loaded=loaded)
            load = "loaded (2 busy processes)" if loaded else "quiet"
            figure = (
                f"{res.stops} stops, {res.active} commands with force, {res.late} of them more "
                f"than 3 periods after the robot's last sample (worst "
                f"{res.worst_active_periods:.2f}); safe command after {res.median_safe:.2f} "
                f"periods (median), worst {res.worst_safe:.2f}; "
                f"{res.streaming_share:.0%} force while streaming"
            )
            ok = res.late == 0 and res.stops == stops and res.active > 0
            items.append(Item(f"on the wire, {hz} Hz, {load}", figure, ok))
    return items


def on_the_wire_tools(stops: int) -> list[Item]:
    """The two-tool wire measurement (module docstring): one row per load."""
    import wire_tools_harness

    items = []
    seconds = _two_tool_seconds(stops)
    for loaded in (False, True):
        run = wire_tools_harness.play(
            "wire", stops=stops, seconds=seconds, repetitions=40, loaded=loaded
        )
        res = run.wire
        assert res is not None
        load = "loaded (2 busy processes)" if loaded else "quiet"
        figure = (
            f"{res.stops} stops, {res.active} commands with force, {res.late} of them more "
            f"than 3 periods after the robot's last sample (worst "
            f"{res.worst_active_periods:.2f}); safe command after {res.median_safe:.2f} "
            f"periods (median), worst {res.worst_safe:.2f}; ring carried to "
            f"{1000 * run.farthest_m:.0f} mm of {1000 * run.wire_length:.0f} mm, "
            f"{run.metrics.get('repetitions', 0)} repetitions"
        )
        ok = res.late == 0 and res.stops == stops and res.active > 0
        ok = ok and run.farthest_m > run.s_end
        items.append(Item(f"on the wire, two tools (ring-wire, 480 Hz), {load}", figure, ok))
    return items


def _two_tool_seconds(stops: int) -> float:
    """Session length for ``stops`` two-tool stops: the plan and a repetition after it."""
    import wire_tools_harness

    return wire_tools_harness.plan_seconds_for(stops) + 10.5


# ------------------------------------------------------------------ table
def table(items: list[Item]) -> str:
    rows = [("item", "figure", "result")] + [
        (i.item, i.figure, "pass" if i.passed else "FAIL") for i in items
    ]
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    lines = [f"| {a:<{w0}} | {b:<{w1}} | {c:<6} |" for a, b, c in rows]
    lines.insert(1, f"|{'-' * (w0 + 2)}|{'-' * (w1 + 2)}|{'-' * 8}|")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--datagrams", type=int, default=1_000_000)
    p.add_argument("--kills", type=int, default=20)
    p.add_argument("--cycles", type=int, default=100)
    p.add_argument("--stops", type=int, default=100, help="wire stops per rate and load")
    args = p.parse_args(argv)
    items: list[Item] = []
    for name, run in (
        ("fuzz", lambda: [udp_fuzz(args.datagrams)]),
        ("kills", lambda: [sigkill_sessions(args.kills)]),
        ("cycles", lambda: [stale_resume(args.cycles)]),
        ("wire", lambda: on_the_wire(args.stops)),
        ("wire, two tools", lambda: on_the_wire_tools(args.stops)),
    ):
        t0 = time.perf_counter()
        items.extend(run())
        print(f"{name}: {time.perf_counter() - t0:.1f} s wall (under load)", file=sys.stderr)
    print(table(items))
    return 0 if all(i.passed for i in items) else 1


if __name__ == "__main__":
    sys.exit(main())
