"""First-user fixes checked without a browser: mirrored adds, refused values, CLI
streams, trim messages, units and input echoes in JSON, the even-segment example, pole labels.
The browser side (framing, labels, status window, field restore) is in tests/test_browser.py."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from app.session import Session
from geometry.assembly import load_assembly
from geometry.errors import AssemblyError

ROOT = Path(__file__).resolve().parent.parent
AIRCRAFT = ROOT / "assets" / "aircraft"
FLYING_WING = ROOT / "tests" / "data" / "untrimmable" / "flying_wing.toml"


def run(capsys, *argv) -> tuple[int, str, str]:
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


# --------------------------------------------------------------------------- 1: mirrored add


def test_add_with_mirroring_adds_the_pair_symmetric():
    s = Session(AIRCRAFT / "3seg_twin.toml", recovery=False, start=False)
    n = len(s.assembly.ids)
    first = s.add_module("wing_segment")
    a, b = s.last_added
    assert first == a and len(s.assembly.ids) == n + 2
    assert s.partner(a) == b
    ma, mb = s.assembly.module(a), s.assembly.module(b)
    assert {ma.attach, mb.attach} == {"left1.left", "right1.right"}
    assert s.asymmetry() == pytest.approx(0.0, abs=1e-12)
    assert s.aircraft().reference.b == pytest.approx(2.5)
    s.undo()  # one undo step for the pair
    assert len(s.assembly.ids) == n


def test_add_tail_on_a_side_boom_adds_the_mirrored_tail():
    s = Session(AIRCRAFT / "5seg_twin.toml", recovery=False, start=False)
    s.delete("tail_l")
    s.delete("tail_r")
    s.add_module("tail", near="right1")  # a boom port of an outer segment
    a, b = s.last_added
    host, port = s.assembly.module(a).attach.split(".")
    assert host == "right1" and s.assembly.module(b).attach.split(".")[0] == "left1"
    assert s.partner(a) == b and s.asymmetry() == pytest.approx(0.0, abs=1e-12)
    s.add_module("tail", near="center")  # the centre boom: on the plane, no partner
    assert len(s.last_added) == 1
    assert s.assembly.module(s.last_added[0]).attach == "center.boom_center"


def test_add_without_mirroring_adds_one_and_reports_asymmetry():
    s = Session(AIRCRAFT / "3seg_twin.toml", recovery=False, start=False, mirror_edits=False)
    s.add_module("wing_segment")
    assert len(s.last_added) == 1
    assert abs(s.asymmetry()) > 0.05  # the issue saw CG y = -0.09 m


def test_add_on_the_centreline_has_no_partner():
    s = Session(AIRCRAFT / "3seg_twin.toml", recovery=False, start=False)
    s.delete("pod")
    s.add_module("pod")
    assert s.last_added == ("pod1",) or len(s.last_added) == 1
    assert s.assembly.module(s.last_added[0]).attach == "center.nose"


# --------------------------------------------------------------------------- 5: refused values


def test_text_that_is_not_a_number_is_refused_with_a_message():
    s = Session(AIRCRAFT / "3seg_twin.toml", recovery=False, start=False)
    before = s.assembly
    with pytest.raises(AssemblyError, match=r"span.*must be a number.*got 'abc'"):
        s.set_field("right1", "span", "abc")
    with pytest.raises(AssemblyError, match="out of range"):
        s.set_field("right1", "span", "-0.3")
    assert s.assembly is before


# --------------------------------------------------------------------------- 9, 10: CLI errors


def test_analyze_error_goes_to_stderr_once(capsys):
    rc, out, err = run(capsys, "analyze", FLYING_WING)
    assert rc == 2
    assert "error" not in out and "untrimmable" not in out
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: untrimmable")


def test_analyze_json_error_is_in_the_document_only(capsys):
    rc, out, err = run(capsys, "analyze", FLYING_WING, "--json")
    assert rc == 2 and err == ""
    doc = json.loads(out)
    assert len(doc["errors"]) == 1 and "untrimmable" in doc["errors"][0]


def test_untrimmable_flying_wing_names_elevons_and_remedies(capsys):
    _, _, err = run(capsys, "analyze", FLYING_WING)
    assert "deg of elevon," in err and "elevator" not in err
    assert "trailing edges up" in err
    for remedy in ("reflexed airfoil", "CG further aft", "a tail"):
        assert remedy in err


def test_untrimmable_tailed_aircraft_names_its_control():
    from aero.analysis import analyze
    from aero.errors import AeroError
    from geometry.mass import MassProperties

    asm = load_assembly(AIRCRAFT / "3seg_twin.toml")
    m = analyze(asm).mass
    nose_heavy = MassProperties(3 * m.mass, m.cg + np.array([0.12, 0.0, 0.0]), m.inertia)
    with pytest.raises(AeroError) as e:
        analyze(asm, mass=nose_heavy)
    msg = str(e.value)
    assert "deg of elevator," in msg and "trailing edges up" in msg
    assert "CG further aft" in msg and "reflexed" not in msg


# --------------------------------------------------------------------------- 11: units, echoes


@pytest.fixture(scope="module")
def doc(tmp_path_factory):
    src = (AIRCRAFT / "3seg_twin.toml").read_text()
    p = tmp_path_factory.mktemp("steps") / "steps.toml"
    p.write_text(src.replace("[flight]", "[design.roll]\nstep_deg_s = 47.3\n\n[flight]", 1))
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["analyze", str(p), "--json"]) == 0
    return json.loads(buf.getvalue())


def test_json_inputs_come_back_as_given(doc):
    g = doc["gains"]
    assert g["roll"]["step_deg_s"] == 47.3  # exactly: no deg -> rad -> deg noise
    assert g["pitch"]["step_deg_s"] == 30.0 and g["yaw"]["step_deg_s"] == 20.0
    assert doc["flight"]["airspeed"] == 15.0


def test_static_margin_has_a_key_with_its_unit(doc):
    assert doc["static_margin_pct_mac"] == pytest.approx(100 * doc["static_margin"], rel=1e-9)
    assert 5.0 < doc["static_margin_pct_mac"] < 50.0


def test_json_numbers_rounds_floats_only():
    from app.pipeline import json_numbers

    out = json_numbers(
        {
            "a": [29.999999999999996, 1e-300, 3],
            "b": np.float64(0.1 + 0.2),
            "c": float("inf"),
            "d": "x",
            "e": True,
        }
    )
    assert out == {"a": [30.0, 1e-300, 3], "b": 0.3, "c": float("inf"), "d": "x", "e": True}
    assert json_numbers(1.2345678901234567) == 1.23456789012


def test_static_margin_in_percent_mac_in_every_text():
    from app import summary
    from app.pipeline import run_pipeline

    pipe = run_pipeline(load_assembly(AIRCRAFT / "3seg_twin.toml"))
    sm = 100 * pipe.aero.static_margin
    for text in (summary.summary_text(pipe), summary.aircraft_text(pipe.aero, markdown=True)):
        row = next(ln for ln in text.splitlines() if "static margin" in ln)
        assert f"{sm:.1f}" in row and "% MAC" in row


# --------------------------------------------------------------------------- 12: even wing


def test_even_segment_example_is_symmetric_and_centred(capsys):
    from geometry.layout import build_aircraft
    from geometry.mass import mass_properties

    p = AIRCRAFT / "4seg_joiner.toml"
    rc, out, err = run(capsys, "validate", p)
    assert rc == 0, err
    asm = load_assembly(p)
    ac = build_aircraft(asm)
    wing = [q for q in ac.panels if q.kind == "wing"]
    assert sum(1 for m in asm.modules if m.type == "wing_segment" and m.id != "joiner") == 4
    ys = sorted(y for q in wing for y in (q.le_start[1], q.le_end[1]))
    assert ys[0] == pytest.approx(-ys[-1]) and ac.reference.b == pytest.approx(2.1)
    assert mass_properties(ac).cg[1] == pytest.approx(0.0, abs=1e-12)
    pod = next(b for b in ac.bodies if b.kind == "pod")
    assert pod.start[1] == pytest.approx(0.0) and pod.end[1] == pytest.approx(0.0)
    rc, out, err = run(capsys, "analyze", p)
    assert rc == 0 and err == ""


def test_format_doc_shows_the_even_wing():
    text = (ROOT / "docs" / "format.md").read_text()
    assert "## A wing with an even number of segments" in text
    assert "assets/aircraft/4seg_joiner.toml" in text


# --------------------------------------------------------------------------- 14: pole labels


def test_pole_labels_name_loop_and_mode():
    from app.pipeline import run_pipeline
    from synth.figures import pole_figure, pole_labels

    pipe = run_pipeline(load_assembly(AIRCRAFT / "3seg_twin.toml"))
    roll = pipe.synth.axes["roll"]
    labels = pole_labels(roll, pipe.aero.modes)
    dr = next(m for m in pipe.aero.modes if m.name == "dutch roll").eigenvalue
    # the roll loop leaves the Dutch roll nearly where it was: that pole is named as such
    p, what = min(labels, key=lambda pw: abs(pw[0] - dr))
    assert what == "dutch roll" and abs(p - dr) < 0.2 * abs(dr)
    assert any(w == "rate loop" for _p, w in labels)
    assert all(p.imag >= 0 for p, _w in labels)
    texts = [t.get_text() for t in pole_figure(pipe.synth, pipe.aero.modes).axes[0].texts]
    assert "roll: dutch roll" in texts and "roll: rate loop" in texts
