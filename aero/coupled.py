"""The ``coupled`` 3D model: strips coupled through a horseshoe vortex each (Weissinger-type
numerical lifting line), solved together with the 2D section data.

Vortex system
    One horseshoe per strip: bound leg on the quarter-chord segment ``r_a -> r_b``, trailing legs
    from ``r_a`` and ``r_b`` to infinity along ``conventions.AFT``.  Every segment has a Vatistas
    (n = 2) core, ``v = Gamma/(4 pi) * h / sqrt(h^4 + rc^4) * (cos t1 - cos t2)`` with
    ``rc = CORE_FRACTION * strip width`` (0.1): at a neighbouring strip's collocation point
    (h = w/2) it changes the velocity by < 0.1 %, while wing trailing legs passing through tail
    collocation points on booms stay finite.  Junctions (a fin standing on its tailplane, a
    V-tail's root) need two more rules for the model to converge as 1/N: trailing legs on one line
    share one core (:func:`trailing_cores`), and the bound leg of another surface or of a panel at
    an angle has a chord-scale core (:func:`cross_surface_bound_core`).

Collocation and boundary condition
    The collocation point lies on the chord line ``d = c cl_alpha / (4 pi)`` behind the bound leg
    (the 3/4 chord for 2 pi: an isolated 2D section then reproduces ``cl_alpha`` exactly)::

        sum_j (A_ij . n_i) Gamma_j =
            -[V_rel,i . n_i + |V_perp,i| (-alpha_L0,i + kappa_i tau_i eta delta_f,i)]

    ``A`` includes the section's own bound leg, so ``Gamma_i = 1/2 |V| c cl`` emerges.  ``A`` is
    LU-factored once per geometry and kept with ``B_t`` (2N x N: the induced velocity at the bound
    midpoints along each strip's plane basis ``t1 = n``, ``t2 = s x n``), cached per strip
    geometry (:func:`cached_elements`): trim iterations and all perturbations are one LU solve and
    one ``B_t`` product with B right-hand sides.  ``A`` and ``B_t`` are assembled from (receiving
    module x inducing module) blocks, each cached under a hash of its own content
    (:func:`_velocity_along`): an edit of one module recomputes only its rows and columns.

Forces
    Kutta-Joukowski on each bound leg with the *total* velocity at its midpoint (free stream and
    rotation plus the induced velocity of every horseshoe): ``F = rho Gamma V_tot x (r_b - r_a)``
    -- lift, induced drag, sidewash on fins and the tail's downwash.  Plus profile drag and the
    section moment of :mod:`aero.forces` (``cm0``, flap ``cm_delta`` and thin-airfoil theory's
    pitch-rate moment).

3D flap effectiveness (``kappa``, :func:`flap_factors`)
    With one collocation point the flap acts as the angle ``tau delta`` at one point, so the 3D
    flap lift is exactly ``tau`` times the 3D angle-of-attack lift.  Lifting-surface theory says
    a flap is relatively *more* effective on low-aspect-ratio surfaces (its loading sits aft;
    cf. DATCOM's 3D/2D flap-effectiveness ratio), which is why one-point strips were 7-13 % low
    on tail control derivatives against AVL.  So, per group of touching lifting surfaces that
    carries a flapped control (:func:`surface_groups`: the wing; a twin tail's horizontal with its
    fin; a V-tail with both panels), **on that group alone**, the system is also solved with
    every control strip split into ``n_main`` elements ahead of the hinge and ``n_flap`` behind it
    (each with its bound leg at its own quarter chord and its collocation point
    ``s * (element chord)/2`` behind it; the flap sets the normal velocity of the elements behind
    the hinge; ``s`` and a flap scale are calibrated on the isolated 2D section so that it gives
    exactly ``cl_alpha`` and ``cl_alpha tau``).  ``kappa`` of a flapped panel is the ratio of the
    circulation a unit deflection puts on it in that resolved solve to the group's one-point
    value, and multiplies ``tau`` in the full one-point model.  Being a function of the group's
    strips alone, it is cached under a hash of them (:func:`surface_key`): an edit elsewhere reuses
    it, and the numbers never depend on what was analysed before.  (Against the earlier
    whole-aircraft definition: control derivatives move by <= 0.03 %; a fin solved without its
    tailplane would not be right: Cn_delta_r +13 %.)  Only the flap term is corrected: resolving
    the control strips in the main solve put element bound legs next to the plain neighbours'
    collocation points at panel joints and disturbed the wing loading there.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.linalg import lu_factor, lu_solve
from scipy.optimize import brentq

from aero.blas import use_blas_threads
from aero.forces import (
    Loads,
    SectionArrays,
    cross,
    effective_flap,
    flap_deflection,
)
from geometry.cache import LockedCache, digest, nbytes
from geometry.conventions import AFT
from geometry.strips import Strips

#: Vortex core radius as a fraction of the strip width.
CORE_FRACTION = 0.1
#: Core radius of another surface's bound leg, as a fraction of the geometric mean chord of the
#: inducing and receiving strips (the lumped stand-in for bound vorticity spread over the chord,
#: see :func:`cross_surface_bound_core`).
BOUND_CORE_CHORD = 0.21


def core_radius(strips: Strips) -> np.ndarray:
    """Vortex core radius of each strip's horseshoe [m] (bound leg, own surface)."""
    return CORE_FRACTION * strips.width


