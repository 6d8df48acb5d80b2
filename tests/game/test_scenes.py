"""SceneStack semantics: push/pop/replace, what is stepped, what is drawn (no display)."""

from __future__ import annotations

import pytest

from game.ui.scenes import Scene, SceneStack


class Probe(Scene):
    def __init__(
        self, name: str, *, hz: int | None = None, overlay: bool = False, passes: bool = False
    ) -> None:
        super().__init__()
        self.name = name
        self.control_hz = hz
        self.overlay = overlay
        self.passes_update = passes
        self.log: list[str] = []

    def enter(self) -> None:
        self.log.append("enter")

    def exit(self) -> None:
        self.log.append("exit")

    def pause(self) -> None:
        self.log.append("pause")

    def resume(self) -> None:
        self.log.append("resume")


def test_push_pop_calls_hooks_in_order() -> None:
    stack = SceneStack()
    game, pause = Probe("game", hz=240), Probe("pause", overlay=True)
    stack.push(game)
    stack.push(pause)
    assert stack.top is pause and len(stack) == 2
    assert game.log == ["enter", "pause"] and pause.log == ["enter"]
    assert stack.pop() is pause
    assert pause.log == ["enter", "exit"]
    assert game.log == ["enter", "pause", "resume"]
    assert stack.top is game


def test_replace_exits_old_without_resuming_below() -> None:
    stack = SceneStack()
    menu, game, results = Probe("menu"), Probe("game", hz=240), Probe("results")
    stack.push(menu)
    stack.push(game)
    stack.replace(results)
    assert game.log == ["enter", "exit"]
    assert menu.log == ["enter", "pause"]  # not resumed: results is on top now
    assert stack.scenes == (menu, results)


def test_overlay_freezes_the_game_but_it_still_draws() -> None:
    stack = SceneStack()
    game, pause = Probe("game", hz=240), Probe("pause", overlay=True)
    stack.push(game)
    assert stack.stepped() == [game] and stack.control_hz() == 240
    stack.push(pause)
    assert stack.stepped() == []  # the pause overlay has no fixed-step logic
    assert stack.control_hz() is None
    assert stack.updating() == [pause]
    assert stack.visible() == [game, pause]


def test_live_overlay_lets_the_game_run() -> None:
    stack = SceneStack()
    game, therapist = Probe("game", hz=600), Probe("therapist", overlay=True, passes=True)
    stack.push(game)
    stack.push(therapist)
    assert stack.stepped() == [game] and stack.control_hz() == 600
    assert stack.visible() == [game, therapist]
    # a freezing overlay above the live one stops the game again
    stack.push(Probe("pause", overlay=True))
    assert stack.stepped() == []


def test_opaque_scene_hides_what_is_below() -> None:
    stack = SceneStack()
    menu, settings = Probe("menu"), Probe("settings")
    stack.push(menu)
    stack.push(settings)
    assert stack.visible() == [settings]


def test_disagreeing_rates_are_refused() -> None:
    stack = SceneStack()
    stack.push(Probe("a", hz=240))
    stack.push(Probe("b", hz=600, passes=True))
    with pytest.raises(ValueError, match="disagree"):
        stack.control_hz()


def test_errors_and_pop_to_and_reset() -> None:
    stack = SceneStack()
    with pytest.raises(IndexError):
        stack.pop()
    a, b, c = Probe("a"), Probe("b"), Probe("c")
    stack.push(a)
    with pytest.raises(ValueError, match="already"):
        stack.push(a)
    with pytest.raises(ValueError, match="already"):
        stack.replace(a)  # would exit a, then enter it twice
    assert stack.scenes == (a,) and "exit" not in a.log
    stack.push(b)
    stack.push(c)
    stack.pop_to(a)
    assert stack.scenes == (a,) and "exit" in b.log and "exit" in c.log
    with pytest.raises(ValueError):
        stack.pop_to(b)
    d = stack.reset(Probe("d"))
    assert stack.scenes == (d,) and a.log[-1] == "exit"
    stack.clear()
    assert stack.top is None and not stack


def test_scene_gets_app_and_stack_on_push() -> None:
    owner = object()
    stack = SceneStack(owner)  # type: ignore[arg-type]
    s = stack.push(Probe("x"))
    assert s.app is owner and s.stack is stack
