"""Whether this process was started by an MPI launcher: a module of its own, so that
``odtmesh smooth`` can ask before it imports the parallel driver (``odtmesh.parallel``)."""

from __future__ import annotations

import os

#: the environment variables an MPI launcher sets (MPICH/Hydra, Open MPI, PMIx, Slurm)
LAUNCHER_VARIABLES = ("PMI_SIZE", "PMI_RANK", "OMPI_COMM_WORLD_SIZE", "PMIX_RANK")


def under_launcher() -> bool:
    """Whether this process was started by an MPI launcher (mpiexec, srun)."""
    return any(v in os.environ for v in LAUNCHER_VARIABLES)
