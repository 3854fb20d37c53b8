"""The viser app without a browser: it starts on port 0, builds GUI and scene, GUI callbacks drive
the session (assigning ``.value`` fires them synchronously), and it stops cleanly."""

from __future__ import annotations

import threading
import urllib.request

import numpy as np
import pytest

from app.recovery import RecoveryStore
from app.server import create_app
from geometry.assembly import DEFAULT_AIRCRAFT


def test_serves_http_on_loopback(app):
    assert app.port > 0 and app.url == f"http://127.0.0.1:{app.port}/"
    with urllib.request.urlopen(app.url, timeout=10) as r:
        assert r.status == 200


def test_scene_shows_modules_strips_and_markers(app):
    sc = app.server.scene
    for mid in app.session.assembly.ids:
        assert sc.get_handle_by_name(f"/aircraft/m/{mid}") is not None
    strips = sc.get_handle_by_name("/aircraft/strips")
    n = app.session.result.aero.strips.n
    assert strips.points.shape == (2 * n, 2, 3)
    assert len(np.unique(strips.colors.reshape(-1, 3), axis=0)) > 5  # coloured by cl
    assert sc.get_handle_by_name("/aircraft/cg").visible
    assert sc.get_handle_by_name("/aircraft").wxyz == pytest.approx((0.0, 1.0, 0.0, 0.0))


def test_panels_show_derivatives_gains_and_steps(app):
    p = app.panels
    assert "CLα" in p.deriv.content and "static margin" in p.deriv.content
    assert "verdict" in p.deriv.content
    assert "| roll |" in p.gains.content and "FW_RR" in p.gains.content
    assert "RLL_RATE" in p.gains.content
    rate, defl, _ = p.steps["pitch"]
    # command, rate, reduced model, and the two worst corners drawn faintly behind
    assert len(rate.data) == 6 and len(rate.data[0]) > 10
    assert np.isfinite(rate.data[4]).all() and np.isfinite(rate.data[5]).all()
    # the default aircraft passes the safety gate: its parameter downloads are enabled
    assert not p.download_buttons["params"].disabled and not p.download_gate.visible
    assert "up to date" in p.status.content or "incomplete" in p.status.content


def test_gains_tab_lists_each_warning_once(app):
    """Every synthesis warning appears exactly once in the Gains tab (it was shown twice: once
    from the collected list, once per axis)."""
    p, r = app.panels, app.session.result
    assert r is not None and r.synth is not None and r.synth.warnings
    for w in r.synth.warnings:
        assert p.gains.content.count(w) == 1, w


def test_palette_button_adds_a_mirrored_pair_and_undo_removes_it(app):
    """Mirrored editing on (the default): "Add wing segment" adds both tips' segments in one
    undo step; the aircraft stays symmetric."""
    s = app.session
    n, pushes = len(s.assembly.ids), app.pushes
    app.panels.add_buttons["wing_segment"].value = True  # fires the click callback
    assert len(s.assembly.ids) == n + 2
    a, b = s.last_added
    assert s.partner(a) == b and abs(s.asymmetry()) < 1e-9
    assert "mirrored pair" in app.panels.palette_msg.content
    assert app.wait_idle(120) and app.pushes > pushes
    for new in (a, b):
        assert app.server.scene.get_handle_by_name(f"/aircraft/m/{new}") is not None
    assert app.panels.props_head.content.startswith(f"**{a}**")
    assert "asymmetric" not in app.panels.status.content
    app.panels.undo_button.value = True
    assert len(s.assembly.ids) == n
    assert app.wait_idle(120)
    assert app.server.scene.get_handle_by_name(f"/aircraft/m/{a}") is None


def test_palette_button_without_mirroring_says_asymmetric(app):
    s = app.session
    app.panels.mirror_edits.value = False
    try:
        n = len(s.assembly.ids)
        app.panels.add_buttons["wing_segment"].value = True
        assert len(s.assembly.ids) == n + 1
        y = s.asymmetry()
        assert abs(y) > 0.05  # one 0.5 m segment on one side of a 1.5 m wing
        msg = app.panels.palette_msg.content
        assert "asymmetric" in msg and f"{y:+.3f} m" in msg and "Edit mirrored pairs" in msg
        assert app.wait_idle(120)
        assert "asymmetric" in app.panels.status.content  # and it stays said
        s.undo()
        assert app.wait_idle(120)
        assert "asymmetric" not in app.panels.status.content
    finally:
        app.panels.mirror_edits.value = True


