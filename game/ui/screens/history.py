"""The history screen of one subject: sessions, charts per game and measure (every key
metric, split by condition, dated), CSV export and replay of one session, the PDF report.

The chart is drawn once with pygame primitives into a cached surface (on
enter and on resize), never per frame (:func:`game.ui.charts.draw_series_chart`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any  # Any: pygame surfaces and events, pygame_gui widgets, stored rows

from game.programs.progress import metric_label, series
from game.ui.charts import draw_series_chart
from game.ui.format import session_line
from game.ui.scenes import GuiScene, MessageArea
from levels.base import find


class HistoryScene(GuiScene):
    """A subject's sessions: list, a chart per game and measure (every key metric,
    split by condition, dated), CSV export and replay of one session, the PDF report.

    Args:
        subject: the pseudonymous subject ID.
        game: the game whose chart is shown first; None: the last one played.
    """

    name = "history"
    ALL = "(all games)"

    def __init__(self, subject: str, game: str | None = None) -> None:
        super().__init__()
        self.subject = subject
        self.game = game
        self.measure = "score"
        self.sessions: list[dict[str, Any]] = []
        self.selected: int | None = None
        self.chart: Any = None
        self.chart_rect: Any = None

    def enter(self) -> None:
        try:
            self.sessions = list(self.app.store.list_sessions(self.subject))
        except Exception as exc:  # show the screen with the reason instead of failing
            self.sessions = []
            self.message, self.message_is_error = f"History unavailable: {exc}", True
        games = self.games()
        if self.game not in games:
            self.game = self.sessions[-1]["game"] if self.sessions else None
        super().enter()

    def games(self) -> list[str]:
        return sorted({str(r["game"]) for r in self.sessions})

    def shown(self) -> list[dict[str, Any]]:
        """Sessions in the list, newest first, of the chosen game (or all)."""
        rows = [r for r in self.sessions if self.game is None or r["game"] == self.game]
        return list(reversed(rows))

    def measures(self) -> list[str]:
        """The chosen game's chartable measures (score first)."""
        from game.programs.progress import chart_measures

        if self.game is None:
            return ["score"]
        rows = [r for r in self.sessions if r["game"] == self.game]
        return chart_measures(find(self.game), rows)

    def export_dir(self, session_id: int) -> Path:
        """Default export folder: ``exports/session-ID`` beside the session database."""
        return self._out_dir() / f"session-{session_id}"

    def _out_dir(self) -> Path:
        db = self.app.db_path
        if db is None:
            from game.store import default_db_path

            db = default_db_path()
        return Path(db).parent / "exports"

    def report_path(self) -> Path:
        """Default report file: ``exports/report-SUBJECT.pdf`` beside the session database."""
        return self._out_dir() / f"report-{self.subject}.pdf"

    def build(self) -> None:
        import pygame
        from pygame_gui.elements import UIButton, UIDropDownMenu, UILabel, UISelectionList

        m = self.manager
        w, h = self.app.size
        el: dict[str, Any] = {}
        self.el = el
        title_h = 50 if h >= 480 else 48
        el["title"] = UILabel(
            pygame.Rect(0, 8, w, title_h), f"History · {self.subject}", m, object_id="#title"
        )
        x0 = max(12, min(40, w // 32))
        y0 = 8 + title_h + 6
        gap = 8
        wide = w >= 1000
        lw = min(560, w // 2 - x0) if wide else w - 2 * x0
        bh = 44 if h >= 480 else 32
        by = h - bh - 10
        msg_h = 44 if h >= 480 else 28
        el["message"] = MessageArea(
            pygame.Rect(x0, by - msg_h - 6, w - 2 * x0, msg_h),
            m,
            text=self.message,
            error=self.message_is_error,
        )
        options: list[str | tuple[str, str]] = [(self.ALL, self.ALL)]
        options += [(g, g) for g in self.games()]
        start = self.game if self.game is not None else self.ALL
        half = (lw - gap) // 2
        el["game"] = UIDropDownMenu(options, (start, start), pygame.Rect(x0, y0, half, 34), m)
        measures = self.measures()
        if self.measure not in measures:
            self.measure = "score"
        mopts: list[str | tuple[str, str]] = [
            (metric_label(n) if n != "score" else "Score", n) for n in measures
        ]
        current = next(o for o in mopts if o[1] == self.measure)
        el["measure"] = UIDropDownMenu(
            mopts, current, pygame.Rect(x0 + half + gap, y0, lw - half - gap, 34), m
        )
        body_top = y0 + 34 + gap
        body_bottom = by - msg_h - 12
        rows = self.shown()
        items: list[str | tuple[str, str]] = [(session_line(r), str(r["id"])) for r in rows]
        items = items or [("No sessions yet.", "")]
        if wide:
            list_rect = pygame.Rect(x0, body_top, lw, body_bottom - body_top)
            chart = pygame.Rect(x0 + lw + 24, y0, w - (x0 + lw + 24) - x0, body_bottom - y0)
        else:
            list_h = (body_bottom - body_top) // 3
            list_rect = pygame.Rect(x0, body_top, lw, list_h)
            chart_h = body_bottom - body_top - list_h - gap
            chart = pygame.Rect(x0, body_top + list_h + gap, lw, chart_h)
        el["list"] = UISelectionList(list_rect, items, m)
        labels = ("Export CSV", "Replay", "Report (PDF)", "Back (Esc)")
        bw = min(240, (w - 2 * x0 - 3 * gap) // 4)
        for i, (key, text) in enumerate(
            zip(("export", "replay", "report", "back"), labels, strict=True)
        ):  # noqa: E501
            x = x0 + i * (bw + gap) if key != "back" else w - x0 - bw
            el[key] = UIButton(
                pygame.Rect(x, by, bw, bh),
                text,
                m,
                object_id="#primary" if key == "export" else None,
                tool_tip_text={
                    "export": "samples, events, parameter changes and the summary as CSV",
                    "replay": "play the selected session back from its recording",
                    "report": "a printable PDF: plan, adherence, metrics, progress, notes",
                    "back": None,
                }[key],
            )
        self.render_chart(chart)

    def render_chart(self, rect: Any) -> None:
        import pygame

        self.chart_rect = rect
        surf = pygame.Surface(rect.size, pygame.SRCALPHA)
        if self.game is None:
            title, lines = "Choose a game to see its progress", {}
        else:
            rows = [r for r in self.sessions if r["game"] == self.game]
            label = "Score" if self.measure == "score" else metric_label(self.measure)
            title = f"{label} of {self.subject} in {self.game}"
            lines = series(rows, find(self.game), self.measure)
        font = self.app.font(20 if rect.height > 240 else 16)
        draw_series_chart(surf, surf.get_rect(), lines, font, title=title)
        self.chart = surf

    def draw_content(self, surface: Any, alpha: float) -> None:
        if self.chart is not None:
            surface.blit(self.chart, self.chart_rect)

    def on_event(self, event: Any) -> None:
        import pygame
        import pygame_gui

        if event.type == pygame.KEYDOWN and event.key == pygame.K_ESCAPE:
            self.stack.pop()
        elif event.type == pygame_gui.UI_BUTTON_PRESSED:
            if event.ui_element is self.el.get("back"):
                self.stack.pop()
            elif event.ui_element is self.el.get("export"):
                self.export()
            elif event.ui_element is self.el.get("replay"):
                self.replay()
            elif event.ui_element is self.el.get("report"):
                self.report()
        elif event.type == pygame_gui.UI_DROP_DOWN_MENU_CHANGED:
            if event.ui_element is self.el.get("game"):
                self.choose_game(event.text)
            elif event.ui_element is self.el.get("measure"):
                self.choose_measure(event.selected_option_id)
        elif (
            event.type == pygame_gui.UI_SELECTION_LIST_NEW_SELECTION
            and event.ui_element is self.el.get("list")
        ):
            self.select(self.el["list"].get_single_selection(include_object_id=True))

    def choose_game(self, game: str) -> None:
        self.game = None if game == self.ALL else game
        self.selected = None
        self.measure = "score"
        self.rebuild()

    def choose_measure(self, measure: str) -> None:
        self.measure = measure
        self.rebuild()

    def select(self, selection: Any) -> None:
        oid = selection[1] if isinstance(selection, tuple) else None
        self.selected = int(oid) if oid else None

    def export(self) -> list[Path]:
        """Write the selected session as CSV; the message says where."""
        if self.selected is None:
            self.say("Select a session in the list first.", error=True)
            return []
        out = self.export_dir(self.selected)
        try:
            paths = self.app.store.export_csv(self.selected, out)
        except Exception as exc:  # a full disk or a locked file: say so, keep the screen
            self.say(f"Export failed: {exc}", error=True)
            return []
        self.say(f"Session {self.selected}: {len(paths)} files written to {out}")
        return list(paths)

    def report(self) -> Path | None:
        """Write the subject's PDF report (``game/reports/pdf.py``); the message says where."""
        from game.reports.pdf import write_report

        out = self.report_path()
        try:
            pages = write_report(self.app.store, self.subject, out)
        except Exception as exc:  # no matplotlib, a full disk: say so, keep the screen
            self.say(f"Report failed: {exc}", error=True)
            return None
        self.say(f"Report of {self.subject}: {pages} pages written to {out}")
        return out

    def replay(self) -> bool:
        """Play the selected session back (``--device replay:session=ID``) in its game."""
        from game.runtime.build import SessionStartError, build_session
        from game.runtime.options import SessionOptions
        from game.store import StoreError

        if self.selected is None:
            self.say("Select a session in the list first.", error=True)
            return False
        row = next((r for r in self.sessions if r["id"] == self.selected), None)
        if row is None:
            self.say(f"Session {self.selected} is not in this list.", error=True)
            return False
        options = SessionOptions(
            game=str(row["game"]),
            device="replay",
            device_options={"session": str(self.selected)},
            subject=None,
            protocol=str(row.get("protocol") or "training"),
            seed=row.get("seed"),
            db=self.app.db_path,
            record=False,
        )
        try:
            session = build_session(options, clock=self.app.clock)
            stack = self.stack
            stack.pop()  # the replay's results return to the menu below, not to a second one
            self.app.start_session(options, session=session)
        except (SessionStartError, KeyError, ValueError, OSError, StoreError) as exc:
            msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
            self.say(f"Cannot replay: {msg}", error=True)
            return False
        return True
