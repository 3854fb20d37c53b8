"""The robust law on the three reference aircraft: every nominal and robust target met, checked
independently with python-control's discrete-time systems (margins, closed-loop steps), on the
nominal model and on every corner of the uncertainty box; export round trip."""

from __future__ import annotations

import hashlib
import math
import warnings
from pathlib import Path

import control
import numpy as np
import pytest

from synth import export as X
from synth import loops as L
from synth.design import synthesize_result
from synth.plants import full_matrices
from synth.result import AXES
from synth.uncertainty import Uncertainty, Variant

ROOT = Path(__file__).resolve().parents[1]
AIRCRAFT = ("3seg_twin", "5seg_twin", "5seg_vtail")
TS = 0.004


@pytest.fixture(scope="module", params=AIRCRAFT)
def case(request):
    from aero.analysis import analyze
    from geometry.assembly import load_assembly

    path = ROOT / "assets" / "aircraft" / f"{request.param}.toml"
    asm = load_assembly(str(path))
    aero = analyze(asm)
    return path, aero, synthesize_result(aero, getattr(asm, "design", None))


def _pc_loop(lin, axis, a, v: Variant):
    """python-control: plant (variant) behind servo, ZOH, 1 + d samples of delay; controller."""
    m, _ = full_matrices(lin, axis)
    A, B, C = np.asarray(m.A), np.asarray(m.B), np.asarray(m.C)
    model = "lat"
    if axis == "pitch":  # the pitch loop at constant airspeed (TECS holds it): drop u
        A, B, C, model = A[1:, 1:], B[1:], C[:, 1:], "lon_speed_held"
    A, B = v.apply(A, B, model)
    servo = control.ss([[-1 / v.servo_tau]], [[1 / v.servo_tau]], [[1.0]], [[0.0]])
    G = control.sample_system(control.series(servo, control.ss(A, B, C, 0)), TS, "zoh")
    G = G * control.tf([1], [1] + [0] * (1 + L.delay_samples(v.delay, TS)), dt=TS)
    C = control.tf([a.kp_rad, a.ki_rad * TS - a.kp_rad], [1, -1], dt=TS)
    return G, C


def _pc_check(lin, axis, a, v: Variant, w_floor: float):
    """(gain margin dB, phase margin deg, overshoot %, peak deflection deg, stable) of the
    designed loop on variant ``v``, by python-control (crossings below ``w_floor`` are the
    outer loops', as the product documents)."""
    G, C = _pc_loop(lin, axis, a, v)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm, pm, _, wpc, wgc, _ = control.stability_margins(C * G, returnall=True)
    gm, wpc, pm, wgc = (np.atleast_1d(np.asarray(x, float)) for x in (gm, wpc, pm, wgc))
    gm_db = 20 * np.log10(gm[wpc >= w_floor])
    gm_db = np.abs(gm_db).min() if gm_db.size else math.inf
    pm = pm[wgc >= w_floor]
    pm = pm[np.argmin(np.abs(pm))] if pm.size else math.inf
    T = control.feedback(G, C) * (C + a.ff_rad)
    U = control.feedback(1, C * G) * (C + a.ff_rad)  # r -> controller output
    n = int(3.0 / TS)
    t = np.arange(n) * TS
    y = np.squeeze(control.forced_response(T, t, np.full(n, a.command)).outputs)
    u = np.squeeze(control.forced_response(U, t, np.full(n, a.command)).outputs)
    # stable as documented (synth.scenario): inside the unit circle, or a slow real divergence
    # (time to double > 5 s: the spiral or the phugoid, held by the outer loops)
    z = control.feedback(C * G, 1).poles()
    slow = (np.abs(z) < 2 ** (TS / 5.0)) & (np.abs(np.angle(z)) < 0.1)
    stable = bool(np.all((np.abs(z) < 1 + 1e-9) | slow))
    return gm_db, pm, (y.max() / a.command - 1) * 100, math.degrees(np.abs(u).max()), stable


def test_every_axis_designed_with_positive_gains_in_px4_ranges(case):
    _, _, res = case
    assert not res.errors
    assert set(res.axes) == set(AXES)
    for a in res.axes.values():
        assert a.P > 0 and a.I > 0 and a.FF > 0, a.axis  # P > 0: the target
        assert a.P <= 10 and a.I <= 10 and a.FF <= 10 and 0 < a.imax <= 1  # PX4 ranges


def test_every_target_met_as_the_synthesis_reports(case):
    _, _, res = case
    for a in res.axes.values():
        assert a.targets_met, (a.axis, a.target_notes)
        assert a.phase_margin_deg >= 60 and a.gain_margin_db >= 10, a.axis
        assert a.full.overshoot <= 10.5 and a.full.peak_deflection_deg <= a.max_deflection_deg
        rb = a.robust
        assert rb["corners"] == 32 and rb["met"] and rb["all_stable"]
        assert rb["worst_pm_deg"] >= 35 and rb["worst_gm_db"] >= 5
        assert rb["worst_overshoot"] <= 30.5


