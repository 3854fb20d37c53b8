"""Level-flight trim: angle of attack and pitch control for force and moment equilibrium.

The evaluator (a 3D model with ``evaluate(vel, omega, controls)``) gives the aerodynamic force
and moment about the CG in body axes.  Level, unaccelerated flight at airspeed ``V``: body
velocity ``(V cos a, 0, V sin a)``, pitch attitude ``theta = a``, no rates.  Thrust ``T`` is
assumed along body ``x`` through the CG and set to balance drag, so the three equations are

    Z_aero + W cos a = 0,   M_aero = 0,   T = W sin a - X_aero

(equivalently ``L + T sin a = W``, i.e. ``L = W`` to within ``D tan a``, ~0.5 % of ``W``; the
trim is an exact equilibrium of the 6-DOF equations the linear model is built from).  Newton
iterations in ``(a, delta_e)`` with a forward-difference Jacobian from one batched evaluation
(3 states) per iteration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aero.errors import AeroError
from geometry.conventions import G0

PITCH_INPUT = "elevator"


@dataclass(frozen=True)
class TrimPoint:
    """Raw trim solution (SI, rad)."""

    alpha: float
    controls: np.ndarray  # (K,) rad, in model.inputs order
    thrust: float  # N
    force: np.ndarray  # (3,) aero force at trim, body axes [N]
    moment: np.ndarray  # (3,) [N m]
    iterations: int
    residual: np.ndarray  # (2,) [N, N m]
    # the evaluation at trim (Loads; per-strip arrays with trim(detail=True)): the analysis
    # needs the strip loads there and the state is the same, so it is not evaluated twice
    loads: object = None


def body_velocity(airspeed: float, alpha, beta=0.0) -> np.ndarray:
    """Body-axis velocity for angles of attack and sideslip.

    Parameters
    ----------
    airspeed : float
        [m/s].
    alpha : float or array_like
        Angle(s) of attack [rad], shape (B,) or scalar.
    beta : float or array_like
        Sideslip [rad], broadcast to ``alpha``.

    Returns
    -------
    ndarray
        (B, 3) velocity of the aircraft through the air, body axes [m/s].
    """
    a = np.atleast_1d(np.asarray(alpha, float))
    b = np.broadcast_to(np.asarray(beta, float), a.shape)
    return airspeed * np.stack([np.cos(a) * np.cos(b), np.sin(b), np.sin(a) * np.cos(b)], axis=1)


def trim(
    model,
    airspeed: float,
    mass: float,
    chord: float,
    max_deflection: float | None = None,
    alpha_guess: float = 0.05,
    tol: float = 1e-9,
    max_iter: int = 25,
    control: str = "elevator",
    remedies: tuple[str, str] = ("", ""),
    detail: bool = False,
) -> TrimPoint:
    """Solve level-flight trim: lift equals weight and the pitching moment is zero.

    Newton iteration on (alpha, pitch control); thrust along body x balances drag.

    Parameters
    ----------
    model : CoupledModel or ClassicModel
        The strip model: ``evaluate(vel, omega, controls)``, ``inputs``, ``density``.
    airspeed : float
        [m/s].
    mass : float
        [kg].
    chord : float
        Reference chord [m] (scales the moment residual).
    max_deflection : float, optional
        Travel of the pitch control [rad]; None: no limit.
    alpha_guess : float
        Starting angle of attack [rad].
    tol : float
        Residual tolerance, relative to the weight (and weight x chord).
    max_iter : int
        Newton iterations at most.
    control : str
        How the message names the pitch control ("elevator", "elevon", "ruddervator").
    remedies : (str, str)
        Appended to the message when the trim needs trailing edges up (index 0) or down
        (index 1).
    detail : bool
        The final evaluation (kept as ``TrimPoint.loads``) with the per-strip arrays.

    Returns
    -------
    TrimPoint
        alpha [rad], controls [rad] in ``model.inputs`` order, thrust [N], force [N] and moment
        [N m] at trim (body axes), iterations, residual.

    Raises
    ------
    AeroError
        No pitch control, no convergence, or a deflection beyond ``max_deflection`` (with the
        shortfall in the message).
    """
    if PITCH_INPUT not in model.inputs:
        raise AeroError("no pitch control: no elevator, elevon or ruddervator on the aircraft")
    k = model.inputs.index(PITCH_INPUT)
    nk = len(model.inputs)
    w = mass * G0
    x = np.array([alpha_guess, 0.0])
    h = 1e-5
    scale = np.array([w, w * chord])  # residuals made dimensionless
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007
        alphas = np.array([x[0], x[0] + h, x[0]])
        ctl = np.zeros((3, nk))
        ctl[:, k] = [x[1], x[1], x[1] + h]
        ld = model.evaluate(body_velocity(airspeed, alphas), np.zeros((3, 3)), ctl)
        r = np.stack([ld.force[:, 2] + w * np.cos(alphas), ld.moment[:, 1]], axis=1) / scale
        jac = np.stack([(r[1] - r[0]) / h, (r[2] - r[0]) / h], axis=1)
        try:
            dx = -np.linalg.solve(jac, r[0])
        except np.linalg.LinAlgError as exc:
            raise AeroError("trim failed: the pitch control has no pitching-moment effect") from exc
        dx = np.clip(dx, -0.2, 0.2)  # damp wild first steps (rad)
        x = x + dx
        if np.max(np.abs(dx)) < 1e-7 or np.max(np.abs(r[0])) < tol:  # next residual ~1e-11
            break
        if abs(x[0]) > 1.0 or abs(x[1]) > 1.5:
            break
    ctl = np.zeros((1, nk))
    ctl[0, k] = x[1]
    ld = model.evaluate(body_velocity(airspeed, x[0]), np.zeros((1, 3)), ctl, detail=detail)
    res = np.array([ld.force[0, 2] + w * np.cos(x[0]), ld.moment[0, 1]])
    if not np.all(np.abs(res / scale) < 1e-6):
        raise AeroError(
            f"no level-flight trim found at {airspeed:.1f} m/s (last alpha "
            f"{np.degrees(x[0]):.1f} deg, elevator {np.degrees(x[1]):.1f} deg)"
        )
    if max_deflection is not None and abs(x[1]) > max_deflection:
        up = x[1] < 0  # conventions: positive pitch input = trailing edges down
        fix = remedies[0 if up else 1]
        raise AeroError(
            f"untrimmable at {airspeed:.1f} m/s: needs {np.degrees(x[1]):+.1f} deg of {control}, "
            f"limit +-{np.degrees(max_deflection):.1f} deg (trailing edges "
            f"{'up: more nose-up' if up else 'down: more nose-down'} moment than the {control} "
            f"can give)" + (f"; usual remedies: {fix}" if fix else "")
        )
    thrust = w * np.sin(x[0]) - ld.force[0, 0]
    return TrimPoint(float(x[0]), ctl[0], float(thrust), ld.force[0], ld.moment[0], it, res, ld)
