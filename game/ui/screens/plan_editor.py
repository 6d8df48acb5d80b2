"""The plan editor: a subject's plan of games, conditions, durations, rests and days.

Reached from the plan screen (**Edit plan**). It starts from the subject's
current plan, a shipped plan or an empty one; a list shows the steps and
the fields below it edit the selected step (plan day, game, protocol, label,
settings as ``name=value`` pairs, duration in minutes, rest in seconds).
Every change is checked against the whole plan (``plan_from_dict``: games,
protocols, parameter ranges, days never going back): a refused change says
why and the step keeps its old values. **Save and assign** gives the plan to
the subject (``game.programs.plans.save_plan``): the leading steps it keeps
unchanged keep what was done of them.
"""

from __future__ import annotations

import math
from typing import Any  # Any: pygame events, pygame_gui widgets, plan values (TOML/JSON)

from game.programs.plans import PlanError, load_plan, plan_from_dict, save_plan, shipped_plans
from game.store import StoreError
from game.ui.choice import MenuChoice
from game.ui.format import format_clock
from game.ui.scenes import GuiScene, MessageArea

EMPTY = "(empty plan)"
CURRENT = "(current plan)"
FIELDS = ("day", "label", "settings", "duration", "rest")


def step_text(i: int, step: dict[str, Any]) -> str:
    """One line of the step list: ``3. Day 2 · tunnels training · 15 min · rest 2 min``."""

    extra = ", ".join(f"{k}={v}" for k, v in step.get("set", {}).items())
    what = step.get("label") or f"{step['game']} {step.get('protocol', 'training')}"
    if extra and not step.get("label"):
        what += f" ({extra})"
    parts = [f"{i + 1}. Day {step.get('day', 1)} · {what}"]
    if step.get("duration_s"):
        parts.append(format_clock(float(step["duration_s"])))
    if step.get("rest_s"):
        parts.append(f"rest {format_clock(float(step['rest_s']))}")
    return " · ".join(parts)


