"""User expressions for f and densities: parsed with a whitelist, never evaluated as code.

The text is parsed by Python's ``ast`` into a tree that may hold only numbers, the
coordinate names, ``+ - * / **`` (``^`` is read as ``**``, as gmsh and MATLAB write it),
unary minus and plus, parentheses, the constants ``pi`` and ``e`` and calls of the
functions in ``FUNCTIONS``; everything else is refused with a message naming the
offending part. The tree is turned into a sympy expression
node by node (no ``sympify``, which would ``eval``), differentiated symbolically, and
evaluated on numpy arrays by walking the sympy tree (no ``lambdify``, which would ``exec``).
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable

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


#: a compiled sympy node: the values of the symbols and subexpressions it reads (arrays
#: of one block's points) to its value, an array or, for a constant, a number
Node = Callable[[dict[str, np.ndarray | float]], np.ndarray | float]


def _compile_node(node, names: tuple[str, ...]) -> Node:
    """A closure evaluating a sympy node on numpy arrays (by structure, no exec)."""
    sp = _sympy()
    if node.is_Symbol:
        name = node.name
        return lambda env: env[name]
    if node.is_Number or node in (sp.pi, sp.E):
        v = float(node)
        return lambda env: v
    args = [_compile_node(a, names) for a in node.args]
    if node.is_Add:
        return lambda env: sum((f(env) for f in args[1:]), args[0](env))

    if node.is_Mul:

        def mul(env):
            out = args[0](env)
            for f in args[1:]:
                out = out * f(env)
            return out

        return mul
    if node.is_Pow:
        base, expo = args
        ev = node.args[1]
        if ev.is_Integer:
            k = int(ev)
            if k >= 0:
                return lambda env: base(env) ** k
            return lambda env: 1.0 / base(env) ** (-k)
        return lambda env: np.power(base(env), expo(env))
    table = {
        sp.exp: np.exp,
        sp.log: np.log,
        sp.sin: np.sin,
        sp.cos: np.cos,
        sp.tan: np.tan,
        sp.tanh: np.tanh,
        sp.sinh: np.sinh,
        sp.cosh: np.cosh,
        sp.atan: np.arctan,
        sp.Abs: np.abs,
        sp.sign: np.sign,
    }
    fn = table.get(node.func)
    if fn is not None:
        (a,) = args
        return lambda env: fn(a(env))
    if node.func in (sp.DiracDelta,):
        return lambda env: 0.0
    if node.func == sp.Heaviside:
        a = args[0]
        return lambda env: np.heaviside(a(env), 0.5)
    raise MetricError(f"expr: cannot evaluate {node.func} (from differentiating the expression)")


class Function:
    """f given by an expression: values and the exact Hessian on arrays of points."""

    def __init__(self, text: str, dim: int, what: str = "expr") -> None:
        sp = _sympy()
        self.text = text
        self.dim = dim
        self.expr = parse(text, dim, what)
        syms = [sp.Symbol(n, real=True) for n in COORDS[:dim]]
        self.hessian_exprs = [[sp.diff(self.expr, a, b) for b in syms] for a in syms]
        hess = [h for row in self.hessian_exprs for h in row]
        # two programs: a value needs none of the Hessian's subexpressions
        self._value = _program([self.expr], COORDS[:dim])
        self._hessian = _program(hess, COORDS[:dim])
        self.constant_hessian = all(h.is_number for row in self.hessian_exprs for h in row)

    def values(self, points: np.ndarray) -> np.ndarray:
        """f at each point (N,)."""
        return self._value(points)[0]

    def hessians(self, points: np.ndarray) -> np.ndarray:
        """The exact Hessian of f at each point (N, d, d)."""
        d = self.dim
        return np.stack(self._hessian(points), axis=1).reshape(len(points), d, d)


Program = Callable[[np.ndarray], list[np.ndarray]]

#: points per block of a program's evaluation: every common subexpression is an array
#: of this many values, whatever the number of points (the values are the same)
BLOCK = 1 << 15


def _program(exprs: list, names: tuple[str, ...]) -> Program:
    """Evaluate ``exprs`` on arrays of points, their common subexpressions once, in
    blocks of BLOCK points."""
    sp = _sympy()
    subs, reduced = sp.cse(exprs)
    steps = [(str(s), _compile_node(e, names)) for s, e in subs]
    outs = [_compile_node(e, names) for e in reduced]

    def run(points: np.ndarray) -> list[np.ndarray]:
        n = len(points)
        result = [np.empty(n) for _ in outs]
        with np.errstate(all="ignore"):
            for lo in range(0, n, BLOCK):
                block = points[lo : lo + BLOCK]
                env: dict[str, np.ndarray | float] = {c: block[:, j] for j, c in enumerate(names)}
                for name, fn in steps:
                    env[name] = fn(env)
                for out, f in zip(result, outs):
                    out[lo : lo + len(block)] = f(env)
        return result

    return run
