"""How the whole-mesh kernels are compiled: serial for small inputs, in parallel for large.

numba's ``parallel=True`` costs seconds of compilation per kernel and a thread pool's
start-up per run, and on a few thousand cells it is slower than a plain loop: a first
run on a small mesh paid for compilation it never used. A kernel declared with
``@kernel`` has two builds of the same Python function, each compiled (and cached) on its
first call: a serial one, used when the input has fewer than ``PARALLEL_FROM`` rows, and
a ``parallel=True`` one above that. ``prange`` is ``range`` in the serial build, so both
compute the same thing; their results may differ only in the rounding of reductions.

The build is chosen in Python, so a ``kernel`` is called from Python, not from another
compiled function.
"""

from __future__ import annotations

import os
import types
from collections.abc import Callable
from typing import Any

from numba import njit


def _parallel_from() -> int:
    value = os.environ.get("ODTMESH_PARALLEL_FROM", "")
    return int(value) if value.isdigit() else 2_000


#: rows of the sizing argument from which the parallel build is used (the environment
#: variable ODTMESH_PARALLEL_FROM overrides it; 0: always parallel)
PARALLEL_FROM = _parallel_from()


class Kernel:
    """A compiled function in two builds, chosen per call by the length of argument
    ``size`` (see the module's text). ``serial`` and ``parallel`` are the builds."""

    def __init__(self, fn: Callable, size: int, options: dict[str, Any]) -> None:
        self.serial = njit(cache=True, **options)(fn)
        # a copy under its own name, so that the two builds have their own cache files
        twin = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__, fn.__defaults__,
                                  fn.__closure__)  # fmt: skip
        twin.__qualname__ = fn.__qualname__ + "__parallel"
        twin.__doc__ = fn.__doc__
        self.parallel = njit(cache=True, parallel=True, **options)(twin)
        self.size = size
        self.__doc__ = fn.__doc__
        self.__name__ = fn.__name__
        self.__qualname__ = fn.__qualname__
        self.__module__ = fn.__module__
        self.__wrapped__ = fn

    def __call__(self, *args: Any) -> Any:
        big = args[self.size].shape[0] >= PARALLEL_FROM
        return (self.parallel if big else self.serial)(*args)


def kernel(fn: Callable | None = None, *, size: int = 0, **options: Any) -> Any:
    """Decorator: ``@kernel`` or ``@kernel(size=1, fastmath=...)``; ``options`` go to
    ``numba.njit`` for both builds."""
    if fn is None:
        return lambda f: Kernel(f, size, options)
    return Kernel(fn, size, options)
