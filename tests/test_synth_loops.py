"""The discrete rate-loop machinery (synth.loops, synth.scenario) against python-control.

Each check builds the same loop independently with python-control's discrete-time systems
(``sample_system`` ZOH, ``tf`` with ``dt``, ``feedback``, ``forced_response``,
``stability_margins``) and compares:

* ZOH discretisation of airframe + servo: equal to 1e-12;
* closed-loop step response of PI + FF with the sample and transport delay: 1e-9 rad/s;
* margins of the loop broken at the controller output: 0.5 % in gain, 0.5 deg in phase (our grid
  interpolation);
* the gain margin of the coupled yaw loop (roll loop closed, set-point from the bank), checked
  by its meaning: the yaw controller scaled by the margin puts a closed-loop pole on the unit
  circle (1 % below: inside, 1 % above: outside).
"""

from __future__ import annotations

import math
import warnings
from contextlib import contextmanager

import control
import numpy as np
import pytest
from test_synth_support import synthetic_linear

from synth import loops as L
from synth import scenario as S
from synth.plants import full_matrices
from synth.uncertainty import Uncertainty, Variant

TS = 0.004


@contextmanager
def _quiet():
    """python-control warns that it falls back to its frequency-response method here."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


@pytest.fixture(scope="module")
def lin():
    return synthetic_linear()


def _pc_plant(lin, axis, tau):
    """python-control: the axis' model behind the servo, ZOH at TS, rate output (pitch at
    constant airspeed, as synth.scenario flies it)."""
    m, _ = full_matrices(lin, axis)
    A, B, C = np.asarray(m.A), np.asarray(m.B), np.asarray(m.C)
    if axis == "pitch":
        A, B, C = A[1:, 1:], B[1:], C[:, 1:]
    servo = control.ss([[-1 / tau]], [[1 / tau]], [[1.0]], [[0.0]])
    plant = control.ss(A, B, C, 0)
    return control.sample_system(control.series(servo, plant), TS, method="zoh")


@pytest.mark.parametrize("axis", ["roll", "pitch"])
def test_zoh_discretisation_equals_python_control(lin, axis):
    scn = S.single_loop(lin, axis, 0.05, 0.5, math.radians(20), TS)
    k = scn.rate_index[0]
    p = L.discretize(L.Airframe(scn.A, scn.B, (k,)), 0.05, TS, 0.0)
    ref = _pc_plant(lin, axis, 0.05)
    w = np.geomspace(0.1, 700, 50)
    z = np.exp(1j * w * TS)
    eye = np.eye(p.n_states)
    ours = np.array([np.linalg.solve(zz * eye - p.Phi, p.Gamma[:, 0])[k] for zz in z])
    theirs = ref(z)
    assert np.allclose(ours, np.squeeze(theirs), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("axis,delay", [("roll", 0.0), ("pitch", 0.012)])
def test_closed_loop_step_equals_python_control(lin, axis, delay):
    ff, kp, ki = 0.05, 0.03, 0.4
    scn = S.single_loop(lin, axis, ff, 0.5, math.radians(20), TS)
    v = Variant(servo_tau=0.05, delay=delay)
    t, rate, *_ = scn.responses(v, kp, ki, window=1.0)
    # python-control: u = FF r + C (r - y), C = kp + ki Ts/(z-1), plant z^-(1+d) G
    d = L.delay_samples(delay, TS)
    G = _pc_plant(lin, axis, 0.05) * control.tf([1], [1] + [0] * (1 + d), dt=TS)
    C = control.tf([kp, ki * TS - kp], [1, -1], dt=TS)
    T = control.feedback(G, C) * (C + ff)  # r -> y: G (FF + C) / (1 + G C)
    n = int(round(1.0 / TS)) + 1
    tt = np.arange(n) * TS
    y = control.forced_response(T, tt, np.full(n, 0.5)).outputs
    stride = S.REPORT_STRIDE
    assert np.allclose(rate, np.squeeze(y)[::stride][: rate.size], atol=1e-9)


@pytest.mark.parametrize("axis", ["roll", "pitch"])
def test_margins_equal_python_control(lin, axis):
    kp, ki = 0.02, 0.3
    scn = S.single_loop(lin, axis, 0.05, 0.5, math.radians(20), TS)
    scn.slow_crossing = 0.0
    v = Variant(servo_tau=0.05, delay=0.008)
    w = np.geomspace(0.05, 0.999 * math.pi / TS, 4000)
    ours = scn.loop_margins(v, np.array([kp]), np.array([ki]), omega=w)
    d = L.delay_samples(0.008, TS)
    G = _pc_plant(lin, axis, 0.05) * control.tf([1], [1] + [0] * (1 + d), dt=TS)
    loop = control.tf([kp, ki * TS - kp], [1, -1], dt=TS) * G
    with _quiet():
        gm, pm, _, wpc, wgc, _ = control.stability_margins(loop, returnall=True)
    # python-control's frequency-response fallback also reports spurious crossings below
    # 0.01 rad/s (numerical noise around the integrator's pole at z = 1): compare from 0.05
    # rad/s, where our grid starts
    gm, wpc, pm, wgc = (np.asarray(x, float) for x in (gm, wpc, pm, wgc))
    gm_db = 20 * np.log10(gm[wpc >= 0.05])
    pm, wgc = pm[wgc >= 0.05], wgc[wgc >= 0.05]
    # ours splits the -180 deg crossings into the smallest increase and the largest reduction
    assert gm_db[gm_db > 0].min() == pytest.approx(ours["gm_db"][0], rel=5e-3)
    if (gm_db < 0).any():
        assert gm_db[gm_db < 0].max() == pytest.approx(ours["gr_db"][0], rel=5e-3)
    else:
        assert ours["gr_db"][0] == -math.inf
    i = int(np.argmin(np.abs(pm)))
    assert pm[i] == pytest.approx(ours["pm_deg"][0], abs=0.5)
    assert wgc[i] == pytest.approx(ours["w_gc"][0], rel=5e-3)


def test_coupled_yaw_gain_margin_puts_a_pole_on_the_unit_circle(lin):
    Ts = TS
    scn = S.turn_entry(
        lin, (0.1, 0.05, 0.5), 0.1, math.radians(20), math.radians(60), math.radians(25), Ts
    )
    v = Variant(servo_tau=0.05, delay=0.008)
    kp, ki = 0.3, 0.2
    mg = scn.loop_margins(v, np.array([kp]), np.array([ki]), omega=np.geomspace(0.05, 780, 3000))
    g = 10 ** (mg["gm_db"][0] / 20)
    assert math.isfinite(g) and g > 1

    def radius(scale):
        cl = L.closed_loop(
            scn.plant(v),
            *scn.gains(np.array([kp * scale]), np.array([ki * scale]), 0.1 * scale),
            scn._Rx(scn.plant(v)),
        )
        return np.abs(cl.poles).max()

    assert radius(0.99 * g) < 1.0 < radius(1.01 * g)


def test_stacked_variants_equal_one_at_a_time(lin):
    """evaluate_many stacks the variants' closed loops into one simulation: same numbers."""
    scn = S.single_loop(lin, "roll", 0.05, 0.5, math.radians(20), TS)
    corners = Uncertainty().corners()[:6]
    kp, ki = np.array([0.01, 0.03]), np.array([0.2, 0.6])
    many = scn.evaluate_many(corners, kp, ki, [1.0, 0.5])
    for v, e in zip(corners, many, strict=True):
        one = scn.evaluate(v, kp, ki, [1.0, 0.5])
        for f in ("overshoot", "rise_time", "peak_deflection", "pm_deg", "gm_db", "dist_peak"):
            assert np.allclose(getattr(e, f), getattr(one, f), equal_nan=True), f


def test_feed_forward_superposition_equals_direct_simulation(lin):
    """The single-loop path combines FF and feedback parts linearly; the turn path simulates the
    manoeuvre itself.  On a roll loop (no set-point coupling) both must agree."""
    scn = S.single_loop(lin, "roll", 0.06, 0.5, math.radians(20), TS)
    v = Variant(servo_tau=0.05)
    kp, ki = np.array([0.02]), np.array([0.3])
    for beta in (1.0, 0.4):
        e = scn.evaluate(v, kp, ki, [beta], stride=1, window=1.0)
        t, rate, sp, surf, *_ = scn.responses(v, 0.02, 0.3, beta=beta, window=1.0)
        peak = (rate.max() / 0.5 - 1) * 100
        assert e.overshoot[0, 0] == pytest.approx(max(peak, 0.0), abs=0.2)
