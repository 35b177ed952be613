"""Build ``odtmesh._aot``: the functions of ``aot_signatures.txt`` compiled ahead of time
by numba's AOT compiler (numba.pycc) for this machine's CPU, with a ``stamp()`` of the
sources and the CPU (see ``odtmesh.compiled``). The install runs it (setup.py):

    python -m odtmesh._aot_build DIR     # writes DIR/_aot.<platform suffix>

It needs numba and a C compiler (pycc compiles numba's small runtime and links the
module); where either is missing the install goes on without it.
"""

from __future__ import annotations

import importlib
import sys
import time
import warnings
from pathlib import Path


def build(directory: str | Path, verbose: bool = False) -> Path:
    """Compile the module into ``directory``; returns its path."""
    import llvmlite.binding as llvm
    import numba.core.types as nt

    from odtmesh import compiled

    with warnings.catch_warnings():  # pycc is pending deprecation in numba
        warnings.simplefilter("ignore")
        from numba.pycc import CC

    compiled.numba_module()  # prange is numba's, as in numba's own builds
    names = dict(vars(nt), bool=nt.boolean, none=nt.none)
    files, entries = compiled.read_signatures()
    cc = CC("_aot")
    cc.output_dir = str(directory)
    cc.target_cpu = llvm.get_host_cpu_name()
    cc.verbose = verbose
    for export, name, _key, sig in entries:
        module, qualname = name.split(":")
        fn = importlib.import_module(module)
        for part in qualname.split("."):
            fn = getattr(fn, part)
        cc.export(export, eval(sig, names))(fn.py_func)  # noqa: S307 - our own type names
    stamp = compiled.source_stamp(files)
    scope: dict = {}
    exec(f"def stamp():\n    return {stamp}\n", scope)  # noqa: S102 - a literal
    cc.export("stamp", nt.int64())(scope["stamp"])
    cc.compile()
    return Path(directory) / cc.output_file


def main() -> None:
    t0 = time.perf_counter()
    path = build(sys.argv[1] if len(sys.argv) > 1 else ".", verbose="-v" in sys.argv)
    print(f"{path}: built in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
