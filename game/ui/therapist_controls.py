"""The therapist's controls, shared by the F2 side panel and the console window.

:class:`TherapistControls` shows the live :class:`~adaptation.state.AdaptState`
with the labels and units of the level's :class:`~adaptation.state.ChannelSpecs`
(negative assistance is labelled error augmentation). Any channel can be
pinned to typed values or to its current value, and unpinned; any ``live``
level parameter can be edited. Bad values are refused with the session's
message; the old value stays. The screens that place these controls are
``game/ui/screens/therapist.py`` (a panel beside the game) and
``game/ui/screens/console.py`` (a second window).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any  # Any: pygame events, pygame_gui widgets

from adaptation.params import Parameter
from adaptation.state import CHANNELS, ChannelSpec, ChannelSpecs
from game.runtime.session import Session
from game.ui.scenes import GuiScene, Playing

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


class TherapistControls(GuiScene):
    """The therapist's controls, shared by the F2 overlay and the console window.

    Shows the live :class:`~adaptation.state.AdaptState` with the labels and
    units of the level's channel specs (one line per element; negative
    assistance is error augmentation), a pin field with Pin and Unpin per
    channel, and the ``live`` parameters. :meth:`build_controls` lays them out
    in any container ``width`` px wide; subclasses place it.
    """

    refresh_s = 0.2

    def __init__(self, play: Playing | None) -> None:
        super().__init__()
        self.play = play
        self.rows: dict[str, dict[str, Any]] = {}
        self._since_refresh = 0.0
        self.param_name: str | None = None

    @property
    def session(self) -> Session:
        """The shown game's session; RuntimeError when no game with a session is shown."""
        session = self.play.session if self.play is not None else None
        if session is None:
            raise RuntimeError(f"{self.name}: no running game is shown")
        return session

    def notices_text(self) -> str:
        """The shown game's notices for the therapist, one sentence each ("" when none)."""
        notices = list(self.play.therapist_notices) if self.play is not None else []
        return " ".join(n.rstrip(".") + "." for n in notices if n)

    def captures_keyboard(self) -> bool:
        return self.manager is not None and self.text_focused()

    # -- data --------------------------------------------------------------------
    @property
    def specs(self) -> ChannelSpecs:
        return self.session.engine.specs

    def used_channels(self) -> list[str]:
        return [c for c in CHANNELS if self.specs.get(c).labels]

    def live_parameters(self) -> dict[str, Parameter]:
        return self.session.live_parameters()

    # -- layout --------------------------------------------------------------------
    def build_controls(self, container: Any, x: int, y: int, width: float) -> int:
        """Channel rows and live parameters from (x, y) in ``container``; returns the end y."""
        import pygame
        from pygame_gui.elements import UIButton, UIDropDownMenu, UILabel, UITextEntryLine

        m = self.manager
        L = self.layout
        el = self.el
        row_h, gap = L.row_h, L.gap
        line_h = self.line_height() + L.px(4)
        hint_h = self.line_height("#hint") + L.px(4)
        btn_w = max(self.text_width(t, kind="button") for t in ("Pin", "Unpin", "Set")) + L.px(24)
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
            choices: list[str | tuple[str, str]] = list(names)
            el["param"] = UIDropDownMenu(
                choices,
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
        """Device state and safety counts; whole-frame times (ms: the game, this console and
        the flips of both windows) and the frames dropped (game.ui.frame_stats)."""
        stats = self.app.stats
        device = self.session.device
        clamps = sum(v for k, v in device.counters.items() if k.startswith("clamped_"))
        state = "STALE" if device.stale else "ok"
        ramp = float(device.assistance_scale)
        return (
            f"device {state} · assist {ramp:.0%} · clamps {clamps}",
            f"frame {stats.median:.1f}/{stats.p99:.1f} ms · dropped {stats.dropped}",
        )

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
            opt = self.el["param"].selected_option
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


def _clean(exc: BaseException) -> str:
    return str(exc).strip().rstrip(".").strip()


def _set_text(label: Any, text: str) -> None:
    if label.text != text:
        label.set_text(text)
