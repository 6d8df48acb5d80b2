"""In-silico studies: spec validation, statistics, determinism across workers, resume."""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from game.cli import main
from game.study.report import holm, run_statistic
from game.study.runner import (
    StudyDB,
    flat_metric,
    plan_tasks,
    run_study,
    session_pins,
    subject_seed,
)
from game.study.spec import StudySpecError, load_spec, parse_spec, spec_key

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted((ROOT / "assets" / "studies").glob("*.toml"))

SMALL = """
[study]
name = "small"
game = "tunnels"
seed = 3
[params]
rest_s = 1.0
[cohort]
n_per_group = 2
skill = { kind = "uniform", a = 0.2, b = 0.5 }
[[groups]]
name = "adaptive"
[[groups]]
name = "pinned"
pins = { assistance = [0.0, 0.0], transparency = [1.0, 1.0], difficulty = "initial" }
[[schedule]]
label = "a"
minutes = 0.5
day = 1
[[schedule]]
label = "b"
minutes = 0.5
day = 2
[outcomes]
session = ["score", "rms_error"]
subject = [{ name = "change", rule = "change", metric = "score", from = "a", to = "b" }]
[[statistics]]
name = "b-vs-a"
test = "paired_t"
outcome = "score"
sessions = ["a", "b"]
[[statistics]]
name = "arms"
test = "mann_whitney"
outcome = "change"
groups = ["adaptive", "pinned"]
"""


def write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_specs_are_valid(path):
    spec = load_spec(path)
    assert spec.groups and spec.schedule and spec.statistics
    assert len(plan_tasks(spec, 2, 0.1)) == 2 * len(spec.groups)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (('game = "tunnels"', 'game = "chess"'), "unknown game 'chess'"),
        (("minutes = 0.5\nday = 1", "minutes = -1\nday = 1"), "schedule #1.minutes"),
        (("day = 2", "day = 1"), "b starts before a has ended"),
        (('test = "paired_t"', 'test = "anova"'), "statistic #1.test"),
        (('groups = ["adaptive", "pinned"]', 'groups = ["adaptive", "x"]'), "no group 'x'"),
        (("rest_s = 1.0", "rest_s = -5"), "group adaptive: rest_s"),
        (('kind = "uniform"', 'kind = "beta"'), "[cohort].skill"),
        (("[study]", "[studdy]\n[study]"), "unknown key(s) studdy"),
        (("pins = { assistance", "pins = { speed = 1, assistance"), "unknown channel 'speed'"),
        (
            ('difficulty = "initial" }', 'difficulty = "free" }'),
            'group #2.pins.difficulty: expected numbers or "initial"',
        ),
        (
            ('label = "a"', 'label = "a"\npins = { transparency = "off" }'),
            'schedule #1.pins.transparency: expected numbers or "initial" or "free"',
        ),
        (('label = "a"', 'label = "a"\nunscaled_s = 31'), "schedule #1.unscaled_s: 31"),
        (
            ('sessions = ["a", "b"]', 'sessions = ["a", "b"]\ngroups = ["pinned", "pinned"]'),
            "statistic #1.groups: a group is named twice",
        ),
    ],
)
def test_bad_specs_get_one_line_naming_the_entry(tmp_path, change, message):
    old, new = change
    assert old in SMALL
    with pytest.raises(StudySpecError) as info:
        load_spec(write(tmp_path, SMALL.replace(old, new, 1)))
    text = str(info.value)
    assert message in text and "\n" not in text and text.startswith("spec.toml: ")


def test_bad_files_and_the_cli_refuse_with_exit_2_and_run_nothing(tmp_path, capsys):
    (tmp_path / "deep.toml").write_text("a = " + "[" * 5000, encoding="utf-8")
    with pytest.raises(StudySpecError, match="not valid TOML"):
        load_spec(tmp_path / "deep.toml")
    with pytest.raises(StudySpecError, match="not a regular file"):
        load_spec(tmp_path)
    bad = write(tmp_path, SMALL.replace('test = "paired_t"', 'test = "anova"'))
    out = tmp_path / "out"
    assert main(["study", str(bad), "--out", str(out), "--quiet"]) == 2
    assert not out.exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "statistic #1.test" in err[0]
    assert main(["study", str(bad), "--duration-scale", "1.5"]) == 2


