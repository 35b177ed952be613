"""Mutation testing of the modules that decide outputs: would the tests notice?

    python tools/mutation.py [--per-module K] [--seed S] [--timeout T] [--only MODULE]

Each mutant is one small change to one line of a module (a comparison turned around,
``+``/``-`` or ``*``/``/`` swapped, ``and``/``or`` swapped, a ``not`` dropped, an integer
constant off by one, ``True``/``False`` swapped, a ``return`` of a value replaced by
``return None``), made with Python's ``ast`` on a copy of the package in a scratch
worktree of HEAD, never in this checkout. The module's tests (``PLAN`` below) then run
against the mutant (``pytest -x``, the compiled kernels of the install used: only pure
Python modules are mutated, the numba kernels stay as built); a mutant is *killed* when
a test fails or the run times out, and *survives* when every test passes. Mutants are
drawn at random (fixed seed) from the lines of the functions ``PLAN`` names, so a run
takes minutes, not hours; ``--per-module`` sets how many.

The result (one row per mutant: module, line, the change, killed or survived) is
printed and, with ``--markdown FILE``, written as a table; docs/mutation.md holds the
last run with an explanation of every survivor.
"""

from __future__ import annotations

import argparse
import ast
import os
import random
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: module -> (functions whose lines are mutated, the tests that must notice)
PLAN: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "odtmesh/io/writing.py": (
        ("_blocks", "_gmsh_blocks", "_gmsh_data", "_stored_cells", "_element_nodes", "_to_meshio"),
        (
            "tests/io/test_io.py",
            "tests/io/test_real_files.py",
            "tests/adaptation/test_battery_adapt.py",
            "tests/io/test_high_order.py",
        ),
    ),
    "odtmesh/io/gmsh.py": (
        ("_by_tag",),
        (
            "tests/io/test_io.py",
            "tests/io/test_real_files.py",
            "tests/adaptation/test_battery_adapt.py",
            "tests/io/test_high_order.py",
        ),
    ),
    "odtmesh/io/formats.py": (
        ("output_format", "_is_ansys"),
        (
            "tests/io/test_io.py",
            "tests/io/test_real_files.py",
            "tests/adaptation/test_battery_adapt.py",
            "tests/io/test_high_order.py",
        ),
    ),
    "odtmesh/io/load.py": (
        ("_integer_cells",),
        (
            "tests/io/test_io.py",
            "tests/io/test_real_files.py",
            "tests/adaptation/test_battery_adapt.py",
            "tests/io/test_high_order.py",
        ),
    ),
    "odtmesh/io/newpoints.py": (
        ("renumbered", "data", "__init__"),
        (
            "tests/io/test_io.py",
            "tests/io/test_real_files.py",
            "tests/adaptation/test_battery_adapt.py",
            "tests/io/test_high_order.py",
        ),
    ),
    "odtmesh/io/msh.py": (
        (
            "with_new_nodes",
            "place_nodes",
            "_data_section",
            "data_sections",
            "data_body",
            "write",
            "_nodes41",
            "_elements41",
            "_elements22",
            "_nodes22",
            "_renumbered",
        ),
        (
            "tests/io/test_io.py",
            "tests/io/test_real_files.py",
            "tests/adaptation/test_battery_adapt.py",
        ),
    ),
    "odtmesh/io/highorder.py": (
        (
            "analyse",
            "place",
            "rebuild",
            "lagrange",
            "_on_map",
            "_node_keys",
            "element_lattice",
            "_orders",
        ),
        (
            "tests/io/test_high_order.py",
            "tests/adaptation/test_battery_adapt.py",
            "tests/io/test_battery.py",
        ),
    ),
    "odtmesh/adaptation/cycles.py": (
        ("adapt", "_output", "_skeleton", "_count_for_error"),
        (
            "tests/adaptation/test_adapt.py",
            "tests/fields/test_transfer.py",
            "tests/adaptation/test_battery_adapt.py",
        ),
    ),
    "odtmesh/remesh/working.py": (
        ("_split_elements", "collapse_edges", "drop_removed", "_guard_lines", "compact"),
        (
            "tests/remesh/test_working.py",
            "tests/adaptation/test_adapt.py",
            "tests/adaptation/test_battery_adapt.py",
        ),
    ),
}

#: tests of the battery run on a few files per mutant (the whole battery is minutes)
BATTERY_SELECTION = ("gmsh41_cube or gmsh41_materials or gmsh22_cube or conv3d.vtu or "
                     "gmsh41_p2_materials or gmsh41_box_minus_sphere_p2 or pygmsh_box "
                     "or gmsh41_cube_wire or meshio2d.vtu or conv2d_ansys")  # fmt: skip

_COMPARE_SWAP = {ast.Lt: ast.GtE, ast.GtE: ast.Lt, ast.Gt: ast.LtE, ast.LtE: ast.Gt,
                 ast.Eq: ast.NotEq, ast.NotEq: ast.Eq, ast.Is: ast.IsNot, ast.IsNot: ast.Is,
                 ast.In: ast.NotIn, ast.NotIn: ast.In}  # fmt: skip
_BINOP_SWAP = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult,
               ast.FloorDiv: ast.Mult}  # fmt: skip


@dataclass
class Mutant:
    module: str
    line: int
    what: str
    source: str  # the mutated module


