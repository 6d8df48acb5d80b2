"""Tunnels view: two scrolling torque tunnels with coins and cursors (pygame drawing only).

Layout (any window size, laid out for 1280×720): the knuckle (MCP) tunnel in
the upper lane, the middle-joint (PIP) tunnel in the lower one. Time runs
right to left past a fixed cursor column at 30 % of the width at
``scroll_px_s`` pixels per second (for a 1280 px wide window, proportionally
for others, so the seconds shown ahead stay the same); the part right of the
column is the tunnel ahead (the task on its current cycle), the part left of
it the tunnel just travelled. Each cursor's opacity follows its joint's
visibility (transparency channel). Text and margins scale with the window
height.

What the subject sees is plain words: the lanes are named after the joints
in everyday terms, and the score and time are the HUD's (:meth:`status`
gives them, so there is one source of truth). The adaptation values
(amplitude, frequency, gain, visibility) are the therapist's and are shown in
the therapist console, not here. When a run ends on a wall the view says so
(and which run, how long, how many coins), with a 3-2-1 countdown to the next
run.

Frame cost: the background, lanes, labels and cursor column are pre-rendered
into one opaque layer per window size and palette; alpha is drawn only where
it is needed (a faded cursor dot, on a small cached image of its size; its
trail is the accent blended over the tunnel colour, drawn opaque); text
images are cached. See ``bench/frame.py``.

Sounds (:class:`levels.view.Sounds`, silent without audio): ``coin`` when the
snapshot's ``coin`` counter grows, ``start`` when a run starts, ``miss`` when
a run ends on a wall.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pygame

from levels.view import SOUND_FILES, STANDARD, Palette, ViewKit

COIN_WAV = SOUND_FILES["coin"]

# the standard palette's colours by the names this view and its tests use
PANEL = STANDARD.panel
TUNNEL = STANDARD.tunnel
COIN = STANDARD.coin
TEXT = STANDARD.text
DIM = STANDARD.dim
CURSOR_X = 0.30
FILL_STEP_PX = 24.0  # tunnel fill resolution at 1280 px wide
GO_S = 0.6  # "Go!" is shown for the first 0.6 s of a run
TRAIL_POINTS = 90  # the cursor's trail: the last 1.5 s at the 60 Hz history rate

#: the joints in the subject's words (the therapist console keeps MCP and PIP)
JOINT_WORDS = {"mcp": "Knuckle", "pip": "Middle finger joint"}


def _coin_edge(p: Palette) -> tuple[int, int, int]:
    return tuple(int(c * 0.7) for c in p.coin)  # type: ignore[return-value]


class TunnelsView:
    """Draws a tunnels snapshot (see :meth:`levels.tunnels.model.TunnelsLevel.snapshot`)."""

    def __init__(self, config: Any) -> None:
        self.scroll_1280 = float(getattr(config, "scroll_px_s", 160.0))  # px/s at 1280 px wide
        self.scroll = self.scroll_1280
        self.kit = ViewKit()
        self._coin_seen: int | None = None
        self._state_seen: str | None = None
        self._runs_seen: int | None = None
        self._unit = 1.0
        self._text_unit = 1.0
        #: the rest between runs, s: a 3-2-1 only when it lasts 3 s or more
        self.rest_s = float(getattr(config, "rest_s", 3.0))
        self._dot: dict[tuple[int, int, tuple[int, int, int]], Any] = {}
        self._box: dict[tuple[int, int], Any] = {}

    # -- theme and sounds ------------------------------------------------------
    def set_palette(self, palette: Palette) -> None:
        self.kit.set_palette(palette)

    def set_text_scale(self, factor: float) -> None:
        self.kit.set_text_scale(factor)

    @property
    def sounds_played(self) -> int:
        return self.kit.sounds.played.get("coin", 0)

    @property
    def _sound_failed(self) -> bool:
        return self.kit.sounds.failed

    @property
    def _sound(self) -> Any:
        return self.kit.sounds._loaded.get("coin")

    @_sound.setter
    def _sound(self, sound: Any) -> None:  # tests hand in a fake coin sound
        self.kit.sounds._loaded["coin"] = sound

    def _sounds_for(self, snap: Mapping[str, Any]) -> None:
        sounds = self.kit.sounds
        coin = int(snap.get("coin", 0))
        if self._coin_seen is not None and coin > self._coin_seen:
            sounds.play("coin")
        self._coin_seen = coin
        state = snap.get("state")
        if self._state_seen == "rest" and state == "run":
            sounds.play("start")
        self._state_seen = state
        runs = int(snap.get("runs_done", 0))
        last = snap.get("last_run") or {}
        if self._runs_seen is not None and runs > self._runs_seen and last.get("reason") == "wall":
            sounds.play("miss")
        self._runs_seen = runs

    # -- layout ------------------------------------------------------------------
    def lanes(self, size: tuple[int, int]) -> list[Any]:
        """The two lane rectangles (knuckle above, middle joint below) for a ``size`` window."""
        w, h = size
        u = h / 720.0
        top = int(16 * u)
        bottom = h - int(16 * u)
        lane_h = (bottom - top) // 2
        gap = max(2, int(6 * u))
        return [pygame.Rect(0, top + j * lane_h + gap, w, lane_h - 2 * gap) for j in range(2)]

    def _draw_static(
        self, surface: Any, size: tuple[int, int], joints: tuple[str, ...], avoid: Any = None
    ) -> None:
        """Background, lanes, their labels and the cursor column; a label that the
        message box ``avoid`` (a rect, or None) would cover is left out.

        Each pixel is written once by a fill (background strips, then the
        lanes): on this kind of machine that is cheaper than blitting a
        pre-rendered full-window layer (0.6 ms against 0.9 ms at 1280×720,
        measured); the labels are cached text images.
        """
        p = self.kit.palette
        w, h = size
        lanes = self.lanes(size)
        y = 0
        for rect in lanes:
            if rect.top > y:
                surface.fill(p.bg, (0, y, w, rect.top - y))
            surface.fill(p.panel, rect)
            y = rect.bottom
        if y < h:
            surface.fill(p.bg, (0, y, w, h - y))
        cx = int(w * CURSOR_X)
        for j, rect in enumerate(lanes):
            name = joints[j] if j < len(joints) else ""
            label = self.kit.text.render(JOINT_WORDS.get(name, name.title()), self._px(22), p.dim)
            at = label.get_rect(topleft=(int(10 * self._unit), rect.top + int(4 * self._unit)))
            if avoid is None or not at.colliderect(avoid):
                surface.blit(label, at)
        pygame.draw.line(surface, p.dim, (cx, lanes[0].top), (cx, lanes[-1].bottom), 1)

    def _px(self, size_720: float) -> int:
        """A text size given for a 1280×720 window, scaled to this one and the user's text
        size (``kit.scale``)."""
        return max(9, round(size_720 * self._text_unit))

    # -- drawing ---------------------------------------------------------------
    def draw(self, surface: Any, snapshot: Mapping[str, Any], alpha: float) -> None:
        w, h = surface.get_size()
        self._sounds_for(snapshot)
        p = self.kit.palette
        adapt = snapshot.get("adapt") or {}
        vis = adapt.get("transparency") or [1.0, 1.0]
        self._unit = h / 720.0  # layout unit: sizes are set for 720 px of height
        self._text_unit = self.kit.scale((w, h))  # text: the window and the text size
        self.scroll = self.scroll_1280 * w / 1280.0  # the same seconds ahead at any width
        joints = tuple(snapshot.get("joints", ("mcp", "pip")))
        messages = self._messages(snapshot, p)
        box = self._box_rect(messages, w, h) if messages else None
        self._draw_static(surface, (w, h), joints, avoid=box)
        lo, hi = snapshot.get("torque_range", (-0.1, 0.3))
        cx = int(w * CURSOR_X)
        hist = np.asarray(snapshot.get("history") or np.zeros((0, 5)), dtype=float)
        if hist.ndim != 2 or hist.shape[1] < 5:
            hist = np.zeros((0, 5))
        hdt = float(snapshot.get("history_dt", 1 / 60))
        # history x: newest at the cursor column, older to the left (one record per hdt s)
        hist_x = cx - (len(hist) - 1 - np.arange(len(hist))) * hdt * self.scroll
        on_screen = hist_x >= -10
        hist, hist_x = hist[on_screen], hist_x[on_screen]
        ahead_t = np.asarray(snapshot.get("ahead_t") or [], dtype=float)
        ahead = np.asarray(snapshot.get("ahead") or np.zeros((0, 2)), dtype=float)
        ahead_w = np.asarray(snapshot.get("ahead_width") or [], dtype=float)
        n_ahead = min(len(ahead_t), len(ahead), len(ahead_w))
        ahead_x = cx + ahead_t[:n_ahead] * self.scroll
        keep = ahead_x <= w + 40
        if n_ahead and not keep.all():
            keep[int(np.argmin(keep))] = True  # one point past the edge closes the shape
        ahead, ahead_w, ahead_x = ahead[:n_ahead][keep], ahead_w[:n_ahead][keep], ahead_x[keep]
        xs = np.concatenate([hist_x, ahead_x])
        for j, rect in enumerate(self.lanes((w, h))):
            if j >= len(joints):
                break
            span = hi - lo
            scale = rect.height / span if span > 0 and math.isfinite(span) else 0.0
            base = rect.bottom + (lo * scale if scale else -0.5 * rect.height)

            def ypx(v, base=base, scale=scale, rect=rect):
                """Torque (N·m, scalar or array) to pixel rows, clamped near the lane."""
                y = base - np.asarray(v, dtype=float) * scale
                y = np.nan_to_num(y, nan=rect.centery, posinf=rect.bottom, neginf=rect.top)
                return np.clip(y, rect.top - 0.05 * rect.height, rect.bottom + 0.05 * rect.height)

            clip = surface.get_clip()
            surface.set_clip(rect.clip(clip))
            yd = np.concatenate([hist[:, j], ahead[:, j] if ahead.size else np.zeros(0)])
            half = np.concatenate([hist[:, 4], ahead_w])
            # one conversion for the centre, both walls and the trail
            rows = ypx(np.concatenate([yd, yd + half, yd - half, hist[:, 2 + j]]))
            m = len(yd)
            yc, yu, yl, y_hist = rows[:m], rows[m : 2 * m], rows[2 * m : 3 * m], rows[3 * m :]
            self._draw_tunnel(surface, snapshot, j, cx, xs, yc, yu, yl, ypx, p)
            vis_j = float(vis[j]) if j < len(vis) else 1.0
            self._draw_cursor(surface, snapshot, j, cx, hist_x, y_hist, ypx, vis_j, p)
            surface.set_clip(clip)
        if messages:
            self._draw_box(surface, messages, w, h, p)
        if not snapshot.get("valid", True) and snapshot.get("state") == "run":
            img = self.kit.text.render("No signal from the finger device", self._px(24), p.warn)
            surface.blit(img, (w - img.get_width() - 10, h - img.get_height() - 4))

    def _draw_tunnel(self, surface, snap, j, cx, xs, yc, yu, yl, ypx, p: Palette) -> None:
        """The tunnel's inside, walls and centre line through the points ``xs`` (px)."""
        if len(xs) >= 2:
            x = xs.astype(int)
            upper = np.column_stack([x, yu.astype(int)])
            lower = np.column_stack([x, yl.astype(int)])
            # fill through points FILL_STEP_PX apart (the walls, drawn over it at full
            # resolution, hide the difference): a fill costs more with every point
            step = max(8.0, FILL_STEP_PX * self.scroll / max(self.scroll_1280, 1e-9))
            grid = np.arange(xs[0], xs[-1] + step, step)
            grid[-1] = min(grid[-1], xs[-1])
            gu, gl = np.interp(grid, xs, yu), np.interp(grid, xs, yl)
            shape = np.concatenate(
                [np.column_stack([grid, gu]), np.column_stack([grid, gl])[::-1]]
            ).astype(int)
            pygame.draw.polygon(surface, p.tunnel, shape.tolist())
            thick = max(2, int(2 * self._unit))
            pygame.draw.lines(surface, p.wall, False, upper.tolist(), thick)
            pygame.draw.lines(surface, p.wall, False, lower.tolist(), thick)
            centre = np.column_stack([x, yc.astype(int)])
            pygame.draw.lines(surface, p.line, False, centre.tolist(), 1)
        # coins ahead, on the centre line
        ahead_t = snap.get("ahead_t") or []
        ahead = snap.get("ahead") or []
        if len(ahead_t) >= 2:
            step = ahead_t[1] - ahead_t[0]
            r = max(5, int(9 * self._unit))
            edge = _coin_edge(p)
            for joint, d in snap.get("coins_ahead") or []:
                if joint != j or step <= 0:
                    continue
                k = min(int(d / step), len(ahead) - 1)
                pos = (cx + int(d * self.scroll), int(ypx(ahead[k][j])))
                pygame.draw.circle(surface, p.coin, pos, r)
                pygame.draw.circle(surface, edge, pos, r, 2)

    def _dot_image(self, r: int, a: int, colour: tuple[int, int, int]) -> Any:
        """A cursor dot of radius ``r`` at opacity ``a`` (0..255), cached (alpha quantised)."""
        a = min(255, max(0, a)) // 8 * 8 if a < 255 else 255
        key = (r, a, colour)
        img = self._dot.get(key)
        if img is None:
            if len(self._dot) > 128:
                self._dot.clear()
            img = pygame.Surface((2 * r + 2, 2 * r + 2), pygame.SRCALPHA)
            pygame.draw.circle(img, (*colour, a), (r + 1, r + 1), r)
            self._dot[key] = img
        return img

    def _draw_cursor(self, surface, snap, j, cx, hist_x, hist_y, ypx, visibility, p) -> None:
        """The joint's torque dot at the cursor column and its trail, at ``visibility`` opacity."""
        if not math.isfinite(visibility):
            visibility = 1.0
        a = int(255 * max(0.0, min(1.0, visibility)))
        if a <= 0:
            return
        trail = np.column_stack([hist_x[-TRAIL_POINTS:], hist_y[-TRAIL_POINTS:]]).astype(int)
        if len(trail) >= 2:
            # the trail runs inside the tunnel: its colour is the accent blended over the
            # tunnel's at half the dot's opacity, drawn opaque (no alpha surface needed)
            f = 0.5 * a / 255.0 if a < 250 else 1.0
            colour = tuple(
                int(c * f + t * (1.0 - f)) for c, t in zip(p.accent, p.tunnel, strict=True)
            )
            pygame.draw.lines(surface, colour, False, trail.tolist(), 2)
        y = snap.get("y") or [0.0, 0.0]
        r = max(5, int(10 * self._unit))
        cy = int(ypx(y[j] if j < len(y) else 0.0))
        if a >= 255:
            pygame.draw.circle(surface, p.accent, (cx, cy), r)
        else:
            surface.blit(self._dot_image(r, a, p.accent), (cx - r - 1, cy - r - 1))

    # -- words for the subject ---------------------------------------------------
    def status(self, snap: Mapping[str, Any]) -> dict[str, str]:
        """The HUD's score and time text for this snapshot: the one place they are shown.

        ``score``: this run's score and the best run's (G2: seconds survived +
        coins), with this run's coins; ``time``: the training time left, or
        the evaluation trials left.
        """
        run_score = _num(snap.get("run_score"))
        best = _num(snap.get("best", snap.get("score")))
        coins = int(_num(snap.get("run_coins")))
        score = f"This run {run_score:.1f}  ·  Coins {coins}  ·  Best {best:.1f}"
        if snap.get("protocol") == "evaluation":
            time_text = f"Trials left {int(_num(snap.get('remaining_s')))}"
        else:
            left = _num(snap.get("remaining_s", snap.get("session_left_s")))
            time_text = f"Time left {int(left // 60):d}:{int(left % 60):02d}"
        return {"score": score, "time": time_text}

    def _messages(self, snap, p: Palette) -> list[tuple[str, int, tuple[int, int, int]]]:
        """The lines of the centred message box (text, size px, colour); none in play."""
        state = snap.get("state")
        big, small = self._px(40), self._px(24)
        lines: list[tuple[str, int, tuple[int, int, int]]] = []
        if snap.get("paused"):
            pass  # the app shell draws the pause banner and its reason
        elif state == "rest":
            last = snap.get("last_run") or {}
            if last and int(snap.get("runs_done", 0)) > 0:
                if last.get("reason") == "wall":
                    lines.append(("You touched the wall", big, p.warn))
                else:
                    lines.append(("Run complete: well done!", big, p.good))
                lines.append(
                    (
                        f"Run {int(last.get('run', 0))}: {_num(last.get('survival_s')):.1f} s, "
                        f"{int(_num(last.get('coins')))} coins, "
                        f"score {_num(last.get('score')):.1f}",
                        small,
                        p.text,
                    )
                )
                if self.rest_s >= 3.0:
                    lines.append(("Next run in", small, p.dim))
            elif self.rest_s >= 3.0:
                lines.append(("Get ready", big, p.text))
            left = _num(snap.get("countdown"))
            count = math.ceil(left - 1e-9)
            if self.rest_s >= 3.0 and count > 0:  # the game's own 3-2-1 before every run
                lines.append((str(count), self._px(150), p.text))
            elif left > 0:  # a rest shorter than 3 s: no count that would start at 2
                lines.append(("Get ready…", self._px(60), p.text))
        elif state == "run" and _num(snap.get("survival_s")) < GO_S and self.counts_down:
            lines.append(("Go!", self._px(110), p.good))
        elif state == "done":
            lines.append(("Session complete", big, p.good))
        return lines

    def _box_rect(self, lines, w: int, h: int) -> Any:
        """Where :meth:`_draw_box` puts ``lines`` in a ``w``×``h`` window."""
        imgs = [self.kit.text.fit(t, px, c, int(w * 0.92)) for t, px, c in lines]
        pad = int(14 * self._unit) + 4
        bw = max(i.get_width() for i in imgs) + 2 * pad
        bh = sum(i.get_height() for i in imgs) + 2 * pad
        return pygame.Rect((w - bw) // 2, (h - bh) // 2, bw, bh)

    def _draw_box(self, surface, lines, w: int, h: int, p: Palette) -> None:
        """Centred lines of text on a dark translucent box (alpha only over the box)."""
        imgs = [self.kit.text.fit(t, px, c, int(w * 0.92)) for t, px, c in lines]
        pad = int(14 * self._unit) + 4
        bw = max(i.get_width() for i in imgs) + 2 * pad
        bh = sum(i.get_height() for i in imgs) + 2 * pad
        key = (bw, bh)
        box = self._box.get(key)
        if box is None:
            if len(self._box) > 16:
                self._box.clear()
            box = pygame.Surface(key, pygame.SRCALPHA)
            box.fill((*p.bg, 215))
            self._box[key] = box
        x0, y0 = (w - bw) // 2, (h - bh) // 2
        surface.blit(box, (x0, y0))
        y = y0 + pad
        for img in imgs:
            surface.blit(img, ((w - img.get_width()) // 2, y))
            y += img.get_height()

    # -- the instruction screen ---------------------------------------------------
    #: the rest before each run is this game's own 3-2-1 (the instruction screen adds none)
    counts_down = True
    controls = (
        "With the finger device: press with your knuckle and middle finger joint.",
        "Keyboard: W and S move the knuckle dot, the Up and Down arrows the other one.",
        "Gamepad: the left stick moves the knuckle dot, the right stick the other one.",
    )
    instructions = (
        "Keep each dot inside its tunnel by pressing with your finger.",
        "The tunnels move towards the dots; they get narrower the longer a run lasts.",
        "Collect the coins on the way. A run ends when a dot touches a wall.",
    )

    def draw_demo(self, surface: Any, t: float) -> None:
        """An animated example of a run at ``t`` s: a wavy tunnel, a following dot, coins."""
        p = self.kit.palette
        w, h = surface.get_size()
        surface.fill(p.panel)
        cx = int(w * CURSOR_X)
        speed = w / 4.0  # px/s: four seconds across the box
        amp, mid, half = 0.28 * h, 0.5 * h, 0.16 * h

        def centre(x: float) -> float:
            return mid - amp * math.sin(2 * math.pi * ((x - cx) / speed + t) / 3.0)

        xs = range(0, w + 8, 8)
        up = [(x, int(centre(x) - half)) for x in xs]
        lo = [(x, int(centre(x) + half)) for x in xs]
        pygame.draw.polygon(surface, p.tunnel, up + lo[::-1])
        pygame.draw.lines(surface, p.wall, False, up, 2)
        pygame.draw.lines(surface, p.wall, False, lo, 2)
        r = max(3, h // 18)
        phase = (t % 1.5) / 1.5  # a coin every 1.5 s arrives at the cursor
        for k in range(3):
            x = cx + int((k + 1 - phase) * 1.5 * speed)
            if x < w:
                pygame.draw.circle(surface, p.coin, (x, int(centre(x))), r)
        lag = 0.12 * half * math.sin(2 * math.pi * t / 2.3)  # the hand is never quite on it
        pygame.draw.circle(surface, p.accent, (cx, int(centre(cx) + lag)), r + 1)


def _num(v: Any) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return 0.0
    return f if math.isfinite(f) else 0.0
