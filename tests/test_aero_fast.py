"""The coupled model's fast path (compiled, projected Biot-Savart kernel; LU + projected induced
velocities; state-linear maps in ``evaluate``) against the plain reference formulas kept here:
the (P,E,3) :func:`aero.vortex.horseshoe_velocity` with the full core array, and the original
(B,N,3) evaluation with ``point_velocity`` / ``in_plane`` / ``profile_and_moment``."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from aero import chordwise, coarsen, coupled, flap3d, grouping, influence, vortex
from aero.analysis import surface_sections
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
from geometry.layout import build_aircraft
from geometry.mass import mass_properties
from geometry.strips import make_strips


@cache
def _case(name: str, density: float = 12.0):
    asm = load_assembly(f"assets/aircraft/{name}.toml")
    ac = build_aircraft(asm)
    st = make_strips(ac, density)
    per, *_ = surface_sections(ac, st, asm.airspeed, asm.density, False)
    return asm, st, section_arrays(st, per, False), mass_properties(ac)


def _reference_velocity(st, recv, idx, r_a, r_b, points):
    rc = vortex.cross_surface_bound_core(st, recv, idx)
    trail = vortex.trailing_cores(vortex.core_radius(st)[idx], r_a, r_b)
    return vortex.horseshoe_velocity(points, r_a, r_b, rc, rc_trail=trail)


@pytest.mark.parametrize("name", ["3seg_twin", "5seg_twin", "5seg_vtail"])
def test_influence_matches_reference(name):
    _, st, sec, _ = _case(name)
    for n_main, n_flap in ((1, 0), (2, 2)):
        idx, r_a, r_b, r_col, _ = chordwise.layout(st, sec, n_main, n_flap)
        ref = np.einsum(
            "pek,pk->pe", _reference_velocity(st, idx, idx, r_a, r_b, r_col), st.normal[idx]
        )
        fast = influence.normalwash(st, idx, r_a, r_b, r_col)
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
    idx, r_a, r_b, _, _ = chordwise.layout(st, sec, 1, 0)
    vm = _reference_velocity(st, np.arange(st.n), idx, r_a, r_b, st.r_qc)
    d_eff = effective_flap(flap_deflection(ctl, sec))
    vcol = point_velocity(el.r_col, cg, vel, om)
    vn = np.einsum("bnk,nk->bn", vcol, st.normal)
    vp = in_plane(vcol, st.span_vec)
    vpm = np.sqrt(np.einsum("bnk,bnk->bn", vp, vp))
    rhs = -(vn + vpm * (-sec.alpha_l0 + el.flap_weight * d_eff))
    g = el.system.solve(rhs.T).T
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


def _reference_kappa(st, sec, n_main=2, n_flap=2):
    """kappa per surface group with the plain (P,E,3) Biot-Savart and a dense solve."""
    kappa = np.ones(st.n)
    cf = st.control_chord_fraction
    flapped = (cf > 0) & (cf < 1)
    for group in grouping.surface_groups(st):
        m = np.isin(st.surface, group)
        if not np.any(flapped[m]):
            continue
        fine = grouping.subset(st, m)
        sub, ssec = coarsen.coarsen(
            fine, chordwise.Sections(cla=sec.cla[m], tau=sec.tau[m]), flap3d.KAPPA_STRIPS_PER_PANEL
        )
        cflapped = (sub.control_chord_fraction > 0) & (sub.control_chord_fraction < 1)
        panels = np.unique(sub.panel[cflapped])
        sums = []
        for nm, nf in ((1, 0), (n_main, n_flap)):
            idx, r_a, r_b, r_col, fw = chordwise.layout(sub, ssec, nm, nf)
            a = np.einsum(
                "pek,pk->pe", _reference_velocity(sub, idx, idx, r_a, r_b, r_col), sub.normal[idx]
            )
            rhs = np.stack([np.where(sub.panel[idx] == p, -fw, 0.0) for p in panels], axis=1)
            gam = np.linalg.solve(a, rhs)
            sums.append(
                [
                    (gam[:, j] * sub.width[idx])[sub.panel[idx] == p].sum()
                    for j, p in enumerate(panels)
                ]
            )
        sk = np.ones(fine.n)
        for j, p in enumerate(panels):
            sk[(fine.panel == p) & flapped[m]] = sums[1][j] / sums[0][j]
        kappa[m] = sk
    return kappa


@pytest.mark.parametrize("name", ["3seg_twin", "5seg_twin", "5seg_vtail"])
@pytest.mark.parametrize("density", [12.0, 96.0])  # 96/m: the kappa lattice is coarser
def test_kappa_matches_reference(name, density):
    _, st, sec, _ = _case(name, density)
    coupled.clear_caches()
    fast = flap3d.flap_factors(st, sec, 2, 2)
    assert np.abs(fast - _reference_kappa(st, sec)).max() <= 1e-10
    assert np.all(fast[(st.control_chord_fraction <= 0) | (st.control_chord_fraction >= 1)] == 1)


def test_coarse_kappa_lattice():
    """The kappa lattice spans exactly the fine strips of each panel, keeps junction edges and
    control ends, and is a pure function of the strips."""
    for name in ("3seg_twin", "5seg_vtail"):
        _, st, sec, _ = _case(name, 96.0)
        ssec = chordwise.Sections(cla=sec.cla, tau=sec.tau)
        c, csec = coarsen.coarsen(st, ssec, flap3d.KAPPA_STRIPS_PER_PANEL)
        assert c.n < st.n
        for p in np.unique(st.panel):
            f, k = st.panel == p, c.panel == p
            assert np.allclose(c.width[k].sum(), st.width[f].sum(), rtol=1e-9)
            assert np.allclose((c.chord * c.width)[k].sum(), (st.chord * st.width)[f].sum())
            for cf in np.unique(st.control_chord_fraction[f]):
                fw = st.width[f & (st.control_chord_fraction == cf)].sum()
                assert np.isclose(c.width[k & (c.control_chord_fraction == cf)].sum(), fw)
        c2, _ = coarsen.coarsen(st, ssec, flap3d.KAPPA_STRIPS_PER_PANEL)
        assert all(np.array_equal(getattr(c, f), getattr(c2, f)) for f in ("r_a", "r_b", "chord"))


def test_surface_groups():
    _, st, _, _ = _case("3seg_twin")
    names = [sorted(st.surface_names[i] for i in g) for g in grouping.surface_groups(st)]
    assert sorted(names) == [
        ["tail_l.horizontal", "tail_l.vertical"],
        ["tail_r.horizontal", "tail_r.vertical"],
        ["wing"],
    ]


def test_result_independent_of_edit_history():
    """Same aircraft -> bitwise the same derivatives, whatever was analysed (and cached) before."""
    from aero.analysis import analyze
    from geometry.assembly import set_field

    asm = load_assembly("assets/aircraft/5seg_vtail.toml")
    kw = dict(density=48.0)
    coupled.clear_caches()
    fresh = analyze(asm, **kw).derivatives
    coupled.clear_caches()
    for span in (0.52, 0.47):  # edits of one module, then back
        analyze(set_field(asm, "right2", "span", span), **kw)
    analyze(set_field(asm, "left1", "span", 0.45), **kw)
    coupled._CACHE.clear()  # the surface kappas stay: only they are reused
    again = analyze(asm, **kw).derivatives
    cached = analyze(asm, **kw).derivatives
    assert again == fresh
    assert cached == fresh


def test_coincident_pairs_match_the_kd_tree():
    """The compiled sweep finds exactly ``cKDTree.query_pairs``' pairs (the reference), on the
    trailing-leg lines of the reference aircraft and on random clustered points."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(5)
    cases = []
    for name in ("3seg_twin", "5seg_vtail"):
        _, st, sec, _ = _case(name, 96.0)
        for lay in ((1, 0), (2, 2)):
            _, r_a, r_b, _, _ = chordwise.layout(st, sec, *lay)
            pts = np.concatenate([r_a, r_b])
            cases.append(pts - pts[:, :1] * np.array([1.0, 0.0, 0.0]))  # x = 0, as projected
    base = rng.uniform(-1, 1, (60, 3))
    cases.append(base[rng.integers(0, 60, 400)] + rng.normal(0, 1e-7, (400, 3)))
    for pts in cases:
        got = {tuple(p) for p in vortex.coincident_pairs(pts, 1e-7).tolist()}
        ref = {tuple(p) for p in cKDTree(pts).query_pairs(1e-7, output_type="ndarray").tolist()}
        assert got == ref and len(ref) > 0


