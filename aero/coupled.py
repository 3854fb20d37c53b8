"""The ``coupled`` 3D model: strips coupled through a horseshoe vortex each (Weissinger-type
numerical lifting line), solved together with the 2D section data.

Vortex system
    One horseshoe per strip: bound leg on the quarter-chord segment ``r_a -> r_b``, trailing legs
    from ``r_a`` and ``r_b`` to infinity along ``conventions.AFT``.  Control-surface strips
    (0 < cf < 1) carry ``n_main + n_flap`` chordwise horseshoes instead (hinge on an element
    boundary, see *flap correction*).  Every segment has a Vatistas (n = 2) core,
    ``v = Gamma/(4 pi) * h / sqrt(h^4 + rc^4) * (cos t1 - cos t2)``, ``rc = CORE_FRACTION *
    strip width``: at a neighbouring strip's collocation point (h = w/2) it changes the velocity
    by < 0.1 %, while wing trailing legs passing through tail collocation points stay finite.

Collocation and boundary condition
    The collocation point lies on the chord line ``d = c cl_alpha / (4 pi)`` behind the bound leg
    (the 3/4 chord for 2 pi: an isolated 2D section then reproduces ``cl_alpha`` exactly)::

        sum_j (A_ij . n_i) Gamma_j = -[V_rel,i . n_i + |V_perp,i| (-alpha_L0,i + tau_i eta delta_f,i)]

    ``A`` includes the section's own bound leg, so ``Gamma_i = 1/2 |V| c cl`` emerges.  ``A`` is
    LU-factored once per geometry (:func:`influence`, cached by the caller) and reused for every
    right-hand side: trim iterations and all perturbations are one ``lu_solve`` with B columns.

Forces
    Kutta-Joukowski on each bound leg with the *total* velocity at its midpoint (free stream and
    rotation plus the induced velocity of every horseshoe): ``F = rho Gamma V_tot x (r_b - r_a)``
    -- lift, induced drag, sidewash on fins and the tail's downwash.  Plus profile drag and the
    section moment of :mod:`aero.forces` (``cm0``, flap ``cm_delta`` and the thin-airfoil
    pitch-rate moment on single-element strips; on chordwise-resolved strips the flap and
    pitch-rate moments come from the element forces themselves).

Flap correction (chordwise elements)
    With one collocation point the flap acts as the angle ``tau delta`` at one point, so the 3D
    flap lift is exactly ``tau`` times the 3D angle-of-attack lift.  Lifting-surface theory says
    the flap is relatively *more* effective on low aspect ratio surfaces (its loading sits aft;
    e.g. DATCOM's 3D/2D flap-effectiveness ratio), which is why plain single-point strips were
    14-21 % low on tail control derivatives.  Control strips therefore get ``n_main`` elements
    ahead of the hinge and ``n_flap`` behind it, each with its bound leg at its own quarter chord
    and its collocation point ``s * (element chord)/2`` behind it; the flap sets the normal
    velocity of the elements behind the hinge.  ``s`` and a flap scale ``k`` are calibrated per
    (cf, cl_alpha) on the isolated 2D section so that it reproduces ``cl_alpha`` and
    ``cl_alpha tau`` exactly; all 3D effects then come from the vortex geometry.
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
#: Chordwise elements ahead of / behind the hinge on control-surface strips (0 < cf < 1).
N_MAIN = 3
N_FLAP = 2

_FOUR_PI = 4.0 * np.pi


# --------------------------------------------------------------------------------------------
# Biot-Savart with a core
# --------------------------------------------------------------------------------------------


def _segment(p: np.ndarray, a: np.ndarray, b: np.ndarray, rc: np.ndarray) -> np.ndarray:
    """Velocity (P,E,3) at points p (P,3) of unit-strength segments a->b (E,3), core rc (E,)."""
    r1 = p[:, None, :] - a[None, :, :]
    r2 = p[:, None, :] - b[None, :, :]
    r0 = b - a
    cr = np.cross(r1, r2)
    l02 = np.einsum("ek,ek->e", r0, r0)
    h2 = np.einsum("pek,pek->pe", cr, cr) / l02
    n1 = np.sqrt(np.einsum("pek,pek->pe", r1, r1))
    n2 = np.sqrt(np.einsum("pek,pek->pe", r2, r2))
    n1 = np.where(n1 < 1e-12, 1e-12, n1)
    n2 = np.where(n2 < 1e-12, 1e-12, n2)
    dot = np.einsum("ek,pek->pe", r0, r1) / n1 - np.einsum("ek,pek->pe", r0, r2) / n2
    k = dot / (l02 * np.sqrt(h2 * h2 + rc**4) * _FOUR_PI)
    return cr * k[..., None]


def _semi_infinite(p: np.ndarray, a: np.ndarray, u: np.ndarray, rc: np.ndarray) -> np.ndarray:
    """Velocity (P,E,3) of unit vortices from a (E,3) to infinity along unit u (3,)."""
    r1 = p[:, None, :] - a[None, :, :]
    cr = np.cross(u[None, None, :], r1)
    h2 = np.einsum("pek,pek->pe", cr, cr)
    n1 = np.sqrt(np.einsum("pek,pek->pe", r1, r1))
    n1 = np.where(n1 < 1e-12, 1e-12, n1)
    k = (1.0 + np.einsum("k,pek->pe", u, r1) / n1) / (np.sqrt(h2 * h2 + rc**4) * _FOUR_PI)
    return cr * k[..., None]


def horseshoe_velocity(
    p: np.ndarray, a: np.ndarray, b: np.ndarray, rc: np.ndarray, chunk: int = 256
) -> np.ndarray:
    """Velocity (P,E,3) [m/s per unit Gamma] at points p of horseshoes (inf -> a -> b -> inf)."""
    out = np.empty((p.shape[0], a.shape[0], 3))
    for s in range(0, p.shape[0], chunk):
        q = p[s : s + chunk]
        out[s : s + chunk] = (
            _segment(q, a, b, rc) + _semi_infinite(q, b, AFT, rc) - _semi_infinite(q, a, AFT, rc)
        )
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

    s = brentq(lift_slope, 0.05, 5.0, xtol=1e-13)
    flap = np.zeros(n)
    flap[n_main:] = 1.0
    cl_flap = 2.0 * _solve_2d(edges, s, flap)
    return s, cla * tau / cl_flap


@dataclass(frozen=True, eq=False)
class Elements:
    """Horseshoe elements (E of them, grouped by strip, contiguous) and their factored system."""

    strip: np.ndarray  # (E,) owning strip
    start: np.ndarray  # (N,) first element of each strip (for reduceat)
    r_a: np.ndarray  # (E,3)
    r_b: np.ndarray
    r_mid: np.ndarray
    r_col: np.ndarray
    normal: np.ndarray  # (E,3)
    flap_weight: np.ndarray  # (E,) multiplies eta delta_f * |V_perp| in the RHS
    resolved: np.ndarray  # (N,) bool, strip is chordwise-resolved
    lu: tuple
    vel_mid: np.ndarray  # (3,E,E) induced velocity at bound midpoints per unit Gamma


def build_elements(
    strips: Strips, sec: SectionArrays, n_main: int = N_MAIN, n_flap: int = N_FLAP
) -> Elements:
    """Elements of every strip, influence matrices, LU factors."""
    cf = np.asarray(strips.control_chord_fraction, dtype=float)
    resolved = (cf > 0.0) & (cf < 1.0) & (n_main + n_flap > 1)
    d1 = strips.chord * sec.cla / (4.0 * np.pi)  # single-element collocation distance
    rows = []  # (strip, shift of bound leg from c/4 [m], collocation behind bound [m], flapw)
    for i in range(strips.n):
        c = strips.chord[i]
        if not resolved[i]:
            rows.append((i, 0.0, d1[i], sec.tau[i], 0.0))
            continue
        s, k = calibrate(
            round(float(cf[i]), 6), float(sec.cla[i]), float(sec.tau[i]), n_main, n_flap
        )
        edges = _element_fractions(float(cf[i]), n_main, n_flap)
        for e in range(len(edges) - 1):
            dx = edges[e + 1] - edges[e]
            xv = edges[e] + 0.25 * dx
            rows.append((i, (xv - 0.25) * c, 0.5 * s * dx * c, k if e >= n_main else 0.0, 0.0))
    arr = np.array(rows)
    idx = arr[:, 0].astype(int)
    shift = arr[:, 1][:, None] * strips.chord_vec[idx]
    r_a = strips.r_a[idx] + shift
    r_b = strips.r_b[idx] + shift
    r_mid = 0.5 * (r_a + r_b)
    r_col = r_mid + arr[:, 2][:, None] * strips.chord_vec[idx]
    normal = strips.normal[idx]
    rc = CORE_FRACTION * strips.width[idx]
    a = horseshoe_velocity(r_col, r_a, r_b, rc)
    an = np.einsum("pek,pk->pe", a, normal)
    vm = horseshoe_velocity(r_mid, r_a, r_b, rc)
    start = np.searchsorted(idx, np.arange(strips.n))
    return Elements(
        strip=idx,
        start=start,
        r_a=r_a,
        r_b=r_b,
        r_mid=r_mid,
        r_col=r_col,
        normal=normal,
        flap_weight=arr[:, 3],
        resolved=resolved,
        lu=lu_factor(an),
        vel_mid=np.ascontiguousarray(np.moveaxis(vm, 2, 0)),
    )


def geometry_key(strips: Strips, sec: SectionArrays, *extra) -> str:
    """Hash of everything the influence matrix depends on (for the caller's cache)."""
    h = hashlib.sha1()
    for arr in (strips.r_a, strips.r_b, strips.chord, strips.chord_vec, strips.normal,
                strips.width, strips.control_chord_fraction, sec.cla, sec.tau):  # fmt: skip
        h.update(np.ascontiguousarray(arr, dtype=float).tobytes())
    h.update(repr(extra).encode())
    return h.hexdigest()


_CACHE: OrderedDict[str, Elements] = OrderedDict()
_CACHE_SIZE = 8


def cached_elements(strips: Strips, sec: SectionArrays, n_main: int, n_flap: int) -> Elements:
    """:func:`build_elements`, memoised per strip geometry (LRU of 8): the GUI re-analyses on
    every edit and most edits (mass, airspeed, CG) do not change the geometry."""
    key = geometry_key(strips, sec, n_main, n_flap, CORE_FRACTION)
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

    def evaluate(
        self, vel: np.ndarray, omega: np.ndarray, controls: np.ndarray, detail: bool = False
    ) -> Loads:
        """Forces and moments about the CG for B states (see :mod:`aero.forces`)."""
        st, sec, el, rho = self.strips, self.sec, self.el, self.density
        vel = np.atleast_2d(vel)
        omega = np.atleast_2d(omega)
        controls = np.atleast_2d(controls).reshape(vel.shape[0], len(self.inputs))
        idx = el.strip
        delta_f = flap_deflection(controls, sec)  # (B,N)
        d_eff = effective_flap(delta_f)
        # boundary condition at the collocation points
        vcol = point_velocity(el.r_col, self.cg, vel, omega)  # (B,E,3)
        vn = np.einsum("bek,ek->be", vcol, el.normal)
        vp = in_plane(vcol, st.span_vec[idx])
        vpm = np.sqrt(np.einsum("bek,bek->be", vp, vp))
        rhs = -(vn + vpm * (-sec.alpha_l0[idx] + el.flap_weight * d_eff[:, idx]))
        gam = lu_solve(el.lu, rhs.T)  # (E,B)
        # Kutta-Joukowski with the total velocity at the bound midpoints
        vind = np.stack([el.vel_mid[k] @ gam for k in range(3)], axis=-1)  # (E,B,3)
        vmid = point_velocity(el.r_mid, self.cg, vel, omega) + np.swapaxes(vind, 0, 1)
        g = gam.T  # (B,E)
        f_el = rho * g[..., None] * np.cross(vmid, (el.r_b - el.r_a)[None])
        # strip level: circulation, flow, cl, profile drag, section moment
        f_kj = np.add.reduceat(f_el, el.start, axis=1)
        g_s = np.add.reduceat(g, el.start, axis=1)
        vs = np.add.reduceat(vmid, el.start, axis=1) / np.bincount(idx)[None, :, None]
        vsp = in_plane(vs, st.span_vec)
        vsm = np.sqrt(np.einsum("bnk,bnk->bn", vsp, vsp))
        cl = 2.0 * g_s / (vsm * st.chord)
        plain = ~el.resolved
        dcm_q = np.where(plain, -sec.cla / 16.0 * pitch_rate_camber(st, omega, vsm), 0.0)
        drag, mom = profile_and_moment(
            st, sec, vsp, cl, d_eff, dcm_q, rho, cm_delta=np.where(plain, sec.cm_delta, 0.0)
        )
        arm_el = el.r_mid - self.cg
        force = f_el.sum(axis=1) + drag.sum(axis=1)
        moment = (
            np.cross(arm_el[None], f_el).sum(axis=1)
            + np.cross((st.r_qc - self.cg)[None], drag).sum(axis=1)
            + mom.sum(axis=1)
        )
        if not detail:
            return Loads(force, moment)
        lift_dir = np.cross(vsp, st.span_vec[None])
        lift_dir /= np.linalg.norm(lift_dir, axis=-1, keepdims=True)
        lps = np.einsum("bnk,bnk->bn", f_kj, lift_dir) / st.width
        # effective angle (induced flow included, flap excluded)
        alpha_eff = cl / sec.cla + sec.alpha_l0 - sec.tau * d_eff
        return Loads(force, moment, cl, alpha_eff, f_kj + drag, lps)
