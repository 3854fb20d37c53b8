"""BLAS threads of the analysis, set through :mod:`threadpoolctl`.

The model's matrices (a few hundred to ~1,600 unknowns) are faster on one BLAS thread than on
OpenBLAS's default on a 2-core machine shared with the app's other work, and one thread count
for every computation makes results bitwise reproducible (multi-threaded factorisations round
differently).

The count is process-wide, so it is set **once** and kept (:func:`use_blas_threads`), not
switched around each computation: a switch made by one thread changes the BLAS of every other
thread mid-computation (the GUI's worker and its AVL-compare thread analyse at once), and with
the OpenBLAS that numpy/scipy wheels ship a limit set from a worker thread after the main
thread had set and restored one did not take effect at all, so identical analyses in two threads
differed in the last bits.
"""

from __future__ import annotations

import threading

#: BLAS threads for the process once anything is analysed; ``None`` leaves the libraries alone
#: (set it before the first analysis).
BLAS_THREADS: int | None = 1

_lock = threading.Lock()
_limiter = None


def use_blas_threads() -> None:
    """Set every loaded BLAS (numpy's and scipy's OpenBLAS) to :data:`BLAS_THREADS` threads for
    the rest of the process; thread-safe, a no-op after the first call (or with ``None``)."""
    global _limiter
    if _limiter is not None or BLAS_THREADS is None:
        return
    with _lock:
        if _limiter is None:
            import scipy.linalg  # noqa: F401  (its OpenBLAS copy must be loaded to be found)
            from threadpoolctl import threadpool_limits

            _limiter = threadpool_limits(limits=BLAS_THREADS, user_api="blas")


def blas_thread_counts() -> list[int]:
    """Current thread count of each loaded BLAS library (tests, diagnostics)."""
    from threadpoolctl import threadpool_info

    return [int(d["num_threads"]) for d in threadpool_info() if d["user_api"] == "blas"]
