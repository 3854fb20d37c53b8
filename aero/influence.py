"""Influence matrices of the ``coupled`` model: the induced velocity at given points, along given
directions, per unit circulation of every horseshoe element, with this model's cores.

Every entry is computed on its own by the compiled kernel (:func:`aero.vortex.induced_along`,
~7 ns per point-element pair), so a whole matrix is recomputed rather than assembled from cached
pieces: 5seg_vtail's main system and both flap-factor systems (~0.7 million pairs) cost a few
milliseconds, less than hashing and copying per-module blocks did.  What is cached is one level
up: the factored system per strip geometry (:func:`aero.coupled.cached_elements`) and the flap
factor per surface group (:func:`aero.flap3d.flap_factors`).
"""

from __future__ import annotations

import numpy as np

from aero.mirror import Pairs, element_pairs, mirrored_elements
from aero.systems import DenseSystem, PairedSystem
from aero.vortex import core_arrays, core_radius, induced_along, trailing_cores
from geometry.strips import Strips

#: Relative mismatch allowed between mirrored trailing cores (widths agree to rounding, not
#: bitwise).
CORE_RTOL = 1e-12


def relabel(*ids: np.ndarray) -> np.ndarray:
    """Ids renumbered by first appearance over the concatenation: only which ids are equal
    matters (same surface / same panel), not their global numbers (for cache keys)."""
    allids = np.concatenate(ids)
    _, first, inv = np.unique(allids, return_index=True, return_inverse=True)
    return np.argsort(np.argsort(first))[inv]


def velocity_along(strips: Strips, recv, idx, r_a, r_b, points, dirs, cores=None) -> np.ndarray:
    """Induced velocity components along ``dirs``.

    Parameters
    ----------
    strips : Strips
        The strips the receiving points and the elements belong to.
    recv : (P,) int array
        Strip of each receiving point.
    idx : (E,) int array
        Strip of each element.
    r_a, r_b : (E, 3) arrays
        The elements' bound legs [m].
    points : (P, 3) array
        Receiving points [m].
    dirs : list of (P, 3) arrays
        Unit directions.
    cores : ((E,), (E,)) arrays, optional
        :func:`aero.vortex.trailing_cores` of these elements, when already at hand.

    Returns
    -------
    (len(dirs), P, E) array
        Velocity per unit circulation [1/m] along each direction; trailing cores shared along
        coincident lines (:func:`aero.vortex.trailing_cores`, over the whole element set) and
        cross-surface bound cores (:func:`aero.vortex.cross_surface_bound_core`).
    """
    ta, tb = trailing_cores(core_radius(strips)[idx], r_a, r_b) if cores is None else cores
    return induced_along(points, dirs, r_a, r_b, ta**4, tb**4, *core_arrays(strips, recv, idx))


def normalwash(strips: Strips, idx, r_a, r_b, r_col) -> np.ndarray:
    """Normalwash matrix (E,E): induced velocity along each element's strip normal at its
    collocation point per unit circulation of every element."""
    return velocity_along(strips, idx, idx, r_a, r_b, r_col, [strips.normal[idx]])[0]


def _paired_cores(strips: Strips, pairs: Pairs, idx, r_a, r_b, *points):
    """Trailing cores (E,), (E,) of the elements (:func:`aero.vortex.trailing_cores`), or None
    unless the elements, the receiving ``points`` and the cores are mirror images."""
    if not mirrored_elements(pairs, r_a, r_b, *points):
        return None
    h, hp = pairs.h, pairs.hp
    ta, tb = trailing_cores(core_radius(strips)[idx], r_a, r_b)
    rev = pairs.sign > 0  # a partner running the other way has its legs swapped
    own = np.concatenate([np.where(rev, tb[h], ta[h]), np.where(rev, ta[h], tb[h])])
    mate = np.concatenate([ta[hp], tb[hp]])
    if np.any(np.abs(own - mate) > CORE_RTOL * np.abs(mate)):
        return None
    return ta, tb


def _paired_blocks(strips: Strips, pairs: Pairs, idx, r_a, r_b, cores, points, dirs, scale=1.0):
    """Sums and differences (d, h, h) of the representative rows' own and partner columns of
    :func:`velocity_along` (see :mod:`aero.mirror`), times ``scale``, for elements checked by
    :func:`_paired_cores` (its ``cores``).  Only the rows of the representatives are computed:
    half the Biot-Savart pairs."""
    h, hp, s = pairs.h, pairs.hp, pairs.sign
    ta, tb = cores
    cols = np.concatenate([h, hp])
    r_e, e = core_arrays(strips, idx[h], idx[cols])
    pts, dh = points[h], [d[h] for d in dirs]
    ta4, tb4 = ta[cols] ** 4, tb[cols] ** 4
    return induced_along(pts, dh, r_a[cols], r_b[cols], ta4, tb4, r_e, e, s, scale)


def system(strips: Strips, idx, r_a, r_b, r_col, pairs: Pairs | None = None):
    """The factored normalwash system of the elements (:func:`normalwash`): two half-size LUs
    when ``pairs`` (of the strips) are given and the elements are mirror images
    (:class:`aero.mirror.PairedSystem`), else one LU (:class:`aero.mirror.DenseSystem`)."""
    if pairs is not None:
        ep = element_pairs(pairs, idx)
        cores = _paired_cores(strips, ep, idx, r_a, r_b, r_col)
        if cores is not None:
            a = _paired_blocks(strips, ep, idx, r_a, r_b, cores, r_col, [strips.normal[idx]])
            return PairedSystem(ep, a[0][0], a[1][0])
    return DenseSystem(normalwash(strips, idx, r_a, r_b, r_col))


def system_with_plane_velocity(strips: Strips, r_a, r_b, r_col, t1, t2, pairs: Pairs | None):
    """The main one-element-per-strip system: the factored normalwash and the operator ``B_t``
    (2N,N) of the induced velocity along ``t1``, ``t2`` at the bound midpoints (the partner
    rows of ``t1`` mirror with the pair's sign, those of ``t2`` without: :mod:`aero.mirror`)."""
    idx = np.arange(strips.n)
    cores = None
    if pairs is not None:
        cores = _paired_cores(strips, pairs, idx, r_a, r_b, r_col, strips.r_qc)
    if cores is not None:
        a = _paired_blocks(strips, pairs, idx, r_a, r_b, cores, r_col, [strips.normal])
        # B_t's halves with the 1/2 of PairedSystem.apply folded in
        b = _paired_blocks(strips, pairs, idx, r_a, r_b, cores, strips.r_qc, [t1, t2], 0.5)
        rows = [pairs.sign, np.ones(len(pairs.h))]
        return PairedSystem(pairs, a[0][0], a[1][0], b[0], b[1], rows)
    cores = trailing_cores(core_radius(strips), r_a, r_b)  # once for both matrices
    an = velocity_along(strips, idx, idx, r_a, r_b, r_col, [strips.normal], cores)[0]
    v = velocity_along(strips, idx, idx, r_a, r_b, strips.r_qc, [t1, t2], cores)
    return DenseSystem(an, v.reshape(2 * strips.n, strips.n))  # (2,N,N) -> (2N,N): no copy
