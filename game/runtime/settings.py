"""Settings: level config files (TOML) and the per-user settings file.

Both are validated against the level's parameter table
(:func:`levels.params.table`), the same table the CLI's ``--set``, the settings
menu and the therapist overlay use. Rules:

- an invalid value is refused with a message naming the parameter and its
  range, and nothing of that file (or that change) is applied;
- a corrupted or unreadable file gets a clear message naming the file, and it
  is never overwritten: :meth:`UserSettings.save` refuses until the user has
  fixed or moved it.

Level config file (``--config FILE.toml``)::

    game = "tunnels"        # optional; when present it must match the game played
    amplitude = 0.4         # any parameter of the game's table, by name
    window_s = 2.0

Per-user settings file (written by the settings menu, at
:func:`user_settings_path`; ``$MOTORTRAIN_SETTINGS`` overrides the place)::

    [app]
    subject = "S07"
    game = "tunnels"
    device = "sim"
    protocol = "training"
    fullscreen = false
    store_free_text = false  # privacy: store typed pause reasons (game/store/privacy.py)
    store_notes = true      # keep therapist notes in the database (game/store/therapy.py)
    high_contrast = false   # true: the high-contrast palette (game/ui/theme.py)

    [games.tunnels]
    amplitude = 0.4
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any  # Any: parameter and setting values as read from TOML

from game.runtime.textfiles import TextFileError, parse_toml, read_text_file
from game.store import SessionStore, default_db_path
from levels.base import LevelConfig, LevelSpec
from levels.params import ParameterError, apply_overrides

APP_NAME = "motortrain"
SETTINGS_FILE = "settings.toml"
SETTINGS_ENV = "MOTORTRAIN_SETTINGS"
#: keys of the ``[app]`` table and their types
APP_KEYS: dict[str, type] = {
    "subject": str,
    "game": str,
    "device": str,
    "protocol": str,
    "fullscreen": bool,
    "high_contrast": bool,
    "db": str,
    # privacy (game/store/privacy.py): store free text typed by a person, e.g. script pause reasons
    "store_free_text": bool,
    # therapist notes are kept in the lab's database unless this is false (game/store/therapy.py)
    "store_notes": bool,
    # UI size factor over the window's own scale (game.ui.layout.SETTING_RANGE)
    "ui_scale": float,
    # therapist console: window, overlay or off (CONSOLE_MODES)
    "console": str,
}
#: ``1`` or ``0`` overrides ``app.store_free_text``
FREE_TEXT_ENV = "MOTORTRAIN_STORE_FREE_TEXT"
#: ``1`` or ``0`` overrides ``app.store_notes``
NOTES_ENV = "MOTORTRAIN_STORE_NOTES"


def override_text(value: Any) -> str:
    """A parsed parameter value as the exact ``--set NAME=VALUE`` text that gives it back
    (booleans as ``true``/``false``; numbers in full, never rounded)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


class SettingsError(ValueError):
    """A settings or config file was refused; the message names the file."""


def _read_toml(path: Path) -> dict[str, Any]:
    """A config or settings file: a regular file of at most 1 MiB, parsed (``textfiles``)."""
    try:
        return parse_toml(read_text_file(path), str(path))
    except TextFileError as exc:
        raise SettingsError(str(exc)) from None


def validate_values(spec: LevelSpec, values: Mapping[str, Any], where: str) -> dict[str, Any]:
    """Parse every value against ``spec``'s table and check the whole config.

    Returns the parsed values; raises :class:`SettingsError` naming ``where``,
    the parameter and its range. Nothing is returned partly.
    """
    rows = spec.parameters()
    parsed: dict[str, Any] = {}
    for name, raw in values.items():
        row = rows.get(name)
        if row is None:
            known = ", ".join(sorted(rows)) or "(none)"
            raise SettingsError(
                f"{where}: unknown parameter {name!r} for {spec.name}; known parameters: {known}"
            )
        if isinstance(raw, dict | list):
            raise SettingsError(
                f"{where}: {name} must be a single value, expected {row.describe_range()}"
            )
        try:
            parsed[name] = row.parse(raw)
        except ParameterError as exc:
            raise SettingsError(f"{where}: {exc}") from None
    try:
        apply_overrides(spec.default_config(), parsed)  # the config's own cross-checks
    except ParameterError as exc:
        raise SettingsError(f"{where}: {exc}") from None
    return parsed


