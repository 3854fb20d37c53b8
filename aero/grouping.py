"""Groups of lifting surfaces that touch, and strip subsets (the 3D flap factor is solved per
group, :mod:`aero.flap3d`)."""

from __future__ import annotations

from dataclasses import fields, replace

import numpy as np

from geometry.junctions import touching_surfaces
from geometry.strips import Strips


def subset(strips: Strips, m: np.ndarray) -> Strips:
    """The strips selected by ``m`` (one surface) as a :class:`Strips` of their own."""
    per = {
        f.name: getattr(strips, f.name)[m]
        for f in fields(strips)
        if isinstance(getattr(strips, f.name), np.ndarray)
    }
    per["control_gain"] = {k: v[m] for k, v in strips.control_gain.items()}
    return replace(strips, **per)


def surface_groups(strips: Strips) -> list[np.ndarray]:
    """Surfaces that touch, as groups of surface indices: two surfaces share a group when a
    module carries both (a twin tail's horizontal and fin) or a panel of one ends on a strip of
    the other (:func:`geometry.junctions.touching_surfaces`: a fin standing on a tailplane, a
    winglet)."""
    ns = len(strips.surface_names)
    parent = list(range(ns))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    def union(i, j):
        parent[find(int(i))] = find(int(j))

    for mod in np.unique(strips.module):
        ss = np.unique(strips.surface[strips.module == mod])
        for t in ss[1:]:
            union(ss[0], t)
    for s_end, s_strip in touching_surfaces(strips):
        union(s_end, s_strip)
    roots = np.array([find(i) for i in range(ns)])
    return [np.flatnonzero(roots == r) for r in np.unique(roots)]
