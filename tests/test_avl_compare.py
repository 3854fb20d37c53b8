"""Live AVL (OptVL) runs of the reference aircraft: loading, signs, tolerances, JSON block.

One OptVL subprocess per aircraft (cached for the module), validation lattice (4 + 8 chordwise,
Richardson for the control derivatives): ~2-8 s per aircraft on 2 cores.
"""

from __future__ import annotations

import math
from functools import cache
from pathlib import Path

import pytest
from conftest import optional_missing  # noqa: E402

from aero.avl_run import AvlRunError, solve_files
from aero.result import DERIVATIVE_KEYS
from app.compare import compare_assembly
from geometry.assembly import load_assembly

# skipped only outside CI: with CI=true a missing optvl fails (tests/test_optional.py)
pytestmark = pytest.mark.skipif(optional_missing("optvl"), reason="optvl not installed")

ROOT = Path(__file__).resolve().parent.parent
REFERENCE = ("3seg_twin", "5seg_twin", "5seg_vtail")

#: Expected signs (AVL's conventions = ours) of the key derivatives.
SIGNS = {
    "CL_alpha": 1,
    "Cm_alpha": -1,
    "Cl_p": -1,
    "Cm_q": -1,
    "Cn_r": -1,
    "Cn_beta": 1,
    "Cl_delta_a": -1,
    "Cm_delta_e": -1,
    "Cn_delta_r": 1,
    "CY_beta": -1,
    "Cl_beta": -1,
    "CL_q": 1,
    "CL_delta_e": 1,
    "CY_delta_r": -1,
}

#: |ours - AVL| / |AVL| in % for `coupled`: about 1.5-2x what docs/validation.md shows for these
#: runs, never beyond the 10 % target.
TOL_PCT = {
    "3seg_twin": {
        "CL_alpha": 2,
        "Cm_alpha": 6,
        "Cl_p": 2,
        "Cm_q": 2,
        "Cn_r": 5,
        "Cn_beta": 6,
        "Cl_delta_a": 2,
        "Cm_delta_e": 5,
        "Cn_delta_r": 6,
    },
    "5seg_twin": {
        "CL_alpha": 2,
        "Cm_alpha": 7,
        "Cl_p": 2,
        "Cm_q": 2,
        "Cn_r": 6,
        "Cn_beta": 7,
        "Cl_delta_a": 4,
        "Cm_delta_e": 5,
        "Cn_delta_r": 6,
    },
    "5seg_vtail": {
        "CL_alpha": 2,
        "Cm_alpha": 3,
        "Cl_p": 2,
        "Cm_q": 2,
        "Cn_r": 3,
        "Cn_beta": 2,
        "Cl_delta_a": 4,
        "Cm_delta_e": 6,
        "Cn_delta_r": 5,
    },
}
#: Gains designed from ours vs from AVL's derivatives (same synthesis): the 10 % target.
GAIN_TOL_PCT = {"roll": 10.0, "pitch": 10.0, "yaw": 10.0}


@cache
def _run(name: str):
    asm = load_assembly(ROOT / "assets" / "aircraft" / f"{name}.toml")
    return compare_assembly(asm, model="coupled")


@pytest.mark.parametrize("name", REFERENCE)
def test_avl_loads_reference(name):
    cmp, aero, avl = _run(name)
    case = avl.raw["cases"][-1]
    ref = case["reference"]
    assert ref["Sref"] == pytest.approx(aero.reference.S, rel=1e-6)
    assert ref["Bref"] == pytest.approx(aero.reference.b, rel=1e-6)
    assert ref["Cref"] == pytest.approx(aero.reference.c, rel=1e-6)
    assert set(avl.controls) == set(aero.aircraft.control_inputs)
    assert len(avl.surfaces) == avl.raw["sizes"]["surfaces"]
    assert avl.mesh["strips"] == avl.raw["sizes"]["strips"]
    assert "error" not in avl.log.lower()
    assert avl.trim.CL == pytest.approx(avl.CL_target, rel=1e-4)


