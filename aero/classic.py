"""The ``classic`` 3D model: the source study's per-surface finite-span corrections.

Each lifting surface (``Strips.surface``) is corrected from its own aspect ratio, recomputed
from the strips (so it changes as modules are added):

* lift slope ``a = a0 / (1 + a0 / (pi e AR))`` (lifting line, ``a0`` the area-weighted 2D slope,
  ``e = SPAN_EFFICIENCY``), applied to every strip of the surface;
* ``AR = b^2 / S`` with ``b`` the surface's length along its span (a V-tail unfolded, each of
  twin horizontal tails on its own); a vertical fin standing on a boom or tail plane gets the
  end-plate image ``AR = 2 h^2 / S``;
* induced drag ``CDi = CL_s^2 / (pi e AR)`` per surface, spread over its strips as
  ``cd_i = cl_i CL_s / (pi e AR)``;
* wing downwash at the tails (surfaces other than the wing, behind it):
  ``eps = 2 CL_w / (pi AR_w)`` -- i.e. ``d eps/d alpha = 2 a_w / (pi AR_w)`` and ``eps0`` from the
  wing's ``CL0`` -- as a velocity ``eps |V|`` normal to the free stream in the symmetry plane;
* no other spanwise induction: each strip sees the free stream plus rotation at its
  collocation point (the generalised 3/4-chord point, which gives thin-airfoil theory's
  pitch-rate lift), with the section moments of :mod:`aero.forces`.

Known accuracy against AVL (docs/validation.md): 50-85 % off on Cl_p and Cl_delta_a (no spanwise
induction) and ~70 % on a V-tail's sideslip/yaw terms; kept to compare with the source study.
"""

from __future__ import annotations

import numpy as np

from aero.blas import use_blas_threads
from aero.forces import Loads, SectionArrays, cross, effective_flap, flap_deflection
from geometry.aircraft import Aircraft
from geometry.cache import LockedCache, digest
from geometry.conventions import Y_AXIS
from geometry.strips import Strips

SPAN_EFFICIENCY = 0.95
#: State-linear maps per geometry + CG (a few entries: warm re-analyses reuse them).
_MAPS = LockedCache(8, name="classic maps")


def surface_aspect_ratios(aircraft: Aircraft, strips: Strips) -> tuple[np.ndarray, np.ndarray]:
    """(AR, S) per surface (in ``strips.surface_names`` order)."""
    ns = len(strips.surface_names)
    ar, area = np.zeros(ns), np.zeros(ns)
    for s in range(ns):
        m = strips.surface == s
        S = float(strips.area[m].sum())
        b = float(strips.width[m].sum())
        kind = aircraft.panels[int(strips.panel[m][0])].kind
        ar[s] = 2.0 * b * b / S if kind == "vertical" else b * b / S
        area[s] = S
    return ar, area


