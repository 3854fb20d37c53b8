"""The rate loops as the autopilot flies them: discrete PI + feed-forward at the sample time.

A PX4/ArduPilot rate loop is a sampled controller, so the loops are modelled in discrete time
(exact, no Pade approximation):

* **airframe**: the full lon or lat model, inputs in the torque convention
  (:mod:`synth.plants`), behind one first-order servo ``1/(tau s + 1)`` per input, discretised
  with a zero-order hold at ``Ts`` (:func:`discretize`, exact for piecewise-constant commands);
* **delay**: the command computed at sample ``k`` reaches the servo at ``k + 1 + d`` (one sample
  of computation and output latency, as in PX4's autotune model, plus ``d`` samples of transport
  delay: gyro filter, PWM frame; ``d = round(delay / Ts)``);
* **controller** (per loop, PX4 ``fw_rate_control`` at the trim airspeed, scalers 1)::

      e[k] = r[k] - y[k],   c[k] = FF r[k] + kp e[k] + ki I[k],   I[k+1] = I[k] + Ts e[k]

  ``r`` is the rate set-point: an external command, or (yaw in a coordinated turn) a function
  of the state: ``r = Rx x + Rw w``.

Units: SI; deflections [rad] in the torque convention, rates [rad/s], ``kp`` [rad per rad/s],
``ki`` [rad per rad], ``FF`` [rad per rad/s].  Everything is batched over candidate gains: the
design law evaluates a grid of (kp, ki) in one go.  ``tests/test_synth_loops.py`` checks the
matrices, responses and margins against python-control's discrete-time systems.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from synth.kernels import close_loops, hessenberg_responses_stack, pi_margin_rows

__all__ = [
    "Airframe",
    "DiscretePlant",
    "discretize",
    "discretize_many",
    "closed_loop",
    "closed_loop_stack",
    "broken_loop_response",
    "broken_loop_responses",
    "margins",
    "frequency_grid",
    "delay_samples",
]


@dataclass(frozen=True)
class Airframe:
    """A continuous airframe model ``x' = A x + B u`` (torque-convention inputs).

    ``rate_index[j]``: the state index of the body rate loop ``j`` feeds back (loop ``j``
    drives input ``j``).
    """

    A: np.ndarray  # (n, n)
    B: np.ndarray  # (n, m)
    rate_index: tuple[int, ...]  # (m,)


@dataclass(frozen=True)
class DiscretePlant:
    """Airframe + servos sampled at ``Ts``: ``x[k+1] = Phi x[k] + Gamma c_applied[k]``.

    States: the airframe's ``n``, then one servo state per input (the surface deflection [rad],
    torque convention).  ``delay``: extra samples of transport delay.
    """

    Phi: np.ndarray  # (n + m, n + m)
    Gamma: np.ndarray  # (n + m, m)
    n_airframe: int
    rate_index: tuple[int, ...]
    sample_time: float  # s
    delay: int  # samples beyond the one of computation

    @property
    def n_inputs(self) -> int:
        return self.Gamma.shape[1]

    @property
    def n_states(self) -> int:
        return self.Phi.shape[0]

    @functools.cached_property
    def open_structure(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The gain-independent part of :func:`closed_loop`'s matrices ``(A0, B0, Cy)``: the
        plant, the delay lines (the oldest slot drives the servo), the integrators' memory, the
        external inputs' entry points, the rate outputs (computed once per plant)."""
        ns, L, N = _layout(self)
        m = self.n_inputs
        Cy = np.zeros((m, ns))
        Cy[np.arange(m), list(self.rate_index)] = 1.0
        A0 = np.zeros((N, N))
        B0 = np.zeros((N, 2 * m))
        A0[:ns, :ns] = self.Phi
        for j in range(m):
            d0, integ = ns + j * L, ns + m * L + j  # d0: the slot of the command just computed
            A0[:ns, d0 + L - 1] = self.Gamma[:, j]
            for i in range(1, L):
                A0[d0 + i, d0 + i - 1] = 1.0
            A0[integ, integ] = 1.0
            B0[integ, j] = self.sample_time
            B0[:ns, m + j] = self.Gamma[:, j]  # input disturbance through the servo/hold
        return A0, B0, Cy

    def surface_index(self, j: int) -> int:
        """Index of input ``j``'s servo state (the surface deflection)."""
        return self.n_airframe + j


def delay_samples(delay: float, sample_time: float) -> int:
    """Transport delay [s] as whole samples (the controller only acts on sample instants)."""
    return max(0, int(round(delay / sample_time))) if sample_time > 0 else 0


def discretize(airframe: Airframe, tau: float, sample_time: float, delay: float) -> DiscretePlant:
    """Zero-order-hold discretisation of ``airframe`` behind first-order servos of ``tau`` [s].

    ``tau = 0`` is an ideal servo (the surface follows the command within the sample).
    """
    A, B = np.asarray(airframe.A, float), np.asarray(airframe.B, float)
    (p,) = discretize_many(A[None], B[None], [tau], airframe.rate_index, sample_time, [delay])
    return p


