"""A printable PDF of the hand, grip and table markers and the ChArUco board, at true size.

``camera print --out markers.pdf``. Everything is drawn as vector shapes
(matplotlib, imported here only) on a page whose axes span the page in
millimetres, so a millimetre of the drawing is a millimetre of paper when
printed at 100 % ("actual size", not "fit to page"). Each page carries a
100 mm bar to check that with a ruler.

Page 1 (A4 portrait): markers ``right`` (0), ``left`` (1), ``grip right``
(2), ``grip left`` (3) at ``marker_mm`` and the table marker (4) at
``table_mm``, each on a white card with a quiet zone of at least one bit and
a cut line, its id and role, and an arrow above its top edge (the marker's
+y axis). Page 2 (A4 landscape): the ChArUco board of ``board`` (its markers
from the board's own ids, :class:`devices.camera.calibrate.BoardSpec`).

The geometry comes from OpenCV itself: each marker's bits from
``cv2.aruco.generateImageMarker`` (one pixel per bit), the board's squares
from ``CharucoBoard.getChessboardSize`` / ``getSquareLength`` and its
markers' corners and ids from ``getObjPoints`` / ``getIds``, which is what
the detectors expect.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from devices.camera.calibrate import DEFAULT_BOARD, BoardSpec
from devices.camera.intrinsics import CameraError
from devices.camera.markers import check_marker_mm, get_dictionary

A4_MM = (210.0, 297.0)
MM_PER_INCH = 25.4
SCALE_BAR_MM = 100.0


def marker_bits(dictionary: str, marker_id: int) -> np.ndarray:
    """The marker's cells, True = black, including its one-bit black border (n+2 square)."""
    import cv2

    d = get_dictionary(dictionary)
    n = int(d.markerSize) + 2
    img = cv2.aruco.generateImageMarker(d, int(marker_id), n, borderBits=1)
    return img < 128


def _runs(row: np.ndarray) -> list[tuple[int, int]]:
    """(start, length) of each run of True in a boolean row."""
    out = []
    c = 0
    n = len(row)
    while c < n:
        if row[c]:
            s = c
            while c < n and row[c]:
                c += 1
            out.append((s, c - s))
        else:
            c += 1
    return out


def draw_marker(ax: Any, bits: np.ndarray, x0: float, y_top: float, side_mm: float) -> None:
    """Draw ``bits`` with its top-left at (x0, y_top) mm (page y up): a black square,
    then its white cells merged into runs per row."""
    from matplotlib.patches import Rectangle

    n = bits.shape[0]
    cell = side_mm / n
    ax.add_patch(Rectangle((x0, y_top - side_mm), side_mm, side_mm, color="black", lw=0))
    for r in range(n):
        for c, length in _runs(~bits[r]):
            ax.add_patch(
                Rectangle(
                    (x0 + c * cell, y_top - (r + 1) * cell),
                    length * cell,
                    cell,
                    color="white",
                    lw=0,
                )
            )


def _page(size_mm: tuple[float, float]) -> tuple[Any, Any]:
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    w, h = size_mm
    fig = Figure(figsize=(w / MM_PER_INCH, h / MM_PER_INCH))
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.set_xlim(0.0, w)
    ax.set_ylim(0.0, h)
    ax.set_axis_off()
    return fig, ax


def _scale_bar(ax: Any, x: float, y: float) -> None:
    from matplotlib.patches import Rectangle

    ax.add_patch(Rectangle((x, y), SCALE_BAR_MM, 2.0, color="black", lw=0))
    for k in range(11):
        ax.add_patch(Rectangle((x + 10.0 * k - 0.15, y + 2.0), 0.3, 2.0, color="black", lw=0))
    ax.text(
        x + SCALE_BAR_MM + 4.0,
        y + 1.0,
        "this bar must measure 100 mm: if not, print at 100 % (actual size)",
        fontsize=7,
        va="center",
    )


