"""A real X server for the display tests: Xvfb started per test, and its framebuffer read back.

``Xvfb :N -screen 0 WxHx24 [-screen 1 ...] -fbdir DIR`` keeps each screen's
memory in an XWD file in ``DIR``, so a test sees exactly what the server
would show, independently of what SDL reports about its windows.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

XVFB = shutil.which("Xvfb")
SKIP_REASON = "Xvfb is not installed (Debian: apt-get install xvfb); .ci/run installs it"


def _free_display() -> int:
    for n in range(140, 400):
        if not Path(f"/tmp/.X11-unix/X{n}").exists() and not Path(f"/tmp/.X{n}-lock").exists():
            return n
    raise RuntimeError("no free X display number in 140..399")


@contextlib.contextmanager
def xvfb(screens: Sequence[tuple[int, int]], fbdir: Path) -> Iterator[str]:
    """An X server with one screen per (width, height), 24-bit; yields its DISPLAY."""
    assert XVFB is not None
    fbdir.mkdir(parents=True, exist_ok=True)
    for attempt in range(3):
        n = _free_display()
        args = [XVFB, f":{n}", "-nolisten", "tcp", "-fbdir", str(fbdir), "-noreset"]
        for i, (w, h) in enumerate(screens):
            args += ["-screen", str(i), f"{w}x{h}x24"]
        proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and proc.poll() is None:
            if Path(f"/tmp/.X11-unix/X{n}").exists() and (fbdir / "Xvfb_screen0").exists():
                break
            time.sleep(0.05)
        if proc.poll() is None:
            break
        if attempt == 2:
            raise RuntimeError(f"Xvfb did not start: {proc.stderr.read().decode()[-300:]}")
    try:
        yield f":{n}"
    finally:
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def read_xwd(path: Path) -> np.ndarray:
    """An XWD file (Xvfb's ``-fbdir`` screen) as an (h, w, 3) uint8 RGB array."""
    data = path.read_bytes()
    fields = np.frombuffer(data[:100], dtype=">u4")
    header_size, version = int(fields[0]), int(fields[1])
    assert version == 7, f"{path.name}: XWD version {version}"
    width, height = int(fields[4]), int(fields[5])
    byte_order, bpp, bpl = int(fields[7]), int(fields[11]), int(fields[12])
    ncolors = int(fields[19])
    assert bpp == 32, f"{path.name}: {bpp} bits per pixel"
    start = header_size + 12 * ncolors
    pixels = np.frombuffer(data, dtype=np.uint8, count=bpl * height, offset=start)
    rows = pixels.reshape(height, bpl)[:, : width * 4].reshape(height, width, 4)
    # 0x00RRGGBB words: LSB first (byte_order 0) is B, G, R, X in memory
    return rows[:, :, [2, 1, 0]] if byte_order == 0 else rows[:, :, [1, 2, 3]]


def child_env(display: str) -> dict[str, str]:
    """The environment of an app run on ``display``: the real X11 driver, no sound."""
    env = dict(os.environ)
    env.update(
        DISPLAY=display, SDL_VIDEODRIVER="x11", SDL_AUDIODRIVER="dummy",
        PYGAME_HIDE_SUPPORT_PROMPT="1",
    )  # fmt: skip
    env.pop("SDL_FRAMEBUFFER_ACCELERATION", None)
    return env
