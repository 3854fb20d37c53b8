"""Junctions: where one lifting surface's panel ends on another surface (a fin standing on its
tailplane, a V-tail's root, a winglet).  The test is written once, here; :mod:`geometry.strips`
puts a strip edge at every junction, and ``aero`` groups touching surfaces and keeps junction
edges when it coarsens a lattice.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from geometry.strips import Strips

#: A point lies on a surface when it is within this fraction of the local chord of its plane...
IN_PLANE = 0.02
#: ...and over its chord, from ``-CHORD_MARGIN`` to ``1 + CHORD_MARGIN`` chords behind the
#: leading edge.
CHORD_MARGIN = 0.01


def over_chord(
    rel: np.ndarray, chord_vec: np.ndarray, normal: np.ndarray, chord: np.ndarray | float
) -> np.ndarray:
    """Whether points lie in a surface's plane and over its chord (the junction test).

    Parameters
    ----------
    rel : (..., 3) array
        Points relative to a leading-edge point of the surface [m].
    chord_vec, normal : (..., 3) arrays
        The surface's unit chord vector (LE -> TE) and unit normal there (broadcast with
        ``rel``).
    chord : (...) array or float
        Local chord [m].

    Returns
    -------
    (...) bool array
        ``|rel . normal| < IN_PLANE c`` and ``-CHORD_MARGIN c < rel . chord_vec <
        (1 + CHORD_MARGIN) c``.  The extent along the span is the caller's (a panel, a strip,
        a strip edge).
    """
    dn = np.abs(np.sum(rel * normal, axis=-1))
    dc = np.sum(rel * chord_vec, axis=-1)
    c = np.asarray(chord, dtype=float)
    return (dn < IN_PLANE * c) & (dc > -CHORD_MARGIN * c) & (dc < (1.0 + CHORD_MARGIN) * c)


def panel_ends(strips: Strips) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Leading-edge points of both ends of every panel of ``strips``.

    Returns
    -------
    ends : (2P, 3) array
        Leading edge at the first and at the last strip edge of each panel [m].
    end_surf : (2P,) int array
        The surface of each end.
    half : (N, 3) array
        Each strip's half-width vector along its span [m].
    """
    _, first = np.unique(strips.panel, return_index=True)
    _, last = np.unique(strips.panel[::-1], return_index=True)
    last = strips.n - 1 - last
    half = 0.5 * strips.width[:, None] * strips.span_vec
    ends = np.concatenate([strips.r_le[first] - half[first], strips.r_le[last] + half[last]])
    end_surf = np.concatenate([strips.surface[first], strips.surface[last]])
    return ends, end_surf, half


def junction_edges(strips: Strips) -> np.ndarray:
    """(N-1,) bool: the edge between strips ``i`` and ``i + 1`` is a junction -- another
    surface's panel ends there (:func:`over_chord` of the strip, within 1 % of its chord of the
    edge along the span)."""
    ends, end_surf, half = panel_ends(strips)
    e = strips.r_le[:-1] + half[:-1]  # leading edge at the edge between i and i+1
    cv, nv, c = strips.chord_vec[:-1], strips.normal[:-1], strips.chord[:-1]
    out = np.zeros(max(strips.n - 1, 0), dtype=bool)
    for p, sp in zip(ends, end_surf, strict=True):
        rel = p - e
        ds = np.abs(np.einsum("nk,nk->n", rel, strips.span_vec[:-1]))
        out |= (strips.surface[:-1] != sp) & over_chord(rel, cv, nv, c) & (ds < 0.01 * c)
    return out


def touching_surfaces(strips: Strips) -> list[tuple[int, int]]:
    """Pairs (surface of a panel end, surface of a strip) where a panel of one surface ends on
    a strip of another (:func:`over_chord`, within the strip's span): a fin on its tailplane,
    a V-tail's root, a winglet."""
    ends, end_surf, _ = panel_ends(strips)
    rel = ends[:, None, :] - strips.r_le[None, :, :]  # (ends, N, 3)
    t = np.einsum("enk,nk->en", rel, strips.span_vec) / strips.width + 0.5
    hit = (end_surf[:, None] != strips.surface[None, :]) & (t > -1e-6) & (t < 1 + 1e-6)
    hit &= over_chord(rel, strips.chord_vec[None], strips.normal[None], strips.chord[None, :])
    e, i = np.nonzero(hit)
    return list(zip(end_surf[e].tolist(), strips.surface[i].tolist(), strict=True))
