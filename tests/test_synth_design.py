"""Rate-loop synthesis on the synthetic small-UAV model: the issue's "done when" checks.

Tolerances: pole placement 1e-9 relative to wn; deflection-limited peak = limit within 1 %;
control-power scaling 1e-9 relative; margins vs python-control 0.05 deg / 0.05 dB.
"""

from __future__ import annotations

import dataclasses
import math
import time

import control
import numpy as np
import pytest
from test_synth_support import MAX_DEFL, synthetic_linear

from synth import design as D
from synth import gains as G
from synth import plants as P
from synth import response as R
from synth.design import DesignSpec, synthesize, synthesize_strict
from synth.plants import SynthError
from synth.result import AXES

WNS = {"roll": (11.0, 14.0, 20.0), "pitch": (12.5, 15.0, 25.0), "yaw": (5.0, 7.0, 10.0)}


@pytest.fixture(scope="module")
def lin():
    return synthetic_linear()


@pytest.mark.parametrize("axis", AXES)
@pytest.mark.parametrize("zeta", [0.5, 0.7, 0.95])
def test_pole_placement_puts_reduced_poles_at_target(lin, axis, zeta):
    plant = P.reduced_plant(lin, axis)
    for wn in WNS[axis]:
        g = G.place(plant, wn, zeta)  # the algebra holds whether or not the gains are positive
        # close the loop on the reduced state space (no actuator / delay), independently of
        # the polynomial algebra used for the placement
        poles = R.close_loop(plant.ss, g).poles
        z = zeta if g.zeta_placed is None else g.zeta_placed  # roll: P clamped at 0
        if g.zeta_placed is not None:
            assert g.kp == 0.0 and g.zeta_placed > zeta
        pair = np.roots([1.0, 2 * z * wn, wn * wn])
        for p in pair:
            assert np.min(np.abs(poles - p)) <= 1e-9 * wn
        if plant.order == 2:
            assert np.min(np.abs(poles + g.third_pole)) <= 1e-9 * wn
        assert len(poles) == plant.order + 1


@pytest.mark.parametrize("axis", AXES)
def test_pole_placement_critical_damping_polynomial(lin, axis):
    """zeta = 1 (a double pole, whose eigenvalues are only sqrt(eps)-accurate): compare the
    closed-loop characteristic polynomial instead, to 1e-9 relative per coefficient."""
    plant = P.reduced_plant(lin, axis)
    wn = WNS[axis][1]
    g = G.place(plant, wn, 1.0)
    char = np.poly(R.close_loop(plant.ss, g).A)
    target = np.poly(g.target_poles()).real
    scale = wn ** np.arange(len(target))
    assert np.allclose(char / scale, target / scale, rtol=0, atol=1e-9)


def test_roll_closed_form(lin):
    """kp = (2 zeta wn + L_p) / |L_da|, ki = wn^2 / |L_da|, FF = |L_p| / |L_da|."""
    Lp, Lda = lin.dimensional["L_p"], lin.dimensional["L_delta_a"]
    g = G.place(P.reduced_plant(lin, "roll"), 14.0, 0.7)
    assert g.kp == pytest.approx((2 * 0.7 * 14.0 + Lp) / abs(Lda), rel=1e-12)
    assert g.ki == pytest.approx(14.0**2 / abs(Lda), rel=1e-12)
    assert g.ff == pytest.approx(abs(Lp) / abs(Lda), rel=1e-12)


def test_signs_are_absorbed(lin):
    """AVL signs: L_da < 0, M_de < 0 -> sign -1; N_dr > 0 -> +1; every gain positive."""
    assert P.reduced_plant(lin, "roll").sign == -1.0
    assert P.reduced_plant(lin, "pitch").sign == -1.0
    assert P.reduced_plant(lin, "yaw").sign == 1.0
    res = synthesize(lin, MAX_DEFL)
    for a in res.axes.values():
        assert min(a.P, a.I, a.FF, a.kp_rad, a.ki_rad, a.ff_rad) > 0
        # positive rate command -> the surface moves with the input's AVL sign
        assert np.sign(a.full.deflection[5]) == a.sign


@pytest.mark.parametrize("axis", ["roll", "pitch"])
def test_feedforward_alone_gives_commanded_rate(lin, axis):
    plant = P.reduced_plant(lin, axis)
    ff = G.feedforward(plant)
    # open loop, FF only: steady-state rate = FF * static gain * command
    dc = control.dcgain(plant.ss)
    assert float(dc) * ff == pytest.approx(1.0, rel=1e-12)
    # and in the closed loop with actuator and delay the steady state is the command
    g = G.place(plant, WNS[axis][1], 0.7)
    cl = R.close_loop(P.with_actuator(plant.ss, 0.05, 0.004), g)
    assert R.steady_state(cl)[0] == pytest.approx(1.0, rel=1e-9)
    # FF = the steady-state deflection per rad/s: the integrator ends where it started
    assert R.steady_state(cl)[1] == pytest.approx(ff, rel=1e-9)


