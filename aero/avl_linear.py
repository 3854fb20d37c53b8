"""Our linear model with its compared aerodynamics replaced by AVL's (the model the AVL gains
of ``analyze --compare avl`` and docs/validation.md are designed on).

AVL gives non-dimensional derivatives, not a state space. We take *our* linear model and replace
its aerodynamics by AVL's where they are compared: for every state / input the acceleration
change implied by ``AVL - ours`` in each of :data:`aero.result.DERIVATIVE_KEYS` (stability axes
-> body axes, ``q S`` and ``b``/``c``, divided by mass and inertia) is added to the columns of
``A`` and ``B``. Everything not in the key set (u-derivatives, drag, gravity, thrust,
kinematics, small cross terms) stays ours, so a gain difference is caused by the derivative
differences alone.
"""

from __future__ import annotations

import math

import numpy as np

from aero.result import DERIVATIVE_KEYS, AeroResult, LinearModel, StateArrays
from geometry.conventions import body_to_stability

__all__ = ["avl_linear_model"]

# coefficient -> {variable: derivative key}; variables: alpha, beta, p, q, r (hat rates), inputs
_COEF: dict[str, dict[str, str]] = {
    "CL": {"alpha": "CL_alpha", "q": "CL_q", "elevator": "CL_delta_e"},
    "CY": {"beta": "CY_beta", "r": "CY_r", "rudder": "CY_delta_r"},
    "Cl": {
        "beta": "Cl_beta",
        "p": "Cl_p",
        "r": "Cl_r",
        "aileron": "Cl_delta_a",
        "rudder": "Cl_delta_r",
    },
    "Cm": {"alpha": "Cm_alpha", "q": "Cm_q", "elevator": "Cm_delta_e"},
    "Cn": {
        "beta": "Cn_beta",
        "p": "Cn_p",
        "r": "Cn_r",
        "aileron": "Cn_delta_a",
        "rudder": "Cn_delta_r",
    },
}


def _delta_acc(aero: AeroResult, d: dict[str, float], var: str, unit: float) -> np.ndarray:
    """Body-axis acceleration change (6,) [forces/m; I^-1 moments] per unit of ``var``
    (in coefficient variables) for derivative differences ``d``; ``unit`` scales it to the
    state."""
    q = 0.5 * aero.density * aero.airspeed**2
    ref = aero.reference
    dc = {c: d.get(m.get(var, ""), 0.0) * unit for c, m in _COEF.items()}
    R = body_to_stability(math.radians(aero.trim.alpha_deg))  # body -> stability
    f_s = q * ref.S * np.array([0.0, dc["CY"], -dc["CL"]])
    m_s = q * ref.S * np.array([ref.b * dc["Cl"], ref.c * dc["Cm"], ref.b * dc["Cn"]])
    f_b, m_b = R.T @ f_s, R.T @ m_s
    inertia = np.asarray(aero.mass.inertia, float)
    return np.concatenate([f_b / aero.mass.mass, np.linalg.solve(inertia, m_b)])


def avl_linear_model(aero: AeroResult, avl_derivatives: dict[str, float]) -> LinearModel:
    """Our linear model with its compared aerodynamics replaced by AVL's (module docstring).

    Parameters
    ----------
    aero : AeroResult
        Ours (its linear model, trim, mass and reference).
    avl_derivatives : dict of str to float
        AVL's stability derivatives (stability axes, per rad).

    Returns
    -------
    LinearModel
    """
    lin = aero.linear
    V, ref = aero.airspeed, aero.reference
    a0 = math.radians(aero.trim.alpha_deg)
    d = {
        k: float(avl_derivatives.get(k, 0.0)) - float(aero.derivatives.get(k, 0.0))
        for k in DERIVATIVE_KEYS
    }
    R = body_to_stability(a0)
    # coefficient variables per unit body state: alpha = atan2(w, u), beta = asin(v / V),
    # hat rates from the stability-axis rates
    per_state: dict[str, list[tuple[str, float]]] = {
        "u": [("alpha", -math.sin(a0) / V)],
        "w": [("alpha", math.cos(a0) / V)],
        "v": [("beta", 1.0 / V)],
        "p": [("p", R[0, 0] * ref.b / (2 * V)), ("r", R[2, 0] * ref.b / (2 * V))],
        "q": [("q", ref.c / (2 * V))],
        "r": [("p", R[0, 2] * ref.b / (2 * V)), ("r", R[2, 2] * ref.b / (2 * V))],
    }
    rows = {"u": 0, "v": 1, "w": 2, "p": 3, "q": 4, "r": 5}  # acceleration row per state name

    def patch(sys: StateArrays, inputs: tuple[str, ...]) -> StateArrays:
        # on the plain arrays (no python-control import; LinearModel builds .lon / .lat lazily)
        states = list(sys.states)
        A, B = np.array(sys.A, float), np.array(sys.B, float)
        for j, s in enumerate(states):
            for var, unit in per_state.get(s, []):
                acc = _delta_acc(aero, d, var, unit)
                for i, si in enumerate(states):
                    if si in rows:
                        A[i, j] += acc[rows[si]]
        for j, name in enumerate(inputs):
            acc = _delta_acc(aero, d, name, 1.0)
            for i, si in enumerate(states):
                if si in rows:
                    B[i, j] += acc[rows[si]]
        return StateArrays(
            A,
            B,
            np.array(sys.C, float),
            np.array(sys.D, float),
            states=tuple(states),
            inputs=tuple(inputs),
            outputs=tuple(sys.outputs),
            name=f"{sys.name}_avl",
        )

    return LinearModel(
        lon=patch(lin.lon_arrays, tuple(lin.lon_inputs)),
        lat=patch(lin.lat_arrays, tuple(lin.lat_inputs)),
        lon_inputs=lin.lon_inputs,
        lat_inputs=lin.lat_inputs,
        dimensional=dict(lin.dimensional),  # ours: not used by synthesis
        airspeed=lin.airspeed,
        alpha0=lin.alpha0,
        theta0=lin.theta0,
    )
