"""Command line: ``python main.py [COMMAND ...]`` (see docs/cli.md).

Commands::

    (none)                      open the window with the main menu
    play GAME [options]         play one session (window, or --headless)
    sessions [--subject ID]     list recorded sessions
    export SESSION_ID --out DIR write a session as CSV
    subjects add ID | list      manage pseudonymous subjects
    check GAME                  check a game against the level contract
    db check [--db PATH]        full integrity check of the session database
    emg evaluate --train DIR [DIR ...] --test DIR
                                cross-session evaluation of the EMG pipeline

Exit codes: 0 success, 1 the run failed (e.g. the database cannot be opened;
``check``: the game has problems), 2 bad arguments or a damaged database (a
one-line message on stderr), 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from game.runtime.settings import CONSOLE_MODES

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
PROG = "main.py"


class UsageError(Exception):
    """A bad argument; reported as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error message and no usage dump."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: {message} (see '{self.prog} --help')")


def limit_blas_threads() -> None:
    """One BLAS thread in the app process (numpy and scipy each carry an OpenBLAS).

    main.py sets ``OPENBLAS_NUM_THREADS`` & co. before numpy loads; this also
    caps the pools of libraries already loaded (e.g. when embedded elsewhere).
    """
    import numpy  # noqa: F401  (load its OpenBLAS so that threadpoolctl sees it)

    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # the environment variables still apply
        return
    threadpool_limits(limits=1)


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text!r}")
    return v


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if not 0 <= v < 2**63:
        raise argparse.ArgumentTypeError(f"must be in [0, 2**63 - 1], got {v}")
    return v