def test_yaw_feedforward_is_the_coordinated_turn_value(lin):
    """Yaw FF inverts the zero-sideslip yaw equation: FF * N_dr = |N_r| (steady r = command).
    The full lateral model (free to bank, aileron fixed) settles at a rudder of that order,
    the Dutch-roll plant's flat turn at many times more."""
    plant = P.reduced_plant(lin, "yaw")
    ff = G.feedforward(plant)
    Nr, Ndr = lin.dimensional["N_r"], lin.dimensional["N_delta_r"]
    assert ff * Ndr == pytest.approx(-Nr, rel=1e-12)
    full, _ = P.full_plant(lin, "yaw")
    g = G.place(plant, 7.0, 0.7)
    cl = R.close_loop(P.with_actuator(full, 0.05, 0.004), g)
    ss = R.steady_state(cl)
    assert ss[0] == pytest.approx(1.0, rel=1e-6)
    assert abs(ss[1]) < 2 * ff
    # while the Dutch-roll plant's own static gain would be a flat turn: many times more rudder
    assert 1.0 / plant.static_gain > 5 * ff


def test_twice_the_control_power_halves_the_gains():
    fixed = {a: {"wn": WNS[a][1], "zeta": 0.7} for a in AXES}
    one = synthesize(synthetic_linear(), MAX_DEFL, fixed)
    two = synthesize(synthetic_linear(control_scale=2.0), MAX_DEFL, fixed)
    for axis in AXES:
        a, b = one.axes[axis], two.axes[axis]
        for k in ("P", "I", "FF", "kp_rad", "ki_rad", "ff_rad"):
            assert getattr(b, k) == pytest.approx(0.5 * getattr(a, k), rel=1e-9), (axis, k)


def test_twice_the_power_half_the_throw_same_px4_gains():
    """Auto bandwidth: doubling control power and halving max deflection changes nothing in PX4
    units (the deflection budget in rad halves, the rad gains halve)."""
    half = {k: v / 2 for k, v in MAX_DEFL.items()}
    one = synthesize(synthetic_linear(), MAX_DEFL)
    two = synthesize(synthetic_linear(control_scale=2.0), half)
    for axis in AXES:
        a, b = one.axes[axis], two.axes[axis]
        assert b.wn == pytest.approx(a.wn, rel=1e-3)
        for k in ("P", "I", "FF"):
            assert getattr(b, k) == pytest.approx(getattr(a, k), rel=3e-3), (axis, k)


def _turn_entry_reference(lin, roll, yaw, tau, ts, roll_rate, bank, t):
    """The coordinated turn entry built independently with python-control's interconnect and
    simulated by ``forced_response``: PX4's turn coordination linearised at theta0 (yaw
    set-point cos(phi) cos(theta) * g/V tan(phi) cos(theta), roll set-point - sin(theta) *
    psi_dot), both PI + FF loops, each surface behind the delay and the servo.
    Returns (r, r_cmd, phi, rudder, beta) over ``t``."""
    V, th = lin.airspeed, lin.theta0
    sa, sr = -1.0, 1.0  # AVL signs of the synthetic model (L_da < 0, N_dr > 0)
    A, B = np.asarray(lin.lat.A), np.asarray(lin.lat.B) * np.array([sa, sr])
    plant = control.ss(A, B, np.eye(4), np.zeros((4, 2)), inputs=["da", "dr"],
                       outputs=["v", "p", "r", "phi"], name="plant")  # fmt: skip
    drives = []
    for c in ("da", "dr"):
        d = control.series(P.sample_delay(ts), P.actuator(tau))
        drives.append(control.ss(d, inputs=[c + "_c"], outputs=[c], name="drive_" + c))

    def pi_ff(g, sp, y, u, name):  # u = ff sp + kp (sp - y) + ki int(sp - y)
        return control.ss([[0.0]], [[1.0, -1.0]], [[g.ki]], [[g.ff + g.kp, -g.kp]],
                          inputs=[sp, y], outputs=[u], name=name)  # fmt: skip

    w = 9.80665 / V
    coord = control.ss([], np.zeros((0, 2)), np.zeros((2, 0)),
                       [[1.0, -w * math.sin(th) * math.cos(th)], [0.0, w * math.cos(th) ** 2]],
                       inputs=["p_cmd", "phi"], outputs=["p_sp", "r_sp"], name="coord")  # fmt: skip
    sys = control.interconnect(
        [plant, *drives, pi_ff(roll, "p_sp", "p", "da_c", "roll"),
         pi_ff(yaw, "r_sp", "r", "dr_c", "yaw"), coord],
        inplist=["p_cmd"], outlist=["r", "r_sp", "phi", "dr", "v"],
    )  # fmt: skip
    u = np.where(t < bank / roll_rate, roll_rate, 0.0)
    y = control.forced_response(sys, T=t, U=u).outputs
    return y[0], y[1], y[2], y[3], y[4] / V


