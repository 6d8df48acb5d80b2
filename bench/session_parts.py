"""Where a recorded headless session's tick goes: time per part, measured inside the Session.

    python bench/session_parts.py [--game NAME ...] [--seconds S] [--clock cpu|wall]

Runs ``bench/headless.py``'s recorded session (the game's virtual player, a
temporary database) with each per-tick call the Session makes wrapped in a
timer: the device's ``drive`` and ``advance``, the safety gate's ``read`` (or
``read_batch``), ``drain_events`` and ``command``, the level's
``observation``, ``human_effort``, ``step`` (or ``step_batch``) and
``device_command``, the player's ``act``, the engine's ``update``, the
recorder's ``record``, the clock; inside the gate's, the simulated device's
``read`` and ``command`` (listed indented). What is left is the session loop itself
(and the commits at the end of the run). The wrapper's own cost, measured
first, is taken off each call, so the parts add up to the unwrapped tick
within the timer's noise. Names of the no-op baseline: ``noop120``,
``noop240``, ``noop300``, ``noop480``.

Figures to read, not a timed test: on a shared machine CPU time
(``--clock cpu``, the default) is the steadier of the two, and the shares
matter more than the absolute values.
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
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import headless  # noqa: E402  (bench/headless.py: the no-op baseline levels)

from devices.base import unwrap  # noqa: E402
from game.runtime.build import build_session, run_session  # noqa: E402
from game.runtime.options import SessionOptions  # noqa: E402
from levels import base as levels_base  # noqa: E402

#: the Session's bound per-tick callables (``Session._hot``), in its order
HOT = ("clock", "drive", "advance", "gate.read", "gate.events", "gate.command", "engine.update")
LEVEL = ("observation", "human_effort", "step", "step_batch", "device_command")
#: label prefix of the calls timed inside another part (the simulated device behind the gate)
NESTED = "  in gate: "


class Timers:
    """Accumulated ns per label; ``wrap`` returns a timed stand-in of a callable."""

    def __init__(self, clock: Callable[[], int]) -> None:
        self.clock = clock
        self.ns: dict[str, int] = {}
        self.calls: dict[str, int] = {}

    def wrap(self, label: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        clock, ns, calls = self.clock, self.ns, self.calls
        ns.setdefault(label, 0)
        calls.setdefault(label, 0)

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                ns[label] += clock() - t0
                calls[label] += 1

        return timed


def wrapper_cost(clock: Callable[[], int], n: int = 100_000) -> tuple[float, float]:
    """(ns inside, ns outside the timed span) per call of a wrapped no-op."""
    timers = Timers(clock)
    fn = timers.wrap("x", lambda: None)
    t0 = clock()
    for _ in range(n):
        fn()
    total = (clock() - t0) / n
    inside = timers.ns["x"] / n
    bare = clock()
    for _ in range(n):
        (lambda: None)()
    call = (clock() - bare) / n
    return max(inside - call, 0.0), max(total - inside, 0.0)


def level_name(game: str) -> str:
    if game.startswith("noop") and game[4:].isdigit():
        return headless.noop_spec(int(game[4:])).name
    return game


def measure(game: str, seconds: float, seed: int, clock: Callable[[], int]) -> None:
    name = level_name(game)
    spec = levels_base.get(name)
    inside, outside = wrapper_cost(clock)
    with tempfile.TemporaryDirectory() as tmp:
        db = Path(tmp) / "parts.db"
        headless.run_full(name, 2.0, db, seed)  # imports, caches, compiled kernels
        options = SessionOptions(
            game=name,
            seed=seed,
            seconds=seconds,
            db=db,
            record=True,
            player="virtual" if spec.make_player is not None else None,
        )
        session = build_session(options)
        timers = Timers(clock)
        session._hot = tuple(
            fn if fn is None or label is None else timers.wrap(label, fn)
            for label, fn in zip((*HOT, None), session._hot, strict=False)
        )
        level = session.level
        for meth in LEVEL:
            if hasattr(level, meth):
                setattr(level, meth, timers.wrap(f"level.{meth}", getattr(level, meth)))
        if session.player is not None:
            session.player.act = timers.wrap("player.act", session.player.act)
        if session.recorder is not None:
            session.recorder.record = timers.wrap("recorder.record", session.recorder.record)
        if hasattr(session, "_read_batch"):
            session._read_batch = timers.wrap("gate.read_batch", session._read_batch)
        inner = unwrap(session.device)  # the gate calls these: their time is inside the gate's
        if inner is not session.device:
            for meth in ("read", "command"):
                setattr(inner, meth, timers.wrap(f"{NESTED}device.{meth}", getattr(inner, meth)))
        t0 = clock()
        run_session(session)
        total = clock() - t0
        ticks = max(session.ticks, 1)
    n_calls = sum(timers.calls.values())
    parts = {k: v - inside * timers.calls[k] for k, v in timers.ns.items() if timers.calls[k]}
    top = sum(v for k, v in timers.ns.items() if not k.startswith(NESTED))
    rest = total - top - outside * n_calls
    untimed = total - (inside + outside) * n_calls
    print(f"{game} @ {spec.control_hz} Hz: {ticks} ticks, {untimed / 1e3 / ticks:.1f} µs/tick")
    for label, v in sorted(parts.items(), key=lambda kv: -kv[1]):
        us = v / 1e3 / ticks
        print(f"  {label:<22} {us:7.2f} µs/tick  {100 * v / untimed:5.1f} %")
    print(f"  {'session loop, commits':<22} {rest / 1e3 / ticks:7.2f} µs/tick  "
          f"{100 * rest / untimed:5.1f} %")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--game", action="append", help="games (default: noop300, tunnels, ...)")
    p.add_argument("--seconds", type=float, default=60.0, help="session time per game, s")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--clock", choices=("cpu", "wall"), default="cpu")
    args = p.parse_args(argv)
    clock = time.process_time_ns if args.clock == "cpu" else time.perf_counter_ns
    games = args.game or ["noop300", "tunnels", "noop240", "mirror-square", "noop120"]
    for game in games:
        measure(game, args.seconds, args.seed, clock)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
