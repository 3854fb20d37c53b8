"""The headless configurator session: edits, drag targets, history, files, worker, recovery.

Most tests use a fast stand-in for the pipeline (geometry only) so they test the session, not the
aerodynamics; one test runs the real pipeline end to end.
"""

from __future__ import annotations

import threading

import numpy as np
import pytest

from app.pipeline import PipelineResult
from app.recovery import RecoveryStore
from app.session import HISTORY_LIMIT, MAX_UPLOAD_BYTES, Session, SessionError, mirror_id
from geometry.assembly import DEFAULT_AIRCRAFT, load_assembly, parse_assembly
from geometry.errors import AssemblyError
from geometry.layout import build_aircraft


def geometry_only(asm) -> PipelineResult:
    """A pipeline stand-in: the aircraft, no aero (tests of the session itself)."""
    return PipelineResult(asm, build_aircraft(asm), None, None)


@pytest.fixture
def store(tmp_path):
    return RecoveryStore(tmp_path / "recovery")


@pytest.fixture
def session(store):
    s = Session(compute=geometry_only, recovery=store)
    yield s
    s.close()


def ids(s: Session) -> tuple[str, ...]:
    return s.assembly.ids


def test_starts_with_default_aircraft_and_computes(session):
    assert session.path == DEFAULT_AIRCRAFT
    assert session.wait_idle(10)
    st = session.state()
    assert st.result is not None and st.result.assembly == session.assembly
    assert not st.dirty and not st.can_undo


def test_add_attaches_at_a_free_port_and_selects(session):
    session.mirror_edits = False  # one module per add (with mirroring on: the pair)
    n = len(ids(session))
    mid = session.add_module("wing_segment")
    m = session.assembly.module(mid)
    assert len(ids(session)) == n + 1
    assert m.attach in ("left1.left", "right1.right")  # the root's span ports are taken
    assert session.selection == mid
    assert mid.startswith(("left", "right"))  # side-named, so mirroring pairs it
    # the next one goes on the selection
    mid2 = session.add_module("wing_segment")
    assert session.assembly.module(mid2).attach.split(".")[0] == mid


def test_add_skips_ports_where_it_would_intersect(session):
    session.add_module("wing_segment")
    tid = session.add_module("tail")
    assert session.assembly.module(tid).attach is not None
    build_aircraft(session.assembly)  # valid


def test_attach_by_drag_target_and_candidate_highlight(session):
    s = session
    s.delete("tail_r")  # frees center.boom_right
    assert "tail_r" not in ids(s)
    tid = s.add_module("tail", near="center")
    assert s.assembly.module(tid).attach is not None
    # drop it far away: detached, lies where dropped
    far = (0.0, 3.0, 0.0)
    assert s.candidate_port(tid, far) is None
    assert s.drag_release(tid, far) is None
    m = s.assembly.module(tid)
    assert m.attach is None and m.position == far
    assert tid in build_aircraft(s.assembly).unattached
    # drag its join point next to the free boom port: that is the candidate, and it snaps
    port = s.aircraft().ports[("center", "boom_right")]
    near = np.asarray(port) + [0.03, -0.02, 0.01]
    cand = s.candidate_port(tid, near)
    assert cand is not None and cand.attach == "center.boom_right"
    assert s.drag_release(tid, near) == "center.boom_right"
    assert s.assembly.module(tid).attach == "center.boom_right"


def test_detach_by_drag_target(session):
    s = session
    assert s.drag_release("pod", (1.0, 1.5, 0.0)) is None
    assert s.assembly.module("pod").attach is None
    assert "pod" in build_aircraft(s.assembly).unattached
    with pytest.raises(SessionError):
        s.drag_release("center", (3.0, 3.0, 0.0))  # the root cannot be detached
    s.undo()
    assert s.assembly.module("pod").attach == "center.nose"


def test_small_drag_snaps_back_to_its_own_port(session):
    s = session
    before = s.assembly
    jp = s.join_point("tail_l") + [0.02, 0.0, 0.0]
    assert s.drag_release("tail_l", jp) == "center.boom_left"
    assert s.assembly == before and not s.state().can_undo


def test_edit_field_applies_to_mirrored_pair_in_one_step(session):
    s = session
    s.set_field("right1", "span", 0.6)
    assert s.assembly.module("right1").params["span"] == 0.6
    assert s.assembly.module("left1").params["span"] == 0.6
    s.undo()
    assert "span" not in s.assembly.module("left1").params
    s.mirror_edits = False
    s.set_field("right1", "span", "0.55")  # GUI text is converted
    assert s.assembly.module("right1").params["span"] == 0.55
    assert "span" not in s.assembly.module("left1").params
    s.set_field("tail_l", "horizontal.chord", 0.12)
    assert s.assembly.module("tail_l").params["horizontal"]["chord"] == 0.12


@pytest.mark.parametrize("value", [-0.5, 0.0, 99.0, "abc", float("nan")])
def test_invalid_value_is_reported_and_not_applied(session, value):
    s = session
    before, version = s.assembly, s.version
    with pytest.raises(AssemblyError) as e:
        s.set_field("right1", "span", value)
    assert "span" in str(e.value)
    assert s.assembly is before and s.version == version and not s.state().can_undo
    with pytest.raises(AssemblyError):
        s.set_field("right1", "no_such_field", 1.0)


