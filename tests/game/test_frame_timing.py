"""frame_ms times the whole frame (game, console, both flips); dropped frames are counted."""

from __future__ import annotations

import pytest
from test_app_gui_support import PROBE, frame, frames, make_app, probe_spec

from game.runtime.options import SessionOptions
from game.ui.frame_stats import FrameStats
from game.ui.screens.play import PlayScene


def test_dropped_frames_count_the_refreshes_without_a_new_picture() -> None:
    stats = FrameStats(frame_hz=60)
    period = 1 / 60
    t = 0.0
    for _ in range(10):  # on time (and a little late: 1.4 periods is not a drop)
        assert stats.start(t) == 0
        t += period
    t += 0.4 * period
    assert stats.start(t) == 0 and stats.dropped == 0
    t += 3 * period  # three periods after the last start: two refreshes showed the old picture
    assert stats.start(t) == 2 and stats.dropped == 2
    t += 10.0
    assert stats.start(t, count=False) == 0 and stats.dropped == 2  # a change of screen
    stats.add(4.0)
    stats.restart()
    assert stats.dropped == 0 and len(stats) == 0 and stats.frames == 1  # frames never reset
    assert stats.start(t + 1.0) == 0  # no start before it after a restart


class FakeTimer:
    """perf_counter stand-in: advances only when a part of the frame says it took time."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t

    def spend(self, ms: float) -> None:
        self.t += ms / 1000.0


@pytest.mark.parametrize("console", ["window", "overlay"])
def test_frame_ms_is_the_whole_frame_console_included(tmp_path, console) -> None:
    app = make_app(tmp_path, console=console)
    flip = app.pg.display.flip
    try:
        probe_spec()
        timer = FakeTimer()
        app._timer = timer
        app.store.add_subject("S01")
        options = SessionOptions(game=PROBE, subject="S01", db=app.db_path, seed=3,
                                 overrides={"session_s": "60"})  # fmt: skip
        play = app.stack.push(PlayScene(options))
        draw = play.draw

        def slow_draw(surface, alpha):  # the game's drawing: 1.5 ms
            draw(surface, alpha)
            timer.spend(1.5)

        play.draw = slow_draw
        app.pg.display.flip = lambda: (flip(), timer.spend(0.5))  # the game window's flip
        if app.console is not None:
            cframe = app.console.frame
            app.console.frame = lambda e: (cframe(e), timer.spend(2.0))[0]  # the console's share
        frames(app, 30)
        session = play.session
        per_frame = 1.5 + 0.5 + (2.0 if console == "window" else 0.0)
        assert len(session.frame_ms) >= 25
        assert session.frame_ms[-20:] == pytest.approx([per_frame] * 20)
        assert app.stats.median == pytest.approx(per_frame)
        play.end("aborted")
        frame(app)
        assert app.last_summary["frame_ms"]["median"] == pytest.approx(per_frame)
    finally:
        app.pg.display.flip = flip
        app.close()
