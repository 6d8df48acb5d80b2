"""Mirror-square's metrics by name: label, unit, description, range (``LevelSpec.metrics``)."""

from __future__ import annotations

from levels.base import Metric

METRICS: tuple[Metric, ...] = (
    Metric(
        "score",
        "Score",
        "points",
        "10 points per second in symmetry plus 100 per lap both hands completed; a total "
        "over the session, so charts show it per minute",
        lower=0.0,
        per="minute",
    ),
    Metric("condition", "Condition", description="unassisted, fixed-step, bls or sweep"),
    Metric("laps", "Laps", description="laps both hands completed", lower=0.0, per="minute"),
    Metric(
        "time_in_symmetry_s",
        "Time in symmetry",
        "s",
        "time the mirror error was below the tolerance",
        lower=0.0,
        per="minute",
    ),
    Metric(
        "dissimilarity_mean",
        "Dissimilarity (mean)",
        description="mean over 1 s windows "
        "of L, the squared difference of the hands' normalised features",
        lower=0.0,
    ),
    Metric(
        "dissimilarity_final",
        "Dissimilarity (last quarter)",
        description="mean L over the last quarter of the trial",
        lower=0.0,
    ),
    Metric(
        "adjustment_delay_s",
        "Adjustment delay",
        "s",
        "time until the dissimilarity "
        "reached its steady band; missing when it never dropped beyond its noise",
        lower=0.0,
    ),
    Metric(
        "position_error_mm",
        "Mirror error",
        "mm",
        "mean distance between the following hand and the mirrored leading hand",
        lower=0.0,
    ),
    Metric(
        "force_difference_n",
        "Force difference",
        "N",
        "mean difference of the two hands' force magnitudes",
        lower=0.0,
    ),
    Metric(
        "mean_velocity_error",
        "Speed difference",
        "mm/s",
        "mean over windows of the difference of the hands' mean speeds",
        lower=0.0,
    ),
    Metric(
        "peak_velocity_error",
        "Peak speed difference",
        "mm/s",
        "mean over windows of the difference of the hands' peak speeds",
        lower=0.0,
    ),
    Metric(
        "n_peaks_error", "Speed peak count difference", description="mean over windows", lower=0.0
    ),
    Metric(
        "sparc_impaired",
        "Smoothness, following hand",
        description="SPARC over the hand's strokes (closer to 0 is smoother)",
        upper=0.0,
    ),
    Metric(
        "sparc_healthy",
        "Smoothness, leading hand",
        description="SPARC over the hand's strokes (closer to 0 is smoother)",
        upper=0.0,
    ),
    Metric(
        "damping_impaired",
        "Damping, following hand",
        "N·s/mm",
        "the impaired handle's damping at the end",
        lower=0.0,
    ),
    Metric(
        "damping_healthy",
        "Damping, leading hand",
        "N·s/mm",
        "the healthy handle's damping",
        lower=0.0,
    ),
    Metric(
        "damping_settle_s",
        "Damping settling time",
        "s",
        "until the following hand's damping stayed within ±0.001 N·s/mm of its final level",
        lower=0.0,
    ),
    Metric("windows", "Windows", description="1 s feature windows of the trial", lower=0.0),
)
