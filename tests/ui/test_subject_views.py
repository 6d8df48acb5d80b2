"""What the subject sees in each game: plain words, no therapist numbers, no overlaps, sounds."""

from __future__ import annotations

import dataclasses
import importlib.util
import wave

import numpy as np
import pygame
import pytest
from ui_support import draw_recording, overlaps

from game.runtime.build import build_session
from game.runtime.options import SessionOptions
from levels.view import SOUND_FILES, Sounds

SIZES = ((640, 360), (900, 600), (1280, 720))
#: words that belong to the therapist console, never on the subject's screen
THERAPIST_ONLY = ("MCP", "PIP", "mcp", "pip", "gain", "visibility", "amplitude", "rad/s",
                  "K_H", "K_I", "N·s/mm", "sweep", "unassisted", "fixed-step", "bls")  # fmt: skip


@pytest.fixture(scope="module", autouse=True)
def pg():
    pygame.display.init()
    pygame.font.init()
    yield pygame


class FakeSound:
    def __init__(self) -> None:
        self.plays = 0

    def play(self) -> None:
        self.plays += 1


def fake_sounds(view) -> dict[str, FakeSound]:
    fakes = {name: FakeSound() for name in SOUND_FILES}
    view.kit.sounds._loaded = dict(fakes)
    return fakes


@pytest.fixture(scope="module")
def tunnels():
    s = build_session(
        SessionOptions(game="tunnels", player="virtual:skill=0.7", seed=2, record=False)
    )
    s.run(6.0)
    yield s
    s.finish()


@pytest.fixture(scope="module")
def mirror():
    s = build_session(SessionOptions(game="mirror-square", player="virtual", seed=2, record=False))
    s.run(8.0)
    yield s
    s.finish()


def wall_rest(snap: dict) -> dict:
    """The snapshot as it is just after run 2 ended on a wall (rest, 2.4 s to run 3)."""
    last = {"run": 2, "survival_s": 5.61, "coins": 4, "score": 9.61, "reason": "wall"}
    return {**snap, "state": "rest", "runs_done": 2, "run": 2, "countdown": 2.4, "last_run": last}


# -- tunnels -----------------------------------------------------------------------
@pytest.mark.parametrize("size", SIZES)
def test_tunnels_text_is_plain_words_inside_the_window_and_never_overlapping(tunnels, size):
    view = tunnels.spec.make_view(tunnels.config)
    for snap in (tunnels.snapshot(), wall_rest(tunnels.snapshot())):
        surf = draw_recording(view, snap, size)
        texts = [t for t, _ in surf.texts]
        assert texts, "the lanes are labelled"
        assert {"Knuckle", "Middle finger joint"} <= set(texts)
        for text, rect in surf.texts:
            assert surf.get_rect().contains(rect), f"{text!r} is cut off at {size}"
            for word in THERAPIST_ONLY:
                assert word not in text, f"therapist-only {word!r} in {text!r}"
        assert not overlaps(surf.texts), overlaps(surf.texts)


def test_a_run_that_ends_on_a_wall_says_so_with_the_run_and_a_countdown(tunnels):
    view = tunnels.spec.make_view(tunnels.config)
    surf = draw_recording(view, wall_rest(tunnels.snapshot()), (1280, 720))
    texts = [t for t, _ in surf.texts]
    assert "You touched the wall" in texts
    assert "Run 2: 5.6 s, 4 coins, score 9.6" in texts
    # the default rest (1.5 s) is too short to count 3, 2, 1: no count that starts at 2
    assert "Get ready…" in texts and not {"1", "2", "3"} & set(texts)
    long_rest = dataclasses.replace(tunnels.config, rest_s=3.0)
    texts = [t for t, _ in draw_recording(
        tunnels.spec.make_view(long_rest), wall_rest(tunnels.snapshot()), (1280, 720)
    ).texts]  # fmt: skip
    assert "3" in texts  # a 3 s rest counts: 2.4 s to the next run shows as 3, then 2, 1
    timed_out = wall_rest(tunnels.snapshot())
    timed_out["last_run"] = {**timed_out["last_run"], "reason": "time"}
    texts = [t for t, _ in draw_recording(view, timed_out, (1280, 720)).texts]
    assert "You touched the wall" not in texts and "Run complete: well done!" in texts


