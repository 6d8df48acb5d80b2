"""Emg-trigger view (docs/emg-trigger.md, "Game"): pygame only here.

The subject's screen: on the left the prompt with its countdown (wrapped to
fit its column), the exoskeleton avatar (upper arm fixed, forearm at the
elbow angle, hand at the wrist angle; the desired pose as a faint outline)
and the live muscle-activity bar; on the right the cue timeline (past cues
coloured by outcome, the current one with its hold, the next onset) with its
legend in words, and the counts in plain words. The score and the time are
the HUD's (:meth:`EmgTriggerView.status`; the score never goes below 0).

What the therapist needs (every channel's EMG, the decoded class and its
probability, the tracking of q_d by the wrist and elbow) is drawn by
:meth:`EmgTriggerView.draw_console` in the therapist console, never on the
subject's screen.

Colours come from the palette (flex the palette's ``good`` sky blue, extend
its ``accent`` orange: they differ in lightness too); text from the shared
cache at the window's and the user's text scale. Sounds: ``coin`` for a
correct trigger, ``miss`` for a false one or a missed cue.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from levels.emg_trigger.config import EmgTriggerConfig
from levels.view import Palette, ViewKit, fit_text, render_text

CLASS_NAMES = ("rest", "flex", "extend")
CLASS_WORDS = ("Rest", "Flex", "Extend")
TIMELINE_S = (-4.0, 8.0)
#: the activation (counts RMS) that fills the bar
ACTIVATION_FULL = 40.0


def class_colour(cls: int, p: Palette) -> tuple[int, int, int]:
    """Rest: the palette's dim grey; flex: ``good`` (sky blue); extend: ``accent`` (orange)."""
    return (p.dim, p.good, p.accent)[min(max(int(cls), 0), 2)]


def outcome_colour(status: Any, p: Palette) -> tuple[int, int, int]:
    """Correct: ``good``; missed, false or wrong: ``warn``; pending: ``text``."""
    if status == "correct":
        return p.good
    if status in ("missed", "false", "wrong"):
        return p.warn
    return p.text


def wrap_text(font: Any, text: str, width: int) -> list[str]:
    """``text`` in lines no wider than ``width`` px (a word longer than a line alone)."""
    lines: list[str] = []
    line = ""
    for word in text.split():
        trial = f"{line} {word}".strip()
        if line and font.size(trial)[0] > width:
            lines.append(line)
            line = word
        else:
            line = trial
    if line:
        lines.append(line)
    return lines