def test_properties_field_edit_and_bad_value(app):
    s = app.session
    s.select("right1")
    f = app.panels.fields["span"]
    assert f.handle.label == "span [m]"
    f.handle.value = "0.55"
    assert s.assembly.module("right1").params["span"] == pytest.approx(0.55)
    before = s.assembly
    f.handle.value = "-1"
    assert s.assembly is before  # not applied
    assert f.error.visible and "out of range" in f.error.content
    assert f.handle.value == "0.55"  # the field shows what the model uses again
    f.handle.value = "abc"
    assert s.assembly is before
    assert f.error.visible and "must be a number" in f.error.content and "'abc'" in f.error.content
    assert f.handle.value == "0.55"
    f.handle.value = "0.5"
    assert not f.error.visible
    assert app.wait_idle(120)
    s.undo()
    s.undo()
    assert app.wait_idle(120)


def test_drop_onto_port_and_away(app):
    s = app.session
    jp = s.join_point("tail_r")
    assert app.drop("tail_r", jp + [0.0, 2.5, 0.0]) is None
    assert s.assembly.module("tail_r").attach is None
    assert app.wait_idle(120)
    port = s.aircraft().ports[("center", "boom_right")]
    assert app.drop("tail_r", np.asarray(port) + [0.02, 0.0, 0.0]) is None
    assert s.assembly.module("tail_r").attach == "center.boom_right"
    assert app.wait_idle(120)


def test_download_and_save_as(app, tmp_path, monkeypatch):
    app.panels.server.gui  # noqa: B018 (the panels are built)
    assert app.download("toml") is None
    name, data = app.last_download
    assert name.endswith(".toml") and data.startswith(b"format = 1")
    # the default aircraft is a bundled example: its workspace is the user data dir
    assert app.workspace.root.name == "stripsynth" and not app.workspace.contains(app.session.path)
    monkeypatch.setattr(app, "workspace", type(app.workspace)(tmp_path))
    app.panels.save_path.value = "saved"
    assert app.file_action("Save as") is None
    assert (tmp_path / "saved.toml").is_file() and app.session.path == tmp_path / "saved.toml"


def test_recovery_is_offered_and_restored(tmp_path):
    store = RecoveryStore(tmp_path / "rec")
    src = tmp_path / "plane.toml"
    src.write_bytes(DEFAULT_AIRCRAFT.read_bytes())
    text = src.read_text().replace('name = "', 'name = "recovered ', 1)
    store.write(text, src)
    a = create_app(src, recovery=store)
    try:
        assert a._pending_recovery is not None
        a.resolve_recovery(True)
        assert a.session.assembly.name.startswith("recovered") and a.session.dirty
        assert a.wait_idle(120)
    finally:
        a.stop()


def test_stop_joins_threads(tmp_path):
    before = set(threading.enumerate())
    a = create_app(recovery=RecoveryStore(tmp_path))
    assert a.wait_idle(120)
    a.stop()
    left = [t for t in threading.enumerate() if t not in before and t.is_alive()]
    assert not [t for t in left if "stripsynth" in t.name or "viser" in t.name.lower()], left


def test_verify_with_avl_adds_like_for_like_column(app):
    """The "Verify with AVL" button runs OptVL off the event loop; the Derivatives table then
    shows our inviscid value beside AVL's, and the diff compares those two."""
    assert app.wait_idle(120)
    app.panels.avl_button.value = True  # the click callback, synchronously
    t = next(t for t in threading.enumerate() if t.name == "stripsynth-avl")
    t.join(180)
    assert app.wait_idle(60)
    md = app.panels.deriv.content
    assert "| inviscid | AVL | diff |" in md
    row = next(ln for ln in md.splitlines() if ln.startswith("| Clp |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    ours, avl, diff = float(cells[3]), float(cells[4]), cells[5]
    assert ours < 0 and avl < 0  # roll damping, both models
    assert diff.endswith("%") and abs(float(diff.split()[0])) < 5.0  # docs/validation.md: < 1 %
