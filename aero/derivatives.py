"""Stability and control derivatives about trim, by central differences in one batched call.

Reported in AVL's convention (:mod:`geometry.conventions`): coefficients in the stability axes
of each evaluated state (so ``CL`` is always the lift normal to that state's velocity, like
AVL's alpha derivatives; beta and rate perturbations keep the trim's stability axes), per
radian, rates normalised ``p b/2V, q c/2V, r b/2V`` about the stability axes, controls per
radian of the input.  Keys ``<coef>_<var>`` for coef in CL, CD, CY, Cl, Cm, Cn and var in
u, alpha, beta, p, q, r, delta_a, delta_e, delta_r, delta_f (those present): all of
``aero.result.DERIVATIVE_KEYS`` plus every cross term.  ``*_u`` are per ``u/V`` with the
coefficient referenced to the perturbed state's own dynamic pressure (zero at Mach 0 for a
linear model; the dimensional ``X_u`` etc. of :mod:`aero.linear` carry the ``2 C0`` terms).

Steps (``STEPS``): 1e-3 rad / 1e-3 of normalised rate / 1e-3 of u/V: the central-difference
truncation error is O(h^2) ~ 1e-6 relative, round-off ~1e-13/h;
``tests/test_aero_core.py::test_finite_difference_step_is_verified`` checks the values stable to
< 1e-3 relative over steps of 1e-4 .. 1e-2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aero.forces import Loads
from geometry.aircraft import Reference
from geometry.conventions import body_to_stability

COEFS: tuple[str, ...] = ("CL", "CD", "CY", "Cl", "Cm", "Cn")
VARS: tuple[str, ...] = ("u", "alpha", "beta", "p", "q", "r")
INPUT_SUFFIX = {"aileron": "delta_a", "elevator": "delta_e", "rudder": "delta_r", "flap": "delta_f"}
STEPS = {"u": 1e-3, "alpha": 1e-3, "beta": 1e-3, "p": 1e-3, "q": 1e-3, "r": 1e-3, "control": 1e-3}


@dataclass(frozen=True)
class StateBatch:
    """Flight states to evaluate, (B,3) (B,3) (B,K), and what each pair of rows perturbs."""

    vel: np.ndarray
    omega: np.ndarray
    controls: np.ndarray
    names: tuple[str, ...]  # derivative variable of each +/- pair (rows 1+2i, 2+2i)
    steps: np.ndarray  # step of each variable (units of the variable)


def derivative_states(
    airspeed: float,
    alpha0: float,
    controls0: np.ndarray,
    inputs: tuple[str, ...],
    ref: Reference,
    scale: float = 1.0,
) -> StateBatch:
    """The batch of states the derivatives are differenced from.

    Row 0 the trim, then +/- pairs for u, alpha, beta, p, q, r and every input, then the
    ``alpha = 0``, zero-control state (for CL_0, Cm_0, CD_0).

    Parameters
    ----------
    airspeed : float
        [m/s].
    alpha0 : float
        Trim angle of attack [rad].
    controls0 : ndarray
        (K,) trim control inputs [rad].
    inputs : tuple of str
        The model's control inputs, in ``controls0`` order.
    ref : Reference
        Reference S [m^2], b [m], c [m] (normalise the rates).
    scale : float
        Multiplies every step (:data:`STEPS`).

    Returns
    -------
    StateBatch
        Body-axis velocities [m/s], rates [rad/s], controls [rad], the variable names and steps.
    """
    V = airspeed
    names = list(VARS) + [INPUT_SUFFIX.get(k, k) for k in inputs]
    steps = np.array([STEPS[v] for v in VARS] + [STEPS["control"]] * len(inputs)) * scale
    n = len(names)
    nb = 2 + 2 * n
    uvw = np.zeros((nb, 3))
    omega = np.zeros((nb, 3))
    ctl = np.tile(np.asarray(controls0, float), (nb, 1))
    speed = np.full(nb, V)
    alpha = np.full(nb, alpha0)
    beta = np.zeros(nb)
    rates_s = np.zeros((nb, 3))  # stability-axis p, q, r [rad/s]
    rate_scale = (2 * V / ref.b, 2 * V / ref.c, 2 * V / ref.b)
    for i, (name, h) in enumerate(zip(names, steps, strict=True)):
        for sgn, row in ((1.0, 1 + 2 * i), (-1.0, 2 + 2 * i)):
            if name == "u":
                speed[row] = V * (1 + sgn * h)
            elif name == "alpha":
                alpha[row] = alpha0 + sgn * h
            elif name == "beta":
                beta[row] = sgn * h
            elif name in ("p", "q", "r"):
                j = "pqr".index(name)
                rates_s[row, j] = sgn * h * rate_scale[j]
            else:
                ctl[row, i - len(VARS)] += sgn * h
    alpha[-1] = 0.0
    ctl[-1] = 0.0
    uvw[:, 0] = speed * np.cos(alpha) * np.cos(beta)
    uvw[:, 1] = speed * np.sin(beta)
    uvw[:, 2] = speed * np.sin(alpha) * np.cos(beta)
    s2b = body_to_stability(alpha0).T  # stability -> body
    omega = rates_s @ s2b.T
    return StateBatch(uvw, omega, ctl, tuple(names), steps)


def coefficients(
    loads: Loads, vel: np.ndarray, density: float, ref: Reference
) -> dict[str, np.ndarray]:
    """Force and moment coefficients of each state, in its own stability axes.

    Parameters
    ----------
    loads : Loads
        Forces [N] and moments about the CG [N m], body axes, (B, 3).
    vel : ndarray
        (B, 3) body-axis velocities [m/s] of the states (each with its own dynamic pressure).
    density : float
        [kg/m^3].
    ref : Reference
        S [m^2], b [m], c [m].

    Returns
    -------
    dict of str to ndarray
        "CL", "CD", "CY", "Cl", "Cm", "Cn", each (B,).
    """
    alpha = np.arctan2(vel[:, 2], vel[:, 0])
    ca, sa = np.cos(alpha), np.sin(alpha)

    def to_s(v):  # body -> stability, per state
        return np.stack([ca * v[:, 0] + sa * v[:, 2], v[:, 1], -sa * v[:, 0] + ca * v[:, 2]], 1)

    f, m = to_s(loads.force), to_s(loads.moment)
    qs = 0.5 * density * np.einsum("bk,bk->b", vel, vel) * ref.S
    return {
        "CL": -f[:, 2] / qs,
        "CD": -f[:, 0] / qs,
        "CY": f[:, 1] / qs,
        "Cl": m[:, 0] / (qs * ref.b),
        "Cm": m[:, 1] / (qs * ref.c),
        "Cn": m[:, 2] / (qs * ref.b),
    }


def derivatives_from(coef: dict[str, np.ndarray], batch: StateBatch) -> dict[str, float]:
    """Central differences of the coefficients of a :func:`derivative_states` batch.

    Parameters
    ----------
    coef : dict of str to ndarray
        :func:`coefficients` of the batch.
    batch : StateBatch

    Returns
    -------
    dict of str to float
        ``<coef>_<var>`` per rad (rates per normalised rate, ``*_u`` per u/V), plus the trim
        values (``CL_trim`` ...) and the ``alpha = 0`` values (``CL_0``, ``CD_0``, ``Cm_0``).
    """
    out: dict[str, float] = {}
    for i, (name, h) in enumerate(zip(batch.names, batch.steps, strict=True)):
        for c in COEFS:
            out[f"{c}_{name}"] = float((coef[c][1 + 2 * i] - coef[c][2 + 2 * i]) / (2 * h))
    n = len(batch.names)
    assert coef["CL"].shape[0] == 2 + 2 * n
    for c in COEFS:
        out[f"{c}_trim"] = float(coef[c][0])
        out[f"{c}_0"] = float(coef[c][-1])
    return out


def stability_derivatives(
    model, airspeed: float, alpha0: float, controls0: np.ndarray, ref: Reference, scale=1.0
) -> dict[str, float]:
    """All derivatives of a model about a trim, in one batched evaluation.

    Parameters
    ----------
    model : CoupledModel or ClassicModel
        The strip model: ``evaluate(vel, omega, controls)``, ``inputs``, ``density``.
    airspeed : float
        [m/s].
    alpha0 : float
        Trim angle of attack [rad].
    controls0 : ndarray
        (K,) trim inputs [rad], in ``model.inputs`` order.
    ref : Reference
        S [m^2], b [m], c [m].
    scale : float
        Multiplies every difference step.

    Returns
    -------
    dict of str to float
        As :func:`derivatives_from`.
    """
    b = derivative_states(airspeed, alpha0, controls0, model.inputs, ref, scale)
    ld = model.evaluate(b.vel, b.omega, b.controls)
    return derivatives_from(coefficients(ld, b.vel, model.density, ref), b)