def test_undo_redo_and_history_depth(session):
    s = session
    original = s.assembly
    for i in range(60):
        s.set_field("center", "chord", 0.2 + 0.001 * i)
    assert s.assembly.module("center").params["chord"] == pytest.approx(0.259)
    for _ in range(60):
        assert s.undo()
    assert s.assembly == original and not s.undo()
    assert s.redo() and s.assembly.module("center").params["chord"] == pytest.approx(0.2)
    s.set_field("center", "chord", 0.3)  # a new edit clears the redo stack
    assert not s.redo()
    assert HISTORY_LIMIT >= 50


def test_mirror_creates_partner_at_mirrored_port(session):
    s = session
    mid = s.add_module("wing_segment", near="right1")
    assert s.assembly.module(mid).attach == "right1.right"
    s.set_field(mid, "dihedral", 5.0)
    pid = s.mirror(mid)
    assert pid == mirror_id(mid) and s.partner(mid) == pid
    p = s.assembly.module(pid)
    assert p.attach == "left1.left" and p.params == {"dihedral": 5.0}
    ac = build_aircraft(s.assembly)
    assert ac.ports[(pid, "left")][1] == pytest.approx(-ac.ports[(mid, "right")][1])
    with pytest.raises(SessionError):
        s.mirror("center")


def test_save_open_round_trip(session, tmp_path):
    s = session
    s.set_field("right1", "span", 0.65)
    s.add_module("pod", near="right1")
    assert s.dirty
    out = tmp_path / "mine.toml"
    s.save(out)
    assert not s.dirty and s.path == out
    saved = s.assembly
    s.new()
    assert s.path is None and s.assembly != saved
    with pytest.raises(SessionError):
        s.save()  # untitled: needs Save as
    s.open(out)
    assert s.assembly == saved and s.path == out and not s.dirty
    assert load_assembly(out) == saved


def test_open_bytes_is_size_limited_and_validated(session):
    s = session
    before = s.assembly
    with pytest.raises(SessionError):
        s.open_bytes("big.toml", b"#" * (MAX_UPLOAD_BYTES + 1))
    with pytest.raises(AssemblyError):
        s.open_bytes("bad.toml", b"format = 1\nname = 3\n")
    assert s.assembly is before
    s.open_bytes("ok.toml", DEFAULT_AIRCRAFT.read_bytes())
    assert s.assembly == load_assembly(DEFAULT_AIRCRAFT)


def test_burst_of_200_edits_leaves_a_consistent_state(store):
    runs = []

    def slow(asm):
        runs.append(asm)
        threading.Event().wait(0.005)
        return geometry_only(asm)

    s = Session(compute=slow, recovery=store)
    try:
        for i in range(200):
            s.set_field("right1", "span", 0.4 + 0.001 * i)
        assert s.wait_idle(30)
        st = s.state()
        assert st.current and st.result.assembly == st.assembly
        assert st.assembly.module("right1").params["span"] == pytest.approx(0.599)
        assert len(runs) < 200  # bursts coalesce
    finally:
        s.close()


def test_failed_assembly_keeps_last_valid_result_marked_stale(store):
    def fake(asm):
        span = asm.module("right1").params.get("span", 0.5)
        ok = span < 0.9
        errors = () if ok else ("untrimmable",)
        aero, synth = ("aero", "synth") if ok else (None, None)
        return PipelineResult(asm, build_aircraft(asm), aero, synth, errors=errors)

    s = Session(compute=fake, recovery=store)
    try:
        assert s.wait_idle(10) and not s.state().stale
        valid = s.valid_result
        s.set_field("right1", "span", 1.2)
        assert s.wait_idle(10)
        st = s.state()
        assert st.stale and st.valid is valid and st.result.errors == ("untrimmable",)
        s.undo()
        assert s.wait_idle(10) and not s.state().stale
    finally:
        s.close()


def test_recovery_written_offered_and_removed(store, tmp_path):
    src = tmp_path / "a.toml"
    src.write_bytes(DEFAULT_AIRCRAFT.read_bytes())
    s = Session(src, compute=geometry_only, recovery=store)
    s.set_field("right1", "span", 0.7)
    assert s.wait_idle(10)
    rec = store.find(src)
    assert rec is not None
    assert parse_assembly(rec.text()) == s.assembly
    s._w.stop = True  # simulate a crash: the worker stops, nothing cleans up
    s.close()
    assert store.find(src) is not None  # unsaved edits keep their recovery file
    again = Session(src, compute=geometry_only, recovery=store)
    try:
        offered = again.find_recovery()
        assert offered is not None and "a.toml" in offered.describe()
        again.restore(offered)
        assert again.assembly.module("right1").params["span"] == 0.7 and again.dirty
        again.save()
        assert store.find(src) is None  # a clean save removes it
    finally:
        again.close()


def test_exports(session):
    s = session
    assert s.export("toml").startswith(b"format = 1")
    assert s.export("stl")[:5] != b""
    assert s.export("glb")[:4] == b"glTF"
    assert s.export_filename("params") == "3seg_twin.params"
    with pytest.raises(SessionError):
        s.export("params")  # the stand-in pipeline designs no gains
    with pytest.raises(SessionError):
        s.export("xyz")


def test_real_pipeline_end_to_end(store):
    s = Session(compute=None, recovery=store)
    try:
        assert s.wait_idle(120)
        r = s.result
        assert r.aero is not None and r.synth is not None
        assert s.state().current and not s.state().stale
        params = s.export("params").decode()
        assert "FW_RR_P" in params or "RR" in params
        s.set_field("right1", "span", 0.6)
        assert s.wait_idle(120)
        assert s.result.assembly == s.assembly
        assert s.result.aero.reference.b > r.aero.reference.b
    finally:
        s.close()
