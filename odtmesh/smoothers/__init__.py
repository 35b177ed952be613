"""The smoother registry: the one source of smoother names (the CLI builds its choices here).

A smoother is one file: its target formula, the compiled sweep that binds it to the
feasibility rule (``sweep.run_classes``), and its capabilities (``base.Smoother``). Adding
one is that file and one entry in REGISTRY; the driver and the CLI only read the
capabilities and never branch on a smoother's name.
"""

from __future__ import annotations

from odtmesh.smoothers.base import Smoother
from odtmesh.smoothers.cvt import CVT1, CVT2
from odtmesh.smoothers.laplace import Laplace
from odtmesh.smoothers.odt import ODT1, ODT2

REGISTRY: dict[str, Smoother] = {s.name: s for s in (Laplace(), CVT1(), CVT2(), ODT1(), ODT2())}


def register(smoother: Smoother) -> None:
    """Add ``smoother`` to the registry under its name (see ``base.Smoother``)."""
    if smoother.name in REGISTRY:
        raise ValueError(f"a smoother called {smoother.name!r} is registered already")
    REGISTRY[smoother.name] = smoother


def get(name: str) -> Smoother:
    """The registered smoother called ``name`` (KeyError names the choices)."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown smoother {name!r}; choose from {', '.join(REGISTRY)}") from None


__all__ = ["REGISTRY", "Smoother", "get", "register"]
