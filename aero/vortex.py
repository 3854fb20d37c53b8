"""Biot-Savart kernels of the ``coupled`` model and its vortex cores (pure numpy).

One horseshoe per element: bound leg ``r_a -> r_b``, trailing legs from ``r_a`` and ``r_b`` to
infinity along ``conventions.AFT``.  Every segment has a Vatistas (n = 2) core,
``v = Gamma/(4 pi) * h / sqrt(h^4 + rc^4) * (cos t1 - cos t2)`` with
``rc = CORE_FRACTION * strip width`` (0.1): at a neighbouring strip's collocation point
(h = w/2) it changes the velocity by < 0.1 %, while wing trailing legs passing through tail
collocation points on booms stay finite.  Junctions (a fin standing on its tailplane, a V-tail's
root) need two more rules for the model to converge as 1/N: trailing legs on one line share one
core (:func:`trailing_cores`), and the bound leg of another surface or of a panel at an angle has
a chord-scale core (:func:`cross_surface_bound_core`).

:func:`horseshoe_velocity` is the general (P,E,3) reference; :func:`induced_along` is the fused
kernel the model builds its matrices with (projected on given directions).
"""

from __future__ import annotations

import numba
import numpy as np

from geometry.conventions import AFT
from geometry.strips import Strips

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
    u = np.asarray(AFT, float)
    pts = np.concatenate([r_a, r_b])
    pts = pts - (pts @ u)[:, None] * u[None, :]  # the line, not the starting point
    rc = np.concatenate([rc, rc])
    pairs = coincident_pairs(pts, tol)
    if len(pairs):
        rc = _spread_min(rc, pairs, 3)  # chains of near-coincident points
    return rc[: len(r_a)], rc[len(r_a) :]


def spread_min_numpy(rc: np.ndarray, pairs: np.ndarray, rounds: int) -> np.ndarray:
    """Reference of ``_spread_min``: each round, both points of every pair take the smaller of
    their two values (as they were at the start of the round)."""
    rc = rc.copy()
    for _ in range(rounds):
        m = np.minimum(rc[pairs[:, 0]], rc[pairs[:, 1]])
        np.minimum.at(rc, pairs[:, 0], m)
        np.minimum.at(rc, pairs[:, 1], m)
    return rc


@numba.njit(cache=True, nogil=True)
def _spread_min(rc, pairs, rounds):
    # min is order-independent, so the sequential update equals numpy's minimum.at (which cost
    # ~10 us a call, six calls per matrix)
    rc = rc.copy()
    k = pairs.shape[0]
    m = np.empty(k)
    for _ in range(rounds):
        for q in range(k):
            m[q] = min(rc[pairs[q, 0]], rc[pairs[q, 1]])
        for q in range(k):
            a, b = pairs[q, 0], pairs[q, 1]
            rc[a] = min(rc[a], m[q])
            rc[b] = min(rc[b], m[q])
    return rc


def coincident_pairs(pts: np.ndarray, tol: float) -> np.ndarray:
    """Index pairs (K,2), ``i < j``, of points (M,3) at most ``tol`` [m] apart: the set of
    ``scipy.spatial.cKDTree(pts).query_pairs(tol)`` (the reference in the tests), found by a
    compiled sweep along one axis (points on the lines of trailing legs along ``AFT = -x`` all
    have x = 0: a few hundred points, ~20x faster than building the tree)."""
    if tuple(float(v) for v in AFT) != (-1.0, 0.0, 0.0) or len(pts) < 2:  # pragma: no cover
        from scipy.spatial import cKDTree

        return cKDTree(pts).query_pairs(tol, output_type="ndarray")
    p = np.ascontiguousarray(pts, np.float64)
    order = np.argsort(p[:, 1], kind="stable")
    return _sweep_pairs(p, order, float(tol))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _sweep_pairs(p, order, tol):
    # points sorted by y: only those within tol in y can be within tol; squared distances
    # against tol^2 (as the tree compares them)
    n = order.shape[0]
    tol2 = tol * tol
    count = 0
    for pass_ in range(2):
        if pass_ == 1:
            out = np.empty((count, 2), dtype=np.int64)
            count = 0
        for a in range(n):
            i = order[a]
            for b in range(a + 1, n):
                j = order[b]
                dy = p[j, 1] - p[i, 1]
                if dy > tol:
                    break
                dx = p[j, 0] - p[i, 0]
                dz = p[j, 2] - p[i, 2]
                if dx * dx + dy * dy + dz * dz <= tol2:
                    if pass_ == 1:
                        out[count, 0] = min(i, j)
                        out[count, 1] = max(i, j)
                    count += 1
    return out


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


