"""The therapist console: a second window for the operator's screen.

``--console window`` (the default where the video driver can open a second
window) opens a :class:`ConsoleWindow` through pygame-ce's multi-window API
(``pygame.Window``, its surface from ``get_surface()``, ``flip()``); the
subject's screen keeps the game alone. ``overlay`` puts the same controls in a
side panel of the game window (:class:`~game.ui.screens.therapist.TherapistOverlay`),
``off`` has none. :func:`open_console` decides by trying to create the window
and falling back to the overlay when the driver refuses.

The console shows everything the overlay does (live state with units,
pin/unpin, live parameters, negative assistance as error augmentation) plus
trend plots of every adaptation channel, the score and the game's key metrics
over the last minutes (:class:`TrendRecorder`, drawn with ``pygame.draw``).
It is drawn at :attr:`ConsoleWindow.draw_hz` (10 Hz), not at the game's frame
rate, so that it costs the game loop little.

Events carry the window they happened in (``event.window``); the app hands the
console's own events to :meth:`ConsoleWindow.handle` and never to the game or
its input hub.
"""

from __future__ import annotations

import contextlib
import math
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any  # Any: pygame surfaces, windows and events; metrics

from adaptation.state import CHANNELS
from game.runtime.settings import CONSOLE_MODES, parse_console_mode
from game.ui.charts import nice_limits, polyline
from game.ui.scenes import Host, MessageArea, Playing
from game.ui.therapist_controls import CHANNEL_TITLES, TherapistControls
from levels.view import render_text

if TYPE_CHECKING:
    from game.runtime.session import Session

__all__ = ["CONSOLE_MODES", "parse_console_mode"]  # the setting's rule, shown by this screen

CONSOLE_SIZE = (1280, 800)


# -- trends (plain Python; no pygame) -----------------------------------------------
@dataclass
class Series:
    """One trend line: (t, value) pairs in session seconds, the oldest dropped first."""

    group: str
    label: str
    unit: str = ""
    #: the values the quantity can take (a score, an error: never below 0); None: unbounded
    lower: float | None = None
    upper: float | None = None
    t: deque[float] = field(default_factory=deque)
    v: deque[float] = field(default_factory=deque)

    def add(self, t: float, value: float, keep_s: float) -> None:
        self.t.append(t)
        self.v.append(value)
        while self.t and self.t[0] < t - keep_s:
            self.t.popleft()
            self.v.popleft()


def _numeric_items(name: str, value: Any) -> list[tuple[str, float]]:
    """A metric as (label, float) pairs: a number, or a dict of numbers per element."""
    if isinstance(value, bool):
        return []
    if isinstance(value, int | float):
        return [("", float(value))]
    if isinstance(value, Mapping):
        out = []
        for k, v in value.items():
            if isinstance(v, int | float) and not isinstance(v, bool):
                out.append((str(k), float(v)))
        return out
    return []


