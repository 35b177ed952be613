"""How odtmesh's compiled functions are built: ahead of time where the install could,
else by numba on first use; serial for small inputs, in parallel for large.

Every compiled function is declared with ``@njit`` (or ``@kernel``) from this module, not
numba's, and ``prange`` comes from here too. Nothing is compiled, and numba is not even
imported, until a function is first called:

- **Ahead of time.** ``pip install`` compiles the serial builds of the functions that
  ``odtmesh smooth``, ``odtmesh adapt`` and ``odtmesh quality`` call (the signatures listed in
  ``aot_signatures.txt``) into extension modules (``AOT_MODULES``) with numba's AOT
  compiler, for the installing machine's CPU (see ``_aot_build``). A call whose argument
  types match one of its functions runs it: no numba import, no compilation, no cache. A
  module is used only if it was built from the sources on disk (a stamp of their
  contents) on a CPU of the same kind; where the install could not build it (no C
  compiler), everything is compiled on first use as below. ODTMESH_AOT=0 turns it off.
- **On first use.** Any other call goes to ``numba.njit`` with the declared options
  (``cache=True``: compiled once per machine, then loaded from numba's cache).
- **Two builds of a kernel.** numba's ``parallel=True`` costs half a minute of
  compilation for a run's kernels the first time, and numba's import, the loading of its
  cached builds and a thread pool's start-up (about 0.6 s, 120 MB) on every run; below
  about 10^5 cells that is more than it saves. A ``@kernel`` has a serial build (the
  ahead-of-time one where the install built it), used when its sizing argument (the
  cells, for the whole-mesh kernels) has fewer than ``PARALLEL_FROM`` rows, and a
  ``parallel=True`` build above that. ``prange`` is ``range`` in the serial build, so
  both compute the same thing; their results may differ only in the rounding of
  reductions. The build is chosen in Python, so a kernel is called from Python, not from
  another compiled function.

The ahead-of-time and the numba builds of a function are the same code for the same CPU,
but not always the same to the bit: with fused multiply-add (``angles.FAST``) a few
kernels round differently in the last bits (presumably where the two builds combine a
kernel with its callees differently; not traced to the kernel). In the regression matrix
(tools/regression.py) the meshes of the ``expr:`` and ``field:`` metrics agree to 1e-12
of the mesh's extent and the tetrahedral logs' smallest dihedral angle to about eleven
digits; the Quick start's sample and a small tetrahedral run are identical
(tests/kernels/test_compiled.py).
"""

from __future__ import annotations

import ast
import hashlib
import os
import sys
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
#: numba's floating-point relaxations for every compiled kernel: fused multiply-add,
#: reciprocals and approximate functions, but no reassociation and no "no signed zeros",
#: and NaN and infinity kept (the kernels test for them). With reassociation, a kernel's
#: rounding depended on what numba had compiled before it in the same process (how it
#: links the functions a kernel calls): a kernel loaded from numba's cache, one compiled
#: in the running process and one built ahead of time gave meshes that differed in the
#: last bits, in 3D sometimes by a flip.
FAST = {"contract", "arcp", "afn"}
#: the package's root: the signature list names source files relative to it
ROOT = HERE.parent
#: the exported signatures (written by tools/aot_signatures.py, read by the build)
SIGNATURES = HERE / "aot_signatures.txt"


def _parallel_from() -> int:
    value = os.environ.get("ODTMESH_PARALLEL_FROM", "")
    return int(value) if value.isdigit() else 100_000


#: rows of the sizing argument (cells, for the whole-mesh kernels) from which the parallel
#: build is used. On two cores (benchmarks/README.md) a whole ``odtmesh smooth`` run of 10
#: sweeps with the parallel builds, numba's cache warm, is as fast as with the serial ones
#: at about 4x10^5 triangles or 1.2x10^5 tetrahedra and slower below, and the first such
#: run compiles for half a minute; per call the parallel build is faster from a few
#: thousand cells, which pays in long runs (``adapt``). The environment variable
#: ODTMESH_PARALLEL_FROM overrides it (0: always parallel)
PARALLEL_FROM = _parallel_from()

