"""Mirror-paired vortex systems (:mod:`aero.mirror`): the two half-size systems of a symmetric
aircraft against the full matrices they stand for, the paired kernel against the NumPy
reference, and the full system for an aircraft that is not symmetric."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from aero import chordwise, coupled, influence, mirror, systems, vortex
from aero.analysis import surface_sections
from aero.forces import section_arrays
from geometry.assembly import load_assembly, set_field
from geometry.layout import build_aircraft
from geometry.strips import make_strips

NAMES = ["3seg_twin", "5seg_twin", "5seg_vtail"]


@cache
def _case(name: str, density: float = 24.0, edit: tuple | None = None):
    asm = load_assembly(f"assets/aircraft/{name}.toml")
    if edit is not None:
        asm = set_field(asm, *edit)
    ac = build_aircraft(asm)
    st = make_strips(ac, density)
    per, *_ = surface_sections(ac, st, asm.airspeed, asm.density, False)
    return st, section_arrays(st, per, False)


def _full(st, idx, r_a, r_b, points, dirs):
    return influence.velocity_along(st, idx, idx, r_a, r_b, points, dirs)


@pytest.mark.parametrize("name", NAMES)
def test_pairs_of_the_reference_aircraft(name):
    st, sec = _case(name)
    pairs = mirror.strip_pairs(st, sec.cla, sec.tau)
    assert pairs is not None and pairs.n == st.n
    assert sorted(np.concatenate([pairs.h, pairs.hp]).tolist()) == list(range(st.n))
    assert np.allclose(st.r_qc[pairs.hp], st.r_qc[pairs.h] * mirror.MIRROR, atol=1e-12)
    fins = np.abs(st.normal[pairs.h, 1]) > 0.99  # vertical fins run bottom -> top on both sides
    assert np.all(pairs.sign[fins] == -1) and np.all(pairs.sign[~fins] == 1)
    assert fins.any() == name.endswith("twin")


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("layout", [(1, 0), (2, 2)])
def test_paired_kernel_matches_numpy_reference(name, layout):
    """Sums and differences from the compiled kernel's paired mode against the (P,E,3) NumPy
    Biot-Savart reference (``vortex.horseshoe_velocity``), to 1e-12 of the largest entry."""
    st, sec = _case(name)
    idx, r_a, r_b, r_col, _ = chordwise.layout(st, sec, *layout)
    pairs = mirror.element_pairs(mirror.strip_pairs(st, sec.cla, sec.tau), idx)
    h, hp, s = pairs.h, pairs.hp, pairs.sign
    cols = np.concatenate([h, hp])
    rc = vortex.cross_surface_bound_core(st, idx[h], idx[cols])
    trail = vortex.trailing_cores(vortex.core_radius(st)[idx], r_a, r_b)
    v = vortex.horseshoe_velocity(
        r_col[h], r_a[cols], r_b[cols], rc, rc_trail=(trail[0][cols], trail[1][cols])
    )
    full = np.einsum("pek,pk->pe", v, st.normal[idx][h])
    m = len(h)
    ref_sum, ref_diff = full[:, :m] + full[:, m:] * s, full[:, :m] - full[:, m:] * s
    cores = influence._paired_cores(st, pairs, idx, r_a, r_b, r_col)
    got = influence._paired_blocks(st, pairs, idx, r_a, r_b, cores, r_col, [st.normal[idx]], 0.5)
    scale = np.abs(full).max()
    assert np.abs(got[0][0] - 0.5 * ref_sum).max() <= 1e-12 * scale
    assert np.abs(got[1][0] - 0.5 * ref_diff).max() <= 1e-12 * scale


@pytest.mark.parametrize("name", NAMES)
def test_paired_main_system_equals_the_full_one(name):
    """Solutions and induced velocities of the paired system equal those of the full normalwash
    LU and the full B_t (2N,N) to 1e-12, for any right-hand sides (asymmetric ones included)."""
    st, sec = _case(name)
    idx, r_a, r_b, r_col, _ = chordwise.layout(st, sec, 1, 0)
    t1, t2 = coupled.plane_basis(st)
    pairs = mirror.strip_pairs(st, sec.cla, sec.tau)
    paired = influence.system_with_plane_velocity(st, r_a, r_b, r_col, t1, t2, pairs)
    assert isinstance(paired, systems.PairedSystem)
    a = _full(st, idx, r_a, r_b, r_col, [st.normal])[0]
    bt = _full(st, idx, r_a, r_b, st.r_qc, [t1, t2]).reshape(2 * st.n, st.n)
    rhs = np.random.default_rng(3).standard_normal((st.n, 5))
    g = paired.solve(rhs)
    ref = np.linalg.solve(a, rhs)
    assert np.abs(g - ref).max() <= 1e-12 * np.abs(ref).max()
    assert np.abs(a @ g - rhs).max() <= 1e-12 * np.abs(rhs).max() * np.abs(a).max()
    v, vref = paired.apply(g), bt @ g
    assert np.abs(v - vref).max() <= 1e-12 * np.abs(vref).max()


@pytest.mark.parametrize("name", NAMES)
def test_paired_kappa_system_equals_the_full_one(name):
    """The chordwise-resolved (kappa) layout's paired system solves like the full LU."""
    st, sec = _case(name)
    lay = chordwise.layout(st, sec, 2, 2)
    pairs = mirror.strip_pairs(st, sec.cla, sec.tau)
    paired = influence.system(st, *lay[:4], pairs=pairs)
    assert isinstance(paired, systems.PairedSystem)
    a = influence.normalwash(st, *lay[:4])
    rhs = np.random.default_rng(4).standard_normal((len(lay[0]), 3))
    ref = np.linalg.solve(a, rhs)
    assert np.abs(paired.solve(rhs) - ref).max() <= 1e-12 * np.abs(ref).max()


