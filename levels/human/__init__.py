"""Models of the people who play: motor learning, impairment, and cohorts of them.

Shared by every game's virtual player; never imports pygame or the games.
"""

from levels.human.cohort import (
    CALIBRATION_ROOT,
    Cohort,
    ParamDistribution,
    calibration_seeds,
    subject_seeds,
)
from levels.human.impairment import Impairment
from levels.human.learning import LearnerParams, MotorLearner, Trial

__all__ = [
    "CALIBRATION_ROOT",
    "calibration_seeds",
    "Cohort",
    "Impairment",
    "LearnerParams",
    "MotorLearner",
    "ParamDistribution",
    "Trial",
    "subject_seeds",
]
