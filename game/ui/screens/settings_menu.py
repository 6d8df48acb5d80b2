"""Settings menu: edit one game's parameters from its parameter table.

Every row of ``levels.params.table`` is shown with its value, range, unit and
help. A value is checked when it is entered (Enter or Save): a bad value is
refused with a message naming the parameter and its range and the field goes
back to the old value. Save validates all changes together (nothing is partly
applied, the game's own cross-checks included) and writes them through
:class:`game.runtime.settings.UserSettings`; a settings file that could not be read
is never overwritten.
"""

from __future__ import annotations

from typing import Any  # Any: pygame rects and events, pygame_gui widgets, parameter values

from game.programs.presets import save_subject_preset
from game.runtime.settings import SettingsError
from game.store import StoreError
from game.ui.format import short_title, show_value
from game.ui.layout import SCALE_CHOICES
from game.ui.scenes import GuiScene, MessageArea, escape_html
from levels.base import LevelSpec
from levels.params import Parameter


def param_label(name: str, row: Parameter) -> str:
    """Words for a parameter, from its help text: ``training_s`` ("training protocol
    length (runs repeat)") -> ``Training protocol length``; the identifier itself is
    shown beside the range, for ``--set NAME=VALUE``."""
    text = (row.help or "").strip()
    head, sep, rest = text.partition(":")
    if sep and len(head) <= 12 and rest.strip():
        text = rest.strip()  # "λ: weight of ...", "view: tunnel scroll speed ..."
    for stop in (" (", ";", " = ", ", empty", ": "):
        text = text.split(stop)[0]
    text = text.strip().rstrip(".")
    if not text:
        return name.replace("_", " ").capitalize()
    return text[0].upper() + text[1:]


def fit_label(text: str, fits: Any) -> str:
    """``text`` cut at a word boundary, with an ellipsis, until ``fits(text)``."""
    words = text.split()
    while len(words) > 1 and not fits(" ".join(words) + "…"):
        words.pop()
    return " ".join(words) + ("…" if len(words) < len(text.split()) else "")


class ChoiceField:
    """A drop-down for parameters with fixed choices (and booleans), used like a text entry."""

    def __init__(self, options: list[str], value: str, rect: Any, manager: Any, container: Any):
        self.options: list[str | tuple[str, str]] = list(options)
        self.rect = rect
        self.manager = manager
        self.container = container
        self.dropdown: Any = None
        self._make(value)

    def _make(self, value: str) -> None:
        from pygame_gui.elements import UIDropDownMenu

        if self.dropdown is not None:
            self.dropdown.kill()
        self.dropdown = UIDropDownMenu(
            self.options,
            value if value in self.options else self.options[0],
            self.rect,
            self.manager,
            self.container,
            expansion_height_limit=200,
        )

    def get_text(self) -> str:
        opt = self.dropdown.selected_option
        return opt[1] if isinstance(opt, tuple) else opt

    def set_text(self, text: str) -> None:
        if text != self.get_text() and text in self.options:
            self._make(text)  # pygame_gui has no "select": rebuild in place