def discretize_many(
    A: np.ndarray, B: np.ndarray, taus, rate_index, sample_time: float, delays
) -> list[DiscretePlant]:
    """:func:`discretize` of a stack of airframes ``A`` (V, n, n), ``B`` (V, n, m) behind servos
    of ``taus`` [s] with transport delays ``delays`` [s] (each (V,)): one batched matrix
    exponential (SciPy's, slice by slice, so equal to :func:`discretize` of each)."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    V, n, m = B.shape
    M = np.zeros((V, n + 2 * m, n + 2 * m))
    for i, tau in enumerate(taus):
        M[i, :n, :n], M[i, :n, n : n + m] = A[i], B[i]
        if tau > 0:
            M[i, n : n + m, n : n + m] = -np.eye(m) / tau
            M[i, n : n + m, n + m :] = np.eye(m) / tau
        # else: surface = command: keep a servo "state" that equals the held command
    E = scipy.linalg.expm(M * sample_time)
    out = []
    for i, tau in enumerate(taus):
        Phi, Gamma = E[i, : n + m, : n + m].copy(), E[i, : n + m, n + m :].copy()
        if tau <= 0:  # servo state = last applied command
            Phi[n:, n:] = 0.0
            Gamma[n:, :] = np.eye(m)
        d = delay_samples(delays[i], sample_time)
        out.append(DiscretePlant(Phi, Gamma, n, tuple(rate_index), sample_time, d))
    return out


@dataclass(frozen=True)
class ClosedLoop:
    """Batched closed loops ``z[k+1] = A z[k] + B w[k]``, states: plant, delay lines, integrators.

    Inputs ``w``: the loops' external commands (one per loop), then one input disturbance per
    plant input (an added surface deflection [rad], torque convention).
    """

    A: np.ndarray  # (nc, N, N)
    B: np.ndarray  # (nc, N, 2 m)
    plant: DiscretePlant

    @property
    def poles(self) -> np.ndarray:
        """Closed-loop eigenvalues in the z-plane, (nc, N)."""
        return np.linalg.eigvals(self.A)


def _layout(plant: DiscretePlant) -> tuple[int, int, int]:
    """Sizes: plant states, delay-line length per input, total states with ``m`` integrators."""
    ns, m, L = plant.n_states, plant.n_inputs, 1 + plant.delay
    return ns, L, ns + m * L + m


def closed_loop(
    plant: DiscretePlant,
    ff: np.ndarray,
    kp: np.ndarray,
    ki: np.ndarray,
    Rx: np.ndarray | None = None,
) -> ClosedLoop:
    """Close every loop of ``plant`` with per-candidate gains ``ff, kp, ki`` of shape (nc, m).

    ``Rx`` (m, n_states): the set-point's dependence on the plant state (None: set-points are the
    external commands only).  Loop ``j`` drives input ``j`` from the rate ``rate_index[j]``.
    """
    kp = np.atleast_2d(np.asarray(kp, float))
    A, B = closed_loop_stack([plant], np.zeros(kp.shape[0], np.int64), ff, kp, ki, Rx)
    return ClosedLoop(A, B, plant)


def closed_loop_stack(
    plants: list[DiscretePlant],
    which: np.ndarray,
    ff: np.ndarray,
    kp: np.ndarray,
    ki: np.ndarray,
    Rx: np.ndarray | None = None,
    open_stack: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`closed_loop` of candidates on several plants of one layout (same states, inputs,
    delay): candidate ``c`` (gains rows of (nc, m)) on ``plants[which[c]]``; the matrices
    ``(A, B)`` (nc, N, N), (nc, N, 2 m).  ``open_stack``: the plants' ``open_structure``
    matrices ``(A0, B0)`` already stacked (a caller's cache)."""
    ff, kp, ki = (np.ascontiguousarray(np.atleast_2d(a), float) for a in (ff, kp, ki))
    m = kp.shape[1]
    plant = plants[0]
    ns, L, _ = _layout(plant)
    Rx = np.zeros((m, ns)) if Rx is None else np.ascontiguousarray(Rx, float)
    _, _, Cy = plant.open_structure
    if open_stack is not None:
        A0, B0 = open_stack
    elif len(plants) == 1:
        A0, B0 = (x[None] for x in plant.open_structure[:2])
    else:
        A0 = np.stack([p.open_structure[0] for p in plants])
        B0 = np.stack([p.open_structure[1] for p in plants])
    which = np.ascontiguousarray(which, np.int64)
    if kp.shape[0] != which.size:  # one row of gains for every candidate
        ff, kp, ki = (
            np.ascontiguousarray(np.broadcast_to(a, (which.size, m))) for a in (ff, kp, ki)
        )
    return close_loops(A0, B0, which, ff, kp, ki, Rx, Cy, ns, L, float(plant.sample_time))


@functools.lru_cache(maxsize=16)
def frequency_grid(sample_time: float, n: int = 240) -> np.ndarray:
    """Frequencies [rad/s] for the margins: 0.05 rad/s to just below Nyquist, log-spaced
    (cached, read-only)."""
    w = np.geomspace(0.05, 0.999 * math.pi / sample_time, n)
    w.flags.writeable = False
    return w