def _session_id(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a session number, got {text!r}") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"session numbers start at 1, got {v}")
    return v


CONSOLE_HELP = (
    "therapist console: window (a second window, default where the video driver has one), "
    "overlay (a side panel on F2) or off"
)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog=PROG,
        description="Adaptive robot-assisted motor training games. "
        "Without a command, opens the main menu.",
    )
    p.add_argument("--db", type=Path, help="session database (default: per-user data dir)")
    p.add_argument("--fullscreen", action="store_true", help="start the menu in fullscreen")
    p.add_argument("--console", choices=CONSOLE_MODES, default=None, help=CONSOLE_HELP)
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    play = sub.add_parser("play", help="play one session", description="Play one session.")
    play.add_argument(
        "game", metavar="GAME", help="game name; an unknown name lists the valid ones"
    )
    play.add_argument(
        "--device",
        default="sim",
        metavar="NAME",
        help="device: sim (default), udp, lsl, replay; backend options as "
        "NAME:key=value,... (e.g. replay:session=3). keyboard, mouse and gamepad still "
        "work here (the simulated device played with that input only); prefer --input",
    )
    play.add_argument(
        "--input",
        metavar="SOURCE",
        help="human input that may play: keyboard, mouse, gamepad or all (default), "
        "or several joined by + (e.g. keyboard+gamepad)",
    )
    play.add_argument("--subject", metavar="ID", help="pseudonymous subject ID (must exist)")
    play.add_argument(
        "--protocol",
        choices=("training", "evaluation"),
        default="training",
        help="training: the adaptation laws run (default); evaluation: the game's test protocol",
    )
    play.add_argument("--seed", type=_seed, metavar="N", help="session seed (default: random)")
    play.add_argument(
        "--db", type=Path, metavar="PATH", default=argparse.SUPPRESS, help="session database"
    )
    play.add_argument("--config", type=Path, metavar="FILE.toml", help="level parameter file")
    play.add_argument("--headless", action="store_true", help="no window; run as fast as possible")
    play.add_argument(
        "--player",
        metavar="virtual[:key=value,...]",
        help="let the game's virtual player play (e.g. virtual:skill=0.3)",
    )
    play.add_argument(
        "--seconds", type=_positive_float, metavar="S", help="stop after S s of session time"
    )
    play.add_argument(
        "--set",
        dest="overrides",
        action="extend",
        nargs="+",
        default=[],
        metavar="NAME=VALUE",
        help="override a level or adaptation parameter (see docs/cli.md)",
    )
    play.add_argument("--script", type=Path, metavar="FILE", help="scripted playthrough (TOML)")
    play.add_argument(
        "--render", action="store_true", help="with --headless: draw every frame off-screen"
    )
    play.add_argument(
        "--json", action="store_true", help="print the summary as one JSON object at the end"
    )
    play.add_argument("--no-record", action="store_true", help="do not write to the database")
    play.add_argument(
        "--console",
        choices=CONSOLE_MODES,
        default=argparse.SUPPRESS,
        help=CONSOLE_HELP,
    )

    sessions = sub.add_parser("sessions", help="list recorded sessions")
    sessions.add_argument("--subject", metavar="ID", help="only this subject's sessions")
    sessions.add_argument("--db", type=Path, metavar="PATH", default=argparse.SUPPRESS)
    sessions.add_argument("--json", action="store_true", help="print a JSON list")

    export = sub.add_parser(
        "export", help="write one session as CSV files, or render it as a video"
    )
    export.add_argument("session_id", type=_session_id, metavar="SESSION_ID")
    export.add_argument("--out", type=Path, metavar="DIR", help="CSV output directory")
    export.add_argument(
        "--video", type=Path, metavar="FILE.mp4", help="render the session off-screen to a video"
    )
    export.add_argument(
        "--size", default="1280x720", metavar="WxH", help="video frame size (default 1280x720)"
    )
    export.add_argument("--fps", type=int, default=30, metavar="N", help="video frame rate")
    export.add_argument("--no-traces", action="store_true", help="video: no adaptation-trace panel")
    export.add_argument("--db", type=Path, metavar="PATH", default=argparse.SUPPRESS)
    export.add_argument(
        "--with-free-text",
        action="store_true",
        help="keep free text that a setting allowed to be stored (left out by default)",
    )

    report = sub.add_parser(
        "report",
        help="write a subject's printable PDF report",
        description="A printable PDF: the plan and its adherence, per-session metrics, "
        "progress charts per condition, adaptation traces, therapist notes.",
    )
    report.add_argument("--subject", metavar="ID", required=True)
    report.add_argument("--out", type=Path, metavar="FILE.pdf", help="default: report-ID.pdf here")
    report.add_argument("--db", type=Path, metavar="PATH", default=argparse.SUPPRESS)

    plan = sub.add_parser("plan", help="session plans: list, assign, show, run")
    psub = plan.add_subparsers(dest="action", metavar="ACTION", parser_class=_Parser)
    psub.required = True
    psub.add_parser("list", help="the shipped plans")
    assign = psub.add_parser("assign", help="give a subject a plan (shipped name or TOML file)")
    assign.add_argument("plan", metavar="PLAN")
    assign.add_argument("--subject", metavar="ID", required=True)
    assign.add_argument("--db", type=Path, metavar="PATH", default=argparse.SUPPRESS)
    show = psub.add_parser("show", help="a subject's plan, today's steps and adherence")
    show.add_argument("--subject", metavar="ID", required=True)
    show.add_argument("--db", type=Path, metavar="PATH", default=argparse.SUPPRESS)
    prun = psub.add_parser(
        "run", help="run today's plan steps headless (resumes at an interrupted step)"
    )
    prun.add_argument("--subject", metavar="ID", required=True)
    prun.add_argument("--player", default="virtual", metavar="KIND[:k=v,...]")
    prun.add_argument("--seed", type=_seed, metavar="N", help="step k gets seed N+k")
    prun.add_argument("--all-days", action="store_true", help="every remaining plan day")
    prun.add_argument("--db", type=Path, metavar="PATH", default=argparse.SUPPRESS)

    preset = sub.add_parser("preset", help="a subject's saved settings per game, with history")
    prsub = preset.add_subparsers(dest="action", metavar="ACTION", parser_class=_Parser)
    prsub.required = True
    pset = prsub.add_parser("set", help="change parameters of the subject's preset")
    pset.add_argument("game", metavar="GAME")
    pset.add_argument("--subject", metavar="ID", required=True)
    pset.add_argument("values", nargs="+", metavar="NAME=VALUE")
    pset.add_argument("--db", type=Path, metavar="PATH", default=argparse.SUPPRESS)
    pshow = prsub.add_parser("show", help="the preset and its history of changes")
    pshow.add_argument("game", metavar="GAME")
    pshow.add_argument("--subject", metavar="ID", required=True)
    pshow.add_argument("--db", type=Path, metavar="PATH", default=argparse.SUPPRESS)

    subjects = sub.add_parser("subjects", help="add or list pseudonymous subjects")
    ssub = subjects.add_subparsers(dest="action", metavar="ACTION", parser_class=_Parser)
    ssub.required = True
    add = ssub.add_parser("add", help="add a subject (a code such as S014, never a name)")
    add.add_argument("subject_id", metavar="ID")
    add.add_argument("--db", type=Path, metavar="PATH", default=argparse.SUPPRESS)
    lst = ssub.add_parser("list", help="list subjects")
    lst.add_argument("--db", type=Path, metavar="PATH", default=argparse.SUPPRESS)

    check = sub.add_parser(
        "check",
        help="check a game against the level contract",
        description="Check a game against the level contract (levels/checker.py): "
        "prints one problem per line; nothing and exit 0 when the game is clean.",
    )
    check.add_argument(
        "game", metavar="GAME", help="game name; an unknown name lists the valid ones"
    )

    study = sub.add_parser(
        "study",
        help="run an in-silico study of virtual subjects (docs/studies.md)",
        description="Run an in-silico study: a cohort of virtual subjects through a schedule.",
    )
    study.add_argument("spec", type=Path, metavar="SPEC.toml")
    study.add_argument("--out", type=Path, metavar="DIR", help="output folder (NAME-study)")
    study.add_argument("--workers", type=_workers, metavar="N", help="local worker processes")
    study.add_argument(
        "--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, tcp://HOST:8786"
    )
    study.add_argument("--resume", action="store_true", help="skip subjects already finished")
    study.add_argument("--subjects", type=_workers, metavar="N", help="subjects per group")
    study.add_argument(
        "--duration-scale", type=_scale, default=1.0, metavar="F",
        help="multiply every session's duration by F, 0 < F <= 1",
    )  # fmt: skip
    study.add_argument("--quiet", action="store_true", help="no progress line")
    db = sub.add_parser("db", help="check the session database")
    dsub = db.add_subparsers(dest="action", metavar="ACTION", parser_class=_Parser)
    dsub.required = True
    check = dsub.add_parser(
        "check", help="full integrity check (read-only); exit 2 when the file is damaged"
    )
    check.add_argument("--db", type=Path, metavar="PATH", default=argparse.SUPPRESS)
    emg = sub.add_parser("emg", help="EMG decoding tools")
    esub = emg.add_subparsers(dest="action", metavar="ACTION", parser_class=_Parser)
    esub.required = True
    ev = esub.add_parser(
        "evaluate",
        help="train on session folders, test on another",
        description="Train the EMG pipeline on the --train session folders "
        "(<participant>-<session>/ with 0.txt, 1.txt, 2.txt) and test it on --test.",
    )
    ev.add_argument("--train", type=Path, nargs="+", required=True, metavar="DIR")
    ev.add_argument("--test", type=Path, required=True, metavar="DIR")
    ev.add_argument("--classifier", metavar="NAME", help="classifier (default: the pipeline's)")
    ev.add_argument("--json", action="store_true", help="print one JSON object")
    return p