class TrendRecorder:
    """Samples a session's channels, score and key metrics for the console's plots.

    Channels and the score are sampled every ``period_s`` of session time, the
    key metrics (``LevelSpec.key_metrics`` when the game names them, else its
    numeric metrics) every ``metrics_period_s`` (``Level.metrics()`` may cost
    a millisecond). Samples older than ``window_s`` are dropped. Paused time
    adds no samples (session time stands still).

    Args:
        session: a :class:`~game.runtime.session.Session` (read only).
        window_s: how far back the plots reach, s.
        period_s: sampling period of the channels and the score, s (session time).
        metrics_period_s: sampling period of the key metrics, s.
        max_metrics: at most this many metric groups are plotted.
    """

    def __init__(
        self,
        session: Session,
        *,
        window_s: float = 180.0,
        period_s: float = 0.25,
        metrics_period_s: float = 1.0,
        max_metrics: int = 6,
        signals: Callable[[], Sequence[tuple[str, str, str, float, float | None]]] | None = None,
    ) -> None:
        if not (window_s > 0 and period_s > 0 and metrics_period_s > 0):
            raise ValueError("window_s, period_s and metrics_period_s must be > 0")
        self.session = session
        self.window_s = float(window_s)
        self.period_s = float(period_s)
        self.metrics_period_s = float(metrics_period_s)
        self.max_metrics = int(max_metrics)
        self.groups: dict[str, dict[str, Series]] = {}
        self._next_t = -math.inf
        self._next_metrics_t = -math.inf
        specs = session.engine.specs
        self.channels = [c for c in CHANNELS if specs.get(c).labels]
        names = tuple(session.spec.key_metrics)
        self.metric_names: tuple[str, ...] | None = names or None
        #: the game's live signals (its view's ``console_signals``): (group, label, unit,
        #: value, lower) sampled with the channels
        self.signals = signals
        self._metric_groups: list[str] = []
        self.version = 0

    def _series(
        self,
        group: str,
        label: str,
        unit: str = "",
        lower: float | None = None,
        upper: float | None = None,
    ) -> Series:
        g = self.groups.setdefault(group, {})
        s = g.get(label)
        if s is None:
            s = g[label] = Series(group, label, unit, lower, upper)
        return s

    def _metric(self, name: str) -> Any:
        """The game's table entry of metric ``name`` (label, unit, range), or None."""
        lookup = getattr(self.session.spec, "metric", None)
        return lookup(name) if callable(lookup) else None

    def sample(self) -> bool:
        """Add the samples that are due at the session's time; True when any was added."""
        session = self.session
        t = float(session.t)
        added = False
        if t >= self._next_t:
            self._next_t = t + self.period_s
            state = session.engine.state
            specs = session.engine.specs
            for channel in self.channels:
                spec = specs.get(channel)
                title = CHANNEL_TITLES.get(channel, channel)
                lower = min(spec.lower) if spec.lower else None
                upper = max(spec.upper) if spec.upper else None
                for label, v in zip(spec.labels, state.get(channel), strict=False):
                    series = self._series(title, label, spec.unit, lower, upper)
                    series.add(t, float(v), self.window_s)
            score = self._metric("score")
            score_lower = score.lower if score is not None else None
            self._series("Score", "", "", score_lower).add(t, float(session.score), self.window_s)
            if self.signals is not None:
                try:
                    signals = list(self.signals())
                except Exception:  # a signal that cannot be read now must not stop the console
                    signals = []
                for group, label, unit, value, low in signals:
                    self._series(group, label, unit, low).add(t, float(value), self.window_s)
            added = True
        if t >= self._next_metrics_t:
            self._next_metrics_t = t + self.metrics_period_s
            self._sample_metrics(t)
            added = True
        if added:
            self.version += 1
        return added

    def _sample_metrics(self, t: float) -> None:
        try:
            metrics = self.session.level.metrics()
        except Exception:  # a metric that cannot be computed yet must not stop the console
            return
        names = self.metric_names or tuple(metrics)
        for name in names:
            info = self._metric(name)
            if info is not None and not info.live:
                continue  # constant during a session (a session index): no trend
            items = _numeric_items(name, metrics.get(name))
            if not items:
                continue
            if name not in self._metric_groups:
                # a metric once plotted stays (one that appears later never pushes it out)
                if len(self._metric_groups) >= self.max_metrics:
                    continue
                self._metric_groups.append(name)
            title = info.label if info is not None else name.replace("_", " ")
            unit = info.unit if info is not None else ""
            lower = info.lower if info is not None else None
            upper = info.upper if info is not None else None
            for label, v in items:
                element = info.elements.get(label, label) if info is not None else label
                self._series(title, element, unit, lower, upper).add(t, v, self.window_s)

    def plot_groups(self) -> list[tuple[str, list[Series]]]:
        """Every group to plot, channels first, then the score, then the metrics."""
        return [(name, list(g.values())) for name, g in self.groups.items()]