class PlanEditorScene(GuiScene):
    """Args:
    subject: the pseudonymous subject ID whose plan is edited.
    choice: the menu choice to go back with.
    """

    name = "plan editor"

    def __init__(self, subject: str, *, choice: MenuChoice | None = None) -> None:
        super().__init__()
        self.subject = subject
        self.choice = choice
        self.plan_name = f"{subject.lower()}-plan"
        self.title = f"Plan of {subject}"
        self.source = ""
        self.steps: list[dict[str, Any]] = []
        self.selected: int | None = None
        self.started_from = EMPTY

    # -- the plan being edited (plain data; also the test API) ---------------------------
    def enter(self) -> None:
        self.start_from(CURRENT if self.app.store.active_plan(self.subject) else EMPTY)
        super().enter()

    def start_from(self, name: str) -> bool:
        """Load the subject's current plan, a shipped plan by name, or an empty plan."""

        try:
            if name == CURRENT:
                current = self.app.store.active_plan(self.subject)
                data = dict(current["plan"]) if current is not None else {}
            elif name == EMPTY:
                data = {}
            else:
                data = load_plan(name).to_dict()
        except (PlanError, OSError, ValueError) as exc:
            self.say(f"Cannot load {name}: {exc}", error=True)
            return False
        self.started_from = name
        self.plan_name = str(data.get("name") or f"{self.subject.lower()}-plan")
        self.title = str(data.get("title") or f"Plan of {self.subject}")
        self.source = str(data.get("source") or "")
        self.steps = [dict(s) for s in data.get("step", [])]
        self.selected = 0 if self.steps else None
        if self.manager is not None:
            self.message = "" if name == EMPTY else f"Loaded {name}."
            self.rebuild()
        return True

    def plan_data(self, steps: list[dict[str, Any]] | None = None) -> dict[str, Any]:
        return {"name": self.plan_name, "title": self.title, "source": self.source,
                "step": self.steps if steps is None else steps}  # fmt: skip

    def check(self, steps: list[dict[str, Any]]) -> str | None:
        """The problem with the plan these steps make, None when it is valid."""

        if not steps:
            return None  # an empty plan is being started; saving it is refused
        try:
            plan_from_dict(self.plan_data(steps), "the plan")
        except PlanError as exc:
            return str(exc)
        return None

    def _commit(self, steps: list[dict[str, Any]], done: str, selected: int | None) -> bool:
        problem = self.check(steps)
        if problem is not None:
            self.say(f"Refused: {problem}. The plan stays as it was.", error=True)
            return False
        self.steps, self.selected = steps, selected
        self.message, self.message_is_error = done, False
        self.rebuild()
        return True

    def add_step(self) -> bool:
        """A new step after the selected one: a copy of it, or a first tunnels step."""
        from levels.base import registered

        i = len(self.steps) if self.selected is None else self.selected + 1
        if self.steps:
            base = dict(self.steps[i - 1])
            base.pop("label", None)
        else:
            game = (self.choice.game if self.choice is not None else None) or next(
                iter(registered()), "tunnels"
            )
            base = {"day": 1, "game": game, "protocol": "training", "set": {}, "rest_s": 0.0}
        steps = [*self.steps[:i], base, *self.steps[i:]]
        return self._commit(steps, f"Step {i + 1} added.", i)

    def remove_step(self) -> bool:
        if self.selected is None:
            self.say("Select a step to remove.", error=True)
            return False
        i = self.selected
        steps = [s for k, s in enumerate(self.steps) if k != i]
        after = min(i, len(steps) - 1) if steps else None
        return self._commit(steps, f"Step {i + 1} removed.", after)

    def move(self, delta: int) -> bool:
        """Move the selected step up (-1) or down (+1): days never go back."""
        i = self.selected
        if i is None or not 0 <= i + delta < len(self.steps):
            return False
        steps = list(self.steps)
        steps[i], steps[i + delta] = steps[i + delta], steps[i]
        return self._commit(steps, f"Step moved to {i + delta + 1}.", i + delta)

    def select(self, i: int) -> None:
        self.selected = i if 0 <= i < len(self.steps) else None
        self.rebuild()

    def edit(self, **fields: str) -> bool:
        """Change the selected step from field texts: ``day``, ``game``, ``protocol``,
        ``label``, ``settings`` (``name=value, ...``), ``duration`` (minutes, empty: the
        protocol's own end), ``rest`` (seconds). Checked against the whole plan."""
        if self.selected is None:
            self.say("Select a step (or add one) first.", error=True)
            return False
        step = dict(self.steps[self.selected])
        try:
            if "day" in fields:
                step["day"] = int(fields["day"].strip())
            for key in ("game", "protocol", "label"):
                if key in fields:
                    step[key] = fields[key].strip()
            if "game" in fields and "protocol" not in fields:
                step["protocol"] = "training"
            if "settings" in fields:
                step["set"] = _typed(str(step["game"]), _pairs(fields["settings"]))
            if "duration" in fields:
                text = fields["duration"].strip()
                if text:
                    minutes = float(text)
                    if not math.isfinite(minutes):
                        raise ValueError("the duration must be a number of minutes")
                    step["duration_s"] = minutes * 60.0
                else:
                    step.pop("duration_s", None)
            if "rest" in fields:
                step["rest_s"] = float(fields["rest"].strip() or 0)
        except ValueError as exc:
            self.say(f"Refused: {exc}. The step stays as it was.", error=True)
            return False
        steps = list(self.steps)
        steps[self.selected] = step
        return self._commit(steps, f"Step {self.selected + 1} changed (not saved yet).",
                            self.selected)  # fmt: skip

    def save(self) -> bool:
        """Check the whole plan and give it to the subject."""

        if not self.steps:
            self.say("Not saved: a plan needs at least one step.", error=True)
            return False
        try:
            plan = plan_from_dict(self.plan_data(), "the plan")
            _, carried = save_plan(self.app.store, self.subject, plan)
        except (PlanError, StoreError, OSError, ValueError) as exc:
            self.say(f"Not saved: {exc}", error=True)
            return False
        kept = f"; the first {carried} step(s) keep what was done" if carried else ""
        self.say(f"Saved and assigned to {self.subject}{kept}.")
        return True

    # -- layout ---------------------------------------------------------------------
    def build(self) -> None:
        import pygame
        from pygame_gui.elements import (
            UIButton,
            UIDropDownMenu,
            UILabel,
            UISelectionList,
            UITextEntryLine,
        )

        from levels.base import registered

        m = self.manager
        L = self.layout
        w, h = L.size
        x0, cw = L.column(1100)
        gap, row_h = L.gap, L.row_h
        el: dict[str, Any] = {}
        self.el = el
        title_h = self.line_height("#heading") + L.px(6)
        y = L.px(8)
        el["title"] = UILabel(pygame.Rect(x0, y, cw, title_h), f"Plan editor · {self.subject}",
                              m, object_id="#heading")  # fmt: skip
        y += title_h + gap
        starts: list[str | tuple[str, str]] = [CURRENT, *shipped_plans(), EMPTY]
        label_w = max(self.text_width(t) for t in ("Start from", "Plan name", "Title")) + L.px(12)
        half = (cw - gap) // 2
        el["start_label"] = UILabel(pygame.Rect(x0, y, label_w, row_h), "Start from", m)
        dd_w = half - label_w - gap - L.px(110)
        el["start_from"] = UIDropDownMenu(
            starts, self.started_from if self.started_from in starts else EMPTY,
            pygame.Rect(x0 + label_w, y, dd_w, row_h), m, expansion_height_limit=L.px(240),
        )  # fmt: skip
        load_rect = pygame.Rect(x0 + label_w + dd_w + gap, y, L.px(110), row_h)
        el["load"] = UIButton(load_rect, "Load", m)
        el["title_label"] = UILabel(pygame.Rect(x0 + half + gap, y, label_w, row_h), "Title", m)
        el["plan_title"] = UITextEntryLine(
            pygame.Rect(x0 + half + gap + label_w, y, half - label_w, row_h), m
        )
        el["plan_title"].set_text(self.title)
        y += row_h + gap
        btn_h = row_h + L.px(8)
        by = h - btn_h - L.px(10)
        msg_h = 2 * self.line_height() + L.px(8)
        y_msg = by - msg_h - L.px(4)
        # the fields of the selected step, above the message
        hint_h = self.line_height("#hint") + L.px(4)
        fields_h = hint_h + 3 * (row_h + gap) + btn_h
        list_h = max(L.px(80), y_msg - gap - fields_h - y)
        items: list[str | tuple[str, str]] = [step_text(i, s) for i, s in enumerate(self.steps)]
        items = items or ["(no steps yet: Add step)"]
        el["steps"] = UISelectionList(pygame.Rect(x0, y, cw, list_h), items, m)
        y += list_h + gap
        step = self.steps[self.selected] if self.selected is not None and self.steps else None
        editing = (
            f"Step {self.selected + 1} of {len(self.steps)}"
            if step is not None and self.selected is not None
            else "No step selected: Add step"
        )
        el["editing"] = UILabel(pygame.Rect(x0, y, cw, hint_h), editing, m, object_id="#hint")
        y += hint_h
        known = registered(include_test_only=True)  # as the plan check (a test level too)
        games: list[str | tuple[str, str]] = list(known)
        third = (cw - 2 * gap) // 3

        def labelled(key: str, text: str, x: int, yy: int, width: int, hint: str = "") -> Any:
            lw = self.text_width(text) + L.px(10)
            UILabel(pygame.Rect(x, yy, lw, row_h), text, m)
            entry = UITextEntryLine(pygame.Rect(x + lw, yy, width - lw, row_h), m,
                                    placeholder_text=hint or None)  # fmt: skip
            el[key] = entry
            return entry

        game = str(step["game"]) if step is not None else (str(games[0]) if games else "")
        protocols: list[str | tuple[str, str]] = (
            list(known[game].protocols) if game in known else ["training"]
        )
        el["game"] = UIDropDownMenu(
            games or ["(none)"], game if game in games else (games or ["(none)"])[0],
            pygame.Rect(x0, y, third, row_h), m, expansion_height_limit=L.px(200),
        )  # fmt: skip
        protocol = str(step.get("protocol", "training")) if step is not None else str(protocols[0])
        el["protocol"] = UIDropDownMenu(
            protocols, protocol if protocol in protocols else protocols[0],
            pygame.Rect(x0 + third + gap, y, third, row_h), m,
        )  # fmt: skip
        labelled("day", "Day", x0 + 2 * (third + gap), y, third)
        y += row_h + gap
        labelled("label", "Label", x0, y, third * 2 + gap)
        labelled("duration", "Minutes", x0 + 2 * (third + gap), y, third, "to the end")
        y += row_h + gap
        labelled("settings", "Settings", x0, y, third * 2 + gap, "name=value, name=value")
        labelled("rest", "Rest (s)", x0 + 2 * (third + gap), y, third)
        if step is not None:
            el["day"].set_text(str(step.get("day", 1)))
            el["label"].set_text(str(step.get("label", "")))
            el["settings"].set_text(", ".join(f"{k}={v}" for k, v in step.get("set", {}).items()))
            dur = step.get("duration_s")
            el["duration"].set_text("" if dur is None else f"{float(dur) / 60:g}")
            el["rest"].set_text(f"{float(step.get('rest_s', 0)):g}")
        else:
            for key in ("game", "protocol", "day", "label", "settings", "duration", "rest"):
                el[key].disable()
        y += row_h + gap
        names = [("apply", "Apply to step"), ("add", "Add step"), ("remove", "Remove"),
                 ("up", "Up"), ("down", "Down")]  # fmt: skip
        bw = (cw - (len(names) - 1) * gap) // len(names)
        for i, (key, text) in enumerate(names):
            el[key] = UIButton(pygame.Rect(x0 + i * (bw + gap), y, bw, btn_h), text, m)
        if step is None:
            for key in ("apply", "remove", "up", "down"):
                el[key].disable()
        el["message"] = MessageArea(pygame.Rect(x0, y_msg, cw, msg_h), m, text=self.message,
                                    error=self.message_is_error)  # fmt: skip
        bw = (cw - 2 * gap) // 3
        el["save"] = UIButton(pygame.Rect(x0, by, bw, btn_h), "Save and assign", m,
                              object_id="#primary")  # fmt: skip
        el["back"] = UIButton(pygame.Rect(x0 + cw - bw, by, bw, btn_h), "Back (Esc)", m)

    # -- events --------------------------------------------------------------------
    def field_texts(self) -> dict[str, str]:
        el = self.el
        return {
            "game": _selected(el["game"]),
            "protocol": _selected(el["protocol"]),
            **{k: el[k].get_text() for k in FIELDS},
        }

    def on_event(self, event: Any) -> None:
        import pygame
        import pygame_gui

        el = self.el
        if event.type == pygame.KEYDOWN and event.key == pygame.K_ESCAPE:
            if not self.text_focused():
                self.stack.pop()
        elif event.type == pygame_gui.UI_SELECTION_LIST_NEW_SELECTION:
            if event.ui_element is el.get("steps"):
                items = [step_text(i, s) for i, s in enumerate(self.steps)]
                if event.text in items:
                    self.select(items.index(event.text))
        elif event.type == pygame_gui.UI_DROP_DOWN_MENU_CHANGED:
            if event.ui_element is el.get("game") and self.selected is not None:
                self.edit(game=_selected(el["game"]))
        elif event.type == pygame_gui.UI_TEXT_ENTRY_FINISHED:
            if event.ui_element is el.get("plan_title"):
                self.title = event.text.strip() or self.title
            elif any(event.ui_element is el.get(k) for k in FIELDS):
                self.edit(**self.field_texts())
        elif event.type == pygame_gui.UI_BUTTON_PRESSED:
            actions = {
                "load": lambda: self.start_from(_selected(el["start_from"])),
                "apply": lambda: self.edit(**self.field_texts()),
                "add": self.add_step,
                "remove": self.remove_step,
                "up": lambda: self.move(-1),
                "down": lambda: self.move(1),
                "save": self._save_from_fields,
                "back": self.stack.pop,
            }
            for key, action in actions.items():
                if event.ui_element is el.get(key):
                    action()
                    return

    def _save_from_fields(self) -> bool:
        self.title = self.el["plan_title"].get_text().strip() or self.title
        return self.save()


def _selected(dropdown: Any) -> str:
    opt = dropdown.selected_option
    return str(opt[1] if isinstance(opt, tuple) else opt)


def _typed(game: str, values: dict[str, str]) -> dict[str, Any]:
    """Settings typed by the game's parameter table (``10`` an int, ``true`` a bool), so that
    an unchanged step compares equal to its stored self; unknown names stay text (the plan
    check names them)."""
    from levels.base import registered
    from levels.params import ParameterError

    spec = registered(include_test_only=True).get(game)
    rows = spec.parameters() if spec is not None else {}
    out: dict[str, Any] = {}
    for name, text in values.items():
        row = rows.get(name)
        try:
            out[name] = row.parse(text) if row is not None else text
        except ParameterError:
            out[name] = text
    return out


def _pairs(text: str) -> dict[str, str]:
    """``a=1, b=x`` -> {"a": "1", "b": "x"}; ValueError names a pair without ``=``."""
    out: dict[str, str] = {}
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        name, eq, value = part.partition("=")
        if not eq or not name.strip():
            raise ValueError(f"settings are name=value pairs, not {part!r}")
        out[name.strip()] = value.strip()
    return out
