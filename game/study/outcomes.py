"""A session's metrics as the study's outcomes: one number per outcome name."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any  # Any: metrics (JSON)

import numpy as np


def flat_metric(metrics: Mapping[str, Any], name: str) -> float:
    """A session outcome as one number: a scalar, ``name.key`` of a dict, or a list's mean.

    ``name.key`` of a list of dicts is the mean of each element's ``key``
    (tunnels' ``run_log.score``: the mean score of the session's trials).
    A metric that is missing or not numeric gives NaN (reported, never invented).
    """
    head, _, key = name.partition(".")
    value: Any = metrics.get(name, metrics.get(head) if key else None)
    if key and isinstance(value, Mapping):
        value = value.get(key)
    elif key and isinstance(value, list | tuple):
        value = [v.get(key) for v in value if isinstance(v, Mapping)]
    if isinstance(value, Mapping):  # a dict metric without a key: the mean of its elements
        value = [v for v in value.values() if isinstance(v, int | float)]
    if isinstance(value, list | tuple):
        nums = [float(v) for v in value if isinstance(v, int | float) and math.isfinite(v)]
        return float(np.mean(nums)) if nums else math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        return math.nan
    return float(value)
