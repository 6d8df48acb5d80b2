"""A renamed or broken module of the project fails its tests; it never skips them.

``pytest.importorskip`` is for optional third-party packages; on the project's
own packages (or its required dependencies, which ``make test`` installs) it
would turn a broken import into a quiet skip.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
OWN = ("game", "levels", "devices", "adaptation", "bench", "tests", "main")


def importorskips(source: str) -> list[tuple[int, str]]:
    """``(line, module)`` of every ``importorskip("module")`` call in ``source``."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute | ast.Name)
            and getattr(node.func, "attr", getattr(node.func, "id", "")) == "importorskip"
            and node.args
            and isinstance(node.args[0], ast.Constant)
        ):
            found.append((node.lineno, str(node.args[0].value)))
    return found


def test_no_test_skips_when_a_project_module_fails_to_import() -> None:
    files = sorted([*ROOT.joinpath("tests").rglob("*.py"), *ROOT.joinpath("bench").glob("*.py")])
    bad = [
        f"{path.relative_to(ROOT)}:{line} importorskip({name!r})"
        for path in files
        for line, name in importorskips(path.read_text(encoding="utf-8"))
        if name.split(".")[0] in OWN
    ]
    assert not bad, "\n".join(bad)


def test_the_check_sees_a_project_importorskip() -> None:
    src = 'import pytest\nmod = pytest.importorskip("game.store")\n'
    assert importorskips(src) == [(2, "game.store")]
