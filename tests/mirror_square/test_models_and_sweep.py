"""BLS model bundles: default model, corrupted/missing subject models, the pre-train sweep."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from ms_runs import run_trial

from levels.mirror_square.bundle import DEFAULT_MODEL, load_bundle, resolve_model, sidecar
from levels.mirror_square.config import MirrorSquareConfig
from levels.mirror_square.laws import make_laws
from levels.mirror_square.model import MirrorSquareLevel
from levels.mirror_square.subject import (
    SUBJECT_MODEL_KEY,
    config_for_subject,
    subject_model_path,
)
from levels.mirror_square.training import best_damping, sweep_records


def test_default_model_ships_and_loads() -> None:
    bundle = load_bundle(DEFAULT_MODEL, "default")
    assert bundle.model.fitted and bundle.model.n_inputs == 3
    assert bundle.meta["samples"] > 100
    # the learned step points the right way: an impaired side slower than the healthy
    # one (X^H − X^I > 0 in speed) asks for less damping
    xh = bundle.normalizer.transform(np.array([[200.0, 370.0, 1.0]]))
    xi = bundle.normalizer.transform(np.array([[120.0, 150.0, 2.0]]))
    assert float(bundle.model.predict(xh - xi)[0]) < 0


@pytest.mark.parametrize(
    "damage",
    ["missing", "garbage_npz", "garbage_json", "no_json", "truncated_npz"],
)
def test_bad_subject_model_falls_back_to_default(tmp_path: Path, damage: str) -> None:
    path = tmp_path / "subject_bls.npz"
    if damage != "missing":
        path.write_bytes(DEFAULT_MODEL.read_bytes())
        sidecar(path).write_bytes(sidecar(DEFAULT_MODEL).read_bytes())
    if damage == "garbage_npz":
        path.write_bytes(b"not a model at all")
    elif damage == "garbage_json":
        sidecar(path).write_text("{ nope", encoding="utf-8")
    elif damage == "no_json":
        sidecar(path).unlink()
    elif damage == "truncated_npz":
        path.write_bytes(DEFAULT_MODEL.read_bytes()[:500])
    bundle, message = resolve_model(str(path))
    assert bundle is not None and bundle.source == "default"
    assert message is not None and "subject_bls" in message and "default model" in message
    cfg = MirrorSquareConfig(condition="bls", model_path=str(path), duration_s=3.0)
    laws = make_laws(cfg, "training", np.random.default_rng(0))
    assert laws["damping"].method == "bls"  # still adapting, with the default model
    trial = run_trial(cfg, player={}, seed=0)
    kinds = [k for _, k, _ in trial.events]
    assert "model_fallback" in kinds
    assert trial.metrics["model_source"] == "default"
    assert "subject_bls" in trial.metrics["model_notice"]


@pytest.mark.parametrize("wrong", ["model_inputs", "normalizer_features"])
def test_a_readable_model_of_the_wrong_shape_falls_back_to_default(
    tmp_path: Path, wrong: str
) -> None:
    """A bundle that loads but does not fit the 3-feature damping step must not crash the law."""
    from adaptation.bls import BroadLearningSystem
    from adaptation.damping import FeatureNormalizer
    from levels.mirror_square.bundle import save_bundle
    from levels.mirror_square.training import BLS_SHAPE

    rng = np.random.default_rng(0)
    good = load_bundle(DEFAULT_MODEL)
    n_in = 2 if wrong == "model_inputs" else 3
    model = BroadLearningSystem(**BLS_SHAPE, seed=0).fit(
        rng.standard_normal((50, n_in)), rng.standard_normal(50)
    )
    normalizer = good.normalizer
    if wrong == "normalizer_features":
        normalizer = FeatureNormalizer().fit(rng.uniform(1.0, 2.0, (50, 2)))
    path = save_bundle(tmp_path / "odd_bls.npz", model, normalizer, {})
    bundle, message = resolve_model(str(path))
    assert bundle is not None and bundle.source == "default"
    assert "odd_bls" in message and "default model" in message
    cfg = MirrorSquareConfig(condition="bls", model_path=str(path), duration_s=3.0)
    assert make_laws(cfg, "training", np.random.default_rng(0))["damping"].method == "bls"
    assert run_trial(cfg, player={}, seed=0).metrics["model_source"] == "default"


def test_no_usable_model_at_all_uses_fixed_step(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    import levels.mirror_square.bundle as bundle_mod

    monkeypatch.setattr(bundle_mod, "DEFAULT_MODEL", tmp_path / "gone.npz")
    bundle, message = resolve_model("")
    assert bundle is None and "fixed-step" in message
    law = make_laws(MirrorSquareConfig(condition="bls"), "training", np.random.default_rng(0))
    assert law["damping"].method == "fixed-step"
    level = MirrorSquareLevel(MirrorSquareConfig(condition="bls"))
    level.reset(0)
    assert level.metrics()["model_source"] == "none"


def test_short_sweep_trains_and_saves_a_model_that_the_game_uses(tmp_path: Path) -> None:
    out = tmp_path / "subj" / "bls.npz"
    cfg = MirrorSquareConfig(
        condition="sweep", sweep_step=0.002, sweep_hold_s=3.0, model_out=str(out)
    )
    trial = run_trial(cfg, player={}, seed=5)
    assert trial.level.duration == pytest.approx(8 * 3.0)
    assert trial.ticks == round(24.0 * 240)
    done = [d for _, k, d in trial.events if k == "sweep_done"]
    assert done and done[0]["model_path"] == str(out)
    assert out.exists() and sidecar(out).exists()
    ks = sorted({w["k_impaired"] for w in trial.level.windows})
    assert ks[0] == pytest.approx(0.001) and ks[-1] == pytest.approx(0.015)
    assert trial.metrics["sweep"]["samples"] == 8 * 2  # 3 windows per hold, the first dropped
    bundle, message = resolve_model(str(out))
    assert message is None and bundle.source == "subject"
    first = resolve_model(str(out))[0]
    # a second sweep updates the model by partial_fit (eq. 5.5): the normalizer and the maps
    # of the first fit stay, the new windows join the accumulators
    again = run_trial(cfg, player={"impairment": "0.7"}, seed=6)
    assert again.metrics["sweep"]["sweeps"] == 2
    assert again.metrics["sweep"]["samples"] == 2 * 8 * 2
    assert again.metrics["sweep"]["updated"] == "partial_fit"
    updated = resolve_model(str(out))[0]
    assert updated.normalizer.to_dict() == first.normalizer.to_dict()
    # exact: the same as solving the output weights on both sweeps with the first maps
    from adaptation.damping import build_training_set
    from levels.mirror_square.training import load_sweeps, sweep_dir

    sweeps, skipped = load_sweeps(sweep_dir(out))
    assert len(sweeps) == 2 and not skipped
    xs, ys = [], []
    for sw in sweeps:
        fh_n, fi_n = first.normalizer.transform(sw["fh"]), first.normalizer.transform(sw["fi"])
        k_star, _, _ = best_damping(fh_n, fi_n, sw["k_impaired"])
        x, y = build_training_set(fh_n, fi_n, sw["k_impaired"], k_star)
        xs.append(x)
        ys.append(y)
    union = first.model.refit_output(np.vstack(xs), np.concatenate(ys))
    probe = np.vstack(xs)
    np.testing.assert_allclose(updated.model.predict(probe), union.predict(probe), atol=1e-9)
    use = run_trial(
        replace(cfg, condition="bls", duration_s=5.0, model_out=""),
        player={},
        seed=5,
        overrides={"model_path": str(out)},
    )
    assert use.metrics["model_source"] == "subject"


def test_a_sweep_with_nowhere_to_save_says_so() -> None:
    cfg = MirrorSquareConfig(condition="sweep", sweep_step=0.007, sweep_hold_s=2.0)
    trial = run_trial(cfg, player={}, seed=5, seconds=2.5)
    assert trial.level.snapshot()["sweep_step"] == (2, 3)  # the view shows the progress
    info = run_trial(cfg, player={}, seed=5).metrics["sweep"]
    assert "not saved" in info["warning"] and "--subject" in info["warning"]
    assert "model_path" not in info


def test_sweep_records_drop_transients_and_best_damping() -> None:
    windows = []
    for k in (0.002, 0.004, 0.006):
        for _ in range(3):
            windows.append(
                {"k_impaired": k, "mean_h": 1, "peak_h": 2, "peaks_h": 1}
                | {"mean_i": k * 100, "peak_i": 2, "peaks_i": 1}
            )
    rec = sweep_records(windows)
    assert (
        rec["fh"].shape == (6, 3)
        and list(rec["k_impaired"]) == [0.002] * 2 + [0.004] * 2 + [0.006] * 2
    )
    # mean_i = 100 k matches mean_h = 1 at k = 0.01 -> closest level is 0.006
    k_star, levels, per = best_damping(rec["fh"], rec["fi"], rec["k_impaired"])
    assert k_star == 0.006 and list(levels) == [0.002, 0.004, 0.006]


def test_subject_model_lives_under_the_store_and_is_found_via_subject_state(
    tmp_path: Path,
) -> None:
    from game.store import SessionStore

    store = SessionStore(tmp_path / "sessions.db")
    store.add_subject("S01")
    path = subject_model_path(store, "S01")
    assert tmp_path in path.parents and "S01" in str(path)
    cfg, msg = config_for_subject(MirrorSquareConfig(), store, "S01")
    assert cfg.model_path == "" and "no model of their own" in msg
    # the sweep is about to train one, and unassisted does not adapt: nothing to warn about
    for cond in ("sweep", "unassisted"):
        cfg, msg = config_for_subject(MirrorSquareConfig(condition=cond), store, "S01")
        assert msg is None, cond
    cfg, _ = config_for_subject(MirrorSquareConfig(condition="sweep"), store, "S01")
    assert cfg.model_out == str(path)
    # an explicit model to start from does not stop the sweep saving with the subject
    cfg, msg = config_for_subject(
        MirrorSquareConfig(condition="sweep", model_path="elsewhere.npz"), store, "S01"
    )
    assert (cfg.model_path, cfg.model_out, msg) == ("elsewhere.npz", str(path), None)
    # a registered model that has gone missing: clear message, default used
    store.set_subject_state("S01", SUBJECT_MODEL_KEY, str(tmp_path / "lost.npz"))
    cfg, msg = config_for_subject(MirrorSquareConfig(), store, "S01")
    assert cfg.model_path == "" and "lost.npz" in msg and "default" in msg
    store.close()


def test_recorded_pretrain_sweep_registers_the_subject_model(tmp_path: Path) -> None:
    from game.programs.mirror_square import run_pretrain_sweep
    from game.store import SessionStore

    db = tmp_path / "sessions.db"
    store = SessionStore(db)
    store.add_subject("S02")
    store.close()
    summary = run_pretrain_sweep(
        db,
        "S02",
        player="virtual:impairment=0.6",
        seed=9,
        overrides={"sweep_step": "0.002", "sweep_hold_s": "3"},
    )
    assert summary["status"] == "complete" and summary["duration_s"] == pytest.approx(24.0)
    store = SessionStore(db)
    registered = store.get_subject_state("S02", SUBJECT_MODEL_KEY)
    assert registered == str(subject_model_path(store, "S02"))
    cfg, msg = config_for_subject(MirrorSquareConfig(condition="bls"), store, "S02")
    assert msg is None and cfg.model_path == registered
    sessions = store.list_sessions("S02")
    assert len(sessions) == 1
    store.close()
    assert load_bundle(registered).meta["samples"] == 16


def test_main_play_uses_the_subjects_model_and_reports_a_fallback(tmp_path: Path) -> None:
    """`main.py play mirror-square --subject ID` goes through LevelSpec.subject_config."""
    from game.runtime.build import build_session
    from game.runtime.options import SessionOptions
    from game.store import SessionStore

    db = tmp_path / "sessions.db"
    store = SessionStore(db)
    store.add_subject("S03")
    store.set_subject_state("S03", SUBJECT_MODEL_KEY, str(tmp_path / "corrupt.npz"))
    (tmp_path / "corrupt.npz").write_bytes(b"garbage")
    store.close()
    opts = SessionOptions(
        game="mirror-square", subject="S03", db=db, seed=1, seconds=1.0, player="virtual"
    )
    session = build_session(opts)
    try:
        assert session.config.model_path == ""  # the default model
        assert session.notices and "corrupt" in session.notices[0]
        assert "default model" in session.notices[0]
        session.run(1.0)
    finally:
        summary = session.finish()
    assert summary["status"] == "complete"
    store = SessionStore(db)
    try:
        kinds = [e.kind for e in store.read_events(summary["session_id"])]
    finally:
        store.close()
    assert "notice" in kinds

    # a model saved at the subject's path (a sweep played from the menu) is picked up
    store = SessionStore(db)
    store.set_subject_state("S03", SUBJECT_MODEL_KEY, "")
    target = subject_model_path(store, "S03")
    store.close()
    target.parent.mkdir(parents=True)
    target.write_bytes(DEFAULT_MODEL.read_bytes())
    sidecar(target).write_bytes(sidecar(DEFAULT_MODEL).read_bytes())
    session = build_session(opts)
    try:
        assert session.config.model_path == str(target) and not session.notices
    finally:
        session.finish()


def test_the_default_model_is_the_one_the_shipped_script_makes() -> None:
    """The asset's metadata matches the script's pairs, sweep and BLS shape (no silent drift)."""
    from game.programs import mirror_square as tdm
    from levels.mirror_square.training import BLS_SHAPE

    meta = load_bundle(DEFAULT_MODEL).meta
    script = "python -m game.programs.mirror_square train-default"
    assert meta["script"] == tdm.TRAIN_SCRIPT == script
    pairs = [(d["impairment"], d["healthy_damping"]) for d in meta["trained_on"]]
    assert pairs == [(i, k) for i in tdm.IMPAIRMENTS for k in tdm.HEALTHY_DAMPINGS]
    cfg = MirrorSquareConfig()
    assert meta["sweep"] == {
        "start": cfg.sweep_start,
        "stop": cfg.sweep_stop,
        "step": cfg.sweep_step,
        "hold_s": cfg.sweep_hold_s,
    }
    assert meta["bls"] == dict(BLS_SHAPE, seed=2024)
    # the script's sweep runner on one short pair: records per window, tagged with the pair
    base = replace(MirrorSquareConfig(), sweep_step=0.007, sweep_hold_s=2.0)
    (rec,) = tdm.run_sweeps((0.6,), (0.008,), base=base, seed=1, verbose=False)
    assert rec["impairment"] == 0.6 and rec["healthy_damping"] == 0.008
    assert sorted(set(rec["k_impaired"].tolist())) == pytest.approx([0.001, 0.008, 0.015])
