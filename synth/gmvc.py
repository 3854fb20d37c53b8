"""PX4's fixed-wing autotune law (``fw_autotune_attitude_control``), as a second design law.

In flight, PX4 identifies per axis a discrete ARX model from the normalised actuator command
``u`` (torque set-point, 1 = full throw) to the body rate [rad/s], with two poles, two zeros
and one sample of delay::

    y[k] = -a1 y[k-1] - a2 y[k-2] + b0 u[k-1] + b1 u[k-2] + b2 u[k-3]

(recursive least squares, converged), and then designs:

* ``kff = (1 + a1 + a2) / (b0 + b1 + b2)`` (inverse static gain) -> ``FW_xR_FF``;
* ``(kc, ki, kd) = compute_pid_gmvc(kff * num, den, Ts, sigma=0.2 s, delta=0, lambda=0.4)``
  -> ``FW_xR_P = kc`` and ``FW_xR_I = kc * ki / 5`` (PX4's extra heuristic on the integral);
* sanity gate: ``0 < kc < 4``, ``0 < kc ki / 5 < 10``, ``0 < kff < 2``.

:func:`compute_pid_gmvc` is the generalised-minimum-variance PID of Yamamoto, Fujii and Kaneda
(1998), written from the paper: the closed-loop polynomial ``P = 1 + p1 z^-1 + p2 z^-2`` from
the rise-time parameter ``sigma`` [s] and the damping parameter ``delta`` (``rho = Ts/sigma``,
``mu = 0.25 (1 - delta) + 0.51 delta``, ``p1 = -2 exp(-rho/2mu) cos(sqrt(4mu - 1) rho/2mu)``,
``p2 = exp(-rho/mu)``); the Diophantine identity ``P = Delta A E + z^-2 F`` with ``E = 1 + e1
z^-1`` (two-step prediction: the model's delay plus the hold); ``nu = E(1) B(1) + lambda``;
``kc = -(f1 + 2 f2)/nu``, ``ki = F(1)/(nu kc Ts)`` [1/s] and ``kd = f2 Ts/(nu kc)`` [s]
(``kc (1 + ki/s + kd s)``).  PX4's unit-test vector (num (0.0098, -0.162, 0.147), den
(1, -1.814, 0.822), Ts 4 ms, sigma 0.1, delta 1, lambda 0.5) gives kc 0.129, ki 11.91, kd 0.0463
(``tests/test_synth_gmvc.py``).

:func:`identify_arx` plays the identification PX4 runs in flight on our discretised model (servo,
delay, sample time): the PX4 identification signal (alternating rate steps) flown in closed
loop with PX4's default gains, and the least-squares ARX fit of the recorded command and rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from synth import loops as _loops

#: PX4's design parameters (fw_autotune_attitude_control.cpp).
SIGMA = 0.2  # s
DELTA = 0.0
LAMBDA = 0.4
INTEGRAL_DIVISOR = 5.0
#: PX4's defaults for the identification flight (FW_RR_P/I/FF; normalised units).
PX4_DEFAULT_GAINS = {"roll": (0.05, 0.1, 0.5), "pitch": (0.08, 0.1, 0.5), "yaw": (0.05, 0.1, 0.3)}
#: FW_AT_SYSID_AMP default [rad/s] and identification length [s].
SYSID_AMPLITUDE = 0.1  # rad/s (about 6 deg/s)
SYSID_SECONDS = 6.0


def compute_pid_gmvc(
    num, den, dt: float, sigma: float, delta: float, lam: float
) -> tuple[float, float, float]:
    """GMVC PID gains ``(kc, ki [1/s], kd [s])`` of the model ``num / den`` in ``z^-1`` with one
    extra sample of delay (module docstring)."""
    b = np.asarray(num, float)
    a1, a2 = float(den[1]), float(den[2])
    rho = dt / sigma
    mu = 0.25 * (1.0 - delta) + 0.51 * delta
    p1 = -2.0 * math.exp(-rho / (2.0 * mu)) * math.cos(math.sqrt(4.0 * mu - 1.0) * rho / (2.0 * mu))
    p2 = math.exp(-rho / mu)
    # Delta A = 1 + al1 z^-1 + al2 z^-2 + al3 z^-3
    al1, al2, al3 = a1 - 1.0, a2 - a1, -a2
    e1 = p1 - al1
    f0 = p2 - al2 - e1 * al1
    f1 = -(al3 + e1 * al2)
    f2 = -e1 * al3
    nu = (1.0 + e1) * float(b.sum()) + lam
    kc = -(f1 + 2.0 * f2) / nu
    ki = (f0 + f1 + f2) / (nu * kc * dt)
    kd = f2 * dt / (nu * kc)
    return float(kc), float(ki), float(kd)


@dataclass(frozen=True)
class Autotune:
    """PX4 autotune's result for one axis (PX4 normalised units)."""

    num: tuple[float, float, float]
    den: tuple[float, float, float]
    kff: float
    kc: float
    ki: float  # 1/s, from compute_pid_gmvc
    kd: float  # s (not used: the fixed-wing rate loop has no D)
    P: float  # = kc
    I: float  # = kc ki / INTEGRAL_DIVISOR
    FF: float  # = kff
    sane: bool  # PX4's gate: 0 < P < 4, 0 < I < 10, 0 < FF < 2


