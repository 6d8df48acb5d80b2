"""Ring-wire view: our own 3D projection in pygame (docs/ring-wire.md, "View").

The scene (wire, start and end markers, the ring, both tools' jaws, the
recording cube) goes through :mod:`levels.ring_wire.render3d`: perspective
camera (the subject orbits it a little: snapshot ``camera``), back faces
culled, flat shading, polygons filled far to near. Feedback, in colours that
differ in lightness as well as hue (the palette's Okabe–Ito pairs, so that
they stay apart under red-green colour blindness):

- the ring is the palette's ``good`` (sky blue) with 4 mm or more of free play,
  turns to its ``coin`` yellow as the wire comes closer and to ``warn``
  (vermillion) when it touches;
- the right tool is the palette's ``accent`` (orange), the left one its
  ``guide`` (reddish purple); the markers are labelled "start" and "end";
- the cube turns to the palette's ``coin`` colour while the repetition is recorded;
- four discs show the last 4 repetitions' performance with its value, on a
  dark-to-light scale (viridis: dark purple 0 … yellow 1), empty until done;
- the repetition number and its time, the active hand and the hint for the
  current step; a "Break" screen after repetition ``break_after``; "Session
  complete" at the end. The therapist's numbers (α, distance and tilt) are on
  the console, not here.

Sounds: ``miss`` when the ring touches the wire, ``start`` when a
repetition's recording starts, ``coin`` when one is completed.

Text sizes follow the window and the user's text size (``kit.scale``). Frame
cost: the wire and markers are projected and shaded once per camera pose and
window size and kept as a drawn layer; each frame blits it, then redraws, far
to near, the moving parts together with only those wire faces whose screen
boxes they overlap (the painter's order stays right where it matters).

pygame only here; imported lazily by the level spec. Text images are cached.
"""

from __future__ import annotations

import gc
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from levels.ring_wire.config import RingWireConfig
from levels.ring_wire.geometry import default_wire, quat_to_matrix
from levels.ring_wire.model import END_MARKER_GAP_S, START_MARKER_S
from levels.ring_wire.render3d import (
    Camera,
    RigidParts,
    box,
    torus,
    transform,
    tube,
)
from levels.view import STANDARD, Palette, ViewKit, fit_text, render_text

FREE_PLAY_MM = 4.0  # ring radius − tube − wire: the ring is at "good" at or beyond this
CUBE_AT = (0.0, 0.085, -0.03)
#: viridis at 0, 0.25, 0.5, 0.75, 1: dark to light, hue and lightness both monotonic
VIRIDIS = np.array(
    [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], dtype=float
)
# the standard palette's colours by their old names (tests and the docs read them)
FAR = np.array(STANDARD.good, dtype=float)  # far from the wire: sky blue
CLOSE = np.array(STANDARD.coin, dtype=float)  # close to it: yellow
TOUCH = np.array(STANDARD.warn, dtype=float)  # touching it: vermillion


def performance_colour(p: float) -> tuple[int, int, int]:
    """Viridis from dark purple (0) to yellow (1): lighter is better, for every vision."""
    p = min(max(float(p), 0.0), 1.0) if math.isfinite(float(p)) else 0.0
    x = p * (len(VIRIDIS) - 1)
    i = min(int(x), len(VIRIDIS) - 2)
    c = VIRIDIS[i] + (x - i) * (VIRIDIS[i + 1] - VIRIDIS[i])
    return (int(c[0]), int(c[1]), int(c[2]))


def ring_colour(distance_mm: float, contact: bool, palette: Palette = STANDARD) -> np.ndarray:
    """The palette's ``good`` (sky blue) with 4 mm or more of free play, turning to its
    ``coin`` yellow as the wire comes closer, its ``warn`` (vermillion) touching it: three
    states that differ in lightness, not only in hue."""
    far = np.array(palette.good, dtype=float)
    close = np.array(palette.coin, dtype=float)
    if contact:
        return np.array(palette.warn, dtype=float)
    if not math.isfinite(distance_mm):
        return far
    t = min(max(1.0 - distance_mm / FREE_PLAY_MM, 0.0), 1.0)
    return far + t * (close - far)