def broken_loop_response(
    plant: DiscretePlant,
    j: int,
    omega: np.ndarray,
    others: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    Rx: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Loop ``j`` broken at its controller output: the responses ``(R, Y)`` (len(omega),) of its
    set-point ``r_j`` and its rate ``y_j`` to a unit command injected at the break, the other
    loops closed with ``others = (ff, kp, ki)`` (each (m,); loop ``j``'s entries unused).

    Loop ``j``'s own controller is ``c_j = FF r_j + (kp + ki Ts / (z - 1)) (r_j - y_j)``, so its
    loop transfer is ``L = -(FF R + (kp + ki Ts/(z-1)) (R - Y))`` (:func:`margins`); ``R``
    and ``Y`` do not depend on loop ``j``'s gains, so the design evaluates them once per plant.
    """
    R, Y = broken_loop_responses([plant], j, omega, others, Rx)
    return R[0], Y[0]


def broken_loop_responses(
    plants: list[DiscretePlant],
    j: int,
    omega: np.ndarray,
    others: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    Rx: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`broken_loop_response` of several plants of one layout: ``(R, Y)`` (V, len(omega)),
    one compiled call for all (:func:`synth.kernels.hessenberg_responses_stack`)."""
    plant = plants[0]
    m = plant.n_inputs
    ff, kp, ki = (np.zeros(m) if others is None else np.asarray(o, float) for o in others)
    ff, kp, ki = ff.copy(), kp.copy(), ki.copy()
    ff[j] = kp[j] = ki[j] = 0.0
    V = len(plants)
    A, _ = closed_loop_stack(plants, np.arange(V), ff[None], kp[None], ki[None], Rx)
    ns, L, N = _layout(plant)
    d0 = ns + j * L
    # Broken, loop j's delay line is a pure delay z^-L from the break to its servo input (its
    # oldest slot), and its integrator belongs to the controller transfer: solve only the rest
    # (plant and the other loops), driven through the oldest slot's column.
    own = set(range(d0, d0 + L)) | {ns + m * L + j}
    rest = np.array([i for i in range(N) if i not in own])
    Ar = np.ascontiguousarray(A[:, rest[:, None], rest[None, :]])
    g = np.ascontiguousarray(A[:, rest, d0 + L - 1])
    Rx_ = np.zeros((m, ns)) if Rx is None else np.asarray(Rx, float)
    C = np.zeros((2, rest.size))  # outputs: the set-point and the rate (plant states first)
    C[0, :ns] = Rx_[j]
    C[1, plant.rate_index[j]] = 1.0
    # Hessenberg form once per plant, then O(k^2) per frequency
    z = np.exp(1j * omega * plant.sample_time)
    out = hessenberg_responses_stack(Ar, g, C, z)  # (V, len(z), 2)
    out = out * (z**-L)[None, :, None]
    return out[:, :, 0], out[:, :, 1]


def margins(
    omega: np.ndarray, R, Y, ff, kp, ki, sample_time: float, w_min: float = 0.0
) -> dict[str, np.ndarray]:
    """Gain and phase margins of the PI + FF loop of each candidate ``(ff, kp, ki)`` (K,),
    broken at its controller output: ``L = -(FF R + (kp + ki Ts/(z-1)) (R - Y))`` from the
    responses ``R, Y`` (W,) of :func:`broken_loop_response` on ``omega`` [rad/s].

    Log-linear interpolation between grid points, crossings below ``w_min`` [rad/s] ignored
    (they belong to the outer loops: the phugoid, the spiral).  Phase margin: at the gain
    crossover of smallest |margin| (as ``control.stability_margins``); gain margin: the smallest
    gain *increase* (>= 0 dB) that destabilises the loop, over the -180 deg crossings of the
    unwrapped phase; a loop around an open-loop unstable plant (a divergent spiral) also has a
    gain *reduction* margin (a crossing with ``|L| > 1``, < 0 dB; -inf when there is none).
    Arrays of shape (K,): ``gm_db``, ``pm_deg``, ``w_pc`` [rad/s] (of the gain margin),
    ``w_gc`` [rad/s] (of the phase margin), ``gr_db``; inf where never crossed (compiled:
    :func:`synth.kernels.pi_margin_rows`)."""
    shape = np.shape(kp)

    def gains(a):
        return np.ascontiguousarray(np.broadcast_to(np.asarray(a, float), shape))

    R2, Y2 = (np.atleast_2d(np.asarray(a, complex)) for a in (R, Y))
    rows = np.zeros(shape, np.int64)  # every candidate on the one response
    m = pi_margin_rows(
        np.asarray(omega, float),
        np.ascontiguousarray(R2),
        np.ascontiguousarray(Y2),
        rows,
        gains(ff),
        gains(kp),
        gains(ki),
        float(sample_time),
        float(w_min),
    )
    return dict(zip(("gm_db", "pm_deg", "w_pc", "w_gc", "gr_db"), m.T, strict=True))