class _Site(ast.NodeTransformer):
    """Enumerates the mutation sites of the chosen functions; with ``pick`` set, applies
    the pick-th one and records what it did."""

    def __init__(self, functions: tuple[str, ...], pick: int | None = None) -> None:
        self.functions = set(functions)
        self.pick = pick
        self.count = 0
        self.depth = 0
        self.done: tuple[int, str] | None = None

    def _hit(self) -> bool:
        if self.depth == 0:
            return False
        k = self.count
        self.count += 1
        return k == self.pick

    def visit_FunctionDef(self, node):  # noqa: N802 - ast's name
        inside = node.name in self.functions
        self.depth += inside
        self.generic_visit(node)
        self.depth -= inside
        return node

    def visit_Compare(self, node):  # noqa: N802
        self.generic_visit(node)
        op = type(node.ops[0])
        if op in _COMPARE_SWAP and self._hit():
            self.done = (node.lineno, f"{op.__name__} -> {_COMPARE_SWAP[op].__name__}")
            node.ops[0] = _COMPARE_SWAP[op]()
        return node

    def visit_BinOp(self, node):  # noqa: N802
        self.generic_visit(node)
        op = type(node.op)
        if op in _BINOP_SWAP and self._hit():
            self.done = (node.lineno, f"{op.__name__} -> {_BINOP_SWAP[op].__name__}")
            node.op = _BINOP_SWAP[op]()
        return node

    def visit_BoolOp(self, node):  # noqa: N802
        self.generic_visit(node)
        if self._hit():
            new = ast.Or if isinstance(node.op, ast.And) else ast.And
            self.done = (node.lineno, f"{type(node.op).__name__} -> {new.__name__}")
            node.op = new()
        return node

    def visit_UnaryOp(self, node):  # noqa: N802
        self.generic_visit(node)
        if isinstance(node.op, ast.Not) and self._hit():
            self.done = (node.lineno, "not dropped")
            return node.operand
        return node

    def visit_Constant(self, node):  # noqa: N802
        if isinstance(node.value, bool):
            if self._hit():
                self.done = (node.lineno, f"{node.value} -> {not node.value}")
                return ast.copy_location(ast.Constant(not node.value), node)
        elif isinstance(node.value, int) and self._hit():
            self.done = (node.lineno, f"{node.value} -> {node.value + 1}")
            return ast.copy_location(ast.Constant(node.value + 1), node)
        return node

    def visit_Return(self, node):  # noqa: N802
        self.generic_visit(node)
        if node.value is not None and self._hit():
            self.done = (node.lineno, "return value -> None")
            node.value = ast.Constant(None)
        return node


def mutants(
    tree: Path, module: str, functions: tuple[str, ...], k: int, rng: random.Random
) -> list[Mutant]:
    """``k`` mutants of ``module`` (as committed: the worktree's) drawn from the sites in
    ``functions``."""
    text = (tree / module).read_text()
    counter = _Site(functions)
    counter.visit(ast.parse(text))
    picks = sorted(rng.sample(range(counter.count), min(k, counter.count)))
    out = []
    for pick in picks:
        site = _Site(functions, pick)
        tree = site.visit(ast.parse(text))
        if site.done is None:
            continue
        line, what = site.done
        out.append(Mutant(module, line, what, ast.unparse(ast.fix_missing_locations(tree))))
    return out


def scratch() -> Path:
    """A worktree of HEAD with the install's compiled kernels, for the mutants."""
    where = Path(tempfile.mkdtemp(prefix="odtmesh-mutation-"))
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(where / "tree"),
                    "HEAD"], check=True, capture_output=True)  # fmt: skip
    tree = where / "tree"
    for so in (ROOT / "odtmesh").glob("_aot*.so"):
        shutil.copy(so, tree / "odtmesh" / so.name)
    return tree


def _pytest(tests: tuple[str, ...]) -> list[str]:
    # pytest-benchmark, where installed, refuses to run beside xdist
    return [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-p",
            "no:benchmark", "-n", "2", *tests, "-k",
            f"not test_battery_adapt or {BATTERY_SELECTION}"]  # fmt: skip


def baseline(tree: Path, tests: tuple[str, ...]) -> None:
    """The tests pass on the unmutated tree, or no verdict means anything."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    r = subprocess.run(_pytest(tests), cwd=tree, env=env, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"the tests fail without a mutant:\n{r.stdout[-2000:]}{r.stderr[-2000:]}")


def run(tree: Path, m: Mutant, tests: tuple[str, ...], timeout: float) -> str:
    target = tree / m.module
    original = target.read_text()
    target.write_text(m.source)
    env = dict(os.environ, PYTHONPATH=str(tree))
    try:
        r = subprocess.run(_pytest(tests), cwd=tree, env=env, capture_output=True,
                           timeout=timeout)  # fmt: skip
        return "survived" if r.returncode == 0 else "killed"
    except subprocess.TimeoutExpired:
        return "killed (timeout)"
    finally:
        target.write_text(original)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--per-module", type=int, default=12)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--timeout", type=float, default=600.0)
    ap.add_argument("--only", help="one module of PLAN, e.g. odtmesh/io.py")
    ap.add_argument("--markdown", type=Path, help="write the table here")
    args = ap.parse_args()
    rng = random.Random(args.seed)
    tree = scratch()
    rows = []
    try:
        for module, (functions, tests) in PLAN.items():
            if args.only and module != args.only:
                continue
            baseline(tree, tests)
            for m in mutants(tree, module, functions, args.per_module, rng):
                verdict = run(tree, m, tests, args.timeout)
                rows.append((m.module, m.line, m.what, verdict))
                print(f"{m.module}:{m.line}  {m.what:28s} {verdict}", flush=True)
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)],
                       capture_output=True)  # fmt: skip
    killed = sum(v.startswith("killed") for *_, v in rows)
    print(f"{killed} of {len(rows)} mutants killed")
    if args.markdown:
        lines = ["| module | line | mutation | verdict |", "| --- | --- | --- | --- |"]
        lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows]
        args.markdown.write_text("\n".join(lines) + f"\n\n{killed} of {len(rows)} killed.\n")


if __name__ == "__main__":
    main()