#: ``range`` until numba is imported, then ``numba.prange`` (here and in every module
#: that imported it from here), before anything is compiled
prange = range

_numba: Any = None
#: attributes of a numba dispatcher that numba itself reads off the functions a compiled
#: function calls (its type, inlining options, Python source)
_FORWARD = frozenset({"_numba_type_", "targetoptions", "py_func"})


def numba_module() -> Any:
    """numba, imported on first need; ``prange`` is then numba's in every odtmesh module
    that took it from here; numba's inliner copies IR faster (``_inline_copy``)."""
    global _numba, prange
    if _numba is None:
        import numba

        from odtmesh.kernels import _inline_copy

        _inline_copy.install()
        _numba = numba
        prange = numba.prange
        for name, module in list(sys.modules.items()):
            if (name == "odtmesh" or name.startswith("odtmesh.")) and module is not None:
                if getattr(module, "prange", None) is range:
                    module.prange = numba.prange  # type: ignore[attr-defined]  # set at run time
    return _numba


class Compiled:
    """A compiled function: ``@njit`` or ``@njit(**options)``, the options numba.njit's.
    Called from Python, it runs the ahead-of-time build when one matches the arguments,
    else numba's (``dispatcher``, made on first need); compiled functions that call it
    see numba's dispatcher."""

    def __init__(self, fn: Callable, options: dict[str, Any]) -> None:
        self.py_func = fn
        # always explicit: numba gives a function compiled without ``fastmath`` the
        # caller's (the function whose compilation compiled it first), and keeps that
        # build for every later caller, so a kernel's rounding would depend on the order
        # in which a process (the ahead-of-time build, numba's cache) compiled them
        self.options = {"fastmath": False, **options}
        self._dispatcher: Any = None
        self._aot: dict | None = None
        self.__doc__ = fn.__doc__
        self.__name__ = fn.__name__
        self.__qualname__ = fn.__qualname__
        self.__module__ = fn.__module__
        self.__wrapped__ = fn

    @property
    def name(self) -> str:
        """``module:qualname``, the function's name in the signature list."""
        return f"{self.__module__}:{self.__qualname__}"

    @property
    def dispatcher(self) -> Any:
        """numba's dispatcher of the function (numba is imported on first need)."""
        if self._dispatcher is None:
            self._dispatcher = numba_module().njit(**self.options)(self.py_func)
        return self._dispatcher

    def __getattr__(self, name: str) -> Any:  # only for what the instance does not have
        if name in _FORWARD:
            return getattr(self.dispatcher, name)
        raise AttributeError(name)

    def ahead_of_time(self, args: tuple) -> Callable | None:
        """The ahead-of-time build for these arguments, or None."""
        if self._aot is None:
            self._aot = aot_table().get(self.name, {})
        if not self._aot:
            return None
        try:
            return self._aot.get(type_key(args))
        except TypeError:  # an argument of a kind the table has no key for
            return None

    def __call__(self, *args: Any) -> Any:
        fn = self.ahead_of_time(args)
        return (fn or self.dispatcher)(*args)


#: the name suffix of a kernel's parallel build (``Kernel.parallel``)
PARALLEL_SUFFIX = "__parallel"


def into_serial_builds(expr: Any, caller_ir: Any, callee_ir: Any) -> bool:
    """numba's ``inline=`` cost model (the call, the caller's and the callee's IR) for a
    helper that numba inlines into a kernel's serial build and calls from its parallel
    build. Called, a helper with many array arguments costs each call a struct of every
    array pushed on the stack and their reference counts; inlined into the parallel
    build, the prange body that numba outlines for its threads got slower instead."""
    return not caller_ir.func_id.func_qualname.endswith(PARALLEL_SUFFIX)


