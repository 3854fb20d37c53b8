"""Module catalog: files, defaults, resolution."""

from __future__ import annotations

import pytest

from geometry.catalog import check_params, load_catalog, module_type, resolve_params
from geometry.errors import AssemblyError


def test_catalog_has_the_four_types():
    cat = load_catalog()
    assert set(cat) == {"wing_segment", "tail", "vtail", "pod"}
    assert load_catalog() is cat  # cached


def test_reference_defaults():
    w = resolve_params("wing_segment")
    assert (w["span"], w["chord"], w["airfoil"], w["mass"]) == (0.5, 0.25, "psu94097", 0.15)
    assert (w["incidence"], w["dihedral"], w["control"]) == (0.0, 0.0, None)
    t = resolve_params("tail")
    assert (t["boom_length"], t["height"], t["boom_diameter"], t["mass"]) == (
        0.55,
        0.05,
        0.02,
        0.12,
    )
    assert t["horizontal"] == {
        "span": 0.30,
        "chord": 0.15,
        "airfoil": "n63010a",
        "incidence": 0.0,
        "control": {"type": "elevator", "chord_fraction": 0.30, "max_deflection": 20.0},
    }
    assert t["vertical"]["control"] == {
        "type": "rudder",
        "chord_fraction": 0.30,
        "max_deflection": 25.0,
    }
    assert (t["vertical"]["height"], t["vertical"]["chord"]) == (0.15, 0.15)
    v = resolve_params("vtail")
    assert (v["span"], v["chord"], v["dihedral"], v["mass"]) == (0.45, 0.15, 40.0, 0.15)
    assert v["control"]["type"] == "ruddervator"
    p = resolve_params("pod")
    assert (p["length"], p["diameter"], p["mass"]) == (0.35, 0.08, 0.8)


def test_optional_control_filled_with_defaults():
    w = resolve_params("wing_segment", {"control": {"type": "flap"}})
    assert w["control"] == {"type": "flap", "chord_fraction": 0.25, "max_deflection": 20.0}


def test_deep_merge_keeps_sibling_defaults_and_does_not_alias():
    ov = {"horizontal": {"span": 0.4, "control": {"chord_fraction": 1.0}}, "boom_length": 1}
    t = resolve_params("tail", ov)
    assert t["horizontal"]["span"] == 0.4 and t["horizontal"]["chord"] == 0.15
    assert t["horizontal"]["control"] == {
        "type": "elevator",
        "chord_fraction": 1.0,
        "max_deflection": 20.0,
    }
    assert isinstance(t["boom_length"], float)
    t["horizontal"]["span"] = 9.0
    assert ov["horizontal"]["span"] == 0.4
    assert resolve_params("tail")["horizontal"]["span"] == 0.30


def test_every_field_has_a_default_and_a_unit_or_type():
    for mt in load_catalog().values():
        assert mt.ports, mt.name
        for spec in mt.fields.values():
            if spec.type == "table":
                for sub in spec.fields.values():
                    assert sub.type in ("float", "string", "airfoil", "choice", "table")
            elif spec.type == "float":
                assert spec.default is not None and spec.unit, (mt.name, spec.name)


def test_ports():
    w = module_type("wing_segment")
    assert set(w.host_ports()) == {
        "left",
        "right",
        "nose",
        "boom_left",
        "boom_center",
        "boom_right",
    }
    assert module_type("tail").host_ports() == ()
    assert module_type("pod").attaches_to == "nose"


@pytest.mark.parametrize(
    "type_name, overrides, field",
    [
        ("wing_segment", {"span": -1.0}, "span"),
        ("wing_segment", {"control": {"type": "ruddervator"}}, "control.type"),
        ("tail", {"vertical": {"chord": "wide"}}, "vertical.chord"),
        ("vtail", {"dihedral": 90.0}, "dihedral"),
        ("pod", {"length": False}, "length"),
    ],
)
def test_check_params_names_the_field(type_name, overrides, field):
    with pytest.raises(AssemblyError) as e:
        check_params(type_name, overrides)
    assert e.value.field == field


def test_unknown_type():
    with pytest.raises(AssemblyError, match="known: pod, tail, vtail, wing_segment"):
        module_type("canard")
