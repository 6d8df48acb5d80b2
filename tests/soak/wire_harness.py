"""Safety measured on the wire: a game session against a robot in another process.

:func:`measure` builds a real session (``game.runtime.build.build_session`` with
``--device udp``, the test-only force-every-tick game of ``wire_level.py``
at the chosen control rate), starts ``wire_robot.py`` (a separate OS process
that knows only docs/protocols.md) with a plan of stops (silence, a frozen
datagram, a replayed burst, backward time stamps) and resumes (streaming
again, or restarting its numbering and clock), runs the session paced in
wall-clock time (``game.runtime.build.run_session``) and reads the robot's log:
what arrived at the robot's socket and when, in the robot's wall-clock time
stamps. Optionally two busy processes (``python -c 'while True: pass'``)
load both cores meanwhile.

:func:`analyse` turns the log into the figures of docs/protocols.md:

- every command that arrived with force, a position target or stiffness,
  and its *age*: arrival time minus the send time of the robot's newest new
  sample before it (repeats, replays and backward samples are not new);
  ``late`` counts those older than 3 control periods (the guarantee: 0);
- for every stop, the periods from its last new sample to the first
  command after which nothing but safe commands arrived until the stop ended
  (``safe_periods``), and whether it came at all.

Network: loopback only; every wait is bounded.
"""

from __future__ import annotations

import bisect
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
for p in (str(ROOT), str(HERE)):
    if p not in sys.path:
        sys.path.insert(0, p)

import wire_level  # noqa: E402

FRESH_PERIODS = 3
ACTIVE = 0x01 | 0x02 | 0x08  # force, position target, stiffness (command field mask)
STOPS = ("silent", "freeze", "replay", "backward")
RESUMES = ("stream", "restart")


def plan(stops: int, stream_s: float = 0.15, stop_s: float = 0.05, long_every: int = 5) -> str:
    """A robot plan: a lead-in, then ``stops`` stops (cycling through :data:`STOPS`,
    every ``long_every``-th one long enough for the watchdog, 0.15 s) each followed by
    a resume (every third one a restart)."""
    parts = ["stream:0.3"]
    for k in range(stops):
        length = 0.15 if (k + 1) % long_every == 0 else stop_s
        parts.append(f"{STOPS[k % len(STOPS)]}:{length:g}")
        parts.append(f"{RESUMES[1] if k % 3 == 2 else RESUMES[0]}:{stream_s:g}")
    return ",".join(parts)


def plan_seconds(text: str) -> float:
    return sum(float(p.partition(":")[2]) for p in text.split(","))