class EmgTriggerView:
    def __init__(self, config: EmgTriggerConfig) -> None:
        self.config = config
        self.kit = ViewKit()
        self._counts_seen: tuple[int, int, int] | None = None

    # -- theme and sounds ----------------------------------------------------------
    def set_palette(self, palette: Palette) -> None:
        self.kit.set_palette(palette)

    def set_text_scale(self, factor: float) -> None:
        self.kit.set_text_scale(factor)

    def _sounds_for(self, snap: Mapping[str, Any]) -> None:
        counts = snap.get("counts") or {}
        now = (
            int(counts.get("correct", 0)),
            int(counts.get("false_triggers", 0)),
            int(counts.get("missed", 0)),
        )
        seen = self._counts_seen
        if seen is not None:
            if now[0] > seen[0]:
                self.kit.sounds.play("coin")
            if now[1] > seen[1] or now[2] > seen[2]:
                self.kit.sounds.play("miss")
        self._counts_seen = now

    def status(self, snap: Mapping[str, Any]) -> dict[str, str]:
        """The HUD's score (never below 0): the one place the subject reads it."""
        score = max(0.0, float(snap.get("score") or 0.0))
        return {"score": f"Score {score:.0f}"}

    # -- the subject's screen --------------------------------------------------------
    def draw(self, surface: Any, snapshot: Mapping[str, Any], alpha: float) -> None:
        import pygame

        w, h = surface.get_size()
        self._sounds_for(snapshot)
        p = self.kit.palette
        text = self.kit.text
        u = self.kit.scale((w, h))

        def px(v: float) -> int:
            return max(8, round(v * u))

        surface.fill(p.bg)
        margin = px(24)
        left_w = int(w * 0.46) - margin
        # prompt and countdown, wrapped to the left column
        prompt = str(snapshot.get("prompt") or "")
        colour = p.warn if snapshot.get("paused") else p.text
        big = px(36)
        from levels.view import font as shared_font

        y = margin
        for line in wrap_text(shared_font(big, True), prompt, left_w)[:3]:
            img = text.fit(line, big, colour, left_w, bold=True)
            surface.blit(img, (margin, y))
            y += img.get_height()
        left = float(snapshot.get("countdown_s") or 0.0)
        if left > 0:
            img = text.render(f"{left:.0f} s" if left >= 1 else "now", px(26), p.dim)
            surface.blit(img, (margin, y))
            y += img.get_height()
        # the avatar, in the rest of the left column above the activity bar
        bar_h = px(24)
        label = text.render("Muscle activity", px(18), p.dim)
        bar = pygame.Rect(margin, h - margin - label.get_height() - bar_h, left_w, bar_h)
        area = pygame.Rect(margin, y + px(8), left_w, max(10, bar.top - y - px(16)))
        self._draw_arm(surface, snapshot, area, u, p)
        act = float(snapshot.get("activation") or 0.0)
        pygame.draw.rect(surface, p.panel, bar)
        fill = bar.copy()
        fill.width = int(bar.width * min(1.0, max(0.0, act) / ACTIVATION_FULL))
        pygame.draw.rect(surface, p.good, fill)
        pygame.draw.rect(surface, p.dim, bar, 1)
        surface.blit(label, (bar.x, bar.bottom + px(2)))
        # the cue timeline and its legend on the right
        rx = int(w * 0.5)
        rw = w - rx - margin
        head = text.render("Cues", px(20), p.dim)
        surface.blit(head, (rx, margin))
        tl = pygame.Rect(rx, margin + head.get_height() + px(4), rw, px(56))
        self._draw_timeline(surface, snapshot, tl, p)
        x = rx
        y = tl.bottom + px(8)
        for cls in (1, 2):
            pygame.draw.rect(surface, class_colour(cls, p), (x, y + px(4), px(18), px(14)))
            word = text.render(CLASS_WORDS[cls], px(18), p.text)
            surface.blit(word, (x + px(24), y))
            x += px(24) + word.get_width() + px(20)
        now = text.render("| now", px(18), p.text)
        if x + now.get_width() <= rx + rw:
            surface.blit(now, (x, y))
        # the counts in words
        counts = snapshot.get("counts") or {}
        y = tl.bottom + px(48)
        lines = (
            (f"Cue {int(counts.get('cues', 0))} of {int(counts.get('of', 0))}", px(28), p.text),
            (f"Correct {int(counts.get('correct', 0))}", px(26), p.good),
            (f"Missed {int(counts.get('missed', 0))}", px(26), p.dim),
            (f"Too early or wrong {int(counts.get('false_triggers', 0))}", px(26), p.dim),
        )
        for words, size, col in lines:
            img = text.fit(words, size, col, rw)
            surface.blit(img, (rx, y))
            y += img.get_height() + px(4)
        notice = snapshot.get("notice")
        if notice:
            small = px(20)
            lines_n = wrap_text(shared_font(small), str(notice), rw)[:3]
            y = h - margin - len(lines_n) * shared_font(small).get_linesize()
            for line in lines_n:
                img = text.fit(line, small, p.warn, rw)
                surface.blit(img, (rx, y))
                y += img.get_height()

    def _draw_arm(self, surface: Any, snap: Mapping[str, Any], area: Any, u: float,
                  p: Palette) -> None:  # fmt: skip
        """Upper arm fixed, forearm at the elbow angle, hand at the wrist angle, in ``area``;
        the desired pose as a faint outline under the arm."""
        import pygame

        q = snap.get("q") or [0.0, 0.0]
        qd = float(snap.get("q_d") or 0.0)
        size = min(area.width, area.height * 1.4)
        shoulder = (area.x + int(0.1 * area.width), area.y + int(0.62 * area.height))
        elbow = (shoulder[0] + int(0.34 * size), shoulder[1])
        fore, hand = int(0.32 * size), int(0.14 * size)
        for angles, colour, width in (
            ((qd, qd), p.line, max(2, int(10 * u))),
            ((q[0], q[1]), p.text, max(3, int(14 * u))),
        ):
            wrist_q, elbow_q = (float(v) if math.isfinite(float(v)) else 0.0 for v in angles)
            pygame.draw.line(surface, colour, shoulder, elbow, width)
            wx = elbow[0] + fore * math.cos(elbow_q)
            wy = elbow[1] - fore * math.sin(elbow_q)
            pygame.draw.line(surface, colour, elbow, (int(wx), int(wy)), width)
            a = elbow_q + wrist_q
            hx, hy = wx + hand * math.cos(a), wy - hand * math.sin(a)
            pygame.draw.line(surface, colour, (int(wx), int(wy)), (int(hx), int(hy)), width)
        pygame.draw.circle(surface, p.dim, shoulder, max(4, int(9 * u)))
        pygame.draw.circle(surface, p.dim, elbow, max(3, int(7 * u)))

    def _draw_timeline(self, surface: Any, snap: Mapping[str, Any], tl: Any, p: Palette) -> None:
        import pygame

        pygame.draw.rect(surface, p.panel, tl)
        t = float(snap.get("t") or 0.0)
        span = TIMELINE_S[1] - TIMELINE_S[0]

        def x_at(tt: float) -> int:
            return tl.x + int((tt - t - TIMELINE_S[0]) / span * tl.width)

        cues = list(snap.get("past_cues") or [])
        cue = snap.get("cue")
        if cue:
            cues.append(cue)
        edge = max(2, tl.height // 14)
        for c in cues:
            x0, x1 = x_at(c["onset"]), x_at(c["onset"] + c["hold"])
            x0, x1 = max(tl.x, x0), min(tl.right, x1)
            if x1 <= x0:
                continue
            r = pygame.Rect(x0, tl.y + edge * 2, x1 - x0, tl.height - edge * 4)
            pygame.draw.rect(surface, class_colour(int(c["cls"]), p), r)
            pygame.draw.rect(surface, outcome_colour(c.get("status"), p), r, edge)
        nxt = snap.get("next_onset")
        if isinstance(nxt, (int, float)) and math.isfinite(nxt):
            x = x_at(float(nxt))
            if tl.x <= x <= tl.right:
                pygame.draw.line(surface, p.dim, (x, tl.y), (x, tl.bottom), edge)
        now = x_at(t)
        pygame.draw.line(surface, p.text, (now, tl.y - edge * 2), (now, tl.bottom + edge * 2),
                         edge)  # fmt: skip

    # -- the therapist console ---------------------------------------------------------
    def console_signals(self, snap: Mapping[str, Any]) -> list[tuple[str, str, str, float, float]]:
        """What the therapist console trends live: the muscle activity (counts RMS) and the
        decoder's confidence in the class it decodes."""
        out = []
        act = snap.get("activation")
        if isinstance(act, int | float) and math.isfinite(float(act)):
            out.append(("Muscle activity", "", "counts RMS", float(act), 0.0))
        conf = snap.get("confidence")
        if isinstance(conf, int | float) and math.isfinite(float(conf)):
            out.append(("Decoder confidence", "", "", float(conf), 0.0))
        return out

    def draw_console(self, surface: Any, rect: Any, snapshot: Mapping[str, Any],
                     font: Any) -> None:  # fmt: skip
        """The therapist's part (snapshot ``therapist``) in ``rect`` of the console: the
        decoded class and its probabilities, every channel's EMG, and the tracking of q_d
        by the wrist and the elbow, with ``font``'s size."""
        import pygame

        p = self.kit.palette
        th = snapshot.get("therapist") or {}
        line = font.get_linesize()
        pygame.draw.rect(surface, p.panel, rect, border_radius=4)
        x, y = rect.x + line // 3, rect.y + line // 6
        label = int(snapshot.get("label") or 0)
        conf = float(snapshot.get("confidence") or 0.0)
        proba = th.get("proba") or []
        words = f"Decoded: {CLASS_NAMES[label]} ({conf:.0%})"
        if len(proba) == 3:
            words += " · " + ", ".join(
                f"{n} {float(v):.0%}" for n, v in zip(CLASS_NAMES, proba, strict=True)
            )
        words += f" · controller {th.get('controller', '')}"
        img = render_text(font, fit_text(font, words, rect.width - line), class_colour(label, p))
        surface.blit(img, (x, y))
        y += line + line // 4
        rest = rect.bottom - y - line // 3
        emg_h = rest * 3 // 5
        self._traces(surface, pygame.Rect(rect.x + 4, y + line, rect.width - 8, emg_h - line),
                     th.get("emg") or [], p)  # fmt: skip
        surface.blit(render_text(font, "EMG, every channel", p.dim), (x, y))
        y += emg_h + line // 4
        track = pygame.Rect(rect.x + 4, y + line, rect.width - 8, rect.bottom - y - line - 4)
        surface.blit(
            render_text(font, fit_text(font, "Tracking: q_d (grey), wrist (blue), elbow "
                                             "(orange), rad", rect.width - line), p.dim),
            (x, y),
        )  # fmt: skip
        self._tracking(surface, track, th.get("plot") or [], p)

    @staticmethod
    def _traces(surface: Any, area: Any, emg: list[Any], p: Palette) -> None:
        import pygame

        if area.height < 8 or not emg:
            return
        lane = area.height / len(emg)
        for i, ch in enumerate(emg):
            if len(ch) < 2:
                continue
            mid = area.y + lane * (i + 0.5)
            pts = [
                (
                    area.x + area.width * k / (len(ch) - 1),
                    mid - max(-1.0, min(1.0, float(v) / 60.0)) * lane * 0.45,
                )
                for k, v in enumerate(ch)
                if math.isfinite(float(v))
            ]
            if len(pts) >= 2:
                pygame.draw.lines(surface, p.good, False, pts, 1)

    @staticmethod
    def _tracking(surface: Any, pa: Any, plot: list[Any], p: Palette) -> None:
        import pygame

        if pa.height < 8 or len(plot) < 2:
            return
        pygame.draw.line(surface, p.grid, (pa.x, pa.centery), (pa.right, pa.centery))
        t0, t1 = plot[0][0], plot[-1][0]
        span = max(t1 - t0, 1e-6)
        for idx, colour in ((1, p.dim), (2, p.good), (3, p.accent)):
            pts = [
                (
                    pa.x + pa.width * (q[0] - t0) / span,
                    pa.centery - max(-1.3, min(1.3, float(q[idx]))) / 1.3 * pa.height * 0.45,
                )
                for q in plot
                if math.isfinite(float(q[idx]))
            ]
            if len(pts) >= 2:
                pygame.draw.lines(surface, colour, False, pts, 2)

    # -- the instruction screen ---------------------------------------------------------
    instructions = (
        "Your arm is moved by the exoskeleton when your muscles ask for it.",
        "First the game learns your muscles: rest, bend your wrist (flex) and stretch it "
        "(extend) when asked.",
        "Then, when a blue cue reaches the line, flex; at an orange cue, extend. Rest in between.",
        "A quick, correct movement scores most points.",
    )
    controls = (
        "With the EMG sensors: tense the muscles as asked.",
        "Keyboard: hold F to flex, E to extend.",
        "Gamepad: the left trigger flexes, the right trigger extends.",
    )

    def draw_demo(self, surface: Any, t: float) -> None:
        """An animated example at ``t`` s: cues slide to the line, the arm flexes at a blue
        cue and extends at an orange one, the activity bar rising with each movement."""
        import pygame

        p = self.kit.palette
        w, h = surface.get_size()
        surface.fill(p.panel)
        period = 6.0
        k = t % period
        # two cues per period: flex at 1.5 s, extend at 4.5 s
        tl = pygame.Rect(int(0.08 * w), int(0.1 * h), int(0.84 * w), int(0.14 * h))
        pygame.draw.rect(surface, p.bg, tl)
        now_x = tl.x + tl.width // 3
        speed = tl.width / 6.0
        for onset, cls in ((1.5, 1), (4.5, 2), (7.5, 1), (10.5, 2)):
            x0 = now_x + int((onset - k) * speed)
            r = pygame.Rect(x0, tl.y + 4, int(1.2 * speed), tl.height - 8).clip(tl)
            if r.width > 0:
                pygame.draw.rect(surface, class_colour(cls, p), r)
        pygame.draw.line(surface, p.text, (now_x, tl.y - 4), (now_x, tl.bottom + 4), 3)
        active = 1 if 1.5 <= k < 2.7 else 2 if 4.5 <= k < 5.7 else 0
        target = {0: 0.0, 1: 0.9, 2: -0.6}[active]
        shoulder = (int(0.2 * w), int(0.65 * h))
        elbow = (int(0.45 * w), int(0.65 * h))
        fore = int(0.25 * w)
        pygame.draw.line(surface, p.text, shoulder, elbow, max(3, h // 30))
        wx = elbow[0] + fore * math.cos(0.3)
        wy = elbow[1] - fore * math.sin(0.3)
        pygame.draw.line(surface, p.text, elbow, (int(wx), int(wy)), max(3, h // 30))
        hand = int(0.1 * w)
        a = 0.3 + target
        pygame.draw.line(surface, class_colour(active, p) if active else p.text, (int(wx), int(wy)),
                         (int(wx + hand * math.cos(a)), int(wy - hand * math.sin(a))),
                         max(3, h // 30))  # fmt: skip
        bar = pygame.Rect(int(0.08 * w), int(0.88 * h), int(0.5 * w), int(0.05 * h))
        pygame.draw.rect(surface, p.bg, bar)
        level = 0.85 if active else 0.08
        pygame.draw.rect(surface, p.good, (bar.x, bar.y, int(bar.width * level), bar.height))