@pytest.mark.parametrize("name", ["3seg_twin", "5seg_vtail"])
def test_strip_kernels_match_numpy(name):
    """The compiled boundary-condition and per-strip coefficient passes against their NumPy
    formulas (aero.coupled_kernels): the same operations in the same order, so equal to
    1e-15 of the largest value (bitwise on this machine)."""
    from aero import coupled_kernels as ck

    asm, st, sec, mp = _case(name)
    model = coupled.CoupledModel(st, sec, mp.cg, asm.density)
    rng = np.random.default_rng(2)
    nb, n = 9, st.n
    vc = rng.standard_normal((nb, 3 * n)) * asm.airspeed
    d_eff = 0.1 * rng.standard_normal((nb, n))
    args = (vc, sec.alpha_l0, model.el.flap_weight, d_eff)
    ref, got = ck.boundary_rhs_numpy(*args), ck.boundary_rhs(*args)
    assert np.abs(got - ref).max() <= 1e-15 * np.abs(ref).max()
    g = rng.standard_normal((nb, n))
    vind = rng.standard_normal((2 * n, nb))
    vm = asm.airspeed * (1.0 + rng.random((nb, 2 * n)))
    ocn = rng.standard_normal((nb, n))
    args = (g, vind, vm, ocn, d_eff, sec, st.chord, model._qa, model._qac, asm.density)
    ref, got = ck.strip_coefficients_numpy(*args), ck.strip_coefficients(*args)
    assert np.abs(got - ref).max() <= 1e-15 * np.abs(ref).max()
    # and the evaluation's totals through the kernels equal the detailed (NumPy) path's
    vel = np.tile([asm.airspeed, 0.5, 1.0], (nb, 1))
    om = 0.2 * rng.standard_normal((nb, 3))
    ctl = 0.05 * rng.standard_normal((nb, len(model.inputs)))
    fast, det = model.evaluate(vel, om, ctl), model.evaluate(vel, om, ctl, detail=True)
    assert np.abs(fast.force - det.force).max() <= 1e-14 * np.abs(det.force).max()


