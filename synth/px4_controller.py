"""PX4's fixed-wing rate and attitude controllers as PX4 flies them, in plain numpy.

Rate loop (``fw_rate_control``: ``FixedwingRateControl.cpp`` with ``lib/rate_control``), per
axis, every sample ``dt``::

    s   = FW_AIRSPD_TRIM / clamp(V, FW_AIRSPD_STALL, FW_AIRSPD_MAX)   (1 if FW_ARSP_SCALE_EN = 0)
    e   = rate_sp - rate
    u   = s^2 (P e + I_state) + s FF rate_sp + trim,   clipped to [-1, 1]
    I_state += i_factor I e dt,   clamped to +-IMAX

where the integrator uses the rate error of the *current* sample after computing the output
(PX4 updates it after the torque), ``i_factor = max(0, 1 - (e / 400 deg/s)^2)``, and while the
previous output was saturated in one direction the error may only drive the integrator back
(PX4's allocator saturation flags; here the clip of the output, or flags the caller sets from
its surfaces).  ``D`` is supported (``FW_*R_D`` with the measured angular acceleration) but our
synthesis sets none.  Output: PX4's ``vehicle_torque_setpoint`` (positive = positive body
moment, :mod:`geometry.conventions`).

Attitude loop (``fw_att_control``, ``ecl_{roll,pitch,yaw}_controller``): Euler-rate set-points
``(phi_sp - phi) / FW_R_TC``, ``(theta_sp - theta) / FW_P_TC`` and the coordinated-turn yaw rate
``tan(phi_c) cos(theta) g / V`` (``phi_c`` = roll clamped to +-80 deg and to +-|phi_sp|), turned
into body rates by the Euler-rate Jacobian and limited by ``FW_R_RMAX``, ``FW_P_RMAX_POS/NEG``,
``FW_Y_RMAX``.

Gyro (optional): white noise of ``noise`` [rad/s] standard deviation, then PX4's second-order
Butterworth low pass (``IMU_GYRO_CUTOFF``, ``math::LowPassFilter2p``) at the loop rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from geometry.conventions import G0

AXES = ("roll", "pitch", "yaw")
PREFIX = {"roll": "FW_RR", "pitch": "FW_PR", "yaw": "FW_YR"}
#: PX4 defaults of the parameters the synthesis does not export.
PX4_DEFAULTS: dict[str, float] = {
    "FW_ARSP_SCALE_EN": 1.0,
    "FW_R_TC": 0.4,
    "FW_P_TC": 0.4,
    "FW_R_RMAX": 70.0,  # deg/s
    "FW_P_RMAX_POS": 60.0,
    "FW_P_RMAX_NEG": 60.0,
    "FW_Y_RMAX": 50.0,
    "IMU_GYRO_CUTOFF": 40.0,  # Hz
}
I_FACTOR_RATE = math.radians(400.0)  # rad/s, lib/rate_control's I-gain reduction scale


@dataclass
class PX4RateController:
    """The three rate loops of ``fw_rate_control`` (see module docstring).

    ``params`` as in a PX4 parameter file: ``FW_{RR,PR,YR}_{P,I,D,FF,IMAX}``,
    ``FW_AIRSPD_TRIM``, optional ``FW_AIRSPD_STALL`` / ``FW_AIRSPD_MIN`` / ``FW_AIRSPD_MAX``,
    ``FW_ARSP_SCALE_EN``; missing rate gains are 0 (that axis only passes its trim).
    ``trim`` [-1, 1] per axis (``TRIM_ROLL`` ...)."""

    params: dict[str, float]
    dt: float = 1.0 / 250.0
    trim: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        p = {**PX4_DEFAULTS, **self.params}
        self.gain = {
            k: np.array([float(p.get(f"{PREFIX[a]}_{k}", 0.0)) for a in AXES])
            for k in ("P", "I", "D", "FF", "IMAX")
        }
        self.v_trim = float(p["FW_AIRSPD_TRIM"])
        self.v_min = float(p.get("FW_AIRSPD_STALL", p.get("FW_AIRSPD_MIN", 0.5 * self.v_trim)))
        self.v_max = float(p.get("FW_AIRSPD_MAX", 2.0 * self.v_trim))
        self.scale_enabled = bool(p["FW_ARSP_SCALE_EN"])
        self.trim = np.asarray(self.trim, float).copy()
        self.reset()

    def reset(self) -> None:
        """Zero the integrators and the saturation flags."""
        self.integrator = np.zeros(3)
        self.sat_pos = np.zeros(3, bool)
        self.sat_neg = np.zeros(3, bool)
        self.unclipped = np.zeros(3)

    def scaling(self, airspeed: float) -> float:
        """``s = FW_AIRSPD_TRIM / V`` with V clamped to the airspeed range."""
        if not self.scale_enabled or not np.isfinite(airspeed):
            return 1.0
        return self.v_trim / min(max(airspeed, self.v_min), self.v_max)

    def set_saturation(self, positive, negative) -> None:
        """Saturation flags for the next integrator update (PX4: the allocator's unallocated
        torque); by default :meth:`update` sets them from its own output clip."""
        self.sat_pos = np.asarray(positive, bool)
        self.sat_neg = np.asarray(negative, bool)

    def update(self, rate, rate_sp, airspeed: float, angular_accel=None) -> np.ndarray:
        """Torque set-point (3,) in [-1, 1] from body rates and set-points [rad/s]."""
        rate = np.asarray(rate, float)
        rate_sp = np.asarray(rate_sp, float)
        s = self.scaling(airspeed)
        g = self.gain
        e = rate_sp - rate
        acc = np.zeros(3) if angular_accel is None else np.asarray(angular_accel, float)
        torque = g["P"] * e + self.integrator - g["D"] * acc + (g["FF"] / s) * rate_sp
        # integral after the output, with the flags of the previous sample (as PX4)
        ei = np.where(self.sat_pos, np.minimum(e, 0.0), e)
        ei = np.where(self.sat_neg, np.maximum(ei, 0.0), ei)
        i_factor = np.maximum(0.0, 1.0 - (ei / I_FACTOR_RATE) ** 2)
        self.integrator = np.clip(
            self.integrator + i_factor * g["I"] * ei * self.dt, -g["IMAX"], g["IMAX"]
        )
        u = torque * s * s + self.trim
        self.unclipped = u
        out = np.clip(u, -1.0, 1.0)
        self.sat_pos, self.sat_neg = u >= 1.0, u <= -1.0
        return out


@dataclass
class PX4AttitudeController:
    """``fw_att_control``'s attitude -> body-rate set-points with turn coordination."""

    params: dict[str, float] = field(default_factory=dict)

    def __post_init__(self):
        p = {**PX4_DEFAULTS, **self.params}
        self.r_tc, self.p_tc = float(p["FW_R_TC"]), float(p["FW_P_TC"])
        self.r_max = math.radians(p["FW_R_RMAX"])
        self.p_max_pos = math.radians(p["FW_P_RMAX_POS"])
        self.p_max_neg = math.radians(p["FW_P_RMAX_NEG"])
        self.y_max = math.radians(p["FW_Y_RMAX"])
        self.v_min = float(p.get("FW_AIRSPD_STALL", p.get("FW_AIRSPD_MIN", 1.0)))

    def update(
        self, roll: float, pitch: float, roll_sp: float, pitch_sp: float, airspeed: float
    ) -> np.ndarray:
        """Body-rate set-points (3,) [rad/s] from attitude and set-points [rad]."""
        roll_rate = (roll_sp - roll) / self.r_tc
        pitch_rate = (pitch_sp - pitch) / self.p_tc
        if abs(roll) < math.pi / 2:
            rc = min(max(roll, -math.radians(80.0)), math.radians(80.0))
            rc = min(max(rc, -abs(roll_sp)), abs(roll_sp))
            yaw_rate = math.tan(rc) * math.cos(pitch) * G0 / max(airspeed, self.v_min)
        else:  # inverted: no coordination term
            yaw_rate = 0.0
        p = roll_rate - math.sin(pitch) * yaw_rate
        q = math.cos(roll) * pitch_rate + math.cos(pitch) * math.sin(roll) * yaw_rate
        r = -math.sin(roll) * pitch_rate + math.cos(roll) * math.cos(pitch) * yaw_rate
        return np.array(
            [
                min(max(p, -self.r_max), self.r_max),
                min(max(q, -self.p_max_neg), self.p_max_pos),
                min(max(r, -self.y_max), self.y_max),
            ]
        )


