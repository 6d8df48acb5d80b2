"""Ring-wire: bimanual steady-hand 3D game with an active constraint (docs/ring-wire.md).

Registers the level ``ring-wire`` (480 Hz control: rules, guidance, physics
and recording). Adaptation channels: ``assistance = (alpha,)``, the
intensity of the active constraint, driven per repetition by
assistance-as-needed across sessions (:mod:`levels.ring_wire.laws`); the
other channels are unused.
"""

from __future__ import annotations

from typing import Any

from levels.base import LevelSpec, register
from levels.ring_wire.config import RingWireConfig
from levels.ring_wire.laws import channel_specs, make_laws
from levels.ring_wire.metrics import METRICS

NAME = "ring-wire"
CONTROL_HZ = 480  # a multiple of 60 Hz, >= 480 Hz (the source's guidance ran at 500 Hz)

INPUT_HELP: tuple[str, ...] = (
    "gamepad: left stick moves the active tool in the view plane, triggers move it in depth, "
    "right stick turns the wrist; RB closes the jaws; Y switches hands",
    "mouse: moving it moves the active tool in the view plane (wheel: depth where the input "
    "hub provides it); right button closes the jaws",
    "keyboard: W/A/S/D or arrows move, Q/E depth, I/K J/L U/O turn the wrist, "
    "Space closes the jaws, Tab switches hands",
    "camera: marker 0 is the right tool and marker 1 the left, position and orientation "
    "from the marker (rot_gain=2 by default: a flat marker is seen only while it faces the "
    "camera, and the wire turns the wrist 90-177 degrees, so the tool turns twice the "
    "marker); "
    "Space / RB close the right jaws, Left Shift / LB the left (or grip=markers)",
    "virtual player: --player virtual:skill=0.3,noise_mm=1.5,delay_s=0.12,rest_h=4",
    "real device: two tools' poses and jaw closures in ([x, y, z, rx, ry, rz, grasp] each, "
    "14 DOF), a wrench per tool out; the level moves the ring itself",
)


def _make_model(config: RingWireConfig, protocol: str = "training") -> Any:
    from levels.ring_wire.model import RingWireLevel

    return RingWireLevel(config, protocol)


def _make_view(config: RingWireConfig) -> Any:
    from levels.ring_wire.view import RingWireView

    return RingWireView(config)


def _make_device(config: RingWireConfig) -> Any:
    from levels.ring_wire.device import RingWireDevice

    return RingWireDevice()


def _compare_sessions(sessions: Any) -> list[tuple[str, list[str]]]:
    from levels.ring_wire.view import comparison_rows

    return comparison_rows(sessions)


def _subject_config(config: RingWireConfig, store: Any, subject_id: str) -> Any:
    """The config with the subject's session index, from its stored schedule (no notice:
    an unreadable schedule is reported by the session when it restores the law)."""
    import dataclasses

    from levels.ring_wire.laws import STATE_KEY, stored_session_index

    data = store.load_state(subject_id, NAME, STATE_KEY)
    return dataclasses.replace(config, session_index=stored_session_index(data)), None


def _make_player(config: RingWireConfig, options: Any) -> Any:
    from levels.ring_wire.player import make_player

    return make_player(config, options)


#: what the results screen shows (lists: one value per repetition)
KEY_METRICS: tuple[str, ...] = (
    "group",
    "session_index",
    "repetitions",
    "mean_performance",
    "performance",
    "assistance",
    "completion_time_s",
    "translation_rmse_mm",
    "rotation_rmse_deg",
    "contacts",
)

SPEC = register(
    LevelSpec(
        name=NAME,
        title="Ring and wire",
        config_cls=RingWireConfig,
        make_model=_make_model,
        make_view=_make_view,
        make_device=_make_device,
        channel_specs=channel_specs,
        make_laws=make_laws,
        subject_config=_subject_config,
        make_player=_make_player,
        compare_sessions=_compare_sessions,
        control_hz=CONTROL_HZ,
        protocols=("training", "evaluation"),
        input_help=INPUT_HELP,
        key_metrics=KEY_METRICS,
        score_label="Mean performance",
        metrics=METRICS,
    )
)
