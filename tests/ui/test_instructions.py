"""The screen before play: instructions, a demonstration, 3-2-1; hooked into the play scene."""

from __future__ import annotations

from pathlib import Path

import pygame
import pytest

from game.ui.instructions import COUNTDOWN_S, GO_S, InstructionsScene, wrap
from levels.view import Sounds

FRAME = 1.0 / 60.0


class FakeSound:
    def __init__(self) -> None:
        self.plays = 0

    def play(self) -> None:
        self.plays += 1


def fake_sounds() -> tuple[Sounds, FakeSound]:
    sounds = Sounds()
    fake = FakeSound()
    sounds._loaded = {"start": fake, "end": FakeSound(), "coin": FakeSound(), "miss": FakeSound()}
    return sounds, fake


def run(scene: InstructionsScene, seconds: float) -> None:
    for _ in range(round(seconds / FRAME)):
        scene.update(FRAME)


def key(k: int):
    return pygame.event.Event(pygame.KEYDOWN, key=k, mod=0, unicode="", scancode=0)


def test_space_starts_a_3_2_1_countdown_then_go_plays_the_start_sound() -> None:
    sounds, start = fake_sounds()
    scene = InstructionsScene("Game", ["Do this."], sounds=sounds, auto_start_s=None)
    run(scene, 60.0)
    assert scene.phase == "instructions" and not scene.finished  # waits for the subject
    assert not scene.handle([key(pygame.K_a)])  # other keys do not start it
    assert scene.handle([key(pygame.K_SPACE)])
    seen = []
    for _ in range(round(COUNTDOWN_S / FRAME) - 1):
        seen.append(scene.count())
        scene.update(FRAME)
    assert [n for i, n in enumerate(seen) if i == 0 or n != seen[i - 1]] == [3, 2, 1]
    assert seen.count(3) == seen.count(2) == 60  # one second each, in frame time
    assert start.plays == 0
    scene.update(FRAME)
    assert scene.phase == "go" and scene.finished and start.plays == 1
    run(scene, GO_S + FRAME)
    assert scene.phase == "done" and start.plays == 1


def test_it_starts_by_itself_after_auto_start_s() -> None:
    scene = InstructionsScene("Game", ["Do this."], sounds=fake_sounds()[0], auto_start_s=5.0)
    run(scene, 4.9)
    assert scene.phase == "instructions"
    run(scene, 0.2)
    assert scene.phase == "countdown"


def test_a_click_or_a_gamepad_button_starts_it_too() -> None:
    for ev in (
        pygame.event.Event(pygame.MOUSEBUTTONDOWN, button=1, pos=(5, 5)),
        pygame.event.Event(pygame.JOYBUTTONDOWN, button=0, joy=0, instance_id=0),
        key(pygame.K_RETURN),
    ):
        scene = InstructionsScene("Game", ["x"], sounds=fake_sounds()[0])
        assert scene.handle([ev]) and scene.phase == "countdown"


def test_a_game_that_counts_down_itself_gets_no_second_countdown() -> None:
    scene = InstructionsScene("Game", ["x"], sounds=fake_sounds()[0], countdown=False)
    scene.handle([key(pygame.K_SPACE)])
    assert scene.finished and scene.count() == 0
    again = InstructionsScene("Game", ["x"], countdown_only=True, countdown=False)
    assert again.finished


def test_play_again_starts_at_the_countdown() -> None:
    scene = InstructionsScene("Game", ["x"], countdown_only=True)
    assert scene.phase == "countdown" and scene.count() == 3 and not scene.covers_game


@pytest.mark.parametrize(
    "text", ["", "one", "a few short words here", "averyveryverylongwordthatneverfits and more"]
)
def test_wrap_keeps_every_word_in_order_and_lines_within_the_limit(text: str) -> None:
    def fits(s: str) -> bool:
        return len(s) <= 12

    lines = wrap(text, fits)
    assert " ".join(lines).split() == text.split()
    for line in lines:
        assert fits(line) or " " not in line  # only a single too-long word may overflow