def trailing_cores(rc: np.ndarray, r_a: np.ndarray, r_b: np.ndarray, tol: float = 1e-7):
    """Core radii (E,), (E,) of the trailing legs leaving ``r_a`` and ``r_b`` of horseshoes with
    own cores ``rc`` (E,): the smallest core of all legs that lie on the same line.

    Coincident legs -- neighbours on a panel, the strips on either side of a junction and the fin
    root leg lying on the tailplane edge below it -- then add up to one leg carrying the net
    circulation with one core.  With each leg keeping its own strip's core they did not cancel
    for equal circulation wherever the widths differ (a strip split at a junction, a fin root on a
    tailplane edge): a spurious concentrated vortex that dented the loading around the junction
    and did not shrink with refinement (isolated tailplane, one strip split: CL_alpha -0.5 % at
    every strip count)."""
    from scipy.spatial import cKDTree

    u = np.asarray(AFT, float)
    pts = np.concatenate([r_a, r_b])
    pts = pts - (pts @ u)[:, None] * u[None, :]  # the line, not the starting point
    rc = np.concatenate([rc, rc])
    pairs = cKDTree(pts).query_pairs(tol, output_type="ndarray")
    if len(pairs):
        for _ in range(3):  # chains of near-coincident points
            m = np.minimum(rc[pairs[:, 0]], rc[pairs[:, 1]])
            np.minimum.at(rc, pairs[:, 0], m)
            np.minimum.at(rc, pairs[:, 1], m)
    return rc[: len(r_a)], rc[len(r_a) :]


def cross_surface_bound_core(strips: Strips, recv: np.ndarray, ind: np.ndarray) -> np.ndarray:
    """Bound-leg core radii (P,E) for receiving strips ``recv`` (P,) and inducing ``ind`` (E,):
    ``CORE_FRACTION * width`` on the own panel and its in-line neighbours, at least
    ``BOUND_CORE_CHORD * sqrt(c_r c_i)`` from another surface or from a panel at an angle
    (more than 8 deg between the span vectors).

    At a junction the tailplane's bound leg passes right under the fin's root strips (and the
    fin's under the tailplane's): a line vortex induces ``Gamma/(2 pi h)`` along the stream at
    height ``h``, and summed over the fin's strips in the Kutta-Joukowski force that grows as
    ``log(span/width)``: CY_beta, Cn_beta, Cn_r and Cn_delta_r of twin-boom layouts drifted by
    -3 % per doubling of the strip count, without limit (and the V-tail's Cm_q, Cm_delta_e
    converged slower than 1/N through the same corner at its root).  The real bound vorticity is
    spread over the chord and induces at most half its sheet strength there.  For two flat-plate
    loadings ``p(x)`` on the same chord, ``int_0^H u dh`` equals that of a Vatistas (n = 2) core of
    ``rc = exp(I + ln 2 / 2) c = 0.214 c`` with ``I = int int p(x) p(x') ln|x - x'| dx dx' / c``
    (= -1.886): that is ``BOUND_CORE_CHORD``."""
    rc = np.broadcast_to(core_radius(strips)[ind][None, :], (len(recv), len(ind))).copy()
    other = strips.surface[recv][:, None] != strips.surface[ind][None, :]
    # panels of one surface meeting at an angle (a V-tail's root) form the same kind of corner
    parallel = np.abs(strips.span_vec[recv] @ strips.span_vec[ind].T) > 0.99
    other |= (strips.panel[recv][:, None] != strips.panel[ind][None, :]) & ~parallel
    cc = BOUND_CORE_CHORD * np.sqrt(strips.chord[recv][:, None] * strips.chord[ind][None, :])
    return np.where(other, np.maximum(rc, cc), rc)


#: Chordwise elements ahead of / behind the hinge on control-surface strips (0 < cf < 1).
N_MAIN = 2
N_FLAP = 2

_FOUR_PI = 4.0 * np.pi


# --------------------------------------------------------------------------------------------
# Biot-Savart with a core
# --------------------------------------------------------------------------------------------


def _components(p: np.ndarray, a: np.ndarray):
    return [p[:, None, k] - a[None, :, k] for k in range(3)]


