"""Layout: port positions, panels, bodies, controls and reference quantities in body axes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from geometry.assembly import ASSETS, add_module, load_assembly, parse_assembly, set_field
from geometry.layout import build_aircraft, check_intersections

AIRCRAFT_DIR = ASSETS / "aircraft"

HEAD = 'format = 1\n[flight]\nairspeed = 15.0\n[[module]]\nid = "c"\ntype = "wing_segment"\n'


def _mod(id_, type_, attach, extra=""):
    return f'[[module]]\nid = "{id_}"\ntype = "{type_}"\nattach = "{attach}"\n{extra}'


@pytest.mark.parametrize(
    "name, S, b, c",
    [
        ("3seg_twin", 0.375, 1.5, 0.25),
        ("5seg_twin", 0.625, 2.5, 0.25),
        ("5seg_vtail", 0.625, 2.5, 0.25),
    ],
)
def test_reference_quantities(name, S, b, c):
    ref = build_aircraft(load_assembly(AIRCRAFT_DIR / f"{name}.toml")).reference
    assert (ref.S, ref.b, ref.c, ref.x_mac_le) == pytest.approx((S, b, c, 0.0), abs=1e-12)


def test_3seg_ports_and_panels(asm3):
    ac = build_aircraft(asm3)
    P = ac.ports
    assert P[("center", "nose")] == pytest.approx([0, 0, 0])
    assert P[("center", "left")] == pytest.approx([0, -0.25, 0])
    assert P[("right1", "right")] == pytest.approx([0, 0.75, 0])
    assert P[("center", "boom_left")] == pytest.approx([-0.25, -0.25, 0])
    assert P[("left1", "boom_center")] == pytest.approx([-0.25, -0.5, 0])
    wing = [p for p in ac.panels if p.kind == "wing"]
    assert [p.module_id for p in wing] == ["center", "left1", "right1"]
    for p in wing:  # ordered left -> right
        assert p.le_end[1] > p.le_start[1] and p.surface_id == "wing"
    tail_l = ac.panels_of("tail_l")
    hz, vt = tail_l
    assert hz.kind == "horizontal" and hz.surface_id == "tail_l.horizontal"
    assert hz.le_start == pytest.approx([-(0.25 + 0.55), -0.25 - 0.15, -0.05])
    assert hz.le_end == pytest.approx([-0.80, -0.25 + 0.15, -0.05])
    assert vt.kind == "vertical" and vt.surface_id == "tail_l.vertical"
    assert vt.le_start == pytest.approx([-0.80, -0.25, -0.05])
    assert vt.le_end == pytest.approx([-0.80, -0.25, -0.20])  # bottom -> top (up is -z)
    assert hz.control.gains == {"elevator": 1.0} and vt.control.gains == {"rudder": 1.0}
    assert vt.control.max_deflection_deg == 25.0 and hz.control.chord_fraction == 0.30
    booms = [b for b in ac.bodies if b.kind == "boom"]
    # the boom runs from the wing's trailing edge up to the tail root, carrying the tail
    assert booms[0].start == pytest.approx([-0.25, -0.25, 0])
    assert booms[0].end == pytest.approx(vt.le_start)
    assert booms[0].diameter == 0.02
    pod = next(b for b in ac.bodies if b.kind == "pod")
    assert pod.start == pytest.approx([0.35, 0, 0]) and pod.end == pytest.approx([0, 0, 0])
    assert pod.diameter == 0.08
    assert ac.unattached == () and ("center", "right") in ac.occupied_ports
    assert ("right1", "left") in ac.occupied_ports and ("pod", "rear") in ac.occupied_ports
    assert ac.attachments["tail_r"] == ("center", "boom_right")


def test_aileron_signs(asm3):
    ac = build_aircraft(asm3)
    assert ac.panels_of("right1")[0].control.gains == {"aileron": 1.0}
    assert ac.panels_of("left1")[0].control.gains == {"aileron": -1.0}
    assert ac.panels_of("center")[0].control is None
    assert ac.control_inputs == ("aileron", "elevator", "rudder")
    assert ac.max_deflection_deg("rudder") == 25.0


def test_elevon_and_flap_gains():
    a = parse_assembly(
        HEAD
        + _mod("r", "wing_segment", "c.right", 'control = { type = "elevon" }\n')
        + _mod("l", "wing_segment", "c.left", 'control = { type = "elevon" }\n')
    )
    a = set_field(a, "c", "control", {"type": "flap", "chord_fraction": 0.2})
    ac = build_aircraft(a)
    assert ac.panels_of("r")[0].control.gains == {"elevator": 1.0, "aileron": 1.0}
    assert ac.panels_of("l")[0].control.gains == {"elevator": 1.0, "aileron": -1.0}
    assert ac.panels_of("c")[0].control.gains == {"flap": 1.0}
    assert ac.panels_of("r")[0].control.max_deflection_deg == 20.0


def test_5seg_tail_positions():
    ac = build_aircraft(load_assembly(AIRCRAFT_DIR / "5seg_twin.toml"))
    assert ac.ports[("tail_l", "front")] == pytest.approx([-0.25, -0.75, 0])
    assert ac.ports[("tail_r", "front")] == pytest.approx([-0.25, 0.75, 0])
    assert ac.panels_of("left2")[0].le_start == pytest.approx([0, -1.25, 0])


def test_vtail_panels():
    ac = build_aircraft(load_assembly(AIRCRAFT_DIR / "5seg_vtail.toml"))
    left, right = ac.panels_of("vtail")
    g = math.radians(40.0)
    root = np.array([-0.80, 0.0, -0.05])
    assert left.le_end == pytest.approx(root) and right.le_start == pytest.approx(root)
    assert right.le_end == pytest.approx(root + 0.45 * np.array([0, math.cos(g), -math.sin(g)]))
    assert left.le_start == pytest.approx(root + 0.45 * np.array([0, -math.cos(g), -math.sin(g)]))
    assert left.kind == right.kind == "vtail" and left.surface_id == "vtail.vtail"
    assert left.control.gains == {"elevator": 1.0, "rudder": -1.0}
    assert right.control.gains == {"elevator": 1.0, "rudder": 1.0}
    # both normals point up; rudder (TE to +y = towards -normal*gain) on both sides
    assert left.normal[2] < 0 and right.normal[2] < 0
    for p in (left, right):
        te_motion = -p.control.gains["rudder"] * p.normal
        assert te_motion[1] > 0


def test_dihedral_and_incidence():
    a = parse_assembly(
        HEAD.replace('type = "wing_segment"\n', 'type = "wing_segment"\ndihedral = 10.0\n')
        + _mod("r", "wing_segment", "c.right", "dihedral = 5.0\nincidence = 3.0\n")
    )
    ac = build_aircraft(a)
    cl, cr = ac.panels_of("c")
    assert cl.le_end == pytest.approx([0, 0, 0]) and cr.le_start == pytest.approx([0, 0, 0])
    g = math.radians(10)
    tip = np.array([0, 0.25 * math.cos(g), -0.25 * math.sin(g)])
    assert cr.le_end == pytest.approx(tip) and ac.ports[("c", "right")] == pytest.approx(tip)
    (r,) = ac.panels_of("r")
    g5 = math.radians(5)
    assert r.le_end == pytest.approx(tip + 0.5 * np.array([0, math.cos(g5), -math.sin(g5)]))
    # positive incidence: leading edge up = trailing edge down (+z)
    i = math.radians(3)
    assert r.chord_vec[0] == pytest.approx(-math.cos(i)) and r.chord_vec[2] > 0
    assert ac.ports[("r", "boom_right")] == pytest.approx(r.le_end + 0.25 * r.chord_vec)
    assert ac.reference.b == pytest.approx(2 * tip[1] + 0.5 * math.cos(g5))
    assert ac.reference.S == pytest.approx(0.25 * ac.reference.b)


def test_mac_of_mixed_chords():
    a = parse_assembly(HEAD + _mod("r", "wing_segment", "c.right", "chord = 0.5\n"))
    ref = build_aircraft(a).reference
    S = 0.5 * 0.25 + 0.5 * 0.5
    assert ref.S == pytest.approx(S)
    assert ref.c == pytest.approx((0.5 * 0.25**2 + 0.5 * 0.5**2) / S)
    assert ref.x_mac_le == 0.0


def test_pod_on_outer_nose_and_tail_height():
    a = parse_assembly(
        HEAD
        + _mod("r", "wing_segment", "c.right")
        + _mod("p", "pod", "r.nose", "length = 0.2\n")
        + _mod("t", "tail", "r.boom_right", "height = -0.1\nboom_length = 1.0\n")
    )
    ac = build_aircraft(a)
    pod = next(b for b in ac.bodies if b.module_id == "p")
    assert pod.start == pytest.approx([0.2, 0.5, 0]) and pod.end == pytest.approx([0, 0.5, 0])
    hz = ac.panels_of("t")[0]
    assert hz.le_start[0] == pytest.approx(-1.25) and hz.le_start[2] == pytest.approx(0.1)


def test_reference_aircraft_do_not_intersect(reference_path):
    check_intersections(build_aircraft(load_assembly(reference_path)))


def test_build_is_cached():
    """The same assembly object builds once (the GUI asks on every push); an edited one (a new
    object) is built afresh.  Its speed is measured by benchmarks/bench_session.py, not here."""
    a = load_assembly(AIRCRAFT_DIR / "5seg_twin.toml")
    assert build_aircraft(a) is build_aircraft(a)
    b = add_module(a, "wing_segment", "right2.right")
    assert build_aircraft(b) is not build_aircraft(a)
    assert len(build_aircraft(b).panels) == len(build_aircraft(a).panels) + 1


def test_cross3_is_numpys_cross_bitwise():
    """geometry.aircraft.cross3 replaces np.cross on the build and intersection paths: the same
    products and differences, so the same bits (any magnitude, signed zeros included)."""
    import numpy as np

    from geometry.aircraft import cross3

    rng = np.random.default_rng(5)
    for _ in range(5000):
        u = rng.standard_normal(3) * 10.0 ** rng.integers(-6, 6)
        v = rng.standard_normal(3) * 10.0 ** rng.integers(-6, 6)
        v[rng.integers(0, 3)] = 0.0
        assert np.array_equal(cross3(u, v), np.cross(u, v))
        assert np.array_equal(np.signbit(cross3(u, v)), np.signbit(np.cross(u, v)))
