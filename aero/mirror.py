"""Mirror symmetry of the ``coupled`` model's vortex systems: a symmetric aircraft solves two
half-size systems instead of one full one (the same solution, to rounding).

Reflection in the symmetry plane (``y -> -y``, body axes of :mod:`geometry.conventions`) maps
each strip ``i`` of a symmetric aircraft onto a partner ``i'``: either running the other way
(``r_a' = M r_b``, ``sign = +1``: horizontal surfaces, ordered left -> right) or the same way
(``r_a' = M r_a``, ``sign = -1``: fins, ordered bottom -> top).  The reflected field of a
horseshoe is ``-M v(x)`` and a strip's normal is ``chord_vec x span_vec``, so with ``s`` the
pair's sign (``n' = s M n``, the plane basis ``t1' = s M t1``, ``t2' = M t2``)::

    A[i', j'] = s_i s_j A[i, j]        A[i', j] = s_i s_j A[i, j']

for the normalwash (and ``t1`` rows; ``t2`` rows carry ``s_j`` only).  With the representatives
``H`` (one strip of each pair) first and the partners' unknowns scaled by ``s``, the system is
``[[P, Q], [Q, P]]`` (``P = A[H, H]``, ``Q = A[H, H'] diag(s)``): the sum and difference of the
two halves obey ``(P + Q) sigma = r_H + s r_H'`` and ``(P - Q) delta = r_H - s r_H'``.  Only the
rows of ``H`` are computed (half the Biot-Savart pairs) and factored as two half-size LUs (a
quarter of the work); ``B_t`` likewise.  :func:`strip_pairs` finds the pairs and checks every
quantity the influence matrices depend on; an aircraft that is not symmetric to ``TOL`` gets
the full system.  The factored systems are :mod:`aero.systems`; ``tests/test_aero_mirror.py``
checks both against the full matrices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from geometry.strips import Strips

#: The reflection in the symmetry plane (x-z plane of the body axes).
MIRROR = np.array([1.0, -1.0, 1.0])
#: Largest mismatch [m, or unit vectors / relative] of a mirror pair: the half-system solves the
#: representatives' geometry on both sides, so a mismatch this small moves nothing measurable
#: (the example aircraft are mirrored to ~1e-16 m, their unit vectors to ~2e-14).
TOL = 1e-11


@dataclass(frozen=True, eq=False)
class Pairs:
    """Mirror pairs of strips or elements: representatives ``h`` (n/2,), their partners ``hp``
    and each pair's sign (+1: the partner runs the other way, -1: the same way)."""

    h: np.ndarray
    hp: np.ndarray
    sign: np.ndarray

    @property
    def n(self) -> int:
        return 2 * len(self.h)


def _close(a: np.ndarray, b: np.ndarray, tol: float = TOL) -> bool:
    return bool(np.all(np.abs(a - b) <= tol))


