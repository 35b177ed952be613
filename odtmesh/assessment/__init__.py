"""The error-based quality report of a mesh (``quality``: what ``odtmesh quality`` prints)."""

from odtmesh.assessment.report import QualityReport, Range, quality

__all__ = ["QualityReport", "Range", "quality"]