def read_config_file(path: str | Path, spec: LevelSpec) -> dict[str, Any]:
    """Read a level config file (module docstring) and return its validated values."""
    p = Path(path)
    data = _read_toml(p)
    game = data.pop("game", None)
    if game is not None and game != spec.name:
        raise SettingsError(f"{p}: this file is for game {game!r}, not {spec.name!r}")
    return validate_values(spec, data, str(p))


def user_settings_path() -> Path:
    """``$MOTORTRAIN_SETTINGS`` if set, else ``settings.toml`` in the per-user config directory."""
    env = os.environ.get(SETTINGS_ENV)
    if env:
        return Path(env).expanduser()
    import platformdirs

    return Path(platformdirs.user_config_dir(APP_NAME, appauthor=False)) / SETTINGS_FILE


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise SettingsError(f"cannot store non-finite value {value!r}")
        return repr(value)
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"')
        escaped = "".join(c if c.isprintable() else f"\\u{ord(c):04x}" for c in escaped)
        return f'"{escaped}"'
    raise SettingsError(f"cannot store {type(value).__name__} value {value!r}")


def _toml_key(key: str) -> str:
    if key and all(c.isalnum() or c in "_-" for c in key):
        return key
    return _toml_value(key)


def dumps_toml(data: Mapping[str, Any]) -> str:
    """Write a two-level mapping of scalars (``{"app": {...}, "games": {"x": {...}}}``) as TOML."""
    lines: list[str] = []

    def table(prefix: str, values: Mapping[str, Any]) -> None:
        scalars = {k: v for k, v in values.items() if not isinstance(v, Mapping)}
        subs = {k: v for k, v in values.items() if isinstance(v, Mapping)}
        if prefix and (scalars or not subs):
            lines.append(f"[{prefix}]")
        for k, v in scalars.items():
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
        if prefix and (scalars or not subs):
            lines.append("")
        for k, v in subs.items():
            table(f"{prefix}.{_toml_key(k)}" if prefix else _toml_key(k), v)

    table("", data)
    return "\n".join(lines).rstrip() + "\n"


