"""Tunnels and coins: torque tracking on a simulated SEA finger exoskeleton (docs/tunnels.md).

Registers the level ``tunnels`` (300 Hz control, 600 Hz physics). Adaptation channels:

- difficulty = (amplitude r0 in [0.05, 1], frequency k in rad/s, up to k0);
- transparency = cursor visibility per joint (mcp, pip) in [0, 1];
- assistance = feed-forward gain k_ff per joint, signed (< 0: error augmentation);
- damping: unused.

Training uses :class:`adaptation.torque_tracking.TorqueTrackingLaw` for the
three channels; evaluation uses :class:`~adaptation.torque_tracking.TorqueEvaluationLaw`
(χ1..χ3 redrawn at every trial end).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from adaptation.state import ChannelSpec, ChannelSpecs
from levels.base import LevelSpec, register
from levels.tunnels.config import CONTROL_HZ, PROTOCOLS, TunnelsConfig
from levels.tunnels.metrics import METRICS

NAME = "tunnels"
K_MIN = 0.3  # rad/s, slowest task frequency the channel allows

INPUT_HELP: tuple[str, ...] = (
    "gamepad: left stick up/down = MCP torque, right stick up/down = PIP torque",
    "keyboard: W / S raise / lower the MCP torque, Up / Down the PIP torque "
    "(a held key ramps the effort, releasing it holds the level)",
    "simulated exoskeleton: the virtual player (--player virtual:skill=0.5) or the inputs above",
    "any real two-joint device behind the Device protocol: Sample.force = joint torques in N·m",
)


def channel_specs(config: TunnelsConfig) -> ChannelSpecs:
    """Meaning, unit and bounds of the four channels (module docstring); learns the task once."""
    from levels.tunnels.learning import torque_task

    k_demo = torque_task(config).torque.k_demo
    k_hi = max(config.k0, K_MIN)
    k_init = min(max(k_demo, K_MIN), k_hi)
    return ChannelSpecs(
        difficulty=ChannelSpec(
            ("amplitude", "frequency"),
            (0.05, K_MIN),
            (1.0, k_hi),
            (1.0, k_init),
            help="task amplitude r0 (energy 0..1, amplitude ∝ √r0) and frequency k (rad/s)",
        ),
        transparency=ChannelSpec(
            ("mcp", "pip"), (0.0, 0.0), (1.0, 1.0), (1.0, 1.0), help="cursor visibility"
        ),
        assistance=ChannelSpec(
            ("mcp", "pip"),
            (-config.g_aug, -config.g_aug),
            (config.g_guide, config.g_guide),
            (0.0, 0.0),
            help="feed-forward gain k_ff: > 0 guidance, < 0 error augmentation",
        ),
        damping=ChannelSpec((), (), (), ()),
    )


def law_params(config: TunnelsConfig):
    """The training law's parameters (docs/adaptation.md section 2) from the game config."""
    from adaptation.torque_tracking import TorqueTrackingParams

    return TorqueTrackingParams(
        window_s=config.window_s,
        kappa_r=config.kappa_r,
        kappa_k=config.kappa_k,
        k0=config.k0,
        g_guide=config.g_guide,
        g_aug=config.g_aug,
        e0=config.e0,
        kappa_t=config.kappa_t,
        k_t=config.k_t,
        direction=config.direction,
        kappa_m=config.kappa_m,
    )


def eval_params(config: TunnelsConfig):
    """Law parameters for evaluation: χ ∈ [0, 1] spans the game's error range.

    TorqueEvaluationLaw feeds χ1, χ2 where the training law feeds a mean
    squared error in (N·m)², and χ3 where it feeds a windowed sum of squares.
    Scaling κ_r, κ_k by ``eval_error_scale`` makes χ1 = 1 present the task as
    training would after a windowed ē of that size; χ3 uses its own rate
    ``eval_kappa_t``. The gain is resistive, as the source states: χ2 stands
    for an error ``e0 + χ2·eval_gain_scale`` on the augmentation side of
    mtanh (e0 → 0, κ_m → κ_m·eval_gain_scale, σ = +1), so k_ff ∈ (−g_aug, 0]
    with k_ff = 0 at χ2 = 0, whichever ``direction`` training uses.
    """
    s = config.eval_error_scale
    return dataclasses.replace(
        law_params(config),
        kappa_r=config.kappa_r * s,
        kappa_k=config.kappa_k * s,
        e0=0.0,
        kappa_m=config.kappa_m * config.eval_gain_scale,
        kappa_t=config.eval_kappa_t,
        direction="augment-when-struggling",
    )


def make_laws(config: TunnelsConfig, protocol: str, rng: np.random.Generator) -> dict[str, Any]:
    """One law object for difficulty, assistance and transparency: law (1) or χ randomization."""
    if protocol not in PROTOCOLS:
        raise ValueError(f"unknown protocol {protocol!r}; protocols: {', '.join(PROTOCOLS)}")
    from adaptation.torque_tracking import TorqueEvaluationLaw, TorqueTrackingLaw

    params = law_params(config)
    law = (
        TorqueTrackingLaw(params, n_joints=2)
        if protocol == "training"
        else TorqueEvaluationLaw(eval_params(config), rng, n_joints=2)
    )
    return {"difficulty": law, "assistance": law, "transparency": law}


def make_model(config: TunnelsConfig, protocol: str = "training"):
    from levels.tunnels.model import TunnelsLevel

    return TunnelsLevel(config, protocol=protocol, control_hz=CONTROL_HZ)


def make_view(config: TunnelsConfig):
    from levels.tunnels.view import TunnelsView

    return TunnelsView(config)


def make_device(config: TunnelsConfig):
    from levels.tunnels.device import FingerExoSim

    return FingerExoSim(config)


def make_player(config: TunnelsConfig, options):
    from levels.tunnels.player import make_player as _make

    return _make(config, options)


#: what the results screen, the progress charts and the report show (in this order)
KEY_METRICS: tuple[str, ...] = (
    "protocol",
    "runs",
    "coins",
    "survival_s",
    "survival_best_s",
    "rms_error",
    "amplitude",
    "frequency",
    "gain",
    "visibility",
    "invalid_samples",
)


def _params(session: Any) -> dict[str, Any]:
    """The level parameters of a stored session (its config's ``params``)."""
    config = session.get("config") or {}
    params = config.get("params", config)
    return params if isinstance(params, dict) else {}


def _condition(session: Any) -> str:
    config = _params(session)
    direction = config.get("direction")
    protocol = str(session.get("protocol", "training"))
    return f"{protocol}/{direction}" if protocol == "training" and direction else protocol


SPEC = register(
    LevelSpec(
        name=NAME,
        title="Tunnels and coins (finger torque tracking)",
        config_cls=TunnelsConfig,
        make_model=make_model,
        make_view=make_view,
        make_device=make_device,
        channel_specs=channel_specs,
        make_laws=make_laws,
        make_player=make_player,
        control_hz=CONTROL_HZ,
        protocols=PROTOCOLS,
        input_help=INPUT_HELP,
        key_metrics=KEY_METRICS,
        score_label="Best run (s + coins)",
        session_condition=_condition,
        metrics=METRICS,
    )
)
