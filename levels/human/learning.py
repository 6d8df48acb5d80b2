"""One model of motor learning for every game's virtual player (docs/virtual-subjects.md).

A virtual subject carries an internal model ``u``: the fraction of a task's
required feed-forward command that it produces by itself (0: naive, 1: fully
learned; it may overshoot slightly). What the subject experiences, not a
schedule, changes ``u``:

(H1) two-rate adaptation (Smith, Ghazizadeh and Shadmehr 2006, eq 2), per trial n::

        x_f[n+1] = A_f x_f[n] + B_f d(e[n]),   x_s[n+1] = A_s x_s[n] + B_s d(e[n]),
        u = x_f + x_s.

     For a fraction ``k`` of a trial (updates within a trial) the same system
     is stepped exactly for a constant error: ``x <- A^k x + B d (1 - A^k)/(1 - A)``,
     so two half trials equal one trial.
(H2) the error the subject experiences. Its own error is ``e_self = 1 - u``.
     The robot's gain g (>0 guidance, <0 error augmentation) takes a share
     of it off the subject: ``(1 - g) e_self``. Concurrent augmented feedback
     (a display of the error the task does not give by itself, like the
     tunnels cursor; visibility v in [0, 1]) lets the subject correct a share
     ``k_fb v`` of it online, so the error it makes is
     ``e = (1 - k_fb v)(1 - g) e_self``, and it breeds reliance: the subject
     leaves that share to the display and learns from ``e_l = (1 - k_fb v) e``
     only. This is the guidance hypothesis (Salmoni, Schmidt and Walter 1984;
     Winstein and Schmidt 1990): feedback improves performance now, leaves
     less error to learn from and less of it learned, so frequent feedback
     does worse once it is withdrawn. When the game measures e (with the
     robot's and the online correction's effects already in it), the
     reliance share is taken off the measurement all the same.
(H3) the challenge point (Guadagnoli and Lee 2004): the learning drive is
     ``d(e_l) = e_l exp(-(e_l / e_c)^2 / 2)``, which rises with the error,
     peaks at ``e_l = e_c`` and falls beyond it; performance also breaks down
     there: motor noise grows by ``max(0, |e| / e_c - 1)``.
(H4) slacking (Emken, Benitez, Sideris, Bobrow and Reinkensmeyer 2007): a
     greedy trade of error against effort makes the internal model decay
     when a robot removes the error; the effort term adds
     ``-lambda_u g+ u`` per trial under guidance g+ = max(g, 0), on top of
     (H1)'s retention (Emken, Benitez and Reinkensmeyer 2007, J NeuroEng Rehabil 4:8).
(H5) retention between sessions: over a gap of h hours the fast state decays
     with tau_f and the slow one with tau_s: ``x <- x exp(-h / tau)``; a
     longer gap forgets more (the ring-wire source gained more from morning
     to afternoon than overnight).

Every parameter is fixed from the literature before any study runs; the
cohort draws them per subject (``levels.human.cohort``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any


@dataclass(frozen=True)
class LearnerParams:
    """Parameters of (H1)-(H5). Per trial unless stated.

    Attributes:
        a_fast, b_fast: fast process retention and learning rate, (0, 1);
            Smith et al. 2006's force-field fit: 0.92, 0.03.
        a_slow, b_slow: slow process, 0.996 and 0.004 in the same fit.
        feedback_gain: k_fb of (H2), share of its error a fully visible
            augmented display lets the subject correct online, and the share
            of what is left that it then leaves to the display instead of
            learning it, [0, 1).
        challenge_error: e_c of (H3), experienced error (fraction of the task
            demand) at which learning peaks, > 0.
        effort_weight: lambda_u of (H4), per trial, [0, 0.1].
        tau_fast_h, tau_slow_h: (H5) time constants between sessions, hours.
    """

    a_fast: float = 0.92
    b_fast: float = 0.03
    a_slow: float = 0.996
    b_slow: float = 0.004
    feedback_gain: float = 0.15
    challenge_error: float = 1.2
    effort_weight: float = 0.004
    tau_fast_h: float = 0.05
    tau_slow_h: float = 70.0

    def __post_init__(self) -> None:
        for name, lo, hi in _RANGES:
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"learner: {name}={v!r} is outside [{lo:g}, {hi:g}]")
        if self.a_slow <= self.a_fast or self.b_slow >= self.b_fast:
            raise ValueError("learner: the slow process must retain more and learn less")

    def to_dict(self) -> dict[str, float]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> LearnerParams:
        known = {f.name for f in fields(cls)}
        return replace(cls(), **{k: float(v) for k, v in data.items() if k in known})


_RANGES = (
    ("a_fast", 0.0, 0.9999),
    ("b_fast", 0.0, 1.0),
    ("a_slow", 0.0, 0.99999),
    ("b_slow", 0.0, 1.0),
    ("feedback_gain", 0.0, 0.99),
    ("challenge_error", 1e-3, 100.0),
    ("effort_weight", 0.0, 0.1),
    ("tau_fast_h", 1e-4, 1e4),
    ("tau_slow_h", 1e-2, 1e6),
)


def _unit(v: float) -> float:
    """``v`` clipped to [0, 1]."""
    return 0.0 if v < 0.0 else (1.0 if v > 1.0 else v)


@dataclass(frozen=True)
class Trial:
    """What one trial (or part of one) looked like to the subject.

    Attributes:
        error: e of (H2), the error the subject made, fraction of the task
            demand (signed; 1 = nothing of the task done): predicted, or the
            game's measurement.
        own_error: e_self of (H2), ``1 - u`` (the error its own command would
            leave without robot and display); the measurement when measured.
        learned: e_l of (H2), the share of e it learns from, ``(1 - k_fb v) e``.
        drive: d(e_l) of (H3), what the learner integrates.
        noise_scale: >= 1, the motor-noise multiplier of (H3)'s breakdown.
    """

    error: float
    own_error: float
    learned: float
    drive: float
    noise_scale: float


class MotorLearner:
    """The internal model of one subject for one task: (H1)-(H5)."""

    def __init__(self, params: LearnerParams | None = None, *, initial: float = 0.0) -> None:
        self.params = params or LearnerParams()
        if not (math.isfinite(initial) and -1.0 <= initial <= 2.0):
            raise ValueError(f"learner: initial={initial!r} is outside [-1, 2]")
        self.x_fast = 0.0
        self.x_slow = float(initial)
        #: trials experienced in all (fractional trials count)
        self.trials = 0.0

    @property
    def u(self) -> float:
        """The internal model, fraction of the task's feed-forward (H1)."""
        return self.x_fast + self.x_slow

    @property
    def skill(self) -> float:
        """``u`` clipped to [0, 1], for players that scale parameters by skill."""
        u = self.u
        return 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)

    def preview(self, assistance: float = 0.0, visibility: float = 0.0) -> Trial:
        """The error a trial would give now, without learning from it (H2, H3)."""
        own = 1.0 - self.u
        keep = 1.0 - self.params.feedback_gain * _unit(visibility)
        return self._trial((1.0 - assistance) * own * keep, own, keep)

    def _trial(self, error: float, own: float, keep: float) -> Trial:
        """(H2, H3) for the error ``error`` made, ``keep`` = 1 − k_fb v."""
        e_c = self.params.challenge_error
        learned = keep * error
        ratio = learned / e_c
        return Trial(
            error=error,
            own_error=own,
            learned=learned,
            drive=learned * math.exp(-0.5 * ratio * ratio),
            noise_scale=1.0 + max(0.0, abs(error) / e_c - 1.0),
        )

    def experience(
        self,
        *,
        assistance: float = 0.0,
        visibility: float = 0.0,
        error: float | None = None,
        trials: float = 1.0,
    ) -> Trial:
        """Learn from ``trials`` trials (may be fractional) and return what they were.

        Args:
            assistance: robot gain g, (H2): 1 removes all error, 0 none,
                negative amplifies it (error augmentation). [-5, 1]. With a
                measured ``error`` it only sets the slacking (H4).
            visibility: visibility v in [0, 1] of the augmented concurrent
                feedback (H2); 0 where the subject sees only the task itself.
            error: the subject's own error as measured by the game (fraction
                of the task demand), with what the robot and the online
                correction did to it already in it; the learner takes the
                reliance share off it (H2). Without it (H2)'s prediction is
                used. A NaN measurement is ignored (no learning).
            trials: how much of a trial this update covers, (0, 100].
        """
        if not (0.0 < trials <= 100.0):
            raise ValueError(f"learner: trials={trials!r} is outside (0, 100]")
        if not (-5.0 <= assistance <= 1.0):
            raise ValueError(f"learner: assistance={assistance!r} is outside [-5, 1]")
        p = self.params
        if error is None:
            trial = self.preview(assistance, visibility)
        elif not math.isfinite(error):
            return self.preview(assistance, visibility)
        else:
            trial = self._trial(error, error, 1.0 - p.feedback_gain * _unit(visibility))
        d = trial.drive
        slack = p.effort_weight * max(assistance, 0.0)
        for name, a, b in (("x_fast", p.a_fast, p.b_fast), ("x_slow", p.a_slow, p.b_slow)):
            a_eff = a * (1.0 - slack)
            ak = a_eff**trials
            x = getattr(self, name)
            # exact k-trial step of x <- a x + b d for constant d (H1)
            gain = trials if a_eff >= 1.0 else (1.0 - ak) / (1.0 - a_eff)
            setattr(self, name, ak * x + b * d * gain)
        self.trials += trials
        return trial

    def rest(self, hours: float) -> None:
        """Forget over a gap of ``hours`` (H5). hours >= 0."""
        if not (math.isfinite(hours) and hours >= 0.0):
            raise ValueError(f"learner: rest of {hours!r} hours")
        p = self.params
        self.x_fast *= math.exp(-hours / p.tau_fast_h)
        self.x_slow *= math.exp(-hours / p.tau_slow_h)

    # -- persistence --------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "x_fast": self.x_fast,
            "x_slow": self.x_slow,
            "trials": self.trials,
            "params": self.params.to_dict(),
        }

    def restore(self, data: Mapping[str, Any]) -> None:
        """Take the state saved by :meth:`to_dict`; a bad entry raises ValueError."""
        try:
            xf = float(data["x_fast"])
            xs = float(data["x_slow"])
            trials = float(data.get("trials", 0.0))
            params = LearnerParams.from_dict(data.get("params", {}))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"learner: bad stored state ({exc})") from None
        if not all(math.isfinite(v) for v in (xf, xs, trials)) or abs(xf) + abs(xs) > 3.0:
            raise ValueError("learner: stored state out of range")
        self.x_fast, self.x_slow, self.trials, self.params = xf, xs, trials, params
