"""Build the ahead-of-time modules (``odtmesh._aot1``, ``odtmesh._aot2``): the functions
of ``aot_signatures.txt`` compiled by numba's AOT compiler (numba.pycc) for this
machine's CPU, each module with a ``stamp()`` of the sources and the CPU (see
``odtmesh.kernels.compiled``). The install runs it (setup.py):

    python -m odtmesh.kernels._aot_build DIR     # writes DIR/_aot1.<suffix>, DIR/_aot2.<suffix>
    python -m odtmesh.kernels._aot_build DIR _aot2    # one of them

The modules are compiled side by side, one process each (numba compiles on one core).

It needs numba and a C compiler (pycc compiles numba's small runtime and links the
module); where either is missing the install goes on without it.
"""

from __future__ import annotations

import importlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path


def build(directory: str | Path, module: str = "_aot1", verbose: bool = False) -> Path:
    """Compile the ahead-of-time module ``module`` into ``directory``; returns its path."""
    import llvmlite.binding as llvm
    import numba.core.types as nt

    from odtmesh.kernels import compiled

    with warnings.catch_warnings():  # pycc is pending deprecation in numba
        warnings.simplefilter("ignore")
        from numba.pycc import CC

    compiled.numba_module()  # prange is numba's, as in numba's own builds
    _host_features()
    names = dict(vars(nt), bool=nt.boolean, none=nt.none)
    files, entries = compiled.read_signatures()
    cc = CC(module)
    cc.output_dir = str(directory)
    cc.target_cpu = llvm.get_host_cpu_name()
    cc.verbose = verbose
    for export, name, key, sig in entries:
        if compiled.aot_module(name) != module:
            continue
        source, qualname = name.split(":")
        fn = importlib.import_module(source)
        for part in qualname.split("."):
            fn = getattr(fn, part)
        # exported as a call of numba's own build: pycc compiles an exported function
        # without its options (fastmath), its callees with theirs
        params = ", ".join(f"a{i}" for i in range(len(key)))
        scope = {"build": fn}
        exec(f"def call({params}):\n    return build({params})\n", scope)  # noqa: S102
        cc.export(export, eval(sig, names))(scope["call"])  # noqa: S307 - our own type names
    stamp = compiled.source_stamp(files)
    stamp_scope: dict = {}
    exec(f"def stamp():\n    return {stamp}\n", stamp_scope)  # noqa: S102 - a literal
    cc.export("stamp", nt.int64())(stamp_scope["stamp"])
    cc.compile()
    return Path(directory) / cc.output_file


def _host_features() -> None:
    """Generate code for this CPU's instruction-set features, as numba's own builds do:
    pycc takes the CPU model's default features, with which some 3D kernels rounded
    differently from their numba builds. numba.pycc has no option for it, so its code
    generator is told here."""
    from numba.core import codegen

    features = codegen.JITCPUCodegen._get_host_cpu_features
    codegen.AOTCPUCodegen._customize_tm_features = lambda self: features(self)  # type: ignore[method-assign]  # numba patched on purpose


def main() -> None:
    args = [a for a in sys.argv[1:] if a != "-v"]
    directory = args[0] if args else "."
    from odtmesh.kernels.compiled import AOT_MODULES

    modules = args[1:] or list(AOT_MODULES)
    t0 = time.perf_counter()
    if len(modules) > 1:  # one process per module, side by side, each with its own cache
        env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
        flags = ["-v"] * ("-v" in sys.argv)
        command = [sys.executable, "-m", "odtmesh.kernels._aot_build", directory]
        jobs = [subprocess.Popen([*command, m, *flags], env=env) for m in modules]
        failed = [m for m, job in zip(modules, jobs) if job.wait() != 0]
        if failed:
            sys.exit(f"odtmesh: error: {', '.join(failed)} not built")
        print(f"{directory}: {', '.join(modules)} built in {time.perf_counter() - t0:.0f} s")
        return
    # numba compiles the callees: into a throwaway cache, not the sources' __pycache__
    cache = tempfile.mkdtemp(prefix="odtmesh-aot-")
    os.environ.setdefault("NUMBA_CACHE_DIR", cache)
    try:
        path = build(directory, modules[0], verbose="-v" in sys.argv)
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    print(f"{path}: built in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
