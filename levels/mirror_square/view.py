"""Mirror-square view: both squares side by side, mirrored, with meters.

Left: the leading (healthy) hand H and its square; right: the following
(impaired) hand I and its square, mirrored about the centre line. The
leading hand's recent trace is drawn on its own side and, mirrored, on the
following side as the guide the following hand should trace, with a ghost
ring at the mirrored leading position. A vertical speed bar stands beside
each square (0..400 mm/s), and a symmetry meter at the bottom shows the
mirror error against the tolerance, with the words "In mirror" or "Follow
the ring" so the state never rests on colour alone.

What the subject sees is plain words. The score, laps, time in symmetry and
time left are the HUD's (:meth:`MirrorSquareView.status`); the dampings, the
condition, the sweep step and model notices are the therapist's (console and
overlay), not drawn here. Colours come from the shared palette
(:mod:`levels.view`): the following hand is sky blue when in symmetry and
vermillion when not (Okabe–Ito: distinct in hue and lightness for colour-blind
subjects), and in symmetry it also gets a ring. Text sizes scale with the
window (``min(w/1280, h/720)``) and every label is fitted to the space it has,
so nothing overlaps from 640×360 up.

pygame only; imported lazily by the level spec. Text images are cached per
distinct string, so a frame costs a few primitives and blits. Sound: the coin
chime on each lap of the following hand.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from levels.mirror_square.config import MirrorSquareConfig
from levels.mirror_square.geometry import layout
from levels.view import STANDARD, Palette, TextCache, ViewKit

# colours by the names this view and its tests use
SQUARE = (96, 102, 126)
TEXT = STANDARD.text
DIM = STANDARD.dim
SPEED_MAX = 400.0  # mm/s at the top of a speed bar (healthy peaks reach ~375)
TOL_RING = (60, 66, 90)
RECENT = 90  # trace points drawn bold: the last 1.5 s (the level keeps one per 4 ticks)

#: the two hands in the subject's words
LEAD, FOLLOW = "Leading hand", "Following hand"


class _Text:
    """Cached text of the shared font, keyed by (text, size, colour) (the results table uses it)."""

    def __init__(self) -> None:
        self.cache = TextCache()

    def render(self, text: str, size: int, colour: tuple[int, int, int]) -> Any:
        return self.cache.render(text, size, colour)


def _structure(p: Palette) -> tuple[tuple[int, int, int], tuple[int, int, int]]:
    """Square outline and tolerance-ring colours for a palette."""
    if p.name == STANDARD.name:
        return SQUARE, TOL_RING
    return p.dim, p.line


class MirrorSquareView:
    """Draws a :meth:`MirrorSquareLevel.snapshot` (see the module docstring)."""

    instructions = (
        "Move both handles around their squares at the same time, like a mirror.",
        "The leading hand goes clockwise; the following hand traces its mirror image.",
        "Keep the following hand inside the ring: the meter fills when you are in mirror.",
    )

    controls = (
        "With the handles: hold one in each hand and move them together.",
        "Mouse or left stick: the following hand follows the pointer (a soft spring).",
        "Keyboard (W A S D or the arrows) or right stick: the leading hand.",
    )

    def __init__(self, config: MirrorSquareConfig | None = None) -> None:
        self.config = config or MirrorSquareConfig()
        self.kit = ViewKit()
        self.text = self.kit.text
        self._prev: tuple[float, ...] | None = None
        self._cur: tuple[float, ...] | None = None
        self._cur_t = -1.0
        self._laps_seen: int | None = None

    def set_palette(self, palette: Palette) -> None:
        self.kit.set_palette(palette)

    def set_text_scale(self, factor: float) -> None:
        self.kit.set_text_scale(factor)

    def _positions(self, snap: Mapping[str, Any], alpha: float) -> tuple[float, ...]:
        h, i = snap["healthy"], snap["impaired"]
        cur = tuple(_num(v) for v in (h[0], h[1], i[0], i[1]))
        t = float(snap.get("t", 0.0))
        if t != self._cur_t:
            self._prev, self._cur, self._cur_t = self._cur, cur, t
        prev = self._prev or cur
        a = min(max(alpha, 0.0), 1.0)
        # interpolate between the last two snapshots drawn (render lags one step)
        return tuple(p + a * (c - p) for p, c in zip(prev, cur, strict=True))

    def status(self, snap: Mapping[str, Any]) -> dict[str, str]:
        """The HUD's score and time text: score, laps, time in symmetry; time left (m:ss)."""
        score = (
            f"Score {_num(snap.get('score')):.0f}  ·  Laps {int(_num(snap.get('laps')))}"
            f"  ·  In mirror {_num(snap.get('time_in_symmetry')):.0f} s"
        )
        left = time_left(snap)
        time_text = "" if left is None else f"Time left {int(left // 60)}:{int(left % 60):02d}"
        return {"score": score, "time": time_text}

    def draw(self, surface: Any, snapshot: Mapping[str, Any], alpha: float) -> None:
        import pygame

        p = self.kit.palette
        square_c, ring_c = _structure(p)
        w, h = surface.get_size()
        u = self.kit.scale((w, h))  # text and stroke unit: the window and the text size

        def px(size_720: float) -> int:
            return max(9, round(size_720 * u))

        laps = int(_num(snapshot.get("laps_impaired", snapshot.get("laps"))))
        if self._laps_seen is not None and laps > self._laps_seen:
            self.kit.sounds.play("coin")
        self._laps_seen = laps
        surface.fill(p.bg)
        a = float(snapshot.get("half_side_m", self.config.half_side_m))
        cxh, cxi, cy, scale = layout(w, h, a)
        hx, hy, ix, iy = self._positions(snapshot, alpha)

        def to_px(cx: float, x: float, y: float) -> tuple[int, int]:
            return int(cx + x * scale), int(cy - y * scale)

        stroke = max(2, round(3 * u))
        # mirror line, dashed, between the name row and the meter
        dash = max(6, round(16 * u))
        for y0 in range(int(0.06 * h), int(cy + 1.1 * a * scale), dash):
            pygame.draw.line(surface, p.line, (w // 2, y0), (w // 2, y0 + dash // 2), 1)
        # squares
        side = int(2 * a * scale)
        for cx in (cxh, cxi):
            rect = pygame.Rect(0, 0, side, side)
            rect.center = (int(cx), int(cy))
            pygame.draw.rect(surface, square_c, rect, stroke)
        # start corners and direction arrows (H clockwise, I counter-clockwise)
        corner = max(4, round(7 * u))
        pygame.draw.circle(surface, square_c, to_px(cxh, -a, -a), corner)
        pygame.draw.circle(surface, square_c, to_px(cxi, a, -a), corner)
        for cx, sx in ((cxh, -1.0), (cxi, 1.0)):
            tip = to_px(cx, sx * a, 0.1 * a)
            base_l = to_px(cx, sx * a - 0.06 * a, -0.05 * a)
            base_r = to_px(cx, sx * a + 0.06 * a, -0.05 * a)
            pygame.draw.polygon(surface, square_c, (tip, base_l, base_r))
        # the leading hand's trace on both sides: the guide for the following hand
        trace: Sequence[Sequence[float]] = snapshot.get("trace_healthy") or ()
        if len(trace) >= 2:
            recent = trace[-RECENT:]
            for side_cx, sx in ((cxh, 1.0), (cxi, -1.0)):
                pts = [to_px(side_cx, sx * q[0], q[1]) for q in trace]
                pygame.draw.lines(surface, p.trace_old, False, pts, 1)
                if len(recent) >= 2:
                    pts = [to_px(side_cx, sx * q[0], q[1]) for q in recent]
                    pygame.draw.lines(surface, p.guide, False, pts, stroke)
        sym = bool(snapshot.get("in_symmetry", False))
        tol_mm = _num(snapshot.get("symmetry_tol_mm", self.config.symmetry_tol_mm))
        tol_px = max(2, int(tol_mm / 1000.0 * scale))
        ghost = to_px(cxi, -hx, hy)
        pygame.draw.circle(surface, ring_c, ghost, tol_px, 1)
        handle = max(6, round(11 * u))
        pygame.draw.circle(surface, p.guide, ghost, max(5, round(9 * u)), 2)
        # handles: in symmetry the following hand turns "good" and gets a ring (not colour only)
        pygame.draw.circle(surface, p.guide, to_px(cxh, hx, hy), handle)
        follow = to_px(cxi, ix, iy)
        pygame.draw.circle(surface, p.good if sym else p.warn, follow, handle)
        if sym:
            pygame.draw.circle(surface, p.text, follow, handle + max(3, round(5 * u)), 2)
        # names above the squares, fitted to their half
        name_px = px(26)
        for cx, name, colour in ((cxh, LEAD, p.guide), (cxi, FOLLOW, p.good if sym else p.warn)):
            img = self.text.fit(name, name_px, colour, int(0.46 * w))
            y = int(cy - a * scale) - img.get_height() - max(4, round(10 * u))
            surface.blit(img, (int(cx) - img.get_width() // 2, max(0, y)))
        # speed bars beside the outer edges, labelled with a word (the numbers are the therapist's)
        bar_h = int(min(0.55 * h, 2.0 * a * scale))
        bar_w = max(8, round(14 * u))
        top = int(cy - bar_h / 2)
        gap = max(6, round(12 * u))
        for x0, speed, colour in (
            (int(cxh - a * scale) - gap - bar_w, snapshot.get("speed_healthy", 0.0), p.guide),
            (int(cxi + a * scale) + gap, snapshot.get("speed_impaired", 0.0), p.dim),
        ):
            pygame.draw.rect(surface, p.line, (x0, top, bar_w, bar_h), 1)
            frac = min(max(_num(speed) / SPEED_MAX, 0.0), 1.0)
            fill = int(frac * (bar_h - 2))
            pygame.draw.rect(surface, colour, (x0 + 1, top + bar_h - 1 - fill, bar_w - 2, fill))
            img = self.text.render("speed", px(18), p.dim)
            lx = min(max(x0 + bar_w // 2 - img.get_width() // 2, 2), w - img.get_width() - 2)
            # under the bar (above it the hands' names may reach over it in a narrow view)
            surface.blit(img, (lx, top + bar_h + max(2, round(4 * u))))
        # symmetry meter, centred below the squares, with its word
        err = _num(snapshot.get("mirror_error_mm", 0.0), math.inf)
        tol = max(_num(snapshot.get("symmetry_tol_mm", self.config.symmetry_tol_mm)), 1e-9)
        mw, mh = int(0.36 * w), max(8, round(16 * u))
        square_bottom = int(cy + a * scale)
        free = h - square_bottom
        label_px = px(22)
        word = "In mirror" if sym else "Follow the ring"
        word_img = self.text.fit(word, label_px, p.good if sym else p.warn, int(0.3 * w))
        my = square_bottom + max(0, (free - mh - word_img.get_height()) // 2)
        my = min(my, h - mh - 2)
        mx = (w - mw) // 2 + word_img.get_width() // 2
        mx = min(mx, w - mw - 4)
        pygame.draw.rect(surface, p.line, (mx, my, mw, mh), 1)
        frac = 1.0 - min(err / (3.0 * tol), 1.0) if math.isfinite(err) else 0.0
        pygame.draw.rect(
            surface, p.good if sym else p.warn, (mx + 1, my + 1, int((mw - 2) * frac), mh - 2)
        )
        tol_x = mx + int((mw - 2) * (1.0 - 1.0 / 3.0))
        pygame.draw.line(surface, p.text, (tol_x, my - 3), (tol_x, my + mh + 3), 1)
        surface.blit(
            word_img,
            (mx - word_img.get_width() - max(6, round(12 * u)),
             my + mh // 2 - word_img.get_height() // 2),
        )  # fmt: skip

    def draw_demo(self, surface: Any, t: float) -> None:
        """An animated example at ``t`` s: two hands circling their squares in mirror."""
        import pygame

        p = self.kit.palette
        w, h = surface.get_size()
        surface.fill(p.panel)
        side = int(min(0.36 * w, 0.7 * h))
        r = max(4, side // 16)
        frac = (t / 4.0) % 1.0  # one lap in 4 s
        for cx, sign, colour in ((w * 0.27, 1, p.guide), (w * 0.73, -1, p.good)):
            rect = pygame.Rect(0, 0, side, side)
            rect.center = (int(cx), h // 2)
            pygame.draw.rect(surface, p.dim, rect, 2)
            # along the perimeter from the bottom corner: clockwise on the left, mirrored right
            d = frac * 4.0
            k, f = int(d), d - int(d)
            corners = [(-1, -1), (-1, 1), (1, 1), (1, -1), (-1, -1)]
            (x0, y0), (x1, y1) = corners[k], corners[k + 1]
            x, y = x0 + f * (x1 - x0), y0 + f * (y1 - y0)
            pos = (int(cx + sign * x * side / 2), int(h / 2 - y * side / 2))
            pygame.draw.circle(surface, colour, pos, r)
        pygame.draw.line(surface, p.line, (w // 2, 4), (w // 2, h - 4), 1)


def time_left(snap: Mapping[str, Any]) -> float | None:
    """Seconds left (>= 0): the trial duration minus ``t``, capped by the session's end."""
    left: float | None = None
    duration = snap.get("duration")
    if isinstance(duration, int | float) and math.isfinite(duration):
        left = max(0.0, float(duration) - _num(snap.get("t")))
    session_left = snap.get("session_left_s")
    if isinstance(session_left, int | float) and math.isfinite(session_left):
        left = float(session_left) if left is None else min(left, float(session_left))
    return left


def _num(v: Any, default: float = 0.0) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return default
    return f if math.isfinite(f) else default


def comparison_rows(sessions: Sequence[Mapping[str, Any]]) -> list[tuple[str, list[str]]]:
    """Latest mirror-square metrics per training condition, side by side.

    ``sessions`` are session dicts with a ``metrics`` mapping (e.g. from
    ``SessionStore.list_sessions``), oldest first. Returns ``[("metric",
    [condition...]), (label, [value per condition])...]``; empty with fewer
    than two conditions. Pre-train sweeps are not a training condition (their
    dissimilarity spans the whole damping range) and are left out; the
    healthy damping and length rows show whether the columns share one
    challenge level.
    """
    latest: dict[str, Mapping[str, Any]] = {}
    for s in sessions:
        m = s.get("metrics") or {}
        cond = m.get("condition") if isinstance(m, Mapping) else None
        if cond and cond != "sweep":
            latest[str(cond)] = m
    if len(latest) < 2:
        return []
    conds: list[str] = [c for c in ("unassisted", "fixed-step", "bls") if c in latest]
    from levels.mirror_square.metrics import METRICS

    table = {m.name: m for m in METRICS}
    digits = {"damping_impaired": "{:.4f}", "damping_healthy": "{:.4f}", "duration_s": "{:.0f}"}
    names = (
        "dissimilarity_mean",
        "adjustment_delay_s",
        "mean_velocity_error",
        "peak_velocity_error",
        "n_peaks_error",
        "force_difference_n",
        "position_error_mm",
        "sparc_impaired",
        "sparc_healthy",
        "damping_impaired",
        "damping_healthy",
        "duration_s",
    )
    keys = tuple(
        (
            n,
            table[n].title if n in table else "Length (s)",
            digits.get(n, "{:.1f}" if n in table and table[n].unit else "{:.2f}"),
        )
        for n in names
    )
    rows: list[tuple[str, list[str]]] = [("Condition", conds)]
    for key, label, fmt in keys:
        vals = []
        for c in conds:
            v = latest[c].get(key)
            if key == "adjustment_delay_s" and latest[c].get("adjustment_measurable") is False:
                # no drop beyond the noise: not "0 s"
                vals.append("no measurable adjustment" if v is None else "–")
                continue
            ok = isinstance(v, (int, float)) and math.isfinite(float(v))
            vals.append(fmt.format(float(v)) if ok and v is not None else "–")
        rows.append((label, vals))
    return rows


def draw_comparison(surface: Any, rect: Any, rows: Sequence[tuple[str, Sequence[str]]]) -> None:
    """Draw :func:`comparison_rows` as a table in ``rect`` (results screen)."""
    if not rows:
        return
    text = _Text()
    x, y, w, h = rect
    ncol = 1 + len(rows[0][1])
    col_w = w // ncol
    row_h = min(26, h // max(1, len(rows)))
    for r, (label, vals) in enumerate(rows):
        colour = TEXT if r == 0 else DIM
        surface.blit(text.render(label, 20, colour), (x, y + r * row_h))
        for c, v in enumerate(vals, start=1):
            surface.blit(text.render(v, 20, TEXT), (x + c * col_w, y + r * row_h))
