"""The demonstration a tunnels task is learnt from: a joint-angle CSV, checked line by line.

:func:`load_demonstration` reads ``t_s, mcp_rad, pip_rad`` (or ``*_deg``); a bad
file raises :class:`DemonstrationError` naming the file and the line. The
config checks a chosen ``demo_path`` with it; learning the task from it is
:mod:`levels.tunnels.learning`.
"""

from __future__ import annotations

import csv
import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from levels.tunnels.oscillator import TWO_PI

ASSETS = Path(__file__).resolve().parents[2] / "assets" / "tunnels"


DEFAULT_DEMO = ASSETS / "demo_flexion.csv"


MIN_CYCLES = 3


MIN_ROWS = 30


MAX_ANGLE_RAD = 2.6  # beyond any finger joint's range of motion


class DemonstrationError(ValueError):
    """A demonstration file was refused; the message names the file and line."""


@dataclass(frozen=True)
class Demonstration:
    """Joint-angle demonstration: ``t`` (s, increasing), ``q`` (rad, shape (n, 2))."""

    t: np.ndarray
    q: np.ndarray
    source: str
    labels: tuple[str, ...] = ("mcp", "pip")
    digest: str = ""  # of the file's bytes


# -- demonstration files ---------------------------------------------------
def _fail(path: Path, line: int, msg: str) -> DemonstrationError:
    return DemonstrationError(f"{path}:{line}: {msg}")


