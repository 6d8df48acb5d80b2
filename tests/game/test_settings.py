"""Settings: TOML config files and the per-user settings file, validated by the parameter table."""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "conformance"))
import probe_level  # noqa: E402

from game.runtime.build import build_session
from game.runtime.options import SessionOptions
from game.runtime.settings import (  # noqa: E402
    SettingsError,
    UserSettings,
    dumps_toml,
    read_config_file,
    user_settings_path,
)
from levels import base as levels_base  # noqa: E402
from levels.params import ParameterError  # noqa: E402

SPEC = levels_base.get(probe_level.NAME)


def write(tmp_path: Path, text: str | bytes, name: str = "cfg.toml") -> Path:
    p = tmp_path / name
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text, encoding="utf-8")
    return p


def test_config_file_values_are_parsed(tmp_path: Path) -> None:
    p = write(tmp_path, f'game = "{SPEC.name}"\namplitude = 0.1\ntrial_s = 2\nsession_s = 8\n')
    values = read_config_file(p, SPEC)
    assert values == {"amplitude": 0.1, "trial_s": 2.0, "session_s": 8.0}
    assert isinstance(values["trial_s"], float)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("amplitude = 0.9\n", r"amplitude = 0.9 is out of range \[0, 0.2\] m"),
        ("amplitude = 'big'\n", r"amplitude: 'big' is not a valid float; expected \[0, 0.2\] m"),
        ("speed = 1\n", "unknown parameter 'speed'.*known parameters: amplitude"),
        ("amplitude = [0.1]\n", "amplitude must be a single value"),
        ('game = "tunnels"\n', "this file is for game 'tunnels'"),
        ("trial_s = 9\nsession_s = 4\n", r"trial_s \(9 s\) must not exceed session_s"),
        ("amplitude = 0.1\n[x\n", "not valid TOML"),
    ],
)
def test_bad_config_names_file_parameter_and_range(tmp_path: Path, text: str, message: str) -> None:
    p = write(tmp_path, text)
    with pytest.raises(SettingsError, match=message) as info:
        read_config_file(p, SPEC)
    assert str(info.value).startswith(str(p))


def test_unreadable_config(tmp_path: Path) -> None:
    with pytest.raises(SettingsError, match="no such file"):
        read_config_file(tmp_path / "missing.toml", SPEC)
    with pytest.raises(SettingsError, match="not a UTF-8"):
        read_config_file(write(tmp_path, b"\x89PNG\r\n\x1a\n\xff"), SPEC)


def test_cli_set_wins_over_the_file_and_nothing_is_partly_applied(tmp_path: Path) -> None:
    p = write(tmp_path, "amplitude = 0.1\ndamping = 4.0\n")
    s = build_session(
        SessionOptions(game=SPEC.name, config_file=p, overrides={"damping": "6"}, record=False)
    )
    assert (s.config.amplitude, s.config.damping) == (0.1, 6.0)
    s.finish()
    with pytest.raises(ParameterError, match="damping"):
        build_session(
            SessionOptions(
                game=SPEC.name,
                config_file=p,
                overrides={"amplitude": "0.15", "damping": "-1"},
                record=False,
            )
        )


def test_user_settings_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "conf" / "settings.toml"
    s = UserSettings.load(path)
    assert s.error is None and s.app == {} and s.games == {}
    s.set("subject", "S07")
    s.set("fullscreen", True)
    config = s.set_game_values(SPEC, {"damping": "4.5", "amplitude": 0.05})
    assert config.damping == 4.5
    assert s.games[SPEC.name] == {"damping": 4.5}  # defaults are not stored
    s.save()
    again = UserSettings.load(path)
    assert again.error is None
    assert again.get("subject") == "S07" and again.get("fullscreen") is True
    assert again.config_for(SPEC).damping == 4.5
    assert tomllib.loads(path.read_text(encoding="utf-8"))["games"][SPEC.name]["damping"] == 4.5


def test_user_settings_refuse_bad_values_all_or_nothing(tmp_path: Path) -> None:
    s = UserSettings.load(tmp_path / "settings.toml")
    s.set_game_values(SPEC, {"damping": "4.5"})
    with pytest.raises(ParameterError, match=r"amplitude = 3 is out of range \[0, 0.2\] m"):
        s.set_game_values(SPEC, {"damping": "7", "amplitude": "3"})
    assert s.games[SPEC.name] == {"damping": 4.5}
    with pytest.raises(SettingsError, match="unknown setting"):
        s.set("colour", "red")
    with pytest.raises(SettingsError, match="must be a bool"):
        s.set("fullscreen", "yes")


@pytest.mark.parametrize(
    "content",
    [b"[app\nsubject = 'S01'\n", b"\xff\xfe\xfa", b"[app]\nvolume = 3\n", b"app = 3\n"],
)
def test_corrupted_user_settings_are_reported_and_never_overwritten(
    tmp_path: Path, content: bytes
) -> None:
    path = write(tmp_path, content, "settings.toml")
    s = UserSettings.load(path)
    assert s.error is not None and str(path) in s.error
    assert s.app == {} and s.games == {}
    s.set("subject", "S01")
    with pytest.raises(SettingsError, match="not overwritten"):
        s.save()
    assert path.read_bytes() == content


def test_saved_game_values_that_no_longer_validate_are_refused(tmp_path: Path) -> None:
    path = write(tmp_path, f"[games.{SPEC.name}]\namplitude = 0.5\ndamping = 3\n", "s.toml")
    s = UserSettings.load(path)
    assert s.error is None
    with pytest.raises(SettingsError, match=r"amplitude = 0.5 is out of range"):
        s.config_for(SPEC)


def test_dumps_toml_quotes_and_nests() -> None:
    text = dumps_toml({"app": {"subject": 'S"1', "x": 1.5}, "games": {"a-b": {"k": True}}})
    assert tomllib.loads(text) == {
        "app": {"subject": 'S"1', "x": 1.5},
        "games": {"a-b": {"k": True}},
    }


def test_user_settings_path_is_per_user() -> None:
    p = user_settings_path()
    assert p.name == "settings.toml" and "motortrain" in str(p)