def _workers(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 1 <= n <= 10_000:
        raise argparse.ArgumentTypeError(f"{n} is not in [1, 10000]")
    return n


def _scale(text: str) -> float:
    try:
        f = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (0.0 < f <= 1.0):
        raise argparse.ArgumentTypeError(f"{f:g} is not in (0, 1]")
    return f


def _split_pairs(pairs: Sequence[str]) -> dict[str, str]:
    """``--set NAME=VALUE`` arguments -> ``{NAME: VALUE}`` (the one key=value rule)."""
    from game.runtime.options import parse_pair

    try:
        return dict(parse_pair(pair, "--set") for pair in pairs)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _device_names() -> tuple[str, ...]:
    from devices.registry import DEVICE_NAMES

    return tuple(DEVICE_NAMES)


def _play_options(args: argparse.Namespace) -> Any:
    from devices.registry import INPUT_SOURCES as LEGACY_INPUT_DEVICES
    from game.runtime.options import SessionOptions, parse_input, parse_options, parse_player
    from levels import base as levels_base

    try:
        levels_base.get(args.game)
    except KeyError as exc:
        raise UsageError(str(exc.args[0])) from None
    name, _, dev_opts = args.device.partition(":")
    names = _device_names()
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
        overrides=_split_pairs(args.overrides),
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
    rtf = s.get("realtime_factor")
    sid = s.get("session_id")
    head = f"session {sid}" if sid is not None else "session (not recorded)"
    lines = [
        f"{head} {s['status']}: {s['game']}, seed {s['seed']}, {s['duration_s']:.1f} s "
        f"in {s['wall_s']:.2f} s" + (f" ({rtf:.0f}x real time)" if rtf else ""),
        f"score {s['score']:.1f}, {s['samples']} samples",
    ]
    if "frame_ms" in s:
        fm = s["frame_ms"]
        lines.append(f"frames {fm['frames']}: median {fm['median']:.2f} ms, p99 {fm['p99']:.2f} ms")
    for key, value in (s.get("metrics") or {}).items():
        lines.append(f"  {key}: {value}")
    return "\n".join(lines)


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
        print(f"{PROG}: warning: saved settings not used: {_one_line(exc)}", file=sys.stderr)
        return {}


def _preset_values(args: argparse.Namespace) -> dict[str, Any]:
    """The subject's preset for the game (``preset set``), parsed; {} without a subject."""
    if args.subject is None or (args.no_record and args.db is None):
        return {}
    from game.programs.presets import subject_values
    from levels import base as levels_base

    try:
        store = _open_store(args)
    except Exception:  # the session itself reports a database it cannot open
        return {}
    try:
        return subject_values(store, args.subject, levels_base.get(args.game))
    finally:
        store.close()


def _cmd_play(args: argparse.Namespace) -> int:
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
            raise UsageError(_one_line(exc)) from None
        if summaries:
            _print_summary(summaries[-1], True)
        return code
    from game.runtime.build import build_session, run_session

    options.saved_values = {**options.saved_values, **_preset_values(args)}
    try:
        session = build_session(options)
    except KeyError as exc:  # e.g. a backend option naming an unknown session
        raise UsageError(_one_line(exc)) from None
    _print_summary(run_session(session, render=args.render), args.json)
    return EXIT_OK


def _open_store(args: argparse.Namespace, read_only: bool | None = False) -> Any:
    """The ``--db`` store; ``read_only=None`` opens a file that cannot be written read-only."""
    from game.store import SessionStore, default_db_path

    return SessionStore(args.db if args.db is not None else default_db_path(), read_only=read_only)


def _cmd_db(args: argparse.Namespace) -> int:
    """``db check``: the full ``PRAGMA integrity_check``, without writing to the file."""
    from game.store import SessionStore, default_db_path

    path = args.db if args.db is not None else default_db_path()
    if not Path(path).is_file():
        raise UsageError(f"no session database at {path}")
    store = SessionStore(path, read_only=True, check="full")  # damaged: CorruptStoreError
    try:
        n_sessions = len(store.list_sessions())
        schema = store.schema_version
    finally:
        store.close()
    print(f"{path}: ok (schema {schema}, {n_sessions} sessions, {Path(path).stat().st_size} bytes)")
    return EXIT_OK


def _cmd_sessions(args: argparse.Namespace) -> int:
    if args.subject is not None:
        from game.store import check_subject_id_syntax

        try:
            check_subject_id_syntax(args.subject)
        except ValueError as exc:
            raise UsageError(f"--subject: {_one_line(exc)}") from None
    store = _open_store(args, read_only=None)
    try:
        rows = store.list_sessions(args.subject)
    finally:
        store.close()
    if args.json:
        print(json.dumps(rows, default=str))
        return EXIT_OK
    if not rows:
        who = f" for subject {args.subject}" if args.subject else ""
        print(f"no sessions{who}")
        return EXIT_OK
    from game.programs.progress import format_local

    cols = ("id", "subject", "game", "device", "protocol", "status", "started", "dur s", "score")
    table = [cols]
    for r in rows:
        score = r.get("score")
        dur = r.get("duration_s")
        table.append(
            (
                str(r.get("id")),
                str(r.get("subject_id") or "-"),
                str(r.get("game")),
                str(r.get("device")),
                str(r.get("protocol")),
                str(r.get("status")),
                format_local(r.get("started_at"), "%Y-%m-%d %H:%M:%S")
                or str(r.get("started_at") or "")[:19],
                "-" if dur is None else f"{dur:.1f}",
                "-" if score is None else f"{score:.1f}",
            )
        )
    widths = [max(len(row[i]) for row in table) for i in range(len(cols))]
    for row in table:
        print("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip())
    return EXIT_OK


def _cmd_export(args: argparse.Namespace) -> int:
    if args.out is None and args.video is None:
        raise UsageError("export needs --out DIR (CSV files) or --video FILE.mp4")
    if args.out is not None:
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise UsageError(f"--out: {out} is a file; give a directory (it is created if missing)")
    size = _frame_size(args.size)
    if not 1 <= args.fps <= 120:
        raise UsageError(f"--fps must be in [1, 120], got {args.fps}")
    store = _open_store(args, read_only=None)
    try:
        try:
            store.get_session(args.session_id)
        except KeyError:
            raise UsageError(f"no session {args.session_id} in {store.path}") from None
        paths = (
            store.export_csv(args.session_id, args.out, free_text=args.with_free_text)
            if args.out is not None
            else []
        )
        db_path = store.path
    finally:
        store.close()
    for path in paths:
        print(path)
    if args.video is not None:
        from game.reports.video import VideoError, render_video

        try:
            info = render_video(
                db_path,
                args.session_id,
                args.video,
                size=size,
                fps=args.fps,
                traces=not args.no_traces,
            )
        except VideoError as exc:
            raise UsageError(_one_line(exc)) from None
        print(
            f"{info['path']}: {info['frames']} frames, {info['size'][0]}x{info['size'][1]} "
            f"at {info['fps']} fps, {info['duration_s']:.1f} s of session "
            f"rendered in {info['wall_s']:.1f} s"
        )
    return EXIT_OK


def _frame_size(text: str) -> tuple[int, int]:
    w, sep, h = str(text).lower().partition("x")
    try:
        size = (int(w), int(h)) if sep else None
    except ValueError:
        size = None
    if size is None or not (64 <= size[0] <= 7680 and 64 <= size[1] <= 4320):
        raise UsageError(f"--size must be WxH between 64x64 and 7680x4320, got {text!r}")
    return size[0] & ~1, size[1] & ~1  # codecs want even sizes


def _subject_arg(subject: str) -> str:
    from game.store import validate_subject_id

    try:
        return validate_subject_id(subject)
    except ValueError as exc:
        raise UsageError(f"--subject: {_one_line(exc)}") from None


def _known_subject(store: Any, subject: str) -> None:
    if not store.has_subject(subject):
        raise UsageError(f"unknown subject {subject!r}; add it with 'subjects add {subject}'")


def _cmd_report(args: argparse.Namespace) -> int:
    from game.reports.pdf import write_report

    subject = args.subject if _is_stored(args, args.subject) else _subject_arg(args.subject)
    out = args.out if args.out is not None else Path(f"report-{subject}.pdf")
    if out.exists() and out.is_dir():
        raise UsageError(f"--out: {out} is a directory; give a file name such as report.pdf")
    store = _open_store(args)
    try:
        _known_subject(store, subject)
        pages = write_report(store, subject, out)
    finally:
        store.close()
    print(f"{out}: report of {subject}, {pages} pages")
    return EXIT_OK


def _is_stored(args: argparse.Namespace, subject: str) -> bool:
    """An ID already in the database is used as stored (older, looser ID rules)."""
    store = _open_store(args)
    try:
        return isinstance(subject, str) and store.has_subject(subject)
    finally:
        store.close()


def _cmd_plan(args: argparse.Namespace) -> int:
    from game.programs import plans

    if args.action == "list":
        for name, path in plans.shipped_plans().items():
            plan = plans.load_plan(path)
            print(f"{name}: {plan.title} ({len(plan.steps)} steps over {plan.days} days)")
        return EXIT_OK
    subject = args.subject if _is_stored(args, args.subject) else _subject_arg(args.subject)
    if args.action == "assign":
        plan = plans.load_plan(args.plan)
        store = _open_store(args)
        try:
            store.assign_plan(subject, plan.name, plan.to_dict())
            state = plans.progress(store, subject)
        finally:
            store.close()
        assert state is not None
        print("\n".join(plans.describe(state)))
        return EXIT_OK
    if args.action == "show":
        store = _open_store(args)
        try:
            _known_subject(store, subject)
            state = plans.progress(store, subject)
        finally:
            store.close()
        if state is None:
            print(f"subject {subject} has no plan")
            return EXIT_OK
        print("\n".join(plans.describe(state)))
        today = state.today()
        if today:
            print(f"today (plan day {today[0].step.day}):")
            for s in today:
                print(f"  {s.index + 1}. {s.step.title()}: {s.status}")
        else:
            print("the plan is finished")
        return EXIT_OK
    from game.runtime.options import parse_player
    from game.store import default_db_path

    parse_player(args.player)
    db = args.db if args.db is not None else default_db_path()

    def said(step: Any, summary: dict[str, Any]) -> None:
        print(
            f"step {step.index + 1} ({step.step.title()}): session {summary.get('session_id')} "
            f"{summary.get('status')}, score {float(summary.get('score') or 0.0):.1f}",
            flush=True,
        )

    summaries = plans.run_today(
        db, subject, player=args.player, seed=args.seed, all_days=args.all_days, on_step=said
    )
    if not summaries:
        print("nothing to run: the plan is finished")
    return EXIT_OK if all(s.get("status") == "complete" for s in summaries) else EXIT_FAILED


def _cmd_preset(args: argparse.Namespace) -> int:
    from levels import base as levels_base

    try:
        spec = levels_base.get(args.game)
    except KeyError as exc:
        raise UsageError(str(exc.args[0])) from None
    subject = args.subject if _is_stored(args, args.subject) else _subject_arg(args.subject)
    store = _open_store(args)
    try:
        if args.action == "set":
            from game.programs.presets import save_subject_preset

            changes = _split_pairs(args.values)
            version = save_subject_preset(store, subject, spec, changes, source="cli")
            print(f"preset of {subject} in {spec.name}: version {version}")
        history = store.preset_history(subject, spec.name)
    finally:
        store.close()
    if not history:
        print(f"no preset of {subject} in {spec.name}: the game's defaults apply")
        return EXIT_OK
    from game.programs.progress import format_local

    for h in history:
        changed = ", ".join(f"{k}: {a!r} -> {b!r}" for k, (a, b) in h["changed"].items())
        print(f"v{h['seq']}  {format_local(h['changed_at'])}  {h['source']}  {changed or '-'}")
    print("current: " + (", ".join(f"{k}={v}" for k, v in history[-1]["values"].items()) or "-"))
    return EXIT_OK


def _cmd_subjects(args: argparse.Namespace) -> int:
    from game.store import check_subject_id_syntax, validate_subject_id

    if args.action == "add":
        try:
            check_subject_id_syntax(args.subject_id)
        except ValueError as exc:
            raise UsageError(_one_line(exc)) from None
    store = _open_store(args, read_only=False if args.action == "add" else None)
    try:
        if args.action == "add":
            if store.has_subject(args.subject_id):  # maybe stored under an older, looser rule
                print(f"subject {args.subject_id} already exists")
                return EXIT_OK
            try:
                validate_subject_id(args.subject_id)  # the one rule: not a name, not a date
            except ValueError as exc:
                raise UsageError(_one_line(exc)) from None
            store.add_subject(args.subject_id)
            print(f"subject {args.subject_id} added")
        else:
            for subject in store.list_subjects():
                print(subject)
    finally:
        store.close()
    return EXIT_OK


def _cmd_check(args: argparse.Namespace) -> int:
    from levels import base as levels_base

    try:
        levels_base.get(args.game)
    except KeyError as exc:
        raise UsageError(str(exc.args[0])) from None
    from game.runtime.checking import check_game

    problems = check_game(args.game)
    for problem in problems:
        print(problem)
    # a check that could not run (e.g. no pygame for the view) is said, not failed
    return EXIT_FAILED if any(not p.skipped for p in problems) else EXIT_OK

def _cmd_study(args: argparse.Namespace) -> int:
    from game.study.runner import run_study
    from game.study.spec import load_spec

    spec = load_spec(args.spec)
    if args.scheduler is not None and not args.scheduler.startswith(("tcp://", "tls://")):
        raise UsageError(f"--scheduler {args.scheduler!r}: expected tcp://HOST:PORT")
    out = args.out if args.out is not None else Path(f"{spec.name}-study")
    result = run_study(
        spec,
        out,
        workers=args.workers,
        scheduler=args.scheduler,
        resume=args.resume,
        n_per_group=args.subjects,
        duration_scale=args.duration_scale,
        show_progress=not args.quiet,
    )
    print(f"{result['subjects']} subjects, {result['sessions']} sessions -> {out}/report.md")
    for name, word in result["verdicts"].items():
        print(f"  beside the source, {name}: {word}")
    return EXIT_OK


def _cmd_emg(args: argparse.Namespace) -> int:
    from adaptation.emg.classifiers import CLASSIFIERS
    from adaptation.emg.evaluate import class_name, cross_session
    from adaptation.emg.pipeline import PipelineConfig
    from devices.emg_files import EmgFileError, read_session_dir

    config = PipelineConfig()
    if args.classifier is not None:
        if args.classifier not in CLASSIFIERS:
            raise UsageError(
                f"--classifier: unknown {args.classifier!r}; known: {', '.join(CLASSIFIERS)}"
            )
        config = PipelineConfig(classifier=args.classifier)
    try:
        train = [
            [(r.samples, r.labels) for r in read_session_dir(d, config.rate_hz)]
            for d in args.train
        ]
        test = [(r.samples, r.labels) for r in read_session_dir(args.test, config.rate_hz)]
        result = cross_session(train, test, config, timed=True)
    except (EmgFileError, ValueError) as exc:
        raise UsageError(_one_line(exc)) from None
    if args.json:
        print(json.dumps(result.as_json(), allow_nan=False))
        return EXIT_OK
    k = len(result.confusion)
    names = [class_name(i) for i in range(k)]
    lines = [
        f"classifier {result.classifier}, features {result.feature_set}: "
        f"balanced accuracy {result.balanced_accuracy:.3f} "
        f"({result.balanced_accuracy_unvoted:.3f} before the vote, "
        f"which adds {result.vote_latency_ms:.0f} ms)",
        "recall: " + ", ".join(f"{n} {v:.3f}" for n, v in result.recall.items()),
        "confusion (rows true, columns decided): " + " ".join(names),
    ]
    lines += [f"  {names[i]:>9s} " + " ".join(f"{v:6d}" for v in row)
              for i, row in enumerate(result.confusion)]  # fmt: skip
    dm = result.decision_ms
    lines.append(
        f"windows {result.windows}; decision time per window: median {dm.get('median', 0):.3f} ms,"
        f" p99 {dm.get('p99', 0):.3f} ms"
    )
    print("\n".join(lines))
    return EXIT_OK


def _usage_errors() -> tuple[type[BaseException], ...]:
    """Errors that mean "bad argument": refused parameters, files, options."""
    from devices.registry import DeviceOptionError
    from game.programs.plans import PlanError
    from game.runtime.options import SessionError
    from game.runtime.script import ScriptError
    from game.runtime.settings import SettingsError
    from game.store import CorruptStoreError, SubjectIdError
    from game.study.spec import StudySpecError
    from levels.params import ParameterError

    errors: list[type[BaseException]] = [
        ScriptError,
        SessionError,
        SettingsError,
        ParameterError,
        DeviceOptionError,
        SubjectIdError,
        StudySpecError,
        CorruptStoreError,  # a damaged database: refused untouched, like a bad file argument
        PlanError,
    ]
    return tuple(errors)


def _one_line(exc: BaseException) -> str:
    text = str(exc.args[0]) if isinstance(exc, KeyError) and exc.args else str(exc)
    return " ".join(text.split()) or type(exc).__name__


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    except UsageError as exc:
        print(_one_line(exc), file=sys.stderr)
        return EXIT_USAGE
    except SystemExit as exc:  # --help
        return int(exc.code or 0) if isinstance(exc.code, int) else EXIT_USAGE
    if "db" not in args:
        args.db = None
    limit_blas_threads()
    commands = {
        "play": _cmd_play,
        "sessions": _cmd_sessions,
        "export": _cmd_export,
        "subjects": _cmd_subjects,
        "check": _cmd_check,
        "study": _cmd_study,
        "db": _cmd_db,
        "emg": _cmd_emg,
        "report": _cmd_report,
        "plan": _cmd_plan,
        "preset": _cmd_preset,
    }
    try:
        if args.command is None:
            from game.ui.app import run_menu

            return int(run_menu(args) or 0)
        usage = _usage_errors()
        try:
            return commands[args.command](args)
        except UsageError:
            raise
        except usage as exc:
            raise UsageError(_one_line(exc)) from None
    except UsageError as exc:
        print(f"{PROG}: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        from game import store as store_mod

        if isinstance(exc, store_mod.StoreError | OSError):
            print(f"{PROG}: {_one_line(exc)}", file=sys.stderr)
            return EXIT_FAILED
        raise
