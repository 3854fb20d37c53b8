"""The configurator's edit rules as pure functions (``geometry.edits``): no session, no thread,
every input an Assembly (and its Aircraft), every output ids, candidates or a new Assembly."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import AIRCRAFT_DIR

from geometry import edits
from geometry.assembly import load_assembly, remove_module
from geometry.errors import AssemblyError
from geometry.layout import build_aircraft, placement


@pytest.fixture(scope="module")
def twin():
    return load_assembly(AIRCRAFT_DIR / "3seg_twin.toml")


def test_mirror_names_and_ports():
    assert edits.mirror_id("left1") == "right1" and edits.mirror_id("tail_right2") == "tail_left2"
    assert edits.mirror_id("tail_l") == "tail_r" and edits.mirror_id("fin_R") == "fin_L"
    assert edits.mirror_id("center") is None and edits.mirror_id("pod") is None
    assert edits.mirror_port("boom_left") == "boom_right" and edits.mirror_port("nose") == "nose"


def test_partner_naming_and_explicit_pairs(twin):
    assert edits.partner(twin, "tail_l") == "tail_r"
    assert edits.partner(twin, "center") is None
    assert edits.partner(twin, "pod", {"pod": "center"}) == "center"  # explicit wins
    assert edits.partner(twin, "pod", {"pod": "gone"}) is None  # only ids that exist
    assert edits.mirrored_attach(twin, "left1.boom_left") == "right1.boom_right"
    assert edits.mirrored_attach(twin, "center.boom_left") == "center.boom_right"


def test_new_ids_are_free_on_both_sides(twin):
    assert edits.new_id(twin, "wing_segment", "right") == "right2"  # left1/right1 taken
    assert edits.new_id(twin, "tail", "left") == "tail_left1"
    assert edits.new_id(twin, "tail", None) == "tail1"
    asm = edits.apply_add(twin, "wing_segment", edits.AddPlan("right1.right", None, "right2"))
    assert edits.new_id(asm, "wing_segment", "left") == "left3"  # right2 blocks left2


def test_subtree_follows_attachments(twin):
    assert edits.subtree(twin, "center")[0] == "center"
    assert set(edits.subtree(twin, "center")) == set(twin.ids)
    assert edits.subtree(twin, "left1") == ["left1"]


def test_coerce_field_text_numbers_and_refusals(twin):
    assert edits.coerce_field(twin, "right1", "span", " 0.6 ") == 0.6
    assert isinstance(edits.coerce_field(twin, "right1", "span", 1), float)
    assert edits.coerce_field(twin, "right1", "span", None) is None
    assert edits.coerce_field(twin, "right1", "control.type", "elevon") == "elevon"
    with pytest.raises(AssemblyError, match="must be a number"):
        edits.coerce_field(twin, "right1", "span", "abc")
    with pytest.raises(AssemblyError, match="no such field"):
        edits.coerce_field(twin, "right1", "wingspan", 1.0)
    both = edits.set_field_pair(twin, "right1", "span", "0.7", "left1")
    assert both.module("left1").params["span"] == 0.7 == both.module("right1").params["span"]
    assert twin.module("left1").params.get("span") is None  # the input is not changed


def test_add_plans_pair_first_then_single_then_beside(twin):
    ac = build_aircraft(twin)
    plans = edits.add_plans(twin, ac, "wing_segment", "right1")
    assert plans[0] == edits.AddPlan("right1.right", None, "right2", ("left2", "left1.left"))
    assert plans[1] == edits.AddPlan("right1.right", None, "right2")
    assert plans[-1].attach is None and plans[-1].position[1] > ac.reference.b / 2
    single = edits.add_plans(twin, ac, "wing_segment", "right1", mirrored=False)
    assert all(p.pair is None for p in single)
    new, plan = edits.add_first_fit(twin, "wing_segment", plans)
    assert plan is plans[0] and {"left2", "right2"} <= set(new.ids)
    with pytest.raises(AssemblyError):
        edits.add_plans(twin, ac, "wing_segment", "nosuch")


def test_mirror_module_creates_or_resyncs(twin):
    one = remove_module(twin, "tail_r")
    ac = build_aircraft(one)
    new, pid = edits.mirror_module(one, ac, "tail_l")
    assert pid == "tail_r" and new.module("tail_r").attach == "center.boom_right"
    synced, same = edits.mirror_module(
        edits.set_field_pair(new, "tail_l", "boom_length", 0.7), ac, "tail_l"
    )
    assert same == "tail_r" and synced.module("tail_r").params["boom_length"] == 0.7
    with pytest.raises(edits.EditError, match="root"):
        edits.mirror_module(twin, build_aircraft(twin), "center")
    with pytest.raises(edits.EditError, match="symmetry plane"):
        edits.mirror_module(twin, build_aircraft(twin), "pod")


def test_mirror_of_an_unattached_module_is_mirrored_in_y(twin):
    asm = edits.drop(twin, build_aircraft(twin), "tail_r", (0.0, 3.0, 0.1))[0]
    asm = remove_module(asm, "tail_l")
    new, pid = edits.mirror_module(asm, build_aircraft(asm), "tail_r")
    assert pid == "tail_l" and new.module("tail_l").position == (0.0, -3.0, 0.1)


def test_snap_and_drop(twin):
    ac = build_aircraft(twin)
    free = remove_module(twin, "tail_r")
    fac = build_aircraft(free)
    port = np.asarray(fac.ports[("center", "boom_right")])
    asm, at = edits.drop(free, fac, "tail_l", port + [0.03, -0.02, 0.0])
    assert at == "center.boom_right" and asm.module("tail_l").attach == at
    # a small drag snaps back to its own port: nothing changes (the same object)
    jp = np.asarray(placement(ac, "tail_l")) + [0.02, 0.0, 0.0]
    same, at = edits.drop(twin, ac, "tail_l", jp)
    assert same is twin and at == "center.boom_left"
    far = edits.snap_candidate(twin, ac, "tail_l", (0.0, 3.0, 0.0))
    assert far is None
    asm, at = edits.drop(twin, ac, "tail_l", (0.0, 3.0, 0.0))
    assert at is None and asm.module("tail_l").position == (0.0, 3.0, 0.0)
    assert edits.snap_candidate(twin, ac, "center", (0.0, 0.0, 0.0)) is None
    with pytest.raises(edits.EditError, match="cannot be detached"):
        edits.drop(twin, ac, "center", (3.0, 3.0, 0.0))


def test_a_pair_edit_is_validated_once_and_refused_naming_the_edited_module(monkeypatch, twin):
    from geometry import assembly as ops

    calls = []
    real = ops.validate
    monkeypatch.setattr(ops, "validate", lambda a: calls.append(a) or real(a))
    both = edits.set_field_pair(twin, "right1", "span", 0.6, "left1")
    assert len(calls) == 1 and calls[0] is both  # the geometry check runs on the whole pair
    with pytest.raises(AssemblyError, match=r"module 'right1': field 'span'"):
        edits.set_field_pair(twin, "right1", "span", 99.0, "left1")
