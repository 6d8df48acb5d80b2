"""Commands for developers and researchers: ``check`` (the level contract), ``study``
(in-silico studies on Dask) and ``emg evaluate`` (cross-session EMG decoding).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from game.cli.parser import EXIT_FAILED, EXIT_OK, UsageError, one_line


def cmd_check(args: argparse.Namespace) -> int:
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


def cmd_study(args: argparse.Namespace) -> int:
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
        record=args.record,
        report_only=args.report_only,
    )
    print(f"{result['subjects']} subjects, {result['sessions']} sessions -> {out}/report.md")
    for name, word in result["verdicts"].items():
        print(f"  beside the source, {name}: {word}")
    return EXIT_OK


def cmd_emg(args: argparse.Namespace) -> int:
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
        # a file without a label column gives labels None, which the pipeline takes as
        # unlabelled; its Recording alias names only the labelled form
        result = cross_session(train, test, config, timed=True)  # type: ignore[arg-type]  # labels
    except (EmgFileError, ValueError) as exc:
        raise UsageError(one_line(exc)) from None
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
