"""Real-time factor of headless virtual-player sessions, per registered level.

For each real level this runs a session of ``--seconds`` (default 900 s = 15
minutes) of session time with the level's virtual player on the manual clock,
recorded to a temporary database, and prints its real-time factor (session
time / wall time) and µs per tick next to two figures measured in the same run:

- ``bare``: the game's own loop (player, simulated device, level step and the
  adaptation engine with the game's laws) with no safety wrapper, recorder or
  session bookkeeping: what the game itself costs;
- ``noop``: the full session machinery around a level and device that do
  nothing, at the same control rate: the session's own overhead.

Target: a 15-minute session at >= 60x real time. These are figures
to read, not timed tests.

    python bench/headless.py [--seconds S] [--game NAME ...] [--no-record]
        [--clock wall|cpu] [--repeat N]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import argparse  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from adaptation.engine import AdaptationEngine  # noqa: E402
from devices.base import Batched, SampleBatch, SampleBlock  # noqa: E402
from game.runtime.build import build_session, run_session  # noqa: E402
from game.runtime.options import SessionOptions  # noqa: E402
from levels import base as levels_base  # noqa: E402
from levels.base import NO_INPUT  # noqa: E402
from tests.support.stubs import noop_spec  # noqa: E402

TARGET_RTF = 60.0
#: CPU time of this process, for the private-runner comparison
CPU = time.process_time
#: the clock of the noop / bare / full figures: wall time, or CPU time with --clock cpu
CLOCK = time.perf_counter


def run_full(game: str, seconds: float, db: Path | None, seed: int) -> tuple[float, float, int]:
    """(wall s, session s, ticks) of one recorded headless session."""
    spec = levels_base.get(game)
    options = SessionOptions(
        game=game,
        seed=seed,
        seconds=seconds,
        db=db,
        record=db is not None,
        player="virtual" if spec.make_player is not None else None,
    )
    session = build_session(options)
    t0 = CLOCK()
    summary = run_session(session)
    wall = CLOCK() - t0
    return wall, float(summary["duration_s"]), session.ticks


def run_bare(game: str, seconds: float, seed: int) -> tuple[float, float, int]:
    """The game's own loop: player -> device physics -> level step -> adaptation laws.

    No safety wrapper, no recorder, no session bookkeeping. A level with
    ``wants_batches`` steps on the device's batch of every sample since the
    last tick (``step_batch``), as the session steps it.
    """
    spec = levels_base.get(game)
    config = spec.default_config()
    level = spec.make_model(config)
    level.reset(seed=seed)
    device = spec.make_device(config)
    device.open()
    player = None
    if spec.make_player is not None:
        player = spec.make_player(config, {})
        player.reset(np.random.default_rng(seed))
    engine = AdaptationEngine(
        spec.channel_specs(config), spec.make_laws(config, "training", np.random.default_rng(seed))
    )
    dt = 1.0 / spec.control_hz
    n = round(seconds * spec.control_hz)
    # a level that wants every sample since its last tick (emg-trigger) gets the
    # device's batch, as in the session: the same game work on both sides
    batched = bool(level.wants_batches) and isinstance(device, Batched)
    ran = 0
    t0 = CLOCK()
    for _ in range(n):
        ran += 1
        act = player.act(level.observation(), dt) if player is not None else None
        device.drive(level.human_effort(NO_INPUT, act))
        device.advance(dt)
        if batched:
            raw = device.read_batch()
            batch = SampleBatch(block=raw) if type(raw) is SampleBlock else SampleBatch(tuple(raw))
            result = level.step_batch(batch, NO_INPUT, engine.state, dt)
        else:
            result = level.step(device.read(), NO_INPUT, engine.state, dt)
        device.command(level.device_command())
        engine.update(result.perf, dt)
        if result.done:
            break
    wall = CLOCK() - t0
    device.close()
    return wall, ran * dt, ran


def run_private(game: str, seconds: float, seed: int) -> tuple[float, float, int]:
    """The private runner games used to keep (mirror-square's ``sim.py``, now deleted).

    Its loop, kept here as the yardstick of the one :class:`~game.runtime.session.Session`:
    player -> simulated device -> :class:`~devices.safety.SafetyLimits` read ->
    level step -> safety command -> adaptation engine, on a manual clock, with
    no pause/stale handling, scripts, events or recorder; the level's metrics
    at the end.
    """
    from devices.clock import ManualClock
    from devices.safety import SafetyLimits
    from game.runtime.options import SessionSeeds

    spec = levels_base.get(game)
    config = spec.default_config()
    seeds = SessionSeeds.from_seed(seed)  # the Session's streams: the same work, tick for tick
    clock = ManualClock()
    safety = SafetyLimits(spec.make_device(config), clock)
    safety.open()
    engine = AdaptationEngine(
        spec.channel_specs(config), spec.make_laws(config, "training", seeds.laws)
    )
    player = None
    if spec.make_player is not None:
        player = spec.make_player(config, {})
        player.reset(seeds.player)
    level = spec.make_model(config)
    level.reset(seed=seeds.level)
    sim = safety.unwrapped
    dt = 1.0 / spec.control_hz
    n = round(seconds * spec.control_hz)
    obs, act, effort = level.observation, (player.act if player else None), level.human_effort
    drive, advance, read, step = sim.drive, sim.advance, safety.read, level.step
    command, dcmd, update = safety.command, level.device_command, engine.update
    events: list[tuple[float, str, dict]] = []
    trial = argparse.Namespace(ticks=0)  # the deleted runner's Trial bookkeeping
    t0 = CPU()
    for k in range(1, n + 1):
        clock.advance(dt)
        drive(effort(NO_INPUT, act(obs(), dt) if act else None))
        advance(dt)
        sample = read()
        res = step(sample, NO_INPUT, engine.state, dt)
        command(dcmd())
        update(res.perf, dt)
        if res.events:
            t = k * dt
            events.extend((t, e.kind, dict(e.data)) for e in res.events)
        trial.ticks = k
        if res.done:
            break
    events.extend((trial.ticks * dt, kind, data) for kind, data in safety.drain_events())
    level.metrics()  # the deleted runner returned them too
    cpu = CPU() - t0
    ran = trial.ticks
    safety.close()
    return cpu, ran * dt, ran


def run_session_cpu(game: str, seconds: float, seed: int) -> tuple[float, float, int]:
    """(CPU s, session s, ticks) of an unrecorded Session with the virtual player."""
    from game.runtime.build import headless_session

    session = headless_session(game, seed=seed, seconds=seconds, player={})
    t0 = CPU()
    summary = run_session(session)
    return CPU() - t0, float(summary["duration_s"]), session.ticks


def compare_private_runner(game: str, seconds: float, seed: int, repeats: int = 5) -> None:
    """The same ``seconds`` of ``game`` through the private runner and the Session, unrecorded.

    CPU time of this process (on a shared machine less disturbed than wall
    time); the two alternate ``repeats`` times and the best of each counts.
    Prints both and their per-tick ratio.
    """
    private, session = [], []
    for _ in range(repeats):
        private.append(run_private(game, seconds, seed))
        session.append(run_session_cpu(game, seconds, seed))
    best_p = min(private, key=lambda r: r[0] / max(r[2], 1))
    best_s = min(session, key=lambda r: r[0] / max(r[2], 1))
    print(f"{game}: private runner vs Session, {seconds:g} s, unrecorded, CPU, best of {repeats}:")
    print(row("private runner (sim.py loop)", *best_p))
    print(row("Session (no recorder)", *best_s))
    per_p = best_p[0] / max(best_p[2], 1)
    per_s = best_s[0] / max(best_s[2], 1)
    print(f"  Session / private runner: {per_s / per_p:.3f} (per tick)")


def row(label: str, wall: float, sim_s: float, ticks: int) -> str:
    rtf = sim_s / wall if wall > 0 else float("inf")
    us = 1e6 * wall / max(ticks, 1)
    return f"  {label:<28} {rtf:9.1f}x  {us:8.1f} µs/tick  ({sim_s:.0f} s in {wall:.2f} s)"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=900.0, help="session time per run, s")
    p.add_argument("--game", action="append", help="only these games (default: all real ones)")
    p.add_argument("--no-record", action="store_true", help="run without the session store")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument(
        "--clock",
        choices=("wall", "cpu"),
        default="wall",
        help="time the runs in wall time (default) or in CPU time of this process, which a"
        " loaded machine disturbs less (the real-time factors are then of CPU time)",
    )
    p.add_argument(
        "--repeat",
        type=int,
        default=1,
        help="runs of each figure, interleaved (no-op, bare, full); the fastest counts",
    )
    p.add_argument(
        "--compare-seconds",
        type=float,
        default=120.0,
        help="session time of the private-runner vs Session comparison (mirror-square), s",
    )
    args = p.parse_args(argv)
    if args.repeat < 1:
        p.error("--repeat must be >= 1")
    global CLOCK
    CLOCK = time.process_time if args.clock == "cpu" else time.perf_counter
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=1)
    except ImportError:
        pass
    games = args.game or sorted(levels_base.registered())
    if "mirror-square" in games and args.compare_seconds > 0:
        compare_private_runner("mirror-square", args.compare_seconds, args.seed)
    if not games:
        print("no real levels are registered yet; only the no-op baseline runs")
    rates = sorted({levels_base.get(g).control_hz for g in games} or {600, 240})
    with tempfile.TemporaryDirectory() as tmp:
        db = None if args.no_record else Path(tmp) / "bench.db"
        print(
            f"headless sessions of {args.seconds:g} s, recorder {'off' if db is None else 'on'},"
            f" {args.clock} time, fastest of {args.repeat}"
        )
        base: dict[int, tuple[float, float, int]] = {}
        bare: dict[str, tuple[float, float, int]] = {}
        full: dict[str, tuple[float, float, int]] = {}

        def best(
            old: tuple[float, float, int] | None, new: tuple[float, float, int]
        ) -> tuple[float, float, int]:
            if old is None or new[0] / max(new[2], 1) < old[0] / max(old[2], 1):
                return new
            return old

        for _ in range(args.repeat):  # interleaved, so that a busy minute hits every figure
            for hz in rates:
                name = noop_spec(hz).name
                noop_run = run_full(name, min(args.seconds, 120.0), db, args.seed)
                base[hz] = best(base.get(hz), noop_run)
            for game in games:
                bare[game] = best(bare.get(game), run_bare(game, args.seconds, args.seed))
                full[game] = best(full.get(game), run_full(game, args.seconds, db, args.seed))
        print("baseline (no-op level and device, full session machinery):")
        base_us: dict[int, float] = {}
        for hz in rates:
            wall, sim_s, ticks = base[hz]
            base_us[hz] = 1e6 * wall / max(ticks, 1)
            print(row(f"noop @ {hz} Hz", wall, sim_s, ticks))
        for game in games:
            spec = levels_base.get(game)
            print(f"{game} @ {spec.control_hz} Hz:")
            wall_b, sim_b, ticks_b = bare[game]
            print(row("bare game loop (+ laws)", wall_b, sim_b, ticks_b))
            wall, sim_s, ticks = full[game]
            print(row("full session", wall, sim_s, ticks))
            rtf = sim_s / wall if wall > 0 else float("inf")
            over = 1e6 * (wall / max(ticks, 1) - wall_b / max(ticks_b, 1))
            noop = base_us[spec.control_hz]
            print(
                f"  safety + recorder + session: {over:.1f} µs/tick, {over / noop:.2f}x the"
                f" no-op session's {noop:.1f} µs/tick (target <= 1.5x); "
                f"{'meets' if rtf >= TARGET_RTF else 'MISSES'} the {TARGET_RTF:.0f}x target"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
