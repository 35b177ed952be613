"""A faster copy of an inlined function's IR in numba's compiler: the same compiled code.

To inline a function (``inline="always"``, which odtmesh's kernels use for their small
helpers), numba copies the callee's IR block by block, each block with a deep copy of
its own, so each block also copies the function's whole variable scope: the work grows
as blocks x variables, and with helpers inlined into helpers it was about a sixth of a
kernel's compile time (the ahead-of-time build, a first run on a large mesh). Here the
blocks of one copy share one deep-copy memo, so the scope is copied once per copy, as
one scope is what the blocks shared before the copy. The machine code numba generates
is the same: numba's builds of every kernel instruction for instruction, the
ahead-of-time modules but for the order of two reference-count updates in one function
(benchmarks/README.md; tests/kernels/test_compiled.py).

``install()`` (called where odtmesh first imports numba) wraps ``InlineWorker.inline_ir``;
where numba's inliner is not as described (another numba version), it changes nothing.
"""

from __future__ import annotations

import copy
import functools
import types
from typing import Any

#: per ``inline_ir`` call being run (innermost last): id(scope) -> the deep-copy memo
_active: list[dict[int, dict]] = []
_block: Any = type(None)  # numba.core.ir.Block, once installed


def _deepcopy(x: Any, memo: dict | None = None) -> Any:
    """``copy.deepcopy``, with one memo for the blocks of one scope inside ``inline_ir``."""
    if memo is None and _active and isinstance(x, _block):
        memo = _active[-1].setdefault(id(x.scope), {})
    return copy.deepcopy(x, memo)


def install() -> bool:
    """Make numba's inliner copy a callee's blocks with one memo; returns whether it does."""
    global _block
    from numba.core import inline_closurecall as icc
    from numba.core import ir

    worker = getattr(icc, "InlineWorker", None)
    inline_ir = getattr(worker, "inline_ir", None)
    if inline_ir is None or getattr(inline_ir, "_odtmesh", False) or icc.copy is not copy:
        return bool(getattr(inline_ir, "_odtmesh", False))

    @functools.wraps(inline_ir)
    def shared_memo_inline_ir(self: Any, *args: Any, **kwargs: Any) -> Any:
        _active.append({})
        try:
            return inline_ir(self, *args, **kwargs)
        finally:
            _active.pop()

    shared_memo_inline_ir._odtmesh = True  # type: ignore[attr-defined]
    _block = ir.Block
    # the module's only use of ``copy`` is that block copy (numba 0.59 to 0.68)
    icc.copy = types.SimpleNamespace(deepcopy=_deepcopy, copy=copy.copy)  # type: ignore[assignment]  # numba's module patched on purpose
    worker.inline_ir = shared_memo_inline_ir  # type: ignore[union-attr]  # inline_ir found above
    return True
