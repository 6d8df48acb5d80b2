"""Today's plan of a subject (menu "Plan"): the steps of the day, run one after another.

The scene lists the active plan's steps of the current plan day with their
status (``game/programs/plans.py``), starts the next step that is not done (an
interrupted one again), and after each step's results counts the step's rest
down before it starts the next one by itself; Esc or "Back" leaves the plan.
Without a plan it offers the shipped plans to assign. Under the list, the
plan a week per row (:func:`game.programs.plans.week_view`): each plan day
with its date, whether it was done on its date, late or missed, and a mark
per step. **Edit plan** opens the plan editor.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any  # Any: pygame events, pygame_gui widgets

from game.programs.plans import (
    PlanError,
    load_plan,
    progress,
    shipped_plans,
    step_options,
    week_view,
)
from game.programs.presets import as_overrides, subject_values
from game.runtime.build import SessionStartError, build_session
from game.store import StoreError
from game.ui.choice import MenuChoice, PlanReturn
from game.ui.format import format_clock
from game.ui.scenes import GuiScene, MessageArea, escape_html
from levels.view import STANDARD

if TYPE_CHECKING:
    from game.programs.plans import PlanProgress



class PlanScene(GuiScene):
    """Args:
    subject: the pseudonymous subject ID.
    rest_s: a rest to count down before the next step starts (s; 0: none).
    choice: the menu choice to return to (its player and device are used).
    """

    name = "plan"

    def __init__(
        self, subject: str, *, rest_s: float = 0.0, choice: MenuChoice | None = None
    ) -> None:
        super().__init__()
        self.subject = subject
        self.rest_left = max(0.0, float(rest_s))
        self.choice = choice
        self.state: PlanProgress | None = None
        self.error: str | None = None
        #: where the week view is drawn (set by build)
        self.week_rect: Any = None

    def enter(self) -> None:
        self.load()
        super().enter()

    def load(self) -> None:

        try:
            self.state = progress(self.app.store, self.subject)
            self.error = None
        except (PlanError, Exception) as exc:  # a damaged plan row must not close the menu
            self.state, self.error = None, f"Plan unavailable: {exc}"

    def lines(self) -> list[str]:
        """What the screen lists: the plan, today's steps with status, adherence."""
        s = self.state
        if s is None:
            return ["No plan yet: choose one of the shipped plans and assign it."]
        a = s.adherence()
        out = [s.plan.title]
        today = s.today()
        if not today:
            out.append("The plan is finished.")
        else:
            day = today[0].step.day
            when = s.scheduled_date(day)
            out.append(
                f"Today: plan day {day} of {s.plan.days}" + (f" (scheduled {when})" if when else "")
            )  # noqa: E501
            for st in today:
                rest = f", rest {format_clock(st.step.rest_s)}" if st.step.rest_s else ""
                dur = f", {format_clock(st.step.duration_s)}" if st.step.duration_s else ""
                out.append(f"  {st.index + 1}. {st.step.title()}{dur}{rest}: {st.status}")
        out.append(
            f"{a['steps_done']} of {a['steps']} steps done, {a['days_done']} of {a['days']} days"
        )  # noqa: E501
        return out

    def build(self) -> None:
        import pygame
        from pygame_gui.elements import UIButton, UIDropDownMenu, UILabel, UITextBox

        m = self.manager
        L = self.layout
        w, h = L.size
        gap, row_h = L.gap, L.row_h
        el: dict[str, Any] = {}
        self.el = el
        title = f"Plan · {self.subject}"
        x0 = L.margin
        title_oid = "#title" if self.text_width(title, "#title") <= w - 2 * x0 else "#heading"
        title_h = self.line_height(title_oid) + L.px(8)
        el["title"] = UILabel(pygame.Rect(x0, L.px(4), w - 2 * x0, title_h), title, m,
                              object_id=title_oid)  # fmt: skip
        bh = row_h + L.px(10)
        by = h - bh - L.px(8)
        msg_h = self.line_height() + L.px(12)
        y0 = L.px(4) + title_h + gap
        names: list[str | tuple[str, str]] = [*(shipped_plans() or ["(none)"])]
        assign_text = "Assign this plan"
        assign_w = min(self.text_width(assign_text, kind="button") + L.px(32), (w - 2 * x0) // 2)
        widest = max(self.text_width(str(n), kind="drop_down_menu") for n in names)
        drop_w = min(max(widest + L.px(56), L.px(300)), w - 2 * x0 - assign_w - gap)
        el["plans"] = UIDropDownMenu(names, names[0], pygame.Rect(x0, y0, drop_w, row_h), m)
        el["assign"] = UIButton(pygame.Rect(x0 + drop_w + gap, y0, assign_w, row_h),
                                assign_text, m)  # fmt: skip
        top = y0 + row_h + gap
        body = pygame.Rect(x0, top, w - 2 * x0, by - msg_h - 2 * gap - top)
        html = "<br>".join(escape_html(line) for line in self.lines())
        weeks = self.week_rows()
        self.week_rect = None
        if weeks:  # today's steps above, the plan by weeks below, where both fit whole
            text_h = self.text_box_height(html, body.width) + 4
            line = self.app.font(max(12, self.layout.px(18))).get_linesize()
            week_h = body.height - text_h - 6
            if week_h >= len(weeks) * (3 * line + 8):
                self.week_rect = pygame.Rect(body.x, body.y + text_h + 6, body.width, week_h)
                body = pygame.Rect(body.x, body.y, body.width, text_h)
        el["steps"] = UITextBox(html, body, m)
        el["message"] = MessageArea(
            pygame.Rect(x0, by - msg_h - gap, w - 2 * x0, msg_h), m,
            text=self.error or self.message, error=bool(self.error) or self.message_is_error,
        )  # fmt: skip
        labels = (self._start_text(), "Edit plan", "Back (Esc)")
        need = max(self.text_width(t, kind="button") for t in labels) + L.px(32)
        bw = min(max(need, L.px(260)), (w - 2 * x0 - 2 * gap) // 3)
        el["start"] = UIButton(pygame.Rect(x0, by, bw, bh), labels[0], m,
                               object_id="#primary")  # fmt: skip
        if self.state is None or self.state.finished:
            el["start"].disable()
        el["edit"] = UIButton(pygame.Rect((w - bw) // 2, by, bw, bh), labels[1], m)
        el["back"] = UIButton(pygame.Rect(w - x0 - bw, by, bw, bh), labels[2], m)

    def resume(self) -> None:
        self.load()  # back from the plan editor: the plan may have changed
        if self.manager is not None:
            self.rebuild()

    def week_rows(self) -> list[list[tuple[str, str, str, str]]]:
        """The plan by weeks for the view: per day (head, date, adherence, step marks)."""

        if self.state is None:
            return []
        rows = []
        for week in week_view(self.state):
            rows.append([
                (f"Day {d.day}", d.scheduled.strftime("%a %d %b") if d.scheduled else "",
                 d.adherence(), _steps_done(d.steps))
                for d in week.days
            ])  # fmt: skip
        return rows

    def draw_content(self, surface: Any, alpha: float) -> None:
        """The week view: one row per plan week, one cell per plan day."""
        import pygame

        rect, rows = self.week_rect, self.week_rows()
        if rect is None or not rows:
            return
        pal = STANDARD
        colour = {"done": pal.good, "done late": pal.coin, "missed": pal.warn,
                  "today": pal.highlight, "upcoming": pal.dim, "rest": pal.grid}  # fmt: skip
        L = self.layout
        px = max(12, L.px(18))
        font = self.app.font(px)
        line = font.get_linesize()
        row_h = min(rect.height // len(rows), 5 * line + L.px(10))
        cell_w = rect.width // 7
        if row_h < 3 * line or cell_w < 40:
            return  # too small to read: the list above says it
        for r, week in enumerate(rows):
            for c, (head, date, state, marks) in enumerate(week):
                cell = pygame.Rect(rect.x + c * cell_w, rect.y + r * row_h, cell_w - 4, row_h - 4)
                pygame.draw.rect(surface, pal.panel, cell, border_radius=4)
                pygame.draw.rect(surface, colour.get(state, pal.dim), cell, 2, border_radius=4)
                y = cell.y + 3
                room = cell.width - 6
                # "Tue 22 Dec", else "22 Dec", else "22": a date is never cut off
                while date and font.size(date)[0] > room and " " in date:
                    date = date.split(" ", 1)[1] if date[0].isalpha() else date.split(" ")[0]
                texts = [(head, pal.text), (date, pal.dim)] if date else [(head, pal.text)]
                texts += [(state, colour.get(state, pal.dim)), (marks, pal.text)]
                for text, col in texts:
                    if y + line > cell.bottom:
                        break
                    img = font.render(text, True, col)
                    if img.get_width() > cell.width - 6:
                        img = img.subsurface((0, 0, cell.width - 6, img.get_height()))
                    surface.blit(img, (cell.x + 4, y))
                    y += line

    def _start_text(self) -> str:
        return (
            f"Start now (rest {format_clock(self.rest_left)})"
            if self.rest_left > 0
            else "Start next step"
        )  # noqa: E501

    def update(self, frame_dt: float) -> None:
        super().update(frame_dt)
        if self.rest_left > 0:
            before = int(self.rest_left)
            self.rest_left = max(0.0, self.rest_left - frame_dt)
            if self.rest_left == 0:
                self.start_next()
            elif int(self.rest_left) != before and "start" in self.el:
                self.el["start"].set_text(self._start_text())

    def on_event(self, event: Any) -> None:
        import pygame
        import pygame_gui

        if event.type == pygame.KEYDOWN and event.key == pygame.K_ESCAPE:
            self.back()
        elif event.type == pygame_gui.UI_BUTTON_PRESSED:
            if event.ui_element is self.el.get("start"):
                self.start_next()
            elif event.ui_element is self.el.get("assign"):
                self.assign(self.el["plans"].selected_option[0]
                            if isinstance(self.el["plans"].selected_option, tuple)
                            else self.el["plans"].selected_option)  # fmt: skip
            elif event.ui_element is self.el.get("edit"):
                self.app.nav.plan_editor(self.subject, choice=self.choice)
            elif event.ui_element is self.el.get("back"):
                self.back()

    def back(self) -> None:
        self.rest_left = 0.0
        if len(self.stack) > 1:
            self.stack.pop()
        else:
            self.app.nav.main_menu(self.choice)

    def assign(self, name: str) -> bool:

        try:
            plan = load_plan(name)
            self.app.store.assign_plan(self.subject, plan.name, plan.to_dict())
        except (PlanError, OSError, ValueError) as exc:
            self.say(f"Not assigned: {exc}", error=True)
            return False
        self.load()
        self.message, self.message_is_error = f"Assigned {plan.title}.", False
        self.rebuild()
        return True

    def start_next(self) -> bool:
        """Start the next step not done; its results lead back here for the next one."""

        self.rest_left = 0.0
        self.load()
        state = self.state
        nxt = None if state is None else state.next_step()
        if state is None or nxt is None:
            self.say("Nothing to start: the plan is finished.", error=True)
            return False
        choice = self.choice
        player = "virtual" if choice is not None and choice.player == "virtual" else None
        try:
            from levels.base import get

            preset = as_overrides(subject_values(self.app.store, self.subject, get(nxt.step.game)))
            options = step_options(nxt.step, self.subject, db=self.app.db_path, player=player,
                                   base_overrides=preset)  # fmt: skip
            session = build_session(options, clock=self.app.clock)
            assert session.session_id is not None  # step options record the session
            self.app.store.start_plan_step(state.assignment_id, nxt.index, session.session_id)
            self.app.start_session(
                options,
                session=session,
                choice=choice,
                plan_next=PlanReturn(self.subject, nxt.step.rest_s, choice),
            )
        except (SessionStartError, KeyError, ValueError, OSError, StoreError) as exc:
            msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
            self.say(f"Cannot start step {nxt.index + 1}: {msg}", error=True)
            return False
        return True


def _steps_done(steps: tuple[Any, ...]) -> str:
    """``2 of 3 steps done`` (plus those interrupted); "" for a rest day."""
    if not steps:
        return ""
    done = sum(s.status == "done" for s in steps)
    broken = sum(s.status == "interrupted" for s in steps)
    text = f"{done} of {len(steps)} done"
    return text + (f", {broken} interrupted" if broken else "")
