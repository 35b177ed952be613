"""User expressions for f and densities: parsed with a whitelist, never evaluated as code.

The text is parsed by Python's ``ast`` into a tree that may hold only numbers, the
coordinate names, ``+ - * / **`` (``^`` is read as ``**``, as gmsh and MATLAB write it),
unary minus and plus, parentheses, the constants ``pi`` and ``e`` and calls of the
functions in ``FUNCTIONS``; everything else is refused with a message naming the
offending part. The tree is turned into a sympy expression
node by node (no ``sympify``, which would ``eval``), differentiated symbolically, and
turned into a flat program of arithmetic rows (``odtmesh.kernels.program``, by walking
the sympy tree; no ``lambdify``, which would ``exec``) that a compiled interpreter runs
on arrays of points.
"""

from __future__ import annotations

import ast
import math

import numpy as np

from odtmesh.errors import MetricError

#: function names allowed in expressions -> sympy constructor name
FUNCTIONS = {
    "exp": "exp",
    "log": "log",
    "sqrt": "sqrt",
    "sin": "sin",
    "cos": "cos",
    "tan": "tan",
    "tanh": "tanh",
    "sinh": "sinh",
    "cosh": "cosh",
    "arctan": "atan",
    "atan": "atan",
    "abs": "Abs",
}
CONSTANTS = {"pi": math.pi, "e": math.e}
COORDS = ("x", "y", "z")
MAX_LENGTH = 10_000


def _sympy():
    import sympy

    return sympy


def parse(text: str, dim: int, what: str = "expr") -> object:
    """The sympy expression for ``text`` in the coordinates x, y (and z in 3D)."""
    if len(text) > MAX_LENGTH:
        raise MetricError(f"{what}: the expression is longer than {MAX_LENGTH} characters")
    if not text.strip():
        raise MetricError(f"{what}: the expression is empty")
    text = text.replace("^", "**")  # x^2 as gmsh and MATLAB write it (^ is not xor here)
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        where = f" at column {exc.offset}" if exc.offset else ""
        shown = text if len(text) <= 60 else text[:57] + "..."
        raise MetricError(f"{what}: syntax error ({exc.msg}) in {shown!r}{where}") from None
    sp = _sympy()
    names = COORDS[:dim]
    syms = {n: sp.Symbol(n, real=True) for n in names}

    def seg(node: ast.AST) -> str:
        return ast.get_source_segment(text.strip(), node) or type(node).__name__

    def build(node: ast.AST):
        if isinstance(node, ast.Expression):
            return build(node.body)
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise MetricError(f"{what}: {seg(node)!r} is not a number")
            return sp.Float(v) if isinstance(v, float) else sp.Integer(v)
        if isinstance(node, ast.Name):
            if node.id in syms:
                return syms[node.id]
            if node.id in CONSTANTS:
                return sp.pi if node.id == "pi" else sp.E
            allowed = ", ".join(names)
            raise MetricError(
                f"{what}: unknown name {node.id!r} (coordinates: {allowed}; constants: pi, e)"
            )
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = build(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.BinOp):
            ops = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}
            if type(node.op) not in ops:
                raise MetricError(
                    f"{what}: operator in {seg(node)!r} is not allowed (use + - * / **)"
                )
            a, b = build(node.left), build(node.right)
            if isinstance(node.op, ast.Add):
                return a + b
            if isinstance(node.op, ast.Sub):
                return a - b
            if isinstance(node.op, ast.Mult):
                return a * b
            if isinstance(node.op, ast.Div):
                return a / b
            if a.is_number and b.is_number:  # keep sympy from building huge exact powers
                try:
                    v = float(a) ** float(b)
                except (OverflowError, ZeroDivisionError, TypeError):
                    raise MetricError(
                        f"{what}: {seg(node)!r} is not a finite real number"
                    ) from None
                if not isinstance(v, float) or not math.isfinite(v):
                    raise MetricError(f"{what}: {seg(node)!r} is not a finite real number")
                return sp.Float(v)
            if b.is_number and abs(float(b)) > 1000:
                raise MetricError(f"{what}: the exponent in {seg(node)!r} is too large")
            return a**b
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name):
                raise MetricError(f"{what}: calling {seg(node.func)!r} is not allowed")
            name = node.func.id
            if name not in FUNCTIONS:
                raise MetricError(
                    f"{what}: unknown function {name!r} (allowed: {', '.join(sorted(FUNCTIONS))})"
                )
            if node.keywords or len(node.args) != 1:
                raise MetricError(f"{what}: {name}() takes exactly one argument in {seg(node)!r}")
            return getattr(sp, FUNCTIONS[name])(build(node.args[0]))
        if isinstance(node, ast.Attribute):
            raise MetricError(f"{what}: attribute access {seg(node)!r} is not allowed")
        raise MetricError(f"{what}: {seg(node)!r} is not allowed in an expression")

    try:
        return build(tree)
    except RecursionError:
        raise MetricError(f"{what}: the expression is nested too deeply") from None


