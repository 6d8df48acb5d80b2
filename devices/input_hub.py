"""InputHub: pygame keyboard, mouse and gamepad events → :class:`devices.input.InputState`.

The app feeds every pygame event to :meth:`InputHub.handle`; the session asks
:meth:`InputHub.state` once per tick or frame. pygame is imported on the first
``handle`` call, never at import time. Mapping conventions (docs/protocols.md):

- keyboard: ``keys`` holds the pygame names of held keys (``"w"``, ``"up"``,
  ``"space"``); focus loss releases every key so that none sticks.
- mouse: ``pointer`` is the position normalised to the window, (x, y) in
  [0, 1] with y down, None when the pointer left the window or never moved;
  held buttons are ``"mouse1"`` (left), ``"mouse2"`` (middle), ``"mouse3"`` (right).
- gamepad (pygame joystick API, SDL's Linux layout by default): sticks
  ``lx ly rx ry`` in [-1, 1] with y up positive and a radial dead zone,
  triggers ``lt rt`` in [0, 1]; buttons ``a b x y lb rb back start guide ls rs``
  and the hat as ``dpad_up dpad_down dpad_left dpad_right``. Pads may be
  plugged in or pulled out at any time (JOYDEVICEADDED / JOYDEVICEREMOVED);
  the first connected pad is the active one.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from devices.input import InputState

SOURCES: tuple[str, ...] = ("keyboard", "mouse", "gamepad")
#: the camera input (``devices.camera``): it adds ``InputState.hands``; the hub itself
#: never produces hands
CAMERA = "camera"


def radial_dead_zone(x: float, y: float, dead_zone: float) -> tuple[float, float]:
    """Stick dead zone with rescaling.

    Inside radius ``dead_zone`` the stick reads (0, 0); outside, the radius
    is mapped linearly from [dead_zone, 1] onto [0, 1] keeping the direction:
    r' = min(1, (r − d) / (1 − d)). Inputs in [-1, 1].
    """
    r = math.hypot(x, y)
    if r <= dead_zone or not math.isfinite(r):
        return 0.0, 0.0
    scaled = min(1.0, (r - dead_zone) / (1.0 - dead_zone))
    return x / r * scaled, y / r * scaled


def trigger_value(raw: float, dead_zone: float) -> float:
    """Trigger axis: SDL reports -1 at rest and +1 fully pressed; result in [0, 1]."""
    v = (raw + 1.0) * 0.5
    if not math.isfinite(v) or v <= dead_zone:
        return 0.0
    return min(1.0, (v - dead_zone) / (1.0 - dead_zone))


def restrict_inputs(inputs: InputState, sources: Iterable[str]) -> InputState:
    """``inputs`` with everything from sources outside ``sources`` removed.

    For a session whose device may only be played by some sources (see
    ``devices.registry.input_sources``) while the hub listens to all of them
    (menus, overlays). Mouse buttons are the ``mouseN`` ones; every other
    button and every axis belongs to the gamepad; ``hands`` belong to the
    camera (:data:`CAMERA`).
    """
    src = set(sources)
    camera = CAMERA in src
    if src.issuperset(SOURCES) and (camera or not inputs.hands):
        return inputs
    mouse = "mouse" in src
    pad = "gamepad" in src
    buttons = frozenset(b for b in inputs.buttons if (mouse if b.startswith("mouse") else pad))
    return InputState(
        axes=dict(inputs.axes) if pad else {},
        keys=inputs.keys if "keyboard" in src else frozenset(),
        pointer=inputs.pointer if mouse else None,
        buttons=buttons,
        hands=dict(inputs.hands) if camera else {},
    )


@dataclass(frozen=True)
class GamepadMapping:
    """Joystick axis/button indices → names. The default is SDL2's Linux Xbox layout.

    Attributes:
        axes: axis index → ``lx ly rx ry lt rt``.
        buttons: button index → name.
        invert_y: stick axes whose sign flips so that up is positive.
        dead_zone: radial stick dead zone, fraction of full deflection.
        trigger_dead_zone: trigger dead zone, fraction of full travel.
    """

    axes: Mapping[int, str] = field(
        default_factory=lambda: {0: "lx", 1: "ly", 2: "lt", 3: "rx", 4: "ry", 5: "rt"}
    )
    buttons: Mapping[int, str] = field(
        default_factory=lambda: {
            0: "a",
            1: "b",
            2: "x",
            3: "y",
            4: "lb",
            5: "rb",
            6: "back",
            7: "start",
            8: "guide",
            9: "ls",
            10: "rs",
        }  # fmt: skip
    )
    invert_y: tuple[str, ...] = ("ly", "ry")
    dead_zone: float = 0.15
    trigger_dead_zone: float = 0.05


#: pads with only four axes (no analog triggers)
FOUR_AXIS_MAPPING = GamepadMapping(axes={0: "lx", 1: "ly", 2: "rx", 3: "ry"})


@dataclass
class _Pad:
    instance_id: int
    name: str
    mapping: GamepadMapping
    handle: Any = None  # the pygame Joystick; kept open so SDL keeps sending its events
    raw: dict[str, float] = field(default_factory=dict)
    buttons: set[str] = field(default_factory=set)


class InputHub:
    """Collect human input from pygame events.

    Args:
        sources: the input sources this hub listens to (others are ignored).
        mapping: gamepad mapping for pads with six or more axes.
        open_joystick: device index → joystick object (default
            ``pygame.joystick.Joystick``); injectable for tests.
    """

    def __init__(
        self,
        sources: Iterable[str] = SOURCES,
        mapping: GamepadMapping | None = None,
        open_joystick: Callable[[int], Any] | None = None,
    ) -> None:
        self.sources = sources  # validated by the setter
        self.mapping = mapping or GamepadMapping()
        self._open_joystick = open_joystick
        self._pg: Any = None
        self._keys: set[str] = set()
        self._mouse_buttons: set[str] = set()
        self._mouse_pos: tuple[float, float] | None = None
        self._mouse_inside = True
        self._pads: dict[int, _Pad] = {}
        self._events: list[tuple[str, dict]] = []
        self._version = 0
        self._cache: tuple[int, tuple[int, int], InputState] | None = None
        self.counters: dict[str, int] = {"events": 0, "bad_events": 0, "ignored": 0}

    # ------------------------------------------------------------ sources
    @property
    def sources(self) -> tuple[str, ...]:
        return self._sources

    @sources.setter
    def sources(self, value: Iterable[str]) -> None:
        sources = tuple(value)
        bad = [s for s in sources if s not in SOURCES and s != CAMERA]  # camera: hands only
        if bad:
            valid = ", ".join((*SOURCES, CAMERA))
            raise ValueError(f"unknown input source(s) {bad}; valid: {valid}")
        self._sources = sources
        self._version = getattr(self, "_version", 0) + 1

    @property
    def gamepads(self) -> list[dict[str, Any]]:
        """Connected pads, active first: instance id and name."""
        return [{"instance_id": p.instance_id, "name": p.name} for p in self._pads.values()]

    def drain_events(self) -> list[tuple[str, dict]]:
        """Hot-plug events since the last call: gamepad_added / gamepad_lost / gamepad_error."""
        events, self._events = self._events, []
        return events

    # ------------------------------------------------------------ events
    def _pygame(self) -> Any:
        if self._pg is None:
            import pygame

            self._pg = pygame
        return self._pg

    def handle(self, event: Any) -> None:
        """Update the input state from one pygame event; never raises on odd events."""
        self.counters["events"] += 1
        try:
            self._handle(event)
        except (AttributeError, KeyError, TypeError, ValueError, IndexError):
            self.counters["bad_events"] += 1

    def _handle(self, event: Any) -> None:
        pg = self._pygame()
        et = event.type
        src = self._sources
        if et in (pg.KEYDOWN, pg.KEYUP):
            if "keyboard" not in src:
                return
            name = pg.key.name(event.key)
            if et == pg.KEYDOWN:
                self._keys.add(name)
            else:
                self._keys.discard(name)
        elif et == pg.MOUSEMOTION:
            if "mouse" not in src:
                return
            x, y = event.pos
            self._mouse_pos = (float(x), float(y))
            self._mouse_inside = True
        elif et in (pg.MOUSEBUTTONDOWN, pg.MOUSEBUTTONUP):
            if "mouse" not in src or event.button > 3:  # 4/5: legacy wheel events
                return
            name = f"mouse{int(event.button)}"
            if et == pg.MOUSEBUTTONDOWN:
                self._mouse_buttons.add(name)
                pos = getattr(event, "pos", None)
                if pos is not None:
                    self._mouse_pos = (float(pos[0]), float(pos[1]))
            else:
                self._mouse_buttons.discard(name)
        elif et == pg.WINDOWLEAVE:
            self._mouse_inside = False
        elif et == pg.WINDOWENTER:
            self._mouse_inside = True
        elif et == pg.WINDOWFOCUSLOST:
            # key-up events are lost with the focus: release everything
            self._keys.clear()
            self._mouse_buttons.clear()
            for each in self._pads.values():
                each.buttons.clear()
        elif et == pg.JOYDEVICEADDED:
            if "gamepad" in src:
                self._add_pad(event.device_index)
            else:
                self.counters["ignored"] += 1
                return
        elif et == pg.JOYDEVICEREMOVED:
            self._remove_pad(event.instance_id)
        elif et == pg.JOYAXISMOTION:
            pad = self._pads.get(event.instance_id)
            if pad is None or "gamepad" not in src:
                return
            name = pad.mapping.axes.get(int(event.axis))
            if name is None:
                return
            pad.raw[name] = float(event.value)
        elif et in (pg.JOYBUTTONDOWN, pg.JOYBUTTONUP):
            pad = self._pads.get(event.instance_id)
            if pad is None or "gamepad" not in src:
                return
            name = pad.mapping.buttons.get(int(event.button), f"button{int(event.button)}")
            if et == pg.JOYBUTTONDOWN:
                pad.buttons.add(name)
            else:
                pad.buttons.discard(name)
        elif et == pg.JOYHATMOTION:
            pad = self._pads.get(event.instance_id)
            if pad is None or "gamepad" not in src:
                return
            hx, hy = event.value
            for name in ("dpad_left", "dpad_right", "dpad_up", "dpad_down"):
                pad.buttons.discard(name)
            if hx:
                pad.buttons.add("dpad_right" if hx > 0 else "dpad_left")
            if hy:
                pad.buttons.add("dpad_up" if hy > 0 else "dpad_down")
        else:
            return
        self._version += 1

    def _add_pad(self, device_index: int) -> None:
        try:
            if self._open_joystick is not None:
                joy = self._open_joystick(device_index)
            else:
                pg = self._pygame()
                if not pg.joystick.get_init():
                    pg.joystick.init()
                joy = pg.joystick.Joystick(device_index)
            instance_id = int(joy.get_instance_id())
            name = str(joy.get_name())
            n_axes = int(joy.get_numaxes())
        except Exception as exc:  # pygame.error, a pad gone again before we opened it
            self._events.append(
                ("gamepad_error", {"device_index": device_index, "error": str(exc)})
            )
            return
        if instance_id in self._pads:
            return
        mapping = self.mapping if n_axes >= 6 or n_axes == 0 else FOUR_AXIS_MAPPING
        pad = _Pad(instance_id, name, mapping, joy)
        for index, axis in mapping.axes.items():
            if index < n_axes:
                try:
                    pad.raw[axis] = float(joy.get_axis(index))
                except Exception:
                    pad.raw[axis] = -1.0 if axis in ("lt", "rt") else 0.0
        self._pads[instance_id] = pad
        self._events.append(("gamepad_added", {"instance_id": instance_id, "name": name}))

    def _remove_pad(self, instance_id: int) -> None:
        pad = self._pads.pop(int(instance_id), None)
        if pad is None:
            return
        self._events.append(("gamepad_lost", {"instance_id": pad.instance_id, "name": pad.name}))
        if pad.handle is not None:
            try:
                pad.handle.quit()
            except Exception:
                self.counters["bad_events"] += 1

    # ------------------------------------------------------------- state
    def state(self, window_size: tuple[int, int]) -> InputState:
        """The input state now; ``window_size`` (w, h) in pixels normalises the pointer."""
        size = (int(window_size[0]), int(window_size[1]))
        cache = self._cache
        if cache is not None and cache[0] == self._version and cache[1] == size:
            return cache[2]
        src = self._sources
        pointer = None
        if "mouse" in src and self._mouse_pos is not None and self._mouse_inside:
            w, h = size
            if w > 0 and h > 0:
                x, y = self._mouse_pos
                pointer = (min(1.0, max(0.0, x / w)), min(1.0, max(0.0, y / h)))
        axes: dict[str, float] = {}
        buttons = set(self._mouse_buttons) if "mouse" in src else set()
        if "gamepad" in src and self._pads:
            pad = next(iter(self._pads.values()))
            buttons |= pad.buttons
            axes = self._pad_axes(pad)
        keys = frozenset(self._keys) if "keyboard" in src else frozenset()
        state = InputState(axes=axes, keys=keys, pointer=pointer, buttons=frozenset(buttons))
        self._cache = (self._version, size, state)
        return state

    @staticmethod
    def _pad_axes(pad: _Pad) -> dict[str, float]:
        m = pad.mapping
        raw = pad.raw
        axes: dict[str, float] = {}
        for stick_x, stick_y in (("lx", "ly"), ("rx", "ry")):
            if stick_x in raw or stick_y in raw:
                x = raw.get(stick_x, 0.0)
                y = raw.get(stick_y, 0.0)
                if stick_y in m.invert_y:
                    y = -y
                if stick_x in m.invert_y:
                    x = -x
                axes[stick_x], axes[stick_y] = radial_dead_zone(x, y, m.dead_zone)
        for trig in ("lt", "rt"):
            if trig in raw:
                axes[trig] = trigger_value(raw[trig], m.trigger_dead_zone)
        return axes
