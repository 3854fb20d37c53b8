"""PX4's fixed-wing rate / attitude controllers (synth.px4_controller) vs their closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from geometry.conventions import G0
from synth.px4_controller import Gyro, PX4AttitudeController, PX4RateController

PARAMS = {
    "FW_RR_P": 0.2,
    "FW_RR_I": 0.5,
    "FW_RR_FF": 0.4,
    "FW_RR_IMAX": 0.2,
    "FW_PR_P": 0.3,
    "FW_PR_I": 0.6,
    "FW_PR_FF": 0.5,
    "FW_PR_IMAX": 0.4,
    "FW_YR_P": 0.1,
    "FW_YR_I": 0.2,
    "FW_YR_FF": 0.3,
    "FW_YR_IMAX": 0.2,
    "FW_AIRSPD_TRIM": 15.0,
}


def test_output_is_airspeed_scaled_pi_plus_ff():
    """u = s^2 (P e + I_state) + s FF sp with s = V_trim / V; the integrator of the first sample
    is zero, then holds I e dt."""
    c = PX4RateController(PARAMS, dt=0.004)
    rate, sp, V = np.array([0.1, -0.2, 0.0]), np.array([0.5, 0.3, -0.1]), 12.0
    s = 15.0 / 12.0
    e = sp - rate
    P = np.array([0.2, 0.3, 0.1])
    FF = np.array([0.4, 0.5, 0.3])
    I = np.array([0.5, 0.6, 0.2])
    u0 = c.update(rate, sp, V)
    np.testing.assert_allclose(u0, s * s * P * e + s * FF * sp, rtol=1e-12)
    u1 = c.update(rate, sp, V)
    i_factor = 1.0 - (e / math.radians(400.0)) ** 2
    np.testing.assert_allclose(c.integrator - i_factor * I * e * 0.004 * 2, 0.0, atol=1e-12)
    np.testing.assert_allclose(
        u1, s * s * (P * e + i_factor * I * e * 0.004) + s * FF * sp, rtol=1e-12
    )


def test_scaling_clamps_airspeed_and_can_be_disabled():
    c = PX4RateController({**PARAMS, "FW_AIRSPD_STALL": 10.0, "FW_AIRSPD_MAX": 25.0})
    assert c.scaling(5.0) == pytest.approx(1.5)  # clamped to the stall speed
    assert c.scaling(40.0) == pytest.approx(0.6)
    off = PX4RateController({**PARAMS, "FW_ARSP_SCALE_EN": 0})
    assert off.scaling(5.0) == 1.0


def test_integrator_clamped_to_imax():
    c = PX4RateController(PARAMS, dt=0.004)
    for _ in range(20000):  # a persistent small error the output never saturates on
        c.update(np.zeros(3), np.array([0.05, 0.05, 0.05]), 15.0)
        c.set_saturation(np.zeros(3, bool), np.zeros(3, bool))
    np.testing.assert_allclose(c.integrator, [0.2, 0.4, 0.2], rtol=1e-12)


def test_integrator_frozen_while_saturated_and_output_clipped():
    c = PX4RateController(PARAMS, dt=0.004)
    big = np.array([5.0, -5.0, 0.0])  # rad/s: i_factor 0.49 (400 deg/s scale)
    u = c.update(np.zeros(3), big, 15.0)
    assert u[0] == 1.0 and u[1] == -1.0  # clipped
    i_before = c.integrator.copy()
    assert i_before[0] > 0 and i_before[1] < 0  # the first sample integrates (no flags yet)
    for _ in range(10):
        c.update(np.zeros(3), big, 15.0)
    # saturated positive on roll / negative on pitch: the error may not push further
    assert c.integrator[0] == pytest.approx(i_before[0])
    assert c.integrator[1] == pytest.approx(i_before[1])
    # an error of the other sign is integrated while saturated
    c.update(np.array([8.0, 0.0, 0.0]), big, 15.0)
    assert c.integrator[0] < i_before[0]


def test_attitude_loop_turn_coordination():
    a = PX4AttitudeController({"FW_R_TC": 0.5, "FW_P_TC": 0.4})
    phi, theta, V = math.radians(30.0), math.radians(2.0), 15.0
    sp = a.update(phi, theta, phi, theta, V)  # at the set-points: only the turn remains
    psi_dot = math.tan(phi) * math.cos(theta) * G0 / V
    expected = [
        -math.sin(theta) * psi_dot,
        math.cos(theta) * math.sin(phi) * psi_dot,
        math.cos(phi) * math.cos(theta) * psi_dot,
    ]
    np.testing.assert_allclose(sp, expected, rtol=1e-12)
    # a roll error: rate = error / tc, limited by FW_R_RMAX (70 deg/s)
    assert a.update(0.0, 0.0, math.radians(10.0), 0.0, V)[0] == pytest.approx(math.radians(20.0))
    assert a.update(0.0, 0.0, math.radians(80.0), 0.0, V)[0] == pytest.approx(math.radians(70.0))
    # wings level at the set-point: no yaw rate (the bank is constrained to |roll_sp|)
    assert a.update(math.radians(5.0), 0.0, 0.0, 0.0, V)[2] == pytest.approx(0.0, abs=1e-12)


def test_gyro_low_pass_is_butterworth():
    """DC gain 1; |H| = 1/sqrt(2) at the cutoff (prewarped bilinear Butterworth)."""
    dt, fc = 1.0 / 250.0, 30.0
    g = Gyro(dt, 0.0, fc)
    t = np.arange(4000) * dt
    y = np.array([g.measure(np.array([math.sin(2 * math.pi * fc * ti), 1.0, 0.0])) for ti in t])
    assert y[-1, 1] == pytest.approx(1.0, abs=1e-9)
    amp = np.abs(y[2000:, 0]).max()
    assert amp == pytest.approx(1.0 / math.sqrt(2.0), rel=0.02)
    noisy = Gyro(dt, 0.01, 0.0, seed=3)
    n = np.array([noisy.measure(np.zeros(3)) for _ in range(5000)])
    assert n.std() == pytest.approx(0.01, rel=0.05)
