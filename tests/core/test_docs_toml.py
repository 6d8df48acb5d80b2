"""Every TOML block in the docs is parsed and validated, and so are the shipped examples.

A block is marked with the kind of file it shows, on the line before its fence:
``<!-- toml: script GAME -->``, ``<!-- toml: config -->`` (a flat game config with a
``game`` key), ``<!-- toml: study -->`` or ``<!-- toml: plan -->``. An unmarked block
fails: a reader will copy it, so it must be checked.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

from game.programs.plans import plan_from_dict
from game.runtime.build import run_headless
from game.runtime.options import SessionOptions
from game.runtime.script import load_script, parse_script
from game.runtime.settings import validate_values
from game.study.spec import parse_spec
from levels.base import get

ROOT = Path(__file__).resolve().parents[2]
DOCS = sorted([*(ROOT / "docs").glob("*.md"), ROOT / "README.md"])
FENCE = re.compile(r"(?:<!-- toml: (?P<kind>[^>]*?) -->\n)?```toml\n(?P<body>.*?)```", re.S)
EXAMPLES = {"run.toml": "tunnels", "runs/pin.toml": "mirror-square"}


def blocks() -> list:
    out = []
    for doc in DOCS:
        text = doc.read_text(encoding="utf-8")
        for m in FENCE.finditer(text):
            line = text.count("\n", 0, m.start("body"))
            where = f"{doc.relative_to(ROOT)}:{line}"
            out.append(pytest.param(where, m.group("kind"), m.group("body"), id=where))
    return out


def check(kind: str, data: dict, where: str) -> None:
    """Validate ``data`` as the kind of file the doc says it is (raises on a bad one)."""
    what, _, game = kind.partition(" ")
    if what == "script":
        parse_script(data, where).check_against(get(game), get(game).default_config())
    elif what == "config":
        spec = get(data.pop("game"))
        validate_values(spec, data, where)
    elif what == "study":
        parse_spec(data, where)
    elif what == "plan":
        plan_from_dict(data, where)
    else:
        raise AssertionError(f"{where}: unknown kind {kind!r}")


def test_the_docs_have_toml_blocks() -> None:
    kinds = {p.values[1].split()[0] for p in blocks() if p.values[1]}
    assert {"script", "config", "study"} <= kinds


@pytest.mark.parametrize(("where", "kind", "body"), blocks())
def test_every_toml_block_in_the_docs_is_valid(where: str, kind: str | None, body: str) -> None:
    assert kind, f"{where}: mark the block with <!-- toml: KIND --> (see this test's docstring)"
    check(kind, tomllib.loads(body), where)


@pytest.mark.parametrize(("name", "game"), sorted(EXAMPLES.items()))
def test_the_shipped_example_scripts_play(name: str, game: str) -> None:
    path = ROOT / "assets" / "examples" / name
    script = load_script(path)
    script.check_against(get(game), get(game).default_config())
    summary = run_headless(
        SessionOptions(game=game, seed=3, player="virtual", script=path, seconds=2, record=False)
    )
    assert summary["status"] == "complete" and summary["duration_s"] == pytest.approx(2.0)


def test_the_docs_name_only_shipped_examples() -> None:
    named = set()
    for doc in DOCS:
        named |= set(re.findall(r"assets/examples/([\w/.-]+\.toml)", doc.read_text("utf-8")))
    assert named and named <= set(EXAMPLES), named - set(EXAMPLES)


def test_a_wrong_block_is_caught() -> None:
    with pytest.raises(ValueError, match="does not use assistance"):
        check("script mirror-square", {"action": [{"t": 1, "pin": "assistance", "value": 0.5}]},
              "doc")  # fmt: skip
