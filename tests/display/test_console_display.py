"""The therapist console on a real X server (Xvfb): where its window opens.

Each test starts its own Xvfb, runs the app in a child process with SDL's
X11 driver, and reads the server's framebuffer back: the pixels at the game
window's place must be exactly the game's last picture (nothing covers the
play area) and the console's picture must be on screen too.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pygame
import pytest
from xvfb_support import SKIP_REASON, XVFB, child_env, read_xwd, xvfb

pytestmark = pytest.mark.skipif(XVFB is None, reason=SKIP_REASON)

HERE = Path(__file__).resolve().parent


def run_app(display: str, out: Path, fbdir: Path) -> tuple[dict, dict[int, np.ndarray]]:
    """The child's report and every screen's framebuffer while its windows are up."""
    child = subprocess.Popen(
        [sys.executable, str(HERE / "display_child.py"), str(out)],
        env=child_env(display), stdin=subprocess.PIPE, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert child.stdout is not None and child.stdin is not None
        line = child.stdout.readline()
        while line and not line.startswith("{"):  # a library's banner
            line = child.stdout.readline()
        assert line, child.stderr.read() if child.stderr else "the app printed nothing"
        info = json.loads(line)
        screens = {
            int(p.name.removeprefix("Xvfb_screen")): read_xwd(p)
            for p in sorted(fbdir.glob("Xvfb_screen*"))
        }
        child.stdin.write("\n")
        child.stdin.flush()
        assert child.wait(60) == 0, child.stderr.read() if child.stderr else ""
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    return info, screens


def picture(path: Path) -> np.ndarray:
    return np.transpose(pygame.surfarray.array3d(pygame.image.load(str(path))), (1, 0, 2))


def crop(screen: np.ndarray, box: list[int]) -> np.ndarray:
    x, y, w, h = box
    return screen[y : y + h, x : x + w]


def overlap(a: list[int], b: list[int]) -> bool:
    return a[0] < b[0] + b[2] and b[0] < a[0] + a[2] and a[1] < b[1] + b[3] and b[1] < a[1] + a[3]


def check_visible(info: dict, screen: np.ndarray, out: Path) -> None:
    """The game and the console are both on the screen, whole, and neither covers the other."""
    h, w = screen.shape[:2]
    for box in (info["game"], info["console"]):
        x, y, bw, bh = box
        assert min(x, y) >= 0 and x + bw <= w and y + bh <= h, (box, (w, h))
    assert not overlap(info["game"], info["console"])
    # the X server shows exactly the game's last picture where the game window is
    assert np.array_equal(crop(screen, info["game"]), picture(out / "game.png"))
    assert np.array_equal(crop(screen, info["console"]), picture(out / "console.png"))


def test_one_wide_screen_puts_the_console_beside_the_game(tmp_path: Path) -> None:
    fbdir = tmp_path / "fb"
    with xvfb([(2560, 1080)], fbdir) as display:
        info, screens = run_app(display, tmp_path, fbdir)
    assert info["driver"] == "x11" and info["num_displays"] == 1
    assert info["displays"] == [[0, 0, 2560, 1080]]
    assert info["mode"] == "window" and info["place"]["where"] == "beside"
    check_visible(info, screens[0], tmp_path)
    gx, _, gw, _ = info["game"]
    cx, _, cw, ch = info["console"]
    assert cx >= gx + gw  # right of the game, not over it
    assert cw >= 1000 and ch == 800  # the room beside a 1280 px game on 2560 px


def test_a_screen_with_no_room_beside_the_game_gets_the_overlay(tmp_path: Path) -> None:
    fbdir = tmp_path / "fb"
    with xvfb([(1366, 768)], fbdir) as display:
        info, screens = run_app(display, tmp_path, fbdir)
    assert info["num_displays"] == 1 and info["mode"] == "overlay" and info["console"] is None
    assert np.array_equal(crop(screens[0], info["game"]), picture(tmp_path / "game.png"))


def test_two_x_screens_count_as_one_display_for_placement(tmp_path: Path) -> None:
    """Two X screens: SDL numbers two displays but reports both at (0, 0) and opens every
    window on the first screen, so the second cannot hold the console; it goes beside
    the game on the first and the second screen stays empty."""
    fbdir = tmp_path / "fb"
    with xvfb([(2560, 1080), (1920, 1080)], fbdir) as display:
        info, screens = run_app(display, tmp_path, fbdir)
    assert info["num_displays"] == 2
    assert info["displays"] == [[0, 0, 2560, 1080], [0, 0, 1920, 1080]]
    assert info["mode"] == "window" and info["place"]["where"] == "beside"
    check_visible(info, screens[0], tmp_path)
    assert not screens[1].any()  # nothing was drawn on the second X screen