def test_tunnels_status_is_the_snapshots_own_numbers(tunnels):
    view = tunnels.spec.make_view(tunnels.config)
    snap = {**tunnels.snapshot(), "run_score": 3.25, "run_coins": 2, "best": 16.8}
    snap.update(protocol="training", remaining_s=252.4)
    status = view.status(snap)
    assert status["score"] == "This run 3.2  ·  Coins 2  ·  Best 16.8"
    assert status["time"] == "Time left 4:12"
    snap.update(protocol="evaluation", remaining_s=3.0)
    assert view.status(snap)["time"] == "Trials left 3"
    assert view.status({**snap, "run_score": float("nan")})["score"].startswith("This run 0.0")


def test_tunnels_sounds_coin_start_and_a_miss_on_a_wall(tunnels):
    view = tunnels.spec.make_view(tunnels.config)
    fakes = fake_sounds(view)
    surf = pygame.Surface((320, 180))
    run = {**tunnels.snapshot(), "state": "run", "runs_done": 1, "coin": 5}
    rest = wall_rest(run)
    view.draw(surf, rest, 1.0)  # the first frame only learns the state
    view.draw(surf, run, 1.0)  # rest -> run: start
    view.draw(surf, {**run, "coin": 6}, 1.0)  # a coin
    view.draw(surf, {**run, "coin": 6}, 1.0)
    view.draw(surf, {**rest, "runs_done": 3, "coin": 6}, 1.0)  # the run ended on a wall: miss
    view.draw(surf, {**rest, "runs_done": 3, "coin": 6}, 1.0)
    timed_out = {**rest, "runs_done": 4, "coin": 6, "last_run": {"reason": "time"}}
    view.draw(surf, timed_out, 1.0)  # ended by time: no miss
    assert (fakes["start"].plays, fakes["coin"].plays, fakes["miss"].plays) == (1, 1, 1)


def test_tunnels_view_survives_nan_and_an_empty_history(tunnels):
    view = tunnels.spec.make_view(tunnels.config)
    snap = tunnels.snapshot()
    bad = {**snap, "y": [float("nan"), float("inf")], "history": [], "ahead": [], "ahead_t": []}
    bad["adapt"] = {**snap["adapt"], "transparency": [float("nan"), 0.5]}
    view.draw(pygame.Surface((640, 360)), bad, 1.0)  # must not raise


def test_the_palette_change_reaches_the_tunnels(tunnels):
    from levels.view import HIGH_CONTRAST

    view = tunnels.spec.make_view(tunnels.config)
    surf = pygame.Surface((640, 360))
    view.set_palette(HIGH_CONTRAST)
    view.draw(surf, tunnels.snapshot(), 1.0)
    colours = {tuple(surf.get_at((x, y)))[:3] for x in range(0, 640, 3) for y in range(0, 360, 3)}
    assert HIGH_CONTRAST.tunnel in colours and HIGH_CONTRAST.panel in colours
    from levels.tunnels.view import TUNNEL

    assert TUNNEL not in colours


# -- mirror-square --------------------------------------------------------------------
@pytest.mark.parametrize("size", SIZES)
def test_mirror_square_text_fits_and_never_overlaps(mirror, size):
    view = mirror.spec.make_view(mirror.config)
    snap = mirror.snapshot()
    for in_sym in (True, False):
        surf = draw_recording(view, {**snap, "in_symmetry": in_sym}, size)
        texts = [t for t, _ in surf.texts]
        assert {"Leading hand", "Following hand"} <= set(texts)
        assert ("In mirror" if in_sym else "Follow the ring") in texts
        for text, rect in surf.texts:
            assert surf.get_rect().contains(rect), f"{text!r} is cut off at {size}"
            for word in THERAPIST_ONLY:
                assert word not in text, f"therapist-only {word!r} in {text!r}"
        assert not overlaps(surf.texts), overlaps(surf.texts)


