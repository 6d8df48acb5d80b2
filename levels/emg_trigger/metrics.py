"""EMG trigger's metrics by name: label, unit, description, range (``LevelSpec.metrics``)."""

from __future__ import annotations

from levels.base import Metric

METRICS: tuple[Metric, ...] = (
    Metric(
        "score",
        "Score",
        "points",
        "points for correct triggers (more for quick ones) less a penalty per false one, "
        "never below 0; a total over the session, so charts show it per minute",
        lower=0.0,
        per="minute",
    ),
    Metric("controller", "Controller", description="the exoskeleton's joint controller"),
    Metric("triggers", "Triggers", description="movements the decoded EMG started", lower=0.0),
    Metric(
        "correct",
        "Correct triggers",
        description="triggers of the cued movement in time",
        lower=0.0,
    ),
    Metric(
        "false_triggers",
        "False triggers",
        description="triggers without a cue or of the other movement",
        lower=0.0,
    ),
    Metric("missed", "Missed cues", description="cues without a trigger", lower=0.0),
    Metric("cues", "Cues", description="cues shown", lower=0.0),
    Metric(
        "balanced_accuracy",
        "Balanced accuracy",
        description="mean recall over the classes cued, 0 to 1",
        lower=0.0,
        upper=1.0,
        needs="cues",
    ),
    Metric(
        "decision_latency_ms",
        "Decision latency",
        "ms",
        "median time from a cue's onset to its correct trigger, reaction time included",
        lower=0.0,
    ),
    Metric(
        "tracking_rmse_rad",
        "RMS tracking error",
        "rad",
        "RMS joint angle error over the movements",
        elements={"wrist": "wrist", "elbow": "elbow"},
        lower=0.0,
    ),
    Metric(
        "calibrated",
        "Decoder trained",
        description="the subject's EMG decoder was trained or loaded",
    ),
)
