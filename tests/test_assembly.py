"""Assembly files: validation (one bad file per error class), round trip, edit operations."""

from __future__ import annotations

import os
import re
import tomllib
from pathlib import Path

import pytest

from geometry.assembly import (
    DEFAULT_AIRCRAFT,
    Assembly,
    ModuleSpec,
    add_module,
    dumps_assembly,
    free_ports,
    load_assembly,
    parse_assembly,
    remove_module,
    save_assembly,
    set_attach,
    set_design,
    set_field,
    set_flight,
)
from geometry.conventions import isa_density
from geometry.errors import AssemblyError
from geometry.layout import build_aircraft

BAD = sorted((Path(__file__).parent / "data" / "bad").glob("*.toml"))


def _expect(path: Path) -> dict[str, str]:
    first = path.read_text().splitlines()[0]
    assert first.startswith("# expect:"), path
    return dict(kv.split("=", 1) for kv in first[len("# expect:") :].split())


def test_bad_files_exist():
    assert len(BAD) >= 40


@pytest.mark.parametrize("path", BAD, ids=[p.stem for p in BAD])
def test_bad_file(path: Path):
    before, mtime = path.read_bytes(), path.stat().st_mtime_ns
    with pytest.raises(AssemblyError) as info:
        load_assembly(path)
    msg = str(info.value)
    exp = _expect(path)
    assert "\n" not in msg
    assert msg.startswith(str(path) + ": ")
    if "module" in exp:
        assert f"module '{exp['module']}'" in msg
        assert info.value.module == exp["module"]
    else:
        assert "module '" not in msg
    if "field" in exp:
        assert f"field '{exp['field']}'" in msg
        assert info.value.field == exp["field"]
    if "line" in exp:
        assert f"line {exp['line']}" in msg
    assert path.read_bytes() == before and path.stat().st_mtime_ns == mtime


def test_reference_files_validate(reference_path):
    before = reference_path.read_bytes()
    asm = load_assembly(reference_path)
    assert asm.airspeed == 15.0 and asm.density == pytest.approx(1.225)
    assert asm.source == str(reference_path)
    assert reference_path.read_bytes() == before


def test_default_aircraft():
    asm = load_assembly(DEFAULT_AIRCRAFT)
    assert DEFAULT_AIRCRAFT.name == "3seg_twin.toml"
    assert asm.ids == ("center", "left1", "right1", "pod", "tail_l", "tail_r")


def test_round_trip(reference_path, tmp_path):
    a = load_assembly(reference_path)
    p1, p2 = tmp_path / "a.toml", tmp_path / "b.toml"
    save_assembly(a, p1)
    b = load_assembly(p1)
    assert b == a
    save_assembly(b, p2)
    assert p1.read_bytes() == p2.read_bytes()
    assert load_assembly(p2) == a
    assert sorted(f.name for f in tmp_path.iterdir()) == ["a.toml", "b.toml"]  # no temp files


def test_dump_writes_only_overrides(asm3):
    text = dumps_assembly(asm3)
    assert "span" not in text and "boom_length" not in text
    doc = tomllib.loads(text)
    assert doc["module"][2] == {
        "id": "right1",
        "type": "wing_segment",
        "attach": "center.right",
        "control": {"type": "aileron", "chord_fraction": 0.25, "max_deflection": 20.0},
    }