def test_asymmetric_aircraft_gets_the_full_system():
    """One wing panel's span changed: no mirror pairs, one LU, the full B_t."""
    st, sec = _case("5seg_vtail", edit=("right2", "span", 0.52))
    assert mirror.strip_pairs(st, sec.cla, sec.tau) is None
    el = coupled.build_elements(st, sec)
    assert isinstance(el.system, systems.DenseSystem)


def test_pairs_need_every_core_input_mirrored():
    """A mismatch in anything the matrices depend on (a chord, a lift slope) drops the pairs."""
    st, sec = _case("3seg_twin")
    assert mirror.strip_pairs(st, sec.cla, sec.tau) is not None
    cla = sec.cla.copy()
    cla[3] *= 1.001
    assert mirror.strip_pairs(st, cla, sec.tau) is None
    from dataclasses import replace

    chord = st.chord.copy()
    chord[5] += 1e-6
    assert mirror.strip_pairs(replace(st, chord=chord), sec.cla, sec.tau) is None
    for field in ("normal", "chord_vec", "span_vec", "r_b"):
        v = getattr(st, field).copy()
        v[7, 2] += 1e-9
        assert mirror.strip_pairs(replace(st, **{field: v}), sec.cla, sec.tau) is None, field
        v[7, 2] = np.nan
        assert mirror.strip_pairs(replace(st, **{field: v}), sec.cla, sec.tau) is None, field


@pytest.mark.parametrize("name", NAMES)
def test_symmetric_states_solve_the_sum_half_only(name):
    """States without sideslip, roll or yaw rate that move only mirror-symmetric inputs are
    recognised; their loads equal the full paired solve's to 1e-12 (the dropped difference half
    is rounding noise), and asymmetric states are solved through both halves."""
    asm = load_assembly(f"assets/aircraft/{name}.toml")
    st, sec = _case(name)
    from geometry.mass import mass_properties

    ac = build_aircraft(asm)
    cg, c_ref = mass_properties(ac).cg, ac.reference.c
    model = coupled.CoupledModel(st, sec, cg, asm.density)
    assert isinstance(model.el.system, systems.PairedSystem)
    sym_in = dict(zip(model.inputs, model._sym_inputs, strict=True))
    assert sym_in["elevator"] and not sym_in.get("aileron", False)
    assert not sym_in.get("rudder", False)
    nb, k = 6, len(model.inputs)
    vel = np.tile([asm.airspeed, 0.0, 0.05 * asm.airspeed], (nb, 1))
    om = np.zeros((nb, 3))
    om[:, 1] = np.linspace(-0.3, 0.3, nb)
    ctl = np.zeros((nb, k))
    ctl[:, model.inputs.index("elevator")] = np.linspace(-0.1, 0.1, nb)
    vel[4, 1] = 0.3  # sideslip
    om[5, 0] = 0.2  # roll rate
    assert model._symmetric_states(vel, om, ctl).tolist() == [True] * 4 + [False] * 2
    fast = model.evaluate(vel, om, ctl)
    model._sym_inputs = None  # every state through both halves
    full = model.evaluate(vel, om, ctl)
    scale = np.abs(full.force).max()
    assert np.abs(fast.force - full.force).max() <= 1e-12 * scale
    assert np.abs(fast.moment - full.moment).max() <= 1e-12 * scale * c_ref
    assert np.abs(fast.force[4:, 1]).min() > 1e-6 * scale  # the asymmetric states' side force


