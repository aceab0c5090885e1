"""Returning the C heap's free pages to the operating system (issue 8, memory flat on a long run).

glibc's ``malloc`` keeps freed memory inside its arenas for reuse. A long run frees and
allocates blocks of many sizes (KISS-ICP's voxel hash map grows and rehashes, numpy buffers of
every frame), and the free pages scattered between live blocks stay resident: the process's
RSS creeps up although the memory in use does not. ``malloc_trim(0)`` gives every whole free
page back (``madvise(MADV_DONTNEED)``, glibc ≥ 2.8), keeping the heap's layout.

Only glibc has ``malloc_trim``; elsewhere (musl, macOS, Windows) :func:`trim_heap` does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util

__all__ = ["trim_heap", "HAVE_MALLOC_TRIM"]


def _load_trim():
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        fn = libc.malloc_trim
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_size_t]
    fn.restype = ctypes.c_int
    return fn


_malloc_trim = _load_trim()
HAVE_MALLOC_TRIM = _malloc_trim is not None


def trim_heap() -> bool:
    """Give the C heap's free pages back to the OS; True when some memory was released.

    Harmless anywhere: returns False where the C library has no ``malloc_trim``.
    """
    if _malloc_trim is None:
        return False
    return bool(_malloc_trim(0))
