"""Between-subject variation: each subject draws its parameters from the study's distributions.

A study names, per parameter, a distribution; a subject's draw comes only from
its own seed, spawned from the study seed with ``numpy.random.SeedSequence``,
so a subject's parameters do not depend on how many others run or in which
order.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

KINDS = ("fixed", "normal", "lognormal", "uniform")


@dataclass(frozen=True)
class ParamDistribution:
    """One parameter's distribution across subjects.

    Attributes:
        kind: ``fixed`` (a), ``normal`` (mean a, sd b), ``lognormal`` (median a,
            geometric sd factor b >= 1), ``uniform`` (a to b).
        a, b: as above.
        lo, hi: every draw is clipped into [lo, hi] (the parameter's valid range).
    """

    kind: str
    a: float
    b: float = 0.0
    lo: float = -math.inf
    hi: float = math.inf

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"distribution kind {self.kind!r}; choose one of {', '.join(KINDS)}")
        for name in ("a", "b"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"distribution {name}={getattr(self, name)!r} is not finite")
        if self.lo > self.hi:
            raise ValueError(f"distribution range [{self.lo}, {self.hi}] is empty")
        if self.kind == "normal" and self.b < 0:
            raise ValueError("normal: sd must be >= 0")
        if self.kind == "lognormal" and (self.a <= 0 or self.b < 1):
            raise ValueError("lognormal: median must be > 0 and the sd factor >= 1")
        if self.kind == "uniform" and self.b < self.a:
            raise ValueError("uniform: b must be >= a")

    def draw(self, rng: np.random.Generator) -> float:
        if self.kind == "fixed":
            v = self.a
        elif self.kind == "normal":
            v = self.a + self.b * float(rng.standard_normal())
        elif self.kind == "lognormal":
            v = self.a * math.exp(math.log(self.b) * float(rng.standard_normal()))
        else:
            v = self.a + (self.b - self.a) * float(rng.random())
        return min(self.hi, max(self.lo, v))

    @classmethod
    def parse(cls, name: str, spec: Any) -> ParamDistribution:
        """From a number (fixed) or a mapping ``{kind=..., a=..., b=..., lo=..., hi=...}``."""
        if isinstance(spec, int | float) and not isinstance(spec, bool):
            return cls("fixed", float(spec))
        if not isinstance(spec, Mapping):
            raise ValueError(f"{name}: give a number or a table with kind, a, b")
        unknown = sorted(set(spec) - {"kind", "a", "b", "lo", "hi"})
        if unknown:
            raise ValueError(f"{name}: unknown key(s) {', '.join(unknown)}")
        try:
            return cls(
                kind=str(spec.get("kind", "fixed")),
                a=float(spec["a"]),
                b=float(spec.get("b", 0.0)),
                lo=float(spec.get("lo", -math.inf)),
                hi=float(spec.get("hi", math.inf)),
            )
        except KeyError:
            raise ValueError(f"{name}: the distribution needs 'a'") from None
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name}: {exc}") from None


@dataclass(frozen=True)
class Cohort:
    """Named parameter distributions; ``draw`` gives one subject's parameters."""

    params: Mapping[str, ParamDistribution]

    def draw(self, rng: np.random.Generator) -> dict[str, float]:
        # sorted: a subject's draw does not depend on the spec's key order
        return {name: self.params[name].draw(rng) for name in sorted(self.params)}

    @classmethod
    def parse(cls, spec: Mapping[str, Any]) -> Cohort:
        return cls({str(k): ParamDistribution.parse(str(k), v) for k, v in spec.items()})


def subject_seeds(study_seed: int, n: int) -> list[int]:
    """``n`` independent subject seeds spawned from ``study_seed`` (SeedSequence)."""
    if n < 0:
        raise ValueError("subject count must be >= 0")
    children = np.random.SeedSequence(int(study_seed)).spawn(n)
    return [int(c.generate_state(1, dtype=np.uint64)[0] >> 1) for c in children]


#: Root entropy of calibration cohorts. A constant that a game derives from its
#: virtual subjects' errors (tunnels' e0, κ_m) is measured on subjects drawn from this
#: root, never on a study's own: a study's subject i of group g is spawned from
#: ``SeedSequence(study_seed, spawn_key=(g, i))``, a calibration subject i from
#: ``SeedSequence(CALIBRATION_ROOT, spawn_key=(CALIBRATION_KEY, i))``. No study has
#: 2**31 − 1 groups, so the two never share a stream, whatever the study seed.
CALIBRATION_ROOT = 0xCA11B4A7E
CALIBRATION_KEY = 2**31 - 1


def calibration_seeds(n: int) -> list[int]:
    """Seeds of calibration subjects 0 .. n-1 (see :data:`CALIBRATION_ROOT`)."""
    if n < 0:
        raise ValueError("subject count must be >= 0")
    out = []
    for i in range(n):
        ss = np.random.SeedSequence(CALIBRATION_ROOT, spawn_key=(CALIBRATION_KEY, i))
        out.append(int(ss.generate_state(1, dtype=np.uint64)[0] >> 1))
    return out
