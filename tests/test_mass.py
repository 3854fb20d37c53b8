"""Mass properties against closed forms: box and cylinder solids, point masses (parallel axis),
symmetry, module bookkeeping, sign of Ixz, warm timing."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import trimesh
from conftest import mean_seconds

from geometry import mass as MP
from geometry import mesh as M
from geometry.aircraft import Aircraft, Body, Panel, Reference
from geometry.airfoils import load_coordinates
from geometry.errors import StripsynthError

ASSETS = Path(__file__).resolve().parent.parent / "assets"
REFERENCE = sorted((ASSETS / "aircraft").glob("*.toml"))


def steiner(m: float, d) -> np.ndarray:
    d = np.asarray(d, float)
    return m * (d @ d * np.eye(3) - np.outer(d, d))


def bare(panels=(), bodies=(), masses=None, point_masses=(), unattached=()) -> Aircraft:
    ids = {x.module_id for x in (*panels, *bodies)}
    masses = masses or {}
    return Aircraft(
        name="t",
        panels=tuple(panels),
        bodies=tuple(bodies),
        reference=Reference(1.0, 1.0, 1.0),
        module_params={k: {"mass": masses.get(k, 1.0)} for k in ids},
        module_types={k: "x" for k in ids},
        ports={},
        unattached=tuple(unattached),
        point_masses=tuple(point_masses),
    )


def twin() -> Aircraft:
    from test_mesh import twin as _twin  # the shared hand-built reference aircraft

    return _twin()


# ------------------------------------------------------------------------------- machinery


def test_box_lump_and_combine_closed_form():
    """The internal path every module takes (mesh -> lump -> combine) on exact box meshes."""
    a, b, c, m = 0.4, 0.2, 0.1, 2.0
    box = trimesh.creation.box([a, b, c])
    box.apply_translation([1.0, -2.0, 0.5])
    lump = MP.solid_lump(box, m)
    assert lump.mass == m
    assert np.allclose(lump.com, [1.0, -2.0, 0.5], atol=1e-14)
    expect = m / 12.0 * np.diag([b**2 + c**2, a**2 + c**2, a**2 + b**2])
    assert np.allclose(lump.inertia, expect, rtol=1e-12, atol=1e-15)
    # two boxes: the parallel-axis transfer
    box2 = trimesh.creation.box([a, b, c])
    box2.apply_translation([-1.0, 0.0, 0.0])
    mp = MP.combine([lump, MP.solid_lump(box2, 1.0)])
    cg = (m * np.array([1.0, -2.0, 0.5]) + np.array([-1.0, 0.0, 0.0])) / 3.0
    assert np.allclose(mp.cg, cg, atol=1e-14)
    ref = 3.0 / 2.0 * expect + steiner(m, [1.0, -2.0, 0.5] - cg) + steiner(1.0, [-1.0, 0, 0] - cg)
    assert np.allclose(mp.inertia, ref, rtol=1e-12, atol=1e-15)


def test_rotated_box_products_of_inertia():
    """A box rotated about y has I = R I0 R^T; checks trimesh's tensor sign convention."""
    a, b, c, m, th = 0.4, 0.2, 0.1, 1.0, 0.3
    box = trimesh.creation.box([a, b, c])
    rot = np.eye(4)
    rot[:3, :3] = [[np.cos(th), 0, np.sin(th)], [0, 1, 0], [-np.sin(th), 0, np.cos(th)]]
    box.apply_transform(rot)
    i0 = m / 12.0 * np.diag([b**2 + c**2, a**2 + c**2, a**2 + b**2])
    expect = rot[:3, :3] @ i0 @ rot[:3, :3].T
    mp = MP.combine([MP.solid_lump(box, m)])
    assert np.allclose(mp.inertia, expect, atol=1e-14)
    # Etkin's Ixz = sum m x z: points along the rotated long axis have x z < 0 here
    x, z = box.vertices[:, 0], box.vertices[:, 2]
    assert np.sign(mp.Ixz) == np.sign((x * z).sum())
    assert mp.Ixz == pytest.approx(-expect[0, 2], rel=1e-12)


