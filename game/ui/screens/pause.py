"""The pause overlay (Esc) pushed over a running game.

It freezes the game (the session is not stepped, the device gets the safe
command) and offers Resume, the therapist controls and End session.
"""

from __future__ import annotations

from typing import Any  # Any: pygame surfaces and events, pygame_gui widgets

from game.runtime.session import Session
from game.ui.scenes import GuiScene, Playing, Scene


class _OverlayBase(GuiScene):
    overlay = True
    dim = (0, 0, 0, 120)

    def __init__(self, play: Playing) -> None:
        super().__init__()
        self.play = play
        self._dim_surface: Any = None

    @property
    def session(self) -> Session:
        """The running game's session."""
        session = self.play.session
        if session is None:
            raise RuntimeError(f"{self.name}: the game under this overlay has no session")
        return session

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

    def __init__(self, play: Playing) -> None:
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
        el: dict[str, Any] = {"panel": panel}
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
        if self.app.console_mode == "off":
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

    def open_therapist(self) -> Scene | None:
        return self.play.open_therapist()

    def end_session(self) -> None:
        self.ending = True
        self.play.end("aborted")

