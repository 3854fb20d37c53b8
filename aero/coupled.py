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
    LU-factored once per geometry and turned into the solution operator
    ``[A^-1; B_x A^-1; B_y A^-1; B_z A^-1]`` (B: induced velocity at the bound midpoints), cached
    per strip geometry: trim iterations and all perturbations are then one matrix product with
    B right-hand-side columns.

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
    on tail control derivatives against AVL.  So, once per geometry, the system is also solved
    with every control strip split into ``n_main`` elements ahead of the hinge and ``n_flap``
    behind it (each with its bound leg at its own quarter chord and its collocation point
    ``s * (element chord)/2`` behind it; the flap sets the normal velocity of the elements behind
    the hinge; ``s`` and a flap scale are calibrated on the isolated 2D section so that it gives
    exactly ``cl_alpha`` and ``cl_alpha tau``).  ``kappa`` of a flapped panel is the ratio of the
    circulation a unit deflection puts on it in that resolved solve to the one-point value, and
    multiplies ``tau`` in the one-point model.  Only the flap term is corrected: resolving the
    control strips in the main solve put element bound legs next to the plain neighbours'
    collocation points at panel joints and disturbed the wing loading there.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.linalg import lu_factor, lu_solve
from scipy.optimize import brentq

from aero.forces import (
    Loads,
    SectionArrays,
    cross,
    effective_flap,
    flap_deflection,
    in_plane,
    pitch_rate_camber,
    point_velocity,
    profile_and_moment,
)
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
    point on a leg's line (h = 0, zero core) gets nothing from it.  Written out by components (no
    np.cross) for speed."""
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
        # bound leg a -> b
        cx, cy, cz = y1 * z2 - z1 * y2, z1 * x2 - x1 * z2, x1 * y2 - y1 * x2
        h2 = (cx * cx + cy * cy + cz * cz) / l02
        dot = (r0[:, 0] * x1 + r0[:, 1] * y1 + r0[:, 2] * z1) / n1 - (
            r0[:, 0] * x2 + r0[:, 1] * y2 + r0[:, 2] * z2
        ) / n2
        den = np.sqrt(h2 * h2 + rb4)
        k = np.where(den > tiny, dot / (l02 * np.maximum(den, tiny) * _FOUR_PI), 0.0)
        vx, vy, vz = cx * k, cy * k, cz * k
        # trailing legs: + (b -> inf along u), - (a -> inf along u)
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


def _velocity(strips: Strips, recv, idx, r_a, r_b, points) -> np.ndarray:
    """Induced velocity (P,E,3) at ``points`` of receiving strips ``recv`` (P,) from the
    elements (strip ``idx``, legs ``r_a -> r_b``), with this model's cores."""
    rc = cross_surface_bound_core(strips, recv, idx)
    trail = trailing_cores(core_radius(strips)[idx], r_a, r_b)
    return horseshoe_velocity(points, r_a, r_b, rc, rc_trail=trail)


def _normalwash(strips: Strips, idx, r_a, r_b, r_col) -> np.ndarray:
    a = _velocity(strips, idx, idx, r_a, r_b, r_col)
    return np.einsum("pek,pk->pe", a, strips.normal[idx])


def flap_factors(strips: Strips, sec: SectionArrays, n_main: int, n_flap: int) -> np.ndarray:
    """3D flap-effectiveness factor ``kappa`` per strip (1 where no flap): for each flapped
    panel, the ratio of the circulation a unit flap deflection produces on that panel with
    chordwise-resolved control strips (``n_main + n_flap`` elements, see module docstring) to
    what the one-point strips give with the 2D ``tau``, all other strips present in both."""
    kappa = np.ones(strips.n)
    cf = np.asarray(strips.control_chord_fraction, dtype=float)
    flapped = (cf > 0.0) & (cf < 1.0)
    if n_main + n_flap <= 1 or not np.any(flapped):
        return kappa
    panels = np.unique(strips.panel[flapped])
    plain = _layout(strips, sec, 1, 0)
    res = _layout(strips, sec, n_main, n_flap)
    w = strips.width
    v_perp = 1.0  # unit free stream along the chord: the RHS scale cancels in the ratio
    sums = []
    for idx, _, _, _, fw in (plain, res):
        an = _normalwash(strips, *plain[:4]) if idx is plain[0] else _normalwash(strips, *res[:4])
        rhs = np.zeros((len(idx), len(panels)))
        for j, p in enumerate(panels):
            on = strips.panel[idx] == p
            rhs[on, j] = -v_perp * fw[on]
        gam = lu_solve(lu_factor(an), rhs)
        g_strip = np.zeros((strips.n, len(panels)))
        np.add.at(g_strip, idx, gam)
        sums.append(np.array([(g_strip[strips.panel == p, j] * w[strips.panel == p]).sum()
                              for j, p in enumerate(panels)]))  # fmt: skip
    for j, p in enumerate(panels):
        kappa[(strips.panel == p) & flapped] = sums[1][j] / sums[0][j]
    return kappa


@dataclass(frozen=True, eq=False)
class Elements:
    """One horseshoe per strip and the factored system's solution operator."""

    r_col: np.ndarray  # (N,3) collocation points
    flap_weight: np.ndarray  # (N,) tau * kappa: multiplies eta delta_f |V_perp| in the RHS
    kappa: np.ndarray  # (N,) 3D flap-effectiveness factor
    op: np.ndarray  # (4N,N) [A^-1; Bx A^-1; By A^-1; Bz A^-1]: rhs -> (Gamma, induced velocity)