@pytest.mark.parametrize("axis", ["roll", "pitch"])
def test_nominal_targets_hold_in_python_control(case, axis):
    _, aero, res = case
    a = res.axes[axis]
    floor = 1.5 * math.sqrt(2) * 9.80665 / aero.airspeed
    gm, pm, os_, peak, stable = _pc_check(aero.linear, axis, a, Variant(servo_tau=0.05), floor)
    assert stable
    assert gm >= 10.0 and pm >= 60.0
    assert os_ <= 10.5  # the target is 10 %; 0.5 points for the design's 12 ms step grid
    assert peak <= a.max_deflection_deg * 1.001


@pytest.fixture(scope="module")
def default_case():
    """3seg_twin (the default aircraft): the corner sweep runs on it alone (64 python-control
    checks take about 10 s)."""
    from aero.analysis import analyze
    from geometry.assembly import load_assembly

    aero = analyze(load_assembly(str(ROOT / "assets" / "aircraft" / "3seg_twin.toml")))
    return aero, synthesize_result(aero)


@pytest.mark.parametrize("axis", ["roll", "pitch"])
def test_robust_targets_hold_in_python_control_on_every_corner(default_case, axis):
    aero, res = default_case
    a = res.axes[axis]
    floor = 1.5 * math.sqrt(2) * 9.80665 / aero.airspeed
    for v in Uncertainty().corners():
        gm, pm, os_, _, stable = _pc_check(aero.linear, axis, a, v, floor)
        assert stable, v.label()
        assert gm >= 5.0 and pm >= 35.0, v.label()
        assert os_ <= 30.5, v.label()


def test_yaw_coordinated_turn(case):
    _, _, res = case
    a = res.axes["yaw"]
    c = a.coordinated
    assert a.trade_model == "coordinated"
    assert c["turn_rate_ratio"] == pytest.approx(1.0, abs=0.02)  # steady r = g/V phi
    assert c["peak_sideslip_deg"] < c["peak_sideslip_yaw_off_deg"]  # the damper works
    assert c["dutch_roll_zeta_closed"] > c["dutch_roll_zeta_open"]


def test_disturbance_recovers(case):
    _, _, res = case
    for a in res.axes.values():
        d = a.disturbance
        assert d["moment_fraction"] == 0.1
        assert 0 < d["peak_rate_deg_s"] < 60 and 0 < d["recovery_s"] < 3.0, a.axis
        # back within 10 % of the peak after the recovery time
        r = np.abs(np.asarray(d["rate"]))
        i = np.searchsorted(d["t"], d["recovery_s"])
        assert r[i:].max() <= 0.1 * r.max() + 1e-12


def test_imax_holds_what_the_integrator_must_carry(case):
    _, _, res = case
    for a in res.axes.values():
        steady = (1 - a.beta) * a.ff_rad / a.beta * a.command_requested / a.limit_rad
        assert a.imax >= min(1.0, steady + 0.1) - 1e-12, a.axis


def test_export_round_trip(case, tmp_path):
    path, aero, res = case
    prov = X.Provenance.from_aero(aero, "ref", path.read_bytes())
    X.write_px4(res, tmp_path / "a.params", prov)
    X.write_ardupilot(res, tmp_path / "a.parm", prov)
    px4 = X.read_px4(tmp_path / "a.params")
    ap = X.read_ardupilot(tmp_path / "a.parm")
    for axis, pre in X.PX4_PREFIX.items():
        a = res.axes[axis]
        assert px4[f"{pre}_P"] == pytest.approx(a.P, rel=1e-5)
        assert px4[f"{pre}_IMAX"] == pytest.approx(a.imax, rel=1e-5)
        assert ap[f"{X.AP_PREFIX[axis]}_I"] == pytest.approx(a.I * 45 / math.degrees(1), rel=1e-5)
    assert hashlib.sha256(path.read_bytes()).hexdigest() in (tmp_path / "a.params").read_text()


def test_reported_step_metrics_equal_python_controls_step_info(case):
    """The reported rise, overshoot and settling (synth.design.step_info, which keeps the
    synthesis free of python-control) equal control.step_info's, exactly, on every designed
    response and on responses that overshoot, fall short, go negative or never settle."""
    from synth.design import SETTLING_BAND, step_info

    _, _, res = case
    t = np.linspace(0.0, 3.0, 301)
    cases = [
        (s.t, s.rate, float(s.rate_cmd[-1])) for a in res.axes.values() for s in (a.full, a.reduced)
    ]
    for target in (0.7, -0.4):
        for zeta in (0.2, 0.7, 1.5):  # overshoots, settles, creeps
            wn = 6.0
            wd = wn * math.sqrt(abs(1 - zeta**2)) or 1e-9
            y = 1 - np.exp(-zeta * wn * t) * (
                np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t)
                if zeta < 1
                else np.cosh(wd * t) + zeta * wn / wd * np.sinh(wd * t)
            )
            cases.append((t, target * y, target))
        cases.append((t, target * (1.0 + 0.3 * np.sin(8 * t)) * (t > 0.1), target))  # never settles
    checked = 0
    for tt, y, target in cases:
        if not (target != 0 and np.any(y * np.sign(target) >= 0.9 * abs(target))):
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ref = control.step_info(y, T=tt, yfinal=target, SettlingTimeThreshold=SETTLING_BAND)
        got = step_info(tt, y, target, SETTLING_BAND)
        want = (ref["RiseTime"], ref["Overshoot"], ref["SettlingTime"])
        np.testing.assert_array_equal(got, want)
        checked += 1
    assert checked >= 10
