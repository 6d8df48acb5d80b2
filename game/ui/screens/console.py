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
#: plots drawn in the first frame of a redraw; the rest in the next
PLOTS_FIRST_FRAME = 5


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

    def sample(self, metrics: bool = True) -> bool:
        """Add the samples that are due at the session's time; True when any was added.

        ``metrics`` False defers the key metrics (``Level.metrics()`` may cost
        milliseconds) to a later call: the console asks for them only in a frame
        in which it does nothing else.
        """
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
        if metrics and t >= self._next_metrics_t:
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
        #: session time of the plots being drawn (a redraw may take two frames)
        self._t_draw: float | None = None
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
        self.draw_plots(surface, 0, None)

    def draw_plots(self, surface: Any, start: int, stop: int | None) -> None:
        """Draw plots ``start`` to ``stop`` (None: the last) of the grid; the console's window
        draws them in two frames. The time axis is the session's time when plot 0 was drawn."""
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
        if start == 0 or self._t_draw is None:
            self._t_draw = float(trends.session.t)
        t_now = self._t_draw
        t_range = (max(0.0, t_now - trends.window_s), max(t_now, 1e-6))
        for i, (name, series) in enumerate(groups):
            if i < start or (stop is not None and i >= stop):
                continue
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

    def __init__(
        self, app: Host, window: Any, draw_hz: float = 10.0, place: ConsolePlace | None = None
    ) -> None:
        self.app = app
        self.window = window
        #: where :func:`open_console` put the window (None: where SDL put it, no screen)
        self.place = place
        self.draw_hz = float(draw_hz)
        self.scene = ConsoleScene(self)
        self.scene.app = app
        self._since_draw = math.inf
        self.frames_drawn = 0
        #: the next step of a redraw in progress: "content", "content2", "widgets", "flip" or ""
        self._phase = ""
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
        # build the console's widgets now, while the game starts (a change of screen),
        # not in one of the game's frames: making them takes 50-150 ms
        self.scene._ensure_ui()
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

    def box(self) -> Box:
        """The console window on the desktop (x, y, w, h), px."""
        x, y = self.window.position
        w, h = self.window.size
        return (int(x), int(y), int(w), int(h))

    def keep_clear(self, game_size: tuple[int, int]) -> bool:
        """Move the console off the game window if it covers any of it; True if moved.

        Called once the windows exist (the driver may not have put them where
        asked) and when the game window changes size. Without a screen
        (``dummy``) nothing moves. When no place leaves the game free (the
        game went fullscreen on the only display) the console is hidden until
        F2 shows it again.
        """
        import pygame

        if self.place is None or pygame.display.get_driver() in HEADLESS_DRIVERS:
            return False
        game = game_window_box(game_size)
        if not _overlap(self.box(), game):
            return False
        place = place_console(display_bounds(), game, CONSOLE_SIZE)
        if place.rect is None or place.game_pos is not None or _overlap(place.rect, game):
            self.place = place
            self.hide()
            return True
        x, y, w, h = place.rect
        self.window.position = (x, y)
        self.window.size = (w, h)
        self.place = place
        return True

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
        """Called once per app frame: sample the trends; redraw at ``draw_hz``. True if flipped.

        A redraw is spread over five app frames (the UI's update and refresh;
        the background and the first plots; the other plots; the widgets; the
        flip of the window), and
        the key metrics are sampled only in a frame with none of these, so that
        no single game frame pays for more than one of them.
        """
        scene = self.scene
        phase = self._phase
        if scene.trends is not None and scene.play is not None and scene.play.session is not None:
            scene.trends.sample(metrics=phase == "")
        self._since_draw += max(0.0, float(elapsed))  # the redraw period runs on meanwhile
        if phase == "content":  # the background and the first half of the plots
            self._phase = "content2"
            surface = self.surface
            if scene.background is not None:
                surface.fill(scene.background)
            scene.draw_plots(surface, 0, PLOTS_FIRST_FRAME)
            return False
        if phase == "content2":
            self._phase = "widgets"
            scene.draw_plots(self.surface, PLOTS_FIRST_FRAME, None)
            return False
        if phase == "widgets":
            self._phase = "flip"
            scene.manager.draw_ui(self.surface)
            return False
        if phase == "flip":
            self._phase = ""
            if not self.closed:
                self.window.flip()
                self.frames_drawn += 1
                return True
            return False
        if self.closed or self._since_draw < 1.0 / self.draw_hz - 1e-9:
            return False
        dt = 0.0 if math.isinf(self._since_draw) else self._since_draw
        self._since_draw = 0.0
        scene._ensure_ui()
        scene.update(dt)
        self._phase = "content"
        return False

    def close(self) -> None:
        if self.scene.manager is not None:
            self.scene.manager.clear_and_reset()
            self.scene.manager = None
        with contextlib.suppress(Exception):  # already gone with the display
            self.window.destroy()


