"""The therapist's side panel (F2 with ``--console overlay``) beside a running game.

The game keeps running and is laid out in the rest of the window; the
controls are :class:`~game.ui.therapist_controls.TherapistControls`.
"""

from __future__ import annotations

from typing import Any  # Any: pygame surfaces and events, pygame_gui widgets

from game.ui.layout import Layout
from game.ui.scenes import MessageArea, Playing
from game.ui.therapist_controls import TherapistControls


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

    def __init__(self, play: Playing) -> None:
        super().__init__(play)
        self.collapsed = False

    def prepare(self, app: Any) -> None:
        super().prepare(app)
        self.say(self.notices_text())  # the session's notices are the therapist's

    def reenter(self) -> None:
        self._since_refresh = 0.0
        self.say(self.notices_text())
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
        return self.app.ui_scale_setting if self.attached else 1.0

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
        bottom_h = 2 * line_h + self.line_height() * 3 + L.px(12)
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
        msg_h = self.line_height() * 3 + L.px(8)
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
        surface.fill(self.palette.panel, (w - pw, 0, pw, h))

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

