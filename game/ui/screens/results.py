"""Results screen after a session (score, duration, key metrics, progress chart, note).

The key metrics are the game's own list (``LevelSpec.key_metrics``), named,
with units and digits, from the game's metric table (``LevelSpec.metrics``; a
dict metric one row per element, a per-repetition list its mean:
``game/programs/progress.py``). A value the session has no data for (a
ring-wire session without a completed repetition) shows "–" and the title
says so, never "Session complete" with a 0. A pre-train sweep adds its own
block (samples, k*, where the model was saved) and warns when it trained on
too few samples. A replay is titled "Replay of #N (subject, date)".

The chart shows the score of this subject in this game across sessions (per
minute where the score is a session total), one labelled series per
condition, sessions by number with their days as labels; aborted sessions
(hollow rings) and calibration runs (hollow squares) are shown but never
joined into a trend. It is drawn once with pygame primitives into a cached
surface (on enter and on resize), never per frame. Every length and font
follows the layout's scale.
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Mapping
from typing import Any  # Any: pygame surfaces and events, pygame_gui widgets, summaries (JSON)

from game.programs.progress import (
    Point,
    chart_series,
    format_local,
    format_metric,
    sweep_problem,
    sweep_rows,
)
from game.runtime.build import SessionStartError
from game.runtime.options import SessionOptions
from game.store import StoreError
from game.store.therapy import NOTE_REMINDER
from game.ui.charts import draw_rows, draw_series_chart, draw_table, rows_height
from game.ui.choice import MenuChoice, PlanReturn
from game.ui.format import format_duration, key_metrics, short_title
from game.ui.scenes import GuiScene, MessageArea
from game.ui.theme import apply_palette
from levels.base import LevelSpec, find
from levels.view import new_surface

SRCALPHA = 0x00010000  # pygame.SRCALPHA, without importing pygame at import time
#: beside the note field: notes stay in the lab's database and must not identify anyone
NOTE_HINT = (
    "Notes stay in this lab's database. Do not write names, dates of birth or anything "
    "else that identifies the subject."
)
NOTE_HINT_SHORT = "No names or identifying details in notes."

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
        #: the recorded session a replay played (its stored row), None otherwise
        self._source: dict[str, Any] | None = None

    @property
    def complete(self) -> bool:
        return self.summary.get("status", "complete") == "complete"

    @property
    def spec(self) -> LevelSpec | None:
        """The game of the session; None for a game no longer installed."""
        return find(self.summary.get("game"))

    @property
    def warning(self) -> str | None:
        """Why a complete session did not do its job (a failed pre-train sweep, a sweep
        that trained on too few samples), or None."""
        return sweep_problem(self.summary.get("metrics") or {})

    @property
    def replay_of(self) -> int | None:
        """The recorded session this one replayed, or None for a session played live."""
        if self.summary.get("device") != "replay" or self.options is None:
            return None
        try:
            return int(self.options.device_options.get("session", ""))
        except ValueError:
            return None

    def no_data(self) -> str | None:
        """What the session has no data for ("no repetition completed"), or None: a score
        whose count (``Metric.needs``) is 0 is missing, never 0."""
        spec = self.spec
        info = spec.metric("score") if spec is not None else None
        if info is None or info.needs is None:
            return None
        count = (self.summary.get("metrics") or {}).get(info.needs)
        if isinstance(count, int | float) and not isinstance(count, bool) and count <= 0:
            needed = spec.metric(info.needs) if spec is not None else None
            words = (needed.label if needed is not None else info.needs).lower()
            return f"No {words} completed: no {info.label.lower()} to show"
        return None

    def title_text(self) -> str:
        if self.replay_of is not None:
            return self.replay_title()
        if not self.complete:
            return "Session ended early"
        if self.warning is not None:
            return "Sweep failed" if self.warning.startswith("Sweep failed") else "Sweep: warning"
        if self.no_data() is not None:
            return "Session over: no data"
        return "Session complete"

    def replay_title(self) -> str:
        """``Replay of #12 (S01, 2026-12-02)``."""
        sid = self.replay_of
        row = self._source
        subject = (row or {}).get("subject_id") or (row or {}).get("subject") or "no subject"
        day = format_local((row or {}).get("started_at"), "%Y-%m-%d")
        return f"Replay of #{sid} ({subject}, {day})" if day else f"Replay of #{sid} ({subject})"

    def enter(self) -> None:
        if self.replay_of is not None:
            try:
                self._source = dict(self.app.store.get_session(self.replay_of))
            except Exception:  # a session deleted meanwhile: the title says less
                self._source = None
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
        """Score (under the game's name for it, "–" when there is no data), duration, game,
        subject, session, then every key metric the game declares, dicts per element,
        named and formatted from the game's metric table; a sweep adds its own block."""
        s = self.summary
        spec = self.spec
        sid = s.get("session_id")
        info = spec.metric("score") if spec is not None else None
        score = float(s.get("score", math.nan))
        score_text = "–" if self.no_data() is not None else format_metric(score, info) or "–"
        label = spec.score_label if spec is not None else "Score"
        if info is not None and info.unit and info.unit not in label and "(" not in label:
            label = f"{label} ({info.unit})"
        rows = [
            (label, score_text),
            ("Duration", format_duration(float(s.get("duration_s", 0.0)))),
            ("Game", short_title(spec.title) if spec is not None else str(s.get("game", ""))),
            ("Subject", str(s.get("subject") or "–")),
            ("Session", f"#{sid}" if sid is not None else "not recorded"),
        ]
        if self.replay_of is not None:
            rows[4] = ("Session", f"replay of #{self.replay_of} (not recorded)")
        names = tuple(spec.key_metrics) if spec is not None else ()
        rows += key_metrics(s.get("metrics") or {}, names, spec)
        return rows + sweep_rows(s.get("metrics") or {})

    def points(self) -> dict[str, list[Point]]:
        """The score series of this subject in this game, the current session included."""
        return self._chart()[1]

    def _rows_with_current(self) -> list[dict[str, Any]]:
        rows = list(self.sessions)
        sid = self.summary.get("session_id")
        if sid is None or all(r.get("id") != sid for r in rows):
            now = _dt.datetime.now(_dt.UTC).isoformat()
            rows.append(
                {
                    "id": sid,
                    "status": self.summary.get("status", "complete"),
                    "score": self.summary.get("score"),
                    "duration_s": self.summary.get("duration_s"),
                    "started_at": now,
                    "protocol": self.summary.get("protocol"),
                    "config": {
                        "params": dict(self.options.overrides if self.options is not None else {})
                    },
                    "metrics": self.summary.get("metrics") or {},
                }
            )
        return rows

    def _chart(self) -> tuple[str, dict[str, list[Point]]]:
        """(title, series) of the score across sessions, per minute where the game's score
        is a session total (:func:`game.programs.progress.chart_series`)."""
        return chart_series(self._rows_with_current(), self.spec, "score")

    def build(self) -> None:
        import pygame
        from pygame_gui.elements import UIButton, UILabel, UITextEntryLine

        m = self.manager
        L = self.layout
        w, h = L.size
        M, gap = L.margin, L.gap
        el: dict[str, Any] = {}
        self.el = el
        warn = self.warning if self.complete else None
        title = self.title_text()
        title_oid = "#title" if self.text_width(title, "#title") <= w - 2 * M else "#heading"
        title_h = self.line_height(title_oid) + L.px(8)
        el["title"] = UILabel(
            pygame.Rect(M, L.px(4), w - 2 * M, title_h), title, m, object_id=title_oid
        )
        top = L.px(4) + title_h + L.px(4)
        # bottom up: buttons, the note row with its reminder, the message
        bh = L.row_h + L.px(10)
        by = h - bh - L.px(8)
        first = "Next plan step" if self.plan_next is not None else "Play again"
        if self.replay_of is not None:
            first = "Replay again"
        labels = (first, "Main menu", "Quit")
        need = max(self.text_width(t, kind="button") for t in labels) + L.px(32)
        bw = min(max(need, L.px(200)), (w - 2 * M - 2 * gap) // 3)
        x0 = w // 2 - (3 * bw + 2 * gap) // 2
        el["again"] = UIButton(pygame.Rect(x0, by, bw, bh), first, m, object_id="#primary")
        if self.options is None and self.plan_next is None:
            el["again"].disable()
        el["menu"] = UIButton(pygame.Rect(x0 + bw + gap, by, bw, bh), "Main menu", m)
        el["quit"] = UIButton(
            pygame.Rect(x0 + 2 * (bw + gap), by, bw, bh), "Quit", m, object_id="#danger"
        )
        # the therapist's note of this session, kept in the store on Enter or "Save note"
        ny = by - L.row_h - gap
        note_ok = self.summary.get("session_id") is not None and bool(self.summary.get("subject"))
        sw = self.text_width("Save note", kind="button") + L.px(32)
        el["note"] = UITextEntryLine(
            pygame.Rect(M, ny, w - 2 * M - sw - gap, L.row_h),
            m,
            placeholder_text=f"Therapist note ({NOTE_REMINDER.lower()})",
        )
        if self.note:
            el["note"].set_text(self.note)
        el["save_note"] = UIButton(pygame.Rect(w - M - sw, ny, sw, L.row_h), "Save note", m)
        if not note_ok:
            el["note"].disable()
            el["save_note"].disable()
        reminder = NOTE_HINT if self.text_width(NOTE_HINT, "#hint") <= w - 2 * M else (
            NOTE_HINT_SHORT
        )
        hint_h = self.line_height("#hint") + L.px(4)
        el["note_reminder"] = UILabel(
            pygame.Rect(M, ny - hint_h, w - 2 * M, hint_h), reminder, m, object_id="#hint"
        )
        lines = 2 if warn else 1
        msg_h = lines * self.line_height() + L.px(6)
        msg_y = ny - hint_h - msg_h - L.px(2)
        el["message"] = MessageArea(
            pygame.Rect(M, msg_y, w - 2 * M, msg_h),
            m,
            text=warn or self.history_error or self.no_data() or "",
            error=bool(warn or self.history_error),
        )
        body = pygame.Rect(M, top, w - 2 * M, msg_y - L.px(4) - top)
        wide = body.width >= L.px(900)  # rows and chart side by side
        left_w = body.width * 9 // 20 if wide else body.width
        big, small = L.px(26), L.px(18)
        if wide:
            rows_h = body.height
        else:  # the rows first; the chart gets what is left if that is enough to read
            need_h = rows_height(self.rows, left_w, self.app.font, small)
            rows_h = need_h if body.height - need_h >= L.px(160) else body.height
        self.rows_rect = pygame.Rect(body.x, body.y, left_w, rows_h)
        self.render_rows(big, small)
        if wide:
            right = pygame.Rect(
                body.x + left_w + L.px(20), body.y, body.width - left_w - L.px(20), body.height
            )
        else:
            right = pygame.Rect(body.x, self.rows_rect.bottom + gap, body.width,
                                body.bottom - self.rows_rect.bottom - gap)  # fmt: skip
        self.chart = self.chart_rect = None
        self.comparison_surface = self.comparison_rect = None
        if right.height < L.px(150):
            return  # a small window: the numbers matter more than the chart
        font = self.app.font(L.px(20))
        if self.comparison and right.height > L.px(240):
            table_h = min(right.height // 2, font.get_linesize() * len(self.comparison) + gap)
            self.render_comparison(
                pygame.Rect(right.left, right.bottom - table_h, right.width, table_h)
            )
            right.height -= table_h + L.px(12)
        self.render_chart(right)

    def render_rows(self, largest: int, smallest: int) -> None:
        surf = new_surface(self.rows_rect.size, SRCALPHA)
        draw_rows(surf, surf.get_rect(), self.rows, self.app.font, self.palette,
                  largest=largest, smallest=smallest)  # fmt: skip
        self.rows_surface = surf

    def render_comparison(self, rect: Any) -> None:
        """Draw the game's comparison table once into a cached surface (one row per line
        of the font's pitch: rows never overlap)."""
        self.comparison_rect = rect
        surf = new_surface(rect.size, SRCALPHA)
        draw_table(surf, surf.get_rect(), self.comparison, self.app.font(self.layout.px(20)),
                   self.palette)  # fmt: skip
        self.comparison_surface = surf

    def render_chart(self, rect: Any) -> None:
        """Draw the history chart once into a cached surface."""
        self.chart_rect = rect
        surf = new_surface(rect.size, SRCALPHA)
        L = self.layout
        font = self.app.font(L.px(20) if rect.height > L.px(240) else L.px(17))
        if self._game_figure(surf, font):  # the game's own figure (ring-wire: Figs. 3 and 5)
            self.chart = surf
            return
        subject = self.summary.get("subject")
        game = self.spec.title if self.spec is not None else self.summary.get("game", "")
        measure, lines = self._chart() if subject else ("Score", {})
        title = f"{measure} of {subject} in {game}" if subject else "No subject: no history"
        draw_series_chart(
            surf,
            surf.get_rect(),
            lines,
            font,
            current_id=self.summary.get("session_id"),
            title=title,
            palette=self.palette,
            empty_text="Not recorded: no history to chart",
        )
        self.chart = surf

    def _game_figure(self, surf: Any, font: Any) -> bool:
        """A game's view may draw its own results figure: ``draw_results(surface, rect,
        summary, sessions, font) -> bool`` (False: the score chart instead), in the
        user's palette."""

        spec = self.spec
        try:
            view = spec.make_view(spec.default_config()) if spec else None
            draw = getattr(view, "draw_results", None)
            if view is not None:
                apply_palette(view, self.palette)
            sessions = [r for r in self.sessions if r.get("status") == "complete"]
            return bool(draw and draw(surf, surf.get_rect(), self.summary, sessions, font))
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