class ClassicModel:
    """Batched evaluator of the classic model (see module docstring)."""

    name = "classic"

    def __init__(
        self,
        aircraft: Aircraft,
        strips: Strips,
        sec: SectionArrays,
        cg: np.ndarray,
        density: float,
        e: float = SPAN_EFFICIENCY,
    ):
        self.strips, self.sec, self.cg, self.density = strips, sec, np.asarray(cg, float), density
        self.inputs = sec.inputs
        self.e = e
        ar, area = surface_aspect_ratios(aircraft, strips)
        self.ar, self.surf_area = ar, area
        ns = len(strips.surface_names)
        on = [strips.surface == s for s in range(ns)]
        a0 = np.array([np.average(sec.cla[m], weights=strips.area[m]) for m in on])
        self.a_surf = a0 / (1.0 + a0 / (np.pi * e * ar))
        self.a = self.a_surf[strips.surface]
        kinds = np.array([aircraft.panels[int(p)].kind for p in strips.panel])
        self.is_wing = kinds == "wing"
        wing_surfs = np.unique(strips.surface[self.is_wing])
        if len(wing_surfs):
            w = wing_surfs[np.argmax(area[wing_surfs])]
            self.wing_surface = int(w)
            self.ar_w = float(ar[w])
            self.s_w = float(area[w])
            xw = np.average(
                strips.r_qc[strips.surface == w, 0], weights=strips.area[strips.surface == w]
            )
            self.in_wash = (~self.is_wing) & (strips.r_qc[:, 0] < xw)
        else:
            self.wing_surface, self.in_wash = -1, np.zeros(strips.n, bool)
        self.r_col = (
            strips.r_qc + (strips.chord * sec.cla / (4 * np.pi))[:, None] * strips.chord_vec
        )
        self._onehot = np.stack([strips.surface == s for s in range(ns)], axis=1).astype(float)

    def _prepare(self) -> None:
        """State-linear maps (as in the coupled model): the flow components ``V.n``, ``V.c`` at
        the collocation points and along the plane basis ``t1, t2`` at the quarter chord are
        ``(B,6) @ (6,kN)`` products of the state ``(vel, omega)``; the totals are one
        ``(B,3N) @ (3N,6)`` product of per-strip coefficients with fixed vectors."""
        st = self.strips
        key = digest(
            st.r_qc,
            st.normal,
            st.chord_vec,
            st.span_vec,
            st.chord,
            self.r_col,
            self.cg,
            self.sec.cla,
            self.in_wash,
            self.wing_surface,
        )
        maps = _MAPS.get_or_compute(key, self._maps)
        for k, v in maps.items():
            setattr(self, k, v)
        self._wm = self.is_wing & (st.surface == self.wing_surface)
        self._qa0 = 0.5 * self.density * st.area
        self._cdi_scale = 1.0 / (np.pi * self.e * self.ar)

    def _maps(self) -> dict:
        from aero.coupled import plane_basis, velocity_maps

        st = self.strips
        t1, t2 = plane_basis(st)
        rel = st.r_qc - self.cg
        zero = np.zeros_like(t1)
        iw = np.flatnonzero(self.in_wash) if self.wing_surface >= 0 else np.zeros(0, int)
        fm = np.concatenate(
            [
                np.concatenate([t1, t2, zero]),
                np.concatenate([cross(rel, t1), cross(rel, t2), st.span_vec]),
            ],
            axis=1,
        )
        return {
            "_t1": t1,
            "_t2": t2,
            "_m_col": velocity_maps(self.r_col, self.cg, [st.normal, st.chord_vec]),
            "_m_qc": velocity_maps(st.r_qc, self.cg, [t1, t2]),
            "_fm": fm,
            "_cn": np.ascontiguousarray(cross(st.chord_vec, st.normal).T),  # (omega x c) . n
            "_cmq": self.sec.cla * st.chord / 16.0,
            # strips in the wing's downwash, the directions it is projected on there (3, 4 nw)
            "_iw": iw,
            "_wash_dirs": np.ascontiguousarray(
                np.concatenate([st.normal[iw], st.chord_vec[iw], t1[iw], t2[iw]]).T
            ),
        }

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
        if not hasattr(self, "_fm"):
            use_blas_threads()  # small products: one BLAS thread (aero.blas)
            self._prepare()
        return self._evaluate(vel, omega, controls, detail)

    def _evaluate(self, vel, omega, controls, detail):
        st, sec, n = self.strips, self.sec, self.strips.n
        vel = np.atleast_2d(vel)
        omega = np.atleast_2d(omega)
        controls = np.atleast_2d(controls).reshape(vel.shape[0], len(self.inputs))
        d_eff = effective_flap(flap_deflection(controls, sec))
        vinf = np.sqrt(np.einsum("bk,bk->b", vel, vel))
        qinf = 0.5 * self.density * vinf * vinf
        x = np.concatenate([vel, omega], axis=1)  # (B,6)
        vc = x @ self._m_col
        vn, vch = vc[:, :n], vc[:, n:]
        vq = x @ self._m_qc
        a1, a2 = vq[:, :n], vq[:, n:]
        flap = -sec.alpha_l0 + sec.tau * d_eff
        alpha = np.arctan2(vn, vch)
        cl = self.a * (alpha + flap)
        iw = self._iw
        if len(iw):  # wing downwash at the tails: only their columns change
            wm = self._wm
            qa_w = self._qa0[wm] * (a1[:, wm] ** 2 + a2[:, wm] ** 2)
            cl_w = np.einsum("bn,bn->b", qa_w, cl[:, wm]) / (qinf * self.s_w)
            eps = 2.0 * cl_w / (np.pi * self.ar_w)
            d = cross(Y_AXIS[None], -vel / vinf[:, None])  # down, normal to the free stream
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            wash = (eps * vinf)[:, None] * (d @ self._wash_dirs)  # (B, 4 nw)
            nw = len(iw)
            a_w = np.arctan2(vn[:, iw] + wash[:, :nw], vch[:, iw] + wash[:, nw : 2 * nw])
            alpha[:, iw] = a_w
            cl[:, iw] = self.a[iw] * (a_w + flap[:, iw])
            a1 = a1.copy()
            a2 = a2.copy()
            a1[:, iw] += wash[:, 2 * nw : 3 * nw]
            a2[:, iw] += wash[:, 3 * nw :]
        vpm2 = a1 * a1 + a2 * a2
        vpm = np.sqrt(vpm2)
        qa = self._qa0 * vpm2
        qacl = qa * cl
        cl_s = (qacl @ self._onehot) / qinf[:, None]  # (B,S) CL_s * S_s
        cl_s = cl_s / self.surf_area[None]
        # cd = cd0 + cd1 cl + cd2 cl^2 + cd_i,  cd_i = cl CL_s / (pi e AR)
        cd = sec.cd2 * cl
        cd += sec.cd1
        cd += (cl_s * self._cdi_scale[None])[:, st.surface]
        cd *= cl
        cd += sec.cd0
        # cm = cm0 + cm_delta eta delta_f + dcm_q,  dcm_q = cla c/16 (omega . (c x n))/|V_perp|
        dcm_q = omega @ self._cn
        dcm_q *= self._cmq
        dcm_q /= vpm
        cm = sec.cm_delta * d_eff
        cm += sec.cm0
        cm += dcm_q
        lw = qacl / vpm  # lift along (a2 t1 - a1 t2)/|v|: (v x span_vec) = a2 t1 - a1 t2
        dw = qa * cd / vpm  # profile + induced drag along (a1 t1 + a2 t2)/|v|
        f1 = lw * a2 + dw * a1
        f2 = dw * a2 - lw * a1
        fm = np.concatenate([f1, f2, qa * st.chord * cm], axis=1) @ self._fm
        force, moment = fm[:, :3], fm[:, 3:]
        if not detail:
            return Loads(force, moment)
        f = f1[..., None] * self._t1 + f2[..., None] * self._t2
        return Loads(force, moment, cl, alpha, f, qacl / st.width)
