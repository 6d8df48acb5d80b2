"""Every game with every kind of input: the README's table, played cell by cell.

The table (README.md, "Inputs and devices per game", between the
``input-table`` markers) is parsed here, so the table and this test cannot
drift: each ✓ cell is played headless for a few seconds, each – cell of a
human input is shown to change nothing (or to be refused).

How each row is played:

- keyboard, mouse, gamepad: pygame events (SDL's dummy driver) posted to the
  app's :class:`~devices.input_hub.InputHub` (a fake joystick stands for the
  pad, as the hub allows), its state given to the session each frame with
  ``--input`` of that source; the game must move differently than with no
  input at all (same seed);
- camera: a synthetic video of moving markers (tests/support/camera_scenes.py)
  as ``--input camera:source=FILE,...``;
- virtual player: ``--player virtual``;
- UDP robot: ``python main.py play --device udp`` against the stand-in robot
  ``python -m devices.udp_robot`` in its own process (``--tools 2`` for
  ring-wire), paced in wall-clock time;
- LSL: an LSL outlet on loopback streaming a recording to ``--device lsl``;
- recordings: a session recorded with the virtual player, played back with
  ``--device replay:session=ID`` (and emg-trigger's ``--device emgfile``).
"""

from __future__ import annotations

import json
import math
import re
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pygame
import pytest

from devices.base import unwrap
from devices.input_hub import InputHub, restrict_inputs
from game.runtime.build import build_session, headless_session
from game.runtime.options import SessionError, SessionOptions
from levels import base as levels_base
from levels.base import NO_INPUT, InputState

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
ROWS = (
    "keyboard",
    "mouse",
    "gamepad",
    "camera",
    "virtual player",
    "UDP robot",
    "LSL",
    "recordings",
)
SECONDS = 3.0
WINDOW = (1280, 720)


def read_table(path: Path = README) -> tuple[list[str], dict[tuple[str, str], bool]]:
    """The games (columns) and ``{(row, game): plays}`` of the README's input table."""
    text = path.read_text(encoding="utf-8")
    m = re.search(r"<!-- input-table: start -->\n(.*?)<!-- input-table: end -->", text, re.S)
    assert m, "README.md has no input table between the input-table markers"
    lines = [ln.strip() for ln in m.group(1).strip().splitlines()]
    cells = [[c.strip() for c in ln.strip("|").split("|")] for ln in lines]
    head, rule, *rows = cells
    assert head[0] == "input" and head[-1] == "how" and set("".join(rule)) <= set("-: ")
    games = head[1:-1]
    table: dict[tuple[str, str], bool] = {}
    for row in rows:
        assert len(row) == len(head), row
        for game, mark in zip(games, row[1:-1], strict=True):
            assert mark in ("✓", "–"), f"{row[0]}/{game}: {mark!r} is neither ✓ nor –"
            table[(row[0], game)] = mark == "✓"
    return games, table


GAMES, TABLE = read_table()
CELLS = [(row, game, TABLE[(row, game)]) for row in ROWS for game in GAMES if (row, game) in TABLE]


def test_the_table_has_every_game_and_every_kind_of_input() -> None:
    assert sorted(GAMES) == sorted(levels_base.registered())
    assert sorted({r for r, _g in TABLE}) == sorted(ROWS)
    assert len(TABLE) == len(ROWS) * len(GAMES)


# ------------------------------------------------------------------ helpers
def key(name: str) -> pygame.event.Event:
    return pygame.event.Event(
        pygame.KEYDOWN, key=pygame.key.key_code(name), mod=0, unicode="", scancode=0
    )


class FakePad:
    """A gamepad for the hub (SDL's dummy driver has none): six axes, triggers at rest."""

    def __init__(self, device_index: int) -> None:
        self._id = 7 + device_index

    def get_instance_id(self) -> int:
        return self._id

    def get_name(self) -> str:
        return "Conformance Pad"

    def get_numaxes(self) -> int:
        return 6

    def get_axis(self, i: int) -> float:
        return -1.0 if i in (2, 5) else 0.0

    def quit(self) -> None:
        pass


#: per game, the events a person would make with each source (frame index -> events)
def keyboard_events(game: str) -> Callable[[int], list]:
    keys = {"tunnels": "w", "ring-wire": "d", "mirror-square": "d", "emg-trigger": "f"}
    return lambda i: [key(keys.get(game, "d"))] if i == 0 else []


def mouse_events(game: str) -> Callable[[int], list]:
    def at(i: int) -> list:
        x = WINDOW[0] * (0.5 + 0.3 * math.sin(i / 15.0))
        y = WINDOW[1] * (0.5 + 0.3 * math.cos(i / 15.0))
        ev = pygame.event.Event(pygame.MOUSEMOTION, pos=(x, y), rel=(0, 0), buttons=(0, 0, 0))
        return [ev]

    return at


