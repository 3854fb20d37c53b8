"""The C allocator's thresholds for the analysis, set once per process (glibc only).

An analysis allocates and frees a few MB of arrays at a time (influence blocks, their LU factors,
(B,N) temporaries of each evaluation).  glibc returns freed memory to the system when more than
its *trim threshold* is free at the top of the heap, and serves blocks above its *mmap
threshold* (128 kB at start, raised to the largest block freed so far) by fresh mappings; every
page of memory obtained again from the system costs a page fault, ~2.5 us here: a cold analysis
of 5seg_vtail took ~2,400 of them (~6 ms of ~35), and a (40 x 500) evaluation ran 3x slower
whenever the thresholds had stayed low (its temporaries got mapped and unmapped each time: 1,200
faults per call), which made the timings depend on what had been allocated before.

:func:`keep_freed_memory` fixes both thresholds (which also stops glibc's history-dependent
adjustment): blocks up to :data:`MMAP_THRESHOLD` come from the heap and up to
:data:`TRIM_THRESHOLD` of freed memory is kept for reuse.  Numbers are untouched; the process
keeps up to that much freed memory mapped.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import platform
import threading

#: Blocks larger than this are mapped on their own (and unmapped when freed) [bytes].
MMAP_THRESHOLD = 32 * 2**20
#: Freed memory kept at the top of the heap before it is returned to the system [bytes].
TRIM_THRESHOLD = 64 * 2**20

_M_TRIM_THRESHOLD = -1  # glibc's mallopt parameters (malloc.h)
_M_MMAP_THRESHOLD = -3

_lock = threading.Lock()
_done = False


def keep_freed_memory() -> bool:
    """Set glibc's mmap and trim thresholds (:data:`MMAP_THRESHOLD`, :data:`TRIM_THRESHOLD`)
    for the rest of the process; thread-safe, a no-op after the first call and on other C
    libraries.  Returns whether the thresholds are set."""
    global _done
    if _done:
        return True
    with _lock:
        if _done:
            return True
        if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
            return False
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
            ok = libc.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1
            ok = libc.mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1 and ok
        except (OSError, AttributeError):
            return False
        _done = ok
        return ok
