"""One mesh on several MPI ranks: ``smooth`` under mpiexec (``parallel.smooth``), METIS
parts and their pieces (``parallel.partition``), and whether an MPI launcher started
this process (``parallel.launcher``, light: no MPI import)."""