def gamepad_events(game: str) -> Callable[[int], list]:
    # left stick right (axis 0), up (axis 1 is down-positive), left trigger pressed (axis 2)
    axis, value = {"tunnels": (1, -1.0), "emg-trigger": (2, 1.0)}.get(game, (0, 1.0))

    def at(i: int) -> list:
        if i == 0:
            return [
                pygame.event.Event(pygame.JOYDEVICEADDED, device_index=0),
                pygame.event.Event(pygame.JOYAXISMOTION, instance_id=7, axis=axis, value=value),
            ]
        return []

    return at


def positions(
    session,
    hub: InputHub | None,
    events: Callable[[int], list] | None,
    seconds: float = SECONDS,
) -> np.ndarray:
    """Play ``SECONDS`` frame by frame; the device's position, force and EMG (emg-trigger's
    muscles: its joints move only on a trigger) after each frame."""
    session.set_view_layout((0.0, 0.0, *WINDOW), WINDOW)
    out = []
    frames = round(seconds * 60)
    for i in range(frames):
        inputs: InputState = NO_INPUT
        if hub is not None and events is not None:
            for ev in events(i):
                hub.handle(ev)
            inputs = restrict_inputs(hub.state(WINDOW), session.input_sources)
        session._ticks(session.steps_per_frame, inputs)
        sample = unwrap(session.device).read()
        parts = [sample.position, sample.force] + ([] if sample.emg is None else [sample.emg])
        out.append(np.concatenate([np.asarray(p, dtype=float) for p in parts]))
    session.finish("complete")
    return np.array(out)


def hub_session(game: str, source: str):
    opts = SessionOptions(game=game, seed=5, seconds=SECONDS + 1, record=False, input=source)
    return build_session(opts, headless=True)


def play_hub(row: str, game: str, plays: bool, tmp_path: Path) -> None:
    pygame.init()
    make = {"keyboard": keyboard_events, "mouse": mouse_events, "gamepad": gamepad_events}[row]
    hub = InputHub(open_joystick=FakePad)
    session = hub_session(game, row)
    assert session.input_sources == (row,)
    moved = positions(session, hub, make(game))
    still = positions(hub_session(game, row), None, None)
    assert np.all(np.isfinite(moved))
    diff = float(np.max(np.abs(moved - still)))
    if plays:
        assert diff > 1e-4, f"{row} does not move {game}"
    else:
        assert diff < 1e-9, f"{row} moves {game}, but the table says it does not play it"