@pytest.mark.parametrize("name", REFERENCE)
def test_signs_and_tolerances(name):
    cmp, aero, avl = _run(name)
    assert set(avl.derivatives) == set(DERIVATIVE_KEYS)
    for key, sign in SIGNS.items():
        assert math.copysign(1, avl.derivatives[key]) == sign, f"AVL {key}"
        assert math.copysign(1, aero.derivatives[key]) == sign, f"ours {key}"
    for key, tol in TOL_PCT[name].items():
        r = cmp.get(key)
        assert abs(r.diff_pct) <= tol, f"{key}: {r.ours:.4g} vs AVL {r.avl:.4g} ({r.text()})"
    assert math.copysign(1, aero.static_margin) == math.copysign(1, avl.static_margin)
    assert abs(cmp.static_margin.diff_abs) < 0.02  # 2 % MAC


@pytest.mark.parametrize("name", REFERENCE)
def test_gains_both_ways(name):
    """Gains designed from AVL's derivatives, flown on our model, meet every nominal and robust
    target there (the robust box is +-25 %, AVL and ours differ by < 10 %).  The gains
    themselves are compared in docs/validation.md: the law's optimum is flat, so near-equal
    models may land some % apart (pitch and roll I within 10 %: the integrator carries the
    tracking and is well determined)."""
    cmp, _, _ = _run(name)
    assert {"roll", "pitch", "yaw"} <= set(cmp.gains), cmp.notes
    for axis in ("roll", "pitch", "yaw"):
        assert cmp.cross[axis]["targets_met"], (axis, cmp.cross[axis]["notes"])
    for axis in ("roll", "pitch"):
        i = {r.key: r for r in cmp.gains[axis]}["I"]
        assert abs(i.diff_pct) <= GAIN_TOL_PCT[axis], f"{axis} I: {i.text()}"


def test_json_block_and_markdown():
    cmp, aero, avl = _run("5seg_vtail")
    j = cmp.to_json()
    assert set(j["avl"]["derivatives"]) == set(aero.derivatives) & set(DERIVATIVE_KEYS)
    assert {"roll", "pitch"} <= set(j["avl"]["gains"])
    assert set(j["avl"]["step"]) == set(j["avl"]["gains"])
    assert j["avl"]["richardson"] is True
    assert j["static_margin_pct_mac"]["ours"] == pytest.approx(100 * aero.static_margin)
    assert j["avl"]["static_margin_pct_mac"] == pytest.approx(100 * avl.static_margin)
    md = cmp.to_markdown()
    assert "Cm_delta_e" in md and "**sign**" not in md
    # beside the numbers: which run they come from, and the static margin in % MAC
    assert "| trim (inviscid, like for like) | ours (inviscid) | AVL | difference |" in md
    sm = next(ln for ln in md.splitlines() if ln.startswith("| static margin [% MAC] |"))
    assert f"{100 * aero.static_margin:.4g}" in sm
    # Richardson: the extrapolated control derivatives are larger than the plain 4-chordwise
    for k in ("Cl_delta_a", "Cm_delta_e", "Cn_delta_r"):
        assert abs(avl.derivatives[k]) > abs(avl.derivatives_n[k])


def test_missing_airfoil_file_raises(tmp_path):
    from aero.avl_export import avl_model, write_model
    from geometry.layout import build_aircraft

    ac = build_aircraft(load_assembly(ROOT / "assets" / "aircraft" / "3seg_twin.toml"))
    write_model(avl_model(ac, nchord=2, nspan_density=10, density_by_kind={}), tmp_path / "a.avl")
    (tmp_path / "n63010a.dat").unlink()
    with pytest.raises(AvlRunError, match="(?i)error"):
        solve_files(tmp_path, ["a.avl"], airspeed=15.0, density=1.225, CL=0.3)
