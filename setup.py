"""The install's one compiled step: odtmesh's kernels built ahead of time (odtmesh._aot).

Everything else is in pyproject.toml. ``build_ext`` runs ``python -m odtmesh._aot_build``
(numba's AOT compiler, for this machine's CPU; about a minute). Where that fails, for
example with no C compiler, the install goes on without the module and the kernels are
compiled by numba on first use instead (see odtmesh/compiled.py).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

ROOT = Path(__file__).resolve().parent


class BuildKernels(build_ext):
    """Build ``odtmesh._aot`` with odtmesh's own builder instead of a C compiler run."""

    def build_extension(self, ext: Extension) -> None:
        target = Path(self.get_ext_fullpath(ext.name))
        target.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory() as cache:
            path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
            env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=path)
            done = subprocess.run(
                [sys.executable, "-m", "odtmesh._aot_build", str(target.parent)],
                cwd=ROOT, env=env, capture_output=True, text=True,
            )  # fmt: skip
        if done.returncode != 0 or not target.exists():
            lines = (done.stderr or done.stdout).strip().splitlines()
            why = ([line for line in lines if "Error" in line] or lines or ["no output"])[-1]
            print(f"odtmesh: the kernels were not built ahead of time ({why.strip()}); "
                  "numba compiles them on first use", file=sys.stderr)  # fmt: skip
        else:
            print(done.stdout.strip())


setup(
    ext_modules=[Extension("odtmesh._aot", sources=[], optional=True)],
    cmdclass={"build_ext": BuildKernels},
)