def _bijective(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether ``a[i] -> b[i]`` (non-negative int ids) is a well-defined one-to-one map (so that
    "same surface" and "same panel", which set the vortex cores, are mirror-invariant)."""
    to = np.full(int(max(a.max(), b.max())) + 1, -1)
    to[a] = b
    if np.any(to[a] != b):  # one id sent to two
        return False
    used = to[to >= 0]
    return len(np.unique(used)) == len(used)


def strip_pairs(strips: Strips, cla: np.ndarray, tau: np.ndarray, tol: float = TOL) -> Pairs | None:
    """The mirror pairs of ``strips``, or None unless every strip has a distinct mirror image
    with the same chord, width, lift slope, ``tau`` and control chord fraction, mirrored bound
    leg, chord vector, normal and span vector, and the surface and panel ids map one-to-one.

    Parameters
    ----------
    strips : Strips
    cla, tau : (N,) arrays
        Section lift slope [1/rad] and flap effectiveness (the collocation points and the
        chordwise elements depend on them).
    tol : float
        Largest mismatch [m; unit vectors and relative for the scalars].
    """
    n = strips.n
    if n == 0 or n % 2:
        return None
    from aero.vortex import coincident_pairs

    # the mirror image of a strip's midpoint is its partner's midpoint, whichever way it runs:
    # pairs (own midpoint, mirrored midpoint) within tol, exactly one for every strip
    close = coincident_pairs(np.concatenate([strips.r_qc, strips.r_qc * MIRROR]), tol)
    close = close[(close[:, 0] < n) & (close[:, 1] >= n)]
    if len(close) != n:
        return None
    j = np.full(n, -1)
    j[close[:, 0]] = close[:, 1] - n
    i = np.arange(n)
    if np.any(j < 0) or np.any(j == i) or np.any(j[j] != i):
        return None
    cf = np.asarray(strips.control_chord_fraction, float)
    rev = _partner_runs_back(strips.r_a, strips.r_b, j, tol)
    if rev is None:
        return None
    s = np.where(rev, 1.0, -1.0)
    ok = (
        _mirrored_vectors(
            strips.r_a, strips.r_b, strips.chord_vec, strips.normal, strips.span_vec, j, s, tol
        )  # fmt: skip
        and _close(strips.chord[j], strips.chord, tol * max(1.0, float(strips.chord.max())))
        and _close(strips.width[j], strips.width, tol)
        and _close(cla[j], cla, tol * float(np.abs(cla).max()))
        and bool(np.all(tau[j] == tau))
        and bool(np.all(cf[j] == cf))
        and _bijective(strips.surface, strips.surface[j])
        and _bijective(strips.panel, strips.panel[j])
    )
    if not ok:
        return None
    h = np.flatnonzero(i < j)
    return Pairs(h=h, hp=j[h], sign=s[h])


# The per-pair geometry checks of strip_pairs in one compiled pass each (a dozen (N,3) numpy
# expressions cost more than the rest of the pairing); reflection M = diag(1, -1, 1) written
# out, so the comparisons are the ones of |partner - M own| <= tol.
@numba.njit(cache=True, nogil=True)
def _partner_runs_back(r_a, r_b, j, tol):
    """(N,) bool: partner ``j`` runs the other way (``r_a' = M r_b``); None when a partner's
    ``r_a`` is the mirror image of neither end (or the two sides disagree)."""
    n = j.shape[0]
    rev = np.empty(n, dtype=np.bool_)
    for i in range(n):
        k = j[i]
        back = (
            abs(r_a[k, 0] - r_b[i, 0]) <= tol
            and abs(r_a[k, 1] + r_b[i, 1]) <= tol
            and abs(r_a[k, 2] - r_b[i, 2]) <= tol
        )
        same = (
            abs(r_a[k, 0] - r_a[i, 0]) <= tol
            and abs(r_a[k, 1] + r_a[i, 1]) <= tol
            and abs(r_a[k, 2] - r_a[i, 2]) <= tol
        )
        if not (back or same):
            return None
        rev[i] = back
    for i in range(n):
        if rev[j[i]] != rev[i]:
            return None
    return rev


@numba.njit(cache=True, nogil=True)
def _mirrored_vectors(r_a, r_b, cv, nv, sv, j, s, tol):
    """Partner ``j`` has the mirrored other end (``r_b' = M r_a`` or ``M r_b``), chord vector
    ``M c``, normal ``s M n`` and span vector ``-s M s_vec``, each to ``tol``."""
    for i in range(j.shape[0]):
        k = j[i]
        end = r_a if s[i] > 0 else r_b
        for c in range(3):
            m = -1.0 if c == 1 else 1.0
            if not (  # written as "<= tol" so that a NaN fails, as in numpy's comparison
                abs(r_b[k, c] - m * end[i, c]) <= tol
                and abs(cv[k, c] - m * cv[i, c]) <= tol
                and abs(nv[k, c] - s[i] * m * nv[i, c]) <= tol
                and abs(sv[k, c] + s[i] * m * sv[i, c]) <= tol
            ):
                return False
    return True


def element_pairs(pairs: Pairs, idx: np.ndarray) -> Pairs:
    """The pairs of horseshoe elements of a layout (:func:`aero.chordwise.layout`: strip
    ``idx`` (E,) of each element, a strip's elements consecutive, chordwise in the same order on
    both sides)."""
    n_strips = int(idx.max()) + 1 if len(idx) else 0
    partner = np.empty(n_strips, dtype=int)
    partner[pairs.h], partner[pairs.hp] = pairs.hp, pairs.h
    sign = np.empty(n_strips)
    sign[pairs.h] = sign[pairs.hp] = pairs.sign
    first = np.searchsorted(idx, np.arange(n_strips))
    k = np.arange(len(idx)) - first[idx]  # chordwise position on its strip
    mate = first[partner[idx]] + k
    rep = np.zeros(n_strips, dtype=bool)
    rep[pairs.h] = True
    h = np.flatnonzero(rep[idx])
    return Pairs(h=h, hp=mate[h], sign=sign[idx[h]])


def mirrored_elements(pairs: Pairs, r_a: np.ndarray, r_b: np.ndarray, *points) -> bool:
    """Whether the elements' bound legs ``r_a -> r_b`` (E,3) and the receiving ``points`` (E,3)
    each of them, of the partners are the representatives' mirror images (to :data:`TOL`)."""
    h, hp, rev = pairs.h, pairs.hp, pairs.sign[:, None] > 0
    own = [np.where(rev, r_b[h], r_a[h]), np.where(rev, r_a[h], r_b[h]), *(p[h] for p in points)]
    mate = [r_a[hp], r_b[hp], *(p[hp] for p in points)]
    return _close(
        np.concatenate(own, axis=1) * np.tile(MIRROR, len(own)), np.concatenate(mate, axis=1)
    )


def symmetric_inputs(pairs: Pairs, sec, flap_weight: np.ndarray, tol: float = TOL):
    """Which control inputs deflect the strips mirror-symmetrically (``gain[hp] = s gain[h]``:
    an elevator, a V-tail's pitch input), or None unless the boundary condition's other strip
    data are mirror-symmetric too (``alpha_L0[hp] = s alpha_L0[h]``, equal flap weights
    ``tau kappa``).  A state without sideslip, roll or yaw rate and with only these inputs is
    then mirror-symmetric, and so is its right-hand side (:meth:`PairedSystem.solve`)."""
    h, hp, s = pairs.h, pairs.hp, pairs.sign
    a0 = sec.alpha_l0
    if not (_close(a0[hp], s * a0[h], tol) and _close(flap_weight[hp], flap_weight[h], tol)):
        return None
    return np.array([_close(g[hp], s * g[h], 0.0) for g in sec.gains], dtype=bool)
