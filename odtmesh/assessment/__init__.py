"""The error-based quality report of a mesh (what ``odtmesh quality`` prints)."""
