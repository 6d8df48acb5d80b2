"""Mirror-square through the platform's session runner, and its view off-screen."""

from __future__ import annotations

import math

import pytest
from test_model import REQUIRED  # the required metric keys, written once

from game.runtime.build import build_session, run_headless
from game.runtime.options import SessionOptions
from levels.mirror_square.config import MirrorSquareConfig
from levels.mirror_square.model import MirrorSquareLevel
from levels.mirror_square.view import MirrorSquareView, comparison_rows, draw_comparison


def test_headless_session_summary_has_the_metrics() -> None:
    summary = run_headless(
        SessionOptions(
            game="mirror-square",
            seed=3,
            seconds=12.0,
            record=False,
            player="virtual:impairment=0.6",
            overrides={"condition": "fixed-step"},
        )
    )
    m = summary["metrics"]
    for key in REQUIRED:
        # a delay is null exactly when no adjustment was measurable
        unmeasured = key == "adjustment_delay_s" and m["adjustment_measurable"] is False
        assert key in m and (m[key] is not None or unmeasured), key
    assert m["condition"] == "fixed-step"
    # the metric is the last damping commanded; the engine may have taken one more sub-step
    assert summary["adaptation"]["damping"][1] == pytest.approx(m["damping_impaired"], abs=5e-4)
    assert m["damping_impaired"] < MirrorSquareConfig().impaired_damping


def test_therapist_changes_the_healthy_damping_live() -> None:
    session = build_session(
        SessionOptions(game="mirror-square", seed=1, record=False, player="virtual")
    )
    session.run(1.0)
    session.set_parameter("healthy_damping", "0.012")
    session.run(0.5)
    inner = session.device.inner
    assert inner.damping[:2] == (0.012, 0.012)
    assert session.snapshot()["k_healthy"] == 0.012
    from levels.params import ParameterError

    with pytest.raises(ParameterError, match="healthy_damping"):
        session.set_parameter("healthy_damping", "0.5")
    assert inner.damping[:2] == (0.012, 0.012)
    session.finish()


def test_view_draws_a_snapshot_off_screen() -> None:
    import pygame

    pygame.display.init()
    pygame.font.init()
    surface = pygame.Surface((1280, 720))
    level = MirrorSquareLevel(MirrorSquareConfig())
    level.reset(0)
    view = MirrorSquareView(MirrorSquareConfig())
    snap = level.snapshot()
    snap["trace_healthy"] = [(-0.1, -0.1 + 0.01 * k) for k in range(20)]
    snap["notice"] = "subject model missing; using the default model"
    view.draw(surface, snap, 0.5)
    view.draw(surface, snap, 1.0)
    # something other than the background got drawn in both halves
    left = pygame.transform.average_color(surface, pygame.Rect(0, 0, 640, 720))
    right = pygame.transform.average_color(surface, pygame.Rect(640, 0, 640, 720))
    assert left != (18, 20, 28, 255) and right != (18, 20, 28, 255)
    small = pygame.Surface((640, 360))
    view.draw(small, snap, 0.0)
    view.draw(small, {**snap, "sweep_step": (3, 71)}, 1.0)  # the sweep's progress line


def test_conditions_side_by_side() -> None:
    sessions = [
        {"metrics": {"condition": "unassisted", "dissimilarity_mean": 8.0}},
        {"metrics": {"condition": "bls", "dissimilarity_mean": 3.0, "damping_impaired": 0.004}},
        {"metrics": {"condition": "fixed-step", "dissimilarity_mean": math.nan}},
    ]
    rows = comparison_rows(sessions)
    assert rows[0] == ("Condition", ["unassisted", "fixed-step", "bls"])
    # labels and units from the game's metric table, the same words as the results rows
    assert rows[1] == ("Dissimilarity (mean)", ["8.00", "–", "3.00"])
    assert comparison_rows(sessions[:1]) == []
    # a pre-train sweep is not a condition to compare; the challenge level is shown
    sweep = {"metrics": {"condition": "sweep", "dissimilarity_mean": 20.0}}
    assert comparison_rows([sessions[0], sweep]) == []
    labelled = dict(comparison_rows(sessions + [sweep]))
    assert labelled["Condition"] == ["unassisted", "fixed-step", "bls"]
    assert "Damping, leading hand (N·s/mm)" in labelled and "Length (s)" in labelled
    # no measurable adjustment is said so, not shown as 0 s
    flat = {
        "metrics": {
            "condition": "unassisted",
            "adjustment_delay_s": None,
            "adjustment_measurable": False,
        }
    }
    quick = {
        "metrics": {"condition": "bls", "adjustment_delay_s": 0.0, "adjustment_measurable": True}
    }
    delay = dict(comparison_rows([flat, quick]))["Adjustment delay (s)"]
    assert delay == ["no measurable adjustment", "0.0"]
    import pygame

    pygame.font.init()
    draw_comparison(pygame.Surface((600, 300)), (0, 0, 600, 300), rows)


