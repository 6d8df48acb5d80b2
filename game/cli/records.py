"""Commands on the session database: ``db``, ``sessions``, ``export``, ``report``, ``plan``,
``preset`` and ``subjects``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any  # Any: JSON-like summaries and stored rows

from game.cli.parser import EXIT_FAILED, EXIT_OK, UsageError, frame_size, one_line, split_pairs

if TYPE_CHECKING:
    from game.programs.plans import StepState
    from game.store import SessionStore


def open_db(args: argparse.Namespace, read_only: bool | None = False) -> SessionStore:
    """The ``--db`` store for a command that writes (created when missing);
    ``read_only=None`` opens a file that cannot be written read-only."""
    from game.runtime.settings import open_store

    return open_store(args.db, read_only=read_only)


def read_db(args: argparse.Namespace) -> SessionStore:
    """The ``--db`` store for a command that only reads.

    Nothing is ever created: a missing file (a typo in ``--db``) is refused
    with one line (:class:`~game.store.errors.StorePathError`, exit 2), not
    made, nor its folders. A file that cannot be written (mode 0444, a
    read-only folder or medium) is opened read-only, and a damaged one is
    refused before any ``-wal`` or ``-shm`` file is made beside it.
    """
    from game.runtime.settings import open_store

    return open_store(args.db, read_only=None, create=False)


def cmd_db(args: argparse.Namespace) -> int:
    """``db check``: the full ``PRAGMA integrity_check``, without writing to the file."""
    from game.store import SessionStore, default_db_path

    path = args.db if args.db is not None else default_db_path()
    # missing, a directory, ...: StorePathError; damaged: CorruptStoreError (both exit 2)
    store = SessionStore(path, read_only=True, check="full")
    try:
        n_sessions = len(store.list_sessions())
        schema = store.schema_version
    finally:
        store.close()
    print(f"{path}: ok (schema {schema}, {n_sessions} sessions, {Path(path).stat().st_size} bytes)")
    return EXIT_OK


def cmd_sessions(args: argparse.Namespace) -> int:
    if args.subject is not None:
        from game.store import check_subject_id_syntax

        try:
            check_subject_id_syntax(args.subject)
        except ValueError as exc:
            raise UsageError(f"--subject: {one_line(exc)}") from None
    store = read_db(args)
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


def cmd_export(args: argparse.Namespace) -> int:
    if args.out is None and args.video is None:
        raise UsageError("export needs --out DIR (CSV files) or --video FILE.mp4")
    if args.out is not None:
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise UsageError(f"--out: {out} is a file; give a directory (it is created if missing)")
    size = frame_size(args.size)
    if not 1 <= args.fps <= 120:
        raise UsageError(f"--fps must be in [1, 120], got {args.fps}")
    store = read_db(args)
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
            raise UsageError(one_line(exc)) from None
        print(
            f"{info['path']}: {info['frames']} frames, {info['size'][0]}x{info['size'][1]} "
            f"at {info['fps']} fps, {info['duration_s']:.1f} s of session "
            f"rendered in {info['wall_s']:.1f} s"
        )
    return EXIT_OK


def _subject_arg(subject: str) -> str:
    from game.store import validate_subject_id

    try:
        return validate_subject_id(subject)
    except ValueError as exc:
        raise UsageError(f"--subject: {one_line(exc)}") from None


def _known_subject(store: SessionStore, subject: str) -> None:
    if not store.has_subject(subject):
        raise UsageError(f"unknown subject {subject!r}; add it with 'subjects add {subject}'")


def cmd_report(args: argparse.Namespace) -> int:
    from game.reports.pdf import write_report

    store = read_db(args)
    try:
        subject = store_subject(store, args.subject)
        out = args.out if args.out is not None else Path(f"report-{subject}.pdf")
        if out.exists() and out.is_dir():
            raise UsageError(f"--out: {out} is a directory; give a file name such as report.pdf")
        _known_subject(store, subject)
        pages = write_report(store, subject, out)
    finally:
        store.close()
    print(f"{out}: report of {subject}, {pages} pages")
    return EXIT_OK


def store_subject(store: SessionStore, subject: str) -> str:
    """``--subject`` as stored, or checked as a new code: an ID already in the database
    is used as it is (older, looser ID rules); any other must pass today's rule."""
    if isinstance(subject, str) and store.has_subject(subject):
        return subject
    return _subject_arg(subject)