def test_round_trip_of_every_table(tmp_path):
    text = """
format = 1
name = "all tables"
[flight]
airspeed = 18
density = 1.1
[design]
actuator_tau = 0.03
[design.roll]
wn = 12.5
[design.yaw]
wn = "auto"
zeta = 0.8
[analysis]
model = "classic"
spacing = "cosine"
strip_density = 40
[[module]]
id = "c"
type = "wing_segment"
span = 1
dihedral = 3.5
[[module]]
id = "t"
type = "vtail"
attach = "c.boom_center"
control = { chord_fraction = 1.0 }
[[module]]
id = "spare"
type = "tail"
position = [-2, 1, 0]
horizontal = { span = 0.2, control = { max_deflection = 15.0 } }
[[mass]]
name = "camera"
mass = 0.1
position = [0.2, 0.0, 0.02]
"""
    a = parse_assembly(text, "x.toml")
    assert a.density == 1.1 and a.airspeed == 18.0
    assert a.module("c").params == {"span": 1, "dihedral": 3.5}
    assert a.module("spare").position == (-2.0, 1.0, 0.0)
    assert a.design_params["roll"] == {"wn": 12.5, "zeta": 0.7, "step_deg_s": 60.0}
    assert a.design_params["sample_time"] == 0.004
    assert a.analysis_params == {"model": "classic", "spacing": "cosine", "strip_density": 40}
    save_assembly(a, tmp_path / "x.toml")
    b = load_assembly(tmp_path / "x.toml")
    assert b == a
    assert dumps_assembly(b) == dumps_assembly(a)


def test_density_from_altitude():
    a = parse_assembly(
        "format = 1\n[flight]\nairspeed = 12.0\naltitude = 1000.0\n"
        '[[module]]\nid = "c"\ntype = "wing_segment"\n'
    )
    assert a.density == pytest.approx(isa_density(1000.0))
    b = set_flight(a, "density", 1.0)
    assert b.flight == {"airspeed": 12.0, "density": 1.0}
    assert set_flight(b, "altitude", 0.0).density == pytest.approx(1.225)


def test_save_is_atomic_and_leaves_no_temp(tmp_path, asm3, monkeypatch):
    p = tmp_path / "a.toml"
    p.write_text("old")
    calls = []
    real = os.replace
    monkeypatch.setattr(os, "replace", lambda s, d: (calls.append((s, d)), real(s, d)))
    save_assembly(asm3, p)
    assert len(calls) == 1 and Path(calls[0][0]).parent == tmp_path
    assert load_assembly(p) == asm3
    assert sorted(f.name for f in tmp_path.iterdir()) == ["a.toml"]


# --- edit operations ---------------------------------------------------------------------------


def test_add_module_auto_id(asm3):
    a = add_module(asm3, "wing_segment", "right1.right")
    b = add_module(a, "wing_segment", "left1.left")
    assert a.modules[-1].id == "wing_segment1" and b.modules[-1].id == "wing_segment2"
    assert asm3.ids == ("center", "left1", "right1", "pod", "tail_l", "tail_r")  # unchanged
    assert build_aircraft(b).reference.b == pytest.approx(2.5)


def test_add_module_errors(asm3):
    with pytest.raises(AssemblyError, match="already taken"):
        add_module(asm3, "pod", "center.nose")
    with pytest.raises(AssemblyError, match="duplicate id"):
        add_module(asm3, "pod", "left1.nose", module_id="pod")
    with pytest.raises(AssemblyError, match="unknown module type"):
        add_module(asm3, "canard", "left1.nose")


def test_add_unattached_module_is_not_analysed(asm3):
    a = add_module(asm3, "tail", None, "spare", position=(-2.0, 2.0, 0.0))
    ac = build_aircraft(a)
    assert ac.unattached == ("spare",)
    assert "spare" not in ac.module_types and ac.detached_types == {"spare": "tail"}
    assert len(ac.panels) == len(build_aircraft(asm3).panels)
    assert {p.module_id for p in ac.detached_panels} == {"spare"}
    assert ac.detached_bodies[0].start == pytest.approx([-2.0, 2.0, 0.0])


def test_remove_module_detaches_children_where_they_lie(asm3):
    a = add_module(asm3, "wing_segment", "right1.right", "right2")
    b = remove_module(a, "right1")
    r2 = b.module("right2")
    assert r2.attach is None and r2.position == pytest.approx((0.0, 1.0, 0.0))
    assert "right1" not in b.ids
    ac = build_aircraft(b)
    assert ac.unattached == ("right2",)
    q = ac.detached_panels[0]
    assert q.le_start == pytest.approx([0.0, 0.75, 0.0]) and q.le_end == pytest.approx([0, 1.25, 0])
    with pytest.raises(AssemblyError, match="root"):
        remove_module(a, "center")
    with pytest.raises(AssemblyError, match="module 'nope': no such module"):
        remove_module(a, "nope")


