"""The smoother protocol: what a smoother's file provides."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol


class Smoother(Protocol):
    """One smoothing formula: its target kernel and its capabilities.

    ``sweep`` is a compiled function ``sweep(points, star, moves, rules, c0, c1, order,
    class_ptr, apply, out) -> moved`` that calls ``odtmesh.smoothers.sweep.run_classes``
    with the smoother's target (see that module for the arguments).
    """

    #: registry name, used on the command line
    name: str
    #: the paper's equation, for help texts and docs
    equation: str
    #: one-line description
    summary: str
    #: the compiled sweep over colour classes
    sweep: Callable[..., int]

    @property
    def ring_dims(self) -> tuple[int, ...]:
        """The dimensions in which the target reads the ring adjacency (``moves``' aptr,
        adj); read only, so that a class attribute ``(3,)`` or ``()`` provides it."""
        ...

    #: whether the target reads a density per cell (``--density``)
    uses_density: bool
    #: whether each step is chosen along the segment to the target by the true local
    #: error where f itself is known (``expr:``), eq. (19)
    minimises_known_f: bool
    #: whether each move minimises the exact local error of f (so the error never rises)
    monotone: bool
