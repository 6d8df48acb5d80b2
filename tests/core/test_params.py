from __future__ import annotations

from dataclasses import dataclass

import pytest

from levels.params import ParameterError, apply_overrides, param, table


@dataclass(frozen=True)
class Cfg:
    gain: float = param(0.5, min=-1.0, max=1.0, unit="", help="assistance gain", live=True)
    width_mm: float = param(20.0, min=1.0, max=100.0, unit="mm")
    trials: int = param(10, min=1, max=50)
    sound: bool = param(True)
    condition: str = param("bls", choices=("unassisted", "fixed-step", "bls"))

    def validate(self) -> None:
        if self.trials > 40 and self.width_mm < 2:
            raise ValueError("too many trials for such a narrow tunnel")


def test_table_rows() -> None:
    rows = table(Cfg)
    assert list(rows) == ["gain", "width_mm", "trials", "sound", "condition"]
    assert rows["gain"].type is float and rows["gain"].live
    assert rows["trials"].type is int
    assert rows["width_mm"].describe_range() == "[1, 100] mm"


def test_apply_parses_strings() -> None:
    cfg = apply_overrides(
        Cfg(), {"gain": "-0.25", "trials": "12", "sound": "off", "condition": "fixed-step"}
    )
    assert cfg == Cfg(gain=-0.25, trials=12, sound=False, condition="fixed-step")


@pytest.mark.parametrize(
    ("name", "raw", "needle"),
    [
        ("gain", "2", "gain = 2 is out of range [-1, 1]"),
        ("gain", "nan", "not finite"),
        ("gain", "abc", "not a valid float"),
        ("trials", "1.5", "not a valid int"),
        ("trials", True, "not a valid int"),
        ("sound", "maybe", "true or false"),
        ("condition", "magic", "one of unassisted, fixed-step, bls"),
        ("nope", "1", "unknown parameter 'nope'"),
    ],
)
def test_bad_values_name_the_parameter(name: str, raw: object, needle: str) -> None:
    with pytest.raises(ParameterError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        apply_overrides(Cfg(), {name: raw})


def test_nothing_partly_applied() -> None:
    cfg = Cfg()
    with pytest.raises(ParameterError):
        apply_overrides(cfg, {"gain": "0.1", "width_mm": "1000"})
    assert cfg == Cfg()


def test_cross_field_validation() -> None:
    with pytest.raises(ParameterError, match="narrow"):
        apply_overrides(Cfg(), {"trials": "45", "width_mm": "1.5"})