def build_elements(
    strips: Strips, sec: SectionArrays, n_main: int = N_MAIN, n_flap: int = N_FLAP
) -> Elements:
    """Influence matrices, LU factors and the solution operator of the one-horseshoe-per-strip
    system, with flap factors from a chordwise-resolved solve (``n_main + n_flap > 1``)."""
    kappa = flap_factors(strips, sec, n_main, n_flap)
    idx, r_a, r_b, r_col, fw = _layout(strips, sec, 1, 0)
    an = _normalwash(strips, idx, r_a, r_b, r_col)
    vm = _velocity(strips, np.arange(strips.n), idx, r_a, r_b, strips.r_qc)
    # Solution operator from the LU factors: one (4N x N) @ (N x B) product then gives both the
    # circulations and the induced velocities at the bound midpoints for B right-hand sides.
    ainv = lu_solve(lu_factor(an), np.eye(strips.n))
    op = np.concatenate([ainv] + [vm[:, :, k] @ ainv for k in range(3)])
    return Elements(r_col=r_col, flap_weight=fw * kappa, kappa=kappa, op=op)


def geometry_key(strips: Strips, sec: SectionArrays, *extra) -> str:
    """Hash of everything the influence matrix depends on (for the caller's cache)."""
    h = hashlib.sha1()
    arrays = (strips.r_a, strips.r_b, strips.chord, strips.chord_vec, strips.normal, strips.width,
              strips.control_chord_fraction, strips.panel, sec.cla, sec.tau)  # fmt: skip
    for arr in arrays:
        h.update(np.ascontiguousarray(arr, dtype=float).tobytes())
    h.update(repr(extra).encode())
    return h.hexdigest()


_CACHE: OrderedDict[str, Elements] = OrderedDict()
_CACHE_SIZE = 8


def cached_elements(strips: Strips, sec: SectionArrays, n_main: int, n_flap: int) -> Elements:
    """:func:`build_elements`, memoised per strip geometry (LRU of 8): the GUI re-analyses on
    every edit and most edits (mass, airspeed, CG) do not change the geometry."""
    key = geometry_key(strips, sec, n_main, n_flap, CORE_FRACTION, BOUND_CORE_CHORD)
    el = _CACHE.get(key)
    if el is None:
        el = build_elements(strips, sec, n_main, n_flap)
        _CACHE[key] = el
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    else:
        _CACHE.move_to_end(key)
    return el


class CoupledModel:
    """Batched evaluator of the coupled model (see module docstring)."""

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
        self.el = cached_elements(strips, sec, n_main, n_flap)
        self._dl = strips.r_b - strips.r_a

    def evaluate(
        self, vel: np.ndarray, omega: np.ndarray, controls: np.ndarray, detail: bool = False
    ) -> Loads:
        """Forces and moments about the CG for B states (see :mod:`aero.forces`)."""
        st, sec, el, rho = self.strips, self.sec, self.el, self.density
        vel = np.atleast_2d(vel)
        omega = np.atleast_2d(omega)
        controls = np.atleast_2d(controls).reshape(vel.shape[0], len(self.inputs))
        n = st.n
        d_eff = effective_flap(flap_deflection(controls, sec))  # (B,N)
        # boundary condition at the collocation points
        vcol = point_velocity(el.r_col, self.cg, vel, omega)  # (B,N,3)
        vn = np.einsum("bnk,nk->bn", vcol, st.normal)
        vp = in_plane(vcol, st.span_vec)
        vpm = np.sqrt(np.einsum("bnk,bnk->bn", vp, vp))
        rhs = -(vn + vpm * (-sec.alpha_l0 + el.flap_weight * d_eff))
        sol = el.op @ np.ascontiguousarray(rhs.T)  # (4N,B): Gamma, then induced u, v, w
        g = sol[:n].T  # (B,N)
        # Kutta-Joukowski with the total velocity at the bound midpoints
        vind = sol[n:].reshape(3, n, -1).transpose(2, 1, 0)  # (B,N,3)
        vmid = point_velocity(st.r_qc, self.cg, vel, omega) + vind
        f_kj = rho * g[..., None] * cross(vmid, self._dl[None])
        # profile drag and section moment from the in-plane local flow
        vsp = in_plane(vmid, st.span_vec)
        vsm = np.sqrt(np.einsum("bnk,bnk->bn", vsp, vsp))
        cl = 2.0 * g / (vsm * st.chord)
        dcm_q = -sec.cla / 16.0 * pitch_rate_camber(st, omega, vsm)
        drag, mom = profile_and_moment(st, sec, vsp, cl, d_eff, dcm_q, rho)
        f = f_kj + drag
        force = f.sum(axis=1)
        moment = cross((st.r_qc - self.cg)[None], f).sum(axis=1) + mom.sum(axis=1)
        if not detail:
            return Loads(force, moment)
        lift_dir = cross(vsp, st.span_vec[None])
        lift_dir /= np.linalg.norm(lift_dir, axis=-1, keepdims=True)
        lps = np.einsum("bnk,bnk->bn", f_kj, lift_dir) / st.width
        # effective angle (induced flow included, flap excluded)
        alpha_eff = cl / sec.cla + sec.alpha_l0 - el.flap_weight * d_eff
        return Loads(force, moment, cl, alpha_eff, f, lps)