class _Emitter:
    """The rows of a program (``odtmesh.kernels.program``) for sympy nodes, built by the
    nodes' structure (no exec): every node once, in virtual registers, then registers
    reused after their last read."""

    def __init__(self, names: tuple[str, ...]) -> None:
        self.names = names
        self.rows: list[tuple[int, int, int]] = []  # (op, a, b); row r writes register r
        self.consts: list[float] = []
        self.done: dict[object, int] = {}

    def row(self, op: int, a: int = -1, b: int = -1, value: float = 0.0) -> int:
        self.rows.append((op, a, b))
        self.consts.append(value)
        return len(self.rows) - 1

    def const(self, value: float) -> int:
        from odtmesh.kernels import program as pg

        return self.row(pg.CONST, value=value)

    def fold(self, op: int, regs: list[int]) -> int:
        """a0 op a1 op a2 ..., left to right (as numpy's evaluation of the tree does)."""
        out = regs[0]
        for r in regs[1:]:
            out = self.row(op, out, r)
        return out

    def emit(self, node) -> int:
        """The register of ``node``'s value."""
        known = self.done.get(node)
        if known is not None:
            return known
        reg = self._emit(node)
        self.done[node] = reg
        return reg

    def _emit(self, node) -> int:
        from odtmesh.kernels import program as pg

        sp = _sympy()
        if node.is_Symbol:
            if node.name not in self.names:
                raise MetricError(f"expr: cannot evaluate the symbol {node.name}")
            return self.row(pg.COORD, self.names.index(node.name))
        if node.is_Number or node in (sp.pi, sp.E):
            return self.const(float(node))
        if node.is_Add:
            return self.fold(pg.ADD, [self.emit(a) for a in node.args])
        if node.is_Mul:
            return self.fold(pg.MUL, [self.emit(a) for a in node.args])
        if node.is_Pow:
            base, expo = node.args
            b = self.emit(base)
            if expo.is_Integer:
                k = int(expo)
                if k >= 0:
                    return self.row(pg.POWI, b, k)
                return self.row(pg.RECIP, self.row(pg.POWI, b, -k))
            if expo == sp.Rational(1, 2):
                return self.row(pg.SQRT, b)
            return self.row(pg.POW, b, self.emit(expo))
        unary = {
            sp.exp: "exp",
            sp.log: "log",
            sp.sin: "sin",
            sp.cos: "cos",
            sp.tan: "tan",
            sp.tanh: "tanh",
            sp.sinh: "sinh",
            sp.cosh: "cosh",
            sp.atan: "atan",
            sp.Abs: "abs",
            sp.sign: "sign",
            sp.DiracDelta: "zero",
        }
        name = unary.get(node.func)
        if name is not None and len(node.args) == 1:
            return self.row(pg.UNARY[name], self.emit(node.args[0]))
        if node.func == sp.Heaviside:  # H(x) or H(x, 1/2): 1/2 at 0, numpy's heaviside(x, 0.5)
            return self.row(pg.HEAVISIDE, self.emit(node.args[0]))
        raise MetricError(
            f"expr: cannot evaluate {node.func} (from differentiating the expression)"
        )

    def program(self, outs: list[int]):
        """The program with these outputs: the rows they need, registers reused."""
        from odtmesh.kernels.program import ADD, ADDC, CONST, COORD, MUL, MULC, POWI, Program

        rows, values = list(self.rows), list(self.consts)
        for r, (op, a, b) in enumerate(rows):  # a constant operand into the row itself
            if op in (ADD, MUL) and CONST in (rows[a][0], rows[b][0]):
                c, other = (a, b) if rows[a][0] == CONST else (b, a)
                rows[r] = (ADDC if op == ADD else MULC, other, -1)
                values[r] = values[c]
        need = [False] * len(rows)
        for o in outs:
            need[o] = True
        reads = {COORD, CONST}
        for r in range(len(rows) - 1, -1, -1):
            op, a, b = rows[r]
            if need[r] and op not in reads:
                need[a] = True
                if b >= 0 and op != POWI:
                    need[b] = True
        last: dict[int, int] = {}
        for r, (op, a, b) in enumerate(rows):
            if need[r] and op not in reads:
                last[a] = r
                if b >= 0 and op != POWI:
                    last[b] = r
        for o in outs:
            last[o] = len(rows)  # the outputs live to the end
        free: list[int] = []
        phys: dict[int, int] = {}
        nreg = 0
        code, consts = [], []
        for r, (op, a, b) in enumerate(rows):
            if not need[r]:
                continue
            srcs = [] if op in reads else [a] + ([b] if b >= 0 and op != POWI else [])
            pa = phys[a] if op not in reads else a
            pb = phys[b] if srcs[1:] else b
            for s in set(srcs):  # a register read for the last time is free for this row
                if last[s] == r:
                    free.append(phys[s])
            if free:
                dst = free.pop()
            else:
                dst, nreg = nreg, nreg + 1
            phys[r] = dst
            if last.get(r, -1) < r:  # never read (not an output): its register is free
                free.append(dst)
            code.append((op, dst, pa, pb))
            consts.append(values[r])
        out = np.array([phys[o] for o in outs], dtype=np.int64)
        return Program(np.array(code, dtype=np.int64).reshape(-1, 4), np.array(consts), out, nreg)


