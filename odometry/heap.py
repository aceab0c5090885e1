"""Returning the C heap's free pages to the operating system (issue 8, memory flat on a long run).

glibc's ``malloc`` keeps freed memory inside its arenas for reuse. A long run frees and
allocates blocks of many sizes (KISS-ICP's voxel hash map grows and rehashes, numpy buffers of
every frame), and the free pages scattered between live blocks stay resident: the process's
RSS creeps up although the memory in use does not. ``malloc_trim(0)`` gives every whole free
page back (``madvise(MADV_DONTNEED)``, glibc ≥ 2.8), keeping the heap's layout.

Only glibc has ``malloc_trim``; elsewhere (musl, macOS, Windows) :func:`trim_heap` does nothing.

:func:`reserve_map` sizes KISS-ICP's voxel hash table up front, so that it does not double in
the middle of a run.
"""

from __future__ import annotations

import ctypes
import ctypes.util

__all__ = ["trim_heap", "reserve_map", "HAVE_MALLOC_TRIM"]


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


def reserve_map(local_map, voxels: int) -> int:
    """Grow the hash table of a KISS-ICP voxel map so that it holds ``voxels`` voxels without
    a rehash; returns the number of dummy voxels inserted (0: nothing done).

    KISS-ICP's ``VoxelHashMap`` is a ``tsl::robin_map`` (power-of-two bucket counts, maximum
    load factor 0.5, about 48 bytes a bucket) that doubles its bucket array whenever its voxel
    count passes half the bucket count, and never shrinks it. On a long run each doubling is a
    step in the RSS (+1.6, +3.1, +6.3 MB as the map passes 16 384, 32 768, 65 536 voxels) at
    whatever frame the map happens to cross it. Here the doublings happen up front: ``voxels``
    dummy points in distinct voxels are inserted and the map is cleared again (``clear`` keeps
    the bucket array). The map is then empty as before; the registration's neighbour search
    looks voxels up by key, so the poses do not depend on the bucket count.
    """
    n = int(voxels)
    if n <= 0 or not local_map.empty():
        return 0
    import numpy as np

    side = int(np.ceil(np.sqrt(n)))
    i = np.arange(n)
    # cell centres of a side × side block of 1 m voxels, 1 km above the floor (any voxel size
    # <= 1 m gives n distinct voxels); cleared right after
    pts = np.column_stack(((i % side) + 0.5, (i // side) + 0.5, np.full(n, 1000.5)))
    local_map.add_points(pts)
    local_map.clear()
    trim_heap()  # the dummies' point vectors were freed: give their pages back
    return n