def cmd_plan(args: argparse.Namespace) -> int:
    from game.programs import plans

    if args.action == "list":
        for name, path in plans.shipped_plans().items():
            plan = plans.load_plan(path)
            print(f"{name}: {plan.title} ({len(plan.steps)} steps over {plan.days} days)")
        return EXIT_OK
    if args.action == "assign":
        plan = plans.load_plan(args.plan)  # a bad plan file opens no database
        store = open_db(args)
        try:
            subject = store_subject(store, args.subject)
            store.assign_plan(subject, plan.name, plan.to_dict())
            state = plans.progress(store, subject)
        finally:
            store.close()
        assert state is not None
        print("\n".join(plans.describe(state)))
        return EXIT_OK
    if args.action == "show":
        store = read_db(args)
        try:
            subject = store_subject(store, args.subject)
            _known_subject(store, subject)
            state = plans.progress(store, subject)
        finally:
            store.close()
        if state is None:
            print(f"subject {subject} has no plan")
            return EXIT_OK
        print("\n".join(plans.describe(state)))
        print("by week (plan day, scheduled date, adherence, steps):")
        for week in plans.week_view(state):
            cells = [
                f"day {d.day} {d.scheduled:%a %d %b}: {d.adherence()}"
                if d.scheduled is not None
                else f"day {d.day}: {d.adherence()}"
                for d in week.days
            ]
            print(f"  week {week.number}: " + "; ".join(cells))
        today = state.today()
        if today:
            print(f"today (plan day {today[0].step.day}):")
            for s in today:
                print(f"  {s.index + 1}. {s.step.title()}: {s.status}")
        else:
            print("the plan is finished")
        return EXIT_OK
    if args.action == "export":
        out = Path(args.out)
        if out.is_dir():
            raise UsageError(f"--out: {out} is a directory; give a file name such as plan.toml")
        store = read_db(args)
        try:
            subject = store_subject(store, args.subject)
            _known_subject(store, subject)
            current = store.active_plan(subject)
        finally:
            store.close()
        if current is None:
            raise UsageError(f"subject {subject} has no plan to export")
        plan = plans.plan_from_dict(current["plan"], f"plan {current['plan_name']!r}")
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(plans.plan_to_toml(plan), encoding="utf-8")
        n = len(plan.steps)
        print(f"{out}: plan {plan.name} of {subject}, {n} steps over {plan.days} days")
        return EXIT_OK
    store = open_db(args)  # run records sessions
    try:
        subject = store_subject(store, args.subject)
    finally:
        store.close()
    from game.runtime.options import parse_player
    from game.store import default_db_path

    parse_player(args.player)
    db = args.db if args.db is not None else default_db_path()

    def said(step: StepState, summary: dict[str, Any]) -> None:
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


def cmd_preset(args: argparse.Namespace) -> int:
    from levels import base as levels_base

    try:
        spec = levels_base.get(args.game)
    except KeyError as exc:
        raise UsageError(str(exc.args[0])) from None
    store = open_db(args) if args.action == "set" else read_db(args)
    try:
        subject = store_subject(store, args.subject)
        _known_subject(store, subject)  # as play and report: never adds a subject silently
        if args.action == "set":
            from game.programs.presets import save_subject_preset

            changes = split_pairs(args.values)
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


def cmd_subjects(args: argparse.Namespace) -> int:
    from game.store import check_subject_id_syntax, validate_subject_id

    if args.action == "add":
        try:
            check_subject_id_syntax(args.subject_id)
        except ValueError as exc:
            raise UsageError(one_line(exc)) from None
    store = open_db(args) if args.action == "add" else read_db(args)
    try:
        if args.action == "add":
            if store.has_subject(args.subject_id):  # maybe stored under an older, looser rule
                print(f"subject {args.subject_id} already exists")
                return EXIT_OK
            try:
                validate_subject_id(args.subject_id)  # the one rule: not a name, not a date
            except ValueError as exc:
                raise UsageError(one_line(exc)) from None
            store.add_subject(args.subject_id)
            print(f"subject {args.subject_id} added")
        else:
            for subject in store.list_subjects():
                print(subject)
    finally:
        store.close()
    return EXIT_OK