class Function:
    """f given by an expression: values and the exact Hessian on arrays of points."""

    def __init__(self, text: str, dim: int, what: str = "expr") -> None:
        sp = _sympy()
        self.text = text
        self.dim = dim
        self.expr = parse(text, dim, what)
        syms = [sp.Symbol(n, real=True) for n in COORDS[:dim]]
        # the upper triangle, mirrored: sympy's mixed partials do not depend on the order
        h = {(i, j): sp.diff(self.expr, a, b) for i, a in enumerate(syms) for j, b in
             enumerate(syms) if i <= j}  # fmt: skip
        self.hessian_exprs = [[h[min(i, j), max(i, j)] for j in range(dim)] for i in range(dim)]
        hess = [h for row in self.hessian_exprs for h in row]
        # two programs: a value needs none of the Hessian's subexpressions
        self.value_program = _program([self.expr], COORDS[:dim])
        self.hessian_program = _program(hess, COORDS[:dim])
        self.constant_hessian = all(h.is_number for row in self.hessian_exprs for h in row)

    def values(self, points: np.ndarray) -> np.ndarray:
        """f at each point (N,)."""
        return self.value_program(points).reshape(-1)

    def hessians(self, points: np.ndarray) -> np.ndarray:
        """The exact Hessian of f at each point (N, d, d)."""
        d = self.dim
        return self.hessian_program(points).reshape(len(points), d, d)


def _program(exprs: list, names: tuple[str, ...]):
    """The program (``odtmesh.kernels.program``) evaluating ``exprs`` on arrays of points,
    their common subexpressions (sympy's ``cse``) once."""
    sp = _sympy()
    subs, reduced = sp.cse(exprs)
    em = _Emitter(names)
    for sym, e in subs:
        em.done[sym] = em.emit(e)
    return em.program([em.emit(e) for e in reduced])
