"""Strips: areas, mirror symmetry, vectors, controls, spacing."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import mean_seconds

from geometry.assembly import ASSETS, load_assembly, parse_assembly
from geometry.conventions import CONTROL_INPUTS
from geometry.layout import build_aircraft
from geometry.strips import DEFAULT_DENSITY, MIN_PER_PANEL, make_strips, strip_counts

AIRCRAFT_DIR = ASSETS / "aircraft"


@pytest.mark.parametrize("spacing", ["uniform", "cosine"])
def test_strip_area_equals_panel_area(reference_path, spacing):
    ac = build_aircraft(load_assembly(reference_path))
    s = make_strips(ac, spacing=spacing)
    for i, p in enumerate(ac.panels):
        assert s.area[s.panel == i].sum() == pytest.approx(p.area, abs=1e-9)
    assert s.area.sum() == pytest.approx(sum(p.area for p in ac.panels), abs=1e-9)
    wing = np.isin(s.panel, [i for i, p in enumerate(ac.panels) if p.kind == "wing"])
    assert s.area[wing].sum() == pytest.approx(ac.reference.S, abs=1e-9)


def test_tapered_panel_area():
    """Chord linear along a panel (no catalog field tapers yet: build the panel directly)."""
    from dataclasses import replace

    ac = build_aircraft(load_assembly(AIRCRAFT_DIR / "3seg_twin.toml"))
    p0 = ac.panels[0]
    tapered = replace(p0, chord_start=0.3, chord_end=0.1)
    s = make_strips(replace(ac, panels=(tapered,)), density=37.0, spacing="cosine")
    assert (s.chord * np.abs(s.r_b[:, 1] - s.r_a[:, 1])).sum() == pytest.approx(0.1, abs=1e-12)
    assert s.chord[0] > s.chord[-1]


def test_counts():
    ac = build_aircraft(load_assembly(AIRCRAFT_DIR / "3seg_twin.toml"))
    n = strip_counts(ac)
    assert n[0] == int(np.ceil(DEFAULT_DENSITY * 0.5))  # exactly 48, not 49
    assert strip_counts(ac, density=1.0).min() == MIN_PER_PANEL
    s = make_strips(ac, per_module={"tail_l": 3})
    # 3 asked; the fin stands on the middle of the tailplane: a strip edge there, and each side's
    # share (1.5) rounded up
    on = s.panel == ac.panels.index(ac.panels_of("tail_l")[0])
    assert on.sum() == 4
    fin_root_y = ac.panels_of("tail_l")[1].le_start[1]  # the boom, mid-tailplane
    assert np.isclose(s.r_b[on][1, 1], fin_root_y) and np.isclose(s.r_a[on][2, 1], fin_root_y)
    assert s.n == len(s.chord) == len(s.r_a) == len(s.control_gain["aileron"])


def _mirror(v):
    return v * np.array([1.0, -1.0, 1.0])


@pytest.mark.parametrize("spacing", ["uniform", "cosine"])
def test_mirrored_strips(reference_path, spacing):
    """Symmetric layouts: every strip has a mirror image (y -> -y).  Horizontal-ish panels are
    ordered left -> right, so the image of r_a is the partner's r_b; fins keep their order."""
    ac = build_aircraft(load_assembly(reference_path))
    s = make_strips(ac, spacing=spacing)
    key = np.round(s.r_qc, 9)
    index = {tuple(k): i for i, k in enumerate(key)}
    for i in range(s.n):
        j = index[tuple(np.round(_mirror(s.r_qc[i]), 9))]
        kind = ac.panels[s.panel[i]].kind
        if kind == "vertical":
            assert s.r_a[j] == pytest.approx(_mirror(s.r_a[i]), abs=1e-12)
            assert s.normal[j] == pytest.approx(s.normal[i])  # both -y
        else:
            assert s.r_a[j] == pytest.approx(_mirror(s.r_b[i]), abs=1e-12)
            assert s.normal[j] == pytest.approx(_mirror(s.normal[i]) * [1, 1, 1], abs=1e-12)
        assert s.chord[j] == pytest.approx(s.chord[i])
        assert s.width[j] == pytest.approx(s.width[i])
        assert s.control_gain["aileron"][j] == -s.control_gain["aileron"][i]
        assert s.control_gain["elevator"][j] == s.control_gain["elevator"][i]
        if kind == "vtail":
            assert s.control_gain["rudder"][j] == -s.control_gain["rudder"][i]
        else:
            assert s.control_gain["rudder"][j] == s.control_gain["rudder"][i]


