"""The ``odtmesh`` command line: the group (``main``), its commands, the sweep log and
the plots. Importing this package imports nothing heavy: the commands load on use."""

from odtmesh.cli.group import main

__all__ = ["main"]
