"""Hostile config, script and settings files: one line on stderr, exit 2, no hang, no traceback."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "conformance"))
import probe_level  # noqa: E402

from game import cli  # noqa: E402
from game.runtime.settings import UserSettings  # noqa: E402
from game.runtime.textfiles import MAX_TEXT_BYTES, TextFileError, parse_toml, read_text_file  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
GAME = probe_level.NAME
OPTIONS = ("--config", "--script")


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def play(capsys: pytest.CaptureFixture[str], option: str, path: Path) -> tuple[int, str]:
    code, out, err = run(capsys, "play", GAME, "--headless", "--no-record", option, str(path))
    assert out == ""
    return code, err


def nested_toml(depth: int) -> str:
    return "a = " + "[" * depth + "]" * depth + "\n"


@pytest.mark.parametrize("option", OPTIONS)
def test_deeply_nested_toml_is_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, option: str
) -> None:
    p = tmp_path / "deep.toml"
    p.write_text(nested_toml(5000), encoding="utf-8")  # ~10 kB: under the size limit
    code, err = play(capsys, option, p)
    assert code == 2
    assert err.count("\n") == 1 and "nested too deeply" in err and "deep.toml" in err


@pytest.mark.parametrize("option", OPTIONS)
def test_dev_zero_is_refused_without_reading_it(
    capsys: pytest.CaptureFixture[str], option: str
) -> None:
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero on this platform")
    code, err = play(capsys, option, Path("/dev/zero"))
    assert code == 2
    assert err.count("\n") == 1 and "is a device" in err


@pytest.mark.parametrize("option", OPTIONS)
def test_directory_is_refused(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, option: str
) -> None:
    code, err = play(capsys, option, tmp_path)
    assert code == 2
    assert err.count("\n") == 1 and "is a directory" in err


@pytest.mark.parametrize("option", OPTIONS)
def test_file_over_one_mib_is_refused(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, option: str
) -> None:
    p = tmp_path / "big.toml"
    # valid TOML, so only the size can refuse it
    p.write_text("# padding\n" * (MAX_TEXT_BYTES // 10 + 1), encoding="utf-8")
    assert p.stat().st_size > MAX_TEXT_BYTES
    code, err = play(capsys, option, p)
    assert code == 2
    assert err.count("\n") == 1 and "larger than 1024 KiB" in err


def test_exactly_one_mib_is_still_read(tmp_path: Path) -> None:
    p = tmp_path / "edge.toml"
    line = "# padding\n"
    p.write_text(line * (MAX_TEXT_BYTES // len(line)) + "#" * (MAX_TEXT_BYTES % len(line)))
    assert p.stat().st_size == MAX_TEXT_BYTES
    assert parse_toml(read_text_file(p), str(p)) == {}


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this platform")
@pytest.mark.parametrize("option", OPTIONS)
def test_fifo_is_refused_without_waiting(tmp_path: Path, option: str) -> None:
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    env = dict(os.environ, SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy")
    # a subprocess, so that a hang (the bug) fails the test instead of stalling the suite
    proc = subprocess.run(
        [sys.executable, str(ROOT / "main.py"), "play", "tunnels", "--headless", "--no-record",
         option, str(fifo)],
        capture_output=True, text=True, timeout=120, env=env, cwd=ROOT,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "FIFO" in proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this platform")
def test_settings_file_that_is_a_fifo_only_warns(tmp_path: Path) -> None:
    fifo = tmp_path / "settings.toml"
    os.mkfifo(fifo)
    settings = UserSettings.load(fifo)
    assert settings.error is not None and "FIFO" in settings.error


def test_nested_settings_file_only_warns(tmp_path: Path) -> None:
    p = tmp_path / "settings.toml"
    p.write_text(nested_toml(5000), encoding="utf-8")
    settings = UserSettings.load(p)
    assert settings.error is not None and "nested too deeply" in settings.error


def test_parse_errors_are_one_line() -> None:
    with pytest.raises(TextFileError) as info:
        parse_toml('a = 1\nb = "unterminated\n', "x.toml")
    assert "\n" not in str(info.value) and str(info.value).startswith("x.toml: not valid TOML")
