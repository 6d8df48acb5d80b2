"""The guidance-hypothesis study (assets/studies/tunnels_feedback.toml): only the feedback
differs between its arms, and its tests are without cursor, assistance or randomised task."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from adaptation.torque_tracking import TorqueEvaluationLaw
from levels.params import apply_overrides
from levels.tunnels import SPEC, channel_specs, eval_params

SPEC_FILE = Path(__file__).resolve().parents[2] / "assets" / "studies" / "tunnels_feedback.toml"


def _spec() -> dict:
    return tomllib.loads(SPEC_FILE.read_text(encoding="utf-8"))


def test_the_arms_differ_only_in_the_cursor():
    groups = {g["name"]: g for g in _spec()["groups"]}
    assert {n: g["pins"]["transparency"] for n, g in groups.items()} == {
        "hidden": [0.0, 0.0],
        "half": [0.5, 0.5],
        "visible": [1.0, 1.0],
    }
    for g in groups.values():
        assert set(g) == {"name", "pins"}  # no other parameter, player or cohort of its own
        assert g["pins"]["assistance"] == [0.0, 0.0] and g["pins"]["difficulty"] == "initial"


def test_its_tests_show_no_cursor_no_assistance_and_the_training_task():
    """With the spec's [params] every evaluation draw (eq. 2.7) gives visibility 0,
    |k_ff| < 0.002, r0 > 0.998 and k within 0.1 % of the frequency training starts at."""
    cfg = apply_overrides(SPEC.default_config(), {k: str(v) for k, v in _spec()["params"].items()})
    k_train = channel_specs(cfg).difficulty.initial[1]
    law = TorqueEvaluationLaw(eval_params(cfg), np.random.default_rng(5), n_joints=2)
    for _ in range(300):
        ch = law.channels()
        assert ch["transparency"] == (0.0, 0.0)
        assert max(abs(g) for g in ch["assistance"]) < 0.002
        r0, k = ch["difficulty"]
        assert r0 > 0.998 and k == pytest.approx(k_train, rel=1e-3)
        law.reset()