def _fixed(a):
    return G.RateGains(a.wn, a.zeta, a.kp_rad, a.ki_rad, a.ff_rad)


@pytest.mark.parametrize("axis,limit", [("roll", 10.5), ("pitch", 8.0), ("yaw", 2.6)])
def test_deflection_limited_wn_hits_the_limit(lin, axis, limit):
    """A fast servo (tau = 0.02 s) leaves room between the lowest feasible wn and the margin cap;
    the limit is set inside that room.  Yaw: the peak rudder of the coordinated turn entry
    (roll loop closed), recomputed with python-control."""
    limits = dict(MAX_DEFL, **{P.AXIS_INPUT[axis]: limit})
    res = synthesize(lin, limits, {"actuator_tau": 0.02})
    a = res.axes[axis]
    assert a.limited_by == "deflection"
    plant = P.reduced_plant(lin, axis)
    if axis == "yaw":
        assert a.trade_model == "coordinated"
        roll = _fixed(res.axes["roll"])
        bank = a.command / (9.80665 / lin.airspeed * math.cos(lin.theta0) ** 2)

        def peak(wn):
            g = G.place(plant, wn, a.zeta)
            t_end = D.turn_time_grid(g, res.actuator_tau, bank / res.axes["roll"].command)[-1]
            t = np.linspace(0.0, t_end, 8001)
            y = _turn_entry_reference(lin, roll, g, res.actuator_tau, res.sample_time,
                                      res.axes["roll"].command, bank, t)  # fmt: skip
            return math.degrees(np.max(np.abs(y[3])))

        assert peak(a.wn) == pytest.approx(limit, rel=0.01)
        assert a.full.peak_deflection_deg <= limit * 1.01  # the reported response keeps it
        assert peak(a.wn * 1.02) > limit
        return
    # recompute the peak independently on the model the search used
    sysm = plant.ss if a.trade_model == "reduced" else P.full_plant(lin, axis)[0]
    aug = P.with_actuator(sysm, res.actuator_tau, res.sample_time)
    g = G.place(plant, a.wn, a.zeta)
    # over the documented transient window, 20x finer than the search's grid
    t = np.linspace(0.0, R.time_grid(g, res.actuator_tau)[-1], 8001)
    y = R.step_outputs(R.close_loop(aug, g), t)[1] * a.command
    peak = math.degrees(np.max(np.abs(y)))
    assert peak == pytest.approx(limit, rel=0.01)
    # and a slightly higher wn would exceed it
    g2 = G.place(plant, a.wn * 1.02, a.zeta)
    t2 = np.linspace(0.0, R.time_grid(g2, res.actuator_tau)[-1], 8001)
    y2 = R.step_outputs(R.close_loop(aug, g2), t2)[1] * a.command
    assert math.degrees(np.max(np.abs(y2))) > limit


def test_coordinated_turn_matches_python_control_and_g_over_v(lin):
    """The yaw check's turn entry equals an independent python-control interconnection, and its
    steady yaw rate is the coordinated g/V phi (1 % stated tolerance; the law's cos^2(theta0)
    factor is 0.25 % here)."""
    res = synthesize(lin, MAX_DEFL)
    a, roll = res.axes["yaw"], res.axes["roll"]
    assert a.trade_model == "coordinated" and a.targets_met, a.target_notes
    t = a.full.t
    r, r_cmd, phi, rudder, beta = _turn_entry_reference(
        lin, _fixed(roll), _fixed(a), res.actuator_tau, res.sample_time, roll.command,
        a.command / (9.80665 / lin.airspeed * math.cos(lin.theta0) ** 2), t,
    )  # fmt: skip
    scale = a.command
    # forced_response interpolates the pulse's edge linearly over one sample: compare loosely
    assert np.max(np.abs(a.full.rate - r)) < 0.01 * scale
    assert np.max(np.abs(a.full.rate_cmd - r_cmd)) < 0.01 * scale
    assert np.max(np.abs(a.full.deflection - rudder)) < 0.01 * np.max(np.abs(rudder))
    g_over_v = 9.80665 / lin.airspeed
    assert r[-1] == pytest.approx(g_over_v * phi[-1], rel=0.01)
    assert a.coordinated["turn_rate_ratio"] == pytest.approx(1.0, abs=0.01)
    assert math.degrees(np.max(np.abs(beta))) == pytest.approx(
        a.coordinated["sideslip_peak_deg"], rel=0.02
    )