# -- the console scene and window ----------------------------------------------------
class ConsoleScene(TherapistControls):
    """The console's UI: controls on the left, trend plots on the right.

    Not on the app's scene stack: the :class:`ConsoleWindow` owns it, gives it
    its own surface and events, and attaches the running game's play scene.
    """

    name = "console"

    def __init__(self, window: ConsoleWindow) -> None:
        super().__init__(None)
        self.window = window
        self.trends: TrendRecorder | None = None
        self.plot_rect: Any = None
        self._text: dict[tuple[str, int, tuple[int, int, int]], Any] = {}

    def ui_size(self) -> tuple[int, int]:
        return self.window.size

    def mouse_is_here(self) -> bool:
        return self.app.mouse_window is self.window.window

    def build(self) -> None:
        import pygame
        from pygame_gui.elements import UILabel, UIScrollingContainer

        m = self.manager
        L = self.layout
        w, h = L.size
        pad, gap = L.px(10), L.gap
        el: dict[str, Any] = {}
        self.el = el
        self.rows = {}
        play = self.play
        title = "Therapist console"
        if play is not None and play.session is not None:
            s = play.session
            subject = s.options.subject or "no subject"
            title = f"{s.spec.title} · {subject} · {s.options.protocol}"
        head_h = self.line_height("#heading") + L.px(6)
        el["title"] = UILabel(
            pygame.Rect(pad, pad, w - 2 * pad, head_h), title, m, object_id="#heading"
        )
        left_w = max(L.px(300), min(L.px(420), w * 2 // 5))
        top = pad + head_h + gap
        if play is None or play.session is None:
            el["idle"] = UILabel(
                pygame.Rect(pad, top, w - 2 * pad, self.line_height() + L.px(6)),
                "No session is running. Start a game on the subject's screen.",
                m,
            )
            self.plot_rect = None
            return
        line_h = self.line_height("#hint") + L.px(4)
        msg_h = self.line_height() * 3 + L.px(8)  # a notice for the therapist fits
        bottom_h = msg_h + 2 * line_h + pad
        scroll = UIScrollingContainer(
            pygame.Rect(pad, top, left_w, h - top - bottom_h), m, allow_scroll_x=False
        )
        el["scroll"] = scroll
        y = self.build_controls(scroll, 0, 0, left_w - 24)  # the scroll bar is 20 px wide
        scroll.set_scrollable_area_dimensions((left_w - L.px(20), max(y + 10, 10)))
        y = h - bottom_h
        el["message"] = MessageArea(
            pygame.Rect(pad, y, left_w, msg_h), m, text=self.message, error=self.message_is_error
        )
        y += msg_h
        el["perf"] = UILabel(pygame.Rect(pad, y, left_w, line_h), " ", m, object_id="#hint")
        el["frames"] = UILabel(
            pygame.Rect(pad, y + line_h, left_w, line_h), " ", m, object_id="#hint"
        )
        x = pad + left_w + 2 * gap
        self.plot_rect = pygame.Rect(x, top, w - x - pad, h - top - pad)
        self.refresh()

    def attach(self, play: Playing | None) -> None:
        self.play = play
        session = play.session if play is not None else None
        self.trends = None
        if session is not None:
            signals = getattr(getattr(play, "view", None), "console_signals", None)
            self.trends = TrendRecorder(
                session,
                signals=(lambda: signals(session.snapshot())) if callable(signals) else None,
            )
        self.message, self.message_is_error = self.notices_text(), False
        if self.manager is not None:
            self.rebuild()

    def on_event(self, event: Any) -> None:
        if self.play is not None and self.play.session is not None:
            self.control_event(event)

    def refresh(self) -> None:
        if self.play is not None and self.play.session is not None and self.rows:
            super().refresh()

    # -- plots --------------------------------------------------------------------
    def _render(self, text: str, px: int, colour: tuple[int, int, int]) -> Any:
        key = (text, px, colour)
        img = self._text.get(key)
        if img is None:
            if len(self._text) > 2000:  # values change: do not keep every text ever drawn
                self._text.clear()
            img = self._text[key] = render_text(self.app.font(px), text, colour)
        return img

    def draw_content(self, surface: Any, alpha: float) -> None:
        trends, rect = self.trends, self.plot_rect
        if trends is None or rect is None:
            return
        import pygame

        L = self.layout
        view = getattr(self.play, "view", None)
        panel = getattr(view, "draw_console", None)
        if callable(panel) and trends.session is not None:  # the game's own (EMG traces)
            top = pygame.Rect(rect.x, rect.y, rect.width, rect.height * 2 // 5)
            panel(surface, top, trends.session.snapshot(), self.app.font(L.px(18)))
            rect = pygame.Rect(rect.x, top.bottom + L.gap, rect.width, rect.bottom - top.bottom
                               - L.gap)  # fmt: skip
        groups = trends.plot_groups()
        if not groups:
            return
        cols = max(1, min(3, rect.width // L.px(300)))
        # as many plots as fit at a readable height; channels and the score come first
        fit_rows = max(1, rect.height // L.px(110))
        groups = groups[: cols * fit_rows]
        n = len(groups)
        cols = min(cols, n)
        rows = math.ceil(n / cols)
        gap = L.px(8)
        cell_w = (rect.width - (cols - 1) * gap) // cols
        cell_h = (rect.height - (rows - 1) * gap) // rows
        t_now = float(trends.session.t)
        t_range = (max(0.0, t_now - trends.window_s), max(t_now, 1e-6))
        for i, (name, series) in enumerate(groups):
            r, c = divmod(i, cols)
            cell = pygame.Rect(
                rect.x + c * (cell_w + gap), rect.y + r * (cell_h + gap), cell_w, cell_h
            )
            self._draw_plot(surface, cell, name, series, t_range)

    def _draw_plot(
        self,
        surface: Any,
        cell: Any,
        name: str,
        series: list[Series],
        t_range: tuple[float, float],
    ) -> None:
        import pygame

        L = self.layout
        px = max(12, L.px(16))
        pal = self.palette
        fg, dim = pal.text, pal.dim
        pygame.draw.rect(surface, pal.panel, cell, border_radius=4)
        unit = next((s.unit for s in series if s.unit), "")
        title = f"{name} ({unit})" if unit else name
        surface.blit(self._render(title, px, fg), (cell.x + 6, cell.y + 3))
        values = [v for s in series for v in s.v if math.isfinite(v)]
        lows = [s.lower for s in series if s.lower is not None]
        highs = [s.upper for s in series if s.upper is not None]
        lower = min(lows) if lows else None
        upper = max(highs) if highs else None
        if values:
            lo, hi = nice_limits(min(values), max(values), lower, upper)
        else:
            lo, hi = (lower if lower is not None else 0.0), 1.0
        th = self._render("0", px, fg).get_height()
        plot = pygame.Rect(cell.x + 6, cell.y + th + 6, cell.width - 12, cell.height - 2 * th - 12)
        if plot.width < 10 or plot.height < 10:
            return
        pygame.draw.rect(surface, pal.grid, plot, 1)
        surface.blit(self._render(f"{hi:.3g}", px, dim), (plot.x + 3, plot.y + 2))
        low_img = self._render(f"{lo:.3g}", px, dim)
        surface.blit(low_img, (plot.x + 3, plot.bottom - low_img.get_height() - 2))
        if lo < 0 < hi:  # the zero line: where guidance turns into error augmentation
            y0 = plot.bottom - 1 - round((0 - lo) / (hi - lo) * (plot.height - 1))
            pygame.draw.line(surface, pal.line, (plot.x, y0), (plot.right - 1, y0))
        x = cell.x + 6
        y_leg = plot.bottom + 3
        for k, s in enumerate(series):
            colour = pal.series[k % len(pal.series)]
            pts = polyline(s.t, s.v, (plot.x, plot.y, plot.width, plot.height), t_range, (lo, hi))
            if len(pts) > 1:
                pygame.draw.lines(surface, colour, False, pts, 2)
            elif pts:
                pygame.draw.circle(surface, colour, pts[0], 2)
            last = s.v[-1] if s.v else float("nan")
            value = f"{last:.4g}" if math.isfinite(last) else "–"
            legend = f"{s.label + ' ' if s.label else ''}{value}"
            img = self._render(legend, px, colour)
            if x + img.get_width() <= cell.right - 4:
                surface.blit(img, (x, y_leg))
            x += img.get_width() + L.px(14)
        span = t_range[1] - t_range[0]
        axis = self._render(f"last {span:.0f} s", px, dim)
        if x + axis.get_width() <= cell.right - 6:
            surface.blit(axis, (cell.right - axis.get_width() - 6, y_leg))


class ConsoleWindow:
    """The second window. See the module docstring.

    Args:
        app: the :class:`~game.ui.app.App`.
        window: an open ``pygame.Window`` (made by :func:`open_console`).
        draw_hz: redraw rate of the console, Hz (the game runs at 60).
    """

    def __init__(self, app: Host, window: Any, draw_hz: float = 10.0) -> None:
        self.app = app
        self.window = window
        self.draw_hz = float(draw_hz)
        self.scene = ConsoleScene(self)
        self.scene.app = app
        self._since_draw = math.inf
        self.frames_drawn = 0
        self._draw_next = False
        self.closed = False
        self._play: Playing | None = None

    @property
    def size(self) -> tuple[int, int]:
        return tuple(self.window.size)

    @property
    def surface(self) -> Any:
        return self.window.get_surface()

    def owns(self, event: Any) -> bool:
        """True for an event that happened in this window."""
        return getattr(event, "window", None) is self.window

    # -- sessions -----------------------------------------------------------------
    def attach(self, play: Playing) -> None:
        """Show this game (a :class:`~game.ui.screens.play.PlayScene` with its session)."""
        self._play = play
        self.scene.attach(play)
        self._since_draw = math.inf

    def detach(self, play: Playing) -> None:
        if self._play is play:
            self._play = None
            self.scene.attach(None)
            self._since_draw = math.inf

    # -- window -------------------------------------------------------------------
    def show(self) -> None:
        """Show (after a close) and raise the window."""
        import pygame

        if self.closed:
            self.window.show()
            self.closed = False
        with contextlib.suppress(pygame.error):  # some drivers cannot raise a window
            self.window.focus()
        self._since_draw = math.inf

    def hide(self) -> None:
        self.window.hide()
        self.closed = True

    def handle(self, event: Any) -> None:
        """One event of this window (the app routes them here)."""
        import pygame

        if event.type == pygame.WINDOWCLOSE:
            self.hide()
            return
        if event.type in (pygame.WINDOWRESIZED, pygame.WINDOWSIZECHANGED):
            if self.scene.manager is not None:
                self.scene._ensure_ui()
            self._since_draw = math.inf
            return
        scene = self.scene
        if scene.manager is None:
            return
        if not scene.manager.process_events(event):
            scene.on_event(event)

    def frame(self, elapsed: float) -> bool:
        """Called once per app frame: sample the trends; redraw at ``draw_hz``. True if drawn.

        A redraw is split over two app frames (UI update and refresh in one,
        drawing and flip in the next), so no single game frame pays for both.
        """
        scene = self.scene
        if scene.trends is not None and scene.play is not None and scene.play.session is not None:
            scene.trends.sample()
        if self._draw_next:
            self._draw_next = False
            self._since_draw += max(0.0, float(elapsed))  # the redraw period runs on
            scene.draw(self.surface, 1.0)
            self.window.flip()
            self.frames_drawn += 1
            return True
        self._since_draw += max(0.0, float(elapsed))
        if self.closed or self._since_draw < 1.0 / self.draw_hz - 1e-9:
            return False
        dt = 0.0 if math.isinf(self._since_draw) else self._since_draw
        self._since_draw = 0.0
        scene._ensure_ui()
        scene.update(dt)
        self._draw_next = True
        return False

    def close(self) -> None:
        if self.scene.manager is not None:
            self.scene.manager.clear_and_reset()
            self.scene.manager = None
        with contextlib.suppress(Exception):  # already gone with the display
            self.window.destroy()


def console_position(num_displays: int, desktop_sizes: Sequence[tuple[int, int]]) -> Any:
    """Where to open the console: on the second display when there is one.

    SDL numbers displays left to right in the common layouts, so the second
    display starts at the first one's width; with one display the window
    manager decides (``WINDOWPOS_UNDEFINED``).
    """
    import pygame

    if num_displays >= 2 and desktop_sizes:
        return (int(desktop_sizes[0][0]) + 40, 40)
    return pygame.WINDOWPOS_UNDEFINED


def open_console(
    app: Host, mode: str | None, make_window: Callable[..., Any] | None = None
) -> tuple[str, ConsoleWindow | None, str | None]:
    """Resolve ``--console`` for this app: (mode, console window or None, notice or None).

    ``None`` (auto) and ``window`` try to open the second window; when the
    video driver refuses, the mode falls back to ``overlay`` (with a notice
    when ``window`` was asked for). ``make_window`` makes the ``pygame.Window``
    (tests pass a failing one).
    """
    import pygame

    if mode in ("overlay", "off"):
        return mode, None, None
    make = make_window or pygame.Window
    try:
        try:
            pos = console_position(
                pygame.display.get_num_displays(), pygame.display.get_desktop_sizes()
            )
        except pygame.error:
            pos = pygame.WINDOWPOS_UNDEFINED
        size = CONSOLE_SIZE
        window = make("motortrain · therapist console", size, pos, resizable=True)
    except Exception as exc:  # pygame.error, or a driver with a single window
        notice = None
        if mode == "window":
            notice = f"No second window ({exc}); the therapist console is an overlay (F2)."
        return "overlay", None, notice
    with contextlib.suppress(Exception):  # not every driver takes a minimum size
        window.minimum_size = (640, 360)
    return "window", ConsoleWindow(app, window), None
