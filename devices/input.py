"""Device-independent human input: what a level sees of keyboard, mouse, gamepad and camera.

:class:`InputState` lives here, below ``levels/``, so that the input hub
(``devices/input_hub.py``) and scripted input need nothing from the layers
above; ``levels.base`` re-exports it for the levels. Conventions:
docs/protocols.md ("Keyboard, mouse and gamepad").
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field


@dataclass(frozen=True)
class HandPose:
    """A tracked hand (a camera marker held in it), in the input's hand frames.

    Attributes:
        position: the hand in the *space frame*, m: x to the subject's right,
            y up, z towards the subject (ring-wire's tool space), from the
            input's origin (devices/camera: a point in front of the camera).
        rotvec: the hand's orientation in the space frame, rotation vector
            (rad, the platform's pose convention); zero when the marker faces
            the camera upright.
        grip: grasp closure in [0, 1] (0 open, 1 closed).
        on_table: the hand projected onto the table plane, (x, y) in m in the
            *table frame* (x to the subject's right, y away from the subject,
            origin at the table marker's centre); None until a table marker
            has been calibrated.
        visible: the hand was seen in the newest camera frame.
        lost_s: seconds since it was last seen (0 while visible); the pose is
            the last one seen.
    """

    position: tuple[float, float, float]
    rotvec: tuple[float, float, float] = (0.0, 0.0, 0.0)
    grip: float = 0.0
    on_table: tuple[float, float] | None = None
    visible: bool = True
    lost_s: float = 0.0


@dataclass(frozen=True)
class InputState:
    """Raw human input this tick, already device-independent.

    Attributes:
        axes: named analog axes in [-1, 1]: ``lx ly rx ry`` (gamepad sticks,
            y up is positive), ``lt rt`` triggers in [0, 1].
        keys: names of held keys as pygame spells them (``"w"``, ``"up"``).
        pointer: pointer position normalised to the window, (x, y) in [0, 1],
            y down; None when the pointer is outside or unused.
        buttons: held mouse/gamepad buttons (``"mouse1"``, ``"a"``).
        hands: tracked hands by name (``"right"``, ``"left"``) from a camera
            (``devices.camera.CameraInput.merge``); empty without one.
    """

    axes: Mapping[str, float] = field(default_factory=dict)
    keys: frozenset[str] = frozenset()
    pointer: tuple[float, float] | None = None
    buttons: frozenset[str] = frozenset()
    hands: Mapping[str, HandPose] = field(default_factory=dict)

    def axis(self, name: str) -> float:
        return float(self.axes.get(name, 0.0))

    def key_axis(self, positive: str, negative: str) -> float:
        """+1 / -1 / 0 from a pair of keys."""
        return float(positive in self.keys) - float(negative in self.keys)

    def hand(self, name: str) -> HandPose | None:
        """The tracked hand ``name`` (``"right"``, ``"left"``), None if there is none."""
        return self.hands.get(name)


NO_INPUT = InputState()
