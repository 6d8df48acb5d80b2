"""The history screen of one subject: sessions, charts per game and measure (every key
metric, split by condition, dated), CSV export and replay of one session, the PDF report.

The chart is drawn once with pygame primitives into a cached surface (on
enter and on resize), never per frame (:func:`game.ui.charts.draw_series_chart`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any  # Any: pygame surfaces and events, pygame_gui widgets, stored rows

from game.programs.progress import Point, chart_measures, chart_series, measure_title
from game.runtime.build import SessionStartError, build_session
from game.runtime.options import SessionOptions
from game.store import StoreError
from game.ui.charts import draw_series_chart
from game.ui.format import session_line
from game.ui.scenes import GuiScene, MessageArea
from levels.base import find
from levels.view import new_surface

SRCALPHA = 0x00010000  # pygame.SRCALPHA, without importing pygame at import time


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
        L = self.layout
        w, h = L.size
        M, gap = L.margin, L.gap
        el: dict[str, Any] = {}
        self.el = el
        title = f"History · {self.subject}"
        title_h = self.line_height("#title") + L.px(8)
        el["title"] = UILabel(
            pygame.Rect(M, L.px(4), w - 2 * M, title_h), title, m, object_id="#title"
        )
        y0 = L.px(4) + title_h + L.px(4)
        wide = w >= L.px(1000)
        lw = min(L.px(560), w // 2 - M) if wide else w - 2 * M
        bh = L.row_h + L.px(8)
        by = h - bh - L.px(8)
        msg_h = self.line_height() * 2 + L.px(6)
        el["message"] = MessageArea(
            pygame.Rect(M, by - msg_h - gap, w - 2 * M, msg_h),
            m,
            text=self.message,
            error=self.message_is_error,
        )
        options: list[str | tuple[str, str]] = [(self.ALL, self.ALL)]
        options += [(g, g) for g in self.games()]
        start = self.game if self.game is not None else self.ALL
        half = (lw - gap) // 2
        row_h = L.row_h
        el["game"] = UIDropDownMenu(options, (start, start), pygame.Rect(M, y0, half, row_h), m)
        measures = self.measures()
        if self.measure not in measures:
            self.measure = "score"
        spec = find(self.game) if self.game is not None else None
        mopts: list[str | tuple[str, str]] = [
            (measure_title(n, spec, unit=False), n) for n in measures
        ]
        current = next(o for o in mopts if o[1] == self.measure)
        el["measure"] = UIDropDownMenu(
            mopts, current, pygame.Rect(M + half + gap, y0, lw - half - gap, row_h), m
        )
        body_top = y0 + row_h + gap
        body_bottom = by - msg_h - 2 * gap
        rows = self.shown()
        items: list[str | tuple[str, str]] = [
            (session_line(r, with_game=self.game is None), str(r["id"])) for r in rows
        ]
        items = items or [("No sessions yet.", "")]
        if wide:
            list_rect = pygame.Rect(M, body_top, lw, body_bottom - body_top)
            chart_x = M + lw + L.px(24)
            chart = pygame.Rect(chart_x, y0, w - chart_x - M, body_bottom - y0)
        else:
            list_h = (body_bottom - body_top) // 3
            list_rect = pygame.Rect(M, body_top, lw, list_h)
            chart_h = body_bottom - body_top - list_h - gap
            chart = pygame.Rect(M, body_top + list_h + gap, lw, chart_h)
        el["list"] = UISelectionList(list_rect, items, m)
        labels = ("Export CSV", "Replay", "Report (PDF)", "Back (Esc)")
        bw = min(L.px(240), (w - 2 * M - 3 * gap) // 4)
        for i, (key, text) in enumerate(
            zip(("export", "replay", "report", "back"), labels, strict=True)
        ):  # noqa: E501
            x = M + i * (bw + gap) if key != "back" else w - M - bw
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
        self.chart_rect = rect
        surf = new_surface(rect.size, SRCALPHA)
        L = self.layout
        lines: dict[str, list[Point]] = {}
        if self.game is None:
            title = "Choose a game to see its progress"
        else:
            rows = [r for r in self.sessions if r["game"] == self.game]
            spec = find(self.game)
            label, lines = chart_series(rows, spec, self.measure)
            name = spec.title if spec is not None else self.game
            title = f"{label} of {self.subject} in {name}"
        font = self.app.font(L.px(20) if rect.height > L.px(240) else L.px(17))
        draw_series_chart(surf, surf.get_rect(), lines, font, title=title, palette=self.palette)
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
