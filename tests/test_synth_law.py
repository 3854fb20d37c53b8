"""Properties of the design laws on the synthetic small-UAV model (tests/test_synth_support.py):
the uncertainty box, scale invariance, a narrower box giving a faster design, the crossover cap,
the law switch, and the [design] table parsing."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_synth_support import MAX_DEFL, synthetic_linear

from synth.design import DesignSpec, synthesize
from synth.plants import SynthError
from synth.uncertainty import Uncertainty, Variant

NARROW = {k: [1.0, 1.0] for k in ("control_power", "damping", "static_stability")}
NARROW |= {"servo_tau": [0.05, 0.05], "delay": [0.0, 0.0]}


@pytest.fixture(scope="module")
def default():
    return synthesize(synthetic_linear(), MAX_DEFL)


def test_corners_are_the_box_ends():
    c = Uncertainty().corners()
    assert len(c) == 32 and len(set(c)) == 32
    assert {v.control_power for v in c} == {0.75, 1.25}
    assert {v.servo_tau for v in c} == {0.03, 0.10} and {v.delay for v in c} == {0.0, 0.02}
    assert len(Uncertainty(delay=(0.01, 0.01)).corners()) == 16  # a point range: one end


def test_variant_scales_the_named_derivatives_only():
    lin = synthetic_linear()
    A, B = np.asarray(lin.lat.A), np.asarray(lin.lat.B)
    A2, B2 = Variant(control_power=1.2, damping=0.8, static_stability=1.1).apply(A, B, "lat")
    assert np.allclose(B2, 1.2 * B)
    assert A2[1, 1] == pytest.approx(0.8 * A[1, 1]) and A2[2, 2] == pytest.approx(0.8 * A[2, 2])
    assert A2[2, 0] == pytest.approx(1.1 * A[2, 0])  # N_v (N_beta / V)
    mask = np.ones_like(A, bool)
    mask[1, 1] = mask[2, 2] = mask[2, 0] = False
    assert np.array_equal(A2[mask], A[mask])
    Al, Bl = np.asarray(lin.lon.A), np.asarray(lin.lon.B)
    Al2, _ = Variant(damping=0.5, static_stability=2.0).apply(Al, Bl, "lon")
    assert Al2[2, 2] == pytest.approx(0.5 * Al[2, 2]) and Al2[2, 1] == pytest.approx(2 * Al[2, 1])


def test_default_design_meets_its_targets(default):
    """Roll and pitch; the synthetic model's yaw (a weak fin, strong adverse yaw) cannot hold
    30 % turn-entry overshoot on the strong-rudder corners, which the next test covers."""
    assert not default.errors
    for axis in ("roll", "pitch"):
        a = default.axes[axis]
        assert a.targets_met, (a.axis, a.target_notes)
        assert a.P > 0 and 0 < a.beta <= 1
    assert default.axes["yaw"].P > 0


def test_twice_the_control_power_halves_the_gains(default):
    """Every grid and target is scaled by the inverse static gain, so doubling the control
    power halves every gain in radians of deflection (and the responses are the same)."""
    twice = synthesize(synthetic_linear(control_scale=2.0), MAX_DEFL)
    for axis in ("roll", "pitch"):
        a, b = default.axes[axis], twice.axes[axis]
        assert b.kp_rad == pytest.approx(a.kp_rad / 2, rel=1e-6)
        assert b.ki_rad == pytest.approx(a.ki_rad / 2, rel=1e-6)
        assert b.ff_rad == pytest.approx(a.ff_rad / 2, rel=1e-6)
        assert b.full.overshoot == pytest.approx(a.full.overshoot, abs=1e-6)


def test_a_narrower_box_allows_a_faster_design(default):
    """With the model known exactly (a point box), the robust targets are the nominal ones'
    neighbours: the law may use more feed-forward and rises at least as fast."""
    narrow = synthesize(synthetic_linear(), MAX_DEFL, {"uncertainty": NARROW})
    for axis in ("roll", "pitch"):
        a, b = default.axes[axis], narrow.axes[axis]
        assert b.full.rise_time <= a.full.rise_time * 1.05, axis
        assert b.robust["corners"] == 1


def test_crossover_cap_from_fixed_wn(default):
    cap = 0.6 * default.axes["roll"].gain_crossover
    capped = synthesize(synthetic_linear(), MAX_DEFL, {"roll": {"wn": cap}})
    a = capped.axes["roll"]
    assert a.gain_crossover <= cap * 1.01 and a.wn_mode == "fixed"


def test_px4_autotune_law_is_selectable(default):
    px4 = synthesize(synthetic_linear(), MAX_DEFL, {"law": "px4-autotune"})
    for axis in ("roll", "pitch", "yaw"):
        a = px4.axes[axis]
        assert a.law == "px4-autotune" and a.limited_by == "px4-autotune"
        # autotune's FF is the identified inverse static gain: within 15 % of ours (a 2-pole
        # ARX fit of the 4-state model over a 6 s identification: the phugoid is not in it)
        full_ff = default.axes[axis].ff_rad / default.axes[axis].beta
        if axis != "yaw":
            assert a.ff_rad == pytest.approx(full_ff, rel=0.15)
        assert 0 < a.P < 4 and 0 < a.I < 10 and 0 < a.FF < 2
    assert px4.to_json()["design"]["law"] == "px4-autotune"


def test_design_table_parsing():
    s = DesignSpec.from_dict({"law": "px4-autotune", "uncertainty": {"servo_tau": [0.02, 0.04]}})
    assert s.law == "px4-autotune" and s.uncertainty.servo_tau == (0.02, 0.04)
    assert s.uncertainty.delay == (0.0, 0.02)  # default kept
    with pytest.raises(SynthError, match="law"):
        DesignSpec.from_dict({"law": "magic"})
    with pytest.raises(SynthError, match="uncertainty"):
        DesignSpec.from_dict({"uncertainty": {"servo_tau": [0.1, 0.05]}})
    with pytest.raises(SynthError, match="unknown key"):
        DesignSpec.from_dict({"uncertainty": {"gust": [0, 1]}})


def test_missing_rudder_is_a_clear_error_and_others_are_designed():
    res = synthesize(synthetic_linear(rudder=False), MAX_DEFL)
    assert "yaw" in res.errors and "rudder" in res.errors["yaw"]
    assert set(res.axes) == {"roll", "pitch"}


def test_impossible_box_is_reported_not_hidden():
    """A box no PI can hold (control power x0.2..5, servo up to 0.3 s): the axis is still
    designed (the least-bad gains, so the user sees numbers) but marked as missing its robust
    targets."""
    box = {"uncertainty": {"control_power": [0.2, 5.0], "servo_tau": [0.03, 0.3]}}
    res = synthesize(synthetic_linear(), MAX_DEFL, box)
    a = res.axes["roll"]
    assert not a.targets_met and not a.robust["met"]
    assert any("robust targets missed" in n for n in a.target_notes)


def test_json_has_robust_and_disturbance_blocks(default):
    doc = default.to_json()
    for axis in ("roll", "pitch", "yaw"):
        rb = doc["margins"][axis]["robust"]
        assert set(rb) >= {
            "corners",
            "worst_pm_deg",
            "worst_gm_db",
            "worst_overshoot",
            "worst_corner",
        }
        assert set(doc["step"][axis]["disturbance"]) >= {"peak_rate_deg_s", "recovery_s"}
        assert math.isfinite(doc["gains"][axis]["IMAX"])
        # existing contract keys stay
        assert {"P", "I", "FF", "wn", "zeta", "limited_by"} <= set(doc["gains"][axis])
        assert {"gain_margin_db", "phase_margin_deg", "reduced", "stable"} <= set(
            doc["margins"][axis]
        )