# ------------------------------------------------------------------ camera
@pytest.fixture(scope="module")
def camera_scenes(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    from tests.support.camera_scenes import mirror_square_scene, ring_wire_scene

    folder = tmp_path_factory.mktemp("camera")
    ring = ring_wire_scene(folder / "ring", seconds=SECONDS + 0.5)
    square = mirror_square_scene(folder / "square", seconds=SECONDS + 0.5)
    return {
        "ring-wire": ring.input_option(grip="markers"),
        "mirror-square": square.input_option(),
        "other": square.input_option(),
    }


def play_camera(game: str, plays: bool, option: str) -> None:
    opts = SessionOptions(game=game, seed=5, seconds=SECONDS, record=False, input=option)
    if not plays:
        with pytest.raises(SessionError, match="does not read tracked hands"):
            build_session(opts, headless=True)
        return
    session = build_session(opts, headless=True)
    moved = positions(session, None, None)
    assert session.camera is not None and not session.stopped
    assert not [k for _t, k, _d in session.events if k in ("tracking_lost", "camera_error")]
    assert float(np.ptp(moved, axis=0).max()) > 0.005  # the hands moved the device


# ------------------------------------------------------------------ players
def play_virtual(game: str) -> None:
    # emg-trigger's calibration first asks for rest: its player's muscles act after 7 s
    seconds = 10.0 if game == "emg-trigger" else SECONDS
    played = positions(headless_session(game, seed=5, player={}, seconds=99), None, None, seconds)
    idle = positions(headless_session(game, seed=5, seconds=99), None, None, seconds)
    assert float(np.max(np.abs(played - idle))) > 1e-4


def main_py(*args: str, timeout: float = 120.0) -> dict:
    proc = subprocess.run(
        [sys.executable, str(ROOT / "main.py"), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def refused_lsl(game: str) -> None:
    """An EMG stream for a game that reads no EMG is refused in one line, exit 2 (it
    would play on zeros)."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "main.py"), "play", game, "--headless", "--no-record",
         "--device", "lsl:type=EMG,timeout=0.2", "--seconds", "1"],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert "reads no EMG" in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def play_udp(game: str, tmp_path: Path) -> None:
    from devices.udp_robot import __name__ as robot_module

    spec = levels_base.get(game)
    n_dof = int(spec.make_device(spec.default_config()).profile.n_dof)
    port = free_udp_port()
    shape = ["--tools", "2"] if game == "ring-wire" else ["--dof", str(n_dof)]
    robot = subprocess.Popen(
        [sys.executable, "-m", robot_module, "--game", f"127.0.0.1:{port}", *shape]
        + ["--seconds", str(SECONDS + 20)],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        summary = main_py(
            "play", game, "--headless", "--device", f"udp:port={port}", "--seconds", str(SECONDS),
            "--no-record", "--json",
        )  # fmt: skip
    finally:
        robot.terminate()
        robot.wait(timeout=10)
    # paced by the wall clock: most of the control ticks got a fresh sample
    assert summary["samples"] > 0.5 * SECONDS * spec.control_hz, summary


def emg_recording(path: Path, seconds: float = 8.0, rate: float = 200.0) -> Path:
    """A plain-CSV sEMG recording: 8 channels of Myo-like values, rest with bursts."""
    rng = np.random.default_rng(3)
    n = round(seconds * rate)
    t = np.arange(n) / rate
    label = np.where((t % 4.0) > 2.0, 1 + (t // 4.0 % 2).astype(int), 0)
    gain = np.where(label == 0, 3.0, 25.0)[:, None]
    x = np.clip(np.rint(rng.normal(0.0, 1.0, (n, 8)) * gain), -128, 127).astype(int)
    rows = ["c1,c2,c3,c4,c5,c6,c7,c8,label"]
    rows += [",".join(map(str, r)) + f",{lab}" for r, lab in zip(x, label, strict=True)]
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    return path


def play_lsl(game: str, tmp_path: Path) -> None:
    pylsl = pytest.importorskip("pylsl")
    from devices.emg_replay import load_emg

    samples, _labels = load_emg(emg_recording(tmp_path / "emg.csv"))
    source_id = f"conformance-{time.monotonic_ns()}"
    info = pylsl.StreamInfo("conformance", "EMG", samples.shape[1], 200.0, "float32", source_id)
    outlet = pylsl.StreamOutlet(info)
    stop = threading.Event()

    def push() -> None:
        i = 0
        while not stop.is_set():
            outlet.push_sample(samples[i % len(samples)].tolist())
            i += 1
            stop.wait(1.0 / 200.0)

    pusher = threading.Thread(target=push, daemon=True)
    pusher.start()
    try:
        summary = main_py(
            "play", game, "--headless", "--device",
            f"lsl:type=EMG,source_id={source_id},timeout=2", "--seconds", str(SECONDS + 2),
            "--set", "emg_rate=200", "--no-record", "--json",
        )  # fmt: skip
    finally:
        stop.set()
        pusher.join(timeout=5)
    assert summary["samples"] > 0, summary


def play_recordings(game: str, tmp_path: Path) -> None:
    db = tmp_path / "sessions.db"
    recorded = main_py(
        "play", game, "--headless", "--player", "virtual", "--seconds", str(SECONDS),
        "--seed", "5", "--db", str(db), "--json",
    )  # fmt: skip
    sid = recorded["session_id"]
    replayed = main_py(
        "play", game, "--headless", "--device", f"replay:session={sid}", "--db", str(db),
        "--no-record", "--json",
    )  # fmt: skip
    assert replayed["samples"] > 0 and replayed["duration_s"] >= SECONDS - 0.1, replayed
    if game == "emg-trigger":
        csv = emg_recording(tmp_path / "emg.csv")
        played = main_py(
            "play", game, "--headless", "--device", f"emgfile:path={csv}", "--seconds",
            str(SECONDS), "--set", "emg_rate=200", "--no-record", "--json",
        )  # fmt: skip
        assert played["samples"] > 0, played


# ------------------------------------------------------------------ the cells
@pytest.mark.parametrize(
    ("row", "game", "plays"),
    CELLS,
    ids=[f"{r.replace(' ', '_')}-{g}-{'plays' if p else 'not'}" for r, g, p in CELLS],
)
def test_cell(row: str, game: str, plays: bool, tmp_path: Path, request) -> None:
    if row in ("keyboard", "mouse", "gamepad"):
        play_hub(row, game, plays, tmp_path)
    elif row == "camera":
        scenes = request.getfixturevalue("camera_scenes")
        play_camera(game, plays, scenes.get(game, scenes["other"]))
    elif row == "LSL" and not plays:
        refused_lsl(game)
    elif not plays:
        pytest.skip(f"{row} does not play {game} (the table's –)")
    elif row == "virtual player":
        play_virtual(game)
    elif row == "UDP robot":
        play_udp(game, tmp_path)
    elif row == "LSL":
        play_lsl(game, tmp_path)
    elif row == "recordings":
        play_recordings(game, tmp_path)
    else:
        raise AssertionError(f"no way to play the table's row {row!r}")
