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

Known accuracy against AVL (issue 3): 50-85 % off on Cl_p and Cl_delta_a (no spanwise
induction) and ~70 % on a V-tail's sideslip/yaw terms; kept to compare with the source study.
"""

from __future__ import annotations

import numpy as np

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
from geometry.aircraft import Aircraft
from geometry.conventions import Y_AXIS
from geometry.strips import Strips

SPAN_EFFICIENCY = 0.95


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

    def evaluate(
        self, vel: np.ndarray, omega: np.ndarray, controls: np.ndarray, detail: bool = False
    ) -> Loads:
        st, sec, rho = self.strips, self.sec, self.density
        vel = np.atleast_2d(vel)
        omega = np.atleast_2d(omega)
        controls = np.atleast_2d(controls).reshape(vel.shape[0], len(self.inputs))
        d_eff = effective_flap(flap_deflection(controls, sec))
        vinf = np.linalg.norm(vel, axis=1)
        qinf = 0.5 * rho * vinf**2
        vcol = point_velocity(self.r_col, self.cg, vel, omega)
        vqc = point_velocity(st.r_qc, self.cg, vel, omega)

        def section_cl(v):
            a = np.arctan2(np.einsum("bnk,nk->bn", v, st.normal),
                           np.einsum("bnk,nk->bn", v, st.chord_vec))  # fmt: skip
            return a, self.a * (a - sec.alpha_l0 + sec.tau * d_eff)

        alpha, cl = section_cl(vcol)
        if self.wing_surface >= 0 and np.any(self.in_wash):
            vp = in_plane(vqc, st.span_vec)
            qa = 0.5 * rho * np.einsum("bnk,bnk->bn", vp, vp) * st.area
            wm = self.is_wing & (st.surface == self.wing_surface)
            cl_w = (qa[:, wm] * cl[:, wm]).sum(axis=1) / (qinf * self.s_w)
            eps = 2.0 * cl_w / (np.pi * self.ar_w)
            d = cross(Y_AXIS[None], -vel / vinf[:, None])  # down, normal to the free stream
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            wash = (eps * vinf)[:, None, None] * d[:, None, :] * self.in_wash[None, :, None]
            vcol = vcol + wash
            vqc = vqc + wash
            alpha, cl = section_cl(vcol)
        vp = in_plane(vqc, st.span_vec)
        vpm2 = np.einsum("bnk,bnk->bn", vp, vp)
        qa = 0.5 * rho * vpm2 * st.area
        cl_s = (qa * cl) @ self._onehot / (qinf[:, None] * self.surf_area[None])  # (B,S)
        cdi = cl * (cl_s / (np.pi * self.e * self.ar[None]))[:, st.surface]
        lift_dir = cross(vp, st.span_vec[None])
        lift_dir /= np.linalg.norm(lift_dir, axis=-1, keepdims=True)
        lift = (qa * cl)[..., None] * lift_dir
        dcm_q = -sec.cla / 16.0 * pitch_rate_camber(st, omega, np.sqrt(vpm2))
        drag, mom = profile_and_moment(st, sec, vp, cl, d_eff, dcm_q, rho, extra_cd=cdi)
        f = lift + drag
        force = f.sum(axis=1)
        moment = cross((st.r_qc - self.cg)[None], f).sum(axis=1) + mom.sum(axis=1)
        if not detail:
            return Loads(force, moment)
        return Loads(force, moment, cl, alpha, f, (qa * cl) / st.width)
