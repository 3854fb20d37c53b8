"""The coupled model's fast path (fused, projected Biot-Savart blocks; LU + projected induced
velocities; state-linear maps in ``evaluate``) against the plain reference formulas kept here:
the (P,E,3) :func:`aero.coupled.horseshoe_velocity` with the full core array, and the original
(B,N,3) evaluation with ``point_velocity`` / ``in_plane`` / ``profile_and_moment``."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from scipy.linalg import lu_solve

from aero import coupled
from aero.analysis import surface_sections
from aero.forces import (
    cross,
    effective_flap,
    flap_deflection,
    in_plane,
    pitch_rate_camber,
    point_velocity,
    profile_and_moment,
    refine_junctions,
    section_arrays,
)
from geometry.assembly import load_assembly
from geometry.layout import build_aircraft
from geometry.mass import mass_properties
from geometry.strips import make_strips


@cache
def _case(name: str, density: float = 12.0):
    asm = load_assembly(f"assets/aircraft/{name}.toml")
    ac = build_aircraft(asm)
    st = refine_junctions(make_strips(ac, density), ac)
    per, *_ = surface_sections(ac, st, asm.airspeed, asm.density, False)
    return asm, st, section_arrays(st, per, False), mass_properties(ac)


def _reference_velocity(st, recv, idx, r_a, r_b, points):
    rc = coupled.cross_surface_bound_core(st, recv, idx)
    trail = coupled.trailing_cores(coupled.core_radius(st)[idx], r_a, r_b)
    return coupled.horseshoe_velocity(points, r_a, r_b, rc, rc_trail=trail)


@pytest.mark.parametrize("name", ["3seg_twin", "5seg_twin", "5seg_vtail"])
def test_influence_matches_reference(name):
    _, st, sec, _ = _case(name)
    for n_main, n_flap in ((1, 0), (2, 2)):
        idx, r_a, r_b, r_col, _ = coupled._layout(st, sec, n_main, n_flap)
        ref = np.einsum("pek,pk->pe", _reference_velocity(st, idx, idx, r_a, r_b, r_col),
                        st.normal[idx])  # fmt: skip
        fast = coupled._normalwash(st, idx, r_a, r_b, r_col)
        assert np.abs(fast - ref).max() <= 1e-12 * np.abs(ref).max()


@pytest.mark.parametrize("name", ["3seg_twin", "5seg_twin", "5seg_vtail"])
def test_evaluate_matches_reference(name):
    asm, st, sec, mp = _case(name)
    model = coupled.CoupledModel(st, sec, mp.cg, asm.density)
    el, rho, cg = model.el, asm.density, model.cg
    rng = np.random.default_rng(1)
    nb = 7
    vel = asm.airspeed * np.column_stack([np.ones(nb), 0.05 * rng.standard_normal((nb, 2))])
    om = 0.5 * rng.standard_normal((nb, 3))
    ctl = 0.1 * rng.standard_normal((nb, len(model.inputs)))
    fast = model.evaluate(vel, om, ctl, detail=True)
    # reference: the original evaluation with the explicit induced-velocity operator
    idx, r_a, r_b, _, _ = coupled._layout(st, sec, 1, 0)
    vm = _reference_velocity(st, np.arange(st.n), idx, r_a, r_b, st.r_qc)
    d_eff = effective_flap(flap_deflection(ctl, sec))
    vcol = point_velocity(el.r_col, cg, vel, om)
    vn = np.einsum("bnk,nk->bn", vcol, st.normal)
    vp = in_plane(vcol, st.span_vec)
    vpm = np.sqrt(np.einsum("bnk,bnk->bn", vp, vp))
    rhs = -(vn + vpm * (-sec.alpha_l0 + el.flap_weight * d_eff))
    g = lu_solve(el.lu, rhs.T).T
    vmid = point_velocity(st.r_qc, cg, vel, om) + np.einsum("pek,be->bpk", vm, g)
    f_kj = rho * g[..., None] * cross(vmid, (st.r_b - st.r_a)[None])
    vsp = in_plane(vmid, st.span_vec)
    vsm = np.sqrt(np.einsum("bnk,bnk->bn", vsp, vsp))
    cl = 2.0 * g / (vsm * st.chord)
    dcm_q = -sec.cla / 16.0 * pitch_rate_camber(st, om, vsm)
    drag, mom = profile_and_moment(st, sec, vsp, cl, d_eff, dcm_q, rho)
    f = f_kj + drag
    force = f.sum(axis=1)
    moment = cross((st.r_qc - cg)[None], f).sum(axis=1) + mom.sum(axis=1)
    scale = np.abs(force).max()
    assert np.abs(fast.force - force).max() <= 1e-11 * scale
    assert np.abs(fast.moment - moment).max() <= 1e-11 * scale
    assert np.abs(fast.strip_force - f).max() <= 1e-11 * np.abs(f).max()
    assert np.abs(fast.cl - cl).max() <= 1e-11 * np.abs(cl).max()
