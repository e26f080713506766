"""glibc's malloc, told to give large buffers back (RELIABILITY #8).

glibc serves a request above its mmap threshold with its own mmap, unmapped again on free. The
threshold starts at 128 KiB but is dynamic: each free of such a block raises it to that block's
size (up to 32 MiB). After the first 3.1 MB LiDAR cloud was freed, every later cloud, its copies
(the transport's, the decoder's, the recorder's) and zenoh's reassembly buffers came from the
per-thread heaps (arenas) instead, which keep what they once held: under floods the runtime's
resident memory stood 70-100 MB above what it was using (issue 21; measured with
MALLOC_MMAP_THRESHOLD_=1048576, which fixes the threshold, against the default).

`bound_large_allocations()` fixes the threshold with mallopt(M_MMAP_THRESHOLD), which also turns
the dynamic adjustment off: every buffer of 1 MiB or more is mapped and unmapped on its own. The
cost is a page fault per page of each such buffer, about 0.3 ms per 3 MB cloud.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

M_MMAP_THRESHOLD = -3  # <malloc.h>
MMAP_THRESHOLD_BYTES = 1 << 20  # 1 MiB: camera frames and clouds above it, small objects below


def bound_large_allocations(threshold_bytes: int = MMAP_THRESHOLD_BYTES) -> bool:
    """mallopt(M_MMAP_THRESHOLD, threshold_bytes); False where libc is not glibc, or when the
    environment already sets MALLOC_MMAP_THRESHOLD_ (the user's choice is kept)."""
    if "MALLOC_MMAP_THRESHOLD_" in os.environ:
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # musl, macOS: no mallopt
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return bool(mallopt(M_MMAP_THRESHOLD, int(threshold_bytes)))