def test_cylinder_boom_closed_form():
    r, length, m = 0.01, 0.55, 0.12
    boom = Body("boom", "boom", np.array([0.0, 0.3, -0.02]), np.array([-length, 0.3, -0.02]), 2 * r)
    mp = MP.mass_properties(bare(bodies=[boom], masses={"boom": m}))
    assert mp.mass == pytest.approx(m, rel=1e-15)
    assert np.allclose(mp.cg, [-length / 2, 0.3, -0.02], atol=1e-12)
    transverse = m * (3 * r**2 + length**2) / 12.0
    assert mp.Iyy == pytest.approx(transverse, rel=1e-3)
    assert mp.Izz == pytest.approx(transverse, rel=1e-3)
    # axial: exact for the faceted (regular n-gon) section, 1.1 % below m r^2 / 2 at n = 24
    n = M.BODY_SECTIONS
    polygon_axial = m * r**2 * (2.0 + np.cos(2 * np.pi / n)) / 6.0
    assert mp.Ixx == pytest.approx(polygon_axial, rel=1e-9)
    assert mp.Ixx == pytest.approx(m * r**2 / 2, rel=1.5e-2)
    assert abs(mp.Ixz) < 1e-15


def test_rectangular_panel_cg_is_section_centroid():
    """A prism's centroid is its section's: shoelace centroid of the coordinate file."""
    pts = load_coordinates("psu94097")
    x, y = pts[:, 0], pts[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    area = 0.5 * cr.sum()
    cx, cy = ((x + xn) * cr).sum() / (6 * area), ((y + yn) * cr).sum() / (6 * area)
    chord = 0.25
    p = Panel(
        "w", "wing", "wing", np.zeros(3), np.array([0.0, 0.5, 0.0]), chord, chord, 0.0, "psu94097"
    )
    mp = MP.mass_properties(bare(panels=[p], masses={"w": 0.15}))
    assert np.allclose(mp.cg, [-cx * chord, 0.25, -cy * chord], atol=1e-12)  # y up = -z
    # prism: Ixx = m (b^2 / 12 + chord^2 <y'^2>) with the section's second moment about its
    # centroid (shoelace), exact for the lofted solid
    y2 = ((y * y + y * yn + yn * yn) * cr).sum() / (12 * area) - cy**2
    x2 = ((x * x + x * xn + xn * xn) * cr).sum() / (12 * area) - cx**2
    assert mp.Ixx == pytest.approx(0.15 * (0.5**2 / 12 + chord**2 * y2), rel=1e-9)
    assert mp.Izz == pytest.approx(0.15 * (0.5**2 / 12 + chord**2 * x2), rel=1e-9)
    assert mp.Iyy == pytest.approx(0.15 * chord**2 * (x2 + y2), rel=1e-9)


# ------------------------------------------------------------------------------- aircraft


def test_point_masses_parallel_axis_exact():
    m1, m2 = 0.3, 0.5
    r1, r2 = np.array([0.1, 0.2, -0.3]), np.array([-0.4, 0.0, 0.05])
    mp = MP.mass_properties(bare(point_masses=[("a", m1, r1), ("b", m2, r2)]))
    assert mp.mass == m1 + m2
    assert np.allclose(mp.cg, (m1 * r1 + m2 * r2) / (m1 + m2), rtol=0, atol=1e-15)
    assert np.allclose(mp.inertia, steiner(m1 * m2 / (m1 + m2), r1 - r2), rtol=1e-13, atol=0)


def test_point_mass_added_to_modules_exact():
    ac = twin()
    base = MP.mass_properties(ac)
    pm, pos = 0.25, np.array([0.2, 0.1, 0.03])
    mp = MP.mass_properties(dataclasses.replace(ac, point_masses=(("battery", pm, pos),)))
    total = base.mass + pm
    cg = (base.mass * base.cg + pm * pos) / total
    expect = base.inertia + steiner(base.mass, base.cg - cg) + steiner(pm, pos - cg)
    assert mp.mass == pytest.approx(total, rel=1e-15)
    assert np.allclose(mp.cg, cg, rtol=0, atol=1e-15)
    assert np.allclose(mp.inertia, expect, rtol=1e-12, atol=1e-16)


def test_symmetric_aircraft():
    mp = MP.mass_properties(twin())
    assert mp.mass == pytest.approx(3 * 0.15 + 0.8 + 2 * 0.12, rel=1e-14)
    scale = mp.inertia.trace()
    assert abs(mp.cg[1]) < 1e-15
    assert abs(mp.inertia[0, 1]) < 1e-14 * scale
    assert abs(mp.inertia[1, 2]) < 1e-14 * scale
    assert np.allclose(mp.inertia, mp.inertia.T, rtol=0, atol=0)
    assert min(mp.Ixx, mp.Iyy, mp.Izz) > 0
    # principal moments satisfy the triangle inequality of a real body
    assert mp.Ixx + mp.Iyy >= mp.Izz and mp.Iyy + mp.Izz >= mp.Ixx
    # pod ahead and tails aft, tails above: cg between, Ixz sign is that of sum m x z
    assert -0.25 < mp.cg[0] < 0.35


def test_module_mass_spread_over_all_its_solids():
    """A tail's mass covers boom + horizontal + vertical: density uniform over their volume."""
    ac = twin()
    lumps = MP.module_lumps(ac)
    assert set(lumps) == set(ac.module_types)
    mm = M.module_meshes(ac)["tail_r"]
    volume = mm.fixed.volume + sum(c.mesh.volume for c in mm.controls) + mm.bodies[0].volume
    pieces = [mm.fixed, *(c.mesh for c in mm.controls), *mm.bodies]
    expect = MP.combine([MP.solid_lump(s, 0.12 * s.volume / volume) for s in pieces])
    assert lumps["tail_r"].mass == pytest.approx(0.12, rel=1e-14)
    assert np.allclose(lumps["tail_r"].com, expect.cg, atol=1e-14)
    assert np.allclose(lumps["tail_r"].inertia, expect.inertia, rtol=1e-10, atol=1e-16)


def test_unattached_modules_excluded():
    ac = twin()
    ac2 = dataclasses.replace(ac, unattached=("tail_l",))
    mp, mp2 = MP.mass_properties(ac), MP.mass_properties(ac2)
    assert mp2.mass == pytest.approx(mp.mass - 0.12, rel=1e-14)
    assert mp2.cg[1] > 1e-4  # the right tail alone pulls the cg right


def test_ixz_sign_convention():
    mp = MP.mass_properties(bare(point_masses=[("a", 1.0, [1.0, 0, 1.0]), ("b", 1.0, [-1, 0, -1])]))
    assert mp.Ixz == pytest.approx(2.0)  # sum m x z
    assert mp.inertia[0, 2] == pytest.approx(-2.0)


def test_no_mass_is_clear_error():
    with pytest.raises(StripsynthError, match="no mass"):
        MP.mass_properties(bare())


@pytest.mark.parametrize("path", REFERENCE, ids=[p.stem for p in REFERENCE])
def test_reference_aircraft_mass(path):
    from geometry import assembly, layout

    ac = layout.build_aircraft(assembly.load_assembly(path))
    mp = MP.mass_properties(ac)
    expect = sum(
        float(ac.module_params[k]["mass"]) for k in ac.module_types if k not in ac.unattached
    ) + sum(m for _, m, _ in ac.point_masses)
    assert mp.mass == pytest.approx(expect, rel=1e-12)
    assert abs(mp.cg[1]) < 1e-12  # the reference layouts are symmetric
    assert abs(mp.inertia[0, 1]) < 1e-12 and abs(mp.inertia[1, 2]) < 1e-12
    assert min(mp.Ixx, mp.Iyy, mp.Izz) > 0


def test_warm_mass_properties_fast():
    """Aero budget: < 5 ms for the 5-segment twin-tail aircraft, warm."""
    from test_mesh import five_segment_twin

    ac = five_segment_twin()
    MP.mass_properties(ac)
    dt = mean_seconds(lambda: MP.mass_properties(ac), 50)
    assert dt < 0.005, f"{dt * 1e3:.2f} ms"
