"""``python main.py play GAME``: options to a session, the session (window or headless),
its summary.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING, Any  # Any: JSON-like summaries and parameter values

from game.cli.parser import EXIT_OK, PROG, UsageError, device_names, one_line, split_pairs
from game.cli.records import read_db

if TYPE_CHECKING:
    from game.runtime.options import SessionOptions


def _play_options(args: argparse.Namespace) -> SessionOptions:
    from devices.registry import LEGACY_INPUT_DEVICES
    from game.runtime.options import SessionOptions, parse_input, parse_options, parse_player
    from levels import base as levels_base

    try:
        levels_base.get(args.game)
    except KeyError as exc:
        raise UsageError(str(exc.args[0])) from None
    name, _, dev_opts = args.device.partition(":")
    names = device_names()
    if name not in names:
        raise UsageError(f"unknown device {name!r}; valid devices: {', '.join(names)}")
    if args.render and not args.headless:
        raise UsageError("--render draws off-screen and needs --headless")
    if args.subject is not None:
        # the form only: a stored subject may predate the pseudonymity rule, and a
        # new one is checked in full by 'subjects add'
        from game.store import check_subject_id_syntax

        try:
            check_subject_id_syntax(args.subject)
        except ValueError as exc:
            raise UsageError(f"--subject: {exc}") from None
    parse_player(args.player)  # SessionError -> usage error
    parse_input(args.input)
    if name in LEGACY_INPUT_DEVICES and args.input is None:
        print(
            f"note: --device {name} means the simulated device played with the {name} "
            f"only; it is now written --input {name} (with the default --device sim)",
            file=sys.stderr,
        )
    return SessionOptions(
        game=args.game,
        device=name,
        subject=args.subject,
        protocol=args.protocol,
        seed=args.seed,
        db=args.db,
        config_file=args.config,
        overrides=split_pairs(args.overrides),
        player=args.player,
        seconds=args.seconds,
        script=args.script,
        record=not args.no_record,
        device_options=parse_options(dev_opts, f"--device {name}"),
        input=args.input,
    )


#: the keys of ``play --json``, in this order (docs/cli.md); ``frame_ms`` only when drawn
JSON_KEYS: tuple[str, ...] = (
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
)


def json_summary(summary: dict[str, Any]) -> dict[str, Any]:
    """The ``--json`` object: exactly :data:`JSON_KEYS`, plus ``frame_ms`` with ``median``
    and ``p99`` (ms) whenever frames were drawn."""
    out = {key: summary.get(key) for key in JSON_KEYS}
    frame_ms = summary.get("frame_ms")
    if frame_ms:
        out["frame_ms"] = {"median": frame_ms["median"], "p99": frame_ms["p99"]}
    return out


def _print_summary(summary: dict[str, Any], as_json: bool) -> None:
    if as_json:
        print(json.dumps(json_summary(summary), allow_nan=False))
    else:
        print(_human_summary(summary))


def _human_summary(s: dict[str, Any]) -> str:
    """The plain summary: rounded numbers with their units, the game's names for its
    metrics (``LevelSpec.metrics``), one line per element of a dict, file names instead
    of paths; ``--json`` has every value in full."""
    from game.programs.progress import format_metric, metric_rows
    from levels.base import find

    spec = find(s.get("game"))
    rtf = s.get("realtime_factor")
    sid = s.get("session_id")
    head = f"session {sid}" if sid is not None else "session (not recorded)"
    info = spec.metric("score") if spec is not None else None
    metrics = s.get("metrics") or {}
    score = format_metric(float(s["score"]), info) or "–"
    if info is not None and info.needs and not metrics.get(info.needs):
        score = f"– (no {info.needs} completed)"
    label = spec.score_label if spec is not None else "score"
    unit = ""
    if info is not None and info.unit and score[:1] != "–" and info.unit not in label:
        unit = f" {info.unit}"
    if "(" in label:  # the game's name for its score says what it counts
        unit = ""
    lines = [
        f"{head} {s['status']}: {s['game']}, seed {s['seed']}, {s['duration_s']:.1f} s "
        f"in {s['wall_s']:.2f} s" + (f" ({rtf:.0f}x real time)" if rtf else ""),
        f"{label}: {score}{unit}; {s['samples']} samples",
    ]
    if "frame_ms" in s:
        fm = s["frame_ms"]
        lines.append(f"frames {fm['frames']}: median {fm['median']:.2f} ms, p99 {fm['p99']:.2f} ms")
    names = list(spec.key_metrics) if spec is not None else []
    if spec is not None:
        names += [m.name for m in spec.metrics if m.name not in names and m.name != "score"]
    for row_label, text in metric_rows(metrics, names or (), spec):
        lines.append(f"  {row_label}: {_no_path(text)}")
    return "\n".join(lines)


def _no_path(text: str) -> str:
    """A file's name in place of a path (the summary shows no folders of this machine)."""
    if "/" in text or "\\" in text:
        return text.replace("\\", "/").rstrip("/").rsplit("/", 1)[-1]
    return text


def _saved_values(game: str) -> dict[str, Any]:
    """The game's values from the per-user settings file; a broken file only warns."""
    from game.runtime.settings import SettingsError, UserSettings
    from levels import base as levels_base

    settings = UserSettings.load()
    if settings.error is not None:
        print(f"{PROG}: warning: {settings.error}", file=sys.stderr)
        return {}
    try:
        return settings.game_values(levels_base.get(game))
    except SettingsError as exc:
        print(f"{PROG}: warning: saved settings not used: {one_line(exc)}", file=sys.stderr)
        return {}


def _preset_values(args: argparse.Namespace) -> dict[str, Any]:
    """The subject's preset for the game (``preset set``), parsed; {} without a subject."""
    if args.subject is None or (args.no_record and args.db is None):
        return {}
    from game.programs.presets import subject_values
    from levels import base as levels_base

    try:
        store = read_db(args)  # only reads: a missing database has no presets
    except Exception:  # the session itself reports a database it cannot open
        return {}
    try:
        return subject_values(store, args.subject, levels_base.get(args.game))
    finally:
        store.close()


def cmd_play(args: argparse.Namespace) -> int:
    options = _play_options(args)
    if not args.headless:
        from game.ui.app import run_play

        options.saved_values = {**_saved_values(args.game), **_preset_values(args)}
        # the summary of the windowed session, printed once the window has closed
        summaries: list[dict[str, Any]] = []
        try:
            console = getattr(args, "console", None)
            if not args.json:
                return int(run_play(options, console=console) or 0)
            code = int(run_play(options, report=summaries.append, console=console) or 0)
        except KeyError as exc:  # raised while the session is built, before any window
            raise UsageError(one_line(exc)) from None
        if summaries:
            _print_summary(summaries[-1], True)
        return code
    from game.runtime.build import build_session, run_session

    options.saved_values = {**options.saved_values, **_preset_values(args)}
    try:
        session = build_session(options, headless=True)
    except KeyError as exc:  # e.g. a backend option naming an unknown session
        raise UsageError(one_line(exc)) from None
    summary = run_session(session, render=args.render, on_notice=_print_notice)
    _print_summary(summary, args.json)
    return EXIT_OK


def _print_notice(message: str) -> None:
    """A device's announcement during a headless run (the window shows it on screen)."""
    print(f"{PROG}: note: {message}", file=sys.stderr, flush=True)
