"""The ``coupled`` 3D model: strips coupled through a horseshoe vortex each (Weissinger-type
numerical lifting line), solved together with the 2D section data.

Vortex system (:mod:`aero.vortex`)
    One horseshoe per strip: bound leg on the quarter-chord segment ``r_a -> r_b``, trailing legs
    to infinity along ``conventions.AFT``; Vatistas cores with the junction rules described
    there; the influence matrices of :mod:`aero.influence`.

Collocation and boundary condition (:mod:`aero.chordwise`)
    The collocation point lies on the chord line ``d = c cl_alpha / (4 pi)`` behind the bound leg
    (the 3/4 chord for 2 pi: an isolated 2D section then reproduces ``cl_alpha`` exactly)::

        sum_j (A_ij . n_i) Gamma_j =
            -[V_rel,i . n_i + |V_perp,i| (-alpha_L0,i + kappa_i tau_i eta delta_f,i)]

    ``A`` includes the section's own bound leg, so ``Gamma_i = 1/2 |V| c cl`` emerges.  ``A`` is
    LU-factored once per geometry and kept with ``B_t`` (2N x N: the induced velocity at the bound
    midpoints along each strip's plane basis ``t1 = n``, ``t2 = s x n``), cached per strip
    geometry (:func:`cached_elements`): trim iterations and all perturbations are one LU solve and
    one ``B_t`` product with B right-hand sides.  ``kappa`` is the 3D flap factor of
    :mod:`aero.flap3d`.

Forces
    Kutta-Joukowski on each bound leg with the *total* velocity at its midpoint (free stream and
    rotation plus the induced velocity of every horseshoe): ``F = rho Gamma V_tot x (r_b - r_a)``
    -- lift, induced drag, sidewash on fins and the tail's downwash.  Plus profile drag and the
    section moment of :mod:`aero.forces` (``cm0``, flap ``cm_delta`` and thin-airfoil theory's
    pitch-rate moment).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aero import flap3d
from aero.allocator import keep_freed_memory
from aero.blas import use_blas_threads
from aero.chordwise import N_FLAP, N_MAIN, layout
from aero.coupled_kernels import boundary_rhs, strip_coefficients
from aero.flap3d import KAPPA_STRIPS_PER_PANEL, flap_factors
from aero.forces import Loads, SectionArrays, cross, effective_flap, flap_deflection
from aero.influence import system_with_plane_velocity
from aero.mirror import strip_pairs, symmetric_inputs
from aero.systems import DenseSystem, PairedSystem
from aero.vortex import model_constants
from geometry.cache import LockedCache, digest
from geometry.strips import Strips

__all__ = ["N_FLAP", "N_MAIN", "CoupledModel", "Elements", "cached_elements", "clear_caches"]


def clear_caches() -> None:
    """Forget every cached surface ``kappa``, factored system, strips digest and model map."""
    for c in (flap3d._KAPPA, _CACHE, _STRIP_DIGESTS, _MAPS):
        c.clear()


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
    # solve(rhs (N,B)) -> Gamma (N,B): the normalwash matrix A factored; apply(Gamma) -> (2N,B):
    # B_t, the induced velocity along (t1; t2) at the bound midpoints per Gamma
    # (aero.mirror: two half systems for a symmetric aircraft, else one LU and the full B_t)
    system: DenseSystem | PairedSystem
    t1: np.ndarray  # (N,3) see plane_basis
    t2: np.ndarray


def build_elements(
    strips: Strips, sec: SectionArrays, n_main: int = N_MAIN, n_flap: int = N_FLAP
) -> Elements:
    """Influence matrices and LU factors of the one-horseshoe-per-strip system, with flap
    factors from a chordwise-resolved solve (``n_main + n_flap > 1``)."""
    idx, r_a, r_b, r_col, fw = layout(strips, sec, 1, 0)
    t1, t2 = plane_basis(strips)
    pairs = strip_pairs(strips, sec.cla, sec.tau)
    system = system_with_plane_velocity(strips, r_a, r_b, r_col, t1, t2, pairs)
    kappa = flap_factors(strips, sec, n_main, n_flap, pairs)
    return Elements(r_col=r_col, flap_weight=fw * kappa, kappa=kappa, system=system, t1=t1, t2=t2)


def geometry_key(strips: Strips, sec: SectionArrays, *extra) -> bytes:
    """Hash of everything the factored system depends on: the strips' geometry, control chord
    fractions and control gains, which strips share a panel / surface / module (cores, flap
    groups), the section lift slopes and ``tau``, and ``extra`` (element counts, constants)."""
    return _strips_digest(strips) + digest(sec.cla, sec.tau) + repr(extra).encode()


# The strips' part of the key per Strips object: the analysis caches strips per aircraft, so a
# re-analysis (mass, CG, airspeed edits, GUI re-renders) would hash the same ~100 kB again.
# Keyed by identity (Strips holds arrays: no hash); the entry keeps the object alive so an id is
# never reused while cached.
_STRIP_DIGESTS = LockedCache(16, name="strip digests")


def _strips_digest(strips: Strips) -> bytes:
    hit = _STRIP_DIGESTS.get(id(strips))
    if hit is not None and hit[0] is strips:
        return hit[1]
    d = digest(*flap3d.strip_key_arrays(strips))
    got = _STRIP_DIGESTS.put(id(strips), (strips, d))
    return got[1] if got[0] is strips else d


_CACHE = LockedCache(8, name="factored systems")


def cached_elements(strips: Strips, sec: SectionArrays, n_main: int, n_flap: int) -> Elements:
    """:func:`build_elements`, memoised per strip geometry (LRU of 8): the GUI re-analyses on
    every edit and most edits (mass, airspeed, CG) do not change the geometry."""
    key = geometry_key(strips, sec, n_main, n_flap, KAPPA_STRIPS_PER_PANEL) + model_constants()
    el = _CACHE.get(key)
    if el is None:
        el = _CACHE.put(key, build_elements(strips, sec, n_main, n_flap))
    return el


def velocity_maps(points: np.ndarray, cg: np.ndarray, dirs) -> np.ndarray:
    """(6, len(dirs) N) maps from a state ``(vel, omega)`` (B,6) to the components of
    ``V_rel = -(vel + omega x (r - cg))`` along ``dirs`` (list of (N,3)) at ``points`` (N,3):
    ``V . d = -vel . d - omega . ((r - cg) x d)``, linear for a fixed geometry."""
    rel = points - cg
    return np.concatenate([-np.concatenate([d.T, cross(rel, d).T]) for d in dirs], axis=1)


# The state-linear maps and force vectors of a CoupledModel per (factored system, CG, density):
# a re-analysis after a mass or airspeed edit, or a GUI re-render, reuses them.  Keyed by the
# system's identity (the entry keeps it alive) and the CG's and density's bits.
_MAPS = LockedCache(8, name="coupled model maps")


def _model_maps(el: Elements, st: Strips, cg: np.ndarray, density: float) -> tuple:
    key = (id(el), np.asarray(cg, float).tobytes(), float(density))
    hit = _MAPS.get(key)
    if hit is not None and hit[0] is el:
        return hit[1]
    maps = _build_maps(el, st, cg, density)
    for a in maps:
        a.setflags(write=False)
    got = _MAPS.put(key, (el, maps))
    return got[1] if got[0] is el else maps


def _build_maps(el: Elements, st: Strips, cg: np.ndarray, density: float) -> tuple:
    """(m_col, m_mid, fm, cn, c1, c2, qa, qac) of :class:`CoupledModel` (see there)."""
    dl = st.r_b - st.r_a
    t1, t2 = el.t1, el.t2
    # (6, 3N): V.normal, V.t1, V.t2 at the collocation points; (6, 2N): V.t1, V.t2 at r_qc
    m_col = velocity_maps(el.r_col, cg, [st.normal, t1, t2])
    m_mid = velocity_maps(st.r_qc, cg, [t1, t2])
    c1, c2 = cross(t1, dl), cross(t2, dl)  # (v along t1 / t2) x dl; span_vec x dl = 0
    rel = st.r_qc - cg
    zero = np.zeros_like(t1)
    # rows: rho G a1, rho G a2 (Kutta-Joukowski), D a1, D a2 (profile drag), section moment
    fm = np.concatenate(
        [
            np.concatenate([c1, c2, t1, t2, zero]),
            np.concatenate(
                [cross(rel, c1), cross(rel, c2), cross(rel, t1), cross(rel, t2), st.span_vec]
            ),
        ],
        axis=1,
    )
    cn = cross(st.chord_vec, st.normal).T  # omega . (c x n) = (omega x c) . n
    qa = 0.5 * density * st.area
    return m_col, m_mid, fm, cn, c1, c2, qa, qa * st.chord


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
        keep_freed_memory()
        self.el = el = cached_elements(strips, sec, n_main, n_flap)
        maps = _model_maps(el, strips, self.cg, density)
        self._m_col, self._m_mid, self._fm, self._cn, self._c1, self._c2, self._qa, self._qac = maps
        self._alpha_l0 = sec.alpha_l0
        # inputs that keep a state mirror-symmetric (None: not a symmetric aircraft); such
        # states (trim, u, alpha, q, pitch-input perturbations) need only the sum half of a
        # paired system (aero.mirror)
        self._sym_inputs = None
        if isinstance(el.system, PairedSystem):
            self._sym_inputs = symmetric_inputs(el.system.pairs, sec, el.flap_weight)

    def _symmetric_states(self, vel, omega, controls) -> np.ndarray | None:
        """(B,) bool: states without sideslip, roll and yaw rate that move only mirror-symmetric
        inputs, on a mirror-symmetric aircraft (else None)."""
        if self._sym_inputs is None:
            return None
        sym = (vel[:, 1] == 0.0) & (omega[:, 0] == 0.0) & (omega[:, 2] == 0.0)
        if not self._sym_inputs.all():
            sym &= np.all(controls[:, ~self._sym_inputs] == 0.0, axis=1)
        return sym

    def evaluate(
        self, vel: np.ndarray, omega: np.ndarray, controls: np.ndarray, detail: bool = False
    ) -> Loads:
        """Forces and moments about the CG for a batch of states (see :mod:`aero.forces`).

        Parameters
        ----------
        vel : ndarray
            (B, 3) velocity of the aircraft through the air, body axes [m/s].
        omega : ndarray
            (B, 3) body rates [rad/s].
        controls : ndarray
            (B, K) control inputs [rad], in ``self.inputs`` order.
        detail : bool
            Also the per-strip arrays (cl, alpha, forces, lift per span).

        Returns
        -------
        Loads
            Force [N] and moment about the CG [N m], body axes, (B, 3) each.
        """
        st, sec, el, rho = self.strips, self.sec, self.el, self.density
        vel = np.atleast_2d(vel)
        omega = np.atleast_2d(omega)
        nb = vel.shape[0]
        controls = np.atleast_2d(controls).reshape(nb, len(self.inputs))
        n = st.n
        x = np.concatenate([vel, omega], axis=1)  # (B,6)
        d_eff = effective_flap(flap_deflection(controls, sec))  # (B,N)
        # boundary condition at the collocation points (V.n, V.t1, V.t2 there: (B,3N))
        rhs = boundary_rhs(x @ self._m_col, self._alpha_l0, el.flap_weight, d_eff)
        sym = self._symmetric_states(vel, omega, controls)
        g = el.system.solve(rhs.T, sym)  # (N,B); rhs.T is Fortran-ordered, as LAPACK wants it
        vind = el.system.apply(g, sym)  # (2N,B): induced flow along t1, t2 at the bound midpoints
        g = g.T
        vm = x @ self._m_mid
        ocn = omega @ self._cn
        if not detail:  # the per-strip factors of the totals in one compiled pass
            coef = strip_coefficients(g, vind, vm, ocn, d_eff, sec, st.chord, self._qa,
                                      self._qac, rho)  # fmt: skip
            fm = coef @ self._fm  # (B,6)
            return Loads(fm[:, :3], fm[:, 3:])
        a1 = vm[:, :n] + vind[:n].T
        a2 = vm[:, n:] + vind[n:].T
        vsm2 = a1 * a1 + a2 * a2
        vsm = np.sqrt(vsm2)
        cl = 2.0 * g / (vsm * st.chord)
        dcm_q = -sec.cla / 16.0 * (-st.chord * ocn / vsm)
        # profile drag along the in-plane flow and the section moment about span_vec
        cd = sec.cd0 + sec.cd1 * cl + sec.cd2 * cl * cl
        q = self._qa * vsm2
        dr = q * cd / vsm
        cm = sec.cm0 + sec.cm_delta * d_eff + dcm_q
        rg = rho * g
        coef = np.concatenate([rg * a1, rg * a2, dr * a1, dr * a2, self._qac * vsm2 * cm], axis=1)
        fm = coef @ self._fm  # (B,6)
        force, moment = fm[:, :3], fm[:, 3:]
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