def test_a_session_carries_its_own_pins_over_the_groups():
    text = SMALL.replace(
        'label = "b"',
        'label = "b"\nprotocol = "evaluation"\n'
        'pins = { transparency = [0.0, 0.0], difficulty = "free" }',
    )
    spec = parse_spec(__import__("tomllib").loads(text))
    tasks = plan_tasks(spec, 1, 1.0)
    pinned = next(t for t in tasks if t.group == "pinned")
    (_, _, _, own_a), (_, proto_b, _, own_b) = pinned.visits
    assert own_a is None and proto_b == "evaluation"
    assert own_b == {"transparency": (0.0, 0.0), "difficulty": "free"}
    # training: the group's pins; the session's own over them, "free" releasing one
    assert session_pins("training", pinned.pins, own_a) == pinned.pins
    assert session_pins("evaluation", pinned.pins, own_a) == {}
    assert session_pins("evaluation", pinned.pins, own_b) == {"transparency": (0.0, 0.0)}
    assert session_pins("training", pinned.pins, own_b) == {
        "assistance": (0.0, 0.0), "transparency": (0.0, 0.0)
    }  # fmt: skip


def test_duration_scale_keeps_the_design_rests_and_the_unscaled_start():
    spec = load_spec(ROOT / "assets" / "studies" / "emg_trigger.toml")
    full, quick = plan_tasks(spec, 1, 1.0)[0], plan_tasks(spec, 1, 0.1)[0]
    assert quick.gaps_h == full.gaps_h == tuple(spec.gaps_h())
    assert full.gaps_h[1] == pytest.approx(24.0 - 3.0 / 60.0)
    # s1 calibrates for its first 60 s at any scale: 60 + 0.1 * 120 s; s2 offers for 4 s
    assert [v[2] for v in full.visits] == [180.0, 180.0]
    assert [v[2] for v in quick.visits] == pytest.approx([72.0, 4.0 + 17.6])


def test_resume_key_is_the_design_not_the_statistics():
    spec = parse_spec(__import__("tomllib").loads(SMALL))
    other_stats = parse_spec(__import__("tomllib").loads(
        SMALL.replace('name = "b-vs-a"', 'name = "renamed"') + '[[published]]\n'
        'statistic = "renamed"\nexpect = "increase"\n'))  # fmt: skip
    other_design = parse_spec(__import__("tomllib").loads(SMALL.replace("seed = 3", "seed = 4")))
    assert spec_key(spec, 2, 1.0) == spec_key(other_stats, 2, 1.0)
    assert spec_key(spec, 2, 1.0) != spec_key(other_design, 2, 1.0)
    assert spec_key(spec, 2, 1.0) != spec_key(spec, 3, 1.0) != spec_key(spec, 2, 0.5)


def test_a_finished_study_resumed_with_other_statistics_writes_its_report_again(tmp_path):
    spec = parse_spec(__import__("tomllib").loads(SMALL))
    tasks = plan_tasks(spec, 2, 1.0)
    db = StudyDB(tmp_path / "study.sqlite", spec_key(spec, 2, 1.0), resume=False)

    def fake(task):
        return [{"group": task.group, "subject": task.index, "subject_seed": task.seed,
                 "session": n + 1, "label": v[0], "protocol": v[1], "rest_h": 0.0,
                 "duration_s": v[2], "status": "complete", "score": 10.0 * n + task.index,
                 "rms_error": 1.0, "latent_skill": 0.5,
                 "metrics_json": json.dumps({"best_score": 1.0 + n})}
                for n, v in enumerate(task.visits)]  # fmt: skip

    for t in tasks:
        db.save(t.key, fake(t))
    db.close()
    more = SMALL.replace('session = ["score", "rms_error"]',
                         'session = ["score", "rms_error", "best_score"]')  # fmt: skip
    spec2 = parse_spec(__import__("tomllib").loads(more))
    run_study(spec2, tmp_path, resume=True, show_progress=False, n_per_group=2, runner=fake)
    rows = list(csv.DictReader((tmp_path / "sessions.csv").open(encoding="utf-8")))
    assert [r["best_score"] for r in rows[:2]] == ["1.0", "2.0"]  # from the stored metrics
    assert json.loads((tmp_path / "results.json").read_text())["runs"] == []


def test_flat_metric_reads_scalars_dict_keys_and_the_mean_of_a_list_of_dicts():
    m = {"a": 2, "d": {"x": 1.5, "y": 3}, "runs": [{"score": 1.0}, {"score": 4.0}, {"no": 1}],
         "flag": True, "text": "x"}  # fmt: skip
    assert flat_metric(m, "a") == 2.0 and flat_metric(m, "d.y") == 3.0
    assert flat_metric(m, "d") == pytest.approx(2.25)
    assert flat_metric(m, "runs.score") == pytest.approx(2.5)
    assert all(math.isnan(flat_metric(m, k)) for k in ("flag", "text", "missing", "runs.no2"))