def load_demonstration(path: Path | str) -> Demonstration:
    """Read and check a joint-angle CSV; cached by (path, content digest).

    Format: ``#`` comment lines, then a header ``t_s,mcp_<u>,pip_<u>`` with
    ``<u>`` ``rad`` or ``deg``, then one row per sample with strictly
    increasing time; at least MIN_ROWS rows and MIN_CYCLES full movement cycles. A UTF-8
    byte-order mark (spreadsheet export) is accepted.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        why = exc.strerror or exc
        raise DemonstrationError(f"{p}:0: cannot read the demonstration: {why}") from None
    # keyed on the content, not the mtime: an edit within the clock's resolution is seen
    key = (str(p), hashlib.blake2b(data, digest_size=16).hexdigest())
    demo = _DEMOS.get(key)
    if demo is None:
        demo = _parse(p, data, key[1])
        if len(_DEMOS) >= 16:
            _DEMOS.clear()
        _DEMOS[key] = demo
    return demo


def _parse(path: Path, data: bytes, digest: str) -> Demonstration:
    try:
        text = data.decode("utf-8-sig")  # spreadsheet exports start with a BOM
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise _fail(path, line, "not UTF-8 text (is this a CSV file?)") from None
    header: list[str] | None = None
    scale = (1.0, 1.0)
    rows: list[tuple[float, float, float]] = []
    last_line = 0
    for lineno, row in enumerate(csv.reader(text.splitlines()), start=1):
        last_line = lineno
        if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
            continue
        cells = [c.strip() for c in row]
        if header is None:
            header = [c.lower() for c in cells]
            if len(header) != 3 or header[0] not in ("t", "t_s"):
                raise _fail(path, lineno, "header must be t_s,mcp_rad,pip_rad (or _deg)")
            units = []
            for name, want in zip(header[1:], ("mcp", "pip"), strict=True):
                base, _, unit = name.partition("_")
                if base != want or unit not in ("", "rad", "deg"):
                    raise _fail(path, lineno, f"column {name!r} must be {want}_rad or {want}_deg")
                units.append(math.pi / 180.0 if unit == "deg" else 1.0)
            scale = (units[0], units[1])
            continue
        if len(cells) != 3:
            raise _fail(path, lineno, f"expected 3 values (t, mcp, pip), got {len(cells)}")
        try:
            t, a, b = (float(c) for c in cells)
        except ValueError:
            raise _fail(path, lineno, f"not a number in {','.join(cells)!r}") from None
        if not (math.isfinite(t) and math.isfinite(a) and math.isfinite(b)):
            raise _fail(path, lineno, "NaN or inf value")
        a *= scale[0]
        b *= scale[1]
        if abs(a) > MAX_ANGLE_RAD or abs(b) > MAX_ANGLE_RAD:
            raise _fail(path, lineno, f"joint angle beyond ±{MAX_ANGLE_RAD} rad (check the unit)")
        if rows and t <= rows[-1][0]:
            raise _fail(path, lineno, f"time {t:g} s does not increase")
        rows.append((t, a, b))
    if header is None:
        raise _fail(path, max(last_line, 1), "no header line (t_s,mcp_rad,pip_rad)")
    if len(rows) < MIN_ROWS:
        raise _fail(
            path, max(last_line, 1), f"too short: {len(rows)} samples, need at least {MIN_ROWS}"
        )
    arr = np.array(rows)
    demo = Demonstration(arr[:, 0] - arr[0, 0], arr[:, 1:], str(path), digest=digest)
    try:
        phase_from_cycles(*_uniform(demo))
    except ValueError as exc:
        raise _fail(path, last_line, str(exc)) from None
    return demo


LEARN_HZ = 200.0


_DEMOS: dict[tuple[str, str], Demonstration] = {}


def _uniform(demo: Demonstration, fs: float = LEARN_HZ) -> tuple[np.ndarray, np.ndarray]:
    """Resample to ``fs`` Hz and low-pass with a zero-phase Gaussian (σ = 20 ms): (t, q).

    The Gaussian's −3 dB corner is about 9 Hz, far above finger movement
    rhythms (0.3–2 Hz), and it removes sensor noise before differentiation.
    """
    t = np.arange(0.0, demo.t[-1], 1.0 / fs)
    q = np.column_stack([np.interp(t, demo.t, demo.q[:, j]) for j in range(demo.q.shape[1])])
    sigma = 0.02 * fs
    half = int(math.ceil(4 * sigma))
    if q.shape[0] > 2 * half + 1:
        x = np.arange(-half, half + 1)
        g = np.exp(-0.5 * (x / sigma) ** 2)
        g /= g.sum()
        padded = np.pad(q, ((half, half), (0, 0)), mode="reflect")
        q = np.column_stack([np.convolve(padded[:, j], g, mode="valid") for j in range(q.shape[1])])
    return t, q


def phase_from_cycles(t: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, float, slice]:
    """Phase ϕ(t) (rad, unwrapped), k_demo (rad/s) and the slice of full cycles.

    Cycles start at upward crossings of the first joint through its mean
    (hysteresis ±10 % of its standard deviation); ϕ is 2π·(cycle + fraction)
    with the crossing at ϕ = 0 (mod 2π). Raises ValueError with fewer than
    MIN_CYCLES full cycles or an implausible period.
    """
    x = q[:, 0] - q[:, 0].mean()
    h = 0.1 * x.std()
    if not h > 0.0:
        raise ValueError("the first joint does not move")
    crossings: list[float] = []
    armed = False
    for i in range(1, x.size):
        if x[i] < -h:
            armed = True
        elif armed and x[i - 1] < 0.0 <= x[i]:
            frac = -x[i - 1] / (x[i] - x[i - 1])
            crossings.append(t[i - 1] + frac * (t[i] - t[i - 1]))
            armed = False
    n_cycles = len(crossings) - 1
    if n_cycles < MIN_CYCLES:
        raise ValueError(
            f"too short: {max(n_cycles, 0)} full movement cycles, need at least {MIN_CYCLES}"
        )
    tc = np.asarray(crossings)
    periods = np.diff(tc)
    if not (0.5 <= float(np.median(periods)) <= 10.0):
        raise ValueError(f"period {float(np.median(periods)):.3g} s outside 0.5..10 s")
    phase = np.interp(t, tc, TWO_PI * np.arange(tc.size))
    sel = slice(int(np.searchsorted(t, tc[0])), int(np.searchsorted(t, tc[-1])))
    k_demo = TWO_PI / float(np.median(periods))
    return phase, k_demo, sel
