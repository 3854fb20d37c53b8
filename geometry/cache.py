"""One cache helper for every module-level cache of the package: a size-bounded LRU
(:class:`cachetools.LRUCache`) behind a lock, so the GUI's worker thread, its AVL-compare thread
and any caller's threads can share it.

Values are computed outside the lock (two threads may compute the same entry at once; the first
one stored wins and both return it), so a slow computation never blocks the other threads'
lookups.  Keys are content hashes (:func:`digest`) or identities the caller guards; cached values
must not be mutated by their users (arrays are stored read-only where the caller says so).
"""

from __future__ import annotations

import hashlib
import threading
from collections.abc import Callable, Hashable
from typing import Any

import cachetools
import numpy as np

_ALL: list[LockedCache] = []
_ALL_LOCK = threading.Lock()


def digest(*arrays: Any) -> bytes:
    """Content hash (20 bytes) of arrays: dtype, shape and bytes of each, in order."""
    h = hashlib.blake2b(digest_size=20)
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.digest()


class LockedCache:
    """A thread-safe LRU cache.

    Parameters
    ----------
    maxsize : int
        Most entries kept; the least recently used goes first.
    name : str
        What it holds (for diagnostics).
    """

    def __init__(self, maxsize: int, name: str = "") -> None:
        self._cache: cachetools.LRUCache = cachetools.LRUCache(maxsize)
        self._lock = threading.Lock()
        self.name = name
        with _ALL_LOCK:
            _ALL.append(self)

    def get(self, key: Hashable, default: Any = None) -> Any:
        """The cached value of ``key`` (marked most recently used), else ``default``."""
        with self._lock:
            return self._cache.get(key, default)

    def put(self, key: Hashable, value: Any) -> Any:
        """Store ``value`` unless ``key`` is already there; returns the value now cached (the
        earlier one if another thread stored it first, so every caller sees one object)."""
        with self._lock:
            old = self._cache.get(key)
            if old is not None:
                return old
            self._cache[key] = value
            return value

    def get_or_compute(self, key: Hashable, compute: Callable[[], Any]) -> Any:
        """The cached value of ``key``, else ``compute()`` (run outside the lock), stored."""
        hit = self.get(key)
        if hit is not None:
            return hit
        return self.put(key, compute())

    def clear(self) -> None:
        with self._lock:
            self._cache.clear()

    def __len__(self) -> int:
        with self._lock:
            return len(self._cache)


def clear_all() -> None:
    """Empty every :class:`LockedCache` of the process (benchmarks: "a new design")."""
    with _ALL_LOCK:
        caches = list(_ALL)
    for c in caches:
        c.clear()