@dataclass
class WireResult:
    """The figures of one run (periods are control periods of ``hz``)."""

    hz: int
    loaded: bool
    keyed: bool
    stops: int = 0
    commands: int = 0
    active: int = 0
    late: int = 0  # active commands older than 3 periods at the robot: must be 0
    late_detail: list[tuple[float, str]] = field(default_factory=list)  # (periods, stamp)
    user_stamped: int = 0  # samples without a kernel send stamp (their time is earlier)
    worst_active_periods: float = 0.0
    safe_periods: list[float] = field(default_factory=list)
    safe_by_kind: dict[str, list[float]] = field(default_factory=dict)
    unsafe_stops: int = 0  # stops that never got the safe command before they ended
    streaming: int = 0  # commands that arrived while the robot streamed (settled)
    streaming_active: int = 0  # ... of them with force: the price of the check
    stamps: str = ""
    bad_commands: int = 0
    summary: dict[str, Any] = field(default_factory=dict)
    event_kinds: dict[str, int] = field(default_factory=dict)
    log: dict[str, Any] = field(default_factory=dict, repr=False)
    malformed_reasons: dict[str, int] = field(default_factory=dict)

    @property
    def median_safe(self) -> float:
        return statistics.median(self.safe_periods) if self.safe_periods else float("nan")

    @property
    def worst_safe(self) -> float:
        return max(self.safe_periods) if self.safe_periods else float("nan")

    @property
    def p90_safe(self) -> float:
        if len(self.safe_periods) < 2:
            return self.worst_safe
        return statistics.quantiles(self.safe_periods, n=10, method="inclusive")[-1]

    @property
    def safe_within(self) -> float:
        """Share of the stops whose safe command arrived within 3 periods."""
        if not self.stops:
            return float("nan")
        return sum(1 for p in self.safe_periods if p <= FRESH_PERIODS) / self.stops

    def line(self) -> str:
        load = "loaded" if self.loaded else "quiet"
        key = ", keyed" if self.keyed else ""
        return (
            f"{self.hz} Hz {load}{key}: {self.stops} stops, {self.active}/{self.commands} "
            f"commands with force, {self.late} more than {FRESH_PERIODS} periods after the "
            f"robot's last sample (worst {self.worst_active_periods:.2f}); safe command "
            f"{self.median_safe:.2f} periods after the last sample (median), p90 "
            f"{self.p90_safe:.2f}, worst {self.worst_safe:.2f}, within 3 periods in "
            f"{self.safe_within:.0%} of the stops, {self.unsafe_stops} stops without it; "
            f"{self.streaming_share:.0%} of the commands while streaming with force; "
            f"{self.stamps} stamps"
        )

    def kinds_line(self) -> str:
        """The safe command's periods after the last sample, per kind of stop."""
        parts = []
        for kind in STOPS:
            got = self.safe_by_kind.get(kind)
            if got:
                parts.append(f"{kind} {statistics.median(got):.2f}/{max(got):.2f}")
        return "safe command by stop (median/worst periods): " + ", ".join(parts)

    @property
    def streaming_share(self) -> float:
        return self.streaming_active / self.streaming if self.streaming else float("nan")


def analyse(log: dict[str, Any], hz: int, loaded: bool = False, keyed: bool = False) -> WireResult:
    """The figures of a robot log (module docstring)."""
    period = 1.0 / hz
    limit = FRESH_PERIODS * period
    fresh = sorted((s for s in log["samples"] if s[2] == "new"), key=lambda s: s[0])
    new = [s[0] for s in fresh]
    commands = sorted(log["commands"])
    res = WireResult(hz, loaded, keyed, bad_commands=int(log.get("bad_commands", 0)))
    res.stamps = f"tx {log.get('tx_stamps')}, rx {log.get('rx_stamps')}"
    res.commands = len(commands)
    res.user_stamped = sum(1 for s in fresh if len(s) <= 3)
    for at, mask, _seq in commands:
        if not mask & ACTIVE:
            continue
        res.active += 1
        i = bisect.bisect_right(new, at) - 1
        age = at - new[i] if i >= 0 else float("inf")
        res.worst_active_periods = max(res.worst_active_periods, age / period)
        if age > limit:
            res.late += 1
            res.late_detail.append((age / period, "kernel" if len(fresh[i]) > 3 else "user"))
    arrivals = [c[0] for c in commands]
    phases = log["phases"]
    settle = 10 * period  # after a resume (a restart takes 8 packets to be believed)
    for kind, start, end in phases[1:]:
        if kind in RESUMES:
            lo = bisect.bisect_left(arrivals, start + settle)
            hi = bisect.bisect_right(arrivals, end)
            res.streaming += max(0, hi - lo)
            res.streaming_active += sum(1 for c in commands[lo:hi] if c[1] & ACTIVE)
    for k, (kind, start, end) in enumerate(phases):
        if kind not in STOPS or k == 0:
            continue
        i = bisect.bisect_right(new, start) - 1
        if i < 0:
            continue
        last = new[i]
        res.stops += 1
        # the commands from the last sample to the end of the stop
        lo = bisect.bisect_right(arrivals, last)
        hi = bisect.bisect_right(arrivals, end)
        window = commands[lo:hi]
        last_active = max((j for j, c in enumerate(window) if c[1] & ACTIVE), default=-1)
        after = window[last_active + 1 :]
        if not after:
            res.unsafe_stops += 1
            continue
        periods = (after[0][0] - last) / period
        res.safe_periods.append(periods)
        res.safe_by_kind.setdefault(kind, []).append(periods)
    return res


