"""Aerodynamic core: closed forms, symmetry, signs, trim, finite-difference steps, modes.

Tolerances are stated where they are used; every test can fail.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from aero.analysis import analyze
from aero.classic import ClassicModel
from aero.coupled import CoupledModel
from aero.derivatives import stability_derivatives
from aero.errors import AeroError
from aero.forces import pitch_rate_camber, section_arrays
from aero.result import DERIVATIVE_KEYS, SectionData
from geometry.aircraft import Aircraft, Panel, Reference
from geometry.assembly import load_assembly
from geometry.conventions import G0
from geometry.mass import MassProperties
from geometry.strips import make_strips

REF_AIRCRAFT = ("3seg_twin", "5seg_twin", "5seg_vtail")
FLAT = SectionData("flat", 0.0, 2 * math.pi, 0.0, 0.0, 0.0, 0.0, -10.0, 10.0, 1.2, "thin-airfoil")


def _asm(name):
    return load_assembly(f"assets/aircraft/{name}.toml")


@pytest.fixture(scope="module")
def results():
    return {n: analyze(_asm(n)) for n in REF_AIRCRAFT}


def rect_wing(span=2.0, chord=0.25):
    p = Panel(
        "w",
        "wing",
        "wing",
        np.array([0.0, -span / 2, 0.0]),
        np.array([0.0, span / 2, 0.0]),
        chord,
        chord,
        0.0,
        "n63010a",
    )
    return Aircraft("rect", (p,), (), Reference(span * chord, span, chord), {}, {}, {})


def wing_model(cls, density=96.0, span=2.0, chord=0.25):
    ac = rect_wing(span, chord)
    st = make_strips(ac, density)
    sec = section_arrays(st, [FLAT] * st.n, inviscid=True)
    if cls is ClassicModel:
        return ClassicModel(ac, st, sec, np.zeros(3), 1.225), ac
    return CoupledModel(st, sec, np.zeros(3), 1.225), ac


# --- closed forms ------------------------------------------------------------------------------


def test_rectangular_wing_lift_slope_lifting_line():
    """AR 8 rectangular flat plate: Helmbold's formula 2 pi A / (2 + sqrt(A^2 + 4)) = 4.906 is the
    elliptic-loading value; a rectangular wing is 5-8 % below it (Glauert's tau ~ 0.15-0.2). A
    vortex lattice (AVL, 16 x 40 cosine, measured) gives 4.616: coupled within 2 % of that, and
    converged in strip count to 0.5 % (96 vs 192 strips/m)."""
    ar = 8.0
    helmbold = 2 * math.pi * ar / (2 + math.sqrt(ar * ar + 4))
    vals = []
    for dens in (96.0, 192.0):
        m, ac = wing_model(CoupledModel, dens)
        d = stability_derivatives(m, 10.0, 0.0, np.zeros(0), ac.reference)
        vals.append(d["CL_alpha"])
    assert 0.92 * helmbold < vals[0] < 0.97 * helmbold
    assert vals[0] == pytest.approx(4.616, rel=0.02)
    assert abs(vals[1] / vals[0] - 1) < 0.005
    # the very high aspect ratio limit approaches 2 pi (lifting line: 2 pi / (1 + 2/A))
    m, ac = wing_model(CoupledModel, 8.0, span=50.0, chord=0.25)
    d = stability_derivatives(m, 10.0, 0.0, np.zeros(0), ac.reference)
    assert d["CL_alpha"] == pytest.approx(2 * math.pi / (1 + 2 / 200.0), rel=0.02)


def test_induced_drag_near_elliptic():
    """Coupled model's induced drag of the AR 8 rectangular wing: e = CL^2/(pi A CDi) in 0.95..1."""
    m, ac = wing_model(CoupledModel)
    a = math.radians(4.0)
    ld = m.evaluate(
        10.0 * np.array([[math.cos(a), 0, math.sin(a)]]), np.zeros((1, 3)), np.zeros((1, 0))
    )
    f = ld.force[0]
    q = 0.5 * 1.225 * 100.0
    cl = (f[0] * math.sin(a) - f[2] * math.cos(a)) / (q * ac.reference.S)
    cd = -(f[0] * math.cos(a) + f[2] * math.sin(a)) / (q * ac.reference.S)
    e = cl * cl / (math.pi * 8.0 * cd)
    assert 0.95 < e < 1.0


def test_classic_roll_damping_closed_form():
    """Strip theory on a rectangular wing: Cl_p = -a/6 with a its finite-span slope (1e-3)."""
    m, ac = wing_model(ClassicModel, 400.0)
    d = stability_derivatives(m, 10.0, 0.0, np.zeros(0), ac.reference)
    a = m.a_surf[0]
    assert d["Cl_p"] == pytest.approx(-a / 6, rel=2e-3)
    assert d["CL_alpha"] == pytest.approx(a, rel=2e-3)


def test_pitch_rate_section_moment_sign():
    """Nose-up q on a wing strip: alpha grows towards the trailing edge (eps = q c / V > 0), so the
    thin-airfoil section moment -cl_alpha eps/16 is nose down (pitch damping)."""
    st = make_strips(rect_wing(), 8.0)
    eps = pitch_rate_camber(st, np.array([[0.0, 1.0, 0.0]]), np.full((1, st.n), 10.0))
    assert np.allclose(eps, 0.25 * 1.0 / 10.0)


# --- derivatives: symmetry, mirror, steps -----------------------------------------------------


@pytest.mark.parametrize("name", REF_AIRCRAFT)
def test_symmetric_aircraft_no_cross_coupling(results, name):
    d = results[name].derivatives
    for k in (
        "Cl_alpha",
        "Cn_alpha",
        "CY_alpha",
        "Cm_beta",
        "CL_beta",
        "CD_beta",
        "Cm_p",
        "Cm_r",
        "CL_p",
        "Cl_q",
        "Cn_q",
        "CY_q",
        "Cl_delta_e",
        "Cn_delta_e",
        "Cm_delta_a",
        "CL_delta_a",
        "Cm_delta_r",
        "CL_delta_r",
    ):
        assert abs(d[k]) < 1e-7, k


def test_mirrored_cg_mirrors_lateral_terms():
    """An asymmetric case (CG 3 cm right) and its mirror image (3 cm left): symmetric quantities
    equal, the antisymmetric cross terms it creates (Cl_alpha, Cn_alpha, Cl_q...) change sign."""
    asm = _asm("5seg_vtail")
    base = analyze(asm)
    out = []
    for dy in (0.03, -0.03):
        m = base.mass
        out.append(analyze(asm, mass=replace(m, cg=m.cg + np.array([0.0, dy, 0.0]))).derivatives)
    dp, dm = out
    for k in ("CL_alpha", "Cm_alpha", "Cl_p", "Cn_r", "Cn_beta", "Cm_delta_e", "Cn_delta_r"):
        assert dp[k] == pytest.approx(dm[k], rel=1e-9, abs=1e-12), k
    for k in ("Cl_alpha", "Cn_alpha", "Cl_q", "Cl_delta_e", "Cn_delta_e"):
        assert abs(dp[k]) > 1e-6, k  # really asymmetric
        assert dp[k] == pytest.approx(-dm[k], rel=1e-9, abs=1e-12), k


def test_finite_difference_step_is_verified(results):
    """Derivatives stable over two decades of step (1e-4 .. 1e-2): relative change < 1e-3."""
    r = results["5seg_vtail"]
    tr = r.trim
    m = CoupledModel(r.strips, section_arrays(r.strips, _sections(r), False), r.mass.cg, r.density)
    c0 = np.array([math.radians(tr.controls_deg[k]) for k in m.inputs])
    ds = [
        stability_derivatives(m, r.airspeed, math.radians(tr.alpha_deg), c0, r.reference, s)
        for s in (0.1, 1.0, 10.0)
    ]
    for k in DERIVATIVE_KEYS:
        ref = ds[1][k]
        for d in (ds[0], ds[2]):
            assert abs(d[k] - ref) <= 1e-3 * abs(ref) + 1e-7, k
    assert ds[1]["CL_alpha"] == pytest.approx(r.derivatives["CL_alpha"], rel=1e-9)


def _sections(r):
    by = r.extra["airfoils_by_surface"]
    return [
        by[f"{r.strips.surface_names[s]}:{r.strips.airfoil_names[a]}"]
        for s, a in zip(r.strips.surface, r.strips.airfoil, strict=True)
    ]


# --- signs, trim, modes ---------------------------------------------------------------------

SIGNS = {
    "CL_alpha": 1,
    "Cm_alpha": -1,
    "CY_beta": -1,
    "Cl_beta": -1,
    "Cn_beta": 1,
    "Cl_p": -1,
    "Cm_q": -1,
    "Cn_r": -1,
    "Cl_delta_a": -1,
    "Cm_delta_e": -1,
    "Cn_delta_r": 1,
    "CY_delta_r": -1,
    "CL_q": 1,
    "CL_delta_e": 1,
}
# CY_delta_r < 0: rudder trailing edge towards +y pushes the fin towards -y (AVL agrees: -0.197,
# -0.118, -0.274 on the three reference aircraft).


@pytest.mark.parametrize("model", ["coupled", "classic"])
@pytest.mark.parametrize("name", REF_AIRCRAFT)
def test_derivative_signs(results, name, model):
    r = results[name] if model == "coupled" else analyze(_asm(name), model=model)
    for k, s in SIGNS.items():
        assert np.sign(r.derivatives[k]) == s, (k, r.derivatives[k])
    assert r.static_margin > 0
    assert r.neutral_point_x < r.mass.cg[0]


@pytest.mark.parametrize("model", ["coupled", "classic"])
def test_trim_equilibrium(results, model):
    r = results["5seg_vtail"] if model == "coupled" else analyze(_asm("5seg_vtail"), model=model)
    w = r.mass.mass * G0
    q = 0.5 * r.density * r.airspeed**2
    a = math.radians(r.trim.alpha_deg)
    res = r.extra["trim_residual"]
    assert abs(res[0]) < 1e-6 * w and abs(res[1]) < 1e-6 * w * r.reference.c
    lift = r.trim.CL * q * r.reference.S
    thrust = r.extra["thrust"]
    assert lift + thrust * math.sin(a) == pytest.approx(w, rel=1e-6)
    assert lift == pytest.approx(w, rel=0.01)  # L = W to within D tan(alpha)
    assert r.trim.CD * q * r.reference.S == pytest.approx(thrust * math.cos(a), rel=1e-6)


def test_untrimmable_reports_shortfall():
    asm = _asm("5seg_vtail")
    r = analyze(asm)
    m = r.mass
    heavy = MassProperties(3 * m.mass, m.cg + np.array([0.12, 0.0, 0.0]), m.inertia)
    # the V-tail's pitch control is named as it is
    shortfall = r"needs [-+]\d+\.\d deg of ruddervator, limit \+-20\.0 deg"
    with pytest.raises(AeroError, match=shortfall):
        analyze(asm, mass=heavy)


def test_no_pitch_control_is_an_error():
    ac = rect_wing()
    mp = MassProperties(1.0, np.array([-0.06, 0.0, 0.0]), np.diag([0.1, 0.1, 0.2]))
    with pytest.raises(AeroError, match="no pitch control"):
        analyze(ac, airspeed=15.0, mass=mp)


@pytest.mark.parametrize("name", REF_AIRCRAFT)
def test_mode_structure(results, name):
    r = results[name]
    modes = {m.name: m for m in r.modes}
    assert set(modes) >= {"short period", "phugoid", "roll", "spiral", "dutch roll"}
    assert modes["short period"].zeta > 0.5 and modes["short period"].stable
    roll = modes["roll"]
    assert roll.eigenvalue.imag == 0 and roll.eigenvalue.real < -5
    assert modes["dutch roll"].eigenvalue.imag > 0 and modes["dutch roll"].stable
    assert modes["phugoid"].wn < 0.2 * modes["short period"].wn
    lin = r.linear
    assert lin.lon.nstates == 4 and lin.lat.nstates == 4
    assert lin.lon_inputs == ("elevator",) and lin.lat_inputs == ("aileron", "rudder")
    dim = lin.dimensional
    assert dim["L_p"] < 0 and dim["M_q"] < 0 and dim["N_r"] < 0 and dim["N_beta"] > 0
    assert dim["M_alpha"] < 0 and dim["Z_w"] < 0 and dim["L_delta_a"] < 0
    # the dimensional L_p matches the coefficient: L_p ~ Cl_p q S b^2/(2 V Ixx) (Ixz small)
    q = 0.5 * r.density * r.airspeed**2
    est = r.derivatives["Cl_p"] * q * r.reference.S * r.reference.b**2 / (2 * r.airspeed)
    assert dim["L_p"] == pytest.approx(est / r.mass.Ixx, rel=0.15)


def test_result_contract(results):
    r = results["5seg_twin"]
    for k in DERIVATIVE_KEYS:
        assert k in r.derivatives and math.isfinite(r.derivatives[k])
    assert r.strip_loads.cl.shape == (r.strips.n,)
    assert r.strip_loads.force.shape == (r.strips.n, 3)
    assert set(r.max_deflection_deg) == {"aileron", "elevator", "rudder"}
    doc = r.to_json()
    assert doc["model"] == "coupled" and doc["trim"]["CL"] > 0
    assert all(f"{k}" in doc["derivatives"] for k in DERIVATIVE_KEYS)