def test_pinning_the_damping_channel_sets_both_handles() -> None:
    session = build_session(
        SessionOptions(game="mirror-square", seed=2, record=False, player="virtual")
    )
    session.run(2.0)
    session.pin("damping", (0.011, 0.004))
    session.run(1.0)
    inner = session.device.inner
    assert inner.damping == (0.011, 0.011, 0.004, 0.004)
    session.unpin("damping")
    session.run(2.0)
    assert inner.damping[:2] == (0.011, 0.011)  # the challenge stays; the law adapts I
    session.finish()


def _handle_pointer(level, rect, window) -> tuple[float, float]:
    """The window-normalised pointer on the pixel where the view draws the impaired
    handle inside ``rect`` (x, y, w, h) of ``window`` (w, h), via the view's layout."""
    from levels.mirror_square.geometry import layout

    x0, y0, w, h = rect
    _, cx, cy, scale = layout(w, h, level.a)
    return (x0 + cx + level._i[0] * scale) / window[0], (y0 + cy - level._i[1] * scale) / window[1]


def test_the_mouse_spring_pulls_towards_the_pointer_where_the_view_is_drawn() -> None:
    """The pointer is window-normalised; the view draws below the HUD bar, any window size."""
    from levels.base import InputState
    from levels.mirror_square.geometry import layout

    cfg = MirrorSquareConfig(mouse_force_cap=10.0)
    level = MirrorSquareLevel(cfg)
    level.reset(0)
    for window, bar in (((1280, 720), 40), ((1024, 768), 32), ((1920, 1200), 60)):
        rect = (0, bar, window[0], window[1] - bar)
        level.set_view_layout(rect, window)
        px, py = _handle_pointer(level, rect, window)
        f = level.human_effort(InputState(pointer=(px, py)), None)
        # pointer on the handle: no spring force
        assert math.hypot(f[2], f[3]) == pytest.approx(0.0, abs=1e-9), window
        # 10 cm to the right of it on screen: 10 cm of spring stretch along +x
        scale = layout(rect[2], rect[3], level.a)[3]
        f = level.human_effort(InputState(pointer=(px + 0.1 * scale / window[0], py)), None)
        assert (f[2], f[3]) == pytest.approx((cfg.mouse_stiffness * 0.1, 0.0), abs=1e-9)
    # a minimised (degenerate) window keeps the last good layout
    level.set_view_layout((0, 0, 0, 0), (0, 0))
    f = level.human_effort(InputState(pointer=(px, py)), None)
    assert math.hypot(f[2], f[3]) == pytest.approx(0.0, abs=1e-9)
    # the layout is the play scene's to give, not part of the plain-data snapshot
    assert "pointer_map" not in level.snapshot()


class _PointerHub:
    """An input hub double whose mouse pointer sits where the test puts it."""

    sources = ("keyboard", "mouse", "gamepad")

    def __init__(self) -> None:
        self.pointer: tuple[float, float] | None = None

    def handle(self, event) -> None:
        pass

    def state(self, window_size):
        from levels.base import InputState

        return InputState(pointer=self.pointer)

    def drain_events(self) -> list:
        return []


def test_the_play_scene_hands_the_level_where_the_view_is_drawn(tmp_path) -> None:
    """Mouse play in the app: the pointer on the drawn handle pulls it nowhere, after a
    resize too (the HUD bar sits above the view, so a full-window map would be off)."""
    import pygame

    from game.runtime.loop import ManualClock
    from game.ui.app import App
    from game.ui.screens.play import PlayScene
    from levels.base import InputState

    app = App(
        input_hub=_PointerHub(),
        db=tmp_path / "s.db",
        settings_path=tmp_path / "settings.toml",
        clock=ManualClock(),
    )
    try:
        options = SessionOptions(game="mirror-square", seed=2, record=False)
        play = app.stack.push(PlayScene(options))
        for size in ((1280, 720), (1024, 768)):
            if app.size != size:
                app._on_window_size(size)
            app.step_frame(pygame.event.get(), 1.0 / 60.0)
            level = play.session.level
            rect = tuple(play.hud.view_rect(app.size))
            assert rect[1] > 0  # the view is drawn below the HUD bar
            px, py = _handle_pointer(level, rect, app.size)
            f = level.human_effort(InputState(pointer=(px, py)), None)
            assert math.hypot(f[2], f[3]) == pytest.approx(0.0, abs=1e-9), size
            # the pointer a bar's height lower: pulled down (-y), not left where it was
            f = level.human_effort(InputState(pointer=(px, py + rect[1] / app.size[1])), None)
            assert f[3] < 0 and abs(f[2]) < 1e-9, size
        play.end("aborted")
    finally:
        app.close()
