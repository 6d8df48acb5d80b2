"""The printable PDF is at true size: checked in the PDF's own drawing operators, and by
decoding the same pages rendered at a known resolution."""

from __future__ import annotations

import io

import cv2
import numpy as np
import pypdf
import pytest
from pypdf.generic import ContentStream

from devices.camera.calibrate import BoardSpec
from devices.camera.markers import make_detector, refine_corners
from devices.camera.printout import board_page, marker_page, write_pdf

PT_PER_MM = 72.0 / 25.4


def black_fills(page, reader) -> list[tuple[float, float, float, float]]:
    """(x0, y0, x1, y1) in mm of every path filled black on a PDF page.

    A small interpreter of the operators matplotlib writes: q/Q/cm for the
    transformation, g/rg for the fill colour, m/l/c/re for the path and
    f/f*/B/b for a fill.
    """
    ops = ContentStream(page.get_contents(), reader).operations
    ctm = np.eye(3)
    stack = []
    fill = (0.0, 0.0, 0.0)
    pts: list[tuple[float, float]] = []
    out = []

    def tr(x: float, y: float) -> tuple[float, float]:
        v = np.array([x, y, 1.0]) @ ctm
        return float(v[0]), float(v[1])

    for args, op in ops:
        numeric = (b"cm", b"g", b"rg", b"m", b"l", b"c", b"re")
        a = [float(v) for v in args] if op in numeric else []
        if op == b"q":
            stack.append(ctm.copy())
        elif op == b"Q":
            ctm = stack.pop()
        elif op == b"cm":
            m = np.array([[a[0], a[1], 0.0], [a[2], a[3], 0.0], [a[4], a[5], 1.0]])
            ctm = m @ ctm
        elif op == b"g":
            fill = (a[0],) * 3
        elif op == b"rg":
            fill = tuple(a)
        elif op in (b"m", b"l"):
            pts.append(tr(a[0], a[1]))
        elif op == b"c":
            pts.append(tr(a[4], a[5]))
        elif op == b"re":
            x, y, w, h = a
            pts += [tr(x, y), tr(x + w, y + h)]
        elif op in (b"f", b"f*", b"B", b"b", b"F"):
            if pts and max(fill) < 0.01:
                xs, ys = zip(*pts, strict=True)
                out.append(tuple(v / PT_PER_MM for v in (min(xs), min(ys), max(xs), max(ys))))
            pts = []
        elif op in (b"n", b"S", b"s"):
            pts = []
    return out


def squares_of(fills, side_mm: float, tol: float = 0.005) -> list:
    return [
        f for f in fills if abs(f[2] - f[0] - side_mm) < tol and abs(f[3] - f[1] - side_mm) < tol
    ]


@pytest.fixture(scope="module")
def pdf(tmp_path_factory: pytest.TempPathFactory):
    path = write_pdf(tmp_path_factory.mktemp("pdf") / "markers.pdf")
    return pypdf.PdfReader(str(path))


def test_pages_are_a4(pdf) -> None:
    assert len(pdf.pages) == 2
    sizes = [(float(p.mediabox.width), float(p.mediabox.height)) for p in pdf.pages]
    assert sizes[0] == pytest.approx((210 * PT_PER_MM, 297 * PT_PER_MM), abs=0.01)
    assert sizes[1] == pytest.approx((297 * PT_PER_MM, 210 * PT_PER_MM), abs=0.01)


def test_the_pdf_draws_markers_and_bar_at_true_size(pdf) -> None:
    fills = black_fills(pdf.pages[0], pdf)
    bars = [f for f in fills if abs(f[2] - f[0] - 100.0) < 0.005 and abs(f[3] - f[1] - 2.0) < 0.005]
    assert len(bars) == 1  # the 100 mm check bar, to 5 µm
    assert len(squares_of(fills, 40.0)) == 5  # hand, grip and table markers, 40 mm


def test_the_pdf_board_has_true_size_squares_and_markers(pdf) -> None:
    fills = black_fills(pdf.pages[1], pdf)
    squares = squares_of(fills, 30.0)
    assert len(squares) == 18  # the black squares of a 7x5 chessboard
    assert len(squares_of(fills, 22.0)) == 17  # one marker in every white square
    x0 = min(f[0] for f in squares)
    x1 = max(f[2] for f in squares)
    y0 = min(f[1] for f in squares)
    y1 = max(f[3] for f in squares)
    assert (x1 - x0, y1 - y0) == pytest.approx((210.0, 150.0), abs=0.005)


def render(fig, px_per_mm: float = 10.0) -> np.ndarray:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=px_per_mm * 25.4)
    return cv2.imdecode(np.frombuffer(buf.getvalue(), np.uint8), cv2.IMREAD_GRAYSCALE)


def test_the_printed_markers_decode_with_their_ids_and_size() -> None:
    fig, placed = marker_page(marker_mm=40.0, table_mm=60.0)
    img = render(fig)
    det = make_detector("4x4_50")
    corners, ids, _ = det.detectMarkers(img)
    ids = ids.reshape(-1)
    assert sorted(ids) == [0, 1, 2, 3, 4]
    fitted = refine_corners(img, np.stack([c.reshape(4, 2) for c in corners]), 6)
    for marker_id, c in zip(ids, fitted, strict=True):
        side_mm = np.mean(np.linalg.norm(c - np.roll(c, -1, axis=0), axis=1)) / 10.0
        assert side_mm == pytest.approx(60.0 if marker_id == 4 else 40.0, abs=0.1)
        # the top edge (TL -> TR) runs left to right at the top of the page: +y is "up"
        assert c[1][0] > c[0][0] and abs(c[1][1] - c[0][1]) < 1.0 and c[3][1] > c[0][1]
    assert [p["id"] for p in placed] == [0, 1, 2, 3, 4]


def test_the_printed_board_is_the_board_the_calibration_looks_for() -> None:
    spec = BoardSpec()
    fig, info = board_page(spec)
    img = render(fig)
    detector = cv2.aruco.CharucoDetector(spec.make())
    cc, ci, mc, mi = detector.detectBoard(img)
    assert sorted(mi.reshape(-1)) == list(range(10, 27))
    assert len(ci) == 24  # every inner corner of the 7x5 board
    pts = {int(i): p.reshape(2) for i, p in zip(ci.reshape(-1), cc, strict=True)}
    # neighbouring corners (ids run along rows of 6) are one square, 30 mm, apart
    gaps = [np.linalg.norm(pts[i + 1] - pts[i]) / 10.0 for i in range(23) if (i + 1) % 6]
    assert np.allclose(gaps, 30.0, atol=0.1)
    assert info["width"] == 210.0 and info["height"] == 150.0
