"""AVL export: text structure (own parser), axes, controls, limits, files, missing OptVL."""

from __future__ import annotations

import builtins
from pathlib import Path

import numpy as np
import pytest

from aero.avl_export import AvlExportError, avl_model, avl_text, mass_text, write_avl
from aero.avl_run import INSTALL_HINT, AvlRunError, _check_log, run_avl
from geometry.assembly import load_assembly
from geometry.layout import build_aircraft
from geometry.mass import mass_properties

ROOT = Path(__file__).resolve().parent.parent
REFERENCE = ("3seg_twin", "5seg_twin", "5seg_vtail")


def _load(name: str):
    asm = load_assembly(ROOT / "assets" / "aircraft" / f"{name}.toml")
    ac = build_aircraft(asm)
    return asm, ac, mass_properties(ac)


def parse_avl(text: str) -> dict:
    """A small parser of the subset of AVL syntax we write (comments start with '#')."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    head = {
        "title": lines[0],
        "mach": float(lines[1]),
        "sym": lines[2].split(),
        "SCB": [float(v) for v in lines[3].split()],
        "ref": [float(v) for v in lines[4].split()],
        "cdp": float(lines[5]),
    }
    surfaces, i = [], 6
    while i < len(lines):
        kw = lines[i].upper()
        if kw == "SURFACE":
            nc, cs = lines[i + 2].split()
            surfaces.append({"name": lines[i + 1], "nchord": int(nc), "sections": []})
            i += 3
        elif kw == "COMPONENT":
            surfaces[-1]["component"] = int(lines[i + 1])
            i += 2
        elif kw == "SECTION":
            v = lines[i + 1].split()
            sec = {
                "xyz": [float(x) for x in v[:3]],
                "chord": float(v[3]),
                "ainc": float(v[4]),
                "nspan": int(v[5]),
                "sspace": float(v[6]),
                "controls": [],
                "afile": None,
                "claf": None,
            }
            surfaces[-1]["sections"].append(sec)
            i += 2
        elif kw == "AFILE":
            surfaces[-1]["sections"][-1]["afile"] = lines[i + 1]
            i += 2
        elif kw == "CLAF":
            surfaces[-1]["sections"][-1]["claf"] = float(lines[i + 1])
            i += 2
        elif kw == "CONTROL":
            v = lines[i + 1].split()
            surfaces[-1]["sections"][-1]["controls"].append(
                (v[0], float(v[1]), float(v[2]), [float(x) for x in v[3:6]], float(v[6]))
            )
            i += 2
        else:
            raise AssertionError(f"unexpected line {lines[i]!r}")
    return {"head": head, "surfaces": surfaces}


@pytest.mark.parametrize("name", REFERENCE)
def test_export_structure(name):
    asm, ac, mp = _load(name)
    model = avl_model(ac, mass=mp)
    doc = parse_avl(avl_text(ac, mass=mp))
    h = doc["head"]
    assert h["SCB"] == pytest.approx([ac.reference.S, ac.reference.c, ac.reference.b], rel=1e-5)
    # CG as reference point, AVL axes X aft, Z up
    assert h["ref"] == pytest.approx([-mp.cg[0], mp.cg[1], -mp.cg[2]], abs=1e-6)
    assert h["sym"] == ["0", "0", "0.0"]  # both sides explicit, no YDUPLICATE
    assert len(doc["surfaces"]) == len(model.surfaces)
    secs = [s for surf in doc["surfaces"] for s in surf["sections"]]
    # every panel end is a section (module joints, control ends), in AVL axes
    pts = np.array([s["xyz"] for s in secs])
    for p in ac.panels:
        for q in (p.le_start, p.le_end):
            r = np.array([-q[0], q[1], -q[2]])
            assert np.min(np.linalg.norm(pts - r, axis=1)) < 1e-5
    # tails are aft (AVL X > 0) and above the wing (Z > 0)
    tails = [s for s in secs if s["xyz"][0] > 0.5]
    assert tails and all(s["xyz"][2] > 0 for s in tails)
    # a surface carries the same control lines on all of its sections (constant gain runs)
    for surf in doc["surfaces"]:
        ctrls = {tuple((c[0], c[1], c[2]) for c in s["controls"]) for s in surf["sections"]}
        assert len(ctrls) == 1, surf["name"]
        assert all(s["afile"] and "/" not in s["afile"] for s in surf["sections"])
    assert set(model.controls) == set(ac.control_inputs)
    assert model.n_vortices <= 5000 and model.n_strips <= 500


def _controls_by_side(doc):
    out = {}
    for surf in doc["surfaces"]:
        y = np.mean([s["xyz"][1] for s in surf["sections"]])
        for name, gain, xh, _hvec, _sgn in surf["sections"][0]["controls"]:
            out.setdefault(name, []).append((y, gain, xh))
    return out


def test_control_gains_and_hinges():
    _, ac, mp = _load("3seg_twin")
    c = _controls_by_side(parse_avl(avl_text(ac, mass=mp)))
    assert sorted(np.sign(y) * g for y, g, _ in c["aileron"]) == [1.0, 1.0]  # right +1, left -1
    assert all(xh == pytest.approx(0.75) for _, _, xh in c["aileron"])
    assert all(g == 1.0 and xh == pytest.approx(0.7) for _, g, xh in c["elevator"])
    assert all(g == 1.0 for _, g, _ in c["rudder"])
    _, ac, mp = _load("5seg_vtail")
    c = _controls_by_side(parse_avl(avl_text(ac, mass=mp)))
    # ruddervators: two CONTROL lines on one hinge; elevator symmetric, rudder antisymmetric
    assert all(g == 1.0 for _, g, _ in c["elevator"])
    assert sorted(np.sign(y) * g for y, g, _ in c["rudder"]) == [1.0, 1.0]
    assert {xh for _, _, xh in c["rudder"]} == {xh for _, _, xh in c["elevator"]}


def test_claf_and_lattice_options():
    from aero.airfoil import section_data

    _, ac, mp = _load("3seg_twin")
    sd = {n: section_data(n, inviscid=True)[0] for n in ("psu94097", "n63010a")}
    doc = parse_avl(avl_text(ac, mass=mp, section_data=sd, nchord=6, spacing="cosine"))
    for surf in doc["surfaces"]:
        assert surf["nchord"] == 6
        for s in surf["sections"]:
            name = s["afile"][:-4]
            assert s["claf"] == pytest.approx(sd[name].cl_alpha / (2 * np.pi), rel=1e-5)
    coarse = avl_model(ac, nspan_density=20, density_by_kind={})
    fine = avl_model(ac, nspan_density=80, density_by_kind={})
    assert fine.n_strips > 1.8 * coarse.n_strips
    with pytest.raises(AvlExportError, match="array limits"):
        avl_model(ac, nspan_density=2000).check_limits()
    with pytest.raises(ValueError):
        avl_model(ac, spacing="random")


def test_write_files(tmp_path):
    _, ac, mp = _load("5seg_vtail")
    paths = write_avl(ac, tmp_path / "out" / "plane.avl", mass=mp)
    assert paths[0].name == "plane.avl" and paths[-1].name == "plane.mass"
    assert {p.name for p in paths[1:-1]} == {"psu94097.dat", "n63010a.dat"}
    assert not list((tmp_path / "out").glob(".*.tmp"))  # atomic writes leave nothing behind
    dat = (tmp_path / "out" / "psu94097.dat").read_text().splitlines()
    assert len(dat) > 30 and len(dat[1].split()) == 2
    mass = mass_text(mp).splitlines()
    row = [float(v) for v in mass[-1].split()]
    assert row[0] == pytest.approx(mp.mass) and row[1] == pytest.approx(-mp.cg[0])
    assert row[4:7] == pytest.approx([mp.Ixx, mp.Iyy, mp.Izz])


def test_missing_optvl_message(monkeypatch):
    real_import = builtins.__import__

    def fake(name, *a, **k):
        if name == "optvl" or name.startswith("optvl."):
            raise ImportError("No module named 'optvl'")
        return real_import(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", fake)
    _, ac, mp = _load("3seg_twin")
    with pytest.raises(AvlRunError, match=r"pip install stripsynth\[avl\]") as e:
        run_avl(ac, airspeed=15.0, density=1.225, mass=mp)
    assert INSTALL_HINT in str(e.value)


def test_log_errors_raise():
    _check_log(" Building surface: wing\n  Reading file: psu94097.dat ...\n")
    with pytest.raises(AvlRunError, match="OPEN error"):
        _check_log(" File OPEN error:  psu94097.dat\n")
