"""The smoothing loop (``smooth``): sweeps of a smoother, flips, and what each dimension
adds to the loop (the free boundary in 2D and 3D, transitions, the sliver stage)."""

from odtmesh.smoothing.driver import Result, SmoothInfo, SmoothOptions, SweepRecord, smooth

__all__ = ["Result", "SmoothInfo", "SmoothOptions", "SweepRecord", "smooth"]