def horseshoe_velocity(
    p: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    rc: np.ndarray,
    chunk: int = 128,
    rc_trail: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Velocity (P,E,3) [m/s per unit Gamma] at points p (P,3) of horseshoes (E) that come from
    infinity along ``AFT`` to ``a``, run ``a -> b`` and leave from ``b`` to infinity; Vatistas
    (n = 2) core of radius ``rc`` (E,) or per point and horseshoe (P,E) on the bound leg and on
    the trailing legs, or ``rc_trail = (rc_a, rc_b)`` (E,) on the legs from ``a`` and ``b``.  A
    point on a leg's line (h = 0, zero core) gets nothing from it.  (The general reference; the
    model builds its matrices with :func:`_induced`, which projects on given directions.)"""
    ux, uy, uz = (float(v) for v in AFT)
    r0 = b - a
    l02 = np.einsum("ek,ek->e", r0, r0)
    rc = np.asarray(rc, float)
    rc4 = rc**4
    if rc_trail is None:
        if rc.ndim == 2:
            raise ValueError("per-point cores need rc_trail")
        rc_trail = (rc, rc)
    rt4 = (np.asarray(rc_trail[1], float) ** 4, np.asarray(rc_trail[0], float) ** 4)
    tiny = 1e-30
    out = np.empty((p.shape[0], a.shape[0], 3))
    for s in range(0, p.shape[0], chunk):
        q = p[s : s + chunk]
        rb4 = rc4[s : s + chunk] if rc4.ndim == 2 else rc4
        x1, y1, z1 = _components(q, a)
        x2, y2, z2 = _components(q, b)
        n1 = np.sqrt(x1 * x1 + y1 * y1 + z1 * z1) + 1e-15
        n2 = np.sqrt(x2 * x2 + y2 * y2 + z2 * z2) + 1e-15
        cx, cy, cz = y1 * z2 - z1 * y2, z1 * x2 - x1 * z2, x1 * y2 - y1 * x2
        h2 = (cx * cx + cy * cy + cz * cz) / l02
        dot = (r0[:, 0] * x1 + r0[:, 1] * y1 + r0[:, 2] * z1) / n1 - (
            r0[:, 0] * x2 + r0[:, 1] * y2 + r0[:, 2] * z2
        ) / n2
        den = np.sqrt(h2 * h2 + rb4)
        k = np.where(den > tiny, dot / (l02 * np.maximum(den, tiny) * _FOUR_PI), 0.0)
        vx, vy, vz = cx * k, cy * k, cz * k
        for (x, y, z, n), sign, r4 in (((x2, y2, z2, n2), 1.0, rt4[0]),
                                        ((x1, y1, z1, n1), -1.0, rt4[1])):  # fmt: skip
            cx, cy, cz = uy * z - uz * y, uz * x - ux * z, ux * y - uy * x
            h2 = cx * cx + cy * cy + cz * cz
            den = np.sqrt(h2 * h2 + r4)
            k = np.where(den > tiny, sign * (1.0 + (ux * x + uy * y + uz * z) / n)
                         / (np.maximum(den, tiny) * _FOUR_PI), 0.0)  # fmt: skip
            vx += cx * k
            vy += cy * k
            vz += cz * k
        out[s : s + chunk, :, 0] = vx
        out[s : s + chunk, :, 1] = vy
        out[s : s + chunk, :, 2] = vz
    return out


#: Entries (points x elements) per block of :func:`_induced`: the temporaries stay in cache.
_BLOCK = 24_000


def _induced(p, dirs, a, b, rb4_of, rt4a, rt4b) -> list[np.ndarray]:
    """Components (P,E) of the induced velocity along ``dirs`` (list of (P,3)) at points ``p``
    (P,3) of the horseshoes ``a -> b`` (E): the same Vatistas-core Biot-Savart sum as
    :func:`horseshoe_velocity`, with the trailing legs written out for ``AFT = -x`` (the zero
    components of the cross products dropped), fused in place block by block and projected
    on the directions without the (P,E,3) array.  ``rb4_of(s, e)`` the bound-leg core^4 of
    points ``s`` (slice), ``rt4a``/``rt4b`` (E,) the trailing-leg cores^4."""
    if tuple(float(v) for v in AFT) != (-1.0, 0.0, 0.0):  # pragma: no cover - convention
        rc = np.sqrt(np.sqrt(rb4_of(slice(0, len(p)))))
        v = horseshoe_velocity(p, a, b, rc, rc_trail=(rt4a**0.25, rt4b**0.25))
        return [np.einsum("pek,pk->pe", v, d) for d in dirs]
    r0 = b - a
    l02 = np.einsum("ek,ek->e", r0, r0)
    l02pi = l02 * _FOUR_PI
    r0x, r0y, r0z = r0[:, 0], r0[:, 1], r0[:, 2]
    ax, ay, az = a[:, 0], a[:, 1], a[:, 2]
    bx, by, bz = b[:, 0], b[:, 1], b[:, 2]
    outs = [np.empty((p.shape[0], a.shape[0])) for _ in dirs]
    chunk = max(1, _BLOCK // max(1, a.shape[0]))
    for s0 in range(0, p.shape[0], chunk):
        s = slice(s0, s0 + chunk)
        q = p[s]
        x1 = q[:, 0, None] - ax
        y1 = q[:, 1, None] - ay
        z1 = q[:, 2, None] - az
        x2 = q[:, 0, None] - bx
        y2 = q[:, 1, None] - by
        z2 = q[:, 2, None] - bz
        n1 = np.sqrt(x1 * x1 + y1 * y1 + z1 * z1)
        n1 += 1e-15
        n2 = np.sqrt(x2 * x2 + y2 * y2 + z2 * z2)
        n2 += 1e-15
        # bound leg a -> b
        cx = y1 * z2
        cx -= z1 * y2
        cy = z1 * x2
        cy -= x1 * z2
        cz = x1 * y2
        cz -= y1 * x2
        h2 = cx * cx
        h2 += cy * cy
        h2 += cz * cz
        h2 /= l02
        dot = r0x * x1
        dot += r0y * y1
        dot += r0z * z1
        dot /= n1
        t = r0x * x2
        t += r0y * y2
        t += r0z * z2
        t /= n2
        dot -= t
        h2 *= h2
        h2 += rb4_of(s)
        den = np.sqrt(h2, out=h2)
        den *= l02pi
        k = np.divide(dot, den, out=dot)
        cx *= k
        cy *= k
        cz *= k
        vx, vy, vz = cx, cy, cz
        # trailing legs along -x: u x r = (0, z, -y), |u x r|^2 = z^2 + y^2, u . r = -x
        for x, y, z, n, r4, sign in ((x2, y2, z2, n2, rt4b, 1.0), (x1, y1, z1, n1, rt4a, -1.0)):
            h2 = z * z
            h2 += y * y
            h2 *= h2
            h2 += r4
            den = np.sqrt(h2, out=h2)
            den *= _FOUR_PI
            k = np.divide(x, n, out=n)
            np.subtract(1.0, k, out=k)
            if sign < 0:
                np.negative(k, out=k)
            k /= den
            vy += z * k
            k *= y
            vz -= k
        for out, d in zip(outs, dirs, strict=True):
            dq = d[s]
            o = vx * dq[:, 0, None]
            o += vy * dq[:, 1, None]
            o += vz * dq[:, 2, None]
            out[s] = o
    return outs


# --------------------------------------------------------------------------------------------
# Elements and the 2D calibration of chordwise-resolved strips
# --------------------------------------------------------------------------------------------


def _element_fractions(cf: float, n_main: int, n_flap: int) -> np.ndarray:
    """Chord-fraction boundaries (n+1,) of the elements of a control strip, hinge at 1 - cf."""
    h = 1.0 - cf
    return np.concatenate([np.linspace(0.0, h, n_main + 1), np.linspace(h, 1.0, n_flap + 1)[1:]])


def _solve_2d(edges: np.ndarray, s: float, rhs: np.ndarray) -> float:
    """2D discrete-vortex section (unit chord, unit speed): total Gamma for normal-velocity
    boundary values ``rhs`` (the local angle at each element)."""
    dx = np.diff(edges)
    xv = edges[:-1] + 0.25 * dx
    xc = xv + 0.5 * s * dx
    a = -1.0 / (2.0 * np.pi * (xc[:, None] - xv[None, :]))
    return float(np.linalg.solve(a, -rhs).sum())


@lru_cache(maxsize=256)
def calibrate(cf: float, cla: float, tau: float, n_main: int, n_flap: int) -> tuple[float, float]:
    """(s, k): collocation scale and flap scale making the isolated chordwise-resolved section
    give ``cl = cla (alpha + tau delta)`` (``cl = 2 Gamma / (V c)``)."""
    edges = _element_fractions(cf, n_main, n_flap)
    n = len(edges) - 1
    ones = np.ones(n)

    def lift_slope(s):
        return 2.0 * _solve_2d(edges, s, ones) - cla

    s = brentq(lift_slope, 0.2, 1.45, xtol=1e-13)
    flap = np.zeros(n)
    flap[n_main:] = 1.0
    cl_flap = 2.0 * _solve_2d(edges, s, flap)
    return s, cla * tau / cl_flap


def _layout(strips: Strips, sec: SectionArrays, n_main: int, n_flap: int):
    """Horseshoe elements of every strip: (strip index, r_a, r_b, r_col, flap weight) (E,...).
    Control strips (0 < cf < 1) get ``n_main + n_flap`` chordwise elements when that is > 1."""
    cf = np.asarray(strips.control_chord_fraction, dtype=float)
    resolved = (cf > 0.0) & (cf < 1.0) & (n_main + n_flap > 1)
    d1 = strips.chord * sec.cla / (4.0 * np.pi)  # single-element collocation distance
    rows = []  # (strip, shift of bound leg from c/4 [m], collocation behind bound [m], flap w)
    for i in range(strips.n):
        c = strips.chord[i]
        if not resolved[i]:
            rows.append((i, 0.0, d1[i], sec.tau[i]))
            continue
        s, k = calibrate(
            round(float(cf[i]), 6), float(sec.cla[i]), float(sec.tau[i]), n_main, n_flap
        )
        edges = _element_fractions(float(cf[i]), n_main, n_flap)
        for e in range(len(edges) - 1):
            dx = edges[e + 1] - edges[e]
            xv = edges[e] + 0.25 * dx
            rows.append((i, (xv - 0.25) * c, 0.5 * s * dx * c, k if e >= n_main else 0.0))
    arr = np.array(rows)
    idx = arr[:, 0].astype(int)
    shift = arr[:, 1][:, None] * strips.chord_vec[idx]
    r_a = strips.r_a[idx] + shift
    r_b = strips.r_b[idx] + shift
    r_col = 0.5 * (r_a + r_b) + arr[:, 2][:, None] * strips.chord_vec[idx]
    return idx, r_a, r_b, r_col, arr[:, 3]


def _bound_core4(strips: Strips, recv: np.ndarray, ind: np.ndarray):
    """``s -> core^4`` (len(recv[s]), E) of :func:`cross_surface_bound_core`, block by block."""
    rc4 = core_radius(strips)[ind] ** 4
    surf, pan, sv = strips.surface[ind], strips.panel[ind], strips.span_vec[ind]
    cc2 = BOUND_CORE_CHORD**2 * strips.chord[ind]

    def rb4_of(s):
        r = recv[s]
        other = strips.surface[r][:, None] != surf[None, :]
        parallel = np.abs(strips.span_vec[r] @ sv.T) > 0.99
        other |= (strips.panel[r][:, None] != pan[None, :]) & ~parallel
        cc4 = strips.chord[r][:, None] * cc2[None, :]
        cc4 *= cc4
        return np.where(other, np.maximum(rc4[None, :], cc4), rc4[None, :])

    return rb4_of


# --------------------------------------------------------------------------------------------
# Influence matrices assembled from (receiving module x inducing module) blocks, cached by content
# --------------------------------------------------------------------------------------------

#: Byte budget of the block cache (LRU): 5seg_vtail's main system and both surface kappa systems
#: take ~25 MB.
BLOCK_CACHE_BYTES = 96 * 2**20
_BLOCKS = LockedCache(BLOCK_CACHE_BYTES, getsizeof=nbytes, name="influence blocks")
_digest = digest


def _model_constants() -> bytes:
    return repr((CORE_FRACTION, BOUND_CORE_CHORD, tuple(float(v) for v in AFT))).encode()


def _relabel(*ids: np.ndarray) -> np.ndarray:
    """Ids renumbered by first appearance over the concatenation: only which ids are equal
    matters (same surface / same panel), not their global numbers."""
    allids = np.concatenate(ids)
    _, first, inv = np.unique(allids, return_index=True, return_inverse=True)
    return np.argsort(np.argsort(first))[inv]


def clear_caches() -> None:
    """Forget every cached block, surface ``kappa`` and factored system (benchmarks, tests)."""
    for c in (_BLOCKS, _KAPPA, _CACHE):
        c.clear()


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


def _velocity_along(strips: Strips, recv, idx, r_a, r_b, points, dirs,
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
    const = _model_constants()

    def labels(ids):  # local labels (hashed) and the distinct ids (compared between groups)
        u, inv = np.unique(ids, return_inverse=True)
        return inv, u

    rs = [(labels(strips.surface[recv[r]]), labels(strips.panel[recv[r]])) for r in gr]
    es = [(labels(strips.surface[idx[c]]), labels(strips.panel[idx[c]])) for c in ge]
    hr = [_digest(points[r], *(d[r] for d in dirs), strips.span_vec[recv[r]],
                  strips.chord[recv[r]], sl[0], pl[0])
          for r, (sl, pl) in zip(gr, rs, strict=True)]  # fmt: skip
    he = [_digest(r_a[c], r_b[c], ta4[c], tb4[c], strips.width[idx[c]], strips.chord[idx[c]],
                  strips.span_vec[idx[c]], sl[0], pl[0])
          for c, (sl, pl) in zip(ge, es, strict=True)]  # fmt: skip
    outs = [np.empty((len(points), len(r_a))) for _ in dirs]
    rows_all, cols_all = np.arange(len(points)), np.arange(len(r_a))
    for r, kr, (sr, pr) in zip(gr, hr, rs, strict=True):
        for c, ke, (se, pe) in zip(ge, he, es, strict=True):
            # which receiving/inducing strips share a surface / a panel, as small matrices
            same = _digest(sr[1][:, None] == se[1][None, :], pr[1][:, None] == pe[1][None, :])
            key = kr + ke + same + const
            blk = _BLOCKS.get(key)
            if blk is None:
                blk = _BLOCKS.put(key, tuple(_induced(
                    points[r], [d[r] for d in dirs], r_a[c], r_b[c],
                    _bound_core4(strips, recv[r], idx[c]), ta4[c], tb4[c])))  # fmt: skip
            sel = (
                (r, c)
                if isinstance(r, slice) and isinstance(c, slice)
                else np.ix_(rows_all[r], cols_all[c])
            )
            for o, b in zip(outs, blk, strict=True):
                o[sel] = b
    return outs


def _normalwash(strips: Strips, idx, r_a, r_b, r_col) -> np.ndarray:
    return _velocity_along(strips, idx, idx, r_a, r_b, r_col, [strips.normal[idx]])[0]


# --------------------------------------------------------------------------------------------
# 3D flap factors per lifting surface
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Sections:
    """The two section arrays :func:`_layout` needs."""

    cla: np.ndarray
    tau: np.ndarray


def _subset(strips: Strips, m: np.ndarray) -> Strips:
    """The strips selected by ``m`` (one surface) as a :class:`Strips` of their own."""
    from dataclasses import fields, replace

    per = {f.name: getattr(strips, f.name)[m] for f in fields(strips)
           if isinstance(getattr(strips, f.name), np.ndarray)}  # fmt: skip
    per["control_gain"] = {k: v[m] for k, v in strips.control_gain.items()}
    return replace(strips, **per)


_KAPPA = LockedCache(64, name="surface kappa")

#: Spanwise resolution of the kappa solve (:func:`coarsen`): each run of like strips is merged to
#: ``max(KAPPA_STRIPS_PER_PANEL, KAPPA_DENSITY_FRACTION * its density)`` strips per metre (at
#: least ``KAPPA_MIN_RUN``, never more than it has); ``None`` solves on the full strips.  At the
#: default resolution the wing (96/m) is solved at 48/m and the tails (288/m) at 96/m: control
#: derivatives within 0.35 % of the full-resolution kappa, well inside the 2 % resolution budget,
#: for ~20 ms less per wing edit in the app (docs/aero.md).
KAPPA_STRIPS_PER_PANEL: float | None = 48.0
KAPPA_MIN_RUN = 4
KAPPA_DENSITY_FRACTION = 1.0 / 3.0


def _panel_ends(strips: Strips) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Leading-edge points of both ends of every panel (2P, 3), their surfaces (2P,), and each
    strip's half-width vector along its span (N, 3)."""
    _, first = np.unique(strips.panel, return_index=True)
    _, last = np.unique(strips.panel[::-1], return_index=True)
    last = strips.n - 1 - last
    half = 0.5 * strips.width[:, None] * strips.span_vec
    ends = np.concatenate([strips.r_le[first] - half[first], strips.r_le[last] + half[last]])
    end_surf = np.concatenate([strips.surface[first], strips.surface[last]])
    return ends, end_surf, half