def test_batch_evaluates_each_distinct_state_once():
    """The analysis' stability batch evaluates repeated states once (aero.analysis): the same
    loads as evaluating every row, to rounding."""
    from aero.analysis import _evaluate_distinct

    asm, st, sec, mp = _case("5seg_vtail")
    model = coupled.CoupledModel(st, sec, mp.cg, asm.density)
    rng = np.random.default_rng(4)
    vel = asm.airspeed * np.column_stack([np.ones(6), 0.05 * rng.standard_normal((6, 2))])
    om = 0.1 * rng.standard_normal((6, 3))
    ctl = 0.05 * rng.standard_normal((6, len(model.inputs)))
    rep = [0, 1, 2, 0, 3, 4, 1, 5, 5]
    calls = []
    real = model.evaluate
    model.evaluate = lambda v, *a: calls.append(len(v)) or real(v, *a)
    got = _evaluate_distinct(model, vel[rep], om[rep], ctl[rep])
    assert calls == [6]
    ref = real(vel[rep], om[rep], ctl[rep])
    assert np.abs(got.force - ref.force).max() <= 1e-13 * np.abs(ref.force).max()
    assert np.abs(got.moment - ref.moment).max() <= 1e-13 * np.abs(ref.force).max()


def test_spread_min_matches_numpy():
    """The compiled min-propagation of the trailing cores against numpy's minimum.at rounds."""
    rng = np.random.default_rng(9)
    rc = rng.random(300)
    pairs = np.sort(rng.integers(0, 300, (400, 2)), axis=1)
    for rounds in (1, 3):
        got = vortex._spread_min(rc, pairs, rounds)
        assert np.array_equal(got, vortex.spread_min_numpy(rc, pairs, rounds))


def test_single_surface_groups_have_no_junction_edges():
    """coarsen skips the junction test on a single surface: a junction edge is where another
    surface's panel ends, so there is none (checked on every group of one surface here)."""
    from geometry.junctions import junction_edges

    for name in ("3seg_twin", "5seg_twin", "5seg_vtail"):
        _, st, _, _ = _case(name, 96.0)
        for group in grouping.surface_groups(st):
            sub = grouping.subset(st, np.isin(st.surface, group))
            if len(np.unique(sub.surface)) == 1:
                assert not junction_edges(sub).any()
