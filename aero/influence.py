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

from aero.vortex import core_arrays, core_radius, induced_along, trailing_cores
from geometry.strips import Strips


def relabel(*ids: np.ndarray) -> np.ndarray:
    """Ids renumbered by first appearance over the concatenation: only which ids are equal
    matters (same surface / same panel), not their global numbers (for cache keys)."""
    allids = np.concatenate(ids)
    _, first, inv = np.unique(allids, return_index=True, return_inverse=True)
    return np.argsort(np.argsort(first))[inv]


def velocity_along(strips: Strips, recv, idx, r_a, r_b, points, dirs) -> list[np.ndarray]:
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

    Returns
    -------
    list of (P, E) arrays
        Velocity per unit circulation [1/m] along each direction; trailing cores shared along
        coincident lines (:func:`aero.vortex.trailing_cores`, over the whole element set) and
        cross-surface bound cores (:func:`aero.vortex.cross_surface_bound_core`).
    """
    ta, tb = trailing_cores(core_radius(strips)[idx], r_a, r_b)
    return induced_along(points, dirs, r_a, r_b, ta**4, tb**4, *core_arrays(strips, recv, idx))


def normalwash(strips: Strips, idx, r_a, r_b, r_col) -> np.ndarray:
    """Normalwash matrix (E,E): induced velocity along each element's strip normal at its
    collocation point per unit circulation of every element."""
    return velocity_along(strips, idx, idx, r_a, r_b, r_col, [strips.normal[idx]])[0]
