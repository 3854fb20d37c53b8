"""Influence matrices of the ``coupled`` model, assembled from (receiving module x inducing
module) blocks, each cached under a hash of its own content: an edit of one module recomputes
only its rows and columns, and the values never depend on what was cached before.
"""

from __future__ import annotations

import numpy as np

from aero.vortex import core_arrays, core_radius, induced_along, model_constants, trailing_cores
from geometry.cache import LockedCache, digest, nbytes
from geometry.strips import Strips

#: Byte budget of the block cache (LRU): 5seg_vtail's main system and both surface kappa systems
#: take ~25 MB.
BLOCK_CACHE_BYTES = 96 * 2**20
_BLOCKS = LockedCache(BLOCK_CACHE_BYTES, getsizeof=nbytes, name="influence blocks")


def relabel(*ids: np.ndarray) -> np.ndarray:
    """Ids renumbered by first appearance over the concatenation: only which ids are equal
    matters (same surface / same panel), not their global numbers."""
    allids = np.concatenate(ids)
    _, first, inv = np.unique(allids, return_index=True, return_inverse=True)
    return np.argsort(np.argsort(first))[inv]


def _groups(ids: np.ndarray) -> list[np.ndarray | slice]:
    """Index sets of the distinct ``ids`` (slices where contiguous), in order of first
    appearance."""
    _, first = np.unique(ids, return_index=True)
    out = []
    for f in np.sort(first):
        where = np.flatnonzero(ids == ids[f])
        if where[-1] - where[0] + 1 == len(where):
            out.append(slice(int(where[0]), int(where[-1]) + 1))
        else:
            out.append(where)
    return out


def velocity_along(strips: Strips, recv, idx, r_a, r_b, points, dirs,
                   groups_r=None, groups_e=None) -> list[np.ndarray]:  # fmt: skip
    """Induced velocity components (P,E) along ``dirs`` at ``points`` of receiving strips
    ``recv`` (P,) from the elements (strip ``idx``, legs ``r_a -> r_b``), with this model's
    cores.

    The matrices are assembled from blocks (receiving group x inducing group; default groups:
    the strips' modules), each a pure function of its own content -- points, directions, legs,
    trailing cores (from the whole element set), the strips' widths, chords and span vectors
    and which of them share a surface / panel -- and cached under a hash of it
    (:data:`BLOCK_CACHE_BYTES`).  An edit of one module recomputes only its rows and columns;
    the values never depend on what was cached (the uncached path computes the same blocks)."""
    ta, tb = trailing_cores(core_radius(strips)[idx], r_a, r_b)
    ta4, tb4 = ta**4, tb**4
    gr = _groups(strips.module[recv] if groups_r is None else groups_r)
    ge = _groups(strips.module[idx] if groups_e is None else groups_e)
    const = model_constants()

    def labels(ids):  # local labels (hashed) and the distinct ids (compared between groups)
        u, inv = np.unique(ids, return_inverse=True)
        return inv, u

    rs = [(labels(strips.surface[recv[r]]), labels(strips.panel[recv[r]])) for r in gr]
    es = [(labels(strips.surface[idx[c]]), labels(strips.panel[idx[c]])) for c in ge]
    hr = [digest(points[r], *(d[r] for d in dirs), strips.span_vec[recv[r]],
                  strips.chord[recv[r]], sl[0], pl[0])
          for r, (sl, pl) in zip(gr, rs, strict=True)]  # fmt: skip
    he = [digest(r_a[c], r_b[c], ta4[c], tb4[c], strips.width[idx[c]], strips.chord[idx[c]],
                  strips.span_vec[idx[c]], sl[0], pl[0])
          for c, (sl, pl) in zip(ge, es, strict=True)]  # fmt: skip
    rows_all, cols_all = np.arange(len(points)), np.arange(len(r_a))
    blocks, missing = [], []
    for r, kr, (sr, pr) in zip(gr, hr, rs, strict=True):
        for c, ke, (se, pe) in zip(ge, he, es, strict=True):
            # which receiving/inducing strips share a surface / a panel, as small matrices
            same = digest(sr[1][:, None] == se[1][None, :], pr[1][:, None] == pe[1][None, :])
            key = kr + ke + same + const
            blk = _BLOCKS.get(key)
            blocks.append([r, c, key, blk])
            if blk is None:
                missing.append(blocks[-1])
    if sum(_size(r, len(points)) * _size(c, len(r_a)) for r, c, *_ in missing) > 0.5 * len(
        points
    ) * len(r_a):
        # mostly cold (a new design): one kernel call for the whole matrix, sliced into the
        # missing blocks -- each entry is computed on its own, so the values are bitwise those
        # of the block-by-block path
        full = induced_along(points, dirs, r_a, r_b, ta4, tb4, *core_arrays(strips, recv, idx))
        for b in missing:
            sel = _sel(b[0], b[1], rows_all, cols_all)
            _BLOCKS.put(b[2], tuple(np.ascontiguousarray(f[sel]) for f in full))
        return full  # the cached blocks hold the same values
    outs = [np.empty((len(points), len(r_a))) for _ in dirs]
    for b in missing:
        if b[3] is None:
            r, c = b[0], b[1]
            b[3] = _BLOCKS.put(b[2], tuple(induced_along(
                points[r], [d[r] for d in dirs], r_a[c], r_b[c], ta4[c], tb4[c],
                *core_arrays(strips, recv[r], idx[c]))))  # fmt: skip
    for r, c, _, blk in blocks:
        sel = _sel(r, c, rows_all, cols_all)
        for o, b in zip(outs, blk, strict=True):
            o[sel] = b
    return outs


def _size(index: slice | np.ndarray, n: int) -> int:
    return len(range(n)[index]) if isinstance(index, slice) else len(index)


def _sel(r, c, rows_all: np.ndarray, cols_all: np.ndarray):
    """Index of block (r, c) in the assembled matrix (slices where both are contiguous)."""
    if isinstance(r, slice) and isinstance(c, slice):
        return r, c
    return np.ix_(rows_all[r], cols_all[c])


def normalwash(strips: Strips, idx, r_a, r_b, r_col) -> np.ndarray:
    """Normalwash matrix (E,E): induced velocity along each element's strip normal at its
    collocation point per unit circulation of every element."""
    return velocity_along(strips, idx, idx, r_a, r_b, r_col, [strips.normal[idx]])[0]
