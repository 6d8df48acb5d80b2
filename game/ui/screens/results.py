"""Results screen after a session (score, duration, key metrics, progress chart, note).

The key metrics are the game's own list (``LevelSpec.key_metrics``), a dict
metric one row per element (``game/programs/progress.py``). The chart shows one
measure of this subject in this game across sessions, one labelled series per
condition, dates on the x axis (local time); aborted sessions (hollow rings)
and calibration runs (hollow squares) are shown but never joined into a
trend. It is drawn once with pygame primitives into a cached surface (on
enter and on resize), never per frame.
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Mapping
from typing import Any  # Any: pygame surfaces and events, pygame_gui widgets, summaries (JSON)

from game.programs.progress import Point, format_metric, series, sweep_problem
from game.runtime.options import SessionOptions
from game.store.therapy import NOTE_REMINDER
from game.ui.charts import draw_rows, draw_series_chart, rows_height
from game.ui.choice import MenuChoice, PlanReturn
from game.ui.format import format_duration, format_score, key_metrics
from game.ui.scenes import GuiScene, MessageArea
from levels.base import LevelSpec, find
from levels.view import fit_text

__all__ = ["format_metric", "key_metrics", "ResultsScene"]


class ResultsScene(GuiScene):
    """Shown after a session; a note field; buttons: Play again (or Next plan step),
    Main menu, Quit.

    Args:
        summary: ``Session.finish()``'s dict (score, duration_s, metrics, ...).
        options: the session's options (for Play again); None hides that button.
        choice: the menu selection to return to.
        plan_next: for a step of a plan, where to go next (the subject's plan screen);
            the first button is then "Next plan step".
    """

    name = "results"

    def __init__(
        self,
        summary: Mapping[str, Any],
        *,
        options: SessionOptions | None = None,
        choice: MenuChoice | None = None,
        plan_next: PlanReturn | None = None,
    ):
        super().__init__()
        self.summary = dict(summary)
        self.options = options
        self.choice = choice
        self.plan_next = plan_next
        self.sessions: list[dict[str, Any]] = []
        self.history_error: str | None = None
        self.chart: Any = None
        self.chart_rect: Any = None
        self.rows: list[tuple[str, str]] = []
        self.rows_surface: Any = None
        self.rows_rect: Any = None
        #: the game's side-by-side table of this subject's sessions (header row first)
        self.comparison: list[tuple[str, list[str]]] = []
        self.comparison_surface: Any = None
        self.comparison_rect: Any = None
        self.note = ""

    @property
    def complete(self) -> bool:
        return self.summary.get("status", "complete") == "complete"

    @property
    def spec(self) -> LevelSpec | None:
        """The game of the session; None for a game no longer installed."""
        return find(self.summary.get("game"))

    @property
    def warning(self) -> str | None:
        """Why a complete session did not do its job (a failed pre-train sweep), or None."""
        return sweep_problem(self.summary.get("metrics") or {})

    def title_text(self) -> str:
        if not self.complete:
            return "Session ended early"
        if self.warning is not None:
            return "Sweep failed" if self.warning.startswith("Sweep failed") else "Sweep: warning"
        return "Session complete"

    def enter(self) -> None:
        subject = self.summary.get("subject")
        if subject:
            try:
                game = self.summary.get("game")
                self.sessions = [
                    r for r in self.app.store.list_sessions(subject) if r.get("game") == game
                ]
                self.comparison = self._comparison()
                sid = self.summary.get("session_id")
                if sid is not None:
                    self.note = self.app.store.note(int(sid))
            except Exception as exc:  # the results must show even if the history cannot be read
                self.history_error = f"History unavailable: {exc}"
        self.rows = self.result_rows()
        super().enter()

    def _comparison(self) -> list[tuple[str, list[str]]]:
        spec = self.spec
        if spec is None or spec.compare_sessions is None:
            return []
        done = [row for row in self.sessions if row.get("status") == "complete"]
        return list(spec.compare_sessions(done))

    def result_rows(self) -> list[tuple[str, str]]:
        """Score (under the game's name for it), duration, game, subject, session, then
        every key metric the game declares, dicts per element."""
        s = self.summary
        spec = self.spec
        sid = s.get("session_id")
        rows = [
            (
                spec.score_label if spec is not None else "Score",
                format_score(float(s.get("score", math.nan))),
            ),
            ("Duration", format_duration(float(s.get("duration_s", 0.0)))),
            ("Game", str(s.get("game", ""))),
            ("Subject", str(s.get("subject") or "–")),
            ("Session", str(sid) if sid is not None else "–"),
        ]
        names = tuple(spec.key_metrics) if spec is not None else ()
        return rows + key_metrics(s.get("metrics") or {}, names)

    def points(self) -> dict[str, list[Point]]:
        """The score series of this subject in this game, the current session included."""
        rows = list(self.sessions)
        sid = self.summary.get("session_id")
        if sid is None or all(r.get("id") != sid for r in rows):
            now = _dt.datetime.now(_dt.UTC).isoformat()
            rows.append(
                {
                    "id": sid,
                    "status": self.summary.get("status", "complete"),
                    "score": self.summary.get("score"),
                    "started_at": now,
                    "protocol": self.summary.get("protocol"),
                    "config": {
                        "params": dict(self.options.overrides if self.options is not None else {})
                    },
                    "metrics": self.summary.get("metrics") or {},
                }
            )
        return series(rows, self.spec, "score")

    def build(self) -> None:
        import pygame
        from pygame_gui.elements import UIButton, UILabel, UITextEntryLine

        m = self.manager
        w, h = self.app.size
        el: dict[str, Any] = {}
        self.el = el
        warn = self.warning if self.complete else None
        oid = "#title"
        title_h = 50 if h >= 480 else 48
        el["title"] = UILabel(pygame.Rect(0, 8, w, title_h), self.title_text(), m, object_id=oid)
        margin = max(12, min(40, w // 32))
        top = 8 + title_h + 4
        bh = 50 if h >= 480 else 36
        by = h - bh - 10
        gap = 8
        bw = min(200, (w - 2 * margin - 2 * gap) // 3)
        first = "Next plan step" if self.plan_next is not None else "Play again"
        el["again"] = UIButton(
            pygame.Rect(w // 2 - bw * 3 // 2 - gap, by, bw, bh), first, m, object_id="#primary"
        )
        if self.options is None and self.plan_next is None:
            el["again"].disable()
        el["menu"] = UIButton(pygame.Rect(w // 2 - bw // 2, by, bw, bh), "Main menu", m)
        el["quit"] = UIButton(
            pygame.Rect(w // 2 + bw // 2 + gap, by, bw, bh), "Quit", m, object_id="#danger"
        )
        # the therapist's note of this session, kept in the store on Enter or "Save note"
        ny = by - 36 - gap
        note_ok = self.summary.get("session_id") is not None and bool(self.summary.get("subject"))
        sw = 130
        el["note"] = UITextEntryLine(
            pygame.Rect(margin, ny, w - 2 * margin - sw - gap, 36),
            m,
            placeholder_text=f"Therapist note ({NOTE_REMINDER.lower()})",
        )
        if self.note:
            el["note"].set_text(self.note)
        el["save_note"] = UIButton(pygame.Rect(w - margin - sw, ny, sw, 36), "Save note", m)
        if not note_ok:
            el["note"].disable()
            el["save_note"].disable()
        msg_h = 52 if warn else 44 if h >= 480 else 30  # a warning gets two lines
        el["message"] = MessageArea(
            pygame.Rect(margin, ny - msg_h - 4, w - 2 * margin, msg_h),
            m,
            text=warn or self.history_error or "",
            error=bool(warn or self.history_error),
        )
        body = pygame.Rect(margin, top, w - 2 * margin, ny - msg_h - 8 - top)
        wide = body.width >= 760
        left_w = body.width * 9 // 20 if wide else body.width
        if wide:
            rows_h = body.height
        else:  # the rows first; the chart gets what is left if that is enough to read
            need = rows_height(self.rows, left_w, self.app.font)
            rows_h = need if body.height - need >= 140 else body.height
        self.rows_rect = pygame.Rect(body.x, body.y, left_w, rows_h)
        self.render_rows()
        if wide:
            right = pygame.Rect(body.x + left_w + 20, body.y, body.width - left_w - 20, body.height)
        else:
            right = pygame.Rect(body.x, self.rows_rect.bottom + 6, body.width,
                                body.bottom - self.rows_rect.bottom - 6)  # fmt: skip
        self.chart = self.chart_rect = None
        self.comparison_surface = self.comparison_rect = None
        if right.height < 140:
            return  # a small window: the numbers matter more than the chart
        if self.comparison and right.height > 200:
            table_h = min(right.height // 2, 26 * len(self.comparison) + 8)
            self.render_comparison(
                pygame.Rect(right.left, right.bottom - table_h, right.width, table_h)
            )
            right.height -= table_h + 12
        self.render_chart(right)

    def render_rows(self) -> None:
        import pygame

        surf = pygame.Surface(self.rows_rect.size, pygame.SRCALPHA)
        draw_rows(surf, surf.get_rect(), self.rows, self.app.font)
        self.rows_surface = surf

    def render_comparison(self, rect: Any) -> None:
        """Draw the game's comparison table once into a cached surface."""
        import pygame

        self.comparison_rect = rect
        surf = pygame.Surface(rect.size, pygame.SRCALPHA)
        rows = self.comparison
        font = self.app.font(self.layout.px(20))
        ncol = 1 + max(len(cells) for _label, cells in rows)
        label_w = rect.width * 2 // (ncol + 1)
        col_w = (rect.width - label_w) // max(1, ncol - 1)
        row_h = min(26, rect.height // max(1, len(rows)))
        for r, (label, cells) in enumerate(rows):
            colour = (235, 235, 240) if r == 0 else (170, 175, 185)
            surf.blit(font.render(fit_text(font, str(label), label_w - 6), True, colour),
                      (0, r * row_h))  # fmt: skip
            for c, cell in enumerate(cells):
                img = font.render(fit_text(font, str(cell), col_w - 6), True, (235, 235, 240))
                surf.blit(img, (label_w + c * col_w, r * row_h))
        self.comparison_surface = surf

    def render_chart(self, rect: Any) -> None:
        """Draw the history chart once into a cached surface."""
        import pygame

        self.chart_rect = rect
        surf = pygame.Surface(rect.size, pygame.SRCALPHA)
        if self._game_figure(surf):  # the game's own figure (ring-wire: Figs. 3 and 5)
            self.chart = surf
            return
        subject = self.summary.get("subject")
        game = self.summary.get("game", "")
        title = f"Scores of {subject} in {game}" if subject else "No subject: no score history"
        draw_series_chart(
            surf,
            surf.get_rect(),
            self.points() if subject else {},
            self.app.font(20 if rect.height > 240 else 16),
            current_id=self.summary.get("session_id"),
            title=title,
        )
        self.chart = surf

    def _game_figure(self, surf: Any) -> bool:
        """A game's view may draw its own results figure: ``draw_results(surface, rect,
        summary, sessions, font) -> bool`` (False: the score chart instead)."""
        spec = find(self.summary.get("game"))
        try:
            view = spec.make_view(spec.default_config()) if spec else None
            draw = getattr(view, "draw_results", None)
            sessions = [r for r in self.sessions if r.get("status") == "complete"]
            return bool(
                draw and draw(surf, surf.get_rect(), self.summary, sessions, self.app.font(20))
            )
        except Exception:  # a figure that cannot be drawn: the score chart shows instead
            return False

    def draw_content(self, surface: Any, alpha: float) -> None:
        if self.rows_surface is not None:
            surface.blit(self.rows_surface, self.rows_rect)
        if self.chart is not None:
            surface.blit(self.chart, self.chart_rect)
        if self.comparison_surface is not None:
            surface.blit(self.comparison_surface, self.comparison_rect)

    def on_event(self, event: Any) -> None:
        import pygame
        import pygame_gui

        if event.type == pygame_gui.UI_BUTTON_PRESSED:
            if event.ui_element is self.el.get("again"):
                if self.plan_next is not None:
                    self.next_plan_step(self.plan_next)
                else:
                    self.play_again()
            elif event.ui_element is self.el.get("menu"):
                self.to_menu()
            elif event.ui_element is self.el.get("quit"):
                self.app.running = False
            elif event.ui_element is self.el.get("save_note"):
                self.save_note()
        elif event.type == pygame_gui.UI_TEXT_ENTRY_FINISHED and event.ui_element is self.el.get(
            "note"
        ):
            self.save_note()
        elif event.type == pygame.KEYDOWN and event.key in (pygame.K_RETURN, pygame.K_ESCAPE):
            if self.el["note"].is_focused:
                return  # Enter in the note saves it (above); Esc leaves the field
            self.to_menu()

    def save_note(self, text: str | None = None) -> bool:
        """Keep the note field's text as the session's therapist note."""
        sid = self.summary.get("session_id")
        if sid is None:
            self.el["message"].show("This session was not recorded: no note.", error=True)
            return False
        note = self.el["note"].get_text() if text is None else text
        try:
            self.app.store.set_note(int(sid), note)
        except Exception as exc:  # a locked or read-only database: say so, keep the text
            self.el["message"].show(f"Note not saved: {exc}", error=True)
            return False
        self.note = note.strip()
        self.el["message"].show(
            "Note saved in this lab's database (left out of exports unless asked)."
            if self.note
            else "Note removed."
        )
        return True

    def to_menu(self) -> None:
        self.app.nav.main_menu(self.choice)

    def next_plan_step(self, back: PlanReturn) -> None:
        """Back to the subject's plan; after a complete step its rest counts down first."""
        rest = back.rest_s if self.complete else 0.0
        self.app.nav.plan(back.subject, choice=back.choice, rest_s=rest, replace=True)

    def play_again(self) -> bool:
        """Same game, subject, device and settings; a new seed."""
        import dataclasses

        from game.runtime.build import SessionStartError
        from game.store import StoreError

        if self.options is None:
            return False
        options = dataclasses.replace(self.options, seed=None)
        try:
            self.app.start_session(options, choice=self.choice)
        except SessionStartError as exc:
            self.el["message"].show(f"Cannot start {exc}", error=True)
            return False
        except (KeyError, ValueError, OSError, StoreError) as exc:
            self.el["message"].show(f"Cannot start: {exc}", error=True)
            return False
        return True


