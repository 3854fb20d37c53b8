"""Synthetic small-UAV linear models for the synthesis tests (and checks of the builder itself).

Typical dimensional derivatives of a 2 m, 2.5 kg drone at 18 m/s (body axes, SI, primed L', N';
AVL control signs: L_delta_a < 0, M_delta_e < 0, N_delta_r > 0).
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from aero.result import LinearModel
from geometry.conventions import G0

V0 = 18.0

DIM: dict[str, float] = {
    # longitudinal
    "X_u": -0.15,
    "X_w": 0.35,
    "Z_u": -1.1,
    "Z_alpha": -180.0,
    "M_u": 0.0,
    "M_alpha": -60.0,
    "M_q": -8.0,
    "Z_q": 0.0,
    "X_delta_e": 0.0,
    "Z_delta_e": -15.0,
    "M_delta_e": -90.0,
    # lateral
    "Y_beta": -9.0,
    "Y_p": 0.0,
    "Y_r": 0.0,
    "L_beta": -20.0,
    "L_p": -15.0,
    "L_r": 3.0,
    "N_beta": 15.0,
    "N_p": -0.6,
    "N_r": -2.0,
    "L_delta_a": -150.0,
    "N_delta_a": 3.0,
    "Y_delta_a": 0.0,
    "L_delta_r": -3.0,
    "N_delta_r": 30.0,
    "Y_delta_r": -5.0,
}


def synthetic_linear(
    dim: dict[str, float] | None = None,
    *,
    airspeed: float = V0,
    control_scale: float = 1.0,
    rudder: bool = True,
) -> LinearModel:
    """A LinearModel with states lon (u, w, q, theta), lat (v, p, r, phi) built from ``dim``.

    ``control_scale`` multiplies every control derivative (control power); ``rudder=False``
    leaves the rudder input out of the lateral model.
    """
    d = dict(DIM)
    d.update(dim or {})
    V = airspeed
    d["Z_w"], d["M_w"] = d["Z_alpha"] / V, d["M_alpha"] / V
    d["Y_v"], d["L_v"], d["N_v"] = d["Y_beta"] / V, d["L_beta"] / V, d["N_beta"] / V
    k = control_scale
    A_lon = np.array(
        [
            [d["X_u"], d["X_w"], 0.0, -G0],
            [d["Z_u"], d["Z_w"], V + d["Z_q"], 0.0],
            [d["M_u"], d["M_w"], d["M_q"], 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ]
    )
    B_lon = k * np.array([[d["X_delta_e"]], [d["Z_delta_e"]], [d["M_delta_e"]], [0.0]])
    A_lat = np.array(
        [
            [d["Y_v"], d["Y_p"], d["Y_r"] - V, G0],
            [d["L_v"], d["L_p"], d["L_r"], 0.0],
            [d["N_v"], d["N_p"], d["N_r"], 0.0],
            [0.0, 1.0, 0.0, 0.0],
        ]
    )
    B_lat = k * np.array(
        [
            [d["Y_delta_a"], d["Y_delta_r"]],
            [d["L_delta_a"], d["L_delta_r"]],
            [d["N_delta_a"], d["N_delta_r"]],
            [0.0, 0.0],
        ]
    )
    lat_inputs: tuple[str, ...] = ("aileron", "rudder")
    if not rudder:
        B_lat, lat_inputs = B_lat[:, :1], ("aileron",)
    lon = control.ss(A_lon, B_lon, np.eye(4), np.zeros((4, 1)))
    lat = control.ss(A_lat, B_lat, np.eye(4), np.zeros((4, B_lat.shape[1])))
    for key in list(d):
        if "delta" in key:
            d[key] *= k
    return LinearModel(
        lon=lon,
        lat=lat,
        lon_inputs=("elevator",),
        lat_inputs=lat_inputs,
        dimensional=d,
        airspeed=V,
        alpha0=0.05,
        theta0=0.05,
    )


MAX_DEFL = {"aileron": 20.0, "elevator": 20.0, "rudder": 25.0}


def test_synthetic_model_is_a_stable_airframe():
    lin = synthetic_linear()
    lon_poles = np.linalg.eigvals(lin.lon.A)
    lat_poles = np.linalg.eigvals(lin.lat.A)
    assert np.all(lon_poles.real < 0)
    # the spiral may be slightly unstable in a real aircraft; this one has every mode stable
    # except possibly a slow spiral (|real| < 0.1 1/s)
    assert np.all((lat_poles.real < 0) | (np.abs(lat_poles) < 0.1))


def test_control_scale_scales_b_only():
    a, b = synthetic_linear(), synthetic_linear(control_scale=2.0)
    assert np.allclose(a.lat.A, b.lat.A) and np.allclose(2 * a.lat.B, b.lat.B)
    assert b.dimensional["L_delta_a"] == pytest.approx(2 * a.dimensional["L_delta_a"])
