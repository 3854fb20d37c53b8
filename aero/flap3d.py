"""The 3D flap-effectiveness factor ``kappa`` of the ``coupled`` model.

With one collocation point per strip the flap acts as the angle ``tau delta`` at one point, so
the 3D flap lift is exactly ``tau`` times the 3D angle-of-attack lift.  Lifting-surface theory
says a flap is relatively *more* effective on low-aspect-ratio surfaces (its loading sits aft;
cf. DATCOM's 3D/2D flap-effectiveness ratio), which is why one-point strips are 7-13 % low on
tail control derivatives against AVL.  So, per group of touching lifting surfaces that carries a
flapped control (:func:`aero.grouping.surface_groups`: the wing; a twin tail's horizontal with
its fin; a V-tail with both panels), **on that group alone** and on a coarser spanwise lattice
(:func:`aero.coarsen.coarsen`), the system is also solved with every control strip split into
chordwise elements (:mod:`aero.chordwise`).  ``kappa`` of a flapped panel is the ratio of the
circulation a unit deflection puts on it in that resolved solve to the group's one-point value,
and multiplies ``tau`` in the full one-point model.  Being a function of the group's strips
alone, it is cached under a hash of them (:func:`surface_key`): an edit elsewhere reuses it, and
the numbers never depend on what was analysed before.  A fin solved without its tailplane would
not be right (Cn_delta_r +13 %).  Only the flap term is corrected: resolving the control strips
in the main solve puts element bound legs next to the plain neighbours' collocation points at
panel joints and disturbs the wing loading there.
"""

from __future__ import annotations

import numpy as np

from aero.chordwise import Sections, layout
from aero.coarsen import coarsen
from aero.forces import SectionArrays
from aero.grouping import subset, surface_groups
from aero.influence import relabel, system
from aero.mirror import Pairs, strip_pairs
from aero.vortex import model_constants
from geometry.cache import LockedCache, digest
from geometry.strips import Strips

_KAPPA = LockedCache(64, name="surface kappa")

#: Spanwise resolution of the kappa solve (:func:`aero.coarsen.coarsen`): each run of like
#: strips is merged to ``max(KAPPA_STRIPS_PER_PANEL, DENSITY_FRACTION * its density)`` strips
#: per metre (at least ``MIN_RUN``, never more than it has); ``None`` solves on the full strips.
#: At the default resolution the wing (96/m) is solved at 48/m and the tails (288/m) at 96/m:
#: control derivatives within 0.35 % of the full-resolution kappa, well inside the 2 %
#: resolution budget (docs/aero.md).
KAPPA_STRIPS_PER_PANEL: float | None = 48.0


def key_arrays(strips: Strips, sec: SectionArrays) -> list[np.ndarray]:
    """What a solved system of ``strips`` depends on, for its cache key: the strips' geometry,
    control chord fractions and control gains, which strips share a panel / surface / module
    (cores, flap groups) (:func:`strip_key_arrays`), the section lift slopes and ``tau``."""
    return [*strip_key_arrays(strips), sec.cla, sec.tau]


def strip_key_arrays(strips: Strips) -> list[np.ndarray]:
    """The strips' part of :func:`key_arrays`."""
    gains = [strips.control_gain[k] for k in sorted(strips.control_gain)]
    return [
        strips.r_a,
        strips.r_b,
        strips.chord,
        strips.chord_vec,
        strips.normal,
        strips.span_vec,
        strips.width,
        strips.control_chord_fraction,
        *gains,
        relabel(strips.panel),
        relabel(strips.surface),
        relabel(strips.module),
    ]


def surface_key(strips: Strips, sec, n_main: int, n_flap: int) -> bytes:
    """Hash of everything one surface's ``kappa`` depends on: :func:`key_arrays` of its
    strips, the element counts and the model constants."""
    return digest(*key_arrays(strips, sec), np.array([n_main, n_flap])) + model_constants()


