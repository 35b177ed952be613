"""docs/architecture.md stays true: every module of the package is named in it, and every
module it names exists."""

from __future__ import annotations

import re

from conftest import ROOT

PACKAGE = ROOT / "odtmesh"
DOC = ROOT / "docs" / "architecture.md"


def _modules() -> set[str]:
    found = set()
    for p in PACKAGE.rglob("*.py"):
        rel = p.relative_to(PACKAGE).as_posix()
        if "__pycache__" in rel or (p.name == "__init__.py" and rel != "__init__.py"):
            continue  # a family's __init__ is its folder, named by its row
        found.add(rel)
    return found


def _named() -> set[str]:
    text = DOC.read_text()
    table = text[text.index("## Every module") : text.index("## Each formula")]
    return set(re.findall(r"`([A-Za-z0-9_/]+\.py)`", table))


def test_every_module_is_named_in_the_architecture():
    missing = sorted(_modules() - _named())
    assert not missing, f"docs/architecture.md does not name: {missing}"


def test_every_module_the_architecture_names_exists():
    stale = sorted(m for m in _named() if not (PACKAGE / m).is_file())
    assert not stale, f"docs/architecture.md names modules that do not exist: {stale}"


def test_every_formula_home_exists():
    """The formula table's homes are modules of the package, and each function it names
    is defined there."""
    text = DOC.read_text()
    table = text[text.index("## Each formula") :]
    rows = [r for r in table.splitlines() if r.startswith("| ") and "`" in r]
    assert len(rows) >= 20
    for row in rows:
        home = row.split("|")[2]
        for module, names in re.findall(r"`([a-z0-9_/]+\.py)`:\s*((?:`\w+`(?:, )?)+)", home):
            source = (PACKAGE / module).read_text()
            for name in re.findall(r"`(\w+)`", names):
                assert re.search(rf"^(def|class) {name}\b|^{name} = ", source, re.M), (
                    f"{name} is not defined in {module}"
                )