_FOUR_PI = 4.0 * np.pi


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
    model builds its matrices with :func:`induced_along`, which projects on given directions.)"""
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
        for (x, y, z, n), sign, r4 in (
            ((x2, y2, z2, n2), 1.0, rt4[0]),
            ((x1, y1, z1, n1), -1.0, rt4[1]),
        ):
            cx, cy, cz = uy * z - uz * y, uz * x - ux * z, ux * y - uy * x
            h2 = cx * cx + cy * cy + cz * cz
            den = np.sqrt(h2 * h2 + r4)
            k = np.where(
                den > tiny,
                sign * (1.0 + (ux * x + uy * y + uz * z) / n) / (np.maximum(den, tiny) * _FOUR_PI),
                0.0,
            )
            vx += cx * k
            vy += cy * k
            vz += cz * k
        out[s : s + chunk, :, 0] = vx
        out[s : s + chunk, :, 1] = vy
        out[s : s + chunk, :, 2] = vz
    return out


def induced_along(p, dirs, a, b, rt4a, rt4b, recv, ind, pair_sign=None, scale=1.0):
    """Components (P,E) of the induced velocity along ``dirs`` (list of (P,3)) at points ``p``
    (P,3) of the horseshoes ``a -> b`` (E), with this model's cores: the same Vatistas-core
    Biot-Savart sum as :func:`horseshoe_velocity` with the bound-leg cores of
    :func:`cross_surface_bound_core`, compiled (numba) and fused per (point, element) pair, the
    trailing legs written out for ``AFT = -x`` and projected on the directions without the
    (P,E,3) array.

    Parameters
    ----------
    p : (P, 3) array
        Receiving points [m].
    dirs : list of (P, 3) arrays
        Unit directions to project on.
    a, b : (E, 3) arrays
        Bound-leg ends [m].
    rt4a, rt4b : (E,) arrays
        Core radii^4 of the trailing legs leaving ``a`` and ``b`` [m^4].
    recv : tuple
        Of the receiving points' strips: surface ids (P,), panel ids (P,), span vectors (P,3)
        and chords (P,) [m].
    ind : tuple
        Of the inducing elements' strips: own core radii^4 (E,) [m^4], surface ids, panel ids,
        span vectors and chords.

    pair_sign : (E/2,) array, optional
        Mirror pairs (:mod:`aero.mirror`): the elements are the representatives then their
        partners in the same order, and the kernel returns, instead of the (P,E) blocks, the
        sum and difference ``scale (V[:, k] +- pair_sign[k] V[:, E/2 + k])`` (P,E/2) of each
        (written as the pairs are computed: no (P,E) temporary, whose fresh pages cost about
        as much as the arithmetic).
    scale : float
        Multiplies the sums and differences (a power of two keeps them exact).

    Returns
    -------
    (len(dirs), P, E) array, or two (len(dirs), P, E/2) arrays with ``pair_sign``
        Velocity per unit circulation [1/m] along each direction (one array, so that stacked
        directions need no copy).
    """
    surf_r, pan_r, sv_r, c_r = recv
    rc4, surf_e, pan_e, sv_e, c_e = ind
    if tuple(float(v) for v in AFT) != (-1.0, 0.0, 0.0):  # pragma: no cover - convention
        other = (surf_r[:, None] != surf_e[None, :]) | (
            (pan_r[:, None] != pan_e[None, :]) & (np.abs(sv_r @ sv_e.T) <= 0.99)
        )
        cc4 = (c_r[:, None] * (BOUND_CORE_CHORD**2 * c_e)[None, :]) ** 2
        rb = np.where(other, np.maximum(rc4[None, :], cc4), rc4[None, :]) ** 0.25
        v = horseshoe_velocity(p, a, b, rb, rc_trail=(rt4a**0.25, rt4b**0.25))
        full = np.stack([np.einsum("pek,pk->pe", v, d) for d in dirs])
        if pair_sign is None:
            return full
        m = len(pair_sign)
        own, other = full[:, :, :m], full[:, :, m:] * pair_sign
        return scale * (own + other), scale * (own - other)
    f64 = np.float64
    if pair_sign is None:
        sign = np.zeros(0)
        out = np.empty((len(dirs), p.shape[0], a.shape[0]))
        out2 = np.empty((0, 0, 0))
    else:
        sign = np.ascontiguousarray(pair_sign, f64)
        if 2 * len(sign) != a.shape[0]:
            raise ValueError("pair_sign needs representatives then partners (E = 2 E/2)")
        out = np.empty((len(dirs), p.shape[0], len(sign)))
        out2 = np.empty_like(out)
    _induced_kernel(
        np.ascontiguousarray(p, f64),
        np.ascontiguousarray(np.stack(dirs), f64),
        np.ascontiguousarray(a, f64),
        np.ascontiguousarray(b, f64),
        np.ascontiguousarray(rt4a, f64),
        np.ascontiguousarray(rt4b, f64),
        np.ascontiguousarray(surf_r, np.int64),
        np.ascontiguousarray(pan_r, np.int64),
        np.ascontiguousarray(sv_r, f64),
        np.ascontiguousarray(c_r, f64),
        np.ascontiguousarray(rc4, f64),
        np.ascontiguousarray(surf_e, np.int64),
        np.ascontiguousarray(pan_e, np.int64),
        np.ascontiguousarray(sv_e, f64),
        np.ascontiguousarray(BOUND_CORE_CHORD**2 * np.asarray(c_e, f64)),
        sign,
        float(scale),
        out,
        out2,
    )
    return out if pair_sign is None else (out, out2)


# error_model="numpy": IEEE division (inf/nan, as numpy) instead of Python's ZeroDivisionError
# checks, which kept LLVM from vectorising the loop (6x slower)
@numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
def _induced_kernel(
    p,
    dirs,
    a,
    b,
    rt4a,
    rt4b,
    surf_r,
    pan_r,
    sv_r,
    c_r,
    rc4,
    surf_e,
    pan_e,
    sv_e,
    cc2_e,
    sign,
    scale,
    out,
    out2,
):
    # IEEE arithmetic (no fastmath) over contiguous element arrays, vectorised by LLVM;
    # divisions and square roots dominate, so each distance's reciprocal is formed once
    four_pi = 4.0 * np.pi
    ne = a.shape[0]
    r0 = b - a
    inv_l02 = np.empty(ne)
    inv_l02pi = np.empty(ne)
    for j in range(ne):
        l02 = r0[j, 0] * r0[j, 0] + r0[j, 1] * r0[j, 1] + r0[j, 2] * r0[j, 2]
        inv_l02[j] = 1.0 / l02
        inv_l02pi[j] = 1.0 / (l02 * four_pi)
    inv_4pi = 1.0 / four_pi
    ax, ay, az = a[:, 0].copy(), a[:, 1].copy(), a[:, 2].copy()
    bx, by, bz = b[:, 0].copy(), b[:, 1].copy(), b[:, 2].copy()
    r0x, r0y, r0z = r0[:, 0].copy(), r0[:, 1].copy(), r0[:, 2].copy()
    svx, svy, svz = sv_e[:, 0].copy(), sv_e[:, 1].copy(), sv_e[:, 2].copy()
    vx = np.empty(ne)
    vy = np.empty(ne)
    vz = np.empty(ne)
    for i in range(p.shape[0]):
        px, py, pz = p[i, 0], p[i, 1], p[i, 2]
        si, pi_, ci = surf_r[i], pan_r[i], c_r[i]
        sx, sy, sz = sv_r[i, 0], sv_r[i, 1], sv_r[i, 2]
        for j in range(ne):
            x1, y1, z1 = px - ax[j], py - ay[j], pz - az[j]
            x2, y2, z2 = px - bx[j], py - by[j], pz - bz[j]
            i1 = 1.0 / (np.sqrt(x1 * x1 + y1 * y1 + z1 * z1) + 1e-15)
            i2 = 1.0 / (np.sqrt(x2 * x2 + y2 * y2 + z2 * z2) + 1e-15)
            # bound-leg core: own, or chord-scale from another surface or a panel at an angle
            # (cross_surface_bound_core)
            sdot = sx * svx[j] + sy * svy[j] + sz * svz[j]
            other = (si != surf_e[j]) | ((pi_ != pan_e[j]) & (abs(sdot) <= 0.99))
            cc = ci * cc2_e[j]
            rb4 = max(rc4[j], cc * cc) if other else rc4[j]
            cx = y1 * z2 - z1 * y2
            cy = z1 * x2 - x1 * z2
            cz = x1 * y2 - y1 * x2
            h2 = (cx * cx + cy * cy + cz * cz) * inv_l02[j]
            dot = (r0x[j] * x1 + r0y[j] * y1 + r0z[j] * z1) * i1 - (
                r0x[j] * x2 + r0y[j] * y2 + r0z[j] * z2
            ) * i2
            k = dot * inv_l02pi[j] / np.sqrt(h2 * h2 + rb4)
            wx, wy, wz = cx * k, cy * k, cz * k
            # trailing legs along -x: u x r = (0, z, -y), |u x r|^2 = z^2 + y^2, u . r = -x
            h2 = z2 * z2 + y2 * y2
            k = (1.0 - x2 * i2) * inv_4pi / np.sqrt(h2 * h2 + rt4b[j])
            wy += z2 * k
            wz -= k * y2
            h2 = z1 * z1 + y1 * y1
            k = -(1.0 - x1 * i1) * inv_4pi / np.sqrt(h2 * h2 + rt4a[j])
            vx[j] = wx
            vy[j] = wy + z1 * k
            vz[j] = wz - k * y1
        m = sign.shape[0]
        for d in range(dirs.shape[0]):
            dx, dy, dz = dirs[d, i, 0], dirs[d, i, 1], dirs[d, i, 2]
            if m == 0:
                for j in range(ne):
                    out[d, i, j] = vx[j] * dx + vy[j] * dy + vz[j] * dz
            else:  # mirror pairs: sum and difference of each element and its partner
                for k in range(m):
                    own = vx[k] * dx + vy[k] * dy + vz[k] * dz
                    other = (vx[m + k] * dx + vy[m + k] * dy + vz[m + k] * dz) * sign[k]
                    out[d, i, k] = scale * (own + other)
                    out2[d, i, k] = scale * (own - other)


def core_arrays(strips: Strips, recv: np.ndarray, ind: np.ndarray) -> tuple[tuple, tuple]:
    """The per-strip arrays :func:`induced_along` needs for receiving strips ``recv`` and
    inducing strips ``ind`` (see there)."""
    r = (strips.surface[recv], strips.panel[recv], strips.span_vec[recv], strips.chord[recv])
    e = (
        core_radius(strips)[ind] ** 4,
        strips.surface[ind],
        strips.panel[ind],
        strips.span_vec[ind],
        strips.chord[ind],
    )
    return r, e


def model_constants() -> bytes:
    """The constants every influence value depends on (part of every cache key)."""
    return repr((CORE_FRACTION, BOUND_CORE_CHORD, tuple(float(v) for v in AFT))).encode()
