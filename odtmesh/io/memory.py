"""The C allocator (glibc): the command line's fixed mmap threshold, and handing back
the memory a reader freed.

glibc serves a large allocation by mmap and returns it to the system when freed, but
after each such free it raises its threshold to that size (up to 32 MiB), so that later
arrays of up to that size come from the heap, where freed memory mostly stays with the
process. A run at 10^6 vertices makes and frees many arrays of 8-48 MB, and the dynamic
threshold left about 40 MB of freed arrays resident at the peak. A fixed threshold
keeps every array from 4 MiB on in its own mapping.

Smaller blocks freed inside the heap stay with the process too: meshio's XML readers
leave 30-70 MB of them after a .vtu of 10^6 vertices (the file's text in pieces), which
later arrays, mapped on their own, never reuse. ``release_free_memory`` gives them back.
Elsewhere (musl, macOS, Windows) both do nothing.
"""

from __future__ import annotations

import ctypes
import functools
import sys

#: glibc's mallopt parameter number of M_MMAP_THRESHOLD (malloc.h)
_M_MMAP_THRESHOLD = -3
#: allocations from this size on are mapped on their own and unmapped when freed
THRESHOLD = 4 * 1024 * 1024


@functools.cache
def _libc():
    """The C library's functions (once per process), None off Linux."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(None)
    except OSError:
        return None


def fix_mmap_threshold() -> bool:
    """Set glibc's mmap threshold to ``THRESHOLD`` (which also stops its dynamic
    adjustment). Returns whether it was set; False where the C library is not glibc."""
    mallopt = getattr(_libc(), "mallopt", None)
    if mallopt is None:
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, THRESHOLD))


def release_free_memory() -> bool:
    """Return the heap's free memory to the system (glibc's ``malloc_trim(0)``, a few
    milliseconds). Returns whether any was returned; False where it cannot be."""
    trim = getattr(_libc(), "malloc_trim", None)
    if trim is None:
        return False
    trim.argtypes = [ctypes.c_size_t]
    trim.restype = ctypes.c_int
    return bool(trim(0))
