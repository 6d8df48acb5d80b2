"""Each game names its key metrics; the results show every one, dicts per element."""

from __future__ import annotations

import math

import pytest

from game.programs.progress import measures, metric_rows, sweep_problem
from game.runtime.build import build_session, run_session
from game.runtime.options import SessionOptions
from levels.base import registered
from levels.params import ParameterError, apply_overrides

GAMES = sorted(registered())


def run(game: str, seconds: float = 3.0, **overrides: str) -> dict:
    options = SessionOptions(
        game=game, seed=11, player="virtual", seconds=seconds, overrides=overrides, record=False
    )
    return run_session(build_session(options))


@pytest.mark.parametrize("game", GAMES)
def test_every_game_declares_key_metrics_that_its_sessions_produce(game: str) -> None:
    spec = registered()[game]
    assert spec.key_metrics, f"{game} declares no key metrics"
    metrics = run(game)["metrics"]
    missing = [name for name in spec.key_metrics if name not in metrics]
    assert missing == []
    rows = metric_rows(metrics, spec.key_metrics, spec)
    # one row per scalar and per list of numbers (its mean; an empty list is one "–" row),
    # one per element of a dict: nothing dropped, nothing capped
    def rows_of(value):
        if isinstance(value, dict):
            return len(value)
        return 1

    expected = sum(rows_of(metrics[n]) for n in spec.key_metrics)
    assert len(rows) == expected


def test_tunnels_shows_rms_error_gain_and_visibility_per_joint() -> None:
    spec = registered()["tunnels"]
    metrics = run("tunnels")["metrics"]
    labels = [label for label, _ in metric_rows(metrics, spec.key_metrics, spec)]
    # the game's table names the metrics and the joints in words, with the unit
    for name in ("RMS tracking error", "Assistance gain", "Cursor visibility"):
        unit = " (N·m)" if name == "RMS tracking error" else ""
        assert f"{name} · knuckle (MCP){unit}" in labels
        assert f"{name} · middle joint (PIP){unit}" in labels
    flat = measures(metrics, ("rms_error",))
    assert flat["rms_error mcp"] == pytest.approx(metrics["rms_error"]["mcp"])


def test_mirror_square_shows_condition_laps_and_time_in_symmetry() -> None:
    metrics = run("mirror-square", condition="fixed-step")["metrics"]
    spec = registered()["mirror-square"]
    rows = dict(metric_rows(metrics, spec.key_metrics, spec))
    assert rows["Condition"] == "fixed-step"
    assert rows["Laps"] == str(metrics["laps"])
    assert float(rows["Time in symmetry (s)"]) == pytest.approx(
        metrics["time_in_symmetry_s"], rel=5e-3  # 3 significant digits on screen
    )


def test_a_failed_sweep_is_a_warning_not_a_success() -> None:
    # two holds of 2 s with 1 s windows keep 2 windows; training needs 3
    summary = run(
        "mirror-square",
        seconds=60.0,
        condition="sweep",
        sweep_start="0.001",
        sweep_stop="0.0012",
        sweep_hold_s="2",
    )
    assert summary["status"] == "complete"
    problem = sweep_problem(summary["metrics"])
    assert problem is not None and problem.startswith("Sweep failed")
    assert "needs at least 3" in problem


def test_a_trained_sweep_has_no_problem() -> None:
    assert sweep_problem({"sweep": {"windows": 30, "model_path": "m.npz"}}) is None
    assert sweep_problem({"laps": 3}) is None
    assert "not saved" in sweep_problem({"sweep": {"windows": 30, "warning": "not saved"}})
    assert "no windows" in sweep_problem({"sweep": {"windows": 0}})


@pytest.mark.parametrize(
    ("hold", "window", "ok"),
    [(1, 1, False), (1.5, 1, False), (2, 1, True), (5, 2.5, True), (4, 2.5, False)],
)
def test_sweep_holds_too_short_to_train_are_refused(hold: float, window: float, ok: bool) -> None:
    spec = registered()["mirror-square"]
    values = {"condition": "sweep", "sweep_hold_s": hold, "window_s": window}
    if ok:
        assert apply_overrides(spec.default_config(), values).sweep_hold_s == hold
    else:
        with pytest.raises(ParameterError, match="sweep_hold_s .* at least twice window_s"):
            apply_overrides(spec.default_config(), values)
    # other conditions do not sweep: the hold does not matter there
    values["condition"] = "bls"
    assert apply_overrides(spec.default_config(), values).window_s == window


def test_nan_metrics_show_a_dash_and_stay_nan_in_measures() -> None:
    rows = metric_rows({"adjustment_delay_s": math.nan}, ("adjustment_delay_s",))
    assert rows == [("Adjustment delay (s)", "–")]
    assert math.isnan(measures({"x": math.nan})["x"])