def identify_arx(plant: _loops.DiscretePlant, j: int, limit: float, axis: str):
    """ARX(2, 3, delay 1) ``(num, den)`` from normalised command to rate of loop ``j`` of
    ``plant`` (nominal model), identified as PX4 does in flight: closed loop with PX4's default
    gains, the identification signal (rate steps of :data:`SYSID_AMPLITUDE`, PX4's shortening
    pattern) on the set-point, least squares on the recorded ``u`` and rate."""
    P, I, FF = PX4_DEFAULT_GAINS[axis]
    m = plant.n_inputs
    ff, kp, ki = np.zeros((1, m)), np.zeros((1, m)), np.zeros((1, m))
    ff[0, j], kp[0, j], ki[0, j] = FF * limit, P * limit, I * limit
    cl = _loops.closed_loop(plant, ff, kp, ki)
    Ts = plant.sample_time
    n = int(SYSID_SECONDS / Ts)
    w = np.zeros((n, 2 * m))
    w[:, j] = _sysid_signal(n, Ts) * SYSID_AMPLITUDE
    ns, L, _ = _loops._layout(plant)
    A, B = cl.A[0], cl.B[0]
    z = np.zeros(A.shape[0])
    u = np.empty(n)
    y = np.empty(n)
    d0 = ns + j * L
    for k in range(n):
        y[k] = z[plant.rate_index[j]]
        znext = A @ z + B @ w[k]
        u[k] = znext[d0] / limit  # the command computed at k (normalised, torque convention)
        z = znext
    # y[k] = -a1 y[k-1] - a2 y[k-2] + b0 u[k-1] + b1 u[k-2] + b2 u[k-3]
    k = np.arange(3, n)
    X = np.column_stack([-y[k - 1], -y[k - 2], u[k - 1], u[k - 2], u[k - 3]])
    theta, *_ = np.linalg.lstsq(X, y[k], rcond=None)
    a1, a2, b0, b1, b2 = (float(v) for v in theta)
    return (b0, b1, b2), (1.0, a1, a2)


def _sysid_signal(n: int, Ts: float) -> np.ndarray:
    """PX4's identification signal: a square wave whose half period starts at 10 publishing
    steps and shrinks by one after each toggle down to 1, then restarts at 5 (100 ms steps)."""
    out = np.zeros(n)
    per = max(1, int(round(0.1 / Ts)))  # publishing interval (100 ms) in samples
    sign, counter, max_steps = 1.0, 5, 10
    level = 0.0
    for k in range(n):
        if k % per == 0:
            if counter > max_steps:
                sign = 0.0 if sign == 1.0 else 1.0
                counter = 0
                max_steps = max_steps - 1 if max_steps > 1 else 5
            counter += 1
            level = sign
        out[k] = level
    return out - out.mean()


def autotune(plant: _loops.DiscretePlant, j: int, limit: float, axis: str) -> Autotune:
    """PX4's autotune law on loop ``j`` of ``plant`` (module docstring)."""
    num, den = identify_arx(plant, j, limit, axis)
    kff = (1.0 + den[1] + den[2]) / sum(num)
    kc, ki, kd = compute_pid_gmvc(
        np.asarray(num) * kff, den, plant.sample_time, SIGMA, DELTA, LAMBDA
    )
    P, I, FF = kc, kc * ki / INTEGRAL_DIVISOR, kff
    sane = 0 < P < 4 and 0 < I < 10 and 0 < FF < 2
    return Autotune(num, den, kff, kc, ki, kd, P, I, FF, bool(sane))
