"""The smoother registry: the one source of smoother names (the CLI builds its choices here).

A smoother is a target formula (a compiled function in its own file) and a kind that the
sweep kernel (``_sweep.py``) dispatches on; the driver never branches on a smoother's name.
"""

from __future__ import annotations

from .base import Smoother
from .cvt import CVT1, CVT2
from .laplace import Laplace
from .odt import ODT1, ODT2

REGISTRY: dict[str, Smoother] = {s.name: s for s in (Laplace(), CVT1(), CVT2(), ODT1(), ODT2())}


def get(name: str) -> Smoother:
    """The registered smoother called ``name`` (KeyError names the choices)."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown smoother {name!r}; choose from {', '.join(REGISTRY)}") from None


__all__ = ["REGISTRY", "Smoother", "get"]