def test_remove_keeps_params(asm3):
    a = set_field(asm3, "tail_r", "horizontal.span", 0.25)
    a = add_module(a, "wing_segment", "right1.right", "right2")
    b = remove_module(a, "right1")
    assert b.module("tail_r").params == {"horizontal": {"span": 0.25}}


def test_set_field(asm3):
    a = set_field(asm3, "right1", "span", 0.6)
    assert a.module("right1").params["span"] == 0.6
    a = set_field(a, "tail_l", "horizontal.control.max_deflection", 15.0)
    assert a.module("tail_l").params == {"horizontal": {"control": {"max_deflection": 15.0}}}
    b = set_field(a, "tail_l", "horizontal.control.max_deflection", None)
    assert b.module("tail_l").params == {}
    c = set_field(a, "right1", "control", None)
    assert "control" not in c.module("right1").params
    assert build_aircraft(c).panels_of("right1")[0].control is None
    d = set_field(asm3, "center", "control.type", "flap")
    assert d.module("center").params == {"control": {"type": "flap"}}
    assert asm3.module("right1").params.get("span") is None  # original untouched


@pytest.mark.parametrize(
    "module, field, value, match",
    [
        ("right1", "span", 0.0, r"allowed \(0, 5\] m"),
        ("right1", "span", 7.0, r"out of range"),
        ("right1", "chord", "0.2", "must be a number"),
        ("right1", "mass", True, "must be a number"),
        ("right1", "control.chord_fraction", 0.0, r"\(0, 1\]"),
        ("right1", "control.type", "rudder", "allowed: aileron, flap, elevon"),
        ("tail_l", "horizontal.wingspan", 0.3, "unknown field"),
        ("tail_l", "vertical.airfoil", "nope", "unknown airfoil"),
        ("center", "control.type", "elevon", "needs a side"),
        ("center", "attach", "x.y", "not a parameter"),
    ],
)
def test_set_field_errors(asm3, module, field, value, match):
    with pytest.raises(AssemblyError, match=match) as e:
        set_field(asm3, module, field, value)
    assert e.value.module == module


def test_set_attach(asm3):
    with pytest.raises(AssemblyError, match="intersects module 'tail_l'"):
        set_attach(asm3, "tail_r", "center.boom_center")  # its horizontal overlaps tail_l's
    a = set_attach(asm3, "tail_r", "right1.boom_center")
    assert build_aircraft(a).ports[("tail_r", "front")] == pytest.approx([-0.25, 0.5, 0.0])
    b = set_attach(a, "tail_r", None)
    assert b.module("tail_r").position == pytest.approx((-0.25, 0.5, 0.0))
    assert build_aircraft(b).unattached == ("tail_r",)
    c = set_attach(b, "tail_r", "center.boom_right")
    assert c.module("tail_r").attach == "center.boom_right"
    assert build_aircraft(c).unattached == ()
    with pytest.raises(AssemblyError, match="boom port"):
        set_attach(asm3, "tail_r", "right1.right")
    with pytest.raises(AssemblyError, match="cycle"):
        x = add_module(set_attach(asm3, "right1", None), "wing_segment", "right1.right", "r2")
        set_attach(x, "right1", "r2.right")


def test_subtree_of_an_unattached_module_is_unattached(asm3):
    a = add_module(asm3, "wing_segment", "right1.right", "right2")
    b = set_attach(a, "right1", None, position=(0.0, 3.0, 0.0))
    ac = build_aircraft(b)
    assert set(ac.unattached) == {"right1", "right2"}
    assert ac.ports[("right2", "right")] == pytest.approx([0.0, 3.75, 0.0])
    assert ac.reference.S == pytest.approx(0.25)