def surface_kappa(
    fine: Strips, fsec, n_main: int, n_flap: int, per_panel: int | None = None
) -> np.ndarray:
    """``kappa`` (n,) of one surface group's strips ``fine``, solved on that group alone, on
    the coarse lattice :func:`aero.coarsen.coarsen` (``per_panel`` strips per metre; ``None``:
    as given)."""
    kappa = np.ones(fine.n)
    fcf = np.asarray(fine.control_chord_fraction, dtype=float)
    fflapped = (fcf > 0.0) & (fcf < 1.0)
    sub, sec = (fine, fsec) if per_panel is None else coarsen(fine, fsec, per_panel)
    cf = np.asarray(sub.control_chord_fraction, dtype=float)
    flapped = (cf > 0.0) & (cf < 1.0)
    panels = np.unique(sub.panel[flapped])
    sums = []
    pairs = strip_pairs(sub, sec.cla, sec.tau)  # a symmetric group: two half systems each
    for lay in (layout(sub, sec, 1, 0), layout(sub, sec, n_main, n_flap)):
        idx, fw = lay[0], lay[4]
        rhs = np.zeros((len(idx), len(panels)))
        for j, p in enumerate(panels):
            on = sub.panel[idx] == p
            rhs[on, j] = -fw[on]  # unit free stream: the RHS scale cancels in the ratio
        gam = system(sub, *lay[:4], pairs=pairs).solve(rhs)
        g_strip = np.zeros((sub.n, len(panels)))
        np.add.at(g_strip, idx, gam)
        gw = g_strip * sub.width[:, None]
        sums.append(np.array([gw[sub.panel == p, j].sum() for j, p in enumerate(panels)]))
    for j, p in enumerate(panels):
        kappa[(fine.panel == p) & fflapped] = sums[1][j] / sums[0][j]
    return kappa


def flap_factors(
    strips: Strips, sec: SectionArrays, n_main: int, n_flap: int, pairs: Pairs | None = None
) -> np.ndarray:
    """3D flap-effectiveness factor ``kappa`` per strip (1 where no flap).

    Per lifting surface that carries a flapped control (``0 < cf < 1``; a tail's horizontal, a
    fin, a V-tail with both panels, the wing), on that surface **alone**: for each flapped
    panel, the ratio of the circulation a unit flap deflection produces on it with
    chordwise-resolved control strips (``n_main + n_flap`` elements, see module docstring) to
    what the surface's one-point strips give with the 2D ``tau``.  Each surface's result is
    cached under :func:`surface_key`, so an edit elsewhere reuses it, and cached or not the
    numbers are the same (a pure function of the surface).

    With the aircraft's mirror ``pairs`` (:func:`aero.mirror.strip_pairs`), a group whose
    strips are the mirror images of a group done before (a twin-boom aircraft's right tail) takes
    its partners' ``kappa`` (equal to rounding: mirrored lattices); it is then always the
    partner's, never its own cached value, so the numbers still do not depend on what was
    analysed before."""
    kappa = np.ones(strips.n)
    cf = np.asarray(strips.control_chord_fraction, dtype=float)
    flapped = (cf > 0.0) & (cf < 1.0)
    if n_main + n_flap <= 1 or not np.any(flapped):
        return kappa
    partner = None
    if pairs is not None:
        partner = np.empty(strips.n, dtype=int)
        partner[pairs.h], partner[pairs.hp] = pairs.hp, pairs.h
    done = np.zeros(strips.n, dtype=bool)
    for group in surface_groups(strips):
        m = np.isin(strips.surface, group)
        if not np.any(flapped[m]):
            continue
        if partner is not None and np.all(done[partner[m]]):
            kappa[m] = kappa[partner[m]]  # the mirror image of a group already solved
            continue
        done |= m
        sub = subset(strips, m)
        ssec = Sections(cla=sec.cla[m], tau=sec.tau[m])
        per_panel = KAPPA_STRIPS_PER_PANEL
        key = surface_key(sub, ssec, n_main, n_flap) + repr(per_panel).encode()
        k = _KAPPA.get(key)
        if k is None:
            k = surface_kappa(sub, ssec, n_main, n_flap, per_panel)
            k.setflags(write=False)
            k = _KAPPA.put(key, k)
        kappa[m] = k
    return kappa
