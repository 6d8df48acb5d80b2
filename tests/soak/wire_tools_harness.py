"""Ring-wire over UDP v2 against a two-tool robot in another process.

:func:`play` builds a real ring-wire session (``game.runtime.build.build_session``
with ``--device udp``, 480 Hz, one repetition after another with full
assistance: ``unassisted_first=0``), writes the scripted demonstration path
(``levels.ring_wire.path.demonstration``) to a CSV, starts a robot process
that follows it on springs and applies the wrenches it is sent, runs the
session paced in wall-clock time (``game.runtime.build.run_session``) and
returns what the level did: the ring's progress along the wire (the arc
length of its ideal pose while a tool carries it), the phases and the
metrics. The robot is either

- ``"stand-in"``: ``python -m devices.udp_robot --tools 2 --path FILE.csv``,
  streaming without a stop; or
- ``"wire"``: ``wire_tools_robot.py`` (standard library only, written from
  docs/protocols.md) following a plan of stops and resumes like
  ``wire_robot.py``: its log is judged by :func:`wire_harness.analyse`, the
  same figures as for the other games (no command with force more than 3
  control periods after the robot's last new sample).

Network: loopback only; every wait is bounded.
"""

from __future__ import annotations

import ast
import json
import math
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

import wire_harness  # noqa: E402

HZ = 480  # ring-wire's control rate
GAME = "ring-wire"
#: the demonstration path of the out-of-process runs: one repetition every 10.5 s
DEMO = {"speed": 0.06, "approach_speed": 0.1, "hold_s": 0.2, "wait_s": 2.0}
LEAD_S = 2.0  # the plan's first stop comes once the right tool carries the ring


@dataclass
class RingRun:
    """What one ring-wire session against a robot process did."""

    robot: str
    summary: dict[str, Any]
    progress: list[tuple[float, float]] = field(default_factory=list)  # (session t, s in m)
    phases: list[tuple[float, str]] = field(default_factory=list)  # (session t, new phase)
    carriers: set[int] = field(default_factory=set)
    s_start: float = math.nan
    s_end: float = math.nan
    wire_length: float = math.nan
    robot_counters: dict[str, Any] = field(default_factory=dict)
    wire: wire_harness.WireResult | None = None
    wrench: list[list[float]] = field(default_factory=list)  # (arrival, max |value|)
    events: dict[str, int] = field(default_factory=dict)
    malformed_reasons: dict[str, int] = field(default_factory=dict)  # the game's UDP device

    @property
    def metrics(self) -> dict[str, Any]:
        return self.summary.get("metrics", {})

    @property
    def farthest_m(self) -> float:
        """The farthest the carried ring got along the wire, m of arc length."""
        return max((s for _t, s in self.progress), default=math.nan)

    @property
    def nearest_m(self) -> float:
        return min((s for _t, s in self.progress), default=math.nan)

    def line(self) -> str:
        m = self.metrics
        times = m.get("completion_time_s") or []
        rmse = m.get("translation_rmse_mm") or []
        rot = m.get("rotation_rmse_deg") or []
        return (
            f"{self.robot}: ring carried from s = {1000 * self.nearest_m:.1f} to "
            f"{1000 * self.farthest_m:.1f} mm of {1000 * self.wire_length:.1f} mm "
            f"(markers {1000 * self.s_start:.0f}-{1000 * self.s_end:.1f} mm); "
            f"{m.get('repetitions', 0)} repetitions, completion "
            f"{', '.join(f'{x:.2f}' for x in times)} s, translation RMSE "
            f"{', '.join(f'{x:.2f}' for x in rmse)} mm, rotation RMSE "
            f"{', '.join(f'{x:.1f}' for x in rot)} deg; realtime factor "
            f"{self.summary.get('realtime_factor') or math.nan:.3f}"
        )


def write_demo(folder: Path) -> Path:
    """The demonstration path (:data:`DEMO`) as CSV in ``folder``."""
    from levels.ring_wire.path import demonstration

    path = folder / "demo.csv"
    demonstration(**DEMO).write_csv(path)
    return path


def stop_plan(stops: int, tail_s: float) -> str:
    """A robot plan: :data:`LEAD_S` streaming, ``stops`` stops and resumes
    (:func:`wire_harness.plan`'s cycle), then ``tail_s`` streaming."""
    cycle = wire_harness.plan(stops).split(",")[1:]
    return ",".join([f"stream:{LEAD_S:g}", *cycle, f"stream:{tail_s:g}"])


def plan_seconds_for(stops: int) -> float:
    """How long the lead-in and ``stops`` stops and resumes of :func:`stop_plan` take, s."""
    return wire_harness.plan_seconds(stop_plan(stops, 0.0))


def _trace(session: Any, run: RingRun) -> None:
    """Record the level's progress on every step (the session calls ``level.step``)."""
    level = session.level
    step = level.step
    last = [None]

    def traced(*args: Any, **kwargs: Any) -> Any:
        result = step(*args, **kwargs)
        if level.carrier >= 0 and level.ideal is not None:
            run.progress.append((level.t, float(level.ideal.s)))
        run.carriers.add(level.carrier)
        if level.phase != last[0]:
            last[0] = level.phase
            run.phases.append((level.t, level.phase))
        return result

    level.step = traced  # type: ignore[method-assign]


