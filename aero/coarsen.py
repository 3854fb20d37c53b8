"""A coarser spanwise lattice of the same surfaces (the 3D flap factor is solved on it,
:mod:`aero.flap3d`): runs of like strips merged, junction edges and control ends kept."""

from __future__ import annotations

import math
from dataclasses import fields, replace

import numpy as np

from aero.chordwise import Sections
from geometry.junctions import junction_edges
from geometry.strips import Strips

#: Fewest strips a run of like strips is merged to.
MIN_RUN = 4
#: A run keeps at least this fraction of its own strip density.
DENSITY_FRACTION = 1.0 / 3.0


def coarsen(strips: Strips, sec, per_panel: float) -> tuple[Strips, Sections]:
    """A coarser spanwise lattice of the same surfaces: consecutive strips of each panel merged
    to ``max(per_panel, DENSITY_FRACTION * its density)`` strips per metre (at least
    ``MIN_RUN``, never more than it has; never
    across a change of panel, module, control chord fraction, control gains, section data or a
    junction edge), each merged strip spanning exactly its fine strips (``r_a`` of the first,
    ``r_b`` of the last; chord and chord vector width-weighted means).  A pure function of
    the strips (deterministic); mirrored panels get mirrored lattices."""
    n = strips.n
    if n < 2:
        return strips, Sections(cla=sec.cla, tau=sec.tau)
    brk = strips.panel[1:] != strips.panel[:-1]
    for a in (
        strips.module,
        strips.control_chord_fraction,
        sec.cla,
        sec.tau,
        *strips.control_gain.values(),
    ):
        brk |= a[1:] != a[:-1]
    if np.any(strips.surface != strips.surface[0]):
        # a junction edge is where *another* surface's panel ends: none on a single surface
        # (a wing, a V-tail), whose junction test (~0.4 ms) is skipped
        brk |= junction_edges(strips)
    starts = np.concatenate([[0], np.flatnonzero(brk) + 1])
    stops = np.concatenate([starts[1:], [n]])
    first_l: list[int] = []  # first and last fine strip of each merged one
    last_l: list[int] = []
    # plain ints: a handful of runs, each a few numbers (numpy's per-call cost dominated here)
    for a, b in zip(starts.tolist(), stops.tolist(), strict=True):
        length = strips.width[a:b].sum()
        dens = max(per_panel, DENSITY_FRACTION * (b - a) / length)
        m = int(min(b - a, max(MIN_RUN, math.ceil(dens * length - 1e-9))))
        # palindromic group sizes: a mirrored panel (strips in the other order) gets the mirror
        # image of the lattice, so symmetric aircraft keep symmetric kappa
        lo = [math.floor(k * (b - a) / m + 0.5) for k in range(m // 2 + 1)]
        edges = sorted(set(lo) | {(b - a) - x for x in lo})
        for e0, e1 in zip(edges[:-1], edges[1:], strict=True):
            first_l.append(a + e0)
            last_l.append(a + e1 - 1)
    if len(first_l) == n:
        return strips, Sections(cla=sec.cla, tau=sec.tau)
    first = np.array(first_l)
    lastg = np.array(last_l)
    w = strips.width
    wsum = np.add.reduceat(w, first)

    def wmean(x):
        return np.add.reduceat(x * (w if x.ndim == 1 else w[:, None]), first) / (
            wsum if x.ndim == 1 else wsum[:, None]
        )

    r_a, r_b = strips.r_a[first], strips.r_b[lastg]
    width = np.linalg.norm(r_b - r_a, axis=1)
    span_vec = (r_b - r_a) / width[:, None]
    chord = wmean(strips.chord)
    cv = wmean(strips.chord_vec)
    cv -= np.einsum("nk,nk->n", cv, span_vec)[:, None] * span_vec
    cv /= np.linalg.norm(cv, axis=1, keepdims=True)
    normal = np.cross(cv, span_vec)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    r_qc = 0.5 * (r_a + r_b)
    per = {
        f.name: getattr(strips, f.name)[first]
        for f in fields(strips)
        if isinstance(getattr(strips, f.name), np.ndarray)
    }
    per.update(
        r_a=r_a,
        r_b=r_b,
        r_qc=r_qc,
        r_le=r_qc - 0.25 * chord[:, None] * cv,
        chord=chord,
        width=width,
        chord_vec=cv,
        span_vec=span_vec,
        normal=normal,
    )
    per["control_gain"] = {k: v[first] for k, v in strips.control_gain.items()}
    return replace(strips, **per), Sections(cla=sec.cla[first], tau=sec.tau[first])
