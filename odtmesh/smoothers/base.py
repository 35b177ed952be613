"""The smoother protocol."""

from __future__ import annotations

from typing import Protocol


class Smoother(Protocol):
    """One smoothing formula of the paper."""

    #: registry name, used on the command line
    name: str
    #: the paper's equation, for help texts and docs
    equation: str
    #: one-line description
    summary: str
    #: the sweep kernel's code for the target formula (odtmesh.kernels)
    kind: int
    #: whether the ring (unique neighbours) adjacency must be built for the sweep
    needs_ring: bool
    #: whether each move minimises the exact local error of f (so the error never rises)
    monotone: bool
