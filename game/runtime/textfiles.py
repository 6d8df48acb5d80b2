"""Reading small user-supplied text files (config, script, settings) defensively.

A config or script path comes from the command line or a settings file, so it
may name anything: a FIFO (reading blocks forever), ``/dev/zero`` (reading
never ends), a huge file, or TOML nested thousands of levels deep (the parser
recurses). :func:`read_text_file` opens without blocking, accepts regular
files only and reads at most :data:`MAX_TEXT_BYTES`; :func:`parse_toml` turns
every parser failure into one :class:`TextFileError` line, also an integer too
long for Python to convert (more than ``sys.get_int_max_str_digits()`` digits,
4300 by default: ``tomllib`` raises a plain ValueError for it).

Every user-supplied TOML file goes through these two: level configs, scripts,
the settings file, plans (:mod:`game.programs.plans`) and study specs
(:mod:`game.study.spec`).
"""

from __future__ import annotations

import os
import stat
import tomllib
from pathlib import Path
from typing import Any  # Any: plain JSON-like values

#: the largest config, script or settings file read, bytes (1 MiB)
MAX_TEXT_BYTES = 1 << 20


class TextFileError(ValueError):
    """A text file was refused; the message is one line and names the file."""


def read_text_file(path: str | os.PathLike[str], limit: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of the regular file ``path``, at most ``limit`` bytes.

    Raises :class:`TextFileError` for a missing or unreadable file, anything
    that is not a regular file (directory, FIFO, device, socket), a file
    longer than ``limit`` bytes, or bytes that are not UTF-8. A FIFO is
    opened with ``O_NONBLOCK``, so refusing it never waits for a writer.
    """
    p = Path(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(p, flags)
    except FileNotFoundError:
        raise TextFileError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise TextFileError(f"{p}: is a directory, not a file") from None
    except OSError as exc:
        raise TextFileError(f"{p}: cannot read: {exc.strerror or exc}") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = (
                "a directory" if stat.S_ISDIR(mode)
                else "a FIFO (named pipe)" if stat.S_ISFIFO(mode)
                else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
                else "a socket" if stat.S_ISSOCK(mode)
                else "a special file"
            )  # fmt: skip
            raise TextFileError(f"{p}: is {kind}, not a regular file")
        chunks: list[bytes] = []
        size = 0
        while size <= limit:
            chunk = os.read(fd, limit + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise TextFileError(f"{p}: cannot read: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    if size > limit:
        raise TextFileError(f"{p}: larger than {limit // 1024} KiB; this is not a config file")
    try:
        return b"".join(chunks).decode("utf-8")
    except UnicodeDecodeError:
        raise TextFileError(f"{p}: not a UTF-8 text file (corrupted?)") from None


def parse_toml(text: str, where: str) -> dict[str, Any]:
    """``tomllib.loads(text)``; any failure is one :class:`TextFileError` line naming ``where``.

    Deep nesting makes the parser recurse past Python's limit; that, an
    integer of more digits than Python converts (``a = 1111...``, 5,000
    digits) and running out of memory are refused like a syntax error.
    """
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise TextFileError(f"{where}: not valid TOML ({' '.join(str(exc).split())})") from None
    except ValueError as exc:  # int() of a number longer than the int_max_str_digits limit
        raise TextFileError(f"{where}: not valid TOML ({_short(exc)})") from None
    except RecursionError:
        raise TextFileError(f"{where}: not valid TOML (nested too deeply)") from None
    except MemoryError:
        raise TextFileError(f"{where}: not valid TOML (too large to parse)") from None


def _short(exc: BaseException) -> str:
    """The first sentence of ``exc``'s message, on one line (Python's message for a long
    integer goes on to advise ``sys.set_int_max_str_digits()``)."""
    text = " ".join(str(exc).split())
    if "integer string conversion" in text:
        return "an integer with too many digits"
    return text.split(";")[0]