def test_yaw_loop_damps_the_dutch_roll(lin):
    """Closed-loop Dutch-roll damping (both loops, and the yaw loop alone) >= the airframe's
    and >= the floor DUTCH_ROLL_ZETA_FLOOR * zeta on the full coupled model."""
    a = synthesize(lin, MAX_DEFL).axes["yaw"]
    dr = a.coordinated["dutch_roll"]
    z_open = dr["open_loop"][1]
    assert dr["both_loops"][1] >= z_open and dr["yaw_loop"][1] >= z_open
    assert dr["both_loops"][1] >= D.DUTCH_ROLL_ZETA_FLOOR * a.zeta - 1e-9
    assert a.coordinated["sideslip_peak_deg"] < a.coordinated["sideslip_peak_no_yaw_loop_deg"]


def test_trade_curve_is_kept_and_increasing(lin):
    a = synthesize(lin, MAX_DEFL).axes["roll"]
    ok = np.isfinite(a.trade_peak_deg)
    assert ok.sum() >= 5 and a.trade_wn.shape == a.trade_peak_deg.shape
    assert np.all(np.diff(a.trade_peak_deg[ok]) > 0)


def test_missing_rudder_is_a_clear_error_and_others_are_designed():
    lin = synthetic_linear(rudder=False)
    res = synthesize(lin, {"aileron": 20.0, "elevator": 20.0})
    assert set(res.axes) == {"roll", "pitch"}
    assert "rudder" in res.errors["yaw"] and "no control surface" in res.errors["yaw"]
    with pytest.raises(SynthError, match="yaw: no rudder"):
        synthesize_strict(lin, {"aileron": 20.0, "elevator": 20.0})
    with pytest.raises(SynthError):
        P.reduced_plant(lin, "yaw")


def test_zero_rudder_power_is_a_clear_error():
    lin = synthetic_linear({"N_delta_r": 0.0})
    res = synthesize(lin, MAX_DEFL)
    assert "no effective control" in res.errors["yaw"]
    assert set(res.axes) == {"roll", "pitch"}


def test_full_model_stable_with_margins(lin):
    res = synthesize(lin, MAX_DEFL)
    assert not res.errors
    for a in res.axes.values():
        assert a.stable_full
        assert np.all(a.poles["full"].real < 1e-6)
        assert a.gain_margin_db >= 6.0 - 0.5 and a.phase_margin_deg >= 45.0 - 0.5
        assert a.full.rise_time < 1.0 and np.isfinite(a.full.peak_deflection_deg)
        if a.axis != "yaw":  # yaw's one-loop steady state is a flat turn (synth.plants)
            assert abs(a.full.rate[-1] / a.command - 1.0) < 0.05


def test_margins_match_python_control(lin):
    for axis in AXES:
        plant = P.reduced_plant(lin, axis)
        g = G.place(plant, WNS[axis][1], 0.7)
        for sysm in (plant.ss, P.full_plant(lin, axis)[0]):
            aug = P.with_actuator(sysm, 0.05, 0.004)
            fast, ref = (
                R.loop_margins(aug, g, R.frequency_grid(0.004)),
                R.loop_margins_control(aug, g),
            )
            assert fast.phase_margin_deg == pytest.approx(ref.phase_margin_deg, abs=0.05)
            if fast.gain_reduction_db == -math.inf:  # otherwise python-control reports that one
                assert fast.gain_margin_db == pytest.approx(ref.gain_margin_db, abs=0.05)


def test_closed_loop_matches_python_control_feedback(lin):
    """The block-assembled loop equals series/feedback built by python-control."""
    plant = P.reduced_plant(lin, "pitch")
    g = G.place(plant, 15.0, 0.7)
    aug = P.with_actuator(plant.ss, 0.05, 0.004)
    mine = R.close_loop(aug, g).ss()
    drive = control.series(P.sample_delay(0.004), P.actuator(0.05), plant.ss)
    pi = control.tf([g.kp, g.ki], [1.0, 0.0])
    ref = control.feedback(drive, pi) * (pi + g.ff)  # y = drive (FF + C) / (1 + drive C)
    w = np.array([0.3, 3.0, 30.0])
    assert np.allclose(mine[0, 0](1j * w), ref(1j * w), rtol=1e-8)