@pytest.mark.parametrize("size", [(640, 360), (900, 600), (1280, 720)])
@pytest.mark.parametrize("game", ["tunnels", "mirror-square"])
def test_each_games_page_fits_the_window_and_animates(size, game) -> None:
    from levels.base import get

    pygame.display.init()
    pygame.font.init()
    spec = get(game)
    view = spec.make_view(spec.config_cls())
    scene = InstructionsScene.for_view(spec.title, view, spec.input_help)
    assert scene.demo is not None and len(scene.lines) >= 2 and scene.controls
    surf = pygame.Surface(size)
    scene.draw(surf)
    first = pygame.image.tobytes(scene._demo_surface, "RGB")
    rows = scene._layout([(t, 26, (255, 255, 255)) for t in scene.lines], size[0] // 2, 0.6)
    assert all(img.get_width() <= size[0] // 2 for img, _ in rows)
    run(scene, 0.7)
    scene.draw(surf)
    assert pygame.image.tobytes(scene._demo_surface, "RGB") != first  # it moves
    # plain words for the subject: no joint acronyms, no command-line options
    words = " ".join((*scene.lines, *scene.controls))
    for jargon in ("MCP", "PIP", "--player", "Sample.", "N·m"):
        assert jargon not in words


# -- in the play scene ------------------------------------------------------------
def make_app(tmp_path: Path):
    from devices.input_hub import InputHub
    from game.runtime.loop import ManualClock
    from game.ui.app import App

    app = App(
        clock=ManualClock(),
        input_hub=InputHub(),
        db=tmp_path / "s.db",
        settings_path=tmp_path / "settings.toml",
    )
    pygame.event.clear()
    return app


def test_a_person_starting_a_game_gets_the_page_then_3_2_1_before_the_session_runs(tmp_path):
    from game.runtime.options import SessionOptions
    from game.ui.screens.play import PlayScene

    app = make_app(tmp_path)
    try:
        session = app.start_session(SessionOptions(game="mirror-square", record=False, seed=1))
        play = app.stack.top
        assert isinstance(play, PlayScene) and play.intro is not None
        for _ in range(120):
            app.step_frame([], FRAME)
        assert session.t == 0.0 and play.intro.covers_game  # reading: the game waits
        app.step_frame([key(pygame.K_ESCAPE)], FRAME)  # Esc pauses here as in the game
        pause = app.stack.top
        assert pause is not play and pause in play.overlays()
        app.step_frame([key(pygame.K_ESCAPE)], FRAME)  # and resumes
        assert app.stack.top is play and play.intro.covers_game
        app.step_frame([key(pygame.K_SPACE)], FRAME)
        for _ in range(round(COUNTDOWN_S / FRAME) - 2):
            app.step_frame([], FRAME)
        assert play.intro.phase == "countdown" and session.t == 0.0  # 3-2-1: still waiting
        for _ in range(10):
            app.step_frame([], FRAME)
        assert play.intro.finished and session.t > 0.0  # "Go!": the game runs
        session2 = app.start_session(SessionOptions(game="mirror-square", record=False, seed=2))
        assert app.stack.top.intro.phase == "countdown"  # the same subject and game again
        assert session2.t == 0.0
    finally:
        app.close()


def test_a_virtual_player_starts_at_once(tmp_path):
    from game.runtime.options import SessionOptions

    app = make_app(tmp_path)
    try:
        session = app.start_session(
            SessionOptions(game="mirror-square", record=False, seed=1, player="virtual")
        )
        assert app.stack.top.intro is None
        app.step_frame([], FRAME)
        assert session.t > 0.0
    finally:
        app.close()


def test_high_contrast_setting_reaches_the_view_and_the_hud(tmp_path):
    from game.runtime.options import SessionOptions
    from game.ui.theme import HIGH_CONTRAST

    (tmp_path / "settings.toml").write_text("[app]\nhigh_contrast = true\n", encoding="utf-8")
    app = make_app(tmp_path)
    try:
        app.start_session(SessionOptions(game="tunnels", record=False, seed=1, player="virtual"))
        play = app.stack.top
        assert play.view.kit.palette is HIGH_CONTRAST and play.hud.palette is HIGH_CONTRAST
        app.step_frame([], FRAME)
        assert tuple(app.surface.get_at((app.size[0] // 2, 2)))[:3] == HIGH_CONTRAST.hud_bg
    finally:
        app.close()
