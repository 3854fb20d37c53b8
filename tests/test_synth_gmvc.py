"""PX4's autotune law (synth.gmvc): the GMVC PID on PX4's own unit-test vector, the ARX
identification on a plant whose discrete model is exactly ARX(2, 3, delay 1), and the law's
result on the reference aircraft."""

from __future__ import annotations

import math

import numpy as np
import pytest

from synth import gmvc
from synth import loops as L


def test_gmvc_matches_px4_unit_test_vector():
    # PX4 src/lib/pid_design/pid_design_test.cpp: kc 0.129, ki 11.911, kd 0.0463
    kc, ki, kd = gmvc.compute_pid_gmvc(
        (0.0098, -0.162, 0.147), (1.0, -1.814, 0.822), 0.004, 0.1, 1.0, 0.5
    )
    assert kc == pytest.approx(0.129, abs=5e-4)
    assert ki == pytest.approx(11.911, abs=5e-3)
    assert kd == pytest.approx(0.0463, abs=5e-5)
    # PX4's autotune applies the integral divided by 5: FW_RR_I = kc * ki / 5
    assert kc * ki / gmvc.INTEGRAL_DIVISOR == pytest.approx(0.129 * 11.911 / 5, rel=5e-3)


def test_arx_identification_recovers_an_exact_arx_plant():
    """A first-order roll mode behind a first-order servo, sampled with ZOH and one sample of
    computation delay, is exactly an ARX model with 2 poles and delayed numerator terms: the
    fit must reproduce its frequency response and static gain."""
    Lp, Lda, tau, Ts = -12.0, 80.0, 0.05, 0.004
    p = L.discretize(L.Airframe(np.array([[Lp]]), np.array([[Lda]]), (0,)), tau, Ts, 0.0)
    limit = math.radians(20)
    num, den = gmvc.identify_arx(p, 0, limit, "roll")
    w = np.geomspace(0.5, 300, 40)
    z = np.exp(1j * w * Ts)
    fit = (num[0] / z + num[1] / z**2 + num[2] / z**3) / (1 + den[1] / z + den[2] / z**2)
    # truth: u (normalised) -> one sample delay -> ZOH plant+servo -> p
    truth = np.array([np.linalg.solve(zz * np.eye(2) - p.Phi, p.Gamma[:, 0])[0] for zz in z])
    truth = truth * limit / z
    assert np.allclose(fit, truth, rtol=1e-6, atol=1e-9)
    kff = (1 + den[1] + den[2]) / sum(num)
    assert kff == pytest.approx(-Lp / (Lda * limit), rel=1e-6)  # inverse static gain


def test_autotune_sanity_gate_and_units():
    Lp, Lda = -12.0, 80.0
    p = L.discretize(L.Airframe(np.array([[Lp]]), np.array([[Lda]]), (0,)), 0.05, 0.004, 0.0)
    at = gmvc.autotune(p, 0, math.radians(20), "roll")
    assert at.sane
    assert at.P == at.kc and at.FF == at.kff
    assert at.I == pytest.approx(at.kc * at.ki / 5)
    # the design's numbers come from the PID formula on the normalised model
    kc, ki, _ = gmvc.compute_pid_gmvc(
        np.asarray(at.num) * at.kff, at.den, 0.004, gmvc.SIGMA, gmvc.DELTA, gmvc.LAMBDA
    )
    assert (kc, ki) == pytest.approx((at.kc, at.ki))