@pytest.mark.parametrize("name", ["3seg_twin", "5seg_twin"])
def test_mirrored_tail_takes_its_partners_kappa(name):
    """A twin-boom aircraft's right tail (the mirror image of the left one) takes the left
    tail's kappa: equal to what its own solve gives, to 1e-12."""
    from aero import flap3d

    st, sec = _case(name, 96.0)
    pairs = mirror.strip_pairs(st, sec.cla, sec.tau)
    flap3d._KAPPA.clear()
    own = flap3d.flap_factors(st, sec, 2, 2)
    flap3d._KAPPA.clear()
    calls = []
    real = flap3d.surface_kappa
    flap3d.surface_kappa = lambda *a, **k: calls.append(1) or real(*a, **k)
    try:
        via = flap3d.flap_factors(st, sec, 2, 2, pairs)
    finally:
        flap3d.surface_kappa = real
    assert len(calls) == 2  # the wing and one tail; the other tail is mirrored
    assert np.abs(via - own).max() <= 1e-12
    tails = np.array(["tail" in st.surface_names[k] for k in st.surface[pairs.h]])
    assert np.array_equal(via[pairs.hp[tails]], via[pairs.h[tails]])  # copied


def test_fold_kernels_match_numpy():
    """The compiled gathers / scatters of the paired system against their NumPy formulas
    (aero.systems): the same operations, bitwise the same results."""
    rng = np.random.default_rng(7)
    m, nb = 37, 5
    perm = rng.permutation(2 * m)
    h, hp = perm[:m], perm[m:]
    s = rng.choice([-1.0, 1.0], m)
    r = np.asfortranarray(rng.standard_normal((2 * m, nb)))
    for got, ref in zip(systems._fold(r, h, hp, s), systems.fold_numpy(r, h, hp, s), strict=True):
        assert np.array_equal(got, ref) and got.flags.f_contiguous
    sig, dlt = rng.standard_normal((m, nb)), rng.standard_normal((m, nb))
    got = systems._unfold(sig, dlt, h, hp, s)
    assert np.array_equal(got, systems.unfold_numpy(sig, dlt, h, hp, s)) and got.flags.f_contiguous
    rows = np.stack([s, np.ones(m)])
    ps, pd = rng.standard_normal((2 * m, nb)), rng.standard_normal((2 * m, nb))
    ref = systems.unfold_blocks_numpy(ps, pd, h, hp, rows)
    assert np.array_equal(systems._unfold_blocks(ps, pd, h, hp, rows), ref)


def test_mirrored_elements_checks_every_point():
    st, sec = _case("5seg_vtail")
    idx, r_a, r_b, r_col, _ = chordwise.layout(st, sec, 2, 2)
    ep = mirror.element_pairs(mirror.strip_pairs(st, sec.cla, sec.tau), idx)
    assert mirror.mirrored_elements(ep, r_a, r_b, r_col)
    moved = r_col.copy()
    moved[ep.hp[3], 2] += 1e-9
    assert not mirror.mirrored_elements(ep, r_a, r_b, moved)
    moved = r_b.copy()
    moved[ep.h[5], 0] += 1e-9
    assert not mirror.mirrored_elements(ep, r_a, moved, r_col)
