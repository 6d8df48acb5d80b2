"""Helpers for the app/menu/overlay tests (plus tests of the small helpers themselves).

Drives the real :class:`game.ui.app.App` under ``SDL_VIDEODRIVER=dummy`` with a
manual clock and synthetic pygame events. UI events that pygame_gui posts to
the pygame queue are delivered on the next frame, as in the real loop.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from typing import Any

import pygame
import pytest

from levels.base import InputState, LevelSpec, get, registered

PROBE = "conformance-probe"
PROBE_FILE = Path(__file__).resolve().parents[1] / "conformance" / "probe_level.py"
FRAME = 1.0 / 60.0


def probe_spec() -> LevelSpec:
    """The runner's test-only probe level (loaded by path once per process)."""
    if PROBE not in registered(include_test_only=True):
        spec = importlib.util.spec_from_file_location("probe_level", PROBE_FILE)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module  # dataclasses look their module up by name
        spec.loader.exec_module(module)
    return get(PROBE)


class RecordingHub:
    """An input hub double that records every event it is fed and holds given keys."""

    def __init__(self) -> None:
        self.seen: list[Any] = []
        self.keys: frozenset[str] = frozenset()
        self.pending: list[tuple[str, dict[str, Any]]] = []

    def handle(self, event: Any) -> None:
        self.seen.append(event)

    def state(self, window_size: tuple[int, int]) -> InputState:
        return InputState(keys=self.keys)

    def drain_events(self) -> list[tuple[str, dict[str, Any]]]:
        out, self.pending = self.pending, []
        return out


def make_app(tmp_path: Path, hub: Any | None = None, **kwargs: Any) -> Any:
    from game.runtime.loop import ManualClock
    from game.ui.app import App

    kwargs.setdefault("clock", ManualClock())
    kwargs.setdefault("console", "overlay")  # F2 opens the overlay; console tests ask for a window
    app = App(
        input_hub=hub if hub is not None else RecordingHub(),
        db=tmp_path / "sessions.db",
        settings_path=tmp_path / "settings.toml",
        **kwargs,
    )
    pygame.event.clear()  # window events of the new display; tests feed their own
    return app


def frame(app: Any, events: list[Any] | tuple[Any, ...] = (), elapsed: float = FRAME) -> Any:
    """One frame with ``events`` plus whatever pygame_gui posted to the queue."""
    return app.step_frame(list(events) + pygame.event.get(), elapsed)


def frames(app: Any, n: int, elapsed: float = FRAME) -> None:
    for _ in range(n):
        frame(app, (), elapsed)


def key(k: int, *, up: bool = False) -> Any:
    kind = pygame.KEYUP if up else pygame.KEYDOWN
    return pygame.event.Event(kind, key=k, mod=0, unicode="", scancode=0)


def press(app: Any, k: int) -> None:
    frame(app, [key(k), key(k, up=True)])
    frame(app)


def click(app: Any, element: Any) -> None:
    """Mouse down and up on the centre of a pygame_gui element, then deliver its events."""
    pos = element.rect.center
    frame(
        app,
        [
            pygame.event.Event(pygame.MOUSEMOTION, pos=pos, rel=(0, 0), buttons=(0, 0, 0)),
            pygame.event.Event(pygame.MOUSEBUTTONDOWN, pos=pos, button=1),
            pygame.event.Event(pygame.MOUSEBUTTONUP, pos=pos, button=1),
        ],
    )
    frame(app)


def _scrolled_into_view(app: Any, entry: Any) -> None:
    """Scroll the scrolling container holding ``entry`` (if any) until it shows whole."""
    from pygame_gui.elements import UIScrollingContainer

    manager = entry.ui_manager
    holders = [
        el
        for el in manager.get_sprite_group().sprites()
        if isinstance(el, UIScrollingContainer) and el.vert_scroll_bar is not None
    ]
    for box in holders:
        inner = box.get_container()
        if entry.ui_container is not inner:
            continue
        bar = box.vert_scroll_bar
        for _ in range(200):
            at_end = bar.start_percentage >= 1.0 - bar.visible_percentage
            if box.rect.contains(entry.rect) or at_end:
                break
            step = 1 if entry.rect.bottom > box.rect.bottom else -1
            bar.set_scroll_from_start_percentage(
                min(1.0, max(0.0, bar.start_percentage + step * 0.02))
            )
            frame(app)
        return


def type_into(app: Any, entry: Any, text: str, *, enter: bool = False) -> None:
    """Click a text entry, select all, type ``text`` (TEXTINPUT events), optionally Enter."""
    _scrolled_into_view(app, entry)
    click(app, entry)
    entry.set_text("")
    frame(app, [pygame.event.Event(pygame.TEXTINPUT, text=ch) for ch in text])
    if enter:  # down and up, as a keyboard sends (pygame_gui ignores a repeat without an up)
        ret = {"key": pygame.K_RETURN, "mod": 0, "unicode": "\r", "scancode": 40}
        frame(
            app,
            [pygame.event.Event(pygame.KEYDOWN, **ret), pygame.event.Event(pygame.KEYUP, **ret)],
        )
    frame(app)


def choose(app: Any, dropdown: Any, option_id: str) -> None:
    """Select a drop-down option the way pygame_gui reports it (a UI event)."""
    import pygame_gui

    match = [opt for opt in dropdown.options_list if opt[1] == option_id]
    assert match, f"{option_id!r} is not an option of {dropdown}"
    text, oid = match[0]
    dropdown.selected_option = (text, oid)
    frame(
        app,
        [
            pygame.event.Event(
                pygame_gui.UI_DROP_DOWN_MENU_CHANGED,
                text=text,
                selected_option_id=oid,
                ui_element=dropdown,
            )
        ],
    )


@pytest.fixture
def app(tmp_path: Path):
    a = make_app(tmp_path)
    yield a
    a.close()


def test_frame_stats_nearest_rank_percentiles() -> None:
    from game.ui.frame_stats import FrameStats

    stats = FrameStats(n=100)
    assert math.isnan(stats.median)
    for v in range(1, 101):  # 1..100 ms
        stats.add(float(v))
    assert stats.median in (50.0, 51.0)
    assert stats.p99 == 99.0
    assert stats.percentile(0) == 1.0 and stats.percentile(100) == 100.0
    for _ in range(100):  # the window forgets old frames
        stats.add(2.0)
    assert stats.median == 2.0 and stats.frames == 200


def test_hud_formats() -> None:
    from game.ui.format import format_clock, format_score

    assert format_clock(0) == "0:00"
    assert format_clock(61.9) == "1:01"
    assert format_clock(float("nan")) == "0:00"
    assert format_clock(-3) == "0:00"
    assert format_score(12.0) == "12"
    assert format_score(12.25) == "12.2"
    assert format_score(float("inf")) == "–"


def test_probe_spec_loads_once() -> None:
    assert probe_spec() is probe_spec()
    assert PROBE not in registered()  # test-only: never offered by the menu
