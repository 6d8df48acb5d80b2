"""Parameter table: one source of truth for configs, TOML files, CLI and menus.

Config dataclasses declare their fields with :func:`param`; :func:`table`
turns a config class into :class:`Parameter` rows (name, type, min, max,
unit, help) and :func:`apply_overrides` validates and applies a set of
changes all-or-nothing.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any


class ParameterError(ValueError):
    """A parameter value was refused; the message names the parameter and its range."""


@dataclass(frozen=True)
class Parameter:
    """One row of the parameter table.

    ``choices`` is set for string parameters with a fixed set of values;
    ``live`` marks parameters the therapist may change while a session runs.
    """

    name: str
    type: type
    default: Any
    min: float | None = None
    max: float | None = None
    unit: str = ""
    help: str = ""
    choices: tuple[str, ...] = ()
    live: bool = False

    def describe_range(self) -> str:
        if self.choices:
            return "one of " + ", ".join(self.choices)
        if self.type is bool:
            return "true or false"
        if self.type is str:
            return "text (a file path where it names a file)"
        unit = f" {self.unit}" if self.unit else ""
        if self.min is None and self.max is None:
            return "any number" + unit
        if self.max is None:
            return f"at least {self.min:g}{unit}"
        if self.min is None:
            return f"at most {self.max:g}{unit}"
        return f"[{self.min:g}, {self.max:g}]{unit}"

    def parse(self, raw: Any) -> Any:
        """Convert ``raw`` (a string from the CLI/menu or a TOML value) and validate it."""
        value = raw
        try:
            if self.type is bool:
                if isinstance(raw, str):
                    low = raw.strip().lower()
                    if low not in ("true", "false", "1", "0", "yes", "no", "on", "off"):
                        raise ValueError
                    value = low in ("true", "1", "yes", "on")
                elif isinstance(raw, bool):
                    value = raw
                else:
                    raise ValueError
            elif self.type is int:
                if isinstance(raw, bool) or (isinstance(raw, float) and not raw.is_integer()):
                    raise ValueError
                value = int(raw.strip()) if isinstance(raw, str) else int(raw)
            elif self.type is float:
                if isinstance(raw, bool):
                    raise ValueError
                value = float(raw.strip()) if isinstance(raw, str) else float(raw)
            elif self.type is str:
                if not isinstance(raw, str):
                    raise ValueError
                value = raw.strip()
        except (TypeError, ValueError):
            raise ParameterError(
                f"{self.name}: {raw!r} is not a valid {self.type.__name__}; "
                f"expected {self.describe_range()}"
            ) from None
        self.check(value)
        return value

    def check(self, value: Any) -> None:
        if self.choices and value not in self.choices:
            raise ParameterError(f"{self.name}: {value!r} is not {self.describe_range()}")
        if self.type in (int, float):
            if not math.isfinite(value):
                raise ParameterError(f"{self.name}: {value!r} is not finite")
            if (self.min is not None and value < self.min) or (
                self.max is not None and value > self.max
            ):
                raise ParameterError(
                    f"{self.name} = {value:g} is out of range {self.describe_range()}"
                )


def param(
    default: Any,
    *,
    min: float | None = None,  # noqa: A002 - mirrors the table's column names
    max: float | None = None,  # noqa: A002
    unit: str = "",
    help: str = "",  # noqa: A002
    choices: tuple[str, ...] = (),
    live: bool = False,
) -> Any:
    """A dataclass field that carries its row of the parameter table."""
    meta = {"min": min, "max": max, "unit": unit, "help": help, "choices": choices, "live": live}
    return dataclasses.field(default=default, metadata={"param": meta})


_TYPES = {"float": float, "int": int, "bool": bool, "str": str}


def table(config_cls: type) -> dict[str, Parameter]:
    """Rows for every :func:`param` field of a config dataclass, by name."""
    rows: dict[str, Parameter] = {}
    for f in dataclasses.fields(config_cls):
        meta = f.metadata.get("param")
        if meta is None:
            continue
        ftype = f.type if isinstance(f.type, type) else _TYPES.get(str(f.type))
        if ftype is None:
            raise TypeError(f"{config_cls.__name__}.{f.name}: unsupported type {f.type!r}")
        rows[f.name] = Parameter(name=f.name, type=ftype, default=f.default, **meta)
    return rows


def apply_overrides(config: Any, overrides: Mapping[str, Any]) -> Any:
    """Return a copy of ``config`` with ``overrides`` applied, validating all first.

    Raises :class:`ParameterError` naming the first bad parameter; nothing is
    partly applied. Also runs the config's own ``validate()`` if it has one.
    """
    rows = table(type(config))
    parsed: dict[str, Any] = {}
    for name, raw in overrides.items():
        row = rows.get(name)
        if row is None:
            known = ", ".join(sorted(rows)) or "(none)"
            raise ParameterError(f"unknown parameter {name!r}; known parameters: {known}")
        parsed[name] = row.parse(raw)
    new = dataclasses.replace(config, **parsed)
    validate = getattr(new, "validate", None)
    if callable(validate):
        try:
            validate()
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
    return new