class Kernel(Compiled):
    """A compiled function in two builds, chosen per call by the rows of its sizing
    argument ``size`` (see the module's text). ``serial`` and ``parallel`` are numba's builds."""

    def __init__(self, fn: Callable, size: int | tuple[int, ...], options: dict[str, Any]) -> None:
        super().__init__(fn, dict(cache=True, **options))
        self.size = (size,) if isinstance(size, int) else tuple(size)
        self._parallel: Any = None

    @property
    def serial(self) -> Any:
        return self.dispatcher

    @property
    def parallel(self) -> Any:
        if self._parallel is None:
            fn = self.py_func
            # a copy under its own name, so that the two builds have their own cache files
            twin = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__, fn.__defaults__,
                                      fn.__closure__)  # fmt: skip
            twin.__qualname__ = fn.__qualname__ + PARALLEL_SUFFIX
            twin.__doc__ = fn.__doc__
            self._parallel = numba_module().njit(parallel=True, **self.options)(twin)
        return self._parallel

    def _parallel_call(self, args: tuple) -> bool:
        sizing = args[self.size[0]]
        for i in self.size[1:]:  # an element of a tuple argument
            sizing = sizing[i]
        return sizing.shape[0] >= PARALLEL_FROM

    def __call__(self, *args: Any) -> Any:
        if self._parallel_call(args):
            return self.parallel(*args)
        return super().__call__(*args)

    def ready(self, rows: int) -> bool:
        """Whether a call with ``rows`` rows starts without compiling: an ahead-of-time
        build (serial sizes) or numba's cache holds the build."""
        if rows < PARALLEL_FROM and aot_table().get(self.name):
            return True
        return in_numba_cache(self.parallel if rows >= PARALLEL_FROM else self.serial)


def in_numba_cache(dispatcher: Any) -> bool:
    """Whether numba's cache holds an index for this dispatcher (its private cache layout;
    where that moved, or for a function that is not cached: yes)."""
    try:
        return os.path.exists(dispatcher._cache._cache_file._index_path)
    except AttributeError:
        return True


def njit(fn: Callable | None = None, **options: Any) -> Any:
    """Decorator: ``@njit`` or ``@njit(cache=True, fastmath=...)``, numba.njit's options."""
    if fn is None:
        return lambda f: Compiled(f, options)
    return Compiled(fn, options)


def kernel(fn: Callable | None = None, *, size: int | tuple[int, ...] = 0, **options: Any) -> Any:
    """Decorator: ``@kernel`` or ``@kernel(size=1, fastmath=...)``: the build follows the
    rows of argument ``size`` (``size=(1, 0)``: of element 0 of the tuple argument 1);
    ``options`` go to ``numba.njit`` for both builds (both cached)."""
    if fn is None:
        return lambda f: Kernel(f, size, options)
    return Kernel(fn, size, options)


# -- argument types, as numba would type them -------------------------------------------

_SCALARS = {bool: "b1", int: "i8", float: "f8", type(None): "none"}


def type_key(args: tuple) -> tuple:
    """A hashable key of the numba types of ``args`` (arrays: dtype, dimensions, layout,
    read-only; Python and numpy scalars; tuples of those); TypeError for anything else."""
    return tuple(_key(a) for a in args)


def _key(a: Any) -> Any:
    kind = _SCALARS.get(type(a))
    if kind is not None:
        return kind
    if isinstance(a, tuple):
        return ("tuple", type_key(a))
    if isinstance(a, np.ndarray):
        flags = a.flags
        layout = "C" if flags.c_contiguous else "F" if flags.f_contiguous else "A"
        return (a.dtype.str, a.ndim, layout, not flags.writeable, flags.aligned)
    if isinstance(a, np.generic):
        return a.dtype.str.lstrip("<>=|")
    raise TypeError(type(a).__name__)


# -- the ahead-of-time module -------------------------------------------------------------