def test_subject_seeds_come_from_the_study_seed_by_group_and_index():
    spec = parse_spec(__import__("tomllib").loads(SMALL))
    tasks = plan_tasks(spec, 2, 1.0)
    assert [t.seed for t in tasks] == [subject_seed(3, g, i) for g in (0, 1) for i in (0, 1)]
    more = plan_tasks(spec, 5, 1.0)
    assert [t.player for t in more if t.index < 2] == [t.player for t in tasks]
    assert len({t.seed for t in more}) == 10


def test_statistics_match_scipy_and_hand_values():
    spec = parse_spec(__import__("tomllib").loads(SMALL))
    a = {("adaptive", i): {"score@a": v, "score@b": v + d}
         for i, (v, d) in enumerate([(1, 2), (2, 3), (3, 1), (4, 4), (5, 2.5)])}  # fmt: skip
    rows = run_statistic(spec.statistics[0], spec, a, np.random.default_rng(0))
    assert [r["groups"] for r in rows] == [["adaptive"], ["pinned"]]
    diff = np.array([2.0, 3.0, 1.0, 4.0, 2.5])
    t = diff.mean() / (diff.std(ddof=1) / math.sqrt(5))
    assert rows[0]["statistic"] == pytest.approx(t)
    assert rows[0]["effect"] == pytest.approx(diff.mean() / diff.std(ddof=1))
    lo, hi = rows[0]["ci"]
    assert lo < rows[0]["effect"] < hi
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])


def _run(tmp_path: Path, name: str, workers: int) -> str:
    spec = load_spec(write(tmp_path, SMALL))
    out = tmp_path / name
    run_study(spec, out, workers=workers, show_progress=False)
    return (out / "sessions.csv").read_text(encoding="utf-8")


@pytest.mark.slow
def test_one_worker_and_two_give_identical_results_and_the_arms_differ(tmp_path):
    one = _run(tmp_path, "one", 1)
    two = _run(tmp_path, "two", 2)
    assert one == two
    rows = list(csv.DictReader(one.splitlines()))
    assert len(rows) == 8 and all(r["status"] == "complete" for r in rows)
    by = {(r["group"], r["subject"], r["label"]): r for r in rows}
    # the pinned arm is not the adaptive arm replayed: the sessions differ
    assert by[("adaptive", "0", "a")]["rms_error"] != by[("pinned", "0", "a")]["rms_error"]
    # both arms learn: every subject's own skill is above its starting draw after training
    spec = load_spec(tmp_path / "spec.toml")
    for task in plan_tasks(spec, 2, 1.0):
        s0 = float(task.player["skill"])
        assert float(by[(task.group, str(task.index), "b")]["latent_skill"]) > s0
    report = (tmp_path / "one" / "report.md").read_text(encoding="utf-8")
    assert "| b-vs-a | paired_t |" in report and "fig_score.png" in report


@pytest.mark.slow
def test_resume_after_a_kill_skips_finished_subjects_and_ends_the_same(tmp_path):
    spec_path = write(tmp_path, SMALL.replace("n_per_group = 2", "n_per_group = 3"))
    out = tmp_path / "killed"
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}
    cmd = [sys.executable, str(ROOT / "main.py"), "study", str(spec_path), "--out", str(out),
           "--workers", "1", "--quiet"]  # fmt: skip
    proc = subprocess.Popen(cmd, env=env, cwd=ROOT, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    db = out / "study.sqlite"
    done = 0
    deadline = time.monotonic() + 300
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if db.exists():
                try:
                    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1)
                    done = con.execute("SELECT count(*) FROM subjects").fetchone()[0]
                    con.close()
                except sqlite3.Error:
                    done = 0
                if done >= 1:
                    break
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert 1 <= done < 6, "the study must be killed part way"
    # without --resume the folder is refused; with it the finished subjects are skipped
    assert main(["study", str(spec_path), "--out", str(out), "--quiet"]) == 2
    marks = tmp_path / "ran"
    marks.mkdir()

    def counting(task):  # runs in the worker process: leave a mark per subject run
        from game.study.runner import run_subject

        (marks / task.key.replace("/", "-")).touch()
        return run_subject(task)

    spec = load_spec(spec_path)
    run_study(spec, out, workers=1, resume=True, show_progress=False, runner=counting)
    assert 0 < len(list(marks.iterdir())) <= 6 - done
    fresh = tmp_path / "fresh"
    run_study(spec, fresh, workers=1, show_progress=False)
    resumed = (out / "sessions.csv").read_text(encoding="utf-8")
    assert resumed == (fresh / "sessions.csv").read_text(encoding="utf-8")
    assert len(resumed.splitlines()) == 1 + 6 * 2


