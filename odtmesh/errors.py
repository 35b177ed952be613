"""Typed errors. The CLI turns each into one ``odtmesh: error:`` line and exit status 1."""

from __future__ import annotations


class OdtmeshError(Exception):
    """Base class of every error odtmesh raises on purpose (bad data, bad specs)."""


class MeshError(OdtmeshError):
    """The mesh cannot be read, or is not a valid simplicial mesh odtmesh can smooth."""


class MetricError(OdtmeshError):
    """A metric (function f / Hessian) or density spec is malformed or unusable."""


class OutputError(OdtmeshError):
    """An output file cannot be written."""