def play(
    robot: str = "stand-in",
    *,
    seconds: float = 14.0,
    repetitions: int = 1,
    stops: int = 0,
    loaded: bool = False,
    key_file: Path | None = None,
) -> RingRun:
    """One ring-wire session against a robot process (module docstring).

    ``robot="wire"`` follows :func:`stop_plan` with ``stops`` stops and streams
    until ``seconds`` (at least 1 s after the stops); the session lasts that
    plan and 0.8 s more, or until ``repetitions`` are done.
    """
    from game.runtime.build import build_session, run_session
    from game.runtime.options import SessionOptions

    if robot not in ("stand-in", "wire"):
        raise ValueError(f"robot must be 'stand-in' or 'wire', got {robot!r}")
    text = ""
    if robot == "wire":
        text = stop_plan(stops, max(1.0, seconds - plan_seconds_for(stops)))
        seconds = wire_harness.plan_seconds(text) + 0.8
    options = {"port": "0"}
    if key_file is not None:
        options["key"] = str(key_file)
    session = build_session(
        SessionOptions(
            game=GAME,
            device="udp",
            device_options=options,
            overrides={
                "repetitions": str(repetitions),
                "break_after": "0",
                "unassisted_first": "0",
            },
            record=False,
            seed=1,
            seconds=seconds,
        )
    )
    level = session.level
    run = RingRun(robot, {}, s_start=level.s_start, s_end=level.s_end,
                  wire_length=level.wire.length)  # fmt: skip
    _trace(session, run)
    port = session.device.unwrapped.local_address[1]
    busy = wire_harness._busy(2) if loaded else []
    proc = None
    with tempfile.TemporaryDirectory(prefix="motortrain-ring-") as tmp:
        csv = write_demo(Path(tmp))
        log_path = Path(tmp) / "robot.json"
        game = f"127.0.0.1:{port}"
        if robot == "stand-in":
            cmd = [sys.executable, "-m", "devices.udp_robot", "--game", game, "--tools", "2",
                   "--path", str(csv), "--seconds", f"{seconds + 1.0:g}"]  # fmt: skip
        else:
            cmd = [sys.executable, str(HERE / "wire_tools_robot.py"), "--game", game,
                   "--rate", str(HZ), "--path", str(csv), "--plan", text,
                   "--log", str(log_path)]  # fmt: skip
        if key_file is not None:
            cmd += ["--key", str(key_file)]
        try:
            proc = subprocess.Popen(
                cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                stdin=subprocess.DEVNULL,
            )  # fmt: skip
            run.summary = run_session(session)
            try:
                out, err = proc.communicate(timeout=seconds + 30.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                out, err = proc.communicate(timeout=10)
            if proc.returncode != 0:
                tail = err.decode(errors="replace")[-400:]
                raise RuntimeError(f"the robot failed ({proc.returncode}): {tail}")
            if robot == "stand-in":
                lines = out.decode(errors="replace").strip().splitlines()
                run.robot_counters = ast.literal_eval(lines[-1]) if lines else {}
            else:
                log = json.loads(log_path.read_text())
                run.wire = wire_harness.analyse(log, HZ, loaded, key_file is not None)
                run.wire.log = log
                run.wrench = log["wrench"]
        finally:
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.communicate(timeout=10)
            wire_harness._stop(busy)
            session.finish("aborted")  # idempotent: a no-op after run_session
    run.malformed_reasons = dict(session.device.unwrapped.malformed_reasons)
    if run.wire is not None:
        run.wire.summary = run.summary
        run.wire.malformed_reasons = run.malformed_reasons
    for _t, kind, _data in session.events:
        run.events[kind] = run.events.get(kind, 0) + 1
    if run.wire is not None:
        run.wire.event_kinds = run.events
    return run


def main(argv: list[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(description="ring-wire against a two-tool robot process")
    p.add_argument("--stops", type=int, default=100)
    p.add_argument("--load", choices=("quiet", "loaded", "both"), default="both")
    p.add_argument("--key", action="store_true", help="authenticated packets")
    args = p.parse_args(argv)
    loads = {"quiet": (False,), "loaded": (True,), "both": (False, True)}[args.load]
    ok = True
    for loaded in loads:
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            key = wire_harness.write_key(Path(tmp)) if args.key else None
            plain = play("stand-in", loaded=loaded, key_file=key)
            print(("loaded " if loaded else "quiet ") + plain.line(), flush=True)
            # the stops fall on every phase of the repetitions (10.5 s each); then one more
            seconds = plan_seconds_for(args.stops) + 10.5
            res = play("wire", stops=args.stops, seconds=seconds, repetitions=40,
                       loaded=loaded, key_file=key)  # fmt: skip
        assert res.wire is not None
        print(("loaded " if loaded else "quiet ") + res.line(), flush=True)
        print("   ", res.wire.line(), f"({time.perf_counter() - t0:.0f} s)", flush=True)
        print("   ", res.wire.kinds_line(), flush=True)
        ok &= res.wire.late == 0 and res.wire.unsafe_stops == 0
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
