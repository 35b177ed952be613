"""The command line's one setting of the C allocator: a fixed mmap threshold (glibc).

glibc serves a large allocation by mmap and returns it to the system when freed, but
after each such free it raises its threshold to that size (up to 32 MiB), so that later
arrays of up to that size come from the heap, where freed memory mostly stays with the
process. A run at 10^6 vertices makes and frees many arrays of 8-48 MB, and the dynamic
threshold left about 40 MB of freed arrays resident at the peak. A fixed threshold
keeps every array from 4 MiB on in its own mapping. Elsewhere (musl, macOS, Windows)
this does nothing.
"""

from __future__ import annotations

import ctypes
import sys

#: glibc's mallopt parameter number of M_MMAP_THRESHOLD (malloc.h)
_M_MMAP_THRESHOLD = -3
#: allocations from this size on are mapped on their own and unmapped when freed
THRESHOLD = 4 * 1024 * 1024


def fix_mmap_threshold() -> bool:
    """Set glibc's mmap threshold to ``THRESHOLD`` (which also stops its dynamic
    adjustment). Returns whether it was set; False where the C library is not glibc."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, THRESHOLD))
