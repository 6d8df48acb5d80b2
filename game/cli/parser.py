"""The command line's grammar: every command, option and argument type (docs/cli.md).

A bad argument raises :class:`UsageError` (one line, exit code 2) instead of
argparse's usage dump.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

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
        "or several joined by + (e.g. keyboard+gamepad); or the webcam's markers "
        "camera:source=0|FILE,intrinsics=FILE.json[,marker_mm=40,dictionary=4x4_50] "
        "(with keyboard and gamepad; docs/camera.md)",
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

    plan = sub.add_parser("plan", help="session plans: list, assign, show, export, run")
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
    export = psub.add_parser("export", help="write a subject's plan as a plan file (TOML)")
    export.add_argument("--subject", metavar="ID", required=True)
    export.add_argument("--out", type=Path, metavar="FILE.toml", required=True)
    export.add_argument("--db", type=Path, metavar="PATH", default=argparse.SUPPRESS)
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
    shots = sub.add_parser(
        "screenshots",
        help="every screen of every game as PNGs, and a layout check (problems.json)",
        description="Drive every screen of every game off-screen with the virtual player "
        "and save one PNG each, plus problems.json: what does not fit ({screen, size, "
        "widget, problem}). Exit 1 when anything was found.",
    )
    shots.add_argument("--size", default="1280x720", metavar="WxH", help="window size")
    shots.add_argument("--high-contrast", action="store_true", help="the high-contrast palette")
    shots.add_argument(
        "--text-size",
        default="normal",
        metavar="NAME",
        help="text size: small, normal, large or huge (the settings' choices)",
    )
    shots.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    shots.add_argument(
        "--game", action="append", metavar="GAME", help="only this game (repeatable)"
    )
    shots.add_argument(
        "--seconds", type=_positive_float, default=6.0, metavar="S",
        help="session time per session played (default 6)",
    )  # fmt: skip
    shots.add_argument(
        "--history", type=int, default=1, metavar="N",
        help="earlier sessions per game, played headless first (default 1)",
    )  # fmt: skip
    shots.add_argument("--seed", type=_seed, default=7, metavar="N", help="seed of the sessions")
    shots.add_argument(
        "--check-only", action="store_true", help="write problems.json only, no PNGs (faster)"
    )
    db = sub.add_parser("db", help="check the session database")
    dsub = db.add_subparsers(dest="action", metavar="ACTION", parser_class=_Parser)
    dsub.required = True
    check = dsub.add_parser(
        "check", help="full integrity check (read-only); exit 2 when the file is damaged"
    )
    check.add_argument("--db", type=Path, metavar="PATH", default=argparse.SUPPRESS)
    from game.cli.camera_args import add_camera_parser

    add_camera_parser(sub, _Parser)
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


def frame_size(text: str) -> tuple[int, int]:
    w, sep, h = str(text).lower().partition("x")
    try:
        size = (int(w), int(h)) if sep else None
    except ValueError:
        size = None
    if size is None or not (64 <= size[0] <= 7680 and 64 <= size[1] <= 4320):
        raise UsageError(f"--size must be WxH between 64x64 and 7680x4320, got {text!r}")
    return size[0] & ~1, size[1] & ~1  # codecs want even sizes


def split_pairs(pairs: Sequence[str]) -> dict[str, str]:
    """``--set NAME=VALUE`` arguments -> ``{NAME: VALUE}`` (the one key=value rule)."""
    from game.runtime.options import parse_pair

    try:
        return dict(parse_pair(pair, "--set") for pair in pairs)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def device_names() -> tuple[str, ...]:
    from devices.registry import DEVICE_NAMES

    return tuple(DEVICE_NAMES)


def one_line(exc: BaseException) -> str:
    text = str(exc.args[0]) if isinstance(exc, KeyError) and exc.args else str(exc)
    return " ".join(text.split()) or type(exc).__name__
