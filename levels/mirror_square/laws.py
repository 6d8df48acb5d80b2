"""Adaptation wiring of mirror-square: which law drives the damping channel.

The damping channel is ``(k_healthy, k_impaired)`` in N·s/mm. Per condition:

- ``unassisted``: no law; the impaired damping stays at ``impaired_damping``.
- ``fixed-step``: :class:`adaptation.damping.DampingLaw` with the fixed-step rule.
- ``bls``: the same law with the BLS model (subject model from ``model_path``,
  else the shipped default; an unusable model falls back to the fixed-step
  rule with a message).
- ``sweep``: :class:`adaptation.damping.DampingSweepLaw` steps ``k_impaired``
  through the pre-train schedule (``sweep_start`` .. ``sweep_stop`` by ``sweep_step``, each held
  ``sweep_hold_s``).

Both damping laws consume ``perf.signals["speed_healthy"/"speed_impaired"]``
(mm/s), decide once per ``window_s`` and spread the log-interpolated
sub-steps over the next window (docs/adaptation.md).
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from adaptation.engine import Law
from adaptation.state import ChannelSpec, ChannelSpecs
from levels.mirror_square.config import K_MAX, K_MIN, MirrorSquareConfig

log = logging.getLogger(__name__)


_UNUSED = ChannelSpec((), (), (), ())


def channel_specs(config: MirrorSquareConfig) -> ChannelSpecs:
    # only damping adapts here; the other channels are declared empty so the
    # therapist overlay does not offer knobs that would do nothing
    return ChannelSpecs(
        difficulty=_UNUSED,
        transparency=_UNUSED,
        assistance=_UNUSED,
        damping=ChannelSpec(
            ("healthy", "impaired"),
            (K_MIN, K_MIN),
            (K_MAX, K_MAX),
            (config.healthy_damping, config.impaired_damping),
            unit="N·s/mm",
            help="viscous damping of each handle; the impaired one is adapted",
        ),
    )


def sweep_values(config: MirrorSquareConfig) -> np.ndarray:
    """The pre-train damping schedule, N·s/mm (one value per hold, eq. 4.9)."""
    from adaptation.damping import sweep_schedule

    return sweep_schedule(
        config.sweep_start, config.sweep_stop, config.sweep_step, config.sweep_hold_s
    )[:, 1]


def damping_params(config: MirrorSquareConfig, method: str) -> Any:
    from adaptation.damping import DampingParams

    return DampingParams(
        window_s=config.window_s,
        method=method,
        fixed_step=config.fixed_step,
        dk_limit=config.dk_limit,
        num_substeps=config.num_substeps,
        decay=config.decay,
        threshold=config.threshold,
        k_min=K_MIN,
        k_max=K_MAX,
    )


def make_laws(
    config: MirrorSquareConfig, protocol: str, rng: np.random.Generator
) -> dict[str, Law]:  # noqa: ARG001 - the laws are deterministic
    """Laws of the condition (see the module docstring)."""
    cond = config.condition
    if cond == "unassisted":
        return {}
    if cond == "sweep":
        from adaptation.damping import DampingSweepLaw, sweep_schedule

        sched = sweep_schedule(
            config.sweep_start, config.sweep_stop, config.sweep_step, config.sweep_hold_s
        )
        return {"damping": DampingSweepLaw(sched, config.window_s)}
    from adaptation.damping import DampingLaw
    from levels.mirror_square.bundle import resolve_model

    bundle, message = resolve_model(config.model_path)
    normalizer = bundle.normalizer if bundle is not None else None
    if cond == "bls" and bundle is not None:
        law = DampingLaw(damping_params(config, "bls"), bundle.model, normalizer)
    else:
        if cond == "bls":
            log.warning("bls condition without a model: %s", message)
        law = DampingLaw(damping_params(config, "fixed-step"), None, normalizer)
    return {"damping": law}