def test_vectors_and_normals(asm3):
    ac = build_aircraft(asm3)
    s = make_strips(ac)
    kinds = np.array([p.kind for p in ac.panels])[s.panel]
    assert np.allclose(np.linalg.norm(s.normal, axis=1), 1)
    assert np.allclose(np.cross(s.chord_vec, s.span_vec), s.normal)
    assert np.allclose(s.normal[kinds == "wing"], [0, 0, -1])
    assert np.allclose(s.normal[kinds == "horizontal"], [0, 0, -1])
    assert np.allclose(s.normal[kinds == "vertical"], [0, -1, 0])
    assert np.allclose(s.chord_vec, [-1, 0, 0])
    assert np.allclose(s.span_vec[kinds == "vertical"], [0, 0, -1])
    assert np.allclose(s.r_qc, s.r_le + 0.25 * s.chord[:, None] * s.chord_vec)
    assert np.allclose(s.width, np.linalg.norm(s.r_b - s.r_a, axis=1))
    assert s.airfoil_names == ("psu94097", "n63010a")
    assert set(s.airfoil[kinds == "wing"]) == {0}
    assert s.surface_names[0] == "wing" and "tail_l.vertical" in s.surface_names
    assert s.module_ids == ("center", "left1", "right1", "tail_l", "tail_r")


def test_incidence_in_chord_vec():
    a = parse_assembly(
        'format = 1\n[flight]\nairspeed = 15.0\n[[module]]\nid = "c"\ntype = "wing_segment"\n'
        "incidence = 4.0\n"
    )
    s = make_strips(build_aircraft(a))
    th = np.radians(4.0)
    assert np.allclose(s.chord_vec, [-np.cos(th), 0, np.sin(th)])
    assert np.allclose(s.normal, [-np.sin(th), 0, -np.cos(th)])  # tilted back with the chord


def test_control_arrays(asm3):
    ac = build_aircraft(asm3)
    s = make_strips(ac)
    assert set(s.control_gain) == set(CONTROL_INPUTS)
    y = s.r_qc[:, 1]
    ail = s.control_gain["aileron"]
    assert np.all(ail[(ail != 0) & (y > 0)] == 1) and np.all(ail[(ail != 0) & (y < 0)] == -1)
    assert np.count_nonzero(ail) == 2 * 48
    kinds = np.array([p.kind for p in ac.panels])[s.panel]
    assert np.all(s.control_gain["elevator"][kinds == "horizontal"] == 1)
    assert np.all(s.control_gain["rudder"][kinds == "vertical"] == 1)
    assert np.all(s.control_gain["flap"] == 0)
    moved = ail != 0
    assert np.allclose(s.control_chord_fraction[moved], 0.25)
    assert np.allclose(s.max_deflection[moved], np.radians(20))
    assert np.allclose(s.max_deflection[kinds == "vertical"], np.radians(25))
    center = s.module == s.module_ids.index("center")
    assert np.all(s.control_chord_fraction[center] == 0) and np.all(s.max_deflection[center] == 0)


def test_cosine_spacing_bunches_at_ends(asm3):
    ac = build_aircraft(asm3)
    s = make_strips(ac, spacing="cosine", per_module={"center": 10})
    w = s.width[s.panel == 0]
    assert len(w) == 10 and w[0] < w[4] and w[-1] < w[5]
    assert w.sum() == pytest.approx(0.5)
    with pytest.raises(ValueError):
        make_strips(ac, spacing="log")


def test_strips_fast():
    ac = build_aircraft(load_assembly(AIRCRAFT_DIR / "5seg_twin.toml"))
    assert mean_seconds(lambda: make_strips(ac), 20) < 0.01


