"""Imports only go down: main -> game -> levels -> adaptation, devices (docs/ARCHITECTURE.md).

Every module's imports are parsed with ``ast`` (module level and inside
functions alike: a lazy import is still a dependency), so a new upward
import anywhere fails here, with no allowlist. Inside a game package, a
submodule must not import the package itself (its ``__init__`` imports the
submodules: a cycle, as tunnels' ``CONTROL_HZ`` once was).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

#: what each layer may import of the project's own packages
ALLOWED: dict[str, frozenset[str]] = {
    "adaptation": frozenset({"adaptation"}),
    "devices": frozenset({"devices"}),
    "levels": frozenset({"levels", "adaptation", "devices"}),
    "game": frozenset({"game", "levels", "adaptation", "devices"}),
}
PROJECT = frozenset({"main", "game", "levels", "adaptation", "devices", "bench", "tests"})

#: upward imports that the seams-devices branch removes (issue 8); strict: this
#: flips to a failure once that branch is merged, and the marks must then go
PENDING: dict[str, str] = {}  # module -> why it still imports upward (strict xfail)


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def imported_modules(source: str, module: str, is_package: bool) -> list[tuple[int, str, bool]]:
    """``(line, absolute module name, names only)`` of every import in ``source``.

    Relative imports are resolved. ``from pkg import a, b`` gives ``pkg`` (with
    ``names only`` True when a or b is not a submodule: names from the
    package's ``__init__``) and ``pkg.a``, ``pkg.b``.
    """
    out: list[tuple[int, str, bool]] = []
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out.extend((node.lineno, alias.name, True) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            subs = [f"{base}.{alias.name}" for alias in node.names]
            out.append((node.lineno, base, not all(_is_module(n) for n in subs)))
            out.extend((node.lineno, n, False) for n in subs)
    return out


def _is_module(name: str) -> bool:
    path = ROOT.joinpath(*name.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def layer_problems(source: str, module: str, is_package: bool = False) -> list[str]:
    """Every import of ``module``'s ``source`` that breaks the layer rules, one line each."""
    layer = module.split(".")[0]
    allowed = ALLOWED.get(layer)
    if allowed is None:
        return []
    problems = []
    own_package = module if is_package else module.rpartition(".")[0]
    seen: set[tuple[int, str]] = set()
    for line, name, from_init in imported_modules(source, module, is_package):
        top = name.split(".")[0]
        if (line, top) in seen:
            continue  # one line per offending import statement
        if top in PROJECT and top not in allowed:
            seen.add((line, top))
            problems.append(
                f"{module}:{line} imports {name} ({layer}/ may import only "
                f"{', '.join(sorted(allowed))})"
            )
        # a game package's submodule taking names from the package's own __init__
        if not is_package and own_package.count(".") >= 1 and name == own_package and from_init:
            problems.append(f"{module}:{line} imports its own package {name} (an import cycle)")
    return problems


def _modules() -> list:
    params = []
    for layer in ALLOWED:
        for path in sorted((ROOT / layer).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            marks = ()
            if rel in PENDING:
                marks = (pytest.mark.xfail(strict=True, reason=PENDING[rel]),)
            params.append(pytest.param(path, id=rel, marks=marks))
    return params


@pytest.mark.parametrize("path", _modules())
def test_imports_only_go_down(path: Path) -> None:
    module = module_name(path)
    source = path.read_text(encoding="utf-8")
    problems = layer_problems(source, module, is_package=path.name == "__init__.py")
    assert not problems, "\n".join(problems)


def test_every_layer_has_modules_to_check() -> None:
    for layer in ALLOWED:
        assert list((ROOT / layer).rglob("*.py")), layer


@pytest.mark.parametrize(
    ("source", "module", "expect"),
    [
        ("from game.store import SessionStore", "devices.replay", "imports game.store"),
        ("def f():\n    import game.runtime.session\n", "levels.x.y", "imports game.runtime"),
        ("from levels.base import InputState", "devices.input_hub", "imports levels.base"),
        ("from devices.base import Sample", "adaptation.law", "imports devices.base"),
        ("from .. import session", "game.x", ""),  # game may import game
        ("from ...game import loop", "levels.tunnels.model", "imports game"),
        ("from levels.tunnels import CONTROL_HZ", "levels.tunnels.learning", "import cycle"),
        ("from levels.tunnels.config import CONTROL_HZ", "levels.tunnels.learning", ""),
        ("from levels.tunnels import config", "levels.tunnels.learning", ""),
        ("import main", "game.cli", "imports main"),
        ("import numpy, pygame", "levels.tunnels.view", ""),
    ],
)
def test_the_rule_catches_what_it_should(source: str, module: str, expect: str) -> None:
    problems = layer_problems(source, module)
    if expect:
        assert any(expect in p for p in problems), problems
    else:
        assert problems == []