def _fake_rows(task):
    return [
        {"group": task.group, "subject": task.index, "subject_seed": task.seed,
         "session": n + 1, "label": v[0], "protocol": v[1], "rest_h": 0.0,
         "duration_s": v[2], "status": "complete", "score": 10.0 * n + task.index,
         "rms_error": 1.0, "latent_skill": 0.5, "metrics_json": "{}"}
        for n, v in enumerate(task.visits)
    ]  # fmt: skip


def test_report_only_reports_the_subjects_finished_so_far(tmp_path):
    spec = parse_spec(__import__("tomllib").loads(SMALL))
    with pytest.raises(StudySpecError, match="holds no study"):
        run_study(spec, tmp_path / "none", report_only=True, show_progress=False)
    assert not (tmp_path / "none").exists()
    tasks = plan_tasks(spec, 2, 1.0)
    db = StudyDB(tmp_path / "study.sqlite", spec_key(spec, 2, 1.0), resume=False)
    for t in tasks[:3]:
        db.save(t.key, _fake_rows(t))
    db.close()

    def never(task):  # report_only runs nothing
        raise AssertionError(task.key)

    result = run_study(spec, tmp_path, report_only=True, show_progress=False, runner=never)
    assert result["subjects"] == 3
    report = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "**Part way**: 3 of the 4 subjects have finished" in report
    res = json.loads((tmp_path / "results.json").read_text(encoding="utf-8"))
    assert res["subjects"] == 3 and res["subjects_planned"] == 4 and not res["full_design"]


@pytest.mark.slow
def test_record_full_keeps_every_session_and_gives_the_same_rows(tmp_path):
    from game.study.runner import run_subject

    text = SMALL.replace("minutes = 0.5", "minutes = 0.2").replace(
        'label = "b"', 'label = "b"\npins = { transparency = [0.25, 0.25] }'
    )
    spec = parse_spec(__import__("tomllib").loads(text))
    (plain,) = [t for t in plan_tasks(spec, 1, 1.0) if t.group == "adaptive"]
    (full,) = [
        t for t in plan_tasks(spec, 1, 1.0, recordings=tmp_path / "rec") if t.group == "adaptive"
    ]
    rows = run_subject(plain)
    assert run_subject(full) == rows
    (db,) = (tmp_path / "rec").glob("*.sqlite")
    con = sqlite3.connect(db)
    try:
        sessions = con.execute("SELECT count(*) FROM sessions").fetchone()[0]
        samples = con.execute("SELECT count(*) FROM samples").fetchone()[0]
        batches = con.execute("SELECT count(*) FROM sample_batches").fetchone()[0]
    finally:
        con.close()
    assert sessions == 2 and samples + batches > 0
    # the session's own pins held the cursor's visibility at 0.25 in the adaptive arm too
    vis_a = json.loads(rows[0]["metrics_json"])["visibility"]
    vis_b = json.loads(rows[1]["metrics_json"])["visibility"]
    assert set(vis_b.values()) == {0.25} and set(vis_a.values()) != {0.25}


def test_a_subjects_sessions_are_neither_drawn_nor_recorded_unless_asked(monkeypatch, tmp_path):
    import game.runtime.build as build
    from game.study.runner import run_subject

    seen = []

    def fake(options, *, render=False):
        seen.append((options.record, render, options.seconds, options.player))
        return {"status": "complete", "duration_s": options.seconds, "score": 1.0, "metrics": {}}

    monkeypatch.setattr(build, "run_headless", fake)
    spec = parse_spec(__import__("tomllib").loads(SMALL))
    run_subject(plan_tasks(spec, 1, 0.5)[0])
    assert [(r, d, s) for r, d, s, _ in seen] == [(False, False, 15.0), (False, False, 15.0)]
    # the rest before each session is the design's (24 h minus the first session), not scaled
    assert "rest_h=0," in seen[0][3] and f"rest_h={24 - 0.5 / 60:.9g}," in seen[1][3]
    seen.clear()
    run_subject(plan_tasks(spec, 1, 0.5, recordings=tmp_path)[0])
    assert [(r, d) for r, d, _, _ in seen] == [(True, False), (True, False)]


def test_the_cli_refuses_report_only_without_a_study_and_an_unknown_record_mode(tmp_path, capsys):
    spec = write(tmp_path, SMALL)
    assert main(["study", str(spec), "--out", str(tmp_path / "o"), "--report-only"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds no study" in err[0]
    assert not (tmp_path / "o").exists()
    assert main(["study", str(spec), "--record", "some"]) == 2
    assert "--record: invalid choice: 'some'" in capsys.readouterr().err
