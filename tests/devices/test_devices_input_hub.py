"""InputHub: keyboard, mouse, gamepad and hot-plug from synthetic pygame events."""

from __future__ import annotations

import math

import pygame
import pytest

from devices.input_hub import InputHub, radial_dead_zone, trigger_value


class FakeJoystick:
    def __init__(self, device_index: int, n_axes: int = 6, name: str = "Test Pad") -> None:
        self._id = 100 + device_index
        self._n = n_axes
        self._name = name
        self.closed = False

    def get_instance_id(self) -> int:
        return self._id

    def get_name(self) -> str:
        return self._name

    def get_numaxes(self) -> int:
        return self._n

    def get_axis(self, i: int) -> float:
        return -1.0 if i in (2, 5) else 0.0  # triggers rest at -1

    def quit(self) -> None:
        self.closed = True


def ev(kind: int, **kw) -> pygame.event.Event:
    return pygame.event.Event(kind, **kw)


@pytest.fixture
def hub() -> InputHub:
    return InputHub(open_joystick=FakeJoystick)


def test_keys_held_and_released(hub: InputHub) -> None:
    hub.handle(ev(pygame.KEYDOWN, key=pygame.K_w, mod=0, unicode="w", scancode=0))
    hub.handle(ev(pygame.KEYDOWN, key=pygame.K_UP, mod=0, unicode="", scancode=0))
    s = hub.state((1280, 720))
    assert s.keys == {"w", "up"}
    assert s.key_axis("up", "down") == 1.0
    hub.handle(ev(pygame.KEYUP, key=pygame.K_w, mod=0, unicode="w", scancode=0))
    assert hub.state((1280, 720)).keys == {"up"}


def test_focus_loss_releases_everything(hub: InputHub) -> None:
    hub.handle(ev(pygame.KEYDOWN, key=pygame.K_a, mod=0, unicode="a", scancode=0))
    hub.handle(ev(pygame.MOUSEBUTTONDOWN, button=1, pos=(10, 10)))
    hub.handle(ev(pygame.WINDOWFOCUSLOST))
    s = hub.state((100, 100))
    assert not s.keys and not s.buttons


def test_mouse_pointer_normalised_to_window(hub: InputHub) -> None:
    assert hub.state((1280, 720)).pointer is None  # never moved
    hub.handle(ev(pygame.MOUSEMOTION, pos=(640, 180), rel=(0, 0), buttons=(0, 0, 0)))
    assert hub.state((1280, 720)).pointer == (0.5, 0.25)
    assert hub.state((640, 360)).pointer == (1.0, 0.5)  # window resized: clamped to [0, 1]
    hub.handle(ev(pygame.MOUSEBUTTONDOWN, button=3, pos=(640, 180)))
    assert hub.state((1280, 720)).buttons == {"mouse3"}
    hub.handle(ev(pygame.MOUSEBUTTONUP, button=3, pos=(640, 180)))
    assert hub.state((1280, 720)).buttons == frozenset()
    hub.handle(ev(pygame.WINDOWLEAVE))
    assert hub.state((1280, 720)).pointer is None
    hub.handle(ev(pygame.MOUSEMOTION, pos=(0, 720), rel=(0, 0), buttons=(0, 0, 0)))
    assert hub.state((1280, 720)).pointer == (0.0, 1.0)


def test_gamepad_sticks_triggers_buttons_and_hat(hub: InputHub) -> None:
    hub.handle(ev(pygame.JOYDEVICEADDED, device_index=0))
    assert hub.drain_events() == [("gamepad_added", {"instance_id": 100, "name": "Test Pad"})]
    s = hub.state((1, 1))
    assert s.axis("lt") == 0.0 and s.axis("lx") == 0.0  # triggers at rest read 0
    hub.handle(ev(pygame.JOYAXISMOTION, instance_id=100, axis=0, value=1.0))
    hub.handle(ev(pygame.JOYAXISMOTION, instance_id=100, axis=1, value=-0.05))
    hub.handle(ev(pygame.JOYAXISMOTION, instance_id=100, axis=4, value=-1.0))  # right stick up
    hub.handle(ev(pygame.JOYAXISMOTION, instance_id=100, axis=5, value=0.0))  # rt half way
    hub.handle(ev(pygame.JOYBUTTONDOWN, instance_id=100, button=0))
    hub.handle(ev(pygame.JOYHATMOTION, instance_id=100, hat=0, value=(-1, 1)))
    s = hub.state((1, 1))
    r = math.hypot(1.0, 0.05)  # radial: the direction is kept, the radius capped at 1
    assert s.axis("lx") == pytest.approx(1.0 / r)
    assert s.axis("ly") == pytest.approx(0.05 / r)  # SDL y down -> up positive
    assert s.axis("ry") == pytest.approx(1.0)  # up is positive
    assert s.axis("rt") == pytest.approx((0.5 - 0.05) / 0.95)
    assert s.buttons == {"a", "dpad_left", "dpad_up"}
    hub.handle(ev(pygame.JOYHATMOTION, instance_id=100, hat=0, value=(0, 0)))
    hub.handle(ev(pygame.JOYBUTTONUP, instance_id=100, button=0))
    hub.handle(ev(pygame.JOYAXISMOTION, instance_id=100, axis=0, value=0.1))  # stick noise
    s = hub.state((1, 1))
    assert s.buttons == frozenset()
    assert s.axis("lx") == 0.0 and s.axis("ly") == 0.0


