"""A subject's presets: the values that differ from the game's defaults, and their history.

Reached from the main menu (**Presets**). A drop-down picks the game; the
screen shows the subject's current preset (each parameter with the preset's
value, the game's default and its unit) and every version before it, newest
first: its number, when (local time), who changed it (settings menu, CLI,
...) and what changed (old → new). **Edit preset** opens the settings menu
on this subject's preset, which says in its title whose preset it edits.
"""

from __future__ import annotations

from typing import Any  # Any: pygame events, pygame_gui widgets, parameter values

from game.programs.progress import format_local
from game.ui.format import show_value
from game.ui.scenes import GuiScene, MessageArea, escape_html


def history_lines(history: list[dict[str, Any]]) -> list[str]:
    """The versions of a preset, newest first: ``v3 · 2026-12-02 10:10 · settings menu ·
    amplitude 0.4 to 0.6`` (the UI font has no arrow)."""

    def text(v: Any) -> str:
        return "default" if v is None else show_value(v)

    out = []
    for h in reversed(history):
        changed = ", ".join(f"{k} {text(a)} to {text(b)}" for k, (a, b) in h["changed"].items())
        out.append(
            f"v{h['seq']} · {format_local(h['changed_at']) or h['changed_at']} · {h['source']} · "
            f"{changed or 'no change'}"
        )
    return out


class PresetsScene(GuiScene):
    """Args:
    subject: the pseudonymous subject ID.
    game: the game shown first (None: the first registered game).
    """

    name = "presets"

    def __init__(self, subject: str, game: str | None = None) -> None:
        super().__init__()
        self.subject = subject
        self.game = game
        self.history: list[dict[str, Any]] = []
        self.values: dict[str, Any] = {}

    def enter(self) -> None:
        from levels.base import registered

        games = registered()
        if self.game not in games:
            self.game = next(iter(games), None)
        self.load()
        super().enter()

    def resume(self) -> None:
        self.load()  # back from the settings menu: a new version may be there
        if self.manager is not None:
            self.rebuild()

    def load(self) -> None:
        """Read the preset and its history from the store."""
        if self.game is None:
            self.history, self.values = [], {}
            return
        try:
            self.history = self.app.store.preset_history(self.subject, self.game)
        except Exception as exc:  # a damaged row must not close the menu
            self.history = []
            self.message, self.message_is_error = f"Presets unavailable: {exc}", True
        self.values = dict(self.history[-1]["values"]) if self.history else {}

    def current_lines(self) -> list[str]:
        """Each preset value with the game's default and unit; or that the defaults apply."""
        from levels.base import get

        if self.game is None:
            return ["No game is installed."]
        if not self.values:
            return [f"{self.subject} has no preset in this game: the game's defaults apply."]
        rows = get(self.game).parameters()
        out = []
        for name, value in self.values.items():
            row = rows.get(name)
            unit = f" {row.unit}" if row is not None and row.unit else ""
            default = f" (default {show_value(row.default)}{unit})" if row is not None else ""
            out.append(f"{name} = {show_value(value)}{unit}{default}")
        return out

    def build(self) -> None:
        import pygame
        from pygame_gui.elements import UIButton, UIDropDownMenu, UILabel, UITextBox

        from levels.base import registered

        m = self.manager
        L = self.layout
        w, h = L.size
        x0, cw = L.column(1000)
        gap, row_h = L.gap, L.row_h
        el: dict[str, Any] = {}
        self.el = el
        title_h = self.line_height("#heading") + L.px(6)
        y = L.px(8)
        el["title"] = UILabel(pygame.Rect(x0, y, cw, title_h), f"Presets of {self.subject}", m,
                              object_id="#heading")  # fmt: skip
        y += title_h + gap
        games = registered()
        names: list[str | tuple[str, str]] = [(s.title, n) for n, s in games.items()]
        names = names or [("(none)", "")]
        current = next((n for n in names if n[1] == self.game), names[0])
        el["game"] = UIDropDownMenu(names, current, pygame.Rect(x0, y, min(cw, L.px(420)), row_h),
                                    m, expansion_height_limit=L.px(240))  # fmt: skip
        y += row_h + gap
        btn_h = row_h + L.px(8)
        by = h - btn_h - L.px(10)
        msg_h = 2 * self.line_height() + L.px(8)
        body_h = by - msg_h - L.px(8) - y
        cur_html = "Current preset:<br>" + "<br>".join(
            escape_html(line) for line in self.current_lines()
        )
        hist = history_lines(self.history) or ["No changes yet."]
        hist_html = f"History ({len(self.history)} version(s), newest first):<br>" + (
            "<br>".join(escape_html(line) for line in hist)
        )
        cur_h = min(body_h // 2, self.text_box_height(cur_html, cw) + L.px(4))
        el["current"] = UITextBox(cur_html, pygame.Rect(x0, y, cw, cur_h), m)
        el["history"] = UITextBox(
            hist_html, pygame.Rect(x0, y + cur_h + gap, cw, body_h - cur_h - gap), m
        )
        el["message"] = MessageArea(pygame.Rect(x0, by - msg_h - L.px(4), cw, msg_h), m,
                                    text=self.message, error=self.message_is_error)  # fmt: skip
        bw = (cw - gap) // 3
        el["edit"] = UIButton(pygame.Rect(x0, by, bw, btn_h), "Edit preset", m,
                              object_id="#primary")  # fmt: skip
        if self.game is None:
            el["edit"].disable()
        el["back"] = UIButton(pygame.Rect(x0 + cw - bw, by, bw, btn_h), "Back (Esc)", m)

    def choose_game(self, game: str) -> None:
        self.game = game
        self.load()
        self.rebuild()

    def edit(self) -> None:
        """The settings menu on this subject's preset of the chosen game."""
        from levels.base import get

        if self.game is not None:
            self.app.nav.settings(get(self.game), subject=self.subject)

    def on_event(self, event: Any) -> None:
        import pygame
        import pygame_gui

        el = self.el
        if event.type == pygame.KEYDOWN and event.key == pygame.K_ESCAPE:
            self.stack.pop()
        elif event.type == pygame_gui.UI_DROP_DOWN_MENU_CHANGED and event.ui_element is el.get(
            "game"
        ):
            opt = el["game"].selected_option
            self.choose_game(str(opt[1] if isinstance(opt, tuple) else opt))
        elif event.type == pygame_gui.UI_BUTTON_PRESSED:
            if event.ui_element is el.get("edit"):
                self.edit()
            elif event.ui_element is el.get("back"):
                self.stack.pop()
