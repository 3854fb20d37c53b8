"""Synthesis on the three reference aircraft (aero.analysis.analyze): every axis designed,
positive gains, rate loops stable on the full model with margins reported, export round trip."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import pytest

from synth import export as X
from synth.design import synthesize_result
from synth.result import AXES

ROOT = Path(__file__).resolve().parents[1]
AIRCRAFT = ("3seg_twin", "5seg_twin", "5seg_vtail")


@pytest.fixture(scope="module", params=AIRCRAFT)
def case(request):
    analysis = pytest.importorskip("aero.analysis")
    from geometry.assembly import load_assembly

    path = ROOT / "assets" / "aircraft" / f"{request.param}.toml"
    asm = load_assembly(str(path))
    aero = analysis.analyze(asm)
    return path, aero, synthesize_result(aero, getattr(asm, "design", None))


def test_every_axis_designed_with_positive_gains(case):
    _, _, res = case
    assert not res.errors
    assert set(res.axes) == set(AXES)
    for a in res.axes.values():
        assert a.P >= 0 and a.I > 0 and a.FF > 0
        assert 0 < a.wn <= a.wn_max


def test_full_model_rate_loops_stable_with_margins(case):
    _, _, res = case
    for a in res.axes.values():
        assert a.stable_full, a.axis
        assert math.isfinite(a.gain_margin_db) and math.isfinite(a.phase_margin_deg)
        # the search keeps 7 dB / 46 deg on the reduced model; the full model stays close
        assert a.gain_margin_db > 6.0 and a.phase_margin_deg > 44.0, a.axis
        assert math.isfinite(a.full.peak_deflection_deg)


def test_roll_and_pitch_track_on_the_full_model(case):
    _, _, res = case
    for axis in ("roll", "pitch"):
        a = res.axes[axis]
        assert a.full.rise_time < 0.5
        i = a.full.t.searchsorted(0.8 * a.full.t[-1])
        assert abs(a.full.rate[i] / a.command - 1.0) < 0.1, axis


def test_export_round_trip(case, tmp_path):
    path, aero, res = case
    prov = X.Provenance(
        assembly_name=aero.aircraft.name,
        content_hash=hashlib.sha256(path.read_bytes()).hexdigest(),
        airspeed=aero.airspeed,
        max_deflection_deg=dict(aero.max_deflection_deg),
        aero_model=aero.model,
    )
    X.write_px4(res, tmp_path / "a.params", prov)
    got = X.read_px4(tmp_path / "a.params")
    assert got["FW_RR_P"] == X.printed(res.axes["roll"].P)
    assert got["FW_AIRSPD_TRIM"] == pytest.approx(aero.airspeed, rel=1e-5)


def test_yaw_coordinated_turn_meets_its_targets(case):
    """Yaw is checked as PX4 flies it: roll loop closed, yaw-rate set-point g/V phi.  The turn
    entry settles on the coordinated rate (1 %), damps the Dutch roll at least as well as the
    airframe, keeps the rudder within its limit and meets every target."""
    _, aero, res = case
    a = res.axes["yaw"]
    c = a.coordinated
    assert a.trade_model == "coordinated"
    assert a.targets_met, a.target_notes
    assert c["turn_rate_ratio"] == pytest.approx(1.0, abs=0.01)
    assert math.degrees(a.command) == pytest.approx(c["turn_rate_deg_s"], rel=0.02)
    dr = c["dutch_roll"]
    assert dr["both_loops"][1] >= dr["open_loop"][1]
    assert a.full.peak_deflection_deg <= a.max_deflection_deg
    assert math.isfinite(a.full.rise_time)
    assert c["sideslip_peak_deg"] < c["sideslip_peak_no_yaw_loop_deg"]


#: A 3 % change in a yaw derivative may move each yaw gain by at most this fraction (measured:
#: <= 3.3 %, docs/autopilot.md "Bandwidth rule for yaw"; the damping-threshold rule it replaced
#: moved the 3seg_twin I by 37 %).
YAW_GAIN_RTOL = 0.10


@pytest.mark.parametrize("key", ["Cn_beta", "Cn_r"])
@pytest.mark.parametrize("scale", [0.97, 1.03])
def test_yaw_gains_are_well_conditioned(case, key, scale):
    """The yaw bandwidth rule is a smooth function of the derivatives: a 3 % change in Cn_beta
    (or Cn_r) moves wn, P, I and FF by <= 10 %, and the design stays on the ratio rule."""
    from app.compare import avl_linear_model
    from synth.design import synthesize

    _, aero, res = case
    d = dict(aero.derivatives)
    d[key] *= scale
    lin = avl_linear_model(aero, d)
    got = synthesize(lin, dict(aero.max_deflection_deg), None, aero.airspeed).axes["yaw"]
    base = res.axes["yaw"]
    assert base.limited_by == got.limited_by == "dutch_roll"
    for k in ("wn", "P", "I", "FF"):
        assert getattr(got, k) == pytest.approx(getattr(base, k), rel=YAW_GAIN_RTOL), k
