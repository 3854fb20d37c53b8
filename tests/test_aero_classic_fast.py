"""The classic model's fast evaluation (state-linear maps, one product for the totals) against
its original (B,N,3) formulation kept here as the reference: loads to 1e-12 and every
derivative of ``analyze`` to 1e-9 relative (1e-11 absolute for the ~0 ones)."""

from __future__ import annotations

import numpy as np
import pytest

from aero import classic
from aero.analysis import analyze, surface_sections
from aero.forces import (
    cross,
    effective_flap,
    flap_deflection,
    in_plane,
    pitch_rate_camber,
    point_velocity,
    profile_and_moment,
    section_arrays,
)
from geometry.assembly import load_assembly
from geometry.conventions import Y_AXIS
from geometry.layout import build_aircraft
from geometry.mass import mass_properties
from geometry.strips import make_strips


def reference_evaluate(self, vel, omega, controls, detail=False):
    """The original ClassicModel.evaluate (explicit vectors per state and strip)."""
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
        a = np.arctan2(
            np.einsum("bnk,nk->bn", v, st.normal), np.einsum("bnk,nk->bn", v, st.chord_vec)
        )
        return a, self.a * (a - sec.alpha_l0 + sec.tau * d_eff)

    alpha, cl = section_cl(vcol)
    if self.wing_surface >= 0 and np.any(self.in_wash):
        vp = in_plane(vqc, st.span_vec)
        qa = 0.5 * rho * np.einsum("bnk,bnk->bn", vp, vp) * st.area
        wm = self.is_wing & (st.surface == self.wing_surface)
        cl_w = (qa[:, wm] * cl[:, wm]).sum(axis=1) / (qinf * self.s_w)
        eps = 2.0 * cl_w / (np.pi * self.ar_w)
        d = cross(Y_AXIS[None], -vel / vinf[:, None])
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        wash = (eps * vinf)[:, None, None] * d[:, None, :] * self.in_wash[None, :, None]
        vcol = vcol + wash
        vqc = vqc + wash
        alpha, cl = section_cl(vcol)
    vp = in_plane(vqc, st.span_vec)
    vpm2 = np.einsum("bnk,bnk->bn", vp, vp)
    qa = 0.5 * rho * vpm2 * st.area
    cl_s = (qa * cl) @ self._onehot / (qinf[:, None] * self.surf_area[None])
    cdi = cl * (cl_s / (np.pi * self.e * self.ar[None]))[:, st.surface]
    lift_dir = cross(vp, st.span_vec[None])
    lift_dir /= np.linalg.norm(lift_dir, axis=-1, keepdims=True)
    lift = (qa * cl)[..., None] * lift_dir
    dcm_q = -sec.cla / 16.0 * pitch_rate_camber(st, omega, np.sqrt(vpm2))
    drag, mom = profile_and_moment(st, sec, vp, cl, d_eff, dcm_q, rho, extra_cd=cdi)
    f = lift + drag
    force = f.sum(axis=1)
    moment = cross((st.r_qc - self.cg)[None], f).sum(axis=1) + mom.sum(axis=1)
    return classic.Loads(force, moment, cl, alpha, f, (qa * cl) / st.width)


NAMES = ["3seg_twin", "5seg_twin", "5seg_vtail"]


@pytest.mark.parametrize("name", NAMES)
def test_classic_evaluate_matches_reference(name):
    asm = load_assembly(f"assets/aircraft/{name}.toml")
    ac = build_aircraft(asm)
    st = make_strips(ac, 24.0)
    per, *_ = surface_sections(ac, st, asm.airspeed, asm.density, False)
    sec = section_arrays(st, per, False)
    model = classic.ClassicModel(ac, st, sec, mass_properties(ac).cg, asm.density)
    rng = np.random.default_rng(2)
    nb = 9
    vel = asm.airspeed * np.column_stack([np.ones(nb), 0.08 * rng.standard_normal((nb, 2))])
    om = 0.5 * rng.standard_normal((nb, 3))
    ctl = 0.1 * rng.standard_normal((nb, len(model.inputs)))
    fast = model.evaluate(vel, om, ctl, detail=True)
    ref = reference_evaluate(model, vel, om, ctl)
    scale = np.abs(ref.force).max()
    assert np.abs(fast.force - ref.force).max() <= 1e-12 * scale
    assert np.abs(fast.moment - ref.moment).max() <= 1e-12 * scale
    assert np.abs(fast.strip_force - ref.strip_force).max() <= 1e-12 * np.abs(ref.strip_force).max()
    assert np.abs(fast.cl - ref.cl).max() <= 1e-12 * np.abs(ref.cl).max()
    assert np.allclose(fast.alpha, ref.alpha, rtol=0, atol=1e-14)
    assert (
        np.abs(fast.lift_per_span - ref.lift_per_span).max()
        <= 1e-12 * np.abs(ref.lift_per_span).max()
    )


@pytest.mark.parametrize("name", NAMES)
def test_classic_derivatives_match_reference(name, monkeypatch):
    asm = load_assembly(f"assets/aircraft/{name}.toml")
    fast = analyze(asm, model="classic").derivatives
    monkeypatch.setattr(classic.ClassicModel, "evaluate", reference_evaluate)
    ref = analyze(asm, model="classic").derivatives
    assert set(fast) == set(ref)
    for k, v in ref.items():  # ~0 terms (CL_u ~ 1e-12) are finite-difference round-off
        assert abs(fast[k] - v) <= 1e-9 * max(abs(v), 1e-2), (k, fast[k], v)
