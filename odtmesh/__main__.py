"""``python -m odtmesh``: the same as the ``odtmesh`` command."""

from .cli import main

main()
