"""Tunnels' metrics by name: label, unit, description, range (``LevelSpec.metrics``)."""

from __future__ import annotations

from levels.base import Metric

JOINT_LABELS = {"mcp": "knuckle (MCP)", "pip": "middle joint (PIP)"}

METRICS: tuple[Metric, ...] = (
    Metric(
        "score",
        "Best run",
        "s + coins",
        "the best run's score: seconds survived in the tunnels plus coins collected",
        lower=0.0,
    ),
    Metric("protocol", "Protocol", description="training (adaptive) or evaluation"),
    Metric(
        "runs", "Runs", description="runs played, a run cut by the session end included", lower=0.0
    ),
    Metric("coins", "Coins", description="coins collected in the session", lower=0.0, per="minute"),
    Metric("survival_s", "Mean survival", "s", "mean time survived per run", lower=0.0),
    Metric(
        "survival_best_s", "Longest run", "s", "the longest time survived in one run", lower=0.0
    ),
    Metric(
        "survival_total_s",
        "Time in the tunnels",
        "s",
        "time survived over all runs",
        lower=0.0,
        per="minute",
    ),
    Metric(
        "best_score", "Best run", "s + coins", "the best run's score (the session score)", lower=0.0
    ),
    Metric(
        "rms_error",
        "RMS tracking error",
        "N·m",
        "RMS of the joint torque's error y − y_d over the valid ticks of the runs",
        elements=JOINT_LABELS,
        lower=0.0,
    ),
    Metric(
        "amplitude",
        "Task amplitude r0",
        description="the task's energy 0..1 (amplitude ∝ √r0) at the end of the session",
        lower=0.0,
        upper=1.0,
    ),
    Metric("frequency", "Task frequency k", "rad/s", "the task's frequency at the end", lower=0.0),
    Metric(
        "gain",
        "Assistance gain",
        description="feed-forward gain k_ff per joint at the end (< 0: error augmentation)",
        elements=JOINT_LABELS,
    ),
    Metric(
        "visibility",
        "Cursor visibility",
        description="how visible each joint's cursor was at the end, 0 (hidden) to 1",
        elements=JOINT_LABELS,
        lower=0.0,
        upper=1.0,
    ),
    Metric(
        "invalid_samples",
        "Invalid samples",
        description="ticks with a missing, flagged, non-finite or out-of-range torque",
        lower=0.0,
    ),
)
