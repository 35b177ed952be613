"""Adaptation to a vertex count or an error: cycles of splits, collapses, flips and
sweeps (``adapt``), and its result (``AdaptResult``)."""

from odtmesh.adaptation.cycles import adapt
from odtmesh.adaptation.result import AdaptInfo, AdaptResult, CycleRecord

__all__ = ["AdaptInfo", "AdaptResult", "CycleRecord", "adapt"]