def test_mirror_square_text_scales_with_the_window(mirror):
    view = mirror.spec.make_view(mirror.config)
    snap = mirror.snapshot()
    heights = {}
    for size in ((640, 360), (1280, 720)):
        surf = draw_recording(view, snap, size)
        heights[size] = dict((t, r.height) for t, r in surf.texts)["Leading hand"]
    assert heights[(640, 360)] < heights[(1280, 720)]


def test_mirror_square_time_left_and_score_for_the_hud():
    from levels.mirror_square.view import MirrorSquareView, time_left

    snap = {"t": 30.0, "duration": 120.0, "score": 41.6, "laps": 3, "time_in_symmetry": 12.4}
    assert time_left(snap) == pytest.approx(90.0)
    assert time_left({**snap, "session_left_s": 20.0}) == pytest.approx(20.0)  # --seconds
    assert time_left({"t": 5.0, "duration": float("inf")}) is None
    status = MirrorSquareView().status(snap)
    assert status == {"score": "Score 42  ·  Laps 3  ·  In mirror 12 s", "time": "Time left 1:30"}


def test_mirror_square_state_is_not_told_by_colour_alone(mirror):
    """In symmetry the following hand gets a ring as well as a colour."""
    from levels.mirror_square.geometry import layout

    view = mirror.spec.make_view(mirror.config)
    snap = {**mirror.snapshot(), "impaired": [0.0, 0.0], "healthy": [0.0, 0.0]}
    size = (1280, 720)
    _, cxi, cy, _ = layout(*size, float(snap["half_side_m"]))
    ring = []
    for sym in (True, False):
        view._prev = view._cur = None
        surf = pygame.Surface(size)
        view.draw(surf, {**snap, "in_symmetry": sym, "t": 100.0 + sym}, 1.0)
        u = min(size[0] / 1280, size[1] / 720)
        r = max(6, round(11 * u)) + max(3, round(5 * u))  # the ring's radius
        ring.append(tuple(surf.get_at((int(cxi) + r - 1, int(cy))))[:3])
    assert ring[0] == view.kit.palette.text and ring[1] != view.kit.palette.text


def test_mirror_square_plays_the_coin_on_each_lap(mirror):
    view = mirror.spec.make_view(mirror.config)
    fakes = fake_sounds(view)
    surf = pygame.Surface((320, 180))
    snap = {**mirror.snapshot(), "laps_impaired": 2}
    view.draw(surf, snap, 1.0)
    view.draw(surf, snap, 1.0)
    view.draw(surf, {**snap, "laps_impaired": 3}, 1.0)
    assert fakes["coin"].plays == 1


# -- the sound files -----------------------------------------------------------------
def test_shipped_sounds_are_what_make_sounds_writes():
    script = SOUND_FILES["miss"].parent / "make_sounds.py"
    spec = importlib.util.spec_from_file_location("make_sounds", script)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    for name in mod.NAMES:
        with wave.open(str(SOUND_FILES[name]), "rb") as w:
            assert (w.getnchannels(), w.getsampwidth(), w.getframerate()) == (1, 2, mod.RATE)
            data = np.frombuffer(w.readframes(w.getnframes()), dtype="<i2")
        want = mod.make(name)
        assert data.size == want.size and 0.1 < data.size / mod.RATE < 1.0, name
        assert np.abs(data.astype(int) - want.astype(int)).max() <= 1, name
        # no click: the first and last samples are near silence
        assert abs(int(data[0])) < 200 and abs(int(data[-1])) < 200, name
    # the miss falls in pitch: more zero crossings in its first half than in its second
    miss = mod.make("miss").astype(float)
    half = miss.size // 2
    crossings = [int(np.sum(np.diff(np.sign(x)) != 0)) for x in (miss[:half], miss[half:])]
    assert crossings[0] > crossings[1]


def test_sounds_stay_silent_without_audio(monkeypatch):
    def refuse(*_a, **_k):
        raise pygame.error("no audio device")

    monkeypatch.setattr(pygame.mixer, "get_init", lambda: None)
    monkeypatch.setattr(pygame.mixer, "init", refuse)
    sounds = Sounds()
    assert sounds.play("coin") is False and sounds.failed
    assert sounds.play("end") is False and sounds.played == {}
