"""Imports only go down: main -> game -> levels -> adaptation, devices (docs/ARCHITECTURE.md).

Every module's imports are parsed with ``ast`` (module level, inside functions
and under ``if TYPE_CHECKING`` alike: a lazy import is still a dependency), so
a new upward import anywhere fails here, with no allowlist. Inside ``game/``
the subpackages are layers too (:data:`GAME_LAYERS`): the store and the
runtime never import the UI, and a screen never imports another screen. Inside
a game package, a submodule must not import the package itself (its
``__init__`` imports the submodules). And no module of the project is part of
an import circle, however long.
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

#: the layers inside game/, lowest first, and which of them each may import
#: (``ui`` is the UI's own toolkit: scenes, layout, theme, charts, formats)
GAME_LAYERS: dict[str, frozenset[str]] = {
    "game": frozenset(),
    "store": frozenset({"store"}),
    "runtime": frozenset({"runtime", "store"}),
    "programs": frozenset({"programs", "runtime", "store"}),
    "study": frozenset({"study", "runtime", "store"}),
    "reports": frozenset({"reports", "programs", "runtime", "store"}),
    "ui": frozenset({"ui", "reports", "programs", "runtime", "store"}),
    "ui.screens": frozenset({"ui", "reports", "programs", "runtime", "store"}),
    "ui.navigation": frozenset({"ui.screens", "ui", "reports", "programs", "runtime", "store"}),
    "ui.app": frozenset(
        {"ui.navigation", "ui.screens", "ui", "reports", "programs", "runtime", "store"}
    ),
    "cli": frozenset(
        {"cli", "ui.app", "ui.screens", "ui", "study", "reports", "programs", "runtime", "store"}
    ),
}


def game_layer(module: str) -> str | None:
    """The layer of a ``game`` module (a key of :data:`GAME_LAYERS`), None outside game/."""
    parts = module.split(".")
    if parts[0] != "game":
        return None
    if len(parts) == 1:
        return "game"
    if parts[1] == "ui" and len(parts) > 2 and parts[2] in ("screens", "navigation", "app"):
        return f"ui.{parts[2]}"
    return parts[1]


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
        if layer == "game" and top == "game" and (line, name) not in seen:
            problem = _game_layer_problem(module, name)
            if problem:
                seen.add((line, name))
                problems.append(f"{module}:{line} {problem}")
    return problems


def _game_layer_problem(module: str, name: str) -> str | None:
    """Why ``module`` (in game/) may not import ``name`` (in game/), or None."""
    own, other = game_layer(module), game_layer(name)
    if own not in GAME_LAYERS:
        return f"is in no layer of game/ (add its package to GAME_LAYERS: {own})"
    if other is None or other == "game":
        return None  # outside game/, or the game package itself
    if own == other == "ui.screens":
        theirs = name.split(".")[:4]
        if len(theirs) == 4 and theirs != module.split(".")[:4]:
            return f"imports {name} (a screen never imports another screen: ask app.nav)"
        return None
    if other == own or other in GAME_LAYERS[own]:
        return None
    allowed = ", ".join(sorted(GAME_LAYERS[own])) or "nothing of game/"
    return f"imports {name} (game/{own.replace('.', '/')} may import only {allowed})"


def _paths() -> list[Path]:
    return [p for layer in ALLOWED for p in sorted((ROOT / layer).rglob("*.py"))]


def _modules() -> list:
    return [pytest.param(path, id=path.relative_to(ROOT).as_posix()) for path in _paths()]


def import_graph(paths: list[Path]) -> dict[str, set[str]]:
    """``module -> modules it imports`` among ``paths``: a package only when names are
    taken from its ``__init__`` (importing ``pkg.sub`` runs ``pkg/__init__`` first,
    but ``__init__`` importing ``sub`` is no circle unless ``sub`` needs its names)."""
    modules = {module_name(p): p for p in paths}
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for module, path in modules.items():
        is_package = path.name == "__init__.py"
        for _line, name, names_only in imported_modules(path.read_text(), module, is_package):
            if name == module or name not in modules:
                continue
            if modules[name].name == "__init__.py" and not names_only:
                continue
            graph[module].add(name)
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every set of two or more modules that import each other, directly or round a loop
    (the strongly connected components, Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    found: list[list[str]] = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    top = stack.pop()
                    on_stack.discard(top)
                    component.append(top)
                    if top == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def test_no_import_circles_anywhere() -> None:
    found = circles(import_graph(_paths()))
    assert not found, "import circles:\n" + "\n".join(" <-> ".join(c) for c in found)


def test_the_circle_finder_finds_circles() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": {"e"}, "f": set()}
    assert circles(graph) == [["a", "b", "c"]]
    assert circles({"x": {"y"}, "y": set()}) == []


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
        ("from . import session", "game.runtime.build", ""),  # game may import game
        ("from game.ui.scenes import Scene", "game.store.db", "may import only store"),
        ("def f():\n    from game.ui import app\n", "game.runtime.session", "may import only"),
        ("from game.ui.screens.main_menu import MainMenu", "game.ui.screens.results", "screen"),
        ("from game.ui.screens import main_menu", "game.ui.screens.results", "screen"),
        ("from game.ui.scenes import Scene", "game.ui.screens.results", ""),
        ("from game.ui.screens.results import ResultsScene", "game.ui.navigation", ""),
        ("from game.ui.navigation import Navigator", "game.ui.screens.play", "may import only"),
        ("from game.ui.app import App", "game.ui.scenes", "may import only"),
        ("from game.cli import main", "game.ui.app", "may import only"),
        ("from game.study.runner import run_study", "game.programs.plans", "may import only"),
        ("from game.store import SessionStore", "game.x", "no layer"),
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