class UserSettings:
    """The per-user settings file: app choices and per-game parameter values.

    Load with :meth:`load`. When the file is corrupted or unreadable,
    ``error`` holds the message to show, the defaults are used and
    :meth:`save` refuses to overwrite the file.
    """

    def __init__(self, path: Path, data: dict[str, Any] | None = None, error: str | None = None):
        self.path = path
        self.error = error
        data = data or {}
        self.app: dict[str, Any] = dict(data.get("app", {}))
        self.games: dict[str, dict[str, Any]] = {
            k: dict(v) for k, v in data.get("games", {}).items()
        }

    @classmethod
    def load(cls, path: str | Path | None = None) -> UserSettings:
        """Read the file; a missing file gives empty settings, a broken one sets ``error``."""
        p = Path(path) if path is not None else user_settings_path()
        if not p.exists():
            return cls(p)
        try:
            data = _read_toml(p)
            cls._check_shape(data, p)
        except SettingsError as exc:
            return cls(p, error=f"{exc}. Using defaults; the file will not be overwritten.")
        return cls(p, data)

    @staticmethod
    def _check_shape(data: dict[str, Any], p: Path) -> None:
        unknown = set(data) - {"app", "games"}
        if unknown:
            raise SettingsError(f"{p}: unknown table(s) {', '.join(sorted(unknown))}")
        app = data.get("app", {})
        if not isinstance(app, dict):
            raise SettingsError(f"{p}: [app] must be a table")
        for key, value in app.items():
            want = APP_KEYS.get(key)
            if want is None:
                raise SettingsError(f"{p}: unknown setting app.{key}")
            if not isinstance(value, want) or (want is not bool and isinstance(value, bool)):
                raise SettingsError(f"{p}: app.{key} must be a {want.__name__}")
        games = data.get("games", {})
        if not isinstance(games, dict) or not all(isinstance(v, dict) for v in games.values()):
            raise SettingsError(f"{p}: [games.NAME] must be tables of parameter values")

    def get(self, key: str, default: Any = None) -> Any:
        return self.app.get(key, default)

    def set(self, key: str, value: Any) -> None:
        """Set an ``[app]`` value (validated type); call :meth:`save` to write."""
        want = APP_KEYS.get(key)
        if want is None:
            raise SettingsError(f"unknown setting {key!r}; settings: {', '.join(APP_KEYS)}")
        if not isinstance(value, want) or (want is not bool and isinstance(value, bool)):
            raise SettingsError(f"setting {key} must be a {want.__name__}, got {value!r}")
        self.app[key] = value

    def game_values(self, spec: LevelSpec) -> dict[str, Any]:
        """The saved, validated parameter values of one game (empty when none).

        Raises :class:`SettingsError` when the saved values no longer pass the
        table (e.g. a range changed); none of them is used then.
        """
        values = self.games.get(spec.name, {})
        return validate_values(spec, values, f"{self.path} [games.{spec.name}]")

    def config_for(self, spec: LevelSpec) -> LevelConfig:
        """The game's default config with the saved values applied."""
        return apply_overrides(spec.default_config(), self.game_values(spec))

    def set_game_values(self, spec: LevelSpec, values: Mapping[str, Any]) -> LevelConfig:
        """Validate ``values`` (all or nothing), keep them and return the new config.

        Values equal to the default are dropped from the file. Raises
        :class:`~levels.params.ParameterError` naming the parameter and range.
        """
        merged = {**self.games.get(spec.name, {}), **values}
        rows = spec.parameters()
        parsed: dict[str, Any] = {}
        for name, raw in merged.items():
            row = rows.get(name)
            if row is None:
                known = ", ".join(sorted(rows)) or "(none)"
                raise ParameterError(f"unknown parameter {name!r}; known parameters: {known}")
            parsed[name] = row.parse(raw)
        config = apply_overrides(spec.default_config(), parsed)
        self.games[spec.name] = {k: v for k, v in parsed.items() if v != rows[k].default}
        return config

    def to_dict(self) -> dict[str, Any]:
        return {"app": dict(self.app), "games": {k: dict(v) for k, v in self.games.items() if v}}

    def save(self) -> None:
        """Write the file atomically; refuses when it was loaded corrupted."""
        if self.error is not None:
            raise SettingsError(
                f"{self.path} could not be read, so it is not overwritten; "
                "fix or move the file first"
            )
        text = "# motortrain settings, written by the settings menu\n" + dumps_toml(self.to_dict())
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".settings-", suffix=".toml", dir=self.path.parent)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(text)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self.path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise


def store_free_text_allowed() -> bool:
    """Whether the lab allows storing free text a person typed (default: no).

    ``$MOTORTRAIN_STORE_FREE_TEXT`` (``1``/``0``) wins over the per-user
    setting ``app.store_free_text``; an unreadable settings file means no.
    """
    env = os.environ.get(FREE_TEXT_ENV)
    if env is not None and env.strip():
        return env.strip().lower() in ("1", "true", "yes", "on")
    settings = UserSettings.load()
    return settings.error is None and settings.get("store_free_text", False) is True


def store_notes_allowed() -> bool:
    """Whether therapist notes are stored (default: yes, in the lab's database).

    ``$MOTORTRAIN_STORE_NOTES`` (``1``/``0``) wins over the per-user setting
    ``app.store_notes``; an unreadable settings file keeps the default.
    """
    env = os.environ.get(NOTES_ENV)
    if env is not None and env.strip():
        return env.strip().lower() in ("1", "true", "yes", "on")
    settings = UserSettings.load()
    return settings.error is not None or settings.get("store_notes", True) is not False


def open_store(path: str | os.PathLike[str] | None = None, **options: Any) -> SessionStore:
    """The session store at ``path`` (None: the default location) with the lab's free-text
    policy (:func:`store_free_text_allowed`, :func:`store_notes_allowed`); ``options`` as
    :class:`SessionStore`'s."""
    options.setdefault("keep_free_text", store_free_text_allowed())
    options.setdefault("keep_notes", store_notes_allowed())
    return SessionStore(Path(path) if path is not None else default_db_path(), **options)


CONSOLE_MODES = ("window", "overlay", "off")


def parse_console_mode(text: str | None) -> str | None:
    """``window``, ``overlay`` or ``off`` (any case); None or ``auto`` -> None; else ValueError."""
    if text is None:
        return None
    mode = text.strip().lower()
    if mode in ("", "auto"):
        return None
    if mode not in CONSOLE_MODES:
        raise ValueError(f"--console must be one of {', '.join(CONSOLE_MODES)}, got {text!r}")
    return mode
