"""Adaptation state: the four live channels and their bounds.

Each channel is a tuple of floats so one channel can carry one value per joint
or handle. Which element means what (and its unit) is declared per game by a
:class:`ChannelSpec`. Conventions, shared by all games:

- ``difficulty``: task difficulty, game-specific elements (for the generic law a
  single value in [0, 1]; for tunnels ``(amplitude r0, frequency k in rad/s)``).
- ``transparency``: feedback visibility in [0, 1] per feedback cursor.
- ``assistance``: signed gain per joint; > 0 haptic guidance, < 0 error
  augmentation, 0 none.
- ``damping``: viscous damping per handle in the device unit.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

CHANNELS: tuple[str, ...] = ("difficulty", "transparency", "assistance", "damping")


@dataclass(frozen=True)
class AdaptState:
    """The live values of the four channels (see module docstring)."""

    difficulty: tuple[float, ...] = (0.5,)
    transparency: tuple[float, ...] = (1.0,)
    assistance: tuple[float, ...] = (0.0,)
    damping: tuple[float, ...] = ()

    def get(self, channel: str) -> tuple[float, ...]:
        if channel not in CHANNELS:
            raise KeyError(f"unknown channel {channel!r}; channels are {', '.join(CHANNELS)}")
        return getattr(self, channel)

    def with_channel(self, channel: str, values: tuple[float, ...]) -> AdaptState:
        self.get(channel)
        return replace(self, **{channel: tuple(float(v) for v in values)})

    def as_dict(self) -> dict[str, list[float]]:
        return {c: list(self.get(c)) for c in CHANNELS}


@dataclass(frozen=True)
class ChannelSpec:
    """Meaning and bounds of one channel for one game.

    Attributes:
        labels: one name per element, e.g. ``("mcp", "pip")``; empty: channel unused.
        lower: lower bound per element, in ``unit``.
        upper: upper bound per element (≥ lower), in ``unit``.
        initial: the value at session start, within the bounds.
        unit: unit of the elements ("" for dimensionless).
        help: one line for the therapist overlay and the docs.
    """

    labels: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    initial: tuple[float, ...]
    unit: str = ""
    help: str = ""

    def __post_init__(self) -> None:
        n = len(self.labels)
        if not (len(self.lower) == len(self.upper) == len(self.initial) == n):
            raise ValueError("labels, lower, upper and initial need the same length")
        for lo, hi, v in zip(self.lower, self.upper, self.initial, strict=True):
            if not lo <= v <= hi:
                raise ValueError(f"initial value {v} outside [{lo}, {hi}]")

    def clamp(self, values: tuple[float, ...]) -> tuple[float, ...]:
        """Each value clamped to its element's [lower, upper]; ValueError on a wrong length."""
        if len(values) != len(self.labels):
            raise ValueError(f"expected {len(self.labels)} values, got {len(values)}")
        return tuple(
            min(max(float(v), lo), hi)
            for v, lo, hi in zip(values, self.lower, self.upper, strict=True)
        )


@dataclass(frozen=True)
class ChannelSpecs:
    """Specs of all four channels for one game (an empty spec: channel unused)."""

    difficulty: ChannelSpec = field(
        default_factory=lambda: ChannelSpec(("level",), (0.0,), (1.0,), (0.5,))
    )
    transparency: ChannelSpec = field(
        default_factory=lambda: ChannelSpec(("cursor",), (0.0,), (1.0,), (1.0,))
    )
    assistance: ChannelSpec = field(
        default_factory=lambda: ChannelSpec(("gain",), (-1.0,), (1.0,), (0.0,))
    )
    damping: ChannelSpec = field(default_factory=lambda: ChannelSpec((), (), (), ()))

    def get(self, channel: str) -> ChannelSpec:
        if channel not in CHANNELS:
            raise KeyError(f"unknown channel {channel!r}; channels are {', '.join(CHANNELS)}")
        return getattr(self, channel)

    def initial_state(self) -> AdaptState:
        return AdaptState(**{c: self.get(c).initial for c in CHANNELS})
