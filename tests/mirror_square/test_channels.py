"""Mirror-square adapts only damping: the other channels are declared empty."""

from __future__ import annotations

import numpy as np

from adaptation.challenge import generic_laws
from levels.base import get


def test_only_damping_is_a_channel() -> None:
    spec = get("mirror-square")
    config = spec.default_config()
    specs = spec.channel_specs(config)
    assert specs.damping.labels == ("healthy", "impaired")
    assert specs.damping.unit == "N·s/mm"
    for unused in ("difficulty", "transparency", "assistance"):
        assert specs.get(unused).labels == ()
    state = specs.initial_state()
    assert state.damping == (config.healthy_damping, config.impaired_damping)
    # so no generic difficulty law is added to a game without a difficulty channel
    laws = spec.make_laws(config, "training", np.random.default_rng(0))
    assert "difficulty" not in generic_laws(specs, laws)
