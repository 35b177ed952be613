"""The install's one compiled step: odtmesh's kernels built ahead of time (odtmesh._aot1 and
odtmesh._aot2), and for an editable install the package's sources byte-compiled.

Everything else is in pyproject.toml. ``build_ext`` runs ``python -m odtmesh.kernels._aot_build``
(numba's AOT compiler, for this machine's CPU; the two modules side by side, about a minute
on two cores). Where that fails, for example with no C compiler, the install goes on
without them and the kernels are compiled by numba on first use instead (see
odtmesh/compiled.py).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

ROOT = Path(__file__).resolve().parent
MODULES = ("_aot1", "_aot2")  # odtmesh.kernels.compiled.AOT_MODULES


class BuildKernels(build_ext):
    """Build the modules with odtmesh's own builder instead of a C compiler run."""

    def build_extensions(self) -> None:
        targets = [Path(self.get_ext_fullpath(ext.name)) for ext in self.extensions]
        directory = targets[0].parent
        directory.mkdir(parents=True, exist_ok=True)
        path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
        done = subprocess.run(
            [sys.executable, "-m", "odtmesh.kernels._aot_build", str(directory)],
            cwd=ROOT, env=dict(os.environ, PYTHONPATH=path), capture_output=True, text=True,
        )  # fmt: skip
        if done.returncode != 0 or not all(t.exists() for t in targets):
            lines = (done.stderr or done.stdout).strip().splitlines()
            why = ([line for line in lines if "Error" in line] or lines or ["no output"])[-1]
            print(f"odtmesh: the kernels were not built ahead of time ({why.strip()}); "
                  "numba compiles them on first use", file=sys.stderr)  # fmt: skip
        else:
            print(done.stdout.strip())
        if getattr(self, "editable_mode", False) or self.inplace:
            byte_compile_sources()


def byte_compile_sources() -> None:
    """Byte-compile the package's sources where an editable install runs them from (a
    regular install is byte-compiled by pip). Python writes these files itself on
    first import, except where PYTHONDONTWRITEBYTECODE is set (as on many CI machines
    and containers): then every run compiled all of odtmesh again, about 0.15 s of a
    0.45 s run on the sample. Python still checks each file against its source, so an
    edited module is compiled again as usual."""
    import compileall

    compileall.compile_dir(str(ROOT / "odtmesh"), quiet=1)


setup(
    ext_modules=[Extension(f"odtmesh.{m}", sources=[], optional=True) for m in MODULES],
    cmdclass={"build_ext": BuildKernels},
)
