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
kernel the model builds its matrices with (projected on given directions, block by block).
"""

from __future__ import annotations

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


#: Entries (points x elements) per block of :func:`induced_along`: the temporaries stay in cache.
_BLOCK = 24_000


def induced_along(p, dirs, a, b, rb4_of, rt4a, rt4b) -> list[np.ndarray]:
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


def bound_core4(strips: Strips, recv: np.ndarray, ind: np.ndarray):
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


def model_constants() -> bytes:
    """The constants every influence value depends on (part of every cache key)."""
    return repr((CORE_FRACTION, BOUND_CORE_CHORD, tuple(float(v) for v in AFT))).encode()
