"""Gain units: radians of deflection, PX4's normalised output, ArduPilot's notional degrees.

Control law (PX4 ``fw_rate_control`` at the trim airspeed, where its airspeed scaling is 1)::

    u = FF * rate_cmd + P * e + I * integral(e),   e = rate_cmd - rate,   |u| <= 1

with ``u = 1`` meaning the surface's ``max_deflection``.  The synthesis works in radians of
(torque-convention) deflection -- ``kp_rad`` [rad per rad/s], ``ki_rad`` [rad per rad],
``ff_rad`` [rad per rad/s] -- and divides by ``max_deflection`` [rad] for PX4 units.  Because
the plant input is in the torque convention (:mod:`synth.plants`), the gains are positive; the
AVL sign of the surface lives in ``RatePlant.sign`` and in the autopilot's mixer / servo
direction, not in the gains.

ArduPilot (``AP_FW_Controller::_get_rate_out``) runs the PID in radians, converts P, I and D to
degrees (x 57.2958), adds ``FF * rate_deg``, and outputs notional degrees with 45 deg = full
throw.  With ``SCALING_SPEED = FW_AIRSPD_TRIM``: ``K_PX4 = K_AP * 57.2958 / 45`` for P, I and FF
alike (derived from the two control laws, not flight-verified).
"""

from __future__ import annotations

import math

#: ArduPilot's full servo throw in notional degrees (+-4500 centidegrees).
ARDUPILOT_FULL_THROW_DEG = 45.0
#: K_PX4 = K_AP * PX4_PER_ARDUPILOT: 57.2958 / 45 = 1.2732.
PX4_PER_ARDUPILOT = math.degrees(1.0) / ARDUPILOT_FULL_THROW_DEG


def px4_to_ardupilot(k_px4: float) -> float:
    """ArduPilot ``*_RATE_P/I/FF`` from the PX4 ``FW_*R_P/I/FF`` gain (same for all three)."""
    return k_px4 / PX4_PER_ARDUPILOT


def ardupilot_to_px4(k_ap: float) -> float:
    """Inverse of :func:`px4_to_ardupilot`: ``K_PX4 = K_AP * 57.2958 / 45``."""
    return k_ap * PX4_PER_ARDUPILOT
