"""What the session database and its exports may hold about people and machines.

Session files are research data that leave the lab, so (docs/data-format.md,
"What leaves the lab"):

- no local paths and no file names: a path names its user's home directory,
  and a file's name can carry a person's name (``anna-meier.toml``). A file
  is stored as its extension and the SHA-256 of its content
  (:func:`file_reference`), and any other absolute path in stored text
  becomes ``[file]`` and its extension (:func:`scrub_paths`);
- no robot address or key file: of the device options, ``robot=HOST:PORT``
  keeps its port only (a loopback IP literal stays), a bind ``host`` that is
  not loopback becomes ``[address]`` and ``key=FILE`` becomes ``[key file]``
  (:func:`scrub_device_options`); any IP address other than loopback left in
  a session's config is replaced too;
- no free text typed by a person (a script's pause reason) unless the lab
  allows it: such text is marked :class:`FreeText` where it is read and
  replaced by :data:`FREE_TEXT_PLACEHOLDER` when stored (:func:`redact_free_text`);
- no network addresses in exports (:func:`redact_addresses`);
- no host name: the recording machine is a random per-install identifier
  (:func:`install_id`), not a hash of its name, which a dictionary of host
  names would reverse.
"""

from __future__ import annotations

import hashlib
import ipaddress
import logging
import os
import re
import secrets
import stat
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any  # Any: JSON-like values and SQLite row values

log = logging.getLogger(__name__)

APP_NAME = "motortrain"
#: overrides the per-user data directory (the install identifier lives there)
DATA_DIR_ENV = "MOTORTRAIN_DATA_DIR"
INSTALL_ID_FILE = "install-id"
FREE_TEXT_PLACEHOLDER = "[free text not stored]"
ADDRESS_PLACEHOLDER = "[address]"
#: stands for an absolute path inside a stored message (followed by its extension)
FILE_PLACEHOLDER = "[file]"
#: the stored value of the ``key=FILE`` device option: authentication was on, no path
KEY_PLACEHOLDER = "[key file]"
_EXTENSION = re.compile(r"[A-Za-z0-9]{1,10}")
#: the event data key listing which keys hold free text kept by permission
FREE_TEXT_KEYS = "free_text_keys"
#: files larger than this are referenced by name only (no content hash), bytes
MAX_HASH_BYTES = 64 << 20
_INSTALL_ID_RE = re.compile(r"[0-9a-f]{32}")
# an absolute POSIX or Windows path inside longer text: '/home/ann/x.toml', 'C:\Users\ann\x'
_PATH_IN_TEXT = re.compile(r"(?<![\w.:/\\])(?:[A-Za-z]:[\\/]|/|~[\\/])[^\s'\",;()\[\]{}<>]*")
_IPV4 = re.compile(r"(?<![\w.])(?:\d{1,3}\.){3}\d{1,3}(?![\w.])")
_IPV6 = re.compile(r"(?<![\w:])\[?[0-9A-Fa-f]{0,4}(?::[0-9A-Fa-f]{0,4}){2,7}(?:%\w+)?\]?(?![\w:])")


class FreeText(str):
    """Text a person typed (e.g. a script's pause reason): not stored unless allowed."""

    __slots__ = ()


# -- files ---------------------------------------------------------------------------


def file_sha256(path: str | os.PathLike[str], limit: int = MAX_HASH_BYTES) -> str | None:
    """SHA-256 (hex) of a regular file's bytes; None when unreadable, not regular or too big."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    except OSError:
        return None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_size > limit:
            return None
        h = hashlib.sha256()
        while chunk := os.read(fd, 1 << 20):
            h.update(chunk)
        return h.hexdigest()
    except OSError:
        return None
    finally:
        os.close(fd)


def file_extension(name: str) -> str:
    """The last extension of a file name, lower case (``".toml"``), or ``""``.

    Only the last one: ``anna.meier.toml`` gives ``.toml``, never ``.meier``. An
    "extension" longer than 10 characters or not made of letters and digits
    is no extension (it may be part of a name).
    """
    base = re.split(r"[\\/]", name.rstrip("\\/"))[-1]
    stem, dot, ext = base.rpartition(".")
    if not dot or not stem or not _EXTENSION.fullmatch(ext):
        return ""
    return "." + ext.lower()


def file_reference(path: str | os.PathLike[str] | None) -> dict[str, Any] | None:
    """``{"ext": ".toml", "sha256": content hash or None}``: a file without its name.

    A file's name, like its folder, can carry a person's name (``anna-meier.toml``,
    ``/home/anna/...``), so neither is kept: the extension says what kind of
    file it was, and the hash tells two runs' files apart (or shows they were
    the same).
    """
    if path is None:
        return None
    text = os.fspath(path)
    return {"ext": file_extension(text), "sha256": file_sha256(Path(text).expanduser())}


def _is_local_path(text: str) -> bool:
    return (
        text.startswith(("/", "~/", "~\\"))
        or text == "~"
        or bool(re.match(r"[A-Za-z]:[\\/]", text))
        or text.startswith("\\\\")
    )


def _cut_paths(text: str) -> str:
    """Absolute paths inside ``text`` replaced by :data:`FILE_PLACEHOLDER` and the
    file's extension (``'[file].toml'``): neither the folders nor the name are kept."""

    def ext_only(m: re.Match[str]) -> str:
        return FILE_PLACEHOLDER + file_extension(m.group(0))

    return _PATH_IN_TEXT.sub(ext_only, text)