@dataclass
class Gyro:
    """Measured body rates: true rates + white noise [rad/s], then PX4's 2-pole Butterworth
    low pass at ``cutoff_hz`` (0: none), sampled at ``1/dt``."""

    dt: float = 1.0 / 250.0
    noise: float = 0.0
    cutoff_hz: float = 0.0
    seed: int = 0

    def __post_init__(self):
        self.rng = np.random.default_rng(self.seed)
        self.on = 0.0 < self.cutoff_hz < 0.5 / self.dt
        if self.on:  # math::LowPassFilter2p::set_cutoff_frequency
            fr = (1.0 / self.dt) / self.cutoff_hz
            ohm = math.tan(math.pi / fr)
            c = 1.0 + 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm
            self.b = np.array([ohm * ohm / c, 2.0 * ohm * ohm / c, ohm * ohm / c])
            a2 = (1.0 - 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm) / c
            self.a = np.array([2.0 * (ohm * ohm - 1.0) / c, a2])
        self.d1 = self.d2 = None

    def measure(self, rate) -> np.ndarray:
        x = np.asarray(rate, float)
        if self.noise > 0:
            x = x + self.rng.normal(0.0, self.noise, x.shape)
        if not self.on:
            return x
        if self.d1 is None:  # start at steady state (LowPassFilter2p::reset)
            self.d1 = self.d2 = x / (1.0 + self.a.sum())
        d0 = x - self.a[0] * self.d1 - self.a[1] * self.d2
        y = self.b[0] * d0 + self.b[1] * self.d1 + self.b[2] * self.d2
        self.d2, self.d1 = self.d1, d0
        return y