def test_free_ports(asm3):
    assert free_ports(asm3, "wing_segment") == ["left1.left", "right1.right"]
    assert free_ports(asm3, "pod") == ["left1.nose", "right1.nose"]
    tails = free_ports(asm3, "tail")
    assert "center.boom_center" in tails and "center.boom_left" not in tails
    assert free_ports(build_aircraft(asm3), "vtail") == tails
    a = add_module(asm3, "wing_segment", "right1.right", "right2")
    assert "right2.right" not in free_ports(a, "wing_segment", exclude="right1")


def test_set_flight_and_design(asm3):
    a = set_flight(asm3, "airspeed", 20.0)
    assert a.airspeed == 20.0
    with pytest.raises(AssemblyError, match="flight.airspeed"):
        set_flight(asm3, "airspeed", -3.0)
    with pytest.raises(AssemblyError, match="flight.airspeed"):
        set_flight(asm3, "airspeed", None)
    d = set_design(asm3, "roll.wn", 15.0)
    assert d.design == {"roll": {"wn": 15.0}} and d.design_params["roll"]["wn"] == 15.0
    assert set_design(d, "roll.wn", None).design == {}
    with pytest.raises(AssemblyError, match="design.sample_time"):
        set_design(asm3, "sample_time", 0.0)


def test_assembly_equality_ignores_source(asm3):
    again = parse_assembly(dumps_assembly(asm3))
    assert again == asm3 and again.source == "<string>"


def test_value_objects_are_frozen(asm3):
    with pytest.raises(AttributeError):
        asm3.name = "x"  # type: ignore[misc]
    assert isinstance(asm3.modules[0], ModuleSpec) and isinstance(asm3, Assembly)


def test_errors_are_one_line_with_file(tmp_path):
    p = tmp_path / "a.toml"
    p.write_text('format = 1\n[flight]\nairspeed = 15.0\n[[module]]\nid = "c"\ntype = "wing"\n')
    with pytest.raises(AssemblyError) as e:
        load_assembly(p)
    assert re.fullmatch(rf"{re.escape(str(p))}: module 'c': field 'type': .+", str(e.value))


def test_format_doc_example_is_valid():
    doc = (Path(__file__).parent.parent / "docs" / "format.md").read_text()
    example = doc.split("```toml\n", 1)[1].split("```", 1)[0]
    a = parse_assembly(example, "format.md")
    ac = build_aircraft(a)
    assert ac.unattached == ("spare",) and ac.reference.S == pytest.approx(0.375)
    assert a.design_params["pitch"] == {"wn": "auto", "zeta": 0.7, "step_deg_s": 30.0}
    assert a.masses[0].name == "camera"


def test_numpy_values_are_stored_as_python(asm3, tmp_path):
    import numpy as np

    a = set_field(asm3, "right1", "span", np.float64(0.6))
    a = set_field(a, "right1", "control.max_deflection", np.int64(15))
    assert type(a.module("right1").params["span"]) is float
    assert type(a.module("right1").params["control"]["max_deflection"]) is int
    save_assembly(a, tmp_path / "a.toml")
    assert load_assembly(tmp_path / "a.toml") == a


def test_atomic_write_permissions(tmp_path):
    """New files get 0666 & ~umask (not mkstemp's 0600); existing files keep their mode; the
    process umask is never changed (it is process-wide: other threads create files too)."""
    import unittest.mock

    from geometry.fileio import atomic_write

    mask = os.umask(0o027)  # a umask other than the usual 022, set by the test itself
    try:
        with unittest.mock.patch("os.umask", side_effect=AssertionError("os.umask called")):
            new = atomic_write(tmp_path / "new.txt", "a")
    finally:
        os.umask(mask)
    assert new.stat().st_mode & 0o777 == 0o640
    os.chmod(new, 0o604)
    atomic_write(new, b"c")
    assert new.stat().st_mode & 0o777 == 0o604 and new.read_bytes() == b"c"
    os.chmod(new, 0o640)
    atomic_write(new, b"b")
    assert new.stat().st_mode & 0o777 == 0o640 and new.read_bytes() == b"b"
    assert [p.name for p in tmp_path.iterdir()] == ["new.txt"]  # no temp files left
