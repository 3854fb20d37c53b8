"""Meshes: watertight solids, lofted volumes against closed forms, control deflection signs,
STL/GLB export (round trip, atomic write), cache timing."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest
import trimesh
from conftest import mean_seconds

from geometry import mesh as M
from geometry.aircraft import Aircraft, Body, ControlSurface, Panel, Reference
from geometry.airfoils import load_coordinates
from geometry.errors import StripsynthError

ASSETS = Path(__file__).resolve().parent.parent / "assets"
REFERENCE = sorted((ASSETS / "aircraft").glob("*.toml"))


def shoelace(pts: np.ndarray) -> tuple[float, np.ndarray]:
    """Area and centroid of a closed polygon (chord units)."""
    x, y = pts[:, 0], pts[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    a = 0.5 * cr.sum()
    return abs(a), np.array([((x + xn) * cr).sum(), ((y + yn) * cr).sum()]) / (6.0 * a)


def ctrl(kind: str, cf: float, gains: dict[str, float], max_deg: float = 20.0):
    return ControlSurface(kind, cf, max_deg, gains)


def wing(mid, y0, y1, control=None, chord=0.25, incidence=0.0, airfoil="psu94097"):
    return Panel(
        mid,
        "wing",
        "wing",
        np.array([0.0, y0, 0.0]),
        np.array([0.0, y1, 0.0]),
        chord,
        chord,
        incidence,
        airfoil,
        control,
    )


def tail(mid: str, y: float, x_le: float = -0.8, h: float = 0.05):
    """A conventional tail on a boom at spanwise station ``y`` (numbers of the reference kit)."""
    el = ctrl("elevator", 0.3, {"elevator": 1.0})
    ru = ctrl("rudder", 0.3, {"rudder": 1.0}, 25.0)
    hz = Panel(
        mid,
        f"{mid}.h",
        "horizontal",
        np.array([x_le, y - 0.15, -h]),
        np.array([x_le, y + 0.15, -h]),
        0.15,
        0.15,
        0.0,
        "n63010a",
        el,
    )
    vt = Panel(
        mid,
        f"{mid}.v",
        "vertical",
        np.array([x_le, y, -h]),
        np.array([x_le, y, -h - 0.15]),
        0.15,
        0.15,
        0.0,
        "n63010a",
        ru,
    )
    boom = Body(mid, "boom", np.array([-0.25, y, 0.0]), np.array([x_le - 0.15, y, -h]), 0.02)
    return [hz, vt], [boom]


def twin(extra_point_masses=()) -> Aircraft:
    """Hand-built 3-segment twin-tail aircraft, mirror-symmetric about y = 0."""
    panels = [
        wing("left1", -0.75, -0.25, ctrl("aileron", 0.25, {"aileron": -1.0})),
        wing("center", -0.25, 0.25),
        wing("right1", 0.25, 0.75, ctrl("aileron", 0.25, {"aileron": 1.0})),
    ]
    bodies = [Body("pod", "pod", np.array([0.35, 0.0, 0.0]), np.array([0.0, 0.0, 0.0]), 0.08)]
    for mid, y in (("tail_l", -0.25), ("tail_r", 0.25)):
        p, b = tail(mid, y)
        panels += p
        bodies += b
    types = {
        "center": "wing_segment",
        "left1": "wing_segment",
        "right1": "wing_segment",
        "pod": "pod",
        "tail_l": "tail",
        "tail_r": "tail",
    }
    mass = {"wing_segment": 0.15, "pod": 0.8, "tail": 0.12}
    return Aircraft(
        name="hand twin",
        panels=tuple(panels),
        bodies=tuple(bodies),
        reference=Reference(S=0.375, b=1.5, c=0.25),
        module_params={k: {"mass": mass[t]} for k, t in types.items()},
        module_types=types,
        ports={},
        point_masses=tuple(extra_point_masses),
    )


def reference_aircraft(path: Path) -> Aircraft:
    from geometry import assembly, layout

    return layout.build_aircraft(assembly.load_assembly(path))


def all_solids(aircraft: Aircraft):
    for mm in M.module_meshes(aircraft).values():
        if len(mm.fixed.faces):
            yield f"{mm.module_id}/fixed", mm.fixed
        for k, cm in enumerate(mm.controls):
            yield f"{mm.module_id}/control{k}", cm.mesh
        for k, b in enumerate(mm.bodies):
            yield f"{mm.module_id}/body{k}", b


def assert_closed(name: str, mesh: trimesh.Trimesh) -> None:
    assert mesh.is_watertight, name
    assert mesh.is_winding_consistent, name
    assert mesh.volume > 0.0, name  # outward normals


# ------------------------------------------------------------------------------- solids


def test_every_solid_watertight_positive_volume():
    for name, m in all_solids(twin()):
        assert_closed(name, m)
    # and each panel piece separately (the module's fixed mesh is several solids)
    for p in twin().panels:
        for m in M.panel_meshes(p):
            if m is not None:
                assert_closed(p.surface_id, m)


@pytest.mark.parametrize("path", REFERENCE, ids=[p.stem for p in REFERENCE])
def test_reference_aircraft_solids_watertight(path):
    ac = reference_aircraft(path)
    solids = list(all_solids(ac))
    assert solids
    for name, m in solids:
        assert_closed(f"{path.stem}:{name}", m)
    n_controls = sum(len(mm.controls) for mm in M.module_meshes(ac).values())
    assert n_controls == sum(1 for p in ac.panels if p.control is not None)
    assert M.aircraft_mesh(ac).is_watertight


@pytest.mark.parametrize("airfoil", ["psu94097", "n63010a"])
def test_rectangular_panel_volume_is_chord2_span_area(airfoil):
    area, _ = shoelace(load_coordinates(airfoil))
    chord, span = 0.25, 0.5
    fixed, control = M.panel_meshes(wing("w", 0.0, span, chord=chord, airfoil=airfoil))
    assert control is None
    assert fixed.volume == pytest.approx(chord**2 * span * area, rel=1e-3)
    # with a control surface the two pieces add up to the same solid (split on a polygon edge)
    f2, c2 = M.panel_meshes(
        wing("w", 0.0, span, ctrl("aileron", 0.25, {}), chord=chord, airfoil=airfoil)
    )
    assert f2.volume + c2.volume == pytest.approx(fixed.volume, rel=1e-9)
    assert c2.bounds[0, 0] == pytest.approx(-chord, abs=1e-12)
    assert c2.bounds[1, 0] == pytest.approx(-0.75 * chord, abs=1e-12)  # hinge at 1 - cf


def test_tapered_panel_volume_prismatoid():
    """Linear chord between similar sections: V = A L (c0^2 + c0 c1 + c1^2) / 3 exactly."""
    area, _ = shoelace(load_coordinates("n63010a"))
    p = Panel("w", "w", "wing", np.zeros(3), np.array([0.0, 0.4, 0.0]), 0.3, 0.1, 0.0, "n63010a")
    fixed, _ = M.panel_meshes(p)
    assert fixed.volume == pytest.approx(area * 0.4 * (0.09 + 0.03 + 0.01) / 3.0, rel=1e-9)


def test_incidence_rotates_trailing_edge_down():
    inc = 5.0
    fixed, _ = M.panel_meshes(wing("w", 0.0, 0.5, incidence=inc, airfoil="n63010a"))
    te = fixed.vertices[np.argmin(fixed.vertices[:, 0])]
    assert te[0] == pytest.approx(-0.25 * np.cos(np.radians(inc)), abs=1e-4)
    assert te[2] == pytest.approx(0.25 * np.sin(np.radians(inc)), abs=1e-4)  # z down: TE down
    c, s, n = M.panel_frame(wing("w", 0.0, 0.5, incidence=inc))
    assert np.allclose(n, np.cross(c, s)) and n[2] < 0  # wing normal up


def test_frame_matches_panel_properties():
    """mesh.panel_frame (cached, tuple-keyed) agrees with Panel.chord_vec / normal."""
    for p in twin().panels + (wing("w", 0.0, 0.5, incidence=7.0),):
        c, s, n = M.panel_frame(p)
        if hasattr(p, "chord_vec"):
            assert np.allclose(c, p.chord_vec, atol=1e-14) and np.allclose(n, p.normal, atol=1e-14)
        assert np.allclose(s, p.span_vec, atol=1e-14)


def test_fin_frame_normal_points_left():
    (_, fin), _ = tail("t", 0.0)
    c, s, n = M.panel_frame(fin)
    assert np.allclose(c, [-1, 0, 0]) and np.allclose(s, [0, 0, -1]) and np.allclose(n, [0, -1, 0])


def test_all_flying_surface_is_one_control_hinged_at_quarter_chord():
    p = wing("w", 0.0, 0.3, ctrl("elevator", 1.0, {"elevator": 1.0}), chord=0.2, airfoil="n63010a")
    fixed, control = M.panel_meshes(p)
    assert fixed is None
    full, _ = M.panel_meshes(wing("w", 0.0, 0.3, chord=0.2, airfoil="n63010a"))
    assert control.volume == pytest.approx(full.volume, rel=1e-12)
    ac = dataclasses.replace(twin(), panels=(p,), bodies=())
    (cm,) = M.module_meshes(ac)["w"].controls
    assert cm.hinge_a[0] == pytest.approx(-0.05, abs=1e-12)
    assert cm.hinge_b[0] == pytest.approx(-0.05, abs=1e-12)
    assert len(M.module_meshes(ac)["w"].fixed.faces) == 0


def test_bodies_closed_form_sizes():
    boom = Body("t", "boom", np.array([0.0, 0.1, 0.0]), np.array([-0.6, 0.1, 0.0]), 0.02)
    pod = Body("p", "pod", np.array([0.35, 0.0, 0.0]), np.array([0.0, 0.0, 0.0]), 0.08)
    b, p = M.body_mesh(boom), M.body_mesh(pod)
    assert_closed("boom", b)
    assert_closed("pod", p)
    assert np.allclose(b.bounds, [[-0.6, 0.09, -0.01], [0.0, 0.11, 0.01]], atol=1e-12)
    assert np.allclose(p.bounds, [[0.0, -0.04, -0.04], [0.35, 0.04, 0.04]], atol=1e-12)
    # pod: capsule of overall length 0.35; faceted, so slightly below the smooth volume
    r = 0.04
    smooth = np.pi * r**2 * (0.35 - 2 * r) + 4.0 / 3.0 * np.pi * r**3
    assert 0.95 * smooth < p.volume < smooth


def test_short_pod_is_ellipsoid():
    pod = Body("p", "pod", np.array([0.05, 0.0, 0.0]), np.array([0.0, 0.0, 0.0]), 0.08)
    m = M.body_mesh(pod)
    assert_closed("pod", m)
    assert np.allclose(m.bounds, [[0.0, -0.04, -0.04], [0.05, 0.04, 0.04]], atol=1e-12)


def test_vtail_panels_closed_and_normals():
    """V-tail panels ordered left -> right (left tip -> root, root -> right tip)."""
    d = np.radians(40.0)
    root = np.array([-0.8, 0.0, -0.05])
    tip_l = root + 0.45 * np.array([0.0, -np.cos(d), -np.sin(d)])
    tip_r = root + 0.45 * np.array([0.0, np.cos(d), -np.sin(d)])
    rv = ctrl("ruddervator", 0.3, {"elevator": 1.0, "rudder": 1.0})
    left = Panel("vt", "vt", "vtail", tip_l, root, 0.15, 0.15, 0.0, "n63010a", rv)
    right = Panel("vt", "vt", "vtail", root, tip_r, 0.15, 0.15, 0.0, "n63010a", rv)
    for p, side in ((left, -1.0), (right, 1.0)):
        _, _, n = M.panel_frame(p)
        assert n[2] < 0 and np.sign(n[1]) == -side  # lifting side up and inboard
        for m in M.panel_meshes(p):
            assert_closed("vtail", m)


def test_user_airfoil_in_base_dir_and_file_edits(tmp_path):
    src = load_coordinates("n63010a")
    np.savetxt(tmp_path / "thick.dat", src * [1.0, 2.0], header="thick", comments="")
    p = wing("w", 0.0, 0.5, airfoil="thick", chord=0.2)
    thin, _ = M.panel_meshes(wing("w", 0.0, 0.5, airfoil="n63010a", chord=0.2))
    thick, _ = M.panel_meshes(p, str(tmp_path))
    assert thick.volume == pytest.approx(2.0 * thin.volume, rel=1e-9)
    # editing the file (new mtime) re-meshes instead of serving the cached solid
    np.savetxt(tmp_path / "thick.dat", src * [1.0, 3.0], header="thick", comments="")
    st = (tmp_path / "thick.dat").stat()
    os.utime(tmp_path / "thick.dat", ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    thicker, _ = M.panel_meshes(p, str(tmp_path))
    assert thicker.volume == pytest.approx(3.0 * thin.volume, rel=1e-9)
    with pytest.raises(StripsynthError, match="unknown airfoil"):
        M.panel_meshes(wing("w", 0.0, 0.5, airfoil="nope"))


def test_dense_airfoil_file_is_resampled(tmp_path):
    """A 201-point-per-side NACA 2412 is resampled to ~61 stations, area within 1e-3."""
    x = 0.5 * (1.0 - np.cos(np.linspace(0.0, np.pi, 201)))
    t = 0.6 * (0.2969 * np.sqrt(x) - 0.126 * x - 0.3516 * x**2 + 0.2843 * x**3 - 0.1036 * x**4)
    yc = np.where(x < 0.4, 0.02 / 0.16 * (0.8 * x - x**2), 0.02 / 0.36 * (0.2 + 0.8 * x - x**2))
    pts = np.vstack([np.c_[x, yc + t][::-1], np.c_[x, yc - t][1:]])
    np.savetxt(tmp_path / "dense.dat", pts, header="NACA 2412", comments="")
    area, _ = shoelace(pts)
    p = wing("w", 0.0, 0.5, ctrl("flap", 0.3, {"flap": 1.0}), chord=0.2, airfoil="dense")
    fixed, control = M.panel_meshes(p, str(tmp_path))
    for m in (fixed, control):
        assert_closed("dense", m)
    assert len(fixed.vertices) + len(control.vertices) < 4 * (M.RESAMPLED_STATIONS + 10)
    assert fixed.volume + control.volume == pytest.approx(0.2**2 * 0.5 * area, rel=1e-3)


# ------------------------------------------------------------------------------- controls


def _te_point(mesh: trimesh.Trimesh, chord_vec: np.ndarray) -> np.ndarray:
    return mesh.vertices[np.argmax(mesh.vertices @ chord_vec)]


@pytest.mark.parametrize("which", ["right1", "tail_r_fin", "tail_r_hz"])
def test_positive_deflection_moves_trailing_edge_to_minus_normal(which):
    ac = twin()
    mm = M.module_meshes(ac)
    if which == "right1":
        (cm,) = mm["right1"].controls
    else:
        cms = mm["tail_r"].controls
        cm = next(c for c in cms if (c.control.type == "rudder") == (which == "tail_r_fin"))
    c, _, n = M.panel_frame(ac.panels[cm.panel_index])
    te0 = _te_point(cm.mesh, c)
    moved = M.deflect(cm, np.radians(10.0))
    te1 = moved.vertices[np.argmax(cm.mesh.vertices @ c)]
    assert (te1 - te0) @ n < -1e-3
    assert moved.volume == pytest.approx(cm.mesh.volume, rel=1e-9)
    assert moved.is_watertight
    # the hinge line itself does not move
    assert np.allclose(
        M.rotate_about(np.array([cm.hinge_a, cm.hinge_b]), cm.hinge_a, cm.hinge_b, 0.3),
        [cm.hinge_a, cm.hinge_b],
    )
    assert M.deflect(cm, 0.0) is cm.mesh


def test_aircraft_mesh_deflections_use_gains():
    ac = twin()
    base = M.aircraft_mesh(ac)
    moved = M.aircraft_mesh(ac, {"aileron": np.radians(15.0)})
    assert len(moved.vertices) == len(base.vertices)
    v = base.vertices
    aft = (v[:, 0] < -0.24) & (v[:, 0] > -0.3)  # wing trailing-edge region, no tail there
    right_te, left_te = aft & (v[:, 1] > 0.3), aft & (v[:, 1] < -0.3)
    dz = moved.vertices[:, 2] - base.vertices[:, 2]
    assert dz[right_te].min() > 0.0  # positive aileron: right trailing edge down (z down)
    assert dz[left_te].max() < 0.0  # left up
    assert np.allclose(moved.vertices[:, 1], base.vertices[:, 1])  # rotation about y only
    assert moved.is_watertight
    assert moved.volume == pytest.approx(base.volume, rel=1e-9)


def test_module_meshes_structure_and_detached():
    ac = twin()
    mm = M.module_meshes(ac)
    assert list(mm) == list(ac.module_types)  # module order
    assert len(mm["center"].controls) == 0 and len(mm["center"].bodies) == 0
    assert len(mm["tail_r"].controls) == 2 and len(mm["tail_r"].bodies) == 1
    assert len(mm["pod"].fixed.faces) == 0 and len(mm["pod"].bodies) == 1
    for m in mm.values():
        for cm in m.controls:
            assert ac.panels[cm.panel_index].module_id == m.module_id
            assert cm.control is ac.panels[cm.panel_index].control

    loose = wing("loose", 2.0, 2.5, ctrl("flap", 0.3, {"flap": 1.0}))
    ac2 = dataclasses.replace(
        ac, detached_panels=(loose,), detached_types={"loose": "wing_segment"}
    )
    mm2 = M.module_meshes(ac2)
    assert mm2["loose"].attached is False and mm2["center"].attached is True
    assert mm2["loose"].controls[0].panel_index == 0
    assert "loose" not in M.module_meshes(ac2, include_detached=False)
    # the exported / analysed aircraft leaves detached modules out
    assert M.aircraft_mesh(ac2).bounds[1, 1] == pytest.approx(M.aircraft_mesh(ac).bounds[1, 1])


def test_cache_reuses_unchanged_panels():
    ac = twin()
    before = M.module_meshes(ac)
    panels = list(ac.panels)
    panels[0] = dataclasses.replace(panels[0], chord_start=0.3, chord_end=0.3)
    after = M.module_meshes(dataclasses.replace(ac, panels=tuple(panels)))
    assert after["center"].fixed is before["center"].fixed
    assert after["left1"].fixed is not before["left1"].fixed


def five_segment_twin() -> Aircraft:
    path = ASSETS / "aircraft" / "5seg_twin.toml"
    return reference_aircraft(path) if path.is_file() else twin()


def test_warm_meshing_is_fast():
    """GUI budget: < 20 ms to mesh the 5-segment twin-tail aircraft after warm-up."""
    ac = five_segment_twin()
    M.aircraft_mesh(ac)

    def mesh():
        M.module_meshes(ac)
        M.aircraft_mesh(ac, {"aileron": 0.1, "elevator": -0.05})

    dt = mean_seconds(mesh, 20)
    assert dt < 0.02, f"{dt * 1e3:.1f} ms"


# ------------------------------------------------------------------------------- export


@pytest.mark.parametrize("suffix", [".stl", ".glb"])
def test_export_round_trip_bounds(tmp_path, suffix):
    ac = twin()
    out = M.export_mesh(ac, tmp_path / f"plane{suffix}")
    assert out.is_file()
    loaded = trimesh.load(out)
    expected = M.aircraft_mesh(ac).bounds
    assert np.allclose(loaded.bounds, expected, atol=1e-6)  # STL/GLB store float32
    assert [p.name for p in tmp_path.iterdir()] == [out.name]  # no temporary left behind
    if suffix == ".glb":
        assert isinstance(loaded, trimesh.Scene)
        names = set(loaded.geometry)
        assert {"center/surface0", "right1/control0", "pod/body0"} <= names
        colors = {}
        for n, g in loaded.geometry.items():
            vis = g.visual.to_color() if hasattr(g.visual, "to_color") else g.visual
            colors[n] = tuple(int(c) for c in vis.vertex_colors[0][:3])
        assert colors["right1/control0"] == M.COLOR_CONTROL[:3]
        assert colors["pod/body0"] == M.COLOR_BODY[:3]
        assert colors["center/surface0"] == M.COLOR_SURFACE[:3]


def test_export_bytes_matches_file(tmp_path):
    ac = twin()
    data = M.export_bytes(ac, "stl")
    assert M.export_mesh(ac, tmp_path / "a.STL").read_bytes() == data
    with pytest.raises(M.MeshExportError, match="unknown mesh file type"):
        M.export_bytes(ac, "ply")


def test_export_unknown_suffix(tmp_path):
    with pytest.raises(StripsynthError, match=r"\.obj"):
        M.export_mesh(twin(), tmp_path / "plane.obj")
    assert list(tmp_path.iterdir()) == []


def test_export_missing_directory_is_clear_error(tmp_path):
    with pytest.raises(M.MeshExportError, match="cannot write"):
        M.export_mesh(twin(), tmp_path / "nope" / "plane.stl")


def test_export_atomic_on_failure(tmp_path, monkeypatch):
    target = tmp_path / "plane.stl"
    target.write_bytes(b"old")

    def boom(*_a, **_k):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        M.export_mesh(twin(), target)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["plane.stl"]