def test_dead_zone_maths() -> None:
    assert radial_dead_zone(0.1, 0.1, 0.15) == (0.0, 0.0)
    x, y = radial_dead_zone(0.6, 0.0, 0.2)
    assert x == pytest.approx(0.5) and y == 0.0
    x, y = radial_dead_zone(1.0, 1.0, 0.1)  # corners are limited to the unit circle
    assert math.hypot(x, y) == pytest.approx(1.0)
    assert radial_dead_zone(math.nan, 0.0, 0.1) == (0.0, 0.0)
    assert trigger_value(-1.0, 0.05) == 0.0 and trigger_value(1.0, 0.05) == 1.0


def test_hot_plug_lost_mid_session(hub: InputHub) -> None:
    hub.handle(ev(pygame.JOYDEVICEADDED, device_index=0))
    hub.handle(ev(pygame.JOYDEVICEADDED, device_index=1))
    hub.handle(ev(pygame.JOYAXISMOTION, instance_id=100, axis=0, value=0.9))
    hub.handle(ev(pygame.JOYAXISMOTION, instance_id=101, axis=0, value=-0.9))
    assert hub.state((1, 1)).axis("lx") > 0.5  # the first pad is active
    handle = hub._pads[100].handle
    hub.handle(ev(pygame.JOYDEVICEREMOVED, instance_id=100))
    assert handle.closed
    assert hub.state((1, 1)).axis("lx") < -0.5  # the second pad takes over
    hub.handle(ev(pygame.JOYDEVICEREMOVED, instance_id=101))
    hub.handle(ev(pygame.JOYDEVICEREMOVED, instance_id=101))  # twice: harmless
    hub.handle(ev(pygame.JOYAXISMOTION, instance_id=101, axis=0, value=1.0))  # late event
    assert hub.state((1, 1)).axes == {}
    kinds = [k for k, _ in hub.drain_events()]
    assert kinds == ["gamepad_added", "gamepad_added", "gamepad_lost", "gamepad_lost"]


def test_pad_that_cannot_be_opened_is_reported_not_raised() -> None:
    def broken(index: int):
        raise pygame.error("Joystick disconnected")

    hub = InputHub(open_joystick=broken)
    hub.handle(ev(pygame.JOYDEVICEADDED, device_index=3))
    assert hub.drain_events()[0][0] == "gamepad_error"
    assert hub.gamepads == []


def test_real_pygame_joystick_path_without_a_pad() -> None:
    # no pad on the test machine: opening index 0 fails inside pygame and is reported
    pygame.joystick.init()
    try:
        hub = InputHub()
        hub.handle(ev(pygame.JOYDEVICEADDED, device_index=pygame.joystick.get_count() + 5))
        assert [k for k, _ in hub.drain_events()] == ["gamepad_error"]
    finally:
        pygame.joystick.quit()


def test_four_axis_pad_maps_right_stick(hub: InputHub) -> None:
    hub = InputHub(open_joystick=lambda i: FakeJoystick(i, n_axes=4))
    hub.handle(ev(pygame.JOYDEVICEADDED, device_index=0))
    hub.handle(ev(pygame.JOYAXISMOTION, instance_id=100, axis=2, value=1.0))
    assert hub.state((1, 1)).axis("rx") == pytest.approx(1.0)


def test_source_filter() -> None:
    hub = InputHub(sources=("mouse",), open_joystick=FakeJoystick)
    hub.handle(ev(pygame.KEYDOWN, key=pygame.K_w, mod=0, unicode="w", scancode=0))
    hub.handle(ev(pygame.JOYDEVICEADDED, device_index=0))
    hub.handle(ev(pygame.MOUSEMOTION, pos=(5, 5), rel=(0, 0), buttons=(0, 0, 0)))
    s = hub.state((10, 10))
    assert s.keys == frozenset() and s.axes == {} and s.pointer == (0.5, 0.5)
    assert hub.gamepads == []
    with pytest.raises(ValueError, match="valid: keyboard, mouse, gamepad"):
        InputHub(sources=("joystick",))


