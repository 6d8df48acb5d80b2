"""Mirror-square: bilateral mirror training with BLS / fixed-step damping adaptation."""

from __future__ import annotations

from typing import Any

from levels.base import LevelSpec, register
from levels.mirror_square.config import MirrorSquareConfig
from levels.mirror_square.laws import channel_specs, make_laws
from levels.mirror_square.metrics import METRICS


def _make_model(config: MirrorSquareConfig, protocol: str = "training") -> Any:
    # both protocols run the same trial; the condition parameter selects the adaptation
    from levels.mirror_square.model import MirrorSquareLevel

    return MirrorSquareLevel(config)


def _make_view(config: MirrorSquareConfig) -> Any:
    from levels.mirror_square.view import MirrorSquareView

    return MirrorSquareView(config)


def _make_device(config: MirrorSquareConfig) -> Any:
    from levels.mirror_square.device import MirrorHandlesDevice
    from levels.mirror_square.model import start_positions

    k = (config.healthy_damping,) * 2 + (config.impaired_damping,) * 2
    return MirrorHandlesDevice(config.mass_kg, k, start_positions(config.half_side_m))


def _subject_config(config: MirrorSquareConfig, store: Any, subject_id: str) -> Any:
    from levels.mirror_square.subject import config_for_subject

    return config_for_subject(config, store, subject_id)


def _compare_sessions(sessions: Any) -> list[tuple[str, list[str]]]:
    from levels.mirror_square.view import comparison_rows

    return comparison_rows(sessions)


def _make_player(config: MirrorSquareConfig, options: Any) -> Any:
    from levels.mirror_square.player import make_player

    return make_player(config, options)


#: what the results screen, the progress charts and the report show (in this order)
KEY_METRICS: tuple[str, ...] = (
    "condition",
    "laps",
    "time_in_symmetry_s",
    "dissimilarity_mean",
    "dissimilarity_final",
    "adjustment_delay_s",
    "position_error_mm",
    "force_difference_n",
    "mean_velocity_error",
    "sparc_impaired",
    "sparc_healthy",
    "damping_impaired",
    "damping_healthy",
)


def _params(session: Any) -> dict[str, Any]:
    """The level parameters of a stored session (its config's ``params``)."""
    config = session.get("config") or {}
    params = config.get("params", config)
    return params if isinstance(params, dict) else {}


def _condition(session: Any) -> str:
    config = _params(session)
    return f"{session.get('protocol', 'training')}/{config.get('condition', '?')}"


def _is_calibration(session: Any) -> bool:
    # the pre-train sweep walks the damping through fixed steps to train a model
    return _params(session).get("condition") == "sweep"


SPEC = register(
    LevelSpec(
        name="mirror-square",
        title="Mirror square",
        config_cls=MirrorSquareConfig,
        make_model=_make_model,
        subject_config=_subject_config,
        compare_sessions=_compare_sessions,
        make_view=_make_view,
        make_device=_make_device,
        channel_specs=channel_specs,
        make_laws=make_laws,
        make_player=_make_player,
        control_hz=240,
        protocols=("training", "evaluation"),
        key_metrics=KEY_METRICS,
        score_label="Score (symmetry + laps)",
        session_condition=_condition,
        is_calibration=_is_calibration,
        metrics=METRICS,
        input_help=(
            "impaired handle: mouse (virtual spring, capped force) or left stick",
            "healthy handle: W/A/S/D or arrow keys, or right stick",
            "camera: the left hand's marker (1) pulls the healthy handle and the right "
            "hand's (0) the impaired one, over the table marker (4) where the squares "
            "are drawn (camera_healthy, camera_centre_x_mm, camera_centre_y_mm)",
            "--player virtual:healthy=virtual|replay|none,impaired=virtual|none,impairment=0.6",
        ),
    )
)
