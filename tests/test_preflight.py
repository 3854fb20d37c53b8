"""Fail fast and scale: cheap checks before any aerodynamics, and a resolution that follows the
geometry (a 400-segment chain once ran 4 minutes before answering "no pitch control")."""

from __future__ import annotations

import time

import numpy as np
import pytest
from conftest import AIRCRAFT_DIR

from aero.analysis import analyze
from aero.errors import AeroError
from aero.preflight import MAX_MASS_KG, MAX_SPAN_M, MAX_STRIPS
from app.pipeline import run_pipeline
from geometry.assembly import load_assembly, parse_assembly, set_field, set_flight
from geometry.layout import build_aircraft
from geometry.strips import (
    DEFAULT_DENSITY,
    FULL_DENSITY_ASPECT_RATIO,
    MIN_STRIPS_PER_CHORD,
    strip_counts,
)

VALIDATION_DIR = AIRCRAFT_DIR.parent.parent / "tests" / "data" / "validation"


def chain(n: int, tail: bool = False) -> str:
    """An assembly file of ``n`` default wing segments in one straight chain (0.5 m each),
    optionally with a conventional tail on the root."""
    lines = [
        "format = 1",
        'name = "chain"',
        "[flight]",
        "airspeed = 15.0",
        "[[module]]",
        'id = "center"',
        'type = "wing_segment"',
    ]
    for side, count in (("left", (n - 1) // 2), ("right", n - 1 - (n - 1) // 2)):
        prev = "center"
        for k in range(1, count + 1):
            mid = f"{side}{k}"
            lines += [
                "[[module]]",
                f'id = "{mid}"',
                'type = "wing_segment"',
                f'attach = "{prev}.{side}"',
            ]
            prev = mid
    if tail:
        lines += ["[[module]]", 'id = "tail"', 'type = "tail"', 'attach = "center.boom_center"']
    return "\n".join(lines) + "\n"


def test_400_segment_chain_answers_at_once():
    run_pipeline(load_assembly(AIRCRAFT_DIR / "3seg_twin.toml"))  # imports done
    text = chain(400)
    t0 = time.perf_counter()
    asm = parse_assembly(text, "chain.toml")  # validates: 200 m of wing
    res = run_pipeline(asm)
    seconds = time.perf_counter() - t0
    assert len(asm.modules) == 400 and res.aero is None
    assert res.errors == ("no pitch control: no elevator, elevon or ruddervator on the aircraft",)
    assert seconds < 1.0  # refused before 19,200 strips are built and factored (minutes)
    with_tail = run_pipeline(parse_assembly(chain(400, tail=True), "chain.toml"))
    assert len(with_tail.errors) == 1 and "span 200.0 m is beyond" in with_tail.errors[0]


def test_implausible_mass_and_strip_count_fail_before_aero():
    asm = load_assembly(AIRCRAFT_DIR / "3seg_twin.toml")
    heavy = asm
    for m in ("center", "left1", "right1"):
        heavy = set_field(heavy, m, "mass", 19.0)
    with pytest.raises(AeroError, match=f"outside this kit's range \\(0..{MAX_MASS_KG:g} kg\\)"):
        analyze(heavy)
    ac = build_aircraft(asm)
    dense = 1.05 * MAX_STRIPS / strip_counts(ac).sum() * DEFAULT_DENSITY
    t0 = time.perf_counter()
    with pytest.raises(AeroError, match=f"exceed the analysis limit of {MAX_STRIPS}"):
        analyze(asm, density=dense)
    assert time.perf_counter() - t0 < 0.5  # refused from the counts, no strips built
    assert MAX_SPAN_M >= 4.5  # the validation set's largest span (9seg_twin) stays analysable


def test_no_roll_control_is_a_warning_not_a_failure():
    asm = load_assembly(AIRCRAFT_DIR / "3seg_twin.toml")
    for m in ("left1", "right1"):
        asm = set_field(asm, m, "control", None)
    res = analyze(asm)
    assert any(w.startswith("no roll control") for w in res.warnings)
    assert "Cl_delta_a" not in res.derivatives and res.derivatives["Cm_delta_e"] < 0


def test_slender_surfaces_get_the_strips_of_aspect_ratio_20():
    """Density per metre up to AR 20 (every reference and validation aircraft: unchanged);
    beyond it the strip count of a surface stops growing with its span."""
    ac9 = build_aircraft(load_assembly(VALIDATION_DIR / "9seg_twin.toml"))
    wing9 = sum(n for p, n in zip(ac9.panels, strip_counts(ac9), strict=True) if p.kind == "wing")
    assert wing9 == 9 * int(np.ceil(DEFAULT_DENSITY * 0.5))  # AR 18: 48 per 0.5 m segment
    counts = {}
    for n in (41, 81, 161):  # AR 82, 162, 322 at 0.25 m chord
        ac = build_aircraft(parse_assembly(chain(n, tail=True)))
        wing = [c for p, c in zip(ac.panels, strip_counts(ac), strict=True) if p.kind == "wing"]
        counts[n] = (sum(wing), min(wing))
    full = DEFAULT_DENSITY * FULL_DENSITY_ASPECT_RATIO * 0.25  # strips of an AR-20 wing, c 0.25
    assert full <= counts[41][0] <= full + 41  # one rounded-up strip per panel at most
    # 161 x 0.5 m: at AR 322 the floor of MIN_STRIPS_PER_CHORD (8/m at 0.25 m) holds, 4/panel
    assert counts[161] == (161 * 4, 4) and MIN_STRIPS_PER_CHORD / 0.25 * 0.5 == 4


def test_slender_resolution_keeps_the_derivatives(monkeypatch):
    """The rule's premise at the validation set's most slender wing (9seg_twin, AR 18): given
    half its strips (as an AR-36 wing would be), every key derivative stays within 1 % of the
    full density (half the 2 % resolution budget)."""
    import geometry.strips as gs
    from app.compare import KEY_DERIVATIVES

    asm = load_assembly(VALIDATION_DIR / "9seg_twin.toml")
    full = analyze(asm, inviscid=True)
    monkeypatch.setattr(gs, "FULL_DENSITY_ASPECT_RATIO", 9.0)
    half = analyze(asm, inviscid=True, density=DEFAULT_DENSITY + 1e-9)  # new strips
    wing = [s.strips.panel == 0 for s in (full, half)]
    assert 2 * wing[1].sum() == wing[0].sum()
    for k in KEY_DERIVATIVES:
        if k in full.derivatives:
            assert half.derivatives[k] == pytest.approx(full.derivatives[k], rel=0.01), k


# --------------------------------------------------------------- symmetry and plausibility
REFERENCE_AND_VALIDATION = sorted(AIRCRAFT_DIR.glob("*.toml")) + sorted(
    VALIDATION_DIR.glob("*.toml")
)


def test_every_reference_and_validation_aircraft_is_symmetric_and_plausible():
    from aero.preflight import plausibility_warnings, symmetry_warning
    from geometry.mass import mass_properties

    for path in REFERENCE_AND_VALIDATION:
        ac = build_aircraft(load_assembly(path))
        assert symmetry_warning(ac) is None, path.name
        assert plausibility_warnings(ac, mass_properties(ac).mass) == [], path.name


def test_asymmetric_aircraft_is_warned_naming_modules_and_still_analysed():
    from synth.safety import assess

    asm = load_assembly(AIRCRAFT_DIR.parent.parent / "tests/data/unsafe/asymmetric.toml")
    res = analyze(asm)  # analysable: the export gate refuses it afterwards
    sym = [w for w in res.warnings if w.startswith("asymmetric:")]
    assert len(sym) == 1 and "left2" in sym[0] and "right1" not in sym[0]
    assert "Cl_p" in res.derivatives
    assert any(r.startswith("asymmetric") for r in assess(res, None).reasons)


def test_one_sided_edits_name_both_sides():
    from aero.preflight import asymmetric_modules

    asm = load_assembly(AIRCRAFT_DIR / "5seg_vtail.toml")
    assert asymmetric_modules(build_aircraft(asm)) == []
    for field, value in (("span", 0.6), ("mass", 0.2), ("incidence", 1.0)):
        edited = set_field(asm, "right2", field, value)
        assert asymmetric_modules(build_aircraft(edited)) == ["left2", "right2"], field
    both = set_field(set_field(asm, "right2", "span", 0.6), "left2", "span", 0.6)
    assert asymmetric_modules(build_aircraft(both)) == []  # a mirrored edit stays symmetric
    aileron = set_field(asm, "right2", "control.max_deflection", 15.0)
    assert "right2" in asymmetric_modules(build_aircraft(aileron))
    # within the tolerance (0.5 mm of span) counts as symmetric
    assert asymmetric_modules(build_aircraft(set_field(asm, "right2", "span", 0.5005))) == []


def test_wing_loading_and_mass_per_span_outside_the_kit_are_warned():
    from aero.preflight import (
        MAX_MASS_PER_SPAN,
        MAX_WING_LOADING,
        MIN_WING_LOADING,
        plausibility_warnings,
    )

    ac = build_aircraft(load_assembly(AIRCRAFT_DIR / "3seg_twin.toml"))  # S 0.375, b 1.5
    assert plausibility_warnings(ac, 1.5) == []
    heavy = plausibility_warnings(ac, 1.01 * MAX_WING_LOADING * ac.reference.S)
    assert len(heavy) == 1 and "wing loading" in heavy[0] and "above" in heavy[0]
    both = plausibility_warnings(ac, 1.01 * MAX_MASS_PER_SPAN * ac.reference.b)
    assert [w.split(":")[1].split()[0:2] for w in both] == [["wing", "loading"], ["mass", "per"]]
    light = plausibility_warnings(ac, 0.9 * MIN_WING_LOADING * ac.reference.S)
    assert len(light) == 1 and "below" in light[0] and "missing" in light[0]
    # warned, not refused: an aircraft this heavy is still analysed
    asm = load_assembly(AIRCRAFT_DIR / "3seg_twin.toml")
    heavy_asm = set_flight(set_field(asm, "pod", "mass", 6.0), "airspeed", 35.0)
    res = analyze(heavy_asm)  # 6.7 kg on 0.375 m^2: 18 kg/m^2, trimmed at 35 m/s
    assert any(w.startswith("implausible for this kit: wing loading") for w in res.warnings)
