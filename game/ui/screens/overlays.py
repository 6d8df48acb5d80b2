"""Overlays pushed over a running game: the pause overlay and the therapist overlay.

- :class:`PauseOverlay` (Esc) freezes the game (it is not stepped, the device
  gets the safe command) and offers Resume, the therapist overlay and End
  session.
- :class:`TherapistOverlay` (F2) lets the game run underneath and shows the
  live :class:`~adaptation.state.AdaptState` with the labels and units of the
  level's :class:`~adaptation.state.ChannelSpecs` (negative assistance is
  labelled error augmentation). Any channel can be pinned to typed values or
  to its current value, and unpinned; any ``live`` level parameter can be
  edited. Bad values are refused with the session's message; the old value
  stays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from adaptation.state import CHANNELS, ChannelSpec
from game.ui.layout import Layout
from game.ui.scenes import GuiScene, MessageArea

CHANNEL_TITLES = {
    "difficulty": "Difficulty",
    "transparency": "Feedback transparency",
    "assistance": "Assistance",
    "damping": "Damping",
}
DRIVER_TEXT = {
    "pinned": "pinned by therapist",
    "fixed": "fixed",
    "law": "adaptive",
    "none": "not adapted",
}


def format_value(v: float) -> str:
    if not math.isfinite(v):
        return str(v)
    return f"{v:.4g}"


def describe_elements(channel: str, values: Sequence[float], spec: ChannelSpec) -> list[str]:
    """One text per element: ``label value unit`` (one line each on screen).

    Assistance is signed: > 0 is haptic guidance, < 0 error augmentation
    (shown as its magnitude with that name), 0 none.
    """
    unit = f" {spec.unit}" if spec.unit else ""
    parts = []
    for label, v in zip(spec.labels, values, strict=False):
        if channel == "assistance":
            if v < 0:
                parts.append(f"{label}: error augmentation {format_value(-v)}{unit}")
            elif v > 0:
                parts.append(f"{label}: guidance {format_value(v)}{unit}")
            else:
                parts.append(f"{label}: none (0{unit})")
        else:
            parts.append(f"{label} {format_value(v)}{unit}")
    return parts


def describe_channel(channel: str, values: Sequence[float], spec: ChannelSpec) -> str:
    """:func:`describe_elements` on one line."""
    return ", ".join(describe_elements(channel, values, spec))


def describe_range(spec: ChannelSpec) -> str:
    unit = f" {spec.unit}" if spec.unit else ""
    return "; ".join(
        f"{label} [{format_value(lo)}, {format_value(hi)}]{unit}"
        for label, lo, hi in zip(spec.labels, spec.lower, spec.upper, strict=True)
    )


def parse_values(text: str, channel: str, spec: ChannelSpec) -> tuple[float, ...]:
    """``"0.5, -0.2"`` -> floats, one per element of ``spec``; raises ValueError.

    A single value sets every element (``"0.5"`` pins both joints at 0.5).
    """
    parts = [p for p in text.replace(";", ",").replace(" ", ",").split(",") if p]
    n = len(spec.labels)
    if len(parts) == 1 and n > 1:
        parts = parts * n
    if len(parts) != n:
        raise ValueError(
            f"{channel} takes {n} value(s) ({', '.join(spec.labels)}), got {len(parts)}"
        )
    try:
        return tuple(float(p) for p in parts)
    except ValueError:
        raise ValueError(f"{channel}: {text!r} is not a list of numbers") from None


class _OverlayBase(GuiScene):
    overlay = True
    dim = (0, 0, 0, 120)

    def __init__(self, play: Any) -> None:
        super().__init__()
        self.play = play
        self._dim_surface: Any = None

    @property
    def session(self) -> Any:
        return self.play.session

    def draw_content(self, surface: Any, alpha: float) -> None:
        if self.dim is None:
            return
        import pygame

        dim = self._dim_surface
        if dim is None or dim.get_size() != surface.get_size():
            dim = self._dim_surface = pygame.Surface(surface.get_size(), pygame.SRCALPHA)
            dim.fill(self.dim)
        surface.blit(dim, (0, 0))


class PauseOverlay(_OverlayBase):
    """Esc: the game is frozen until Resume (Esc again) or End session."""

    name = "pause"
    passes_update = False
    hides_banner = True
    keep_ui = True

    def __init__(self, play: Any) -> None:
        super().__init__(play)
        self.ending = False
        self._shown_reason: tuple[str, str] = ("", "")

    def enter(self) -> None:
        self.ending = False
        self.session.pause("Paused")
        super().enter()

    def exit(self) -> None:
        if not self.ending and self.play.summary is None:
            self.session.resume()
        super().exit()

    def build(self) -> None:
        import pygame
        from pygame_gui.elements import UIButton, UILabel, UIPanel

        m = self.manager
        L = self.layout
        w, h = L.size
        row_h, gap = L.row_h + L.px(8), L.px(12)
        title_h = self.line_height("#title") + L.px(8)
        reason_h = self.line_height() + L.px(8)
        ph = min(h - 2 * L.margin, L.px(16) + title_h + reason_h + 3 * row_h + 3 * gap + L.px(16))
        pw = min(w - 2 * L.margin, L.px(440))
        rect = pygame.Rect((w - pw) // 2, (h - ph) // 2, pw, ph)
        panel = UIPanel(rect, manager=m, object_id="#overlay_panel")
        iw = panel.get_container().get_size()[0]
        el = {"panel": panel}
        y = L.px(12)
        el["title"] = UILabel(
            pygame.Rect(0, y, iw, title_h), "Paused", m, panel, object_id="#title"
        )
        y += title_h
        text, oid = self._reason()
        pad = L.px(20)
        el["reason"] = UILabel(
            pygame.Rect(pad, y, iw - 2 * pad, reason_h), text, m, panel, object_id=oid
        )
        self._shown_reason = (text, oid)
        y += reason_h + gap
        bx, bw = L.px(36), iw - 2 * L.px(36)
        el["resume"] = UIButton(
            pygame.Rect(bx, y, bw, row_h), "Resume (Esc)", m, panel, object_id="#primary"
        )
        y += row_h + gap
        el["therapist"] = UIButton(pygame.Rect(bx, y, bw, row_h), "Therapist (F2)", m, panel)
        if getattr(self.app, "console_mode", "overlay") == "off":
            el["therapist"].disable()
        y += row_h + gap
        el["end"] = UIButton(
            pygame.Rect(bx, y, bw, row_h), "End session", m, panel, object_id="#danger"
        )
        self.el = el

    def on_event(self, event: Any) -> None:
        import pygame
        import pygame_gui

        if event.type == pygame.KEYDOWN:
            if event.key == pygame.K_ESCAPE:
                self.resume_game()
            elif event.key == pygame.K_F2:
                self.open_therapist()
        elif event.type == pygame_gui.UI_BUTTON_PRESSED:
            if event.ui_element is self.el.get("resume"):
                self.resume_game()
            elif event.ui_element is self.el.get("therapist"):
                self.open_therapist()
            elif event.ui_element is self.el.get("end"):
                self.end_session()

    def _reason(self) -> tuple[str, str]:
        """The line under the title: a device problem (red) or the safe-state note."""
        reason = self.session.paused
        if reason not in (None, "Paused"):
            return str(reason), "#error"
        return "The device holds its safe state.", "#hint"

    def update(self, frame_dt: float) -> None:
        label = self.el.get("reason")
        want = self._reason()
        if label is not None and want != self._shown_reason:
            self._shown_reason = want
            label.change_object_id(want[1])
            label.set_text(want[0])
        super().update(frame_dt)

    def resume_game(self) -> None:
        if self.stack.top is self:
            self.stack.pop()

    def open_therapist(self) -> Any:
        return self.play.open_therapist()

    def end_session(self) -> None:
        self.ending = True
        self.play.end("aborted")


class TherapistControls(GuiScene):
    """The therapist's controls, shared by the F2 overlay and the console window.

    Shows the live :class:`~adaptation.state.AdaptState` with the labels and
    units of the level's channel specs (one line per element; negative
    assistance is error augmentation), a pin field with Pin and Unpin per
    channel, and the ``live`` parameters. :meth:`build_controls` lays them out
    in any container ``width`` px wide; subclasses place it.
    """

    refresh_s = 0.2

    def __init__(self, play: Any) -> None:
        super().__init__()
        self.play = play
        self.rows: dict[str, dict[str, Any]] = {}
        self._since_refresh = 0.0
        self.param_name: str | None = None

    @property
    def session(self) -> Any:
        return self.play.session

    def captures_keyboard(self) -> bool:
        return self.manager is not None and self.text_focused()

    # -- data --------------------------------------------------------------------
    @property
    def specs(self) -> Any:
        return self.session.engine.specs

    def used_channels(self) -> list[str]:
        return [c for c in CHANNELS if self.specs.get(c).labels]

    def live_parameters(self) -> dict[str, Any]:
        return self.session.live_parameters()

    # -- layout --------------------------------------------------------------------
    def build_controls(self, container: Any, x: int, y: int, width: int) -> int:
        """Channel rows and live parameters from (x, y) in ``container``; returns the end y."""
        import pygame
        from pygame_gui.elements import UIButton, UIDropDownMenu, UILabel, UITextEntryLine

        m = self.manager
        L = self.layout
        el = self.el
        row_h, gap = L.row_h, L.gap
        line_h = self.line_height() + L.px(4)
        hint_h = self.line_height("#hint") + L.px(4)
        btn_w = max(self.text_width(t, kind="button") for t in ("Pin", "Unpin", "Set")) + L.px(
            24
        )
        self.rows = {}
        for channel in self.used_channels():
            spec = self.specs.get(channel)
            row: dict[str, Any] = {}
            row["heading"] = UILabel(pygame.Rect(x, y, width, line_h), "", m, container)
            y += line_h
            row["driver"] = UILabel(
                pygame.Rect(x, y, width, hint_h), "", m, container, object_id="#hint"
            )
            y += hint_h
            row["values"] = []
            for _label in spec.labels:
                row["values"].append(
                    UILabel(pygame.Rect(x + L.px(8), y, width - L.px(8), line_h), "", m, container)
                )
                y += line_h
            row["value"] = _JoinedText(row["values"])
            entry_w = width - 2 * btn_w - 2 * gap
            row["entry"] = UITextEntryLine(
                pygame.Rect(x, y, entry_w, row_h),
                m,
                container,
                placeholder_text=", ".join(spec.labels),
            )
            row["pin"] = UIButton(
                pygame.Rect(x + entry_w + gap, y, btn_w, row_h),
                "Pin",
                m,
                container,
                tool_tip_text=f"Hold at the typed values (empty: the current ones). "
                f"Range: {describe_range(spec)}",
            )
            row["unpin"] = UIButton(
                pygame.Rect(x + width - btn_w, y, btn_w, row_h), "Unpin", m, container
            )
            self.rows[channel] = row
            y += row_h + 2 * gap
        live = self.live_parameters()
        text = "Live parameters" if live else "No live parameters in this game."
        el["param_heading"] = UILabel(pygame.Rect(x, y, width, line_h), text, m, container)
        y += line_h + gap // 2
        if live:
            names = sorted(live)
            if self.param_name not in live:
                self.param_name = names[0]
            el["param"] = UIDropDownMenu(
                names,
                self.param_name,
                pygame.Rect(x, y, width, row_h),
                m,
                container,
                expansion_height_limit=L.px(200),
            )
            y += row_h + gap
            entry_w = width - btn_w - gap
            el["param_entry"] = UITextEntryLine(pygame.Rect(x, y, entry_w, row_h), m, container)
            el["param_set"] = UIButton(
                pygame.Rect(x + width - btn_w, y, btn_w, row_h), "Set", m, container
            )
            y += row_h + gap // 2
            el["param_info"] = UILabel(
                pygame.Rect(x, y, width, hint_h), " ", m, container, object_id="#hint"
            )
            el["param_range"] = UILabel(
                pygame.Rect(x, y + hint_h, width, hint_h), " ", m, container, object_id="#hint"
            )
            y += 2 * hint_h + gap
        return y

    def performance_lines(self) -> tuple[str, str]:
        """Device state and safety counts; frame times (ms) and dropped fixed steps."""
        stats = self.app.stats
        loop = self.app.loop
        dropped = loop.dropped_steps if loop is not None else 0
        device = self.session.device
        counters = getattr(device, "counters", {}) or {}
        clamps = sum(v for k, v in counters.items() if k.startswith("clamped_"))
        state = "STALE" if getattr(device, "stale", False) else "ok"
        ramp = float(getattr(device, "assistance_scale", 1.0))
        return (
            f"device {state} · assist {ramp:.0%} · clamps {clamps}",
            f"frame {stats.median:.1f}/{stats.p99:.1f} ms · dropped {dropped}",
        )

    def performance_text(self) -> str:
        return " · ".join(self.performance_lines())

    def refresh(self) -> None:
        """Re-read the live state into the labels (only changed texts are re-rendered)."""
        if self.play is None or self.play.session is None:
            return
        perf, frames = self.el.get("perf"), self.el.get("frames")
        if perf is not None and frames is not None:
            a, b = self.performance_lines()
            _set_text(perf, a)
            _set_text(frames, b)
        state = self.session.engine.state
        engine = self.session.engine
        for channel, row in self.rows.items():
            spec = self.specs.get(channel)
            _set_text(row["heading"], CHANNEL_TITLES.get(channel, channel))
            _set_text(row["driver"], DRIVER_TEXT.get(engine.driver(channel), ""))
            for label, part in zip(
                row["values"], describe_elements(channel, state.get(channel), spec), strict=False
            ):
                _set_text(label, part)
            button = row["unpin"]
            if engine.is_pinned(channel) != button.is_enabled:
                button.enable() if engine.is_pinned(channel) else button.disable()
        info = self.el.get("param_info")
        if info is not None and self.param_name is not None:
            r = self.live_parameters()[self.param_name]
            current = self.session.parameter_value(self.param_name)
            unit = f" {r.unit}" if r.unit else ""
            _set_text(info, f"now {current}{unit}")
            _set_text(self.el["param_range"], f"allowed {r.describe_range()}")

    # -- events --------------------------------------------------------------------
    def control_event(self, event: Any) -> bool:
        """Handle a pin/unpin/parameter event; True when it was one."""
        import pygame_gui

        if event.type == pygame_gui.UI_BUTTON_PRESSED:
            el = event.ui_element
            if el is self.el.get("param_set"):
                self.set_parameter(self.param_name or "", self.el["param_entry"].get_text())
                return True
            for channel, row in self.rows.items():
                if el is row["pin"]:
                    self.pin(channel, row["entry"].get_text())
                    return True
                if el is row["unpin"]:
                    self.unpin(channel)
                    return True
        elif event.type == pygame_gui.UI_TEXT_ENTRY_FINISHED:
            if event.ui_element is self.el.get("param_entry"):
                self.set_parameter(self.param_name or "", event.text)
                return True
            for channel, row in self.rows.items():
                if event.ui_element is row["entry"]:
                    self.pin(channel, event.text)
                    return True
        elif event.type == pygame_gui.UI_DROP_DOWN_MENU_CHANGED and event.ui_element is self.el.get(
            "param"
        ):
            opt = event.ui_element.selected_option
            self.param_name = opt[1] if isinstance(opt, tuple) else opt
            self.refresh()
            return True
        return False

    def update(self, frame_dt: float) -> None:
        self._since_refresh += frame_dt
        if self._since_refresh >= self.refresh_s - 1e-9:
            self._since_refresh = 0.0
            self.refresh()
        super().update(frame_dt)

    # -- actions (also the test API) --------------------------------------------------
    def pin(self, channel: str, text: str = "") -> bool:
        """Pin ``channel`` to the values in ``text`` (empty: hold the current value)."""
        from levels.params import ParameterError

        spec = self.specs.get(channel)
        try:
            if text.strip():
                values = parse_values(text, channel, spec)
            else:
                values = self.session.engine.state.get(channel)
            self.session.pin(channel, values)
        except (ParameterError, ValueError) as exc:
            self.say(f"Refused: {_clean(exc)}. The old value stays.", error=True)
            return False
        self.say(f"{CHANNEL_TITLES[channel]} pinned: {describe_channel(channel, values, spec)}")
        self.rows[channel]["entry"].set_text("")
        self.refresh()
        return True

    def unpin(self, channel: str) -> None:
        self.session.unpin(channel)
        driver = DRIVER_TEXT[self.session.engine.driver(channel)]
        self.say(f"{CHANNEL_TITLES[channel]} released ({driver}).")
        self.refresh()

    def set_parameter(self, name: str, text: str) -> bool:
        from levels.params import ParameterError

        if not name:
            self.say("This game has no live parameters.", error=True)
            return False
        try:
            value = self.session.set_parameter(name, text)
        except ParameterError as exc:
            self.say(f"Refused: {_clean(exc)}. The old value stays.", error=True)
            return False
        self.say(f"{name} set to {value}.")
        entry = self.el.get("param_entry")
        if entry is not None:
            entry.set_text("")
        self.refresh()
        return True


class _JoinedText:
    """The per-element value labels of a channel read as one text (``row["value"].text``)."""

    def __init__(self, labels: list[Any]) -> None:
        self.labels = labels

    @property
    def text(self) -> str:
        return ", ".join(label.text for label in self.labels)


class TherapistOverlay(TherapistControls):
    """F2 with ``--console overlay``: the controls in a side panel beside the game.

    The game keeps running and is laid out in the rest of the window
    (:meth:`reserved_width`), so the panel never hides the play area; the
    panel collapses to a narrow strip (Hide) and expands again.
    """

    name = "therapist"
    overlay = True
    passes_update = True  # the game keeps running under it
    keep_ui = True

    def __init__(self, play: Any) -> None:
        super().__init__(play)
        self.collapsed = False

    def reenter(self) -> None:
        self._since_refresh = 0.0
        self.say("")
        for row in self.rows.values():
            row["entry"].set_text("")
        self.refresh()

    def panel_width(self, size: tuple[int, int]) -> int:
        """Width of the panel in a window of ``size`` px (the strip when collapsed)."""
        L = self.layout if self._ui_size == size else Layout.for_window(size, self._setting())
        if self.collapsed:
            return L.px(44)
        return max(L.px(340), min(L.px(480), round(size[0] * 0.36)))

    def _setting(self) -> float:
        return self.app.ui_scale_setting if self.app is not None else 1.0

    def reserved_width(self, size: tuple[int, int]) -> int:
        """Pixels at the right of the window that the game leaves to this panel."""
        return self.panel_width(size)

    def build(self) -> None:
        import pygame
        from pygame_gui.elements import UIButton, UILabel, UIPanel, UIScrollingContainer

        m = self.manager
        L = self.layout
        w, h = L.size
        pw = self.panel_width((w, h))
        rect = pygame.Rect(w - pw, 0, pw, h)
        panel = UIPanel(rect, manager=m, object_id="#overlay_panel")
        el: dict[str, Any] = {"panel": panel}
        self.el = el
        pad, gap, row_h = L.px(6), L.gap, L.row_h
        if self.collapsed:
            el["expand"] = UIButton(
                pygame.Rect(2, pad, pw - 10, L.px(80)),
                "<",
                m,
                panel,
                tool_tip_text="Show the therapist panel (F2 closes it)",
            )
            self.rows = {}
            return
        iw = panel.get_container().get_size()[0]  # inside the panel's border
        close_w = self.text_width("Close (F2)", kind="button") + L.px(20)
        hide_w = self.text_width("Hide", kind="button") + L.px(20)
        el["close"] = UIButton(
            pygame.Rect(iw - close_w - pad, pad, close_w, row_h), "Close (F2)", m, panel
        )
        el["collapse"] = UIButton(
            pygame.Rect(iw - close_w - hide_w - pad - gap, pad, hide_w, row_h),
            "Hide",
            m,
            panel,
            tool_tip_text="Collapse the panel to a strip; the game gets the width back",
        )
        title_w = iw - close_w - hide_w - 2 * pad - 2 * gap
        el["title"] = UILabel(
            pygame.Rect(pad, pad, title_w, row_h), "Therapist", m, panel, object_id="#heading"
        )
        line_h = self.line_height("#hint") + L.px(4)
        bottom_h = 2 * line_h + self.line_height() * 2 + L.px(12)
        top = pad + row_h + gap
        scroll_h = h - top - bottom_h - pad
        scroll = UIScrollingContainer(
            pygame.Rect(0, top, iw, scroll_h), m, container=panel, allow_scroll_x=False
        )
        el["scroll"] = scroll
        cw = iw - pad - 24  # room for the vertical scroll bar (20 px at any scale)
        y = self.build_controls(scroll, pad, 0, cw)
        scroll.set_scrollable_area_dimensions((iw - L.px(20), max(y + 10, 10)))
        y = h - bottom_h
        msg_h = self.line_height() * 2 + L.px(8)
        el["message"] = MessageArea(
            pygame.Rect(pad, y, iw - 2 * pad, msg_h),
            m,
            panel,
            text=self.message,
            error=self.message_is_error,
        )
        y += msg_h
        el["perf"] = UILabel(
            pygame.Rect(pad, y, iw - 2 * pad, line_h), " ", m, panel, object_id="#hint"
        )
        el["frames"] = UILabel(
            pygame.Rect(pad, y + line_h, iw - 2 * pad, line_h), " ", m, panel, object_id="#hint"
        )
        self.refresh()

    def draw_content(self, surface: Any, alpha: float) -> None:
        # the game leaves this strip to the panel: clear it (the panel is translucent)
        w, h = surface.get_size()
        pw = self.panel_width((w, h))
        surface.fill(self.panel_background, (w - pw, 0, pw, h))

    panel_background = (27, 29, 38)

    def set_collapsed(self, collapsed: bool) -> None:
        """Collapse the panel to a strip (True) or expand it; the game is laid out again."""
        if collapsed == self.collapsed:
            return
        self.collapsed = collapsed
        if self.manager is not None:
            self.rebuild()

    def on_event(self, event: Any) -> None:
        import pygame
        import pygame_gui

        if event.type == pygame.KEYDOWN and event.key in (pygame.K_F2, pygame.K_ESCAPE):
            self.close()
            return
        if event.type == pygame_gui.UI_BUTTON_PRESSED:
            if event.ui_element is self.el.get("close"):
                self.close()
                return
            if event.ui_element is self.el.get("collapse"):
                self.set_collapsed(True)
                return
            if event.ui_element is self.el.get("expand"):
                self.set_collapsed(False)
                return
        self.control_event(event)

    def close(self) -> None:
        if self.stack.top is self:
            self.stack.pop()


def _clean(exc: BaseException) -> str:
    return str(exc).strip().rstrip(".").strip()


def _set_text(label: Any, text: str) -> None:
    if label.text != text:
        label.set_text(text)