# -- where the console window goes ---------------------------------------------------
#: a rectangle on the desktop: x, y, width, height in pixels (SDL's global coordinates)
Box = tuple[int, int, int, int]
#: smallest console the therapist can work with, px
CONSOLE_MIN_SIZE = (640, 360)
#: space kept between the game window and a console beside it, and from a display's edge, px
CONSOLE_GAP = 16


def _overlap(a: Box, b: Box) -> bool:
    return a[0] < b[0] + b[2] and b[0] < a[0] + a[2] and a[1] < b[1] + b[3] and b[1] < a[1] + a[3]


@dataclass(frozen=True)
class ConsolePlace:
    """Where :func:`place_console` puts the console.

    Attributes:
        where: ``display`` (a display of its own), ``beside`` (next to the game
            window on the game's display) or ``none`` (no room that leaves the
            play area free: the console becomes the side-panel overlay).
        display: SDL's index of the console's display (None with ``none``).
        rect: the console window, desktop px (None with ``none``).
        game_pos: where the game window moves to make room (None: it stays).
        reason: one line saying why, for the log and the tests.
    """

    where: str
    display: int | None
    rect: Box | None
    game_pos: tuple[int, int] | None
    reason: str


def game_display(displays: Sequence[Box], game: Box) -> int:
    """The display holding the game window's centre (else the one it overlaps most, else 0)."""
    cx, cy = game[0] + game[2] // 2, game[1] + game[3] // 2
    for i, d in enumerate(displays):
        if d[0] <= cx < d[0] + d[2] and d[1] <= cy < d[1] + d[3]:
            return i

    def area(d: Box) -> int:
        w = min(d[0] + d[2], game[0] + game[2]) - max(d[0], game[0])
        h = min(d[1] + d[3], game[1] + game[3]) - max(d[1], game[1])
        return max(0, w) * max(0, h)

    best = max(range(len(displays)), key=lambda i: area(displays[i]), default=0)
    return best


def place_console(
    displays: Sequence[Box],
    game: Box,
    want: tuple[int, int] = CONSOLE_SIZE,
    minimum: tuple[int, int] = CONSOLE_MIN_SIZE,
    gap: int = CONSOLE_GAP,
) -> ConsolePlace:
    """Where the console window goes so that it never covers the game window.

    1. On a display of its own: the first display (in SDL's order) that
       overlaps neither the game's display nor the game window (a window larger
       than its display spills over), the console centred on it and at most
       the display's size. Displays that SDL reports at overlapping places
       (separate X screens, which SDL numbers but opens every window on the
       first of) do not count as a display of its own.
    2. Otherwise beside the game window on the game's display: right of it,
       else left, at up to ``want`` px; if neither side has ``minimum`` px free,
       the game window moves so that the two fit side by side, centred.
    3. Otherwise nowhere (``none``): the display is too small for both.

    Args:
        displays: every display's bounds (x, y, w, h), desktop px, SDL's order.
        game: the game window's client area (x, y, w, h), desktop px.
        want: the console's preferred size, px.
        minimum: the smallest console worth opening, px.
        gap: px between the two windows and from the display's edges.
    """
    if not displays:
        return ConsolePlace("none", None, None, None, "no display")
    gi = game_display(displays, game)
    home = displays[gi]
    for i, d in enumerate(displays):
        if i == gi or _overlap(d, home) or _overlap(d, game):  # a game spilling over counts
            continue
        if d[2] < minimum[0] or d[3] < minimum[1]:
            continue
        w, h = min(want[0], d[2]), min(want[1], d[3])
        x, y = d[0] + (d[2] - w) // 2, d[1] + (d[3] - h) // 2
        return ConsolePlace("display", i, (x, y, w, h), None, f"display {i} of {len(displays)}")
    dx, dy, dw, dh = home
    h = min(want[1], dh - 2 * gap)
    if h < minimum[1]:
        return ConsolePlace("none", None, None, None, f"display {gi} is too short for the console")

    def at_y(top: int) -> int:
        return max(dy + gap, min(top, dy + dh - gap - h))

    right = dx + dw - gap - (game[0] + game[2] + gap)  # free width right of the game
    left = game[0] - gap - (dx + gap)
    free, side = max((right, "right"), (left, "left"), key=lambda p: p[0])
    if free >= minimum[0]:
        w = min(want[0], free)
        x = game[0] + game[2] + gap if side == "right" else game[0] - gap - w
        rect = (x, at_y(game[1]), w, h)
        return ConsolePlace("beside", gi, rect, None, f"{side} of the game on display {gi}")
    room = dw - 2 * gap - game[2] - gap
    if room < minimum[0] or game[3] > dh:
        return ConsolePlace(
            "none", None, None, None,
            f"display {gi} ({dw}x{dh}) has no room beside a {game[2]}x{game[3]} game window",
        )  # fmt: skip
    w = min(want[0], room)
    gx = dx + (dw - (game[2] + gap + w)) // 2
    gy = max(dy, min(game[1], dy + dh - game[3]))
    rect = (gx + game[2] + gap, at_y(gy), w, h)
    return ConsolePlace("beside", gi, rect, (gx, gy), f"right of the game on display {gi}")