def _busy(n: int) -> list[subprocess.Popen]:
    return [
        subprocess.Popen([sys.executable, "-c", "while True: pass"], stdin=subprocess.DEVNULL)
        for _ in range(n)
    ]


def _stop(procs: list[subprocess.Popen]) -> None:
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
    for proc in procs:
        proc.wait(10)


def measure(
    hz: int,
    stops: int,
    *,
    loaded: bool = False,
    key_file: Path | None = None,
    robot_plan: str | None = None,
) -> WireResult:
    """Run one session against the robot process (module docstring); its figures."""
    from game.runtime.build import build_session, run_session
    from game.runtime.options import SessionOptions

    text = robot_plan if robot_plan is not None else plan(stops)
    seconds = plan_seconds(text)
    options = {"port": "0"}
    if key_file is not None:
        options["key"] = str(key_file)
    session = build_session(
        SessionOptions(
            game=wire_level.game_name(hz),
            device="udp",
            device_options=options,
            record=False,
            seed=1,
            seconds=seconds + 0.8,  # the robot's start-up, and its last commands
        )
    )
    port = session.device.unwrapped.local_address[1]
    busy = _busy(2) if loaded else []
    robot = None
    with tempfile.TemporaryDirectory(prefix="motortrain-wire-") as tmp:
        log_path = Path(tmp) / "robot.json"
        cmd = [sys.executable, str(HERE / "wire_robot.py"), "--game", f"127.0.0.1:{port}",
               "--dof", str(wire_level.N_DOF), "--rate", str(hz), "--plan", text,
               "--log", str(log_path)]  # fmt: skip
        if key_file is not None:
            cmd += ["--key", str(key_file)]
        try:
            robot = subprocess.Popen(
                cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL
            )
            summary = run_session(session)
            try:
                robot.wait(seconds + 30.0)
            except subprocess.TimeoutExpired:
                robot.kill()
                robot.wait(10)
            err = robot.stderr.read().decode(errors="replace") if robot.stderr else ""
            if robot.returncode != 0 or not log_path.exists():
                raise RuntimeError(f"the wire robot failed ({robot.returncode}): {err[-400:]}")
            log = json.loads(log_path.read_text())
        finally:
            if robot is not None:
                if robot.poll() is None:
                    robot.kill()
                    robot.wait(10)
                if robot.stderr:
                    robot.stderr.close()
            _stop(busy)
            session.finish("aborted")  # idempotent: a no-op after run_session
    res = analyse(log, hz, loaded, key_file is not None)
    res.log = log
    res.malformed_reasons = dict(session.device.unwrapped.malformed_reasons)
    res.summary = summary
    kinds: dict[str, int] = {}
    for _t, kind, _data in session.events:
        kinds[kind] = kinds.get(kind, 0) + 1
    res.event_kinds = kinds
    return res


def write_key(folder: Path) -> Path:
    """A fresh key file (64 hex digits, mode 600) in ``folder``."""
    import secrets

    path = folder / "robot.key"
    path.write_text(secrets.token_hex(32) + "\n", encoding="ascii")
    os.chmod(path, 0o600)
    return path


def main(argv: list[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(description="wire measurements (docs/protocols.md)")
    p.add_argument("--stops", type=int, default=100)
    p.add_argument("--rates", default="240,300,480")
    p.add_argument("--load", choices=("quiet", "loaded", "both"), default="both")
    args = p.parse_args(argv)
    loads = {"quiet": (False,), "loaded": (True,), "both": (False, True)}[args.load]
    ok = True
    for loaded in loads:
        for hz in (int(r) for r in args.rates.split(",")):
            t0 = time.perf_counter()
            res = measure(hz, args.stops, loaded=loaded)
            print(res.line(), f"({time.perf_counter() - t0:.0f} s)", flush=True)
            print("   ", res.kinds_line(), flush=True)
            ok &= res.late == 0 and res.unsafe_stops == 0
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
