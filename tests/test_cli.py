"""The ``stripsynth`` command: exit codes, one-line errors, the JSON contract, exports."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from aero.result import DERIVATIVE_KEYS
from app.cli import main

ROOT = Path(__file__).resolve().parent.parent
AIRCRAFT = ROOT / "assets" / "aircraft"
BAD = ROOT / "tests" / "data" / "bad"


def run(capsys, *argv) -> tuple[int, str, str]:
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_validate_reference_aircraft(capsys):
    rc, out, err = run(capsys, "validate", *sorted(AIRCRAFT.glob("*.toml")))
    assert rc == 0, err
    assert out.count("ok: ") == len(list(AIRCRAFT.glob("*.toml")))


@pytest.mark.parametrize("bad", sorted(BAD.glob("*.toml"))[:8], ids=lambda p: p.stem)
def test_bad_file_is_one_line_exit_2(capsys, bad):
    before = bad.read_bytes()
    rc, out, err = run(capsys, "validate", bad)
    assert rc == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and str(bad) in lines[0]
    assert "Traceback" not in err
    assert bad.read_bytes() == before  # loading never modifies the file


def test_missing_file_exit_2(capsys, tmp_path):
    rc, _, err = run(capsys, "analyze", tmp_path / "nope.toml")
    assert rc == 2 and "nope.toml" in err and "Traceback" not in err


def test_modules_lists_catalog(capsys):
    rc, out, _ = run(capsys, "modules")
    assert rc == 0
    for t in ("wing_segment", "tail", "vtail", "pod"):
        assert f"{t}:" in out
    assert "span [m] = 0.5" in out


@pytest.fixture(scope="module")
def doc_3seg():
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["analyze", str(AIRCRAFT / "3seg_twin.toml"), "--json"]) == 0
    return json.loads(buf.getvalue())


def test_analyze_json_contract(doc_3seg):
    d = doc_3seg
    assert set(d["reference"]) >= {"S", "b", "c"}
    assert (
        set(d["mass"]) >= {"mass", "cg", "Ixx", "Iyy", "Izz", "Ixz"} and len(d["mass"]["cg"]) == 3
    )
    assert set(d["flight"]) >= {"airspeed", "density"}
    for a in d["airfoils"].values():
        assert set(a) >= {"cl0", "cl_alpha", "cm0", "source"}
    assert set(d["trim"]) >= {"alpha_deg", "CL", "elevator_deg"}
    assert set(d["derivatives"]) >= set(DERIVATIVE_KEYS)
    assert isinstance(d["static_margin"], float) and d["model"] == "coupled"
    for m in d["modes"]:
        assert set(m) >= {"name", "real", "imag", "wn", "zeta"}
    for axis in ("roll", "pitch", "yaw"):
        g = d["gains"][axis]
        assert set(g) >= {"wn", "zeta", "P", "I", "FF", "kp_rad", "ki_rad", "ff_rad"}
        assert min(g["P"], g["I"], g["FF"]) >= 0  # autopilot torque convention
        assert set(d["step"][axis]) >= {
            "rise_time",
            "overshoot",
            "settling_time",
            "peak_deflection_deg",
            "model",
        }
        assert set(d["margins"][axis]) >= {"gain_margin_db", "phase_margin_deg"}
    # the trim it reports is level flight: L = W
    w = d["mass"]["mass"] * 9.80665
    q = 0.5 * d["flight"]["density"] * d["flight"]["airspeed"] ** 2
    assert d["trim"]["CL"] * q * d["reference"]["S"] == pytest.approx(w, rel=0.02)


def test_analyze_classic_model(capsys):
    rc, out, _ = run(capsys, "analyze", AIRCRAFT / "3seg_twin.toml", "--json", "--model", "classic")
    assert rc == 0 and json.loads(out)["model"] == "classic"


def test_export_params_round_trip(capsys, tmp_path, doc_3seg):
    from synth.export import read_ardupilot, read_px4

    px4, parm = tmp_path / "g.params", tmp_path / "g.parm"
    rc, _, err = run(
        capsys, "export", AIRCRAFT / "3seg_twin.toml", "--px4", px4, "--ardupilot", parm
    )
    assert rc == 0, err
    p, a = read_px4(px4), read_ardupilot(parm)
    g = doc_3seg["gains"]
    for axis, pre in (("roll", "RR"), ("pitch", "PR"), ("yaw", "YR")):
        for k in ("P", "I", "FF"):
            assert p[f"FW_{pre}_{k}"] == pytest.approx(g[axis][k], rel=1e-5, abs=1e-9)
    assert p["FW_AIRSPD_TRIM"] == pytest.approx(doc_3seg["flight"]["airspeed"])
    assert a["RLL_RATE_P"] == pytest.approx(p["FW_RR_P"] * 45 / 57.29578, rel=1e-4, abs=1e-9)
    assert a["SCALING_SPEED"] == pytest.approx(doc_3seg["flight"]["airspeed"])


def test_export_nothing_requested_is_exit_2(capsys):
    rc, _, err = run(capsys, "export", AIRCRAFT / "3seg_twin.toml")
    assert rc == 2 and "nothing to export" in err


def test_export_meshes(capsys, tmp_path):
    import trimesh

    stl = tmp_path / "a.stl"
    rc, _, err = run(capsys, "export", AIRCRAFT / "3seg_twin.toml", "--stl", stl)
    assert rc == 0, err
    m = trimesh.load(stl)
    assert m.bounds[1][1] - m.bounds[0][1] == pytest.approx(1.5, abs=0.01)  # the span