def test_fixed_wn_and_zeta_are_used(lin):
    res = synthesize(lin, MAX_DEFL, {"pitch": {"wn": 16.0, "zeta": 0.9}})
    a = res.axes["pitch"]
    assert (a.wn, a.zeta, a.wn_mode, a.limited_by) == (16.0, 0.9, "fixed", "fixed")


def test_infeasible_fixed_wn_is_an_error(lin):
    res = synthesize(lin, MAX_DEFL, {"pitch": {"wn": 5.0}})  # below the short period
    assert "pitch" in res.errors and "wn >=" in res.errors["pitch"]
    assert set(res.axes) == {"roll", "yaw"}


def test_design_table_parsing():
    spec = DesignSpec.from_dict(
        {"actuator_tau": 0.03, "sample_time": 0.0025, "yaw": {"wn": "auto", "step_deg_s": 15}}
    )
    assert spec.actuator_tau == 0.03 and spec.axes["yaw"].wn is None
    assert spec.axes["yaw"].step_deg_s == 15 and spec.axes["roll"].step_deg_s == 60
    assert spec.wn_cap == pytest.approx(math.pi / 0.025)
    with pytest.raises(SynthError, match="zeta"):
        DesignSpec.from_dict({"roll": {"zeta": -1}})


def test_steady_step_beyond_authority_is_reduced_with_warning(lin):
    res = synthesize(lin, dict(MAX_DEFL, aileron=4.0))  # 60 deg/s needs 6 deg of aileron
    a = res.axes["roll"]
    assert a.command < a.command_requested
    assert any("steady state" in w for w in a.warnings)


def test_json_is_finite_and_keyed(lin):
    import json

    doc = synthesize(lin, MAX_DEFL).to_json()
    text = json.dumps(doc, allow_nan=False)
    assert set(doc["gains"]["roll"]) >= {"wn", "zeta", "P", "I", "FF", "kp_rad", "ki_rad",
                                         "ff_rad"}  # fmt: skip
    assert set(doc["step"]["yaw"]) >= {"rise_time", "overshoot", "settling_time",
                                       "peak_deflection_deg", "model"}  # fmt: skip
    assert "gain_margin_db" in doc["margins"]["pitch"] and text


def test_synthesis_is_fast(lin):
    """Well under 100 ms for three axes (best of 5, so a busy machine does not fail it)."""
    synthesize(lin, MAX_DEFL)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        synthesize(lin, MAX_DEFL)
        times.append(time.perf_counter() - t0)
    assert min(times) < 0.1, f"{min(times) * 1e3:.0f} ms per synthesis"


def test_replace_keeps_contract_fields(lin):
    a = synthesize(lin, MAX_DEFL).axes["roll"]
    assert dataclasses.replace(a, wn=1.0).wn == 1.0


def test_yaw_wn_is_the_ratio_of_the_p_only_damper_frequency(lin):
    """Yaw (coordinated): wn = YAW_WN_RATIO * wn_P when every check passes there; wn_P is where
    the P-only damper places the pair (ki = 0, third pole 0)."""
    a = synthesize(lin, MAX_DEFL).axes["yaw"]
    plant = P.reduced_plant(lin, "yaw")
    wn_p = G.proportional_wn(plant, a.zeta)
    g0 = G.place(plant, wn_p, a.zeta)
    assert abs(g0.ki) < 1e-9 * max(1.0, abs(g0.kp)) and abs(g0.third_pole) < 1e-9
    assert a.limited_by == "dutch_roll"
    assert a.wn == pytest.approx(D.YAW_WN_RATIO * wn_p, rel=1e-12)
    assert a.wn_min == pytest.approx(wn_p, rel=0.02)


def test_yaw_damping_floor_caps_the_ratio_rule(lin, monkeypatch):
    """A damping floor above what the ratio wn gives: the rule falls back to the highest wn
    below it that keeps the floor (limited_by = "damping")."""
    base = synthesize(lin, MAX_DEFL).axes["yaw"]
    z = base.coordinated["dutch_roll"]["both_loops"][1]
    monkeypatch.setattr(D, "DUTCH_ROLL_ZETA_FLOOR", (z + 0.02) / base.zeta)
    a = synthesize(lin, MAX_DEFL).axes["yaw"]
    assert a.limited_by == "damping" and a.wn < base.wn
    assert a.coordinated["dutch_roll"]["both_loops"][1] >= z + 0.02 - 1e-6