def test_malformed_events_are_counted(hub: InputHub) -> None:
    hub.handle(ev(pygame.KEYDOWN))  # no key attribute
    hub.handle(ev(pygame.MOUSEMOTION, pos="bad"))
    hub.handle(ev(pygame.USEREVENT, anything=1))  # not ours: ignored
    assert hub.counters["bad_events"] == 2
    assert hub.state((10, 10)).keys == frozenset()


def test_state_is_cached_until_something_changes(hub: InputHub) -> None:
    a = hub.state((10, 10))
    assert hub.state((10, 10)) is a
    hub.handle(ev(pygame.KEYDOWN, key=pygame.K_s, mod=0, unicode="s", scancode=0))
    assert hub.state((10, 10)) is not a


def test_restrict_inputs_to_the_device_sources() -> None:
    from devices.input_hub import restrict_inputs
    from levels.base import InputState

    full = InputState(
        axes={"lx": 0.5}, keys=frozenset({"w"}), pointer=(0.1, 0.2),
        buttons=frozenset({"mouse1", "a"}),
    )  # fmt: skip
    assert restrict_inputs(full, ("keyboard", "mouse", "gamepad")) is full
    kb = restrict_inputs(full, ("keyboard",))
    assert kb.keys == {"w"} and kb.axes == {} and kb.pointer is None and kb.buttons == frozenset()
    mouse = restrict_inputs(full, ("mouse",))
    assert mouse.pointer == (0.1, 0.2) and mouse.buttons == {"mouse1"} and not mouse.keys
    pad = restrict_inputs(full, ("gamepad",))
    assert pad.axes == {"lx": 0.5} and pad.buttons == {"a"} and pad.pointer is None


def _event_strategy():
    from hypothesis import strategies as st

    val = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 5))
    iid = st.integers(99, 102)
    return st.one_of(
        st.builds(lambda k: ev(pygame.KEYDOWN, key=k, mod=0, unicode="", scancode=0),
                  st.sampled_from([pygame.K_w, pygame.K_UP, pygame.K_a])),
        st.builds(lambda k: ev(pygame.KEYUP, key=k, mod=0, unicode="", scancode=0),
                  st.sampled_from([pygame.K_w, pygame.K_UP, pygame.K_a])),
        st.builds(lambda x, y: ev(pygame.MOUSEMOTION, pos=(x, y), rel=(0, 0), buttons=(0, 0, 0)),
                  st.integers(-50, 2000), st.integers(-50, 2000)),
        st.builds(lambda b: ev(pygame.MOUSEBUTTONDOWN, button=b, pos=(1, 1)), st.integers(1, 7)),
        st.builds(lambda i: ev(pygame.JOYDEVICEADDED, device_index=i), st.integers(0, 2)),
        st.builds(lambda i: ev(pygame.JOYDEVICEREMOVED, instance_id=i), iid),
        st.builds(lambda i, a, v: ev(pygame.JOYAXISMOTION, instance_id=i, axis=a, value=v),
                  iid, st.integers(0, 7), val),
        st.builds(lambda i, b: ev(pygame.JOYBUTTONDOWN, instance_id=i, button=b),
                  iid, st.integers(0, 20)),
        st.builds(lambda i, x, y: ev(pygame.JOYHATMOTION, instance_id=i, hat=0, value=(x, y)),
                  iid, st.integers(-1, 1), st.integers(-1, 1)),
        st.just(ev(pygame.WINDOWLEAVE)),
        st.just(ev(pygame.WINDOWFOCUSLOST)),
    )  # fmt: skip


def test_any_event_sequence_gives_a_state_in_range() -> None:
    from hypothesis import given
    from hypothesis import strategies as st

    @given(st.lists(_event_strategy(), max_size=40))
    def run(events: list) -> None:
        hub = InputHub(open_joystick=FakeJoystick)
        for e in events:
            hub.handle(e)
            s = hub.state((1280, 720))
            for name, v in s.axes.items():
                assert math.isfinite(v)
                lo = 0.0 if name in ("lt", "rt") else -1.0
                assert lo <= v <= 1.0, (name, v)
            if s.pointer is not None:
                assert all(0.0 <= c <= 1.0 for c in s.pointer)

    run()