def display_bounds() -> list[Box]:
    """Every display's bounds from SDL (desktop px), in SDL's order.

    pygame has no call for them, so SDL's own ``SDL_GetDisplayBounds`` is
    called in the SDL library pygame loaded; where that library cannot be
    found the displays are taken as laid out left to right at their desktop
    sizes (SDL's usual numbering), and :func:`open_console` checks where the
    windows really went.
    """
    import pygame

    sizes = [tuple(map(int, s)) for s in pygame.display.get_desktop_sizes()]
    bounds = _sdl_display_bounds(len(sizes))
    if bounds is not None:
        return bounds
    out: list[Box] = []
    x = 0
    for w, h in sizes:
        out.append((x, 0, w, h))
        x += w
    return out


def _sdl_library() -> Any:
    """pygame's SDL2 as a ctypes library (the copy already loaded), or None."""
    import ctypes
    import glob
    import os
    import sys

    import pygame

    candidates: list[str] = []
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError), open("/proc/self/maps", encoding="utf-8") as fh:
            for line in fh:
                path = line.rsplit(" ", 1)[-1].strip()
                if "libSDL2-2" in os.path.basename(path) or "libSDL2.so" in path:
                    candidates.append(path)
    here = os.path.dirname(pygame.__file__)
    for pattern in ("SDL2.dll", ".dylibs/libSDL2*.dylib", "../pygame_ce.libs/libSDL2-*"):
        candidates += sorted(glob.glob(os.path.join(here, pattern)))
    for path in dict.fromkeys(candidates):
        try:
            lib = ctypes.CDLL(path)
            lib.SDL_GetDisplayBounds  # noqa: B018 - the symbol must be there
            return lib
        except (OSError, AttributeError):
            continue
    return None


def _sdl_display_bounds(n: int) -> list[Box] | None:
    import ctypes

    lib = _sdl_library()
    if lib is None or n < 1:
        return None

    class Rect(ctypes.Structure):
        _fields_ = [("x", ctypes.c_int), ("y", ctypes.c_int), ("w", ctypes.c_int),
                    ("h", ctypes.c_int)]  # fmt: skip

    out: list[Box] = []
    for i in range(n):
        r = Rect()
        if lib.SDL_GetDisplayBounds(ctypes.c_int(i), ctypes.byref(r)) != 0:
            return None
        out.append((int(r.x), int(r.y), int(r.w), int(r.h)))
    return out


#: video drivers without a screen: window positions mean nothing there
HEADLESS_DRIVERS = ("dummy", "offscreen")


def game_window_box(size: tuple[int, int]) -> Box:
    """The game window's client area on the desktop (x, y, w, h), px."""
    import pygame

    x, y = pygame.display.get_window_position()
    return (int(x), int(y), int(size[0]), int(size[1]))


def open_console(
    app: Host, mode: str | None, make_window: Callable[..., Any] | None = None
) -> tuple[str, ConsoleWindow | None, str | None]:
    """Resolve ``--console`` for this app: (mode, console window or None, notice or None).

    ``None`` (auto) and ``window`` try to open the second window where
    :func:`place_console` finds room that leaves the game window free (a
    display of its own, else beside the game window, which may move aside
    for it); when there is none, or the video driver refuses a second
    window, the mode falls back to ``overlay`` (with a notice when
    ``window`` was asked for). Under a driver without a screen (``dummy``)
    the window opens where SDL puts it. ``make_window`` makes the
    ``pygame.Window`` (tests pass a failing one).
    """
    import pygame

    if mode in ("overlay", "off"):
        return mode, None, None
    make = make_window or pygame.Window
    place: ConsolePlace | None = None
    size: tuple[int, int] = CONSOLE_SIZE
    pos: int | tuple[int, int] = pygame.WINDOWPOS_UNDEFINED
    if pygame.display.get_driver() not in HEADLESS_DRIVERS:
        try:
            place = place_console(display_bounds(), game_window_box(app.size))
        except pygame.error:
            place = None
        if place is not None and place.rect is None:
            notice = None
            if mode == "window":
                notice = f"No room for the console window ({place.reason}); it is an overlay (F2)."
            return "overlay", None, notice
        if place is not None and place.rect is not None:
            if place.game_pos is not None:
                pygame.display.set_window_position(place.game_pos)
            x, y, w, h = place.rect
            pos, size = (x, y), (w, h)
    try:
        window = make("motortrain · therapist console", size, pos, resizable=True)
    except Exception as exc:  # pygame.error, or a driver with a single window
        notice = None
        if mode == "window":
            notice = f"No second window ({exc}); the therapist console is an overlay (F2)."
        return "overlay", None, notice
    with contextlib.suppress(Exception):  # not every driver takes a minimum size
        window.minimum_size = CONSOLE_MIN_SIZE
    console = ConsoleWindow(app, window, place=place)
    console.keep_clear(app.size)  # where the window really went: move it if it covers the game
    return "window", console, None