class SettingsMenu(GuiScene):
    """Parameters of one game (a ``LevelSpec``), saved per user."""

    name = "settings"

    def __init__(self, spec: LevelSpec, subject: str | None = None) -> None:
        super().__init__()
        self.spec = spec
        #: with a subject, values are read from and saved to their preset (game/programs/presets.py)
        self.subject = subject
        self.rows = spec.parameters()
        self.values: dict[str, Any] = {}  # current (saved or default) value per parameter
        self.entries: dict[str, Any] = {}

    def enter(self) -> None:
        self._load_values()
        super().enter()

    def _load_values(self) -> None:

        settings = self.app.settings
        self.values = {n: r.default for n, r in self.rows.items()}
        if settings.error:
            self.message, self.message_is_error = settings.error, True
            return
        try:
            self.values.update(settings.game_values(self.spec))
            if self.subject is not None:
                from game.programs.presets import subject_values

                self.values.update(subject_values(self.app.store, self.subject, self.spec))
        except (SettingsError, ValueError) as exc:
            self.message, self.message_is_error = f"Saved values ignored: {exc}", True

    # -- layout ---------------------------------------------------------------
    def build(self) -> None:
        import pygame
        from pygame_gui.elements import (
            UIButton,
            UILabel,
            UIScrollingContainer,
            UITextBox,
            UITextEntryLine,
        )

        m = self.manager
        L = self.layout
        w, h = L.size
        x0, cw = L.column(1100)
        el: dict[str, Any] = {}
        self.el = el
        title = (
            f"Settings · {self.spec.title}"
            if self.subject is None
            else f"Preset of {self.subject} · {self.spec.title}"
        )
        title_oid = "#title" if self.text_width(title, "#title") <= cw else "#heading"
        title_h = self.line_height(title_oid) + L.px(8)
        y = L.px(10)
        el["title"] = UILabel(pygame.Rect(x0, y, cw, title_h), title, m, object_id=title_oid)
        y += title_h
        hint = (
            "Type a value and press Enter to check it; Save keeps the changes for this game. "
            "Parameters marked live can also be changed during a session (F2)."
        )
        if self.subject is not None:
            hint = (
                f"You are editing the preset of {self.subject}: Save keeps the changes for "
                f"{self.subject} only, as a new version of their preset (Presets in the menu "
                "lists every version). " + hint.split("; ", 1)[0] + "."
            )
        hint_h = self.text_box_height(hint, cw, "#hint")
        el["hint"] = UITextBox(hint, pygame.Rect(x0, y, cw, hint_h), m, object_id="#hint")
        y += hint_h + L.gap
        btn_h = L.row_h + L.px(12)
        by = h - btn_h - L.px(12)
        msg_h = self.line_height() * 2 + L.px(8)
        sh = by - msg_h - L.px(6) - y
        scroll = UIScrollingContainer(pygame.Rect(x0, y, cw, sh), m, allow_scroll_x=False)
        el["scroll"] = scroll
        self.entries = {}
        y = 0
        iw = cw - 24  # the scroll bar is 20 px wide
        line_h = self.line_height() + L.px(8)
        hint_line = self.line_height("#hint") + L.px(6)
        if not self.rows:
            UILabel(pygame.Rect(8, 0, iw, line_h), "This game has no parameters.", m, scroll)
            y = line_h + L.gap
        y = self._build_display(scroll, y, iw, line_h)
        titles = {
            n: param_label(n, r) + (" (live)" if r.live else "") for n, r in self.rows.items()
        }
        name_w = min(
            max((self.text_width(t) for t in titles.values()), default=0) + L.px(16), iw // 2
        )
        for name, row in self.rows.items():
            title = titles[name]
            if self.text_width(title) > name_w - L.px(8):
                title = fit_label(title, lambda t: self.text_width(t) <= name_w - L.px(8))
            UILabel(pygame.Rect(8, y, name_w, line_h), title, m, scroll)
            options = list(row.choices) or (["true", "false"] if row.type is bool else [])
            # a drop-down is as wide as its longest choice needs; a number field is narrow
            longest = max((self.text_width(o, kind="drop_down_menu") for o in options), default=0)
            fw = min(iw - name_w - 8, max(L.px(160), longest + L.px(48)))
            rect = pygame.Rect(8 + name_w, y, fw, L.row_h)
            if options:
                entry: Any = ChoiceField(options, show_value(self.values[name]), rect, m, scroll)
            else:
                entry = UITextEntryLine(rect, m, scroll)
                entry.set_text(show_value(self.values[name]))
            self.entries[name] = entry
            default = f"default {show_value(row.default)}"
            info = (
                f"{name} · {default}" if options else f"{name} · {row.describe_range()} · {default}"
            )
            info_x = 8 + name_w + fw + L.px(12)
            y_next = y + max(line_h, L.row_h)
            if info_x + self.text_width(info, "#hint") <= iw:
                rect = pygame.Rect(info_x, y, iw - info_x, line_h)
                UILabel(rect, info, m, scroll, object_id="#hint")
            else:  # no room beside the field: under it
                rect = pygame.Rect(24, y_next, iw - 24, hint_line)
                UILabel(rect, info, m, scroll, object_id="#hint")
                y_next += hint_line
            help_text = escape_html(row.help or " ")
            help_h = self.text_box_height(help_text, iw - 24, "#hint")
            UITextBox(
                help_text,
                pygame.Rect(24, y_next, iw - 24, help_h),
                m,
                container=scroll,
                object_id="#hint",
            )
            y = y_next + help_h + L.gap
        scroll.set_scrollable_area_dimensions((iw, max(y, 10)))
        el["message"] = MessageArea(
            pygame.Rect(x0, by - msg_h - L.px(4), cw, msg_h),
            m,
            text=self.message,
            error=self.message_is_error,
        )
        bw = min(L.px(200), (cw - 2 * L.px(20)) // 3)
        el["save"] = UIButton(pygame.Rect(x0, by, bw, btn_h), "Save", m, object_id="#primary")
        el["defaults"] = UIButton(
            pygame.Rect(x0 + bw + L.px(20), by, bw, btn_h),
            "Defaults",
            m,
            tool_tip_text="Put every field back to its default value",
        )
        el["back"] = UIButton(pygame.Rect(x0 + cw - bw, by, bw, btn_h), "Back (Esc)", m)

    def _build_display(self, scroll: Any, y: int, iw: int, line_h: int) -> int:
        """The display settings of this computer (text size, high contrast), applied at once."""
        import pygame
        from pygame_gui.elements import UILabel


        m = self.manager
        L = self.layout
        head_h = self.line_height("#heading") + L.px(6)
        UILabel(pygame.Rect(8, y, iw - 8, head_h), "Display (this computer)", m, scroll,
                object_id="#heading")  # fmt: skip
        y += head_h + L.px(4)
        label_w = max(self.text_width(t) for t in ("Text size", "High contrast")) + L.px(16)
        fw = min(iw - label_w - 16, L.px(220))
        now = self.app.ui_scale_setting
        size_name = min(SCALE_CHOICES, key=lambda c: abs(c[1] - now))[0]
        UILabel(pygame.Rect(8, y, label_w, line_h), "Text size", m, scroll)
        self.el["text_size"] = ChoiceField(
            [n for n, _ in SCALE_CHOICES], size_name,
            pygame.Rect(8 + label_w, y, fw, L.row_h), m, scroll,
        )  # fmt: skip
        y += max(line_h, L.row_h) + L.gap
        UILabel(pygame.Rect(8, y, label_w, line_h), "High contrast", m, scroll)
        contrast = "on" if self.palette.name == "high-contrast" else "off"
        self.el["high_contrast"] = ChoiceField(
            ["off", "on"], contrast, pygame.Rect(8 + label_w, y, fw, L.row_h), m, scroll
        )
        y += max(line_h, L.row_h) + L.gap
        UILabel(pygame.Rect(8, y, iw - 8, head_h), f"Parameters: {short_title(self.spec.title)}", m,
                scroll,
                object_id="#heading")  # fmt: skip
        return y + head_h + L.px(4)

    def set_display(self, key: str, value: str) -> bool:
        """Text size (a choice of :data:`game.ui.layout.SCALE_CHOICES`) or high contrast
        (``on``/``off``): saved in the settings file and applied to every screen at once."""

        settings = self.app.settings
        if key == "text_size":
            factor = dict(SCALE_CHOICES).get(value)
            if factor is None:
                return False
            self.app.set_ui_scale(factor)  # saves, lays every screen out again, says so
            return True
        settings.set("high_contrast", value == "on")
        try:
            settings.save()
            note = ""
        except (SettingsError, OSError) as exc:
            note = f" (not saved: {exc})"
        self.message = f"High contrast {value}{note}."
        self.app.relayout()  # every screen takes the new palette
        return True

    # -- events ------------------------------------------------------------------
    def on_event(self, event: Any) -> None:
        import pygame
        import pygame_gui

        if event.type == pygame_gui.UI_BUTTON_PRESSED:
            if event.ui_element is self.el.get("save"):
                self.save()
            elif event.ui_element is self.el.get("defaults"):
                self.defaults()
            elif event.ui_element is self.el.get("back"):
                self.back()
        elif event.type == pygame_gui.UI_TEXT_ENTRY_FINISHED:
            for name, entry in self.entries.items():
                if event.ui_element is entry:
                    self.check(name, event.text)
        elif event.type == pygame_gui.UI_DROP_DOWN_MENU_CHANGED:
            for key in ("text_size", "high_contrast"):
                field = self.el.get(key)
                if field is not None and event.ui_element is field.dropdown:
                    self.set_display(key, field.get_text())
                    return
            for name, entry in self.entries.items():
                if isinstance(entry, ChoiceField) and event.ui_element is entry.dropdown:
                    self.check(name, entry.get_text())
        elif event.type == pygame.KEYDOWN and event.key == pygame.K_ESCAPE:
            self.back()

    # -- actions (also the test API) ------------------------------------------------
    def set_field(self, name: str, text: str) -> None:
        self.entries[name].set_text(text)

    def check(self, name: str, text: str) -> bool:
        """Validate one field; a refused value goes back to the old one."""
        from levels.params import ParameterError

        row = self.rows[name]
        try:
            value = row.parse(text)
        except ParameterError as exc:
            self.entries[name].set_text(show_value(self.values[name]))
            self.say(f"Refused: {exc}. The old value stays.", error=True)
            return False
        self.say(f"{name} = {show_value(value)} (not saved yet)")
        return True

    def pending(self) -> dict[str, str]:
        """Fields whose text differs from the current value."""
        return {
            n: e.get_text().strip()
            for n, e in self.entries.items()
            if e.get_text().strip() != show_value(self.values[n])
        }

    def save(self) -> bool:
        """Validate every changed field together and write them; all or nothing."""
        from levels.params import ParameterError

        changes = self.pending()
        if not changes:
            self.say("Nothing changed.")
            return True
        if self.subject is not None:
            return self.save_preset(changes, self.subject)
        settings = self.app.settings
        before = {k: dict(v) for k, v in settings.games.items()}
        try:
            config = settings.set_game_values(self.spec, changes)
            settings.save()
        except ParameterError as exc:
            settings.games = before
            bad = next((n for n in changes if n in str(exc)), None)
            if bad is not None:
                self.entries[bad].set_text(show_value(self.values[bad]))
            self.say(f"Not saved: {exc}", error=True)
            return False
        except (SettingsError, OSError) as exc:
            settings.games = before
            self.say(f"Not saved: {exc}", error=True)
            return False
        for name in self.rows:
            self.values[name] = getattr(config, name)
            self.entries[name].set_text(show_value(self.values[name]))
        self.say(f"Saved {len(changes)} change(s) for {self.spec.title}.")
        return True

    def save_preset(self, changes: dict[str, str], subject: str) -> bool:
        """Save for the chosen ``subject``: the changes go into the subject's preset (a new
        version), all or nothing; the menu shows what happened."""
        from levels.params import ParameterError

        try:
            version = save_subject_preset(
                self.app.store, subject, self.spec, changes, source="settings menu"
            )
        except (ParameterError, SettingsError) as exc:
            bad = next((n for n in changes if n in str(exc)), None)
            if bad is not None:
                self.entries[bad].set_text(show_value(self.values[bad]))
            self.say(f"Not saved: {exc}", error=True)
            return False
        except (StoreError, OSError) as exc:
            self.say(f"Not saved: {exc}", error=True)
            return False
        self._load_values()  # the computer's values with the new preset over them
        for name in self.rows:
            self.entries[name].set_text(show_value(self.values[name]))
        self.say(
            f"Saved {len(changes)} change(s) for {self.subject} in {self.spec.title} "
            f"(preset version {version})."
        )
        return True

    def defaults(self) -> None:
        for name, row in self.rows.items():
            self.entries[name].set_text(show_value(row.default))
        self.say("Defaults filled in; press Save to keep them.")

    def back(self) -> None:
        if self.pending():
            self.say("Unsaved changes discarded.")
        self.stack.pop()