_table: dict | None = None
#: why the table is incomplete: "" (it is not), "off", "missing" or "stale"
_status = ""

#: the ahead-of-time build's two extension modules, compiled side by side at install (one
#: process each, about equal times): the tetrahedral kernels (flips, slivers, edge
#: removal), the CVT sweeps and the field: metrics' kernels (Hessian recovery, location),
#: which share few callees with the rest, and everything else
AOT_MODULES = ("_aot1", "_aot2")
_SECOND = (
    "odtmesh.remesh.flips3d:",
    "odtmesh.smoothing.slivers:",
    "odtmesh.kernels.stats:dihedral_stats",
    "odtmesh.kernels.stats:min_dihedral_cos",
    "odtmesh.smoothers.cvt:",
    "odtmesh.remesh.shells:",
    "odtmesh.fields.",
)


def aot_module(name: str) -> str:
    """The ahead-of-time module that holds the function ``module:qualname``."""
    return "_aot2" if name.startswith(_SECOND) else "_aot1"


def read_signatures() -> tuple[list[str], list[tuple[str, str, Any, str]]]:
    """The signature list: the source files the exported functions are compiled from,
    and per export (its name in the module, the function's ``module:qualname``, the
    argument key, numba's signature)."""
    files: list[str] = []
    entries = []
    for line in SIGNATURES.read_text().splitlines():
        if line.startswith("source "):
            files.append(line.split(" ", 1)[1])
        elif line and not line.startswith("#"):
            name, key, sig = line.split("\t")
            export = "f_" + hashlib.sha1(f"{name}\t{key}".encode()).hexdigest()[:16]
            entries.append((export, name, ast.literal_eval(key), sig))
    return files, entries


def source_stamp(files: list[str]) -> int:
    """A digest of the source files (paths relative to the package) and of the CPU, as a
    60-bit integer (what the ahead-of-time module's ``stamp()`` returns)."""
    digest = hashlib.sha1(cpu_kind().encode())
    for rel in files:
        digest.update(rel.encode())
        digest.update((ROOT / rel).read_bytes())
    return int(digest.hexdigest()[:15], 16)


def cpu_kind() -> str:
    """The machine, and on Linux the processor's model and instruction-set flags: an
    ahead-of-time build is for one kind of CPU."""
    import platform

    kind = platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith(("model name", "flags", "Features", "CPU part")):
                    kind += "|" + line.split(":", 1)[1].strip()
                elif not line.strip():
                    break  # the first processor's block is enough
    except OSError:
        pass
    return kind


def aot_table() -> dict:
    """``module:qualname`` -> {argument key: function} of the ahead-of-time modules:
    those that the install built from the sources on disk for this kind of CPU; empty
    where it is switched off (ODTMESH_AOT=0). ``aot_status`` says why a module is not
    used."""
    global _table, _status
    if _table is None:
        _table = {}
        if os.environ.get("ODTMESH_AOT", "1") == "0":
            _status = "off"
            return _table
        import importlib

        files, entries = read_signatures()
        stamp = source_stamp(files)
        usable = {}
        for name in AOT_MODULES:
            try:
                module = importlib.import_module(f"odtmesh.{name}")
            except ImportError:
                _status = _status or "missing"
                continue
            try:
                current = module.stamp() == stamp
            except (AttributeError, ValueError):
                current = False
            if current:
                usable[name] = module
            else:
                _status = "stale"
        for export, name, key, _sig in entries:
            fn = getattr(usable.get(aot_module(name)), export, None)
            if fn is not None:
                _table.setdefault(name, {})[key] = fn
    return _table


def aot_status() -> str:
    """ "ok", or why some or all functions are not run ahead of time: "off"
    (ODTMESH_AOT=0), "missing" (the install did not build the modules) or "stale" (one
    was built from other sources or for another CPU; ``pip install -e .`` rebuilds it)."""
    aot_table()
    return _status or "ok"
