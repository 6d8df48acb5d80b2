"""EMG trigger: sEMG-decoded intention triggers exoskeleton motion (docs/emg-trigger.md).

Registers the level ``emg-trigger`` (120 Hz ticks: rules, decoder
hand-over, cues, recording; inside each tick the exoskeleton's joint
controllers run 5 steps of their own 600 Hz loop, each 4 physics sub-steps). The pure
models: harmonic-drive joints (:mod:`levels.emg_trigger.joint`), controllers
and the desired trajectory (:mod:`levels.emg_trigger.controller`), the level
(:mod:`levels.emg_trigger.model`), the simulated EMG device
(:mod:`levels.emg_trigger.device`) and the virtual player
(:mod:`levels.emg_trigger.player`).

The subject's decoder is saved with the subject (:mod:`levels.emg_trigger.subject`).
"""

from __future__ import annotations

from typing import Any

from levels.base import LevelSpec, register
from levels.emg_trigger.config import CONTROL_HZ, EmgTriggerConfig
from levels.emg_trigger.laws import channel_specs, make_laws
from levels.emg_trigger.metrics import METRICS

NAME = "emg-trigger"

INPUT_HELP: tuple[str, ...] = (
    "gamepad: LT is the flexor activation, RT the extensor activation (analog); "
    "Y recalibrates when offered",
    "keyboard: hold F or Left to flex, E or Right to extend; C recalibrates when offered",
    "virtual player: --player virtual:skill=0.5,rest_h=18 (reaction time and errors learn)",
    "EMG sources: --device sim (simulated, default), emgfile:path=DIR_OR_FILE, lsl:type=EMG",
)


def _make_model(config: EmgTriggerConfig, protocol: str = "training") -> Any:
    from levels.emg_trigger.model import EmgTriggerLevel

    return EmgTriggerLevel(config, protocol)


def _make_view(config: EmgTriggerConfig) -> Any:
    from levels.emg_trigger.view import EmgTriggerView

    return EmgTriggerView(config)


def _make_device(config: EmgTriggerConfig) -> Any:
    from levels.emg_trigger.device import EmgSimDevice

    return EmgSimDevice(rate_hz=config.emg_rate)


def _make_player(config: EmgTriggerConfig, options: Any) -> Any:
    from levels.emg_trigger.player import make_player

    return make_player(config, options)


def _subject_config(config: EmgTriggerConfig, store: Any, subject_id: str) -> Any:
    from levels.emg_trigger.subject import config_for_subject

    return config_for_subject(config, store, subject_id)


SPEC = register(
    LevelSpec(
        name=NAME,
        title="EMG trigger",
        config_cls=EmgTriggerConfig,
        make_model=_make_model,
        make_view=_make_view,
        make_device=_make_device,
        channel_specs=channel_specs,
        make_laws=make_laws,
        make_player=_make_player,
        subject_config=_subject_config,
        control_hz=CONTROL_HZ,
        protocols=("training", "evaluation"),
        input_help=INPUT_HELP,
        key_metrics=(
            "controller",
            "triggers",
            "correct",
            "false_triggers",
            "missed",
            "balanced_accuracy",
            "decision_latency_ms",
            "tracking_rmse_rad",
        ),
        metrics=METRICS,
    )
)
