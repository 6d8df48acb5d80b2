"""Session plans: validation, today's steps, a headless run, and resuming after a kill."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from game.programs import plans
from game.programs.plans import DONE, INTERRUPTED, PENDING, PlanError, plan_from_dict
from game.store import SessionStore

ROOT = Path(__file__).resolve().parents[2]


def short_plan(long_s: float = 3.0) -> dict:
    return {
        "name": "short",
        "title": "Short test plan",
        "step": [
            {"day": 1, "game": "mirror-square", "set": {"condition": "unassisted"},
             "duration_s": 3.0, "rest_s": 30},
            {"day": 1, "game": "mirror-square", "set": {"condition": "fixed-step"},
             "duration_s": long_s},
            {"day": 2, "game": "tunnels", "protocol": "training", "duration_s": 3.0},
        ],
    }  # fmt: skip


def test_shipped_plans_load_and_follow_the_sources() -> None:
    shipped = plans.shipped_plans()
    assert {"tunnels-pre-train-post", "mirror-square-conditions"} <= set(shipped)
    tunnels = plans.load_plan("tunnels-pre-train-post")
    protocols = [s.protocol for s in tunnels.steps]
    assert protocols[0] == protocols[-1] == "evaluation"  # pre- and post-test
    assert set(protocols[1:-1]) == {"training"} and tunnels.days == 5
    mirror = plans.load_plan("mirror-square-conditions")
    conditions = [s.set["condition"] for s in mirror.steps]
    assert conditions[0] == "sweep" and {"unassisted", "fixed-step", "bls"} <= set(conditions)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"game": "chess"}, "unknown game 'chess'"),
        ({"protocol": "warm-up"}, "no protocol 'warm-up'"),
        ({"set": {"condition": "magic"}}, "condition"),
        ({"set": {"sweep_hold_s": 1, "condition": "sweep"}}, "at least twice window_s"),
        ({"duration_s": -1}, "duration_s must be a positive"),
        ({"rest_s": "long"}, "rest_s must be a number"),
        ({"day": 0}, "day must be an integer >= 1"),
        ({"colour": "red"}, "unknown key"),
    ],
)
def test_a_bad_step_is_refused_naming_it(change: dict, message: str) -> None:
    data = short_plan()
    data["step"][1] = {**data["step"][1], **change}
    with pytest.raises(PlanError, match=message) as info:
        plan_from_dict(data, "p.toml")
    assert "p.toml: step 2" in str(info.value)


def test_days_never_go_back() -> None:
    data = short_plan()
    data["step"][2]["day"] = 1
    data["step"][1]["day"] = 2
    with pytest.raises(PlanError, match="days never go back"):
        plan_from_dict(data)


def test_a_plan_runs_headless_day_by_day(db: Path) -> None:
    plan = plan_from_dict(short_plan())
    with SessionStore(db) as store:
        store.assign_plan("S01", plan.name, plan.to_dict())
        state = plans.progress(store, "S01")
    assert [s.index for s in state.today()] == [0, 1]
    rests = []
    done = plans.run_today(db, "S01", seed=5, rest=rests.append)
    assert [s["status"] for s in done] == ["complete", "complete"]
    assert [s["metrics"]["condition"] for s in done] == ["unassisted", "fixed-step"]
    assert rests == [30.0]  # the rest after step 1 (none after the last step of the day)
    with SessionStore(db) as store:
        state = plans.progress(store, "S01")
        assert [s.status for s in state.steps] == [DONE, DONE, PENDING]
        assert state.current_day == 2 and [s.index for s in state.today()] == [2]
        (last,) = plans.run_today(db, "S01", seed=5)
        assert last["game"] == "tunnels"
        state = plans.progress(store, "S01")
        assert state.finished and state.today() == []
        a = state.adherence()
        assert a["steps_done"] == 3 and a["attempts"] == 3 and a["attempts_not_completed"] == 0
    assert plans.run_today(db, "S01") == []  # nothing left


def _running_step_session(db: Path, step: int) -> int | None:
    """The session of plan step ``step`` (0-based) while it runs with samples committed."""
    if not db.exists():
        return None
    try:
        conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=0.05)
    except sqlite3.Error:
        return None
    try:
        row = conn.execute(
            "SELECT s.id FROM plan_steps p JOIN sessions s ON s.id = p.session_id "
            "WHERE p.step = ? AND s.status = 'running' AND s.n_samples > 0",
            (step,),
        ).fetchone()
    except sqlite3.Error:  # the writer is creating or migrating the file
        return None
    finally:
        conn.close()
    return None if row is None else int(row[0])


@pytest.mark.slow
def test_a_plan_step_resumes_after_the_process_is_killed(tmp_path: Path, db: Path) -> None:
    """Kill ``main.py plan run`` inside step 2; the next run re-runs step 2, never step 1."""
    plan_file = tmp_path / "plan.toml"
    plan_file.write_text(
        "name = 'kill'\n"
        "[[step]]\nday = 1\ngame = 'mirror-square'\nset = { condition = 'unassisted' }\n"
        "duration_s = 2.0\n"
        "[[step]]\nday = 1\ngame = 'mirror-square'\nset = { condition = 'fixed-step' }\n"
        "duration_s = 120.0\n",
        encoding="utf-8",
    )
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}
    main = [sys.executable, str(ROOT / "main.py"), "--db", str(db)]
    subprocess.run([*main, "plan", "assign", str(plan_file), "--subject", "S01"], check=True,
                   env=env, capture_output=True)  # fmt: skip
    proc = subprocess.Popen([*main, "plan", "run", "--subject", "S01", "--seed", "3"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    killed_in = None
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None:
            # a plain read-only look: the poll must not take part in the writer's opening
            found = _running_step_session(db, step=1)
            if found is not None:
                proc.send_signal(signal.SIGKILL)
                killed_in = found
                break
            time.sleep(0.01)
    finally:
        if proc.poll() is None and killed_in is None:
            proc.kill()
        proc.wait()
    assert killed_in is not None, "step 2 was never seen running"
    with SessionStore(db) as store:  # opening marks the dead writer's session aborted
        assert store.get_session(killed_in)["status"] == "aborted"
        state = plans.progress(store, "S01")
        assert [s.status for s in state.steps] == [DONE, INTERRUPTED]
        first_session = state.steps[0].session_id
    out = subprocess.run([*main, "plan", "run", "--subject", "S01", "--seed", "3"], env=env,
                         capture_output=True, text=True, check=True)  # fmt: skip
    assert out.stdout.count("step ") == 1 and "step 2" in out.stdout  # step 1 is not repeated
    with SessionStore(db) as store:
        state = plans.progress(store, "S01")
        assert state.finished
        assert state.steps[0].session_id == first_session
        attempts = state.steps[1].attempts
        assert [a["status"] for a in attempts] == ["aborted", "complete"]
        assert state.adherence()["attempts_not_completed"] == 1
