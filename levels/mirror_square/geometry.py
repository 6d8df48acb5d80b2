"""Square path geometry shared by the model, the players and the view.

Each handle lives in its own frame (origin at the centre of its square,
x right, y forward, metres). The healthy handle goes clockwise from the
bottom-left corner ``(-a, -a)``: up, right, down, left. The impaired handle
goes the mirror path, counter-clockwise from ``(a, -a)``. Mirroring is
``(x, y) -> (-x, y)``: the mirror line is the subject's mid-sagittal plane.
"""

from __future__ import annotations

import math


def mirror(x: float, y: float) -> tuple[float, float]:
    """Mirror a point of one handle's frame onto the other's."""
    return -x, y




def point_at(s: float, a: float) -> tuple[float, float]:
    """Point at arc length ``s`` along the healthy (clockwise) path; ``s`` wraps."""
    side = 2.0 * a
    s = s % (4.0 * side)
    n = int(s // side)
    u = s - n * side
    if n == 0:
        return -a, -a + u
    if n == 1:
        return -a + u, a
    if n == 2:
        return a, a - u
    return a - u, -a


def direction_at(s: float, a: float) -> tuple[float, float]:
    """Unit tangent of the clockwise path at arc length ``s``."""
    n = int((s % (8.0 * a)) // (2.0 * a))
    return ((0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0))[n]


def progress(x: float, y: float, a: float) -> float:
    """Arc length in [0, 8a) of the path point nearest to (x, y), clockwise path."""
    dl, dt, dr, db = abs(x + a), abs(y - a), abs(x - a), abs(y + a)
    m = min(dl, dt, dr, db)
    two = 2.0 * a
    if m == dl:
        return min(max(y + a, 0.0), two)
    if m == dt:
        return two + min(max(x + a, 0.0), two)
    if m == dr:
        return 2.0 * two + min(max(a - y, 0.0), two)
    return (3.0 * two + min(max(a - x, 0.0), two)) % (4.0 * two)


def wrap_delta(ds: float, length: float) -> float:
    """Wrap a progress difference into [-length/2, length/2)."""
    half = 0.5 * length
    return (ds + half) % length - half


def min_jerk(tau: float) -> tuple[float, float]:
    """Minimum-jerk position and rate for tau in [0, 1]:
    ``p = 10τ³ − 15τ⁴ + 6τ⁵``, ``dp/dτ = 30τ² − 60τ³ + 30τ⁴`` (Flash & Hogan 1985)."""
    t2 = tau * tau
    return t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2), 30.0 * t2 * (1.0 - tau) ** 2


def hypot(x: float, y: float) -> float:
    return math.sqrt(x * x + y * y)


#: normalised layout aspect (width / height) the pointer mapping assumes (1280x720)
LAYOUT_ASPECT = 16.0 / 9.0


def layout(width: float, height: float, a: float) -> tuple[float, float, float, float]:
    """Screen layout: ``(cx_healthy, cx_impaired, cy, scale)`` in pixels and px/m.

    The healthy square is drawn on the left half, the impaired one on the
    right half, mirrored about the window's centre line; each half shows its
    square with a margin (the view draws meters around them).
    """
    extent = 2.0 * 1.45 * a  # m shown per half, square plus margin
    scale = min(0.5 * width * 0.86 / extent, height * 0.72 / extent)
    return 0.25 * width, 0.75 * width, 0.52 * height, scale


class PointerMap:
    """Where the view draws the squares: maps the normalised pointer onto them.

    The pointer of :class:`levels.base.InputState` is normalised to the whole
    window, while the view draws into its own rectangle (below the HUD bar,
    any window size). The play scene hands that rectangle to the model
    (``Level.set_view_layout``, which calls :meth:`set`), and the model maps
    the pointer with it; the view's :func:`layout` is the same function, so
    both agree. Until then (headless runs, scripts) the view is taken to fill
    a 1280×720 window. Plain values only: nothing of it is in the snapshot.
    """

    def __init__(self) -> None:
        self.set((0.0, 0.0, 1280.0, 720.0), (1280.0, 720.0))

    def set(self, rect: tuple[float, float, float, float], window: tuple[float, float]) -> None:
        """``rect``: the view's (x, y, w, h) in window pixels; ``window``: (w, h) pixels."""
        x0, y0, w, h = (float(v) for v in rect)
        ww, wh = float(window[0]), float(window[1])
        if not (w > 0 and h > 0 and ww > 0 and wh > 0):
            return  # a degenerate (minimised) window keeps the last good layout
        self.rect = (x0, y0, w, h)
        self.window = (ww, wh)

    def to_impaired(self, px: float, py: float, a: float) -> tuple[float, float]:
        """Pointer (window-normalised, y down) -> impaired-handle frame (m), half side ``a`` m."""
        x0, y0, w, h = self.rect
        _, cx, cy, scale = layout(w, h, a)
        return (px * self.window[0] - x0 - cx) / scale, (cy - (py * self.window[1] - y0)) / scale


def pointer_to_impaired(
    px: float, py: float, a: float, pointer_map: PointerMap | None = None
) -> tuple[float, float]:
    """Pointer (normalised window coords, y down) -> impaired-handle frame, m.

    With no ``pointer_map``: the view fills a :data:`LAYOUT_ASPECT` window.
    """
    if pointer_map is not None:
        return pointer_map.to_impaired(px, py, a)
    w, h = LAYOUT_ASPECT, 1.0
    _, cx, cy, scale = layout(w, h, a)
    return (px * w - cx) / scale, (cy - py * h) / scale
