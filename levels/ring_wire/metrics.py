"""Ring-wire's metrics by name: label, unit, description, range (``LevelSpec.metrics``).

The per-repetition lists are described per element (repetition 1, 2, ...);
a session without a completed repetition has no performance: its mean and its
score are missing (``needs="repetitions"``), never 0.
"""

from __future__ import annotations

from levels.base import Metric

METRICS: tuple[Metric, ...] = (
    Metric(
        "score",
        "Mean performance",
        "%",
        "mean performance of the completed repetitions × 100 (1 at best, 0 at worst)",
        lower=0.0,
        upper=100.0,
        needs="repetitions",
    ),
    Metric("group", "Group", description="assisted or control (the law that sets α)"),
    Metric(
        "session_index",
        "Session number",
        description="the subject's ring-wire session, 1 for the first",
        lower=1.0,
        live=False,
    ),
    Metric("protocol", "Protocol", description="training or evaluation"),
    Metric("repetitions", "Repetitions", description="repetitions completed", lower=0.0),
    Metric(
        "mean_performance",
        "Mean performance",
        description="mean of the repetitions' performance, 0 (worst) to 1 (best)",
        lower=0.0,
        upper=1.0,
        needs="repetitions",
    ),
    Metric(
        "performance",
        "Performance",
        description="per repetition: mean of the normalised time, translation and rotation "
        "errors, 0 (worst) to 1 (best)",
        lower=0.0,
        upper=1.0,
    ),
    Metric(
        "assistance",
        "Assistance α",
        description="per repetition: the active constraint's intensity, 0 (none) to 1",
        lower=0.0,
        upper=1.0,
    ),
    Metric(
        "completion_time_s",
        "Completion time",
        "s",
        "per repetition: start to end marker",
        lower=0.0,
    ),
    Metric(
        "translation_rmse_mm",
        "RMS distance from the wire",
        "mm",
        "per repetition: RMS distance of the ring from the wire",
        lower=0.0,
    ),
    Metric(
        "translation_max_mm", "Largest distance from the wire", "mm", "per repetition", lower=0.0
    ),
    Metric(
        "rotation_rmse_deg",
        "RMS tilt",
        "°",
        "per repetition: RMS tilt of the ring against the wire",
        lower=0.0,
    ),
    Metric(
        "contacts",
        "Wire contacts",
        description="per repetition: times the ring touched the wire",
        lower=0.0,
    ),
    Metric(
        "contact_time_s",
        "Contact time",
        "s",
        "per repetition: time the ring touched the wire",
        lower=0.0,
    ),
    Metric("timed_out", "Timed out", description="per repetition: ended by the time limit"),
    Metric(
        "voided_repetitions",
        "Voided repetitions",
        description="repetitions redone because the ring fell off the wire",
        lower=0.0,
    ),
    Metric("ring_resets", "Ring resets", description="times the ring was put back", lower=0.0),
)
