"""Tunnels view: two scrolling torque tunnels with coins and cursors (pygame drawing only).

Layout (any window size, laid out for 1280×720): the MCP tunnel in the upper
half, the PIP tunnel in the lower half. Time runs right to left past a fixed
cursor column at 30 % of the width at ``scroll_px_s`` pixels per second (for a
1280 px wide window, proportionally for others, so the seconds shown ahead stay the same); the
part right of the column is the tunnel ahead (the task on its current cycle),
the part left of it the tunnel just travelled. Each cursor's opacity follows
its joint's visibility (transparency channel). A small panel at the top right,
in the score bar, shows the live adaptation values (amplitude, frequency, gain
and visibility per joint). Text and margins scale with the window height.

Sound: when the snapshot's ``coin`` counter grows the view plays
``assets/tunnels/coin.wav``. The mixer is initialised lazily and any failure
(no audio device, the dummy driver refusing) silences the view instead of
raising.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pygame

COIN_WAV = Path(__file__).resolve().parents[2] / "assets" / "tunnels" / "coin.wav"

BG = (18, 22, 30)
PANEL = (28, 34, 46)
TUNNEL = (52, 84, 120)
WALL = (140, 190, 240)
CENTRE = (90, 120, 150)
COIN = (250, 205, 60)
CURSOR = (255, 110, 90)
TEXT = (225, 230, 240)
DIM = (140, 150, 165)
WARN = (255, 170, 60)
CURSOR_X = 0.30


class TunnelsView:
    """Draws a tunnels snapshot (see :meth:`levels.tunnels.model.TunnelsLevel.snapshot`)."""

    def __init__(self, config: Any) -> None:
        self.scroll_1280 = float(getattr(config, "scroll_px_s", 160.0))  # px/s at 1280 px wide
        self.scroll = self.scroll_1280
        self._fonts: dict[int, Any] = {}
        self._coin_seen: int | None = None
        self._sound: Any = None
        self._sound_failed = False
        self._overlay: Any = None
        self._unit = 1.0
        self.sounds_played = 0

    # -- resources -----------------------------------------------------------
    def _font(self, size: int):
        """The default font at ``size`` px for a 720 px high window, scaled to this one."""
        size = max(10, int(size * self._unit))
        f = self._fonts.get(size)
        if f is None:
            if not pygame.font.get_init():
                pygame.font.init()
            f = self._fonts[size] = pygame.font.Font(None, size)
        return f

    def _play_coin(self) -> None:
        if self._sound_failed:
            return
        try:
            if self._sound is None:
                if not pygame.mixer.get_init():
                    pygame.mixer.init()
                self._sound = pygame.mixer.Sound(str(COIN_WAV))
            self._sound.play()
            self.sounds_played += 1
        except (pygame.error, OSError, FileNotFoundError):
            self._sound_failed = True  # no audio here: stay silent

    # -- drawing ---------------------------------------------------------------
    def draw(self, surface: Any, snapshot: Mapping[str, Any], alpha: float) -> None:
        w, h = surface.get_size()
        surface.fill(BG)
        coin = int(snapshot.get("coin", 0))
        if self._coin_seen is not None and coin > self._coin_seen:
            self._play_coin()
        self._coin_seen = coin
        adapt = snapshot.get("adapt") or {}
        vis = adapt.get("transparency") or [1.0, 1.0]
        u = self._unit = h / 720.0  # layout unit: sizes are set for 720 px of height
        self.scroll = self.scroll_1280 * w / 1280.0  # the same seconds ahead at any width
        top = int(60 * u)
        bottom = h - int(40 * u)
        panel_h = (bottom - top) // 2
        lo, hi = snapshot.get("torque_range", (-0.1, 0.3))
        cx = int(w * CURSOR_X)
        if self._overlay is None or self._overlay.get_size() != (w, h):
            self._overlay = pygame.Surface((w, h), pygame.SRCALPHA)
        overlay = self._overlay
        overlay.fill((0, 0, 0, 0))
        for j, name in enumerate(snapshot.get("joints", ("mcp", "pip"))):
            y0 = top + j * panel_h
            rect = pygame.Rect(0, y0 + 4, w, panel_h - 8)
            pygame.draw.rect(surface, PANEL, rect)

            def ypx(v: float, rect=rect) -> int:
                f = (v - lo) / (hi - lo) if hi > lo else 0.5
                return int(rect.bottom - f * rect.height)

            self._draw_tunnel(surface, snapshot, j, cx, w, ypx)
            self._draw_cursor(overlay, snapshot, j, cx, ypx, float(vis[j] if j < len(vis) else 1))
            label = self._font(26).render(name.upper(), True, DIM)
            surface.blit(label, (10, rect.top + 6))
        surface.blit(overlay, (0, 0))
        pygame.draw.line(surface, DIM, (cx, top), (cx, bottom), 1)
        self._draw_hud(surface, snapshot, w, h)
        self._draw_adapt(surface, adapt, w, h)

    def _draw_tunnel(self, surface, snap, j: int, cx: int, w: int, ypx) -> None:
        upper: list[tuple[int, int]] = []
        lower: list[tuple[int, int]] = []
        centre: list[tuple[int, int]] = []
        hist = snap.get("history") or []
        hdt = float(snap.get("history_dt", 1 / 60))
        n = len(hist)
        for i, rec in enumerate(hist):
            x = cx - int((n - 1 - i) * hdt * self.scroll)
            if x < -5:
                continue
            yd, width = rec[j], rec[4]
            upper.append((x, ypx(yd + width)))
            lower.append((x, ypx(yd - width)))
            centre.append((x, ypx(yd)))
        for t_ahead, yd_pair, width in zip(
            snap.get("ahead_t") or [],
            snap.get("ahead") or [],
            snap.get("ahead_width") or [],
            strict=False,
        ):
            x = cx + int(t_ahead * self.scroll)
            if x > w + 5:
                break
            yd = yd_pair[j]
            upper.append((x, ypx(yd + width)))
            lower.append((x, ypx(yd - width)))
            centre.append((x, ypx(yd)))
        if len(upper) >= 2:
            pygame.draw.polygon(surface, TUNNEL, upper + lower[::-1])
            pygame.draw.lines(surface, WALL, False, upper, 2)
            pygame.draw.lines(surface, WALL, False, lower, 2)
            pygame.draw.lines(surface, CENTRE, False, centre, 1)
        # coins ahead, on the centre line
        ahead_t = snap.get("ahead_t") or []
        ahead = snap.get("ahead") or []
        if len(ahead_t) >= 2:
            step = ahead_t[1] - ahead_t[0]
            for joint, d in snap.get("coins_ahead") or []:
                if joint != j or step <= 0:
                    continue
                k = min(int(d / step), len(ahead) - 1)
                x = cx + int(d * self.scroll)
                r = max(3, int(9 * self._unit))
                pygame.draw.circle(surface, COIN, (x, ypx(ahead[k][j])), r)
                pygame.draw.circle(surface, (180, 140, 20), (x, ypx(ahead[k][j])), r, 2)

    def _draw_cursor(self, overlay, snap, j: int, cx: int, ypx, visibility: float) -> None:
        a = int(255 * max(0.0, min(1.0, visibility)))
        if a <= 0:
            return
        hist = snap.get("history") or []
        hdt = float(snap.get("history_dt", 1 / 60))
        n = len(hist)
        trail = [
            (cx - int((n - 1 - i) * hdt * self.scroll), ypx(rec[2 + j]))
            for i, rec in enumerate(hist[-90:], start=max(0, n - 90))
        ]
        if len(trail) >= 2:
            pygame.draw.lines(overlay, (*CURSOR, a // 2), False, trail, 2)
        y = snap.get("y") or [0.0, 0.0]
        pygame.draw.circle(overlay, (*CURSOR, a), (cx, ypx(y[j])), max(3, int(10 * self._unit)))

    def _draw_hud(self, surface, snap, w: int, h: int) -> None:
        u = self._unit
        f = self._font(34)
        small = self._font(24)
        score = f"score {snap.get('run_score', 0.0):6.1f}"
        best = f"best {snap.get('best', 0.0):6.1f}"
        if snap.get("protocol") == "evaluation":
            t_text = f"trials left {int(snap.get('remaining_s', 0))}"
        else:
            rem = float(snap.get("remaining_s", 0.0))
            t_text = f"time left {int(rem // 60):d}:{int(rem % 60):02d}"
        x = 10
        for text in (score, best, f"coins {snap.get('run_coins', 0)}", t_text):
            img = f.render(text, True, TEXT)
            surface.blit(img, (x, int(14 * u)))
            x += img.get_width() + int(40 * u)
        run_text = f"run {snap.get('run', 0)}  survived {snap.get('survival_s', 0.0):5.1f} s"
        surface.blit(small.render(run_text, True, DIM), (10, h - int(30 * u)))
        state = snap.get("state")
        msg = None
        if snap.get("paused"):
            pass  # the app shell draws the pause banner and its reason
        elif state == "rest":
            msg = (
                f"get ready: run {int(snap.get('run', 0)) + 1} in {snap.get('countdown', 0):.1f} s"
            )
        elif state == "done":
            msg = "session complete"
        if msg:
            img = self._font(44).render(msg, True, WARN)
            surface.blit(img, img.get_rect(center=(w // 2, h // 2)))
        if not snap.get("valid", True) and state == "run":
            img = small.render("no valid torque data", True, WARN)
            surface.blit(img, (w - img.get_width() - 10, h - int(30 * u)))

    def _draw_adapt(self, surface, adapt: Mapping[str, Any], w: int, h: int) -> None:
        diff = adapt.get("difficulty") or []
        gain = adapt.get("assistance") or []
        vis = adapt.get("transparency") or []
        if len(diff) < 2:
            return
        small = self._font(19)

        def gtext(g: float) -> str:
            return f"aug {-g:.2f}" if g < 0 else f"{g:.2f}"

        lines = [
            f"amplitude r0 {diff[0]:.2f}   frequency {diff[1]:.2f} rad/s",
            "gain  "
            + "  ".join(f"{n} {gtext(g)}" for n, g in zip(("mcp", "pip"), gain, strict=False)),
            "visibility  "
            + "  ".join(f"{n} {v:.2f}" for n, v in zip(("mcp", "pip"), vis, strict=False)),
        ]
        # top right, in the score bar: never over a tunnel
        step = int(19 * self._unit)
        y = max(1, (int(60 * self._unit) - step * len(lines)) // 2)
        for line in lines:
            img = small.render(line, True, DIM)
            surface.blit(img, (w - img.get_width() - 10, y))
            y += step
