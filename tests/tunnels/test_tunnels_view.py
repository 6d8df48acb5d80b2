"""The view draws headless (dummy video and audio drivers), fades cursors, plays coins."""

from __future__ import annotations

import pytest

from game.runtime.build import build_session
from game.runtime.options import SessionOptions


@pytest.fixture(scope="module")
def pg():
    import pygame

    pygame.display.init()
    pygame.font.init()
    yield pygame


@pytest.fixture
def session():
    s = build_session(
        SessionOptions(game="tunnels", player="virtual:skill=0.7", seed=2, record=False)
    )
    s.run(6.0)
    yield s
    s.finish()


def test_draws_at_1280x720_and_small_windows(pg, session):
    view = session.spec.make_view(session.config)
    for size in ((1280, 720), (640, 360)):
        surf = pg.Surface(size)
        view.draw(surf, session.snapshot(), 1.0)
        from levels.tunnels.view import COIN, PANEL, TUNNEL

        x = int(size[0] * 0.6)
        column = {tuple(surf.get_at((x, y)))[:3] for y in range(size[1])}
        assert TUNNEL in column and PANEL in column  # both tunnels drawn across the panels
        everything = {tuple(surf.get_at((x, y)))[:3] for x in range(0, size[0], 2)
                      for y in range(0, size[1], 2)}  # fmt: skip
        assert COIN in everything  # coins ahead on the centre lines
        # the same seconds of tunnel ahead at any width
        assert view.scroll == pytest.approx(session.config.scroll_px_s * size[0] / 1280)


def test_cursor_alpha_follows_visibility(pg, session):
    view = session.spec.make_view(session.config)
    snap = session.snapshot()
    w, h = 1280, 720
    lane = view.lanes((w, h))[0]  # the knuckle (MCP) lane
    lo, hi = snap["torque_range"]
    cx = int(w * 0.30)

    def cursor_pixel(vis):
        s = dict(snap)
        s["adapt"] = {**snap["adapt"], "transparency": [vis, vis]}
        surf = pg.Surface((w, h))
        view.draw(surf, s, 1.0)
        f = (snap["y"][0] - lo) / (hi - lo)
        y = int(lane.bottom - f * lane.height)
        return surf.get_at((cx + 4, y))

    full, faint, hidden = cursor_pixel(1.0), cursor_pixel(0.3), cursor_pixel(0.0)
    assert full.r > faint.r > hidden.r


class _FakeSound:
    def __init__(self) -> None:
        self.plays = 0

    def play(self) -> None:
        self.plays += 1


def test_each_new_coin_plays_the_coin_sound_once(pg, session):
    view = session.spec.make_view(session.config)
    view._sound = fake = _FakeSound()  # the loaded coin.wav, without an audio device
    surf = pg.Surface((320, 180))
    snap = session.snapshot()
    view.draw(surf, snap, 1.0)  # the first frame only learns the counter
    view.draw(surf, snap, 1.0)
    assert fake.plays == 0
    view.draw(surf, {**snap, "coin": snap["coin"] + 1}, 1.0)
    view.draw(surf, {**snap, "coin": snap["coin"] + 1}, 1.0)  # same coin, next frame
    assert fake.plays == 1 and view.sounds_played == 1
    view.draw(surf, {**snap, "coin": snap["coin"] + 2}, 1.0)
    assert fake.plays == 2


def test_no_audio_device_leaves_the_view_silent(pg, session, monkeypatch):
    def refuse(*_a, **_k):
        raise pg.error("no audio device")

    monkeypatch.setattr(pg.mixer, "get_init", lambda: None)
    monkeypatch.setattr(pg.mixer, "init", refuse)
    view = session.spec.make_view(session.config)
    surf = pg.Surface((320, 180))
    snap = session.snapshot()
    view.draw(surf, snap, 1.0)
    view.draw(surf, {**snap, "coin": snap["coin"] + 1}, 1.0)  # must not raise
    view.draw(surf, {**snap, "coin": snap["coin"] + 2}, 1.0)
    assert view._sound_failed and view.sounds_played == 0


def test_shipped_coin_sound_is_what_make_coin_sound_writes():
    """coin.wav is a 16-bit mono chime reproducible from its script (±1 LSB across libm)."""
    import importlib.util
    import wave

    import numpy as np

    from levels.tunnels.view import COIN_WAV

    script = COIN_WAV.parent / "make_coin_sound.py"
    spec = importlib.util.spec_from_file_location("tunnels_make_coin_sound", script)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    with wave.open(str(COIN_WAV), "rb") as w:
        assert (w.getnchannels(), w.getsampwidth(), w.getframerate()) == (1, 2, mod.RATE)
        data = np.frombuffer(w.readframes(w.getnframes()), dtype="<i2")
    want = mod.make()
    assert data.size == want.size and 0.1 < data.size / mod.RATE < 0.5
    assert np.abs(data.astype(int) - want.astype(int)).max() <= 1