def _junction_edges(strips: Strips) -> np.ndarray:
    """(N-1,) bool: the edge between strips i and i+1 (same panel) is a junction -- another
    surface's panel ends there (in the strip's plane within 2 % of the chord, over its chord)."""
    ends, end_surf, half = _panel_ends(strips)
    e = strips.r_le[:-1] + half[:-1]  # leading edge at the edge between i and i+1
    out = np.zeros(max(strips.n - 1, 0), dtype=bool)
    for p, sp in zip(ends, end_surf, strict=True):
        rel = p - e
        cv, nv, c = strips.chord_vec[:-1], strips.normal[:-1], strips.chord[:-1]
        dc = np.einsum("nk,nk->n", rel, cv)
        dn = np.abs(np.einsum("nk,nk->n", rel, nv))
        ds = np.abs(np.einsum("nk,nk->n", rel, strips.span_vec[:-1]))
        hit = (strips.surface[:-1] != sp) & (dn < 0.02 * c) & (dc > -0.01 * c)
        hit &= (dc < 1.01 * c) & (ds < 0.01 * c)
        out |= hit
    return out


def coarsen(strips: Strips, sec, per_panel: float) -> tuple[Strips, _Sections]:
    """A coarser spanwise lattice of the same surfaces: consecutive strips of each panel merged
    to the density of :data:`KAPPA_STRIPS_PER_PANEL` (``per_panel`` strips per metre; never
    across a change of panel, module, control chord fraction, control gains, section data or a
    junction edge), each merged strip spanning exactly its fine strips (``r_a`` of the first,
    ``r_b`` of the last; chord and chord vector width-weighted means).  A pure function of
    the strips (deterministic); mirrored panels get mirrored lattices."""
    n = strips.n
    if n < 2:
        return strips, _Sections(cla=sec.cla, tau=sec.tau)
    brk = strips.panel[1:] != strips.panel[:-1]
    for a in (strips.module, strips.control_chord_fraction, sec.cla, sec.tau,
              *strips.control_gain.values()):  # fmt: skip
        brk |= a[1:] != a[:-1]
    brk |= _junction_edges(strips)
    starts = np.concatenate([[0], np.flatnonzero(brk) + 1])
    stops = np.concatenate([starts[1:], [n]])
    groups = []
    for a, b in zip(starts, stops, strict=True):
        length = strips.width[a:b].sum()
        dens = max(per_panel, KAPPA_DENSITY_FRACTION * (b - a) / length)
        m = int(min(b - a, max(KAPPA_MIN_RUN, np.ceil(dens * length - 1e-9))))
        # palindromic group sizes: a mirrored panel (strips in the other order) gets the mirror
        # image of the lattice, so symmetric aircraft keep symmetric kappa
        k = np.arange(m // 2 + 1)
        lo = np.floor(k * (b - a) / m + 0.5).astype(int)
        edges = np.unique(np.concatenate([lo, (b - a) - lo]))
        pairs = zip(edges[:-1], edges[1:], strict=True)
        groups.extend(np.arange(a + e0, a + e1) for e0, e1 in pairs)
    if len(groups) == n:
        return strips, _Sections(cla=sec.cla, tau=sec.tau)
    first = np.array([g[0] for g in groups])
    lastg = np.array([g[-1] for g in groups])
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
    from dataclasses import fields, replace

    per = {f.name: getattr(strips, f.name)[first] for f in fields(strips)
           if isinstance(getattr(strips, f.name), np.ndarray)}  # fmt: skip
    per.update(r_a=r_a, r_b=r_b, r_qc=r_qc, r_le=r_qc - 0.25 * chord[:, None] * cv, chord=chord,
               width=width, chord_vec=cv, span_vec=span_vec, normal=normal)  # fmt: skip
    per["control_gain"] = {k: v[first] for k, v in strips.control_gain.items()}
    return replace(strips, **per), _Sections(cla=sec.cla[first], tau=sec.tau[first])


def surface_key(strips: Strips, sec, n_main: int, n_flap: int) -> bytes:
    """Hash of everything one surface's ``kappa`` depends on: its strips' geometry arrays,
    control chord fractions, which strips share a panel / module, section lift slopes and
    ``tau``, the element counts and the model constants."""
    return _digest(strips.r_a, strips.r_b, strips.chord, strips.chord_vec, strips.normal,
                   strips.span_vec, strips.width, strips.control_chord_fraction,
                   _relabel(strips.panel), _relabel(strips.module), sec.cla, sec.tau,
                   np.array([n_main, n_flap])) + _model_constants()  # fmt: skip


def _surface_kappa(
    fine: Strips, fsec, n_main: int, n_flap: int, per_panel: int | None = None
) -> np.ndarray:
    """``kappa`` (n,) of one surface group's strips ``fine``, solved on that group alone, on
    the coarse lattice :func:`coarsen` (``per_panel`` strips per metre; ``None``: as given)."""
    kappa = np.ones(fine.n)
    fcf = np.asarray(fine.control_chord_fraction, dtype=float)
    fflapped = (fcf > 0.0) & (fcf < 1.0)
    sub, sec = (fine, fsec) if per_panel is None else coarsen(fine, fsec, per_panel)
    cf = np.asarray(sub.control_chord_fraction, dtype=float)
    flapped = (cf > 0.0) & (cf < 1.0)
    panels = np.unique(sub.panel[flapped])
    sums = []
    for lay in (_layout(sub, sec, 1, 0), _layout(sub, sec, n_main, n_flap)):
        idx, fw = lay[0], lay[4]
        rhs = np.zeros((len(idx), len(panels)))
        for j, p in enumerate(panels):
            on = sub.panel[idx] == p
            rhs[on, j] = -fw[on]  # unit free stream: the RHS scale cancels in the ratio
        lu = lu_factor(_normalwash(sub, *lay[:4]), overwrite_a=True, check_finite=False)
        gam = lu_solve(lu, rhs, check_finite=False)
        g_strip = np.zeros((sub.n, len(panels)))
        np.add.at(g_strip, idx, gam)
        gw = g_strip * sub.width[:, None]
        sums.append(np.array([gw[sub.panel == p, j].sum() for j, p in enumerate(panels)]))
    for j, p in enumerate(panels):
        kappa[(fine.panel == p) & fflapped] = sums[1][j] / sums[0][j]
    return kappa


def surface_groups(strips: Strips) -> list[np.ndarray]:
    """Surfaces that touch, as groups of surface indices: two surfaces share a group when a
    module carries both (a twin tail's horizontal and fin) or a panel of one ends on a strip of
    the other (in its plane within 2 % of the chord, over its chord and span: a fin standing on
    a tailplane, a winglet)."""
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
    ends, end_surf, half = _panel_ends(strips)
    rel = ends[:, None, :] - strips.r_le[None, :, :]  # (ends, N, 3)
    t = np.einsum("enk,nk->en", rel, strips.span_vec) / strips.width + 0.5
    dn = np.abs(np.einsum("enk,nk->en", rel, strips.normal))
    dc = np.einsum("enk,nk->en", rel, strips.chord_vec)
    c = strips.chord[None, :]
    hit = (end_surf[:, None] != strips.surface[None, :]) & (t > -1e-6) & (t < 1 + 1e-6)
    hit &= (dn < 0.02 * c) & (dc > -0.01 * c) & (dc < 1.01 * c)
    for e, i in zip(*np.nonzero(hit), strict=True):
        union(end_surf[e], strips.surface[i])
    roots = np.array([find(i) for i in range(ns)])
    return [np.flatnonzero(roots == r) for r in np.unique(roots)]


def flap_factors(strips: Strips, sec: SectionArrays, n_main: int, n_flap: int) -> np.ndarray:
    """3D flap-effectiveness factor ``kappa`` per strip (1 where no flap).

    Per lifting surface that carries a flapped control (``0 < cf < 1``; a tail's horizontal, a
    fin, a V-tail with both panels, the wing), on that surface **alone**: for each flapped
    panel, the ratio of the circulation a unit flap deflection produces on it with
    chordwise-resolved control strips (``n_main + n_flap`` elements, see module docstring) to
    what the surface's one-point strips give with the 2D ``tau``.  Each surface's result is
    cached under :func:`surface_key`, so an edit elsewhere reuses it, and cached or not the
    numbers are the same (a pure function of the surface)."""
    kappa = np.ones(strips.n)
    cf = np.asarray(strips.control_chord_fraction, dtype=float)
    flapped = (cf > 0.0) & (cf < 1.0)
    if n_main + n_flap <= 1 or not np.any(flapped):
        return kappa
    for group in surface_groups(strips):
        m = np.isin(strips.surface, group)
        if not np.any(flapped[m]):
            continue
        sub = _subset(strips, m)
        ssec = _Sections(cla=sec.cla[m], tau=sec.tau[m])
        per_panel = KAPPA_STRIPS_PER_PANEL
        key = surface_key(sub, ssec, n_main, n_flap) + repr(per_panel).encode()
        k = _KAPPA.get(key)
        if k is None:
            k = _surface_kappa(sub, ssec, n_main, n_flap, per_panel)
            k.setflags(write=False)
            k = _KAPPA.put(key, k)
        kappa[m] = k
    return kappa


def plane_basis(strips: Strips) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal (t1, t2) (N,3) spanning each strip's plane normal to ``span_vec``: the
    strip normal and ``span_vec x normal``.  Only these components of the flow enter the
    forces (Kutta-Joukowski with a bound leg along ``span_vec``, the in-plane flow)."""
    s = strips.span_vec
    t1 = strips.normal - np.einsum("nk,nk->n", strips.normal, s)[:, None] * s
    t1 = t1 / np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(s, t1)
    return t1, t2 / np.linalg.norm(t2, axis=1, keepdims=True)


@dataclass(frozen=True, eq=False)
class Elements:
    """One horseshoe per strip and the factored system."""

    r_col: np.ndarray  # (N,3) collocation points
    flap_weight: np.ndarray  # (N,) tau * kappa: multiplies eta delta_f |V_perp| in the RHS
    kappa: np.ndarray  # (N,) 3D flap-effectiveness factor
    lu: tuple  # LU factors of the normalwash matrix A (N,N)
    vt: np.ndarray  # (2N,N) induced velocity along (t1; t2) at the bound midpoints per Gamma
    t1: np.ndarray  # (N,3) see plane_basis
    t2: np.ndarray


def build_elements(
    strips: Strips, sec: SectionArrays, n_main: int = N_MAIN, n_flap: int = N_FLAP
) -> Elements:
    """Influence matrices and LU factors of the one-horseshoe-per-strip system, with flap
    factors from a chordwise-resolved solve (``n_main + n_flap > 1``)."""
    idx, r_a, r_b, r_col, fw = _layout(strips, sec, 1, 0)
    an = _normalwash(strips, idx, r_a, r_b, r_col)
    lu = lu_factor(an, overwrite_a=True, check_finite=False)
    kappa = flap_factors(strips, sec, n_main, n_flap)
    t1, t2 = plane_basis(strips)
    v1, v2 = _velocity_along(strips, np.arange(strips.n), idx, r_a, r_b, strips.r_qc, [t1, t2])
    return Elements(r_col=r_col, flap_weight=fw * kappa, kappa=kappa, lu=lu,
                    vt=np.concatenate([v1, v2]), t1=t1, t2=t2)  # fmt: skip


def geometry_key(strips: Strips, sec: SectionArrays, *extra) -> bytes:
    """Hash of everything the factored system depends on: the strips' geometry, control chord
    fractions and control gains, which strips share a panel / surface / module (cores, flap
    groups), the section lift slopes and ``tau``, and ``extra`` (element counts, constants)."""
    gains = [strips.control_gain[k] for k in sorted(strips.control_gain)]
    return digest(strips.r_a, strips.r_b, strips.chord, strips.chord_vec, strips.normal,
                  strips.span_vec, strips.width, strips.control_chord_fraction, *gains,
                  _relabel(strips.panel), _relabel(strips.surface), _relabel(strips.module),
                  sec.cla, sec.tau) + repr(extra).encode()  # fmt: skip


_CACHE = LockedCache(8, name="factored systems")


def cached_elements(strips: Strips, sec: SectionArrays, n_main: int, n_flap: int) -> Elements:
    """:func:`build_elements`, memoised per strip geometry (LRU of 8): the GUI re-analyses on
    every edit and most edits (mass, airspeed, CG) do not change the geometry."""
    key = geometry_key(
        strips, sec, n_main, n_flap, CORE_FRACTION, BOUND_CORE_CHORD, KAPPA_STRIPS_PER_PANEL
    )
    el = _CACHE.get(key)
    if el is None:
        el = _CACHE.put(key, build_elements(strips, sec, n_main, n_flap))
    return el


def solve_factored(lu: tuple[np.ndarray, np.ndarray], rhs: np.ndarray) -> np.ndarray:
    """``A x = rhs`` from the LU factors ``(lu, piv)`` of :func:`scipy.linalg.lu_factor`, safe
    to call from several threads on one (cached) factorisation.

    SciPy's LAPACK wrapper of ``getrs`` (1.17) turns the 0-based pivots into 1-based ones *in
    place* around the call and back afterwards, so concurrent solves with one shared ``piv``
    corrupt it (wrong solutions, heap corruption: 4 threads gave Cl_p 3 % off and crashes);
    each call gets its own copy of the pivots (N integers)."""
    return lu_solve((lu[0], lu[1].copy()), rhs, check_finite=False)


def velocity_maps(points: np.ndarray, cg: np.ndarray, dirs) -> np.ndarray:
    """(6, len(dirs) N) maps from a state ``(vel, omega)`` (B,6) to the components of
    ``V_rel = -(vel + omega x (r - cg))`` along ``dirs`` (list of (N,3)) at ``points`` (N,3):
    ``V . d = -vel . d - omega . ((r - cg) x d)``, linear for a fixed geometry."""
    rel = points - cg
    return np.concatenate([-np.concatenate([d.T, cross(rel, d).T]) for d in dirs], axis=1)


class CoupledModel:
    """Batched evaluator of the coupled model (see module docstring).

    Everything linear in the state for a fixed geometry and CG is precomputed once: the flow
    components at collocation points and bound midpoints are ``(B,6) @ (6,N)`` products, and
    the strip forces are combinations of fixed per-strip vectors (the plane basis ``t1, t2``
    of :func:`plane_basis` and their cross products with the bound leg), so the totals are
    ``(B,5N) @ (5N,6)`` products; only the strip-wise nonlinear terms (``|V_perp|``, ``cl``,
    the polar) stay elementwise on (B,N) arrays."""

    name = "coupled"

    def __init__(
        self,
        strips: Strips,
        sec: SectionArrays,
        cg: np.ndarray,
        density: float,
        n_main: int = N_MAIN,
        n_flap: int = N_FLAP,
    ):
        self.strips, self.sec, self.cg, self.density = strips, sec, np.asarray(cg, float), density
        self.inputs = sec.inputs
        use_blas_threads()
        self.el = el = cached_elements(strips, sec, n_main, n_flap)
        st = strips
        dl = st.r_b - st.r_a
        self._dl = dl
        t1, t2 = el.t1, el.t2
        # (6, 3N): V.normal, V.t1, V.t2 at the collocation points; (6, 2N): V.t1, V.t2 at r_qc
        self._m_col = velocity_maps(el.r_col, self.cg, [st.normal, t1, t2])
        self._m_mid = velocity_maps(st.r_qc, self.cg, [t1, t2])
        c1, c2 = cross(t1, dl), cross(t2, dl)  # (v along t1 / t2) x dl; span_vec x dl = 0
        rel = st.r_qc - self.cg
        zero = np.zeros_like(t1)
        # rows: rho G a1, rho G a2 (Kutta-Joukowski), D a1, D a2 (profile drag), section moment
        self._fm = np.concatenate([
            np.concatenate([c1, c2, t1, t2, zero]),
            np.concatenate([cross(rel, c1), cross(rel, c2), cross(rel, t1), cross(rel, t2),
                            st.span_vec]),
        ], axis=1)  # fmt: skip
        self._cn = cross(st.chord_vec, st.normal).T  # omega . (c x n) = (omega x c) . n
        self._c1, self._c2 = c1, c2
        self._alpha_l0 = sec.alpha_l0
        self._qa = 0.5 * density * st.area
        self._qac = self._qa * st.chord

    def evaluate(
        self, vel: np.ndarray, omega: np.ndarray, controls: np.ndarray, detail: bool = False
    ) -> Loads:
        """Forces and moments about the CG for B states (see :mod:`aero.forces`)."""
        st, sec, el, rho = self.strips, self.sec, self.el, self.density
        vel = np.atleast_2d(vel)
        omega = np.atleast_2d(omega)
        nb = vel.shape[0]
        controls = np.atleast_2d(controls).reshape(nb, len(self.inputs))
        n = st.n
        x = np.concatenate([vel, omega], axis=1)  # (B,6)
        d_eff = effective_flap(flap_deflection(controls, sec))  # (B,N)
        # boundary condition at the collocation points
        vc = x @ self._m_col  # (B,3N)
        vn, c1, c2 = vc[:, :n], vc[:, n : 2 * n], vc[:, 2 * n :]
        vpm = np.sqrt(c1 * c1 + c2 * c2)
        rhs = -(vn + vpm * (-self._alpha_l0 + el.flap_weight * d_eff))
        g = solve_factored(el.lu, np.ascontiguousarray(rhs.T))  # (N,B)
        vind = el.vt @ g  # (2N,B): induced flow along t1, t2 at the bound midpoints
        g = g.T
        vm = x @ self._m_mid
        a1 = vm[:, :n] + vind[:n].T
        a2 = vm[:, n:] + vind[n:].T
        vsm2 = a1 * a1 + a2 * a2
        vsm = np.sqrt(vsm2)
        cl = 2.0 * g / (vsm * st.chord)
        dcm_q = -sec.cla / 16.0 * (-st.chord * (omega @ self._cn) / vsm)
        # profile drag along the in-plane flow and the section moment about span_vec
        cd = sec.cd0 + sec.cd1 * cl + sec.cd2 * cl * cl
        q = self._qa * vsm2
        dr = q * cd / vsm
        cm = sec.cm0 + sec.cm_delta * d_eff + dcm_q
        rg = rho * g
        coef = np.concatenate([rg * a1, rg * a2, dr * a1, dr * a2, self._qac * vsm2 * cm], axis=1)
        fm = coef @ self._fm  # (B,6)
        force, moment = fm[:, :3], fm[:, 3:]
        if not detail:
            return Loads(force, moment)
        t1, t2 = el.t1, el.t2
        f_kj = (rg * a1)[..., None] * self._c1 + (rg * a2)[..., None] * self._c2
        vsp = a1[..., None] * t1 + a2[..., None] * t2
        f = f_kj + dr[..., None] * vsp
        lift_dir = cross(vsp, st.span_vec[None])
        lift_dir /= np.linalg.norm(lift_dir, axis=-1, keepdims=True)
        lps = np.einsum("bnk,bnk->bn", f_kj, lift_dir) / st.width
        # effective angle (induced flow included, flap excluded)
        alpha_eff = cl / sec.cla + sec.alpha_l0 - el.flap_weight * d_eff
        return Loads(force, moment, cl, alpha_eff, f, lps)
