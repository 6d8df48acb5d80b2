"""Run the app on a real X display with its therapist console and report where things went.

    python display_child.py OUT_DIR [GAME] [FRAMES]

Opens the app as ``python main.py play`` does (``--console`` auto), plays
``FRAMES`` frames of ``GAME`` with the virtual player on the real clock, then
saves the last picture of each window (``game.png``, ``console.png``) and
prints one JSON line: displays, the game window's and the console's desktop
boxes, the placement, the mode. It then waits for a line on stdin before
closing, so the caller can read the X server's framebuffer while the windows
are still up.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))


def main() -> int:
    import pygame

    from game.runtime.options import SessionOptions
    from game.ui.app import App
    from game.ui.screens.console import display_bounds, game_window_box

    out = Path(sys.argv[1])
    game = sys.argv[2] if len(sys.argv) > 2 else "mirror-square"
    n_frames = int(sys.argv[3]) if len(sys.argv) > 3 else 40
    scratch = Path(tempfile.mkdtemp())
    app = App(db=scratch / "s.db", settings_path=scratch / "settings.toml")
    options = SessionOptions(game=game, player="virtual", seconds=600.0, record=False, seed=1)
    app.start_session(options)
    for _ in range(n_frames):
        start = app.clock.now()
        app.step_frame()
        app.wait_until(start + 1 / 60)
    pygame.image.save(app.surface, str(out / "game.png"))
    console = app.console
    info = {
        "driver": pygame.display.get_driver(),
        "displays": display_bounds(),
        "num_displays": pygame.display.get_num_displays(),
        "mode": app.console_mode,
        "game": game_window_box(app.size),
        "console": None,
        "place": None,
        "frame_ms": {"median": app.stats.median, "p99": app.stats.p99},
    }
    if console is not None:
        console.scene.draw(console.surface, 1.0)
        console.window.flip()
        pygame.image.save(console.surface, str(out / "console.png"))
        info["console"] = console.box()
        info["place"] = None if console.place is None else console.place.__dict__
    pygame.display.flip()
    print(json.dumps(info), flush=True)
    sys.stdin.readline()
    app.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