def test_mirror_image_aircraft_gives_mirrored_strips():
    """An asymmetric aircraft and its mirror image (every right built on the left instead)."""
    head = 'format = 1\n[flight]\nairspeed = 15.0\n[[module]]\nid = "c"\ntype = "wing_segment"\n'

    def side(s, port, boom):
        return (
            head
            + f'[[module]]\nid = "s"\ntype = "wing_segment"\nattach = "c.{port}"\n'
            + 'dihedral = 6.0\nincidence = 2.0\nspan = 0.7\ncontrol = { type = "elevon" }\n'
            + f'[[module]]\nid = "t"\ntype = "vtail"\nattach = "s.{boom}"\n'
        )

    right = make_strips(build_aircraft(parse_assembly(side("right", "right", "boom_right"))))
    left = make_strips(build_aircraft(parse_assembly(side("left", "left", "boom_left"))))
    assert right.n == left.n
    index = {tuple(np.round(q, 9)): i for i, q in enumerate(left.r_qc)}
    for i in range(right.n):
        j = index[tuple(np.round(_mirror(right.r_qc[i]), 9))]
        assert left.r_a[j] == pytest.approx(_mirror(right.r_b[i]), abs=1e-12)
        assert left.normal[j] == pytest.approx(_mirror(right.normal[i]), abs=1e-12)
        assert left.chord_vec[j] == pytest.approx(_mirror(right.chord_vec[i]), abs=1e-12)
        for k, sign in (("aileron", -1), ("elevator", 1), ("rudder", -1), ("flap", 1)):
            assert left.control_gain[k][j] == sign * right.control_gain[k][i]


def test_junction_test_closed_form():
    """A point lies on a surface when within 2 % of the chord of its plane and -1..101 % along
    its chord (chord 0.2 m, chord along +x... here LE -> TE is -x, normal -z)."""
    from geometry.junctions import over_chord

    cv, nv, c = np.array([-1.0, 0.0, 0.0]), np.array([0.0, 0.0, -1.0]), 0.2
    pts = np.array(
        [
            [-0.1, 0.3, 0.0],  # mid-chord, in plane, anywhere along the span
            [-0.1, 0.0, 0.0039],  # 1.95 % of the chord off the plane
            [-0.1, 0.0, -0.0041],  # 2.05 % off
            [0.0019, 0.0, 0.0],  # 0.95 % ahead of the leading edge
            [0.0021, 0.0, 0.0],  # 1.05 % ahead
            [-0.2019, 0.0, 0.0],  # 100.95 % along
            [-0.2021, 0.0, 0.0],
        ]
    )
    assert over_chord(pts, cv, nv, c).tolist() == [True, True, False, True, False, True, False]


@pytest.mark.parametrize("density", [12.0, 96.0])
@pytest.mark.parametrize("spacing", ["uniform", "cosine"])
def test_no_junction_inside_a_strip(density, spacing):
    """Strips are split at junctions once, by make_strips: no other surface's panel ends inside
    a strip (its end trailing leg would pass through the strip's collocation point)."""
    from geometry.junctions import over_chord, panel_ends

    files = sorted(AIRCRAFT_DIR.glob("*.toml"))
    files += sorted((AIRCRAFT_DIR.parent.parent / "tests/data/validation").glob("*.toml"))
    found = 0
    for f in files:
        s = make_strips(build_aircraft(load_assembly(f)), density, spacing=spacing)
        ends, end_surf, _ = panel_ends(s)
        for p, sp in zip(ends, end_surf, strict=True):
            rel = p - s.r_le
            t = np.einsum("nk,nk->n", rel, s.span_vec) / s.width + 0.5
            on = over_chord(rel, s.chord_vec, s.normal, s.chord) & (s.surface != sp)
            found += int(np.any(on & (np.abs(t) < 1.5)))  # a junction near this strip...
            assert not np.any(on & (t > 0.01) & (t < 0.99)), f.name  # ...never inside it
    assert found > 0  # the layouts do have junctions