def scrub_paths(value: Any) -> Any:
    """``value`` with every local path removed (JSON-like data, recursively).

    A string that is an absolute path (or starts with ``~``) becomes its
    :func:`file_reference`; an absolute path inside longer text (an error
    message) becomes ``[file]`` and its extension. Other values are returned
    as given.
    """
    if isinstance(value, str):
        if _is_local_path(value):
            return file_reference(value)
        if "/" in value or "\\" in value:
            cut = _cut_paths(value)
            return type(value)(cut) if isinstance(value, FreeText) else cut
        return value
    if isinstance(value, os.PathLike):
        return scrub_paths(os.fspath(value))
    if isinstance(value, Mapping):
        return {k: scrub_paths(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [scrub_paths(v) for v in value]
    return value


# -- free text -----------------------------------------------------------------------


def has_free_text(value: Any) -> bool:
    if isinstance(value, FreeText):
        return True
    if isinstance(value, Mapping):
        return any(has_free_text(v) for v in value.values())
    if isinstance(value, list | tuple):
        return any(has_free_text(v) for v in value)
    return False


def redact_free_text(data: Mapping[str, Any], keep: bool) -> dict[str, Any]:
    """Event data with its :class:`FreeText` values replaced, or kept and listed.

    ``keep`` False: each free-text value becomes :data:`FREE_TEXT_PLACEHOLDER`.
    ``keep`` True (the lab allows it): the values stay, and the top-level keys
    holding them are listed under :data:`FREE_TEXT_KEYS`, so an export can
    strip them again.
    """

    def walk(value: Any) -> Any:
        if isinstance(value, FreeText):
            return str(value) if keep else FREE_TEXT_PLACEHOLDER
        if isinstance(value, Mapping):
            return {k: walk(v) for k, v in value.items()}
        if isinstance(value, list | tuple):
            return [walk(v) for v in value]
        return value

    out = {k: walk(v) for k, v in data.items()}
    if keep:
        out[FREE_TEXT_KEYS] = sorted(str(k) for k, v in data.items() if has_free_text(v))
    return out


def strip_free_text(data: Any) -> Any:
    """Event data as exported by default: kept free text replaced by the placeholder."""
    if not isinstance(data, Mapping) or FREE_TEXT_KEYS not in data:
        return data
    keys = data[FREE_TEXT_KEYS] if isinstance(data[FREE_TEXT_KEYS], list) else []
    return {
        k: FREE_TEXT_PLACEHOLDER if k in keys else v for k, v in data.items() if k != FREE_TEXT_KEYS
    }


# -- network addresses -----------------------------------------------------------------


def _redact_text(text: str) -> str:
    def ip4(m: re.Match[str]) -> str:
        try:
            addr = ipaddress.IPv4Address(m.group(0))
        except ValueError:
            return m.group(0)  # e.g. a version number such as 1.2.3.400
        return m.group(0) if addr.is_loopback or addr.is_unspecified else ADDRESS_PLACEHOLDER

    def ip6(m: re.Match[str]) -> str:
        raw = m.group(0)
        try:
            addr = ipaddress.IPv6Address(raw.strip("[]").split("%")[0])
        except ValueError:
            return raw
        return raw if addr.is_loopback or addr.is_unspecified else ADDRESS_PLACEHOLDER

    text = _IPV4.sub(ip4, text)
    return _IPV6.sub(ip6, text) if ":" in text else text


def redact_addresses(value: Any) -> Any:
    """``value`` with every IP address other than loopback replaced by :data:`ADDRESS_PLACEHOLDER`.

    Strings are searched for IPv4 and IPv6 literals (``10.0.0.7``,
    ``10.0.0.7:5000``, ``fe80::1``); JSON-like containers recursively, keys too.
    """
    if isinstance(value, str):
        return _redact_text(value) if ("." in value or ":" in value) else value
    if isinstance(value, Mapping):
        return {redact_addresses(k): redact_addresses(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [redact_addresses(v) for v in value]
    return value


# -- device options --------------------------------------------------------------------


def _loopback_literal(host: str) -> bool:
    try:
        addr = ipaddress.ip_address(host.strip("[]"))
    except ValueError:
        return False  # a host name: even "localhost" is stored as [address]
    return addr.is_loopback or addr.is_unspecified


def scrub_device_options(options: Mapping[str, str]) -> dict[str, Any]:
    """Device options (``--device udp:...``) as a session's config may keep them.

    ``robot=HOST:PORT`` becomes ``[address]:PORT`` (the robot's host name or
    IP address locates the lab's network and may name a person's machine),
    unless HOST is a loopback IP literal; ``host`` (the bind address) likewise
    ``[address]``; ``key=FILE`` becomes :data:`KEY_PLACEHOLDER` (the key file's
    path and name are not kept, nor anything of the key). Every other value
    goes through :func:`scrub_paths` (a replay's ``db`` becomes a
    :func:`file_reference`) and :func:`redact_addresses`.
    """
    out: dict[str, Any] = {}
    for name, value in options.items():
        text = str(value)
        if name == "robot":
            host, sep, port = text.rpartition(":")
            if not sep:
                host, port = text, ""
            kept = host if _loopback_literal(host) else ADDRESS_PLACEHOLDER
            out[name] = f"{kept}:{port}" if port else kept
        elif name == "host":
            out[name] = text if _loopback_literal(text) else ADDRESS_PLACEHOLDER
        elif name == "key":
            out[name] = KEY_PLACEHOLDER
        else:
            out[name] = redact_addresses(scrub_paths(value))
    return out


# -- the install identifier ------------------------------------------------------------


def user_data_dir() -> Path:
    """``$MOTORTRAIN_DATA_DIR`` if set, else the per-user data directory (platformdirs)."""
    env = os.environ.get(DATA_DIR_ENV)
    if env:
        return Path(env).expanduser()
    import platformdirs

    return Path(platformdirs.user_data_path(APP_NAME, appauthor=False))


_install_ids: dict[Path, str] = {}


def _read_id(path: Path) -> str | None:
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError:
        return None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return None
        text = os.read(fd, 256).decode("ascii", "replace").strip()
    except OSError:
        return None
    finally:
        os.close(fd)
    return text if _INSTALL_ID_RE.fullmatch(text) else None


def _create_id(path: Path) -> str | None:
    """Write a new identifier unless another process just did; returns the one on file."""
    new = secrets.token_hex(16)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:
        return _read_id(path)
    except OSError:
        return None
    try:
        os.write(fd, (new + "\n").encode("ascii"))
    finally:
        os.close(fd)
    return new


def install_id(data_dir: Path | None = None) -> str:
    """This installation's random identifier (32 hex digits), created once.

    Kept in ``install-id`` in the per-user data directory. A damaged file is
    replaced. Where that directory cannot be written, a per-user file in the
    temporary directory is used, and failing that an identifier for this
    process only (crash recovery then treats other processes' sessions as
    another machine's).
    """
    where = data_dir if data_dir is not None else user_data_dir()
    cached = _install_ids.get(where)
    if cached is not None:
        return cached
    uid = os.getuid() if hasattr(os, "getuid") else 0
    candidates = [where / INSTALL_ID_FILE, Path(tempfile.gettempdir()) / f"{APP_NAME}-{uid}-id"]
    found = None
    for path in candidates:
        found = _read_id(path)
        if found is None:
            if path.exists():  # damaged: replace it
                try:
                    path.unlink()
                except OSError:
                    continue
            found = _create_id(path)
        if found is not None:
            break
    if found is None:
        log.warning("no writable place for the install identifier; using one for this process")
        found = secrets.token_hex(16)
    _install_ids[where] = found
    return found
