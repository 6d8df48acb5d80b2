"""What a session is asked to run: options, their parsers, seeds, plain JSON values.

:class:`SessionOptions` mirrors ``python main.py play``; the menu, plans,
studies and replays build one too. Nothing here opens a device or a database
(that is :mod:`game.runtime.build`).
"""

from __future__ import annotations

import math
import secrets
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any  # Any: plain JSON-like values

import numpy as np

from devices.registry import CAMERA_SOURCE, CAMERA_SOURCES, INPUT_SOURCES

FRAME_HZ = 60


class SessionError(ValueError):
    """The session cannot be built as asked (bad option); the message says why."""


#: the key of a virtual player's saved state (per subject and game, see SessionStore.load_state)
PLAYER_STATE = "player"


#: ``--input`` values: one source, ``all``, or several joined by ``+`` (``keyboard+gamepad``)
INPUT_CHOICES: tuple[str, ...] = (*INPUT_SOURCES, "all")


@dataclass
class SessionOptions:
    """What to run. Mirrors ``python main.py play``.

    Attributes:
        game: registry name of the level.
        device: device name (see devices.registry), "sim" = the level's simulated device.
        subject: pseudonymous subject ID; must exist in the store.
        protocol: one of the level's protocols.
        seed: session seed; None draws one (it is stored with the session).
        db: session store path; None = the per-user default.
        config_file: TOML file of level parameters.
        overrides: ``--set NAME=VALUE`` pairs (applied over the config file).
        player: ``"virtual"`` or ``"virtual:key=value,..."``; None = human input only.
        seconds: stop after this much session time, s; None = until the protocol ends.
        script: scripted playthrough (TOML, docs/scripts.md).
        record: write the session to the store.
        device_options: backend options (e.g. replay ``session=ID``).
        saved_values: parameter values saved by the settings menu; applied under
            the config file and ``--set`` (windowed runs only; headless runs
            depend on their arguments alone).
        input: which human inputs may play (``--input``): ``keyboard``,
            ``mouse``, ``gamepad``, ``all`` or several joined by ``+``; None =
            all of them (or the one a legacy ``--device keyboard|mouse|gamepad``
            names); ``camera:key=value,...`` is the webcam's markers plus the
            keyboard and gamepad (:func:`camera_input`).
    """

    game: str
    device: str = "sim"
    subject: str | None = None
    protocol: str = "training"
    seed: int | None = None
    db: Path | None = None
    config_file: Path | None = None
    overrides: dict[str, str] = field(default_factory=dict)
    player: str | None = None
    seconds: float | None = None
    script: Path | None = None
    record: bool = True
    device_options: dict[str, str] = field(default_factory=dict)
    saved_values: dict[str, Any] = field(default_factory=dict)
    input: str | None = None


def parse_input(text: str | None) -> tuple[str, ...] | None:
    """``"keyboard"`` -> ``("keyboard",)``, ``"all"`` -> every source; None -> None.

    Raises :class:`SessionError` naming the valid values.
    """
    if text is None:
        return None
    if camera_input(text) is not None:
        return CAMERA_SOURCES
    parts = [p.strip().lower() for p in text.split("+")]
    if "all" in parts and len(parts) == 1:
        return INPUT_SOURCES
    bad = [p for p in parts if p not in INPUT_SOURCES]
    if bad or not parts:
        raise SessionError(
            f"--input {text!r}: use one of {', '.join(INPUT_CHOICES)} "
            "(or several joined by '+', e.g. keyboard+gamepad)"
        )
    return tuple(dict.fromkeys(parts))


def camera_input(text: str | None) -> str | None:
    """The camera options of ``--input camera:key=value,...`` (checked), None for
    another input.

    Raises :class:`SessionError` with the camera's one-line reason
    (``devices.camera.CameraOptions.parse``).
    """
    if text is None:
        return None
    body = text.strip()
    head, sep, rest = body.partition(":")
    if head.strip().lower() != CAMERA_SOURCE:
        return None
    if not sep:
        raise SessionError(
            "--input camera needs its options: camera:source=0|FILE,intrinsics=FILE.json"
            "[,marker_mm=40,dictionary=4x4_50] (docs/camera.md)"
        )
    from devices.camera import CameraError, CameraOptions

    try:
        CameraOptions.parse(rest)
    except CameraError as exc:
        raise SessionError(f"--input camera: {exc}") from None
    return rest


def parse_player(text: str | None) -> tuple[str, dict[str, str]] | None:
    """``"virtual:skill=0.3,noise=0.1"`` -> ``("virtual", {"skill": "0.3", ...})``."""
    if text is None:
        return None
    kind, _, rest = text.partition(":")
    kind = kind.strip()
    if kind != "virtual":
        raise SessionError(f"unknown player {kind!r}; the only player is 'virtual'")
    return kind, parse_options(rest, "--player virtual")


def parse_pair(text: str, what: str) -> tuple[str, str]:
    """``"name = value"`` -> ``("name", "value")`` (the value may be empty or hold commas).

    The one ``key=value`` rule of the CLI (``--set``, ``--device x:...``,
    ``--player virtual:...``), the menu's device options and scripts' tools;
    raises :class:`SessionError` (a ValueError) saying ``what`` expected it.
    """
    key, eq, value = text.partition("=")
    if not eq or not key.strip():
        raise SessionError(f"{what}: expected key=value, got {text.strip()!r}")
    return key.strip(), value.strip()


def parse_options(text: str, what: str) -> dict[str, str]:
    """``"a=1,b=x"`` -> ``{"a": "1", "b": "x"}``; empty text -> ``{}`` (see :func:`parse_pair`)."""
    return dict(parse_pair(part, what) for part in text.split(",") if part.strip())


def new_seed() -> int:
    """A fresh session seed (63 bits, so it fits an SQLite integer)."""
    return secrets.randbits(63)


def _int_seed(ss: np.random.SeedSequence) -> int:
    return int(ss.generate_state(1, np.uint64)[0])


def jsonable(value: Any) -> Any:
    """Plain JSON types for summaries (numpy scalars/arrays, tuples, paths, NaN -> None)."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | set | frozenset):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return [jsonable(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, bool | int | float | str) or value is None:
        return value
    if isinstance(value, Path):
        return str(value)
    return str(value)


@dataclass(frozen=True)
class SessionSeeds:
    """The independent random streams of one session, all from its one seed.

    ``np.random.SeedSequence(seed).spawn(4)``: the level's reset seed, then
    generators for the virtual player, the laws and the device (sensor noise).
    """

    level: int
    player: np.random.Generator
    laws: np.random.Generator
    device: np.random.Generator

    @classmethod
    def from_seed(cls, seed: int) -> SessionSeeds:
        ss_level, ss_player, ss_laws, ss_device = np.random.SeedSequence(seed).spawn(4)
        gen = np.random.Generator
        return cls(
            _int_seed(ss_level),
            gen(np.random.PCG64(ss_player)),
            gen(np.random.PCG64(ss_laws)),
            gen(np.random.PCG64(ss_device)),
        )