def marker_page(
    dictionary: str = "4x4_50",
    marker_mm: float = 40.0,
    table_mm: float | None = None,
    roles: Sequence[tuple[int, str]] = (
        (0, "RIGHT hand"),
        (1, "LEFT hand"),
        (2, "grip, right hand"),
        (3, "grip, left hand"),
    ),
    table_id: int = 4,
) -> tuple[Any, list[dict[str, Any]]]:
    """The markers page and where each marker is: ``[{"id", "x", "y_top", "side"}]`` (mm)."""
    from matplotlib.patches import Rectangle

    check_marker_mm(marker_mm)
    tmm = marker_mm if table_mm is None else check_marker_mm(table_mm)
    w, h = A4_MM
    fig, ax = _page(A4_MM)
    ax.text(15.0, h - 15.0, "motortrain camera markers", fontsize=14, weight="bold", va="top")
    ax.text(
        15.0,
        h - 23.0,
        f"ArUco {dictionary}; hand markers {marker_mm:g} mm, table marker {tmm:g} mm "
        "(outer black edge). Keep the white border when you cut.",
        fontsize=8,
        va="top",
    )
    _scale_bar(ax, 15.0, h - 34.0)
    placed: list[dict[str, Any]] = []
    items = [(mid, label, marker_mm) for mid, label in roles]
    items.append((table_id, "TABLE: lay flat, arrow away from you", tmm))
    x, y_top = 12.0, h - 48.0
    row_h = 0.0
    for mid, label, side in items:
        margin = side / 6.0 + 3.0  # a quiet zone of one bit (of 4x4 + border), then the cut
        card = side + 2.0 * margin
        if x + card > w - 8.0:
            x = 12.0
            y_top -= row_h + 12.0
            row_h = 0.0
        if y_top - card < 12.0:
            raise CameraError(
                f"markers of {side:g} mm do not fit on one A4 page: use a smaller marker_mm"
            )
        ax.add_patch(
            Rectangle(
                (x, y_top - card), card, card, fill=False, ls=(0, (2, 2)), lw=0.4, color="0.6"
            )
        )
        bits = marker_bits(dictionary, mid)
        mx, my = x + margin, y_top - margin
        draw_marker(ax, bits, mx, my, side)
        ax.annotate(  # above the card, clear of the quiet zone: "this edge is the top"
            "",
            xy=(x + card / 2.0, y_top + 5.0),
            xytext=(x + card / 2.0, y_top + 0.8),
            arrowprops={"arrowstyle": "-|>", "lw": 0.6, "color": "0.3"},
        )
        ax.text(x, y_top - card - 2.5, f"{mid}: {label}", fontsize=7, va="top")
        placed.append({"id": mid, "x": mx, "y_top": my, "side": side})
        x += card + 5.0
        row_h = max(row_h, card)
    return fig, placed


def board_page(board: str | BoardSpec = DEFAULT_BOARD) -> tuple[Any, dict[str, Any]]:
    """The ChArUco board page (A4 landscape) and where the board is (mm, page frame)."""
    from matplotlib.patches import Rectangle

    spec = board if isinstance(board, BoardSpec) else BoardSpec.parse(board)
    cb = spec.make()
    sx, sy = cb.getChessboardSize()
    sq = float(cb.getSquareLength())
    bw, bh = sx * sq, sy * sq
    w, h = A4_MM[1], A4_MM[0]
    if bw > w - 20.0 or bh > h - 40.0:
        raise CameraError(
            f"a {bw:g} x {bh:g} mm board does not fit on A4 landscape: use smaller squares"
        )
    fig, ax = _page((w, h))
    x0 = 0.5 * (w - bw)
    y0 = 0.5 * (h - 26.0 - bh) + 6.0  # board bottom edge, page frame
    ax.text(10.0, h - 10.0, "motortrain calibration board", fontsize=12, weight="bold", va="top")
    ax.text(
        10.0,
        h - 17.0,
        f"charuco:squares={sx}x{sy},square_mm={sq:g},marker_mm={cb.getMarkerLength():g},"
        f"dictionary={spec.dictionary},first_id={spec.first_id}   "
        "Glue it flat onto card.",
        fontsize=7,
        va="top",
    )
    _scale_bar(ax, 10.0, 6.0)
    top = y0 + bh  # page y of the board's top edge (board frame: y down from there)
    black = _black_squares(cb)
    for r in range(sy):
        for c in range(sx):
            if black[r, c]:
                ax.add_patch(
                    Rectangle((x0 + c * sq, top - (r + 1) * sq), sq, sq, color="black", lw=0)
                )
    ids = cb.getIds().reshape(-1)
    for mid, corners in zip(ids, cb.getObjPoints(), strict=True):
        pts = np.asarray(corners, dtype=float).reshape(4, 3)
        tl = pts[0]
        side = float(np.linalg.norm(pts[1] - pts[0]))
        draw_marker(ax, marker_bits(spec.dictionary, int(mid)), x0 + tl[0], top - tl[1], side)
    return fig, {"x0": x0, "top": top, "width": bw, "height": bh}


def _black_squares(cb: Any) -> np.ndarray:
    """Which chessboard squares OpenCV prints black (rows from the top), read off its own
    ``generateImage`` at a point of each square that no marker covers."""
    sx, sy = cb.getChessboardSize()
    sq = float(cb.getSquareLength())
    ml = float(cb.getMarkerLength())
    ppm = 8.0
    img = cb.generateImage((round(sx * sq * ppm), round(sy * sq * ppm)), marginSize=0)
    inset = 0.25 * (sq - ml)  # inside the square, outside its marker
    out = np.zeros((sy, sx), dtype=bool)
    for r in range(sy):
        for c in range(sx):
            u = round((c * sq + inset) * ppm)
            v = round((r * sq + inset) * ppm)
            out[r, c] = img[v, u] < 128
    return out


def write_pdf(
    out: str | Path,
    dictionary: str = "4x4_50",
    marker_mm: float = 40.0,
    table_mm: float | None = None,
    board: str | BoardSpec = DEFAULT_BOARD,
) -> Path:
    """Write the two-page PDF to ``out``; returns its path."""
    from matplotlib.backends.backend_pdf import PdfPages

    path = Path(out)
    if path.parent and not path.parent.exists():
        raise CameraError(f"cannot write {str(path)!r}: folder {str(path.parent)!r} does not exist")
    fig1, _ = marker_page(dictionary, marker_mm, table_mm)
    fig2, _ = board_page(board)
    with PdfPages(path, metadata={"Title": "motortrain camera markers"}) as pdf:
        pdf.savefig(fig1)
        pdf.savefig(fig2)
    return path
