"""PI + feed-forward rate-loop gains by pole placement on the reduced plant, and their units.

Control law (PX4 ``fw_rate_control`` at the trim airspeed, where its airspeed scaling is 1)::

    u = FF * rate_cmd + P * e + I * integral(e),   e = rate_cmd - rate,   |u| <= 1

with ``u = 1`` meaning the surface's ``max_deflection``.  Gains are computed first in radians of
(torque-convention) deflection — ``kp_rad`` [rad per rad/s], ``ki_rad`` [rad per rad],
``ff_rad`` [rad per rad/s] — then divided by ``max_deflection`` [rad] to get PX4 units.  Because
the plant input is in the torque convention (:mod:`synth.plants`), the gains are positive; the
AVL sign of the surface (``L_delta_a < 0``, ``M_delta_e < 0``) lives in ``RatePlant.sign`` and in
the autopilot's mixer / servo direction, not in the gains.

Feed-forward: the inverse static gain of the reduced plant, ``FF = d0 / n0``, so that the
feed-forward alone gives the commanded rate in steady state (roll: ``|L_p| / |L_da|``).  Yaw
inverts the zero-sideslip (coordinated-turn) gain, ``FF = |N_r| / |N_dr|``, not the flat-turn
static gain of the Dutch-roll plant (:mod:`synth.plants`).

Pole placement (no actuator, no delay: the reduced plant itself)

* first order ``n0 / (s + d0)``: closed loop ``s^2 + (d0 + n0 kp) s + n0 ki`` ->
  ``kp = (2 zeta wn - d0) / n0`` and ``ki = wn^2 / n0`` (roll: ``d0 = -L_p``, ``n0 = |L_da|``,
  i.e. ``kp = (2 zeta wn + L_p) / |L_da|``, ``ki = wn^2 / |L_da|``).  When ``2 zeta wn <
  |L_p|`` (a well-damped wing whose roll mode is faster than the target) this P would be
  negative: P is set to 0 and the pair is placed at ``wn`` with the airframe's damping
  ``zeta_placed = |L_p| / (2 wn) > zeta`` (reported; the target poles then use it).
* second order ``(n1 s + n0) / (s^2 + d1 s + d0)``: the PI loop is third order,
  ``s^3 + (d1 + n1 kp) s^2 + (d0 + n0 kp + n1 ki) s + n0 ki``.  We place the **dominant pair** at
  ``s^2 + 2 zeta wn s + wn^2`` and let the third pole be real at ``s = -p3``; matching
  coefficients of ``(s^2 + 2 zeta wn s + wn^2)(s + p3)`` is linear in ``(kp, ki, p3)``::

      n1 kp            - p3        = 2 zeta wn - d1
      n0 kp + n1 ki    - 2 zeta wn p3 = wn^2 - d0
               n0 ki   - wn^2 p3   = 0

  The third pole is slow (it sits near the PI zero): the reference-to-rate transfer function is
  ``(n1 s + n0)((FF + kp) s + ki) / closed-loop``, whose zero ``-ki / (FF + kp)`` lies close to
  ``-p3`` and nearly cancels it, so the step response is dominated by the placed pair; the plant
  zero ``-n0/n1`` (the lift / side-force lag) stays.  ``p3`` is reported.

A design is *feasible* when ``kp >= 0``, ``ki > 0`` and (second order) ``p3 > 0``; below a certain
wn the placement needs a negative P (the airframe's own damping is already faster than the
target), which the autopilot does not accept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from synth.plants import RatePlant, SynthError

#: ArduPilot's full servo throw in notional degrees (+-4500 centidegrees).
ARDUPILOT_FULL_THROW_DEG = 45.0
#: K_PX4 = K_AP * PX4_PER_ARDUPILOT (docs/autopilot.md): 57.2958 / 45 = 1.2732.
PX4_PER_ARDUPILOT = math.degrees(1.0) / ARDUPILOT_FULL_THROW_DEG


@dataclass(frozen=True)
class RateGains:
    """PI + FF gains in rad of torque-convention deflection, and where they put the poles."""

    wn: float  # rad/s, target natural frequency of the placed pair
    zeta: float
    kp: float  # rad per rad/s
    ki: float  # rad per rad
    ff: float  # rad per rad/s
    third_pole: float | None = None  # s = -third_pole [1/s], second-order plants only
    zeta_placed: float | None = None  # damping actually placed if above zeta (kp clamped at 0)

    @property
    def feasible(self) -> bool:
        """Positive gains and a stable third pole (what the autopilot can run)."""
        ok = self.kp >= 0.0 and self.ki > 0.0 and np.isfinite(self.kp) and np.isfinite(self.ki)
        return bool(ok and (self.third_pole is None or self.third_pole > 0.0))

    def target_poles(self) -> np.ndarray:
        """The placed closed-loop poles of the reduced plant (pair, then the third if any)."""
        w, z = self.wn, self.zeta if self.zeta_placed is None else self.zeta_placed
        pair = np.roots([1.0, 2.0 * z * w, w * w]).astype(complex)
        extra = [] if self.third_pole is None else [-self.third_pole]
        return np.concatenate([pair, np.asarray(extra, complex)])

    def scaled(self, factor: float) -> RateGains:
        """All three gains times ``factor`` (e.g. ``1 / max_deflection`` for PX4 units)."""
        return RateGains(
            self.wn, self.zeta, self.kp * factor, self.ki * factor, self.ff * factor,
            self.third_pole, self.zeta_placed,
        )  # fmt: skip


def feedforward(plant: RatePlant) -> float:
    """Inverse steady-state gain of the reduced plant [rad per rad/s] (yaw: at zero sideslip)."""
    return 1.0 / plant.ff_gain


def place(plant: RatePlant, wn: float, zeta: float) -> RateGains:
    """PI gains putting the reduced closed loop's (dominant) poles at ``wn`` [rad/s], ``zeta``.

    Always returns the placement (check :attr:`RateGains.feasible`); raises :class:`SynthError`
    only when the equations are singular.
    """
    if not (wn > 0.0 and zeta > 0.0):
        raise SynthError(f"{plant.axis}: wn and zeta must be > 0 (got {wn}, {zeta})")
    ff = feedforward(plant)
    if plant.order == 1:
        n0, d0 = plant.num[0], plant.den[1]
        kp = (2.0 * zeta * wn - d0) / n0
        if kp < 0.0:  # the airframe's own damping exceeds 2 zeta wn: P = 0, more damping
            return RateGains(wn, zeta, 0.0, wn * wn / n0, ff, None, d0 / (2.0 * wn))
        return RateGains(wn, zeta, kp, wn * wn / n0, ff)
    n1, n0 = plant.num
    _, d1, d0 = plant.den
    M = np.array([[n1, 0.0, -1.0], [n0, n1, -2.0 * zeta * wn], [0.0, n0, -wn * wn]])
    rhs = np.array([2.0 * zeta * wn - d1, wn * wn - d0, 0.0])
    try:
        kp, ki, p3 = np.linalg.solve(M, rhs)
    except np.linalg.LinAlgError as e:
        raise SynthError(
            f"{plant.axis}: pole placement singular at wn = {wn:.3g} rad/s, zeta = {zeta:.3g}"
        ) from e
    return RateGains(wn, zeta, float(kp), float(ki), ff, float(p3))


def proportional_wn(plant: RatePlant, zeta: float) -> float:
    """Second-order plant: the wn at which P alone (``ki = 0``, ``p3 = 0``) places the pair at
    ``zeta`` [rad/s], the positive root of ``wn^2 - 2 zeta (n0/n1) wn + n0 d1/n1 - d0 = 0``.

    It is the lower end of the feasible placements (``ki`` grows from 0 above it) and, for the
    Dutch-roll plant, within 0.5-4 % of the airframe's ``sqrt(d0)`` on the reference and
    validation aircraft.  A smooth function of the plant coefficients (the yaw bandwidth rule
    of :mod:`synth.design` scales it)."""
    if plant.order != 2:
        raise SynthError(f"{plant.axis}: proportional_wn needs a second-order plant")
    n1, n0 = plant.num
    _, d1, d0 = plant.den
    a = zeta * n0 / n1
    disc = a * a + d0 - n0 * d1 / n1
    if not (n1 != 0.0 and disc > 0.0):
        raise SynthError(f"{plant.axis}: no P-only placement at zeta = {zeta:g}")
    return float(a + math.sqrt(disc))


def place_many(plant: RatePlant, wns, zeta: float) -> list[RateGains]:
    """``[place(plant, wn, zeta) for wn in wns]``, the second-order placements solved as one
    stack (the same LAPACK solve per wn)."""
    if plant.order == 1 or len(wns) < 2 or not (zeta > 0.0 and all(w > 0.0 for w in wns)):
        return [place(plant, w, zeta) for w in wns]
    ff = feedforward(plant)
    n1, n0 = plant.num
    _, d1, d0 = plant.den
    w = np.asarray(wns, float)
    M = np.zeros((w.size, 3, 3))
    M[:, 0, 0], M[:, 0, 2] = n1, -1.0
    M[:, 1, 0], M[:, 1, 1], M[:, 1, 2] = n0, n1, -2.0 * zeta * w
    M[:, 2, 1], M[:, 2, 2] = n0, -w * w
    rhs = np.stack([2.0 * zeta * w - d1, w * w - d0, np.zeros(w.size)], axis=1)[:, :, None]
    try:
        x = np.linalg.solve(M, rhs)[:, :, 0].tolist()
    except np.linalg.LinAlgError:
        return [place(plant, v, zeta) for v in wns]  # raises for the singular one
    return [RateGains(v, zeta, kp, ki, ff, p3) for v, (kp, ki, p3) in zip(wns, x, strict=True)]


def to_px4(gains: RateGains, max_deflection_rad: float) -> tuple[float, float, float]:
    """``(P, I, FF)`` in PX4 units (normalised output per rad/s, per rad, per rad/s)."""
    if not max_deflection_rad > 0.0:
        raise SynthError(f"max deflection must be > 0 (got {max_deflection_rad} rad)")
    g = gains.scaled(1.0 / max_deflection_rad)
    return g.kp, g.ki, g.ff


def px4_to_ardupilot(k_px4: float) -> float:
    """ArduPilot ``*_RATE_P/I/FF`` from the PX4 ``FW_*R_P/I/FF`` gain (same for all three).

    ArduPilot's output is in notional degrees with 45 deg = full throw; PX4's is normalised.
    With ``SCALING_SPEED = FW_AIRSPD_TRIM``: ``K_AP = K_PX4 * 45 / 57.2958``.
    """
    return k_px4 / PX4_PER_ARDUPILOT


def ardupilot_to_px4(k_ap: float) -> float:
    """Inverse of :func:`px4_to_ardupilot`: ``K_PX4 = K_AP * 57.2958 / 45``."""
    return k_ap * PX4_PER_ARDUPILOT
