"""Tunnels through the session runner: headless runs, recording, determinism, protocols."""

from __future__ import annotations

import pytest

from game.runtime.build import build_session, run_headless
from game.runtime.options import SessionOptions
from game.store import SessionStore
from levels import base as levels_base

REQUIRED = ("runs", "coins", "survival_s", "rms_error", "amplitude", "frequency", "gain",
            "visibility")  # fmt: skip


def _strip(summary: dict) -> dict:
    return {
        k: v for k, v in summary.items() if k not in ("wall_s", "realtime_factor", "session_id")
    }


def test_registered_with_the_agreed_spec():
    spec = levels_base.get("tunnels")
    assert spec.control_hz == 300 and spec.control_hz % 60 == 0
    assert spec.control_hz * spec.make_device(spec.default_config()).params.substeps >= 500
    assert spec.protocols == ("training", "evaluation")
    text = " ".join(spec.input_help).lower()
    assert "w / s" in text and "up / down" in text and "gamepad" in text
    assert spec.default_config().training_s >= 900.0
    assert spec.default_config().eval_trials == 10


def test_short_training_session_records_and_stores_the_player_skill(tmp_path):
    db = tmp_path / "s.db"
    store = SessionStore(db)
    store.add_subject("S01")
    store.close()
    opts = dict(game="tunnels", player="virtual:skill=0.5", seed=42, db=db, subject="S01",
                overrides={"training_s": "20"})  # fmt: skip
    a = run_headless(SessionOptions(**opts))
    b = run_headless(SessionOptions(**opts))
    assert a["status"] == "complete" and a["duration_s"] == pytest.approx(20.0, abs=0.01)
    for key in REQUIRED:
        assert key in a["metrics"]
    assert set(a["metrics"]["rms_error"]) == {"mcp", "pip"}
    assert set(a["metrics"]["gain"]) == {"mcp", "pip"}
    assert a["metrics"]["runs"] >= 1 and a["score"] > 0
    # the second session's player starts from the practice the first one stored
    assert b["metrics"] != a["metrics"]
    store = SessionStore(db)
    try:
        sa = store.read_samples(a["session_id"])
        sb = store.read_samples(b["session_id"])
        assert len(sa) == len(sb) == 20 * 300
        rec = store.read_records(a["session_id"])
        assert set(rec[-1].outputs) == {"yd_mcp", "yd_pip", "width", "phase", "valid"}
        assert all(r.outputs["valid"] == 1.0 for r in rec if r.sample is not None)
        state = store.get_subject_state("S01", "player/tunnels")
        assert state["practice_min"] == pytest.approx(2 * 20 / 60, rel=1e-6)
        assert state["learners"]["skill"]["trials"] > 0  # learned from its runs
    finally:
        store.close()


def test_same_seed_same_session(tmp_path):
    opts = dict(game="tunnels", player="virtual:skill=0.3", seed=7, record=False,
                overrides={"training_s": "10"})  # fmt: skip
    a = run_headless(SessionOptions(**opts))
    b = run_headless(SessionOptions(**opts))
    c = run_headless(SessionOptions(**{**opts, "seed": 8}))
    assert _strip(a) == _strip(b)
    assert _strip(a)["metrics"] != _strip(c)["metrics"]


def test_evaluation_protocol_through_the_session():
    s = build_session(
        SessionOptions(
            game="tunnels", protocol="evaluation", player="virtual:skill=0.6", seed=3,
            record=False, overrides={"eval_trials": "3", "trial_max_s": "3", "rest_s": "0.5"},
        )
    )  # fmt: skip
    assert s.level.protocol == "evaluation"
    seen = set()
    while not s.done:
        s.tick()
        seen.add(tuple(s.engine.state.assistance))
    summary = s.finish()
    assert summary["metrics"]["runs"] == 3
    assert len(seen) >= 3  # χ redrawn at every trial end


def test_snapshot_and_pins_live(tmp_path):
    s = build_session(SessionOptions(game="tunnels", player="virtual", seed=1, record=False))
    s.run(3.0)
    s.pin("transparency", (0.2, 0.9))
    s.run(0.5)
    snap = s.snapshot()
    assert snap["adapt"]["transparency"] == [0.2, 0.9]
    assert snap["state"] in ("rest", "run")
    s.set_parameter("width0", "0.1")
    assert s.level.cfg.width0 == 0.1
    s.finish()


@pytest.mark.slow
def test_full_15_minute_training_session_completes_and_records(tmp_path):
    db = tmp_path / "full.db"
    store = SessionStore(db)
    store.add_subject("S01")
    store.close()
    s = run_headless(
        SessionOptions(game="tunnels", player="virtual:skill=0.4", seed=1, db=db, subject="S01")
    )
    assert s["status"] == "complete" and s["duration_s"] == pytest.approx(900.0, abs=0.01)
    assert s["metrics"]["runs"] >= 2
    store = SessionStore(db)
    try:
        assert len(store.read_samples(s["session_id"])) == 900 * 300
        assert store.list_sessions("S01")[0]["status"] == "complete"
        # all three adaptations acted during the session (law 1)
        changes = store.read_param_changes(s["session_id"])
        by_engine = {c.name for c in changes if c.source == "engine"}
        assert {"difficulty", "assistance", "transparency"} <= by_engine
    finally:
        store.close()
