"""Text that scales, charts that tell the truth, and the checks the screenshots command runs."""

from __future__ import annotations

import datetime as dt
import math
import warnings

import pygame
import pytest
from hypothesis import given
from hypothesis import strategies as st

from game.programs.progress import (
    Point,
    chart_series,
    measure_title,
    measure_value,
    metric_label,
    significant,
    sweep_problem,
    sweep_rows,
)
from game.ui.charts import nice_limits, nice_range, session_ticks, tick_labels
from game.ui.layout import (
    TEXT_ELEMENTS,
    ink_findings,
    min_text_height,
    scaled_theme,
    text_findings,
)
from game.ui.scenes import base_theme
from levels.base import registered
from levels.view import TextDraw, new_surface, render_text, text_probe


@pytest.fixture(scope="module", autouse=True)
def _display():
    pygame.display.init()
    pygame.font.init()
    pygame.display.set_mode((640, 360))
    yield


# -- §1: every text element's font follows the scale ---------------------------------
def _heights(scale: float) -> dict[str, int]:
    import pygame_gui
    from pygame_gui.elements import (
        UIButton,
        UIDropDownMenu,
        UILabel,
        UISelectionList,
        UITextEntryLine,
    )

    m = pygame_gui.UIManager((1280, 720), scaled_theme(base_theme(), scale))
    r = pygame.Rect(0, 0, 900, 300)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the rects are not what this test measures
        els = {
            "button": UIButton(r, "Start", m),
            "label": UILabel(r, "Label", m),
            "entry": UITextEntryLine(r, m),
            "list": UISelectionList(r, ["Item"], m),
            "drop": UIDropDownMenu(["Option"], "Option", r, m),
        }
    fonts = {
        "button": els["button"].font,
        "label": els["label"].font,
        "entry": els["entry"].font,
        "list": els["list"].item_list[0]["button_element"].font,
        "drop": els["drop"].menu_states["closed"].selected_option_button.font,
    }
    return {k: f.get_rect("Ag").height for k, f in fonts.items()}


def test_every_element_type_gets_the_scaled_default_font() -> None:
    theme = scaled_theme(base_theme(), 2.0)
    size = int(base_theme()["defaults"]["font"]["size"])
    for kind in TEXT_ELEMENTS:
        assert theme[kind]["font"]["size"] == str(2 * size), kind
    one, three = _heights(1.0), _heights(3.0)
    for kind in one:  # pygame_gui's own 14 pt font would stay the same at every scale
        assert three[kind] == pytest.approx(3 * one[kind], rel=0.12), kind


# -- §2: y ticks, sessions by number, normalisation, missing data -------------------------
@pytest.mark.parametrize(
    ("lo", "hi", "n", "expected"),
    [
        (0.0, 1.0, 4, ["0.00", "0.25", "0.50", "0.75", "1.00"]),  # not "0.2, 0.2, ..."
        (0.0, 0.4, 4, ["0.0", "0.1", "0.2", "0.3", "0.4"]),  # not "0.0" four times
        (0.0, 200.0, 4, ["0", "50", "100", "150", "200"]),
        (-0.5, 1.5, 2, ["-0.5", "0.5", "1.5"]),
        (-1e-12, 0.4, 4, ["0.0", "0.1", "0.2", "0.3", "0.4"]),  # no "-0.0"
    ],
)
def test_tick_labels_have_the_decimals_their_step_needs(lo, hi, n, expected) -> None:
    assert [t for _v, t in tick_labels(lo, hi, n)] == expected


@given(st.floats(-1e4, 1e4), st.floats(1e-6, 1e4))
def test_tick_labels_never_repeat(lo: float, span: float) -> None:
    a, b = nice_range(lo, lo + span)
    texts = [t for _v, t in tick_labels(a, b, 4)]
    assert len(set(texts)) == len(texts)


def _at(day: int, hour: int = 9) -> dt.datetime:
    return dt.datetime(2026, 12, day, hour, 0).astimezone()


def test_sessions_are_counted_and_each_day_named_once() -> None:
    pts = [
        Point(1, _at(1, 9), 1.0, "complete"),
        Point(2, _at(1, 15), 2.0, "complete"),
        Point(3, _at(2, 9), 3.0, "complete"),
    ]
    index, ticks = session_ticks(pts, 10)
    assert [index[id(p)] for p in pts] == [0, 1, 2]
    assert [(i, n) for i, n, _d in ticks] == [(0, "1"), (1, "2"), (2, "3")]
    # the 02 Dec session sits on its own tick named 02 Dec, never between two dates
    assert [d for _i, _n, d in ticks] == [_at(1).strftime("%d %b"), "", _at(2).strftime("%d %b")]


def _mirror(i: int, score: float, seconds: float) -> dict:
    return {"id": i, "status": "complete", "score": score, "duration_s": seconds,
            "protocol": "training", "started_at": f"2026-12-0{i}T09:00:00+00:00",
            "config": {"params": {"condition": "bls"}},
            "metrics": {"condition": "bls"}}  # fmt: skip


def test_a_session_total_is_charted_per_minute() -> None:
    spec = registered()["mirror-square"]
    title, lines = chart_series([_mirror(1, 1052.0, 40.0), _mirror(2, 1605.0, 60.0)], spec)
    (pts,) = lines.values()
    # hand-computed: 1052 points in 40 s = 1578 per minute; 1605 in 60 s = 1605 per minute
    assert [p.value for p in pts] == pytest.approx([1578.0, 1605.0])  # a rise, not a fall
    assert title == "Score per minute (points/min)"


