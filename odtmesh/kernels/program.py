"""A flat arithmetic program evaluated on arrays of points, compiled once per machine.

A program is data, not code: rows ``(op, dst, a, b)`` of int64 (``code``), one float per
row (``consts``, the value of a CONST row) and the registers holding the results
(``outs``). Each row writes register ``dst`` from registers ``a`` and ``b`` (COORD: the
coordinate ``a`` of the points; POWI: ``a`` to the whole power ``b``; ADDC, MULC:
``a`` plus or times the row's constant). The operations
are those of a sympy expression of the ``expr:`` whitelist and of its derivatives
(``odtmesh.metrics.expr`` builds the rows from the expression's tree); nothing of the
user's text is ever run. The interpreter runs row by row over chunks of CHUNK points,
so every register is one chunk of values and the inner loops are plain array loops.

Each operation is the one numpy's evaluation of the same tree does, in the same order
(sums and products left to right; ``x**2`` as ``x*x``; other whole powers and
non-whole ones by ``pow``; a negative whole power as the reciprocal of the positive),
without fast-math: NaN, infinities and signed zeros as numpy gives them (``sign(nan)``
is NaN, ``heaviside(0)`` 0.5). The functions are libm's: the same values as numpy's but
for ``tanh`` and non-whole powers, where numpy's own vectorised versions differ from libm
in the last bit at about half of the points.
"""

from __future__ import annotations

import math

import numpy as np

from odtmesh.kernels.compiled import njit

#: opcodes (the ``op`` column of a program's rows)
COORD, CONST, ADD, MUL, POWI, RECIP, POW, SQRT = 0, 1, 2, 3, 4, 5, 6, 7
EXP, LOG, SIN, COS, TAN, TANH, SINH, COSH, ATAN, ABS, SIGN, HEAVISIDE, ZERO = range(8, 21)
#: ADD and MUL with the row's constant as the second operand (a + c, a * c: the same
#: rounding as with the constant in a register, addition and multiplication commute)
ADDC, MULC = 21, 22
#: the unary opcodes by name (the functions of the whitelist and of their derivatives)
UNARY = {
    "sqrt": SQRT,
    "exp": EXP,
    "log": LOG,
    "sin": SIN,
    "cos": COS,
    "tan": TAN,
    "tanh": TANH,
    "sinh": SINH,
    "cosh": COSH,
    "atan": ATAN,
    "abs": ABS,
    "sign": SIGN,
    "heaviside": HEAVISIDE,
    "zero": ZERO,
}
#: points per chunk: a register holds one chunk's values
CHUNK = 256
#: below this, exp rounds to 0 (exp(x) < 2^-1075 for x < -745.14): returned at once,
#: not through libm's slow underflow path (twice the time of the whole layer's f)
EXP_ZERO = -746.0


@njit(cache=True, error_model="numpy")
def evaluate(code, consts, outs, nreg, points, result):
    """Run the program on ``points`` (N, d): ``result[p, o]`` is output o at point p."""
    n = points.shape[0]
    m = min(n, CHUNK)
    regs = np.empty((nreg, m))
    rows = code.shape[0]
    for lo in range(0, n, CHUNK):
        w = min(n, lo + CHUNK) - lo
        for r in range(rows):
            op = code[r, 0]
            y = regs[code[r, 1]]
            if op == COORD:
                c = code[r, 2]
                for p in range(w):
                    y[p] = points[lo + p, c]
                continue
            if op == CONST:
                v = consts[r]
                for p in range(w):
                    y[p] = v
                continue
            x = regs[code[r, 2]]
            if op == ADDC:
                v = consts[r]
                for p in range(w):
                    y[p] = x[p] + v
            elif op == MULC:
                v = consts[r]
                for p in range(w):
                    y[p] = x[p] * v
            elif op == ADD:
                z = regs[code[r, 3]]
                for p in range(w):
                    y[p] = x[p] + z[p]
            elif op == MUL:
                z = regs[code[r, 3]]
                for p in range(w):
                    y[p] = x[p] * z[p]
            elif op == POWI:
                k = code[r, 3]
                if k == 0:
                    for p in range(w):
                        y[p] = 1.0
                elif k == 1:
                    for p in range(w):
                        y[p] = x[p]
                elif k == 2:
                    for p in range(w):
                        y[p] = x[p] * x[p]
                else:
                    fk = float(k)
                    for p in range(w):
                        y[p] = math.pow(x[p], fk)
            elif op == RECIP:
                for p in range(w):
                    y[p] = 1.0 / x[p]
            elif op == POW:
                z = regs[code[r, 3]]
                for p in range(w):
                    y[p] = math.pow(x[p], z[p])
            elif op == SQRT:
                for p in range(w):
                    y[p] = math.sqrt(x[p]) if x[p] >= 0.0 else math.nan
            elif op == EXP:
                for p in range(w):
                    v = x[p]
                    y[p] = math.exp(v) if v > EXP_ZERO else 0.0
            elif op == LOG:
                for p in range(w):
                    v = x[p]
                    y[p] = math.log(v) if v > 0.0 else (-math.inf if v == 0.0 else math.nan)
            elif op == SIN:
                for p in range(w):
                    y[p] = math.sin(x[p])
            elif op == COS:
                for p in range(w):
                    y[p] = math.cos(x[p])
            elif op == TAN:
                for p in range(w):
                    y[p] = math.tan(x[p])
            elif op == TANH:
                for p in range(w):
                    y[p] = math.tanh(x[p])
            elif op == SINH:
                for p in range(w):
                    y[p] = math.sinh(x[p])
            elif op == COSH:
                for p in range(w):
                    y[p] = math.cosh(x[p])
            elif op == ATAN:
                for p in range(w):
                    y[p] = math.atan(x[p])
            elif op == ABS:
                for p in range(w):
                    y[p] = abs(x[p])
            elif op == SIGN:  # NaN stays NaN, 0 is 0, as numpy's sign
                for p in range(w):
                    v = x[p]
                    y[p] = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else (0.0 if v == 0.0 else v))
            elif op == HEAVISIDE:  # 1/2 at 0, as numpy's heaviside(x, 0.5)
                for p in range(w):
                    v = x[p]
                    y[p] = 1.0 if v > 0.0 else (0.0 if v < 0.0 else (0.5 if v == 0.0 else v))
            else:  # ZERO
                for p in range(w):
                    y[p] = 0.0
        for o in range(outs.shape[0]):
            x = regs[outs[o]]
            for p in range(w):
                result[lo + p, o] = x[p]


class Program:
    """A program's arrays (``code``, ``consts``, ``outs``) and its register count; called on
    points (N, d), it gives the outputs (N, len(outs))."""

    def __init__(self, code: np.ndarray, consts: np.ndarray, outs: np.ndarray, nreg: int) -> None:
        self.code = np.ascontiguousarray(code, dtype=np.int64).reshape(-1, 4)
        self.consts = np.ascontiguousarray(consts, dtype=np.float64)
        self.outs = np.ascontiguousarray(outs, dtype=np.int64)
        self.nreg = int(max(nreg, 1))

    @property
    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """What the compiled functions take: (code, consts, outs, registers)."""
        return self.code, self.consts, self.outs, self.nreg

    def __call__(self, points: np.ndarray) -> np.ndarray:
        pts = np.ascontiguousarray(points, dtype=np.float64)
        out = np.empty((len(pts), len(self.outs)))
        if len(pts):
            evaluate(self.code, self.consts, self.outs, self.nreg, pts, out)
        return out
