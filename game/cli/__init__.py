"""Command line: ``python main.py [COMMAND ...]`` (see docs/cli.md).

Commands::

    (none)                      open the window with the main menu
    play GAME [options]         play one session (window, or --headless)
    sessions [--subject ID]     list recorded sessions
    export SESSION_ID --out DIR write a session as CSV
    subjects add ID | list      manage pseudonymous subjects
    check GAME                  check a game against the level contract
    screenshots --size WxH --out DIR
                                every screen as a PNG, and what does not fit
    db check [--db PATH]        full integrity check of the session database
    camera print|calibrate|track
                                the webcam markers: PDF, intrinsics, poses
    emg evaluate --train DIR [DIR ...] --test DIR
                                cross-session evaluation of the EMG pipeline

Exit codes: 0 success, 1 the run failed (e.g. the database cannot be opened;
``check``: the game has problems), 2 bad arguments or a damaged database (a
one-line message on stderr), 130 interrupted (Ctrl-C, or SIGTERM: handled alike).

The grammar is :mod:`~game.cli.parser`; the commands are in
:mod:`~game.cli.play`, :mod:`~game.cli.records` (the session database) and
:mod:`~game.cli.tools` (check, study, emg); :func:`main` dispatches and turns
every refused input into one line.
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading
from collections.abc import Iterator, Sequence

from game.cli.parser import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    PROG,
    UsageError,
    build_parser,
    one_line,
)
from game.cli.play import JSON_KEYS, cmd_play, json_summary
from game.cli.records import (
    cmd_db,
    cmd_export,
    cmd_plan,
    cmd_preset,
    cmd_report,
    cmd_sessions,
    cmd_subjects,
)
from game.cli.tools import cmd_check, cmd_emg, cmd_study

__all__ = [
    "EXIT_FAILED",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_USAGE",
    "JSON_KEYS",
    "Terminated",
    "UsageError",
    "build_parser",
    "json_summary",
    "main",
]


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


def _usage_errors() -> tuple[type[BaseException], ...]:
    """Errors that mean "bad argument": refused parameters, files, options."""
    from devices.registry import DeviceOptionError
    from game.programs.plans import PlanError
    from game.runtime.options import SessionError
    from game.runtime.script import ScriptError
    from game.runtime.settings import SettingsError
    from game.store import CorruptStoreError, SubjectIdError
    from game.store.errors import StoreLockedError, StorePathError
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
        StorePathError,  # --db names a directory, a link to nothing, /proc/self/mem, ...
        StoreLockedError,  # another writer holds the database: who, said in one line
        PlanError,
    ]
    return tuple(errors)


class Terminated(KeyboardInterrupt):
    """SIGTERM (``kill PID``, a service manager stopping the program), raised like Ctrl-C.

    A KeyboardInterrupt, so everything that finishes a session on Ctrl-C does the
    same here: the session is closed as ``aborted`` with its data, the device gets
    its final safe command, and the exit code is the interrupt's (130).
    """


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Terminated` in the main thread, once.

    A second SIGTERM while the first unwinds (the session being finished, its
    safe command sent) is ignored, so the clean-up it started is not cut short.
    Installed before pygame starts, so SDL keeps its hands off SIGTERM (it
    installs its own handler only where the default one is in place). Outside
    the main thread, or where the platform has no SIGTERM, nothing changes.
    """
    if threading.current_thread() is not threading.main_thread() or not hasattr(
        signal, "SIGTERM"
    ):
        yield
        return
    fired = False

    def handler(signum: int, frame: object) -> None:
        nonlocal fired
        if fired:
            return
        fired = True
        raise Terminated()

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except (ValueError, OSError):  # e.g. an embedding that forbids it
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _cmd_screenshots(args: argparse.Namespace) -> int:
    from game.cli.screenshots import cmd_screenshots  # pygame is loaded only for this command

    return cmd_screenshots(args)


def _cmd_camera(args: argparse.Namespace) -> int:
    from game.cli.camera import cmd_camera  # opencv is loaded only for this command

    return cmd_camera(args)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit code.

    SIGTERM is handled like Ctrl-C (:func:`sigterm_as_interrupt`): exit 130.
    """
    with sigterm_as_interrupt():
        return _main(argv)


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    except UsageError as exc:
        print(one_line(exc), file=sys.stderr)
        return EXIT_USAGE
    except SystemExit as exc:  # --help
        return int(exc.code or 0) if isinstance(exc.code, int) else EXIT_USAGE
    if "db" not in args:
        args.db = None
    limit_blas_threads()
    commands = {
        "play": cmd_play,
        "sessions": cmd_sessions,
        "export": cmd_export,
        "subjects": cmd_subjects,
        "check": cmd_check,
        "study": cmd_study,
        "db": cmd_db,
        "emg": cmd_emg,
        "report": cmd_report,
        "plan": cmd_plan,
        "preset": cmd_preset,
        "screenshots": _cmd_screenshots,
        "camera": _cmd_camera,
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
            raise UsageError(one_line(exc)) from None
    except UsageError as exc:
        print(f"{PROG}: {one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as exc:
        why = "terminated (SIGTERM)" if isinstance(exc, Terminated) else "interrupted"
        print(f"{PROG}: {why}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        from game import store as store_mod

        if isinstance(exc, store_mod.StoreError | OSError):
            print(f"{PROG}: {one_line(exc)}", file=sys.stderr)
            return EXIT_FAILED
        raise
