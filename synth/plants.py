"""Rate plants the autopilot's rate loops see, built from an :class:`aero.result.LinearModel`.

Every plant here takes the control input in the **autopilot's torque convention**: a positive
input makes a positive body moment (roll right, nose up, nose right).  The AVL deflection signs
(``Cl_delta_a < 0``, ``Cm_delta_e < 0``, ``Cn_delta_r > 0``; ``geometry.conventions``) are
absorbed by :attr:`RatePlant.sign`: ``delta_input = sign * delta_torque``.

Reduced plants (used for pole placement and the bandwidth choice)

* roll, first order:  ``p' = L_p p + L_da da``  ->  ``p/da = |L_da| / (s - L_p)``
* pitch, short period, states (alpha, q) (the (w, q) rows of the longitudinal model, alpha =
  w/V):  ``alpha' = Z_w alpha + (1 + Z_q/V) q + Z_de/V de``, ``q' = M_alpha alpha + M_q q + M_de
  de`` (``Z_w = Z_alpha/V``; ``M_w`` with any ``M_wdot`` term as folded into the model).
* yaw, Dutch-roll approximation, states (beta, r) (the (v, r) rows of the lateral model, beta =
  v/V, roll and bank held at zero).

The second-order plants have the rate transfer function ``(n1 s + n0) / (s^2 + d1 s + d0)``.
The entries are taken from the model's state-space matrices, so the reduced plants are exact
sub-blocks of the full models they are later checked on.

Steady-state gain used for the feed-forward (:attr:`RatePlant.steady_gain`): the reduced
plant's static gain for roll and pitch (a steady roll; a steady pull-up, alpha included).  For
yaw the Dutch-roll plant's static gain is a *flat* (skidding, wings-level) turn, where the fin
must hold the sideslip against the weathercock stiffness: about 20x the rudder a coordinated
turn needs.  The full lateral model (the aircraft free to bank) settles close to the
coordinated value, so yaw uses the yaw-moment equation at zero sideslip, ``r = -N_dr/N_r dr``
(``docs/autopilot.md``).

Full plants: the whole longitudinal (u, w, q, theta) or lateral (v, p, r, phi) model with one
input (the axis' control; the other lateral input held at trim) and the axis' rate as output.

The servo, the delay and the sample time are added by :mod:`synth.loops` (discrete time).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from geometry.errors import StripsynthError

if TYPE_CHECKING:
    import control

    from aero.result import StateArrays

#: The control input each rate loop drives.
AXIS_INPUT: dict[str, str] = {"roll": "aileron", "pitch": "elevator", "yaw": "rudder"}
#: Which linear model (``"lon"`` / ``"lat"``) holds each axis, and the index of its rate state.
AXIS_MODEL: dict[str, tuple[str, int]] = {
    "roll": ("lat", 1),
    "pitch": ("lon", 2),
    "yaw": ("lat", 2),
}
#: Names of the rate and the moment derivative of each axis (for messages).
AXIS_RATE: dict[str, str] = {"roll": "p", "pitch": "q", "yaw": "r"}
AXIS_MOMENT: dict[str, str] = {"roll": "L", "pitch": "M", "yaw": "N"}

#: A control derivative below this [1/s^2 per rad] counts as "no effective control".
MIN_CONTROL_POWER = 1e-3


class SynthError(StripsynthError):
    """An axis cannot be designed (no control input, no control power, infeasible design)."""


@dataclass(frozen=True)
class RatePlant:
    """Reduced rate plant of one axis, input in the torque convention [rad], output rate [rad/s].

    ``num`` / ``den`` are the transfer-function coefficients, highest power first: first order
    ``n0 / (s + d0)`` (``num = (n0,)``, ``den = (1, d0)``) or second order ``(n1 s + n0) / (s^2
    + d1 s + d0)``.  ``matrices`` is the same plant as a state space (states ``state_names``),
    ``ss`` that as a ``control.StateSpace`` (built when asked: the synthesis itself does not
    import python-control).
    """

    axis: str
    control_input: str
    sign: float  # delta_input = sign * delta_torque (the sign of the moment derivative)
    control_power: float  # |moment derivative| [1/s^2 per rad], > 0
    num: tuple[float, ...]
    den: tuple[float, ...]
    matrices: StateMatrices
    state_names: tuple[str, ...]
    steady_gain: float = float("nan")  # rad/s per rad, for the feed-forward (module docstring)

    @property
    def ss(self) -> control.StateSpace:
        """The plant as a python-control state space (imports python-control)."""
        import control

        return control.ss(*self.matrices)

    @property
    def order(self) -> int:
        return len(self.den) - 1

    @property
    def static_gain(self) -> float:
        """Steady-state rate per unit (torque-convention) deflection [rad/s per rad]."""
        return self.num[-1] / self.den[-1]

    @property
    def ff_gain(self) -> float:
        """The steady-state gain the feed-forward inverts (``steady_gain``, else static)."""
        return self.steady_gain if np.isfinite(self.steady_gain) else self.static_gain


def _model_and_input(linear, axis: str) -> tuple[StateArrays, int]:
    """The lon/lat arrays of ``axis`` and the column of its control input."""
    if axis not in AXIS_INPUT:
        raise SynthError(f"unknown axis '{axis}' (roll, pitch or yaw)")
    which, _ = AXIS_MODEL[axis]
    sys = linear.lon_arrays if which == "lon" else linear.lat_arrays  # not .lon: no control import
    inputs = tuple(linear.lon_inputs if which == "lon" else linear.lat_inputs)
    name = AXIS_INPUT[axis]
    if name not in inputs:
        raise SynthError(
            f"{axis}: no {name} in the linear model (inputs: {', '.join(inputs) or 'none'}): "
            f"the aircraft has no control surface serving '{name}'"
        )
    return sys, inputs.index(name)


def _control_sign(axis: str, moment_derivative: float) -> float:
    if not np.isfinite(moment_derivative) or abs(moment_derivative) < MIN_CONTROL_POWER:
        raise SynthError(
            f"{axis}: no effective control: {AXIS_MOMENT[axis]}_delta = {moment_derivative:.3g} "
            f"1/s^2 per rad (|value| < {MIN_CONTROL_POWER:g})"
        )
    return float(np.sign(moment_derivative))


def reduced_plant(linear, axis: str) -> RatePlant:
    """The reduced rate plant of ``axis`` ("roll" | "pitch" | "yaw") from ``linear``.

    Raises :class:`SynthError` when the input is missing, has no moment, or the plant has no
    positive steady-state rate per positive moment (``n0 <= 0``, a loop with positive gains
    could not track).
    """
    sys, col = _model_and_input(linear, axis)
    A, B = np.asarray(sys.A, float), np.asarray(sys.B, float)[:, col]
    _, k = AXIS_MODEL[axis]
    sign = _control_sign(axis, float(B[k]))
    b = sign * B  # torque convention
    V = float(linear.airspeed)
    if axis == "roll":
        Lp, Lda = float(A[k, k]), float(b[k])
        matrices = StateMatrices(*(np.array(x, float) for x in ([[Lp]], [[Lda]], [[1.0]], [[0.0]])))
        num, den, states = (Lda,), (1.0, -Lp), ("p",)
    else:
        # (w, q) or (v, r) rows -> (alpha, q) / (beta, r): x_ang = x_vel / V
        i = 1 if axis == "pitch" else 0
        idx = [i, k]
        T = np.diag([1.0 / V, 1.0])
        A2 = T @ A[np.ix_(idx, idx)] @ np.linalg.inv(T)
        b2 = T @ b[idx]
        matrices = StateMatrices(
            np.array(A2, float),
            b2.reshape(2, 1).astype(float),
            np.array([[0.0, 1.0]]),
            np.zeros((1, 1)),
        )
        n1 = float(b2[1])
        n0 = float(A2[1, 0] * b2[0] - A2[0, 0] * b2[1])
        den = (1.0, float(-np.trace(A2)), float(np.linalg.det(A2)))
        num = (n1, n0)
        states = ("alpha", "q") if axis == "pitch" else ("beta", "r")
    if not num[-1] > 0.0:
        raise SynthError(
            f"{axis}: the reduced plant has no positive steady-state {AXIS_RATE[axis]} per "
            f"positive moment (numerator constant {num[-1]:.3g}): rate loop not designable"
        )
    if not den[-1] > 0.0:
        # an unstable (non-oscillatory divergent) bare airframe: FF = d0/n0 would be <= 0
        raise SynthError(
            f"{axis}: the reduced plant has a real unstable pole (den constant {den[-1]:.3g}): "
            "the rate-loop feed-forward is undefined; fix the static stability first"
        )
    steady = float("nan")
    if axis == "yaw":
        Nr = float(A[k, k])
        if not Nr < 0.0:
            raise SynthError(f"{axis}: yaw damping N_r = {Nr:.3g} 1/s is not negative")
        steady = float(b[k]) / -Nr
    return RatePlant(
        axis=axis,
        control_input=AXIS_INPUT[axis],
        sign=sign,
        control_power=abs(float(B[k])),
        num=num,
        den=den,
        matrices=matrices,
        state_names=states,
        steady_gain=steady,
    )


class StateMatrices(NamedTuple):
    """A state space as plain matrices (what the synthesis' inner loops need of one: ``A``,
    ``B``, ``C``, ``D``, without building a ``control.StateSpace``)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray


def full_matrices(linear, axis: str) -> tuple[StateMatrices, float]:
    """The full lon/lat model of ``axis`` with its control input in the torque convention, as
    :class:`StateMatrices` mapping the deflection [rad] to the axis' rate [rad/s] (the other
    lateral input held at trim), and ``sign`` as :attr:`RatePlant.sign`."""
    sys, col = _model_and_input(linear, axis)
    _, k = AXIS_MODEL[axis]
    B = np.asarray(sys.B, float)[:, col]
    sign = _control_sign(axis, float(B[k]))
    A = np.asarray(sys.A, float)
    C = np.zeros((1, A.shape[0]))
    C[0, k] = 1.0
    return StateMatrices(A, (sign * B).reshape(-1, 1), C, np.zeros((1, 1))), sign