def _shade(rgb: tuple[int, int, int], f: float) -> tuple[int, int, int]:
    return (int(min(255, rgb[0] * f)), int(min(255, rgb[1] * f)), int(min(255, rgb[2] * f)))


class RingWireView:
    """Draws a :meth:`RingWireLevel.snapshot` (module docstring)."""

    def __init__(self, config: RingWireConfig | None = None) -> None:
        self.config = config or RingWireConfig()
        self.kit = ViewKit()
        self.camera = Camera()
        self._wire = wire = default_wire()
        self._markers = [
            wire.point(START_MARKER_S) + [0.0, -0.016, 0.0],
            wire.point(wire.length - END_MARKER_GAP_S) + [0.0, -0.016, 0.0],
        ]
        self._wire_quads = tube(wire.points, wire.tangents, 0.001, sides=6)
        self._post = box((0.0015, 0.012, 0.0015))
        self._torus = torus(0.006, 0.001, 14, 5)  # fine enough at 4K, a third fewer faces
        self._jaw = box((0.0015, 0.0015, 0.004))
        self._shaft = transform(box((0.0008, 0.0008, 0.02)), np.eye(3), (0.0, 0.0, 0.024))
        self._cube = transform(box((0.006, 0.006, 0.006)), np.eye(3), CUBE_AT)
        # ring, right jaw and shaft, left jaw and shaft, cube
        self._parts = RigidParts(
            [self._torus, self._jaw, self._shaft, self._jaw, self._shaft, self._cube]
        )
        # the static scene (the wire, the two marker posts) as parts that never move: the
        # compiled pass of the moving parts projects it too when the camera turns
        self._static_parts = RigidParts(
            [self._wire_quads, *(transform(self._post, np.eye(3), at) for at in self._markers)]
        )
        self._static_poses = [(np.eye(3), (0.0, 0.0, 0.0))] * 3
        self._label_points = np.array(self._markers) + np.array([0.0, -0.014, 0.0])
        #: the static layer's surface, kept while the size and pixel format stay: a camera
        #: that turns redraws it every frame without allocating a window-sized surface
        self._layer_surface: tuple[tuple[Any, ...], Any] | None = None
        #: the layer key of the last frame drawn: a new one each frame means a turning camera
        self._drawn_key: tuple[Any, ...] | None = None
        self._overlay: Any = None
        #: the static scene drawn for one (camera, size, palette): (key, surface, polygons,
        #: colours, depths, screen boxes, marker label points)
        self._layer: tuple[Any, ...] | None = None
        self._seen: dict[str, Any] = {}

    # -- theme and sounds ----------------------------------------------------------
    def set_palette(self, palette: Palette) -> None:
        self.kit.set_palette(palette)

    def set_text_scale(self, factor: float) -> None:
        self.kit.set_text_scale(factor)

    def _sounds_for(self, snap: Mapping[str, Any]) -> None:
        """Contact with the wire, a recording that starts, a repetition completed."""
        ring = snap.get("ring") or {}
        contact = bool(ring.get("contact"))
        recording = bool(snap.get("recording"))
        done = len(snap.get("performances") or ())
        seen = self._seen
        sounds = self.kit.sounds
        if seen:
            if contact and not seen["contact"]:
                sounds.play("miss")
            if recording and not seen["recording"]:
                sounds.play("start")
            if done > seen["done"]:
                sounds.play("coin")
        seen.update(contact=contact, recording=recording, done=done)

    def draw_results(
        self, surface: Any, rect: Any, summary: Mapping[str, Any], sessions: Any, font: Any
    ) -> bool:
        """The results screen's figures (module-level :func:`draw_results`)."""
        return draw_results(surface, rect, summary, sessions, font, self.kit.palette)

    # -- the scene --------------------------------------------------------------------
    def _layer_key(self, target: Any, w: int, h: int) -> tuple[Any, ...]:
        """What the static layer depends on: size, camera pose, palette, pixel depth."""
        cam = self.camera
        return (w, h, round(cam.yaw, 4), round(cam.pitch, 4), self.kit.palette.name,
                target.get_bitsize())  # fmt: skip

    def _static_layer(self, target: Any, w: int, h: int) -> tuple[Any, ...]:
        """The wire and markers projected, shaded and drawn for this camera and size."""
        key = self._layer_key(target, w, h)
        layer = self._layer
        if layer is not None and layer[0] == key:
            return layer
        # a new layer holds ~1,200 small lists (its polygons) that replace the old
        # layer's. Built with the collector off and the old layer freed after it (the
        # collector's count of new objects never goes below zero, so freeing first would
        # not make room), it triggers no collection and the count ends where it began:
        # while the camera turns this runs every frame, and it made one collection a
        # frame and a generation-2 sweep every ~150 frames
        collecting = gc.isenabled()
        gc.disable()
        try:
            new = self._build_layer(target, key, w, h)
            layer = None  # the old layer, freed now: the count is back
            return new
        finally:
            if collecting:
                gc.enable()

    def _build_layer(self, target: Any, key: tuple[Any, ...], w: int, h: int) -> tuple[Any, ...]:
        import pygame

        cam = self.camera
        p = self.kit.palette
        colours = np.array([_shade(p.dim, 0.95), p.good, p.warn], dtype=float)
        polys, shaded, depths = self._static_parts.shade_and_sort(
            self._static_poses, colours, cam
        )
        fmt = (w, h, target.get_bitsize(), target.get_masks())
        kept = self._layer_surface
        if kept is not None and kept[0] == fmt:
            surf = kept[1]
        else:
            surf = pygame.Surface((w, h), 0, target)  # the target's pixel format: a plain copy
            self._layer_surface = (fmt, surf)
        surf.fill(p.bg)
        draw = pygame.draw.polygon
        for poly, col in zip(polys, shaded, strict=True):
            draw(surf, col, poly)
        arr = self._static_parts.last_polygons  # polys as an array
        boxes = np.concatenate([arr.min(axis=1), arr.max(axis=1)], axis=1) if len(arr) else arr
        labels = list(cam.project(self._label_points)[0])
        self._layer = (key, surf, polys, shaded, np.asarray(depths), boxes, labels)
        return self._layer

    def _moving(self, snap: Mapping[str, Any]) -> tuple[list[Any], np.ndarray]:
        """The poses of the parts that move (ring, right jaw and shaft, left jaw and shaft,
        the cube; None: not drawn) and their base colours."""
        p = self.kit.palette
        poses: list[Any] = [None] * 6
        cols = np.zeros((6, 3))
        ring = snap.get("ring") or {}
        pos = ring.get("p")
        if pos is not None and all(math.isfinite(v) for v in pos):
            poses[0] = (quat_to_matrix(ring.get("q", (1.0, 0.0, 0.0, 0.0))), pos)
            cols[0] = ring_colour(
                float(ring.get("distance_mm", math.nan)), bool(ring.get("contact")), p
            )
        for k, tool in enumerate((snap.get("tools") or ())[:2]):
            tp = tool.get("p")
            if tp is None or not all(math.isfinite(v) for v in tp):
                continue
            r = quat_to_matrix(tool.get("q", (1.0, 0.0, 0.0, 0.0)))
            base = np.array(p.accent if k == 0 else p.guide, dtype=float)
            closed = min(max(float(tool.get("g", 0.0)), 0.0), 1.0)
            poses[1 + 2 * k] = poses[2 + 2 * k] = (r, tp)
            cols[1 + 2 * k] = base * (0.55 + 0.45 * closed)  # darker open, bright closed
            cols[2 + 2 * k] = base * 0.5
        poses[5] = (np.eye(3), (0.0, 0.0, 0.0))
        cols[5] = p.coin if snap.get("recording") else _shade(p.dim, 0.7)
        return poses, cols

    def draw(self, surface: Any, snapshot: Mapping[str, Any], alpha: float) -> None:
        import pygame

        w, h = surface.get_size()
        self._sounds_for(snapshot)
        cam = self.camera
        cam.width, cam.height = w, h
        yaw, pitch = snapshot.get("camera", (0.0, 0.0))
        cam.yaw = float(yaw)
        cam.pitch = 0.35 + float(pitch)
        key = self._layer_key(surface, w, h)
        layer_ok = self._layer is not None and self._layer[0] == key
        if not layer_ok and key != self._drawn_key:
            # the camera moved since the last frame: a layer made now would serve this
            # frame only, so the whole scene is drawn straight (the layer is made once
            # the camera holds still for a frame)
            self._drawn_key = key
            self._draw_direct(surface, snapshot)
            return
        self._drawn_key = key
        _key, layer, s_polys, s_cols, s_depth, s_boxes, labels = self._static_layer(surface, w, h)
        surface.blit(layer, (0, 0))
        poses, cols = self._moving(snapshot)
        polys, shaded, depths = self._parts.shade_and_sort(poses, cols, cam)
        if polys:
            arr = self._parts.last_polygons  # polys as an array
            lo, hi = arr.min(axis=1), arr.max(axis=1)  # each moving face's screen box
            # the wire faces under a moving face, drawn again in depth order with them
            if len(s_boxes):
                hit = (
                    (s_boxes[:, None, 2] >= lo[None, :, 0])
                    & (s_boxes[:, None, 0] <= hi[None, :, 0])
                    & (s_boxes[:, None, 3] >= lo[None, :, 1])
                    & (s_boxes[:, None, 1] <= hi[None, :, 1])
                )
                near = np.flatnonzero(hit.any(axis=1))
            else:
                near = np.zeros(0, dtype=int)
            all_depth = np.concatenate([s_depth[near], np.asarray(depths)])
            order = np.argsort(-all_depth, kind="stable")
            n_static = len(near)
            draw = pygame.draw.polygon
            for i in order.tolist():
                if i < n_static:
                    j = int(near[i])
                    draw(surface, s_cols[j], s_polys[j])
                else:
                    draw(surface, shaded[i - n_static], polys[i - n_static])
        self._hud(surface, snapshot, w, h, labels)

    def _draw_direct(self, surface: Any, snapshot: Mapping[str, Any]) -> None:
        """The scene without the static layer: the wire, the markers and the moving parts
        projected together and drawn far to near, then the HUD."""
        import pygame

        w, h = surface.get_size()
        cam = self.camera
        p = self.kit.palette
        colours = np.array([_shade(p.dim, 0.95), p.good, p.warn], dtype=float)
        poses, cols = self._moving(snapshot)
        # the static faces' ~1,200 lists live for this call only: made with the collector
        # off they trigger no collection, and they are gone before it is on again
        collecting = gc.isenabled()
        gc.disable()
        try:
            s_polys, s_cols, s_depth = self._static_parts.shade_and_sort(
                self._static_poses, colours, cam
            )
            polys, shaded, depths = self._parts.shade_and_sort(poses, cols, cam)
            surface.fill(p.bg)
            all_polys = s_polys + polys
            all_cols = s_cols + shaded
            order = np.argsort(-np.asarray(s_depth + depths), kind="stable")
            draw = pygame.draw.polygon
            for i in order.tolist():
                draw(surface, all_cols[i], all_polys[i])
            del s_polys, s_cols, polys, shaded, all_polys, all_cols
        finally:
            if collecting:
                gc.enable()
        labels = list(cam.project(self._label_points)[0])
        self._hud(surface, snapshot, w, h, labels)

    def status(self, snap: Mapping[str, Any]) -> dict[str, str]:
        """The HUD's score text: the mean performance of the repetitions done ("–" before
        the first: no data is not 0)."""
        perf = [float(v) for v in snap.get("performances") or () if math.isfinite(float(v))]
        if not perf:
            return {"score": "Mean performance –"}
        return {"score": f"Mean performance {100.0 * sum(perf) / len(perf):.0f} %"}

    def console_signals(self, snap: Mapping[str, Any]) -> list[tuple[str, str, str, float, float]]:
        """What the therapist console trends live: (group, label, unit, value, lower) of the
        ring's distance to the wire, its error from the ideal pose (distance and tilt) and
        the wire contacts so far; a value that is not a number now is left out."""
        ring = snap.get("ring") or {}
        rows = (
            ("Distance to the wire", "", "mm", ring.get("distance_mm")),
            ("Off the ideal pose", "distance", "mm", snap.get("translation_error_mm")),
            ("Tilt from the ideal pose", "", "°", snap.get("rotation_error_deg")),
            ("Wire contacts", "this session", "", snap.get("contacts")),
        )
        out = []
        for group, label, unit, value in rows:
            if isinstance(value, int | float) and not isinstance(value, bool):
                number = float(value)
                if math.isfinite(number):
                    out.append((group, label, unit, number, 0.0))
        return out

    # -- 2D overlays ----------------------------------------------------------------------
    def _hud(self, surface: Any, snap: Mapping[str, Any], w: int, h: int, labels: Any) -> None:
        import pygame

        p = self.kit.palette
        u = self.kit.scale((w, h))
        text = self.kit.text

        def px(v: float) -> int:
            return max(8, round(v * u))

        margin = px(20)
        for (x, y), word, colour in zip(labels, ("start", "end"), (p.good, p.warn), strict=True):
            img = text.render(word, px(18), colour)
            lx = int(min(max(x - img.get_width() / 2, margin), w - margin - img.get_width()))
            ly = int(min(max(y, margin), h - margin - img.get_height()))
            surface.blit(img, (lx, ly))
        rep = int(snap.get("repetition", 1))
        n = int(snap.get("repetitions", self.config.repetitions))
        left_w = w // 3
        y = margin
        line = text.fit(f"Repetition {rep} of {n}", px(28), p.text, left_w, bold=True)
        surface.blit(line, (margin, y))
        y += line.get_height()
        rep_t = float(snap.get("rep_time_s", 0.0))
        limit = float(self.config.repetition_timeout_s)
        clock = f"This repetition {_clock(rep_t)} of {_clock(limit)}"
        line = text.fit(clock, px(20), p.dim, left_w)
        surface.blit(line, (margin, y))
        y += line.get_height()
        hand = str(snap.get("active_hand", "right"))
        line = text.fit(f"Moving: {hand} tool", px(20), p.accent if hand == "right" else p.guide,
                        left_w)  # fmt: skip
        surface.blit(line, (margin, y))
        # the four discs: the last 4 repetitions' performance
        perfs = list(snap.get("last_performances") or [])[-4:]
        r = px(18)
        step = 2 * r + px(10)
        x0 = w - margin - 4 * step + px(10)
        title = text.render("Last 4 repetitions", px(18), p.dim)
        surface.blit(title, (w - margin - title.get_width(), margin))
        cy = margin + title.get_height() + r + px(4)
        for i in range(4):
            cx = x0 + r + step * i
            if i < len(perfs) and math.isfinite(float(perfs[i])):
                col = performance_colour(perfs[i])
                pygame.draw.circle(surface, col, (cx, cy), r)
                value = text.render(f"{float(perfs[i]):.2f}", px(17), p.text)
                surface.blit(value, (cx - value.get_width() // 2, cy + r + px(2)))
            else:
                pygame.draw.circle(surface, p.dim, (cx, cy), r, max(1, px(2)))
        hint = str(snap.get("hint", ""))
        img = text.fit(hint, px(26), p.text, w - 2 * margin)
        surface.blit(img, ((w - img.get_width()) // 2, h - margin - img.get_height()))
        phase = snap.get("phase")
        if phase == "break":
            self._screen(surface, "Break", f"{float(snap.get('break_left_s', 0.0)):.0f} s", w, h)
        elif phase == "done":
            perf = snap.get("performances") or []
            mean = f"Mean performance {sum(perf) / len(perf):.2f}" if perf else ""
            self._screen(surface, "Session complete", mean, w, h)
        message = snap.get("paused") or snap.get("message")
        if message:
            img = text.fit(str(message), px(28), p.warn, w - 2 * margin)
            surface.blit(img, ((w - img.get_width()) // 2, h // 2 + px(80)))

    def _screen(self, surface: Any, title: str, sub: str, w: int, h: int) -> None:
        import pygame

        p = self.kit.palette
        u = self.kit.scale((w, h))
        if self._overlay is None or self._overlay.get_size() != (w, h):
            self._overlay = pygame.Surface((w, h), pygame.SRCALPHA)
        self._overlay.fill((*p.bg, 200))
        surface.blit(self._overlay, (0, 0))
        big = self.kit.text.fit(title, round(72 * u), p.text, int(w * 0.9), bold=True)
        surface.blit(big, ((w - big.get_width()) // 2, h // 2 - big.get_height()))
        if sub:
            img = self.kit.text.fit(sub, round(32 * u), p.dim, int(w * 0.9))
            surface.blit(img, ((w - img.get_width()) // 2, h // 2 + round(16 * u)))

    # -- the instruction screen ---------------------------------------------------------
    instructions = (
        "Move a ring along a bent wire from the right end to the left end without "
        "touching the wire.",
        "Grasp the ring with the right tool and carry it to the middle.",
        "Take it with the left tool, let go with the right one, and carry it to the end.",
        "The ring turns red when it touches the wire. Slow and steady is best.",
    )
    controls = (
        "Gamepad: the left stick moves the tool, the triggers move it nearer or further, "
        "the right stick turns it; RB closes the jaws; Y switches hands.",
        "Keyboard: W A S D move, Q and E nearer and further, Space closes the jaws, "
        "Tab switches hands.",
    )

    def draw_demo(self, surface: Any, t: float) -> None:
        """An animated example at ``t`` s: the ring carried along a bent wire by one tool,
        then by the other, turning from blue to red when it comes close to the wire."""
        import pygame

        p = self.kit.palette
        w, h = surface.get_size()
        surface.fill(p.panel)
        u = min(w / 640.0, h / 360.0)
        # a bent wire across the box, right to left
        xs = np.linspace(0.88 * w, 0.12 * w, 60)
        ys = 0.55 * h - 0.18 * h * np.sin(np.linspace(0.0, math.pi * 1.5, 60))
        pts = [(int(x), int(y)) for x, y in zip(xs, ys, strict=True)]
        pygame.draw.lines(surface, p.dim, False, pts, max(2, int(4 * u)))
        for (mx, my), colour in ((pts[0], p.good), (pts[-1], p.warn)):
            pygame.draw.line(surface, colour, (mx, my), (mx, my + int(40 * u)), max(2, int(5 * u)))
        period = 8.0
        k = (t % period) / period  # along the wire, 0 right .. 1 left
        i = min(int(k * (len(pts) - 1)), len(pts) - 2)
        f = k * (len(pts) - 1) - i
        x = pts[i][0] + f * (pts[i + 1][0] - pts[i][0])
        y = pts[i][1] + f * (pts[i + 1][1] - pts[i][1])
        wobble = 6.0 * u * math.sin(2 * math.pi * t / 1.7)
        close = abs(wobble) > 4.5 * u
        ring = p.warn if close else p.good
        r = int(14 * u)
        pygame.draw.ellipse(surface, ring, (int(x - r / 2), int(y - r + wobble), r, 2 * r),
                            max(2, int(4 * u)))  # fmt: skip
        tool = p.accent if k < 0.5 else p.guide
        tip = (int(x), int(y - r + wobble))
        pygame.draw.line(surface, tool, tip, (tip[0] + int(20 * u), tip[1] - int(50 * u)),
                         max(3, int(6 * u)))  # fmt: skip


def _clock(seconds: float) -> str:
    s = max(0, int(seconds)) if math.isfinite(seconds) else 0
    return f"{s // 60}:{s % 60:02d}"


def _mean(values: Any) -> float | None:
    if not isinstance(values, list):
        return None
    nums = [float(v) for v in values if isinstance(v, (int, float)) and math.isfinite(float(v))]
    return sum(nums) / len(nums) if nums else None


def comparison_rows(sessions: Any) -> list[tuple[str, list[str]]]:
    """The subject's assistance profile across sessions (the source's Fig. 5, as a table).

    ``sessions``: session dicts with a ``metrics`` mapping, oldest first (the
    results screen passes the subject's complete ring-wire sessions). Columns:
    the last 8 sessions; rows: mean performance, mean α, first and last α of
    the session, repetitions. Empty with no session.
    """
    cols = []
    for i, s in enumerate(sessions):
        m = s.get("metrics") if isinstance(s, Mapping) else None
        if isinstance(m, Mapping) and isinstance(m.get("performance"), list) and m["performance"]:
            cols.append((i + 1, m))  # a session without a repetition has nothing to compare
    cols = cols[-8:]
    if not cols:
        return []

    def fmt(v: float | None, spec: str = "{:.2f}") -> str:
        return "–" if v is None else spec.format(v)

    def edge(m: Mapping[str, Any], k: int) -> float | None:
        a = m.get("assistance")
        return float(a[k]) if isinstance(a, list) and a else None

    header = [str(m.get("session_index") or n) for n, m in cols]
    return [
        ("session", header),
        ("mean performance", [fmt(_mean(m.get("performance"))) for _, m in cols]),
        ("mean assistance α", [fmt(_mean(m.get("assistance"))) for _, m in cols]),
        ("α first, last", [f"{fmt(edge(m, 0))}, {fmt(edge(m, -1))}" for _, m in cols]),
        ("repetitions", [str(m.get("repetitions", "–")) for _, m in cols]),
    ]


# -- the results screen ---------------------------------------------------------------
def _finite(values: Any) -> list[float]:
    if not isinstance(values, list):
        return []
    out = []
    for v in values:
        f = float(v) if isinstance(v, int | float) and not isinstance(v, bool) else math.nan
        out.append(f if math.isfinite(f) else math.nan)
    return out


def results_figure_data(summary: Mapping[str, Any], sessions: Any) -> dict[str, Any] | None:
    """What the results screen plots: this session per repetition (the source's Fig. 3)
    and the subject's sessions one point each (the clinical view of Fig. 5).

    Returns ``performance`` and ``assistance``: this session's values per
    repetition (performance with α as a dotted line), and ``sessions``:
    ``[(session label, mean performance, mean α), ...]`` over the subject's
    complete sessions, oldest first, the last 10 (a session without a completed
    repetition has NaN: no data, drawn as a gap, never as 0); None when there
    is nothing to plot. Non-numbers become NaN.
    """
    metrics = summary.get("metrics") if isinstance(summary, Mapping) else None
    metrics = metrics if isinstance(metrics, Mapping) else {}
    perf = _finite(metrics.get("performance"))
    alpha = _finite(metrics.get("assistance"))
    per_session: list[tuple[str, float, float]] = []
    for s in sessions or ():
        m = s.get("metrics") if isinstance(s, Mapping) else None
        if isinstance(m, Mapping) and isinstance(m.get("assistance"), list):
            label = len(per_session) + 1  # by number, as every progress chart counts them
            p_mean, a_mean = _mean(m.get("performance")), _mean(m.get("assistance"))
            per_session.append(
                (
                    str(label),
                    math.nan if p_mean is None else p_mean,
                    math.nan if a_mean is None else a_mean,
                )
            )
    per_session = per_session[-10:]
    has_sessions = any(math.isfinite(v) for _, a, b in per_session for v in (a, b))
    if not any(math.isfinite(v) for v in perf) and not has_sessions:
        return None
    return {"performance": perf, "assistance": alpha, "sessions": per_session}


def _panel(
    surface: Any,
    rect: Any,
    font: Any,
    title: str,
    n: int,
    ticks: list[tuple[int, str]],
    palette: Palette,
    x_title: str,
) -> Any:
    """Axes 0..1 over ``n`` points, sized by ``font``; returns the plot rectangle."""
    import pygame

    fg, grid = palette.text, palette.grid
    line = font.get_linesize()
    surface.blit(render_text(font, fit_text(font, title, rect.width), fg), (rect.x, rect.y))
    label_w = font.size("0.75")[0] + line // 3
    plot = pygame.Rect(
        rect.x + label_w + line // 3,
        rect.y + line + line // 3,
        rect.width - label_w - line,
        rect.height - 3 * line - line // 2,
    )
    if plot.width < 20 or plot.height < 20:
        return plot
    for k in range(5):
        y = plot.bottom - round(k * plot.height / 4)
        pygame.draw.line(surface, grid, (plot.x, y), (plot.right, y))
        lab = render_text(font, ("0", "0.25", "0.5", "0.75", "1")[k], fg)
        surface.blit(lab, (plot.x - lab.get_width() - line // 4, y - lab.get_height() // 2))
    pygame.draw.line(surface, fg, plot.bottomleft, plot.bottomright)
    pygame.draw.line(surface, fg, plot.bottomleft, plot.topleft)
    every = max(1, math.ceil(len(ticks) * font.size("00")[0] * 2 / max(1, plot.width)))
    for j, (i, text) in enumerate(ticks):
        if j % every:
            continue
        x = _x(plot, i, n)
        lab = render_text(font, text, fg)
        surface.blit(lab, (x - lab.get_width() // 2, plot.bottom + 2))
    axis = render_text(font, fit_text(font, x_title, plot.width), palette.dim)
    surface.blit(axis, (plot.right - axis.get_width(), plot.bottom + 2 + line))
    return plot


def _x(plot: Any, i: int, n: int) -> int:
    return plot.centerx if n <= 1 else plot.x + round(i * plot.width / (n - 1))


def _polyline(
    surface: Any, plot: Any, values: list[float], colour: Any, *, dotted: bool = False
) -> None:
    """Values in [0, 1] over the plot's width; NaN breaks the line; dotted: every other dash."""
    import pygame

    n = len(values)
    pts: list[tuple[int, int] | None] = []
    for i, v in enumerate(values):
        if math.isnan(v):
            pts.append(None)
            continue
        v = min(max(v, 0.0), 1.0)
        pts.append((_x(plot, i, n), plot.bottom - round(v * plot.height)))
    width = max(2, plot.height // 80)
    for a, b in zip(pts, pts[1:], strict=False):
        if a is None or b is None:
            continue
        if not dotted:
            pygame.draw.line(surface, colour, a, b, width)
            continue
        length = math.hypot(b[0] - a[0], b[1] - a[1])
        dash = 2 * width
        steps = max(1, int(length // dash))
        for k in range(0, steps, 2):  # dashes as long as gaps
            t0, t1 = k / steps, min(1.0, (k + 1) / steps)
            p0 = (a[0] + (b[0] - a[0]) * t0, a[1] + (b[1] - a[1]) * t0)
            p1 = (a[0] + (b[0] - a[0]) * t1, a[1] + (b[1] - a[1]) * t1)
            pygame.draw.line(surface, colour, p0, p1, width)
    for p in pts:
        if p is not None:
            pygame.draw.circle(surface, colour, p, width + 1, 0 if not dotted else 1)


def draw_results(
    surface: Any,
    rect: Any,
    summary: Mapping[str, Any],
    sessions: Any,
    font: Any,
    palette: Palette = STANDARD,
) -> bool:
    """Draw :func:`results_figure_data` into ``rect``: this session per repetition above,
    the subject's sessions below (mean performance as a line, mean α dotted).

    Returns False (nothing drawn) when there is nothing to plot, so the
    results screen keeps its own chart.
    """
    import pygame

    data = results_figure_data(summary, sessions)
    if data is None:
        return False
    pygame.draw.rect(surface, palette.panel, rect)
    pad = font.get_linesize() // 3
    half = rect.height // 2
    top = pygame.Rect(rect.x + pad, rect.y + pad, rect.width - 2 * pad, half - 2 * pad)
    bottom = pygame.Rect(rect.x + pad, rect.y + half + pad, rect.width - 2 * pad, half - 2 * pad)
    perf, alpha = data["performance"], data["assistance"]
    n = max(len(perf), len(alpha))
    good, guide = palette.good, palette.accent
    if n:
        plot = _panel(
            surface, top, font, "This session: performance (line), assistance α (dotted)", n,
            [(i, str(i + 1)) for i in range(n)], palette, "repetition",
        )  # fmt: skip
        _polyline(surface, plot, perf, good)
        _polyline(surface, plot, alpha, guide, dotted=True)
    else:
        msg = render_text(font, fit_text(font, "This session: no repetition completed",
                                         top.width), palette.dim)  # fmt: skip
        surface.blit(msg, msg.get_rect(center=top.center))
    rows = data["sessions"]
    plot = _panel(
        surface, bottom, font, "Sessions: mean performance (line), mean α (dotted)", len(rows),
        [(i, label) for i, (label, _p, _a) in enumerate(rows)], palette, "session",
    )  # fmt: skip
    _polyline(surface, plot, [p for _l, p, _a in rows], good)
    _polyline(surface, plot, [a for _l, _p, a in rows], guide, dotted=True)
    return True
