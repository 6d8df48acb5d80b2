"""Main menu (pygame_gui): subject, game, device, protocol; start, settings, history, quit.

Subjects are pseudonymous IDs (see :func:`validate_subject_id`); the menu
never asks for a name. Only real games (``levels.base.registered()``) are
offered; with none installed the menu says so and Start stays disabled.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable, Mapping
from typing import TYPE_CHECKING, Any  # Any: pygame events, pygame_gui widgets, values

from game.runtime.build import SessionStartError
from game.runtime.options import SessionOptions, parse_options
from game.runtime.settings import SettingsError, override_text
from game.store import StoreError
from game.store import validate_subject_id as store_rule
from game.ui.choice import MenuChoice
from game.ui.format import session_line, short_title
from game.ui.scenes import GuiScene, MessageArea, escape_html

if TYPE_CHECKING:
    from game.runtime.options import SessionOptions

__all__ = ["MainMenu", "MenuChoice", "MenuError", "validate_subject_id"]

NO_SUBJECT = "(no subjects yet)"
#: who plays: the person at the device, or the game's virtual player (demos, checks)
PLAYERS = {"human": "you (live input)", "virtual": "virtual player"}


class MenuError(ValueError):
    """A choice in the menu was refused; the message is shown to the user."""


def validate_subject_id(text: str) -> str:
    """Return the stripped pseudonymous ID or raise :class:`MenuError`.

    The one rule is the store's (:func:`game.store.validate_subject_id`):
    2-32 letters, digits, ``-`` and ``_``, starting with a letter or digit,
    with at least one digit (``S01``, ``P-0042``), so that a plain name such
    as ``Anna`` is refused. The menu only strips what was typed around it.
    """

    sid = text.strip()
    if not sid:
        raise MenuError("Enter a subject ID, e.g. S01.")
    try:
        return store_rule(sid)
    except ValueError as exc:
        raise MenuError(str(exc)) from None


def parse_device_options(text: str) -> dict[str, str]:
    """``"session=3, db=x.db"`` -> ``{"session": "3", "db": "x.db"}``; raises MenuError.

    The CLI's ``key=value`` rule (:func:`game.runtime.session.parse_options`).
    """

    try:
        return parse_options(text, "device option")
    except ValueError as exc:
        raise MenuError(str(exc)) from None


def _subject_ids(rows: Iterable[object]) -> list[str]:
    ids = []
    for row in rows:
        if isinstance(row, str):
            ids.append(row)
        elif isinstance(row, Mapping):
            ids.append(str(row.get("subject_id", row.get("id"))))
        else:
            ids.append(str(row[0] if isinstance(row, tuple) else row))
    return ids


class MainMenu(GuiScene):
    """The first screen.

    Args:
        games: ``() -> {name: LevelSpec}``; by default the real registered games.
        choice: start from this selection (e.g. coming back from the results).
    """

    name = "main-menu"

    def __init__(
        self,
        games: Callable[[], Mapping[str, Any]] | None = None,
        choice: MenuChoice | None = None,
    ) -> None:
        super().__init__()
        self._games_fn = games
        self.choice = choice or MenuChoice()
        self._restored = choice is not None
        self.games: dict[str, Any] = {}
        self.subjects: list[str] = []

    # -- data ----------------------------------------------------------------
    def _load(self) -> None:
        if self._games_fn is None:
            from levels.base import registered

            self.games = dict(sorted(registered().items()))
        else:
            self.games = dict(self._games_fn())
        try:
            self.subjects = _subject_ids(self.app.store.list_subjects())
        except Exception as exc:  # a damaged database must not stop the menu opening
            self.subjects = []
            self.say(f"Cannot read the session database: {exc}", error=True)
        c = self.choice
        settings = self.app.settings
        if settings.error:
            self.say(settings.error, error=True)
        if not self._restored:  # the last choice made on this computer
            self._restored = True
            for key in ("subject", "game", "device", "protocol"):
                if getattr(c, key) in (None, MenuChoice.__dataclass_fields__[key].default):
                    saved = settings.get(key)
                    if isinstance(saved, str):
                        setattr(c, key, saved)
        if c.subject not in self.subjects:
            c.subject = self.subjects[0] if self.subjects else None
        if c.game not in self.games:
            c.game = next(iter(self.games), None)
        spec = self.games.get(c.game) if c.game else None
        if spec is not None and c.protocol not in spec.protocols:
            c.protocol = spec.protocols[0]
        devices = self.device_names()
        if c.device not in devices:
            c.device = devices[0]

    @staticmethod
    def device_names() -> tuple[str, ...]:
        from devices.registry import DEVICE_NAMES

        return tuple(DEVICE_NAMES)

    @staticmethod
    def device_help(name: str) -> str:
        from devices.registry import DEVICE_HELP

        return DEVICE_HELP.get(name, "")

    # -- layout --------------------------------------------------------------
    def enter(self) -> None:
        self._load()
        super().enter()

    def build(self) -> None:
        """Lay the menu out for the window: one column, or two when it is short, and a
        scrolling form when even that does not fit; the buttons always show."""
        import pygame
        from pygame_gui.elements import UIButton, UILabel, UIScrollingContainer

        m = self.manager
        L = self.layout
        w, h = L.size
        M, gap, row_h = L.margin, L.gap, L.row_h
        el: dict[str, Any] = {}
        self.el = el
        cx, cw = L.column(760)
        title_oid = "#title" if h >= 540 else "#heading"  # a short window: a smaller title
        title_h = self.line_height(title_oid) + L.px(6)
        el["title"] = UILabel(
            pygame.Rect(cx, L.px(4), cw, title_h),
            "motortrain · adaptive motor training",
            m,
            object_id=title_oid,
        )
        # bottom: last session line, buttons, message (always visible)
        last_h = self.line_height("#centre_hint") + L.px(4)
        y_last = h - L.px(4) - last_h
        btn_h = row_h + L.px(6)
        y_btn = y_last - btn_h - L.px(4)
        msg_h = (2 if h >= 540 else 1) * self.line_height() + L.px(8)
        y_msg = y_btn - msg_h - L.px(2)
        top = L.px(4) + title_h + gap
        avail = y_msg - top - gap

        blocks = self._form_blocks()
        def label_width(col: list[tuple[str, str, str]], width: int) -> int:
            return min(max(self.text_width(b[1]) for b in col if b[1]) + L.px(12), width * 2 // 5)

        one = self._stack_height(blocks, cw)
        two_w = (w - 2 * M - 2 * gap) // 2
        left = blocks[:5]
        right = [b for b in blocks[5:] if b[2] != "help"] + [b for b in blocks if b[2] == "help"]
        two = max(self._stack_height(left, two_w), self._stack_height(right, two_w))
        if one <= avail or (one <= two or two_w < L.px(300)):
            columns = [(cx, cw, blocks, label_width(blocks, cw))]
            need = one
        else:
            columns = [
                (M, two_w, left, label_width(left, two_w)),
                (M + two_w + 2 * gap, two_w, right, label_width(right, two_w)),
            ]
            need = two
        container: Any = None
        x_off, y_off = 0, top
        if need > avail:  # a very small window: the form scrolls, the buttons stay
            # make room for the 20 px scroll bar inside the window
            shrink = 24 // len(columns) + 1
            columns = [
                (x - i * shrink, width - shrink, col, lw)
                for i, (x, width, col, lw) in enumerate(columns)
            ]
            need = max(self._stack_height(col, width) for _x, width, col, _lw in columns)
            x0 = min(c[0] for c in columns)
            x1 = max(c[0] + c[1] for c in columns)
            container = UIScrollingContainer(
                pygame.Rect(x0 - gap, top, min(x1 - x0 + gap + 24, w - x0 + gap), avail),
                m,
                allow_scroll_x=False,
            )
            container.set_scrollable_area_dimensions((x1 - x0 + 2 * gap, need))
            el["form"] = container
            x_off, y_off = x0 - gap, 0
        for x, width, col, label_w in columns:
            self._place(col, x - x_off, y_off, width, label_w, container)

        el["message"] = MessageArea(
            pygame.Rect(cx, y_msg, cw, msg_h), m, text=self.message, error=self.message_is_error
        )
        names = [
            ("start", "Start", "#primary"),
            ("settings", "Settings", None),
            ("plan", "Plan", None),  # today's plan of the subject (game/ui/screens/plan.py)
            ("presets", "Presets", None),  # the subject's presets and their history
            ("history", "History", None),
            ("quit", "Quit", "#danger"),
        ]
        gap_b = L.px(12)
        bw = (cw - (len(names) - 1) * gap_b) // len(names)
        for i, (key, text, oid) in enumerate(names):
            el[key] = UIButton(
                pygame.Rect(cx + i * (bw + gap_b), y_btn, bw, btn_h), text, m, object_id=oid
            )
        spec = self.games.get(self.choice.game) if self.choice.game else None
        if spec is None:
            el["start"].disable()
            el["settings"].disable()
        if not self.subjects:
            el["history"].disable()
            el["plan"].disable()
            el["presets"].disable()
        el["last"] = UILabel(
            pygame.Rect(M, y_last, w - 2 * M, last_h),
            self.last_session_text(),
            m,
            object_id="#centre_hint",
        )

    # one block: (kind, label, key); kinds: row (label + field), text (a wrapped hint)
    def _form_blocks(self) -> list[tuple[str, str, str]]:
        return [
            ("row", "Subject", "subject"),
            ("row", "New subject ID", "new_subject"),
            ("row", "Game", "game"),
            ("row", "Protocol", "protocol"),
            ("row", "Player", "player"),
            ("text", "", "help"),
            ("row", "Device", "device"),
            ("row", "Options", "device_options"),
            ("text", "", "device_help"),
        ]

    def _help_html(self) -> str:
        spec = self.games.get(self.choice.game) if self.choice.game else None
        help_lines = list(spec.input_help) if spec is not None else []
        return "<br>".join(escape_html(s) for s in help_lines) or (
            "Pick a game to see its controls."
            if self.games
            else "Install a game package under levels/ to play."
        )

    def _block_text(self, key: str) -> str:
        if key == "help":
            return self._help_html()
        return escape_html(self.device_help(self.choice.device)) or " "

    def _stack_height(self, blocks: list[tuple[str, str, str]], width: int) -> int:
        L = self.layout
        total = 0
        for kind, _label, key in blocks:
            if kind == "row":
                total += L.row_h + L.gap
            else:
                total += self.text_box_height(self._block_text(key), width, "#hint") + L.gap
        return total

    def _place(
        self,
        blocks: list[tuple[str, str, str]],
        x: int,
        y: int,
        width: int,
        label_w: int,
        container: Any,
    ) -> int:
        import pygame
        from pygame_gui.elements import (
            UIButton,
            UIDropDownMenu,
            UILabel,
            UITextBox,
            UITextEntryLine,
        )

        m = self.manager
        L = self.layout
        el = self.el
        c = self.choice
        row_h = L.row_h
        fx, fw = x + label_w, width - label_w
        spec = self.games.get(c.game) if c.game else None
        for kind, label, key in blocks:
            if kind == "text":
                html = self._block_text(key)
                bh = self.text_box_height(html, width, "#hint")
                el[key] = UITextBox(
                    html, pygame.Rect(x, y, width, bh), m, container=container, object_id="#hint"
                )
                y += bh + L.gap
                continue
            UILabel(pygame.Rect(x, y, label_w, row_h), label, m, container)
            rect = pygame.Rect(fx, y, fw, row_h)
            if key == "subject":
                subj_opts: list[str | tuple[str, str]] = [*(self.subjects or [NO_SUBJECT])]
                el["subject"] = UIDropDownMenu(
                    subj_opts,
                    c.subject or NO_SUBJECT,
                    rect,
                    m,
                    container,
                    expansion_height_limit=L.px(260),
                )
                if not self.subjects:
                    el["subject"].disable()
            elif key == "new_subject":
                add_w = max(self.text_width("Add subject", kind="button") + L.px(24), fw // 3)
                el["new_subject"] = UITextEntryLine(
                    pygame.Rect(fx, y, fw - add_w - L.gap, row_h), m, container
                )
                el["new_subject"].set_text_length_limit(32)
                el["new_subject"].set_forbidden_characters([" ", "\t"])
                el["add_subject"] = UIButton(
                    pygame.Rect(fx + fw - add_w, y, add_w, row_h),
                    "Add subject",
                    m,
                    container,
                    tool_tip_text="Pseudonymous ID only (e.g. S01), never a name",
                )
            elif key == "game":
                if self.games:
                    titles: list[str | tuple[str, str]] = [
                        (short_title(gspec.title), name) for name, gspec in self.games.items()
                    ]
                    start = next(t for t in titles if t[1] == c.game)
                    el["game"] = UIDropDownMenu(
                        titles, start, rect, m, container, expansion_height_limit=L.px(260)
                    )
                else:
                    el["game_empty"] = UITextBox(
                        "No games are installed yet - they appear here once added.",
                        rect,
                        m,
                        container=container,
                        object_id="#hint",
                    )
            elif key == "protocol":
                protocols = list(spec.protocols) if spec is not None else ["training"]
                el["protocol"] = UIDropDownMenu(
                    protocols,
                    c.protocol if c.protocol in protocols else protocols[0],
                    rect,
                    m,
                    container,
                )
                if spec is None:
                    el["protocol"].disable()
            elif key == "player":
                players = list(PLAYERS) if spec is not None and spec.make_player else ["human"]
                if c.player not in players:
                    c.player = "human"
                el["player"] = UIDropDownMenu(
                    [(PLAYERS[p], p) for p in players],
                    (PLAYERS[c.player], c.player),
                    rect,
                    m,
                    container,
                )
                if len(players) == 1:
                    el["player"].disable()
            elif key == "device":
                el["device"] = UIDropDownMenu(
                    list(self.device_names()),
                    c.device,
                    rect,
                    m,
                    container,
                    expansion_height_limit=L.px(300),
                )
            elif key == "device_options":
                el["device_options"] = UITextEntryLine(
                    rect, m, container, placeholder_text="key=value, ... (replay: session=ID)"
                )
                el["device_options"].set_text(c.device_options)
            y += row_h + L.gap
        return y

    # -- events --------------------------------------------------------------
    def on_event(self, event: Any) -> None:
        import pygame
        import pygame_gui

        el = self.el
        if event.type == pygame.KEYDOWN and event.key in (pygame.K_RETURN, pygame.K_KP_ENTER):
            start = el.get("start")
            if start is not None and start.is_enabled and not self.text_focused():
                self.start()
        elif event.type == pygame_gui.UI_BUTTON_PRESSED:
            if event.ui_element is el.get("add_subject"):
                self.add_subject(el["new_subject"].get_text())
            elif event.ui_element is el.get("start"):
                self.start()
            elif event.ui_element is el.get("settings"):
                self.open_settings()
            elif event.ui_element is el.get("history"):
                self.open_history()
            elif event.ui_element is el.get("plan"):
                self.open_plan()
            elif event.ui_element is el.get("presets"):
                self.open_presets()
            elif event.ui_element is el.get("quit"):
                self.app.running = False
        elif event.type == pygame_gui.UI_TEXT_ENTRY_FINISHED:
            if event.ui_element is el.get("new_subject"):
                self.add_subject(event.text)
        elif event.type == pygame_gui.UI_TEXT_ENTRY_CHANGED:
            if event.ui_element is el.get("device_options"):
                self.choice.device_options = event.text
        elif event.type == pygame_gui.UI_DROP_DOWN_MENU_CHANGED:
            self._dropdown_changed(event)

    def _dropdown_changed(self, event: Any) -> None:
        el = self.el
        value = _option_id(event.ui_element)
        if event.ui_element is el.get("subject"):
            self.choose_subject(value)
        elif event.ui_element is el.get("game"):
            self.choose_game(value)
        elif event.ui_element is el.get("device"):
            self.choose_device(value)
        elif event.ui_element is el.get("protocol"):
            self.choose_protocol(value)
        elif event.ui_element is el.get("player"):
            self.choose_player(value)

    # -- actions (also the test API) ------------------------------------------
    def choose_subject(self, subject_id: str) -> None:
        if subject_id not in self.subjects:
            raise MenuError(f"unknown subject {subject_id!r}")
        self.choice.subject = subject_id
        label = self.el.get("last")
        if label is not None:
            label.set_text(self.last_session_text())

    def last_session_text(self) -> str:
        """``Last session of S01: #4 ...`` for the chosen subject (a blank when none)."""
        sid = self.choice.subject
        if sid is None:
            return " "
        try:
            rows = self.app.store.list_sessions(sid)
        except Exception:  # the menu already says when the database cannot be read
            return " "
        if not rows:
            return f"{sid} has no sessions yet."
        return f"Last session of {sid}: {session_line(rows[-1])}"

    def choose_game(self, name: str) -> None:
        if name not in self.games:
            raise MenuError(f"unknown game {name!r}")
        self.choice.game = name
        spec = self.games[name]
        if self.choice.protocol not in spec.protocols:
            self.choice.protocol = spec.protocols[0]
        self.rebuild()  # help text and protocols follow the game

    def choose_device(self, name: str) -> None:
        if name not in self.device_names():
            raise MenuError(f"unknown device {name!r}")
        self.choice.device = name
        if self.el.get("device_help") is not None:
            self.rebuild()  # the wrapped help of another device may need another height

    def choose_player(self, name: str) -> None:
        spec = self.games.get(self.choice.game or "")
        if name not in PLAYERS or (name == "virtual" and (spec is None or not spec.make_player)):
            raise MenuError(f"unknown player {name!r}")
        self.choice.player = name

    def choose_protocol(self, name: str) -> None:
        spec = self.games.get(self.choice.game or "")
        if spec is None or name not in spec.protocols:
            raise MenuError(f"unknown protocol {name!r}")
        self.choice.protocol = name

    def add_subject(self, text: str) -> bool:
        """Validate and store a new subject; select it. Returns True on success."""

        try:
            sid = validate_subject_id(text)
        except MenuError as exc:
            self.say(str(exc), error=True)
            return False
        if sid in self.subjects:
            self.choice.subject = sid
            self.say(f"Subject {sid} already exists; it is now selected.")
            self.rebuild()
            return False
        try:
            self.app.store.add_subject(sid)
            self.subjects = _subject_ids(self.app.store.list_subjects())
        except (ValueError, OSError, StoreError) as exc:  # the store's validation, a locked file
            self.say(f"Cannot add subject: {exc}", error=True)
            return False
        self.choice.subject = sid
        self.message, self.message_is_error = f"Subject {sid} added and selected.", False
        self.rebuild()
        return True

    def session_options(self) -> SessionOptions:
        """The :class:`~game.runtime.session.SessionOptions` for the current choice."""

        c = self.choice
        if c.game is None:
            raise MenuError("No game is installed yet.")
        if c.subject is None:
            raise MenuError("Choose or add a subject first (a pseudonymous ID such as S01).")
        return SessionOptions(
            game=c.game,
            device=c.device,
            device_options=parse_device_options(c.device_options),
            subject=c.subject,
            protocol=c.protocol,
            player="virtual" if c.player == "virtual" else None,
            db=self.app.db_path,
            overrides=self.saved_overrides(c.game),
        )

    def saved_overrides(self, game: str) -> dict[str, str]:
        """The game's parameters saved by the settings menu, as ``--set`` strings."""

        spec = self.games[game]
        try:
            values = self.app.settings.game_values(spec)
            if self.choice.subject is not None:  # the subject's preset over the computer's
                from game.programs.presets import subject_values

                values.update(subject_values(self.app.store, self.choice.subject, spec))
        except (SettingsError, ValueError) as exc:
            raise MenuError(f"saved settings of {spec.title} are invalid: {exc}") from None
        return {k: override_text(v) for k, v in values.items()}

    def remember_choice(self) -> None:
        """Keep subject/game/device/protocol in the user settings for next time."""

        settings = self.app.settings
        c = self.choice
        for key in ("subject", "game", "device", "protocol"):
            value = getattr(c, key)
            if value is not None:
                settings.set(key, value)
        # a broken settings file is reported on the menu and never overwritten
        with contextlib.suppress(SettingsError, OSError):
            settings.save()

    def start(self) -> bool:
        """Build the session and switch to the game; on error stay and say why."""

        try:
            options = self.session_options()
            self.app.start_session(options, choice=self.choice)
        except SessionStartError as exc:
            self.say(f"Cannot start {exc}", error=True)
            return False
        except (MenuError, KeyError, ValueError, OSError, StoreError) as exc:
            msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
            self.say(f"Cannot start: {msg}", error=True)
            return False
        self.remember_choice()
        return True

    def open_history(self) -> None:
        if self.choice.subject is None:
            self.say("Choose a subject to see their history.", error=True)
            return
        self.app.nav.history(self.choice.subject, self.choice.game)

    def open_plan(self) -> None:
        if self.choice.subject is None:
            self.say("Choose a subject to see their plan.", error=True)
            return
        self.app.nav.plan(self.choice.subject, choice=self.choice)

    def open_presets(self) -> None:
        if self.choice.subject is None:
            self.say("Choose a subject to see their presets.", error=True)
            return
        self.app.nav.presets(self.choice.subject, self.choice.game)

    def open_settings(self) -> None:
        spec = self.games.get(self.choice.game or "")
        if spec is None:
            self.say("No game to configure yet.", error=True)
            return
        self.app.nav.settings(spec, subject=self.choice.subject)


def _option_id(dropdown: Any) -> str:
    opt = dropdown.selected_option
    return opt[1] if isinstance(opt, tuple) else opt