def test_no_repetition_is_missing_data_not_zero() -> None:
    spec = registered()["ring-wire"]
    empty = {"status": "complete", "score": 0.0, "metrics": {"repetitions": 0, "performance": []}}
    assert math.isnan(measure_value(empty, "score", spec))
    assert math.isnan(measure_value(empty, "performance", spec))
    metrics = {"repetitions": 2, "performance": [0.5, 0.75]}
    done = {"status": "complete", "score": 62.5, "metrics": metrics}
    assert measure_value(done, "score", spec) == 62.5
    assert measure_value(done, "performance", spec) == pytest.approx(0.625)  # per session


def test_metric_names_and_units_come_from_the_game_table() -> None:
    ms, tunnels = registered()["mirror-square"], registered()["tunnels"]
    assert metric_label("position_error_mm", ms) == "Mirror error (mm)"
    assert metric_label("damping_impaired", ms) == "Damping, following hand (N·s/mm)"
    assert metric_label("rms_error pip", tunnels) == "RMS tracking error · middle joint (PIP) (N·m)"
    assert metric_label("time_in_symmetry_s") == "Time in symmetry (s)"  # no table: spelled out
    assert measure_title("laps", ms) == "Laps per minute"
    assert significant(0.003078) == "0.00308" and significant(84.04) == "84"
    assert significant(-0.0) == "0" and significant(12345.6) == "12346"


def test_console_axes_stay_inside_what_the_quantity_can_take() -> None:
    lo, hi = nice_limits(0.0, 10.0, lower=0.0)
    assert lo == 0.0 and hi == pytest.approx(10.8)  # never below 0 for a score
    lo, hi = nice_limits(0.6, 1.0, lower=0.0, upper=1.0)
    assert hi == 1.0 and lo == pytest.approx(0.568)  # an accuracy never above 1
    assert nice_limits(0.0, 0.0, lower=0.0) == (0.0, 0.5)


# -- §5: the sweep's own block ----------------------------------------------------------
def test_a_sweep_shows_its_samples_its_k_star_and_where_the_model_went() -> None:
    sweep = {"windows": 60, "samples": 120, "k_star": [0.0041, 0.0062],
             "model_path": "/home/lab/models/S01-bls.npz"}  # fmt: skip
    rows = dict(sweep_rows({"sweep": sweep}))
    assert rows == {
        "Sweep windows": "60",
        "Samples trained on": "120",
        "Best damping k* (N·s/mm)": "0.0041, 0.0062",
        "Model saved as": "S01-bls.npz",  # the file, not the folders of this machine
    }
    assert sweep_problem({"sweep": sweep}) is None
    few = dict(sweep, samples=8)
    assert "only 8 samples" in (sweep_problem({"sweep": few}) or "")
    assert sweep_rows({}) == []


# -- the screenshots command's checks ----------------------------------------------------
def _draw(text: str, rect: tuple[int, int, int, int], height: int, box=None) -> TextDraw:
    return TextDraw(text, height, rect, rect, box or (0, 0, 640, 360))


def test_text_findings_catch_small_cut_and_overlapping_text() -> None:
    least = min_text_height(1.0)
    ok = _draw("Score", (10, 10, 60, 20), least)
    assert text_findings([ok], (640, 360), 1.0) == []
    small = _draw("tiny", (10, 40, 30, 8), least - 3)
    cut = _draw("cut", (560, 10, 60, 20), least, box=(0, 0, 600, 360))
    over = _draw("over", (20, 15, 60, 20), least)
    found = text_findings([ok, small, cut, over], (640, 360), 1.0)
    problems = " | ".join(p for _w, p in found)
    assert "too small" in problems and "cut by its box" in problems and "overlaps" in problems
    shadow = _draw("Score", (12, 12, 60, 20), least)  # its own shadow is no overlap
    assert text_findings([ok, shadow], (640, 360), 1.0) == []


def test_the_probe_follows_text_through_cached_drawings() -> None:
    from levels.view import font

    with text_probe() as probe:
        screen = probe.surface((400, 200))
        cache = new_surface((100, 50), pygame.SRCALPHA)
        cache.blit(render_text(font(20), "kept", (255, 255, 255)), (80, 0))  # runs off its box
        screen.subsurface((50, 50, 300, 100)).blit(cache, (10, 10))
        (t,) = probe.texts(screen)
    assert t.text == "kept" and t.rect[:2] == (50 + 10 + 80, 50 + 10)
    assert t.box == (60, 60, 100, 50)  # the cached surface's own bounds, on the screen
    assert any("cut by its box" in p for _w, p in text_findings([t], (400, 200), 1.0))


def test_ink_findings_measure_a_font_that_did_not_scale() -> None:
    import pygame_gui
    from pygame_gui.elements import UIButton

    frame = pygame.Surface((1280, 720))
    for theme, expect in ((base_theme(), True), (scaled_theme(base_theme(), 3.0), False)):
        m = pygame_gui.UIManager((1280, 720), theme)
        UIButton(pygame.Rect(10, 10, 600, 200), "Start", m)
        frame.fill((0, 0, 0))
        m.update(0.0)
        m.draw_ui(frame)
        found = ink_findings(m, frame, (1280, 720), 3.0)
        assert bool(found) == expect, found
