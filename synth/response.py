"""Closed rate loops (PI + FF, actuator, delay), their step responses, metrics and margins.

The loop: ``u_c = FF r + kp (r - y) + ki integral(r - y)`` drives the delay and the actuator
(:func:`synth.plants.with_actuator`), whose surface deflection drives the plant; ``y`` is the
axis' rate.  Everything in the torque convention (rad, rad/s); :class:`StepResponse` reports the
deflection with the control input's own (AVL) sign.

Speed: the GUI reruns the synthesis on every edit, and python-control's ``step_response`` costs
about 10 ms per call, so step responses are evaluated in closed form from the eigen-decomposition
of the closed-loop matrix, ``x(t) = V diag((exp(lambda t) - 1) / lambda) V^-1 B``, falling back
to ``control.forced_response`` when the eigenvectors are ill-conditioned.  Metrics come from
``control.step_info``; margins from ``control.stability_margins`` on the loop broken at the
controller output.
"""

from __future__ import annotations

import math
import warnings as _warnings
from dataclasses import dataclass

import control
import numpy as np

from synth.gains import RateGains
from synth.result import StepResponse

#: Warn below these loop margins.
MIN_GAIN_MARGIN_DB = 6.0
MIN_PHASE_MARGIN_DEG = 45.0
#: A closed-loop eigenvalue with real part below this (relative to the fastest mode) is stable;
#: up to +this it is *neutral* (the attitude under a pure rate loop) and still accepted.
NEUTRAL_TOL = 1e-7
#: Modes slower than this fraction of the loop's wn (and doubling in more than 1/SLOW_GROWTH s)
#: belong to the outer loops (spiral, phugoid: the attitude / TECS loops hold them): a slow
#: divergence there does not make the *rate* loop unstable (it is warned about), and loop-gain
#: crossings below that frequency are not counted as the rate loop's margins (python-control's
#: ``epsw``).
SLOW_FRACTION = 0.1
SLOW_GROWTH = 0.2  # 1/s


@dataclass(frozen=True)
class ClosedLoop:
    """A closed rate loop as plain matrices: input ``r`` [rad/s]; outputs ``[rate, surface
    deflection, commanded deflection]`` (torque convention)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    @property
    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.A)

    def ss(self) -> control.StateSpace:
        return control.ss(self.A, self.B, self.C, self.D)


def close_loop(aug: control.StateSpace, gains: RateGains) -> ClosedLoop:
    """Close the PI + FF loop around ``aug`` (input commanded deflection, outputs ``[rate,
    surface]``; :func:`synth.plants.with_actuator`, or a bare plant with one rate output).

    States: ``aug``'s, then the error integrator.
    """
    Aa, Ba, Ca, Da = (np.asarray(m, float) for m in (aug.A, aug.B, aug.C, aug.D))
    if Ca.shape[0] == 1:  # bare plant: the surface is the command itself
        Ca = np.vstack([Ca, np.zeros_like(Ca)])
        Da = np.vstack([Da, np.ones((1, 1))])
    n = Aa.shape[0]
    c_rate, c_surf = Ca[0], Ca[1]
    d_surf = Da[1, 0]
    kp, ki, ff = gains.kp, gains.ki, gains.ff
    # u_c = (ff + kp) r + cu . [x, xi], cu = [-kp c_rate, ki]  (the rate has no feed-through)
    cu = np.append(-kp * c_rate, ki)
    du = ff + kp
    A = np.zeros((n + 1, n + 1))
    A[:n, :n] = Aa
    A[:n] += np.outer(Ba[:, 0], cu)
    A[n, :n] = -c_rate
    B = np.append(Ba[:, 0] * du, 1.0)[:, None]
    C = np.zeros((3, n + 1))
    C[0, :n], C[1, :n] = c_rate, c_surf
    C[1] += d_surf * cu
    C[2] = cu
    D = np.array([[0.0], [d_surf * du], [du]])
    return ClosedLoop(A, B, C, D)


def is_stable(poles: np.ndarray) -> bool:
    """All poles in the closed left half-plane, neutral ones within :data:`NEUTRAL_TOL`."""
    scale = max(1.0, float(np.max(np.abs(poles)))) if poles.size else 1.0
    return bool(np.all(poles.real <= NEUTRAL_TOL * scale))


def slow_divergent(poles: np.ndarray, wn: float) -> np.ndarray:
    """Unstable poles slow enough to be the outer loops' business (:data:`SLOW_FRACTION`)."""
    scale = max(1.0, float(np.max(np.abs(poles)))) if poles.size else 1.0
    bad = poles[poles.real > NEUTRAL_TOL * scale]
    return bad[(np.abs(bad) < SLOW_FRACTION * wn) & (bad.real < SLOW_GROWTH)]


def rate_loop_stable(poles: np.ndarray, wn: float) -> bool:
    """Stable apart from :func:`slow_divergent` outer-loop modes."""
    scale = max(1.0, float(np.max(np.abs(poles)))) if poles.size else 1.0
    n_bad = int(np.sum(poles.real > NEUTRAL_TOL * scale))
    return n_bad == len(slow_divergent(poles, wn))


def step_outputs(cl: ClosedLoop, t: np.ndarray, rows: slice | None = None, eig=None) -> np.ndarray:
    """Unit-step response of the outputs ``rows`` (default all), shape ``(n_rows, len(t))``;
    ``eig``: ``np.linalg.eig(cl.A)`` if already computed."""
    C, D = (cl.C, cl.D) if rows is None else (cl.C[rows], cl.D[rows])
    lam, V = np.linalg.eig(cl.A) if eig is None else eig
    if np.linalg.cond(V) < 1e8:
        w = np.linalg.solve(V, cl.B[:, 0].astype(complex))
        small = np.abs(lam) < 1e-12
        lt = np.outer(lam, t)
        # exp of a very negative real part underflows into libm's slow path: clip it (e^-60)
        lt = np.maximum(lt.real, -60.0) + 1j * lt.imag
        phi = np.expm1(lt) / np.where(small, 1.0, lam)[:, None]
        if small.any():
            phi[small] = t
        # einsum, not @: a BLAS zgemm here spins OpenBLAS threads (10x slower on a busy CPU)
        return np.einsum("rn,nt->rt", (C @ V) * w, phi).real + D[:, :1]
    resp = control.forced_response(control.ss(cl.A, cl.B, C, D), T=t, U=np.ones_like(t))
    return np.atleast_2d(resp.outputs)


def time_grid(gains: RateGains, tau: float) -> np.ndarray:
    """Times [s] of the transient window the peak deflection is taken over: the placed pair's
    10 / (zeta wn) (about 7 time constants) plus the actuator's 10 tau, 400 points.

    Not the steady state: for roll and pitch the window already covers it (the feed-forward
    deflection), while the yaw plant's steady state is an artifact of holding the bank (a flat
    turn, :mod:`synth.plants`) that a slow third pole only reaches after many seconds."""
    return np.linspace(0.0, 10.0 / (gains.zeta * gains.wn) + 10.0 * tau, 400)


def steady_state(cl: ClosedLoop) -> np.ndarray | None:
    """Steady-state outputs per unit step (None if the closed loop is singular)."""
    try:
        return (cl.D - cl.C @ np.linalg.solve(cl.A, cl.B))[:, 0]
    except np.linalg.LinAlgError:
        return None


def peak_surface(cl: ClosedLoop, gains: RateGains, tau: float, command: float) -> float:
    """Peak |surface deflection| [rad] for a rate step of ``command`` [rad/s] (inf if unstable).

    The maximum over :func:`time_grid`, refined by a parabola through the largest sample and
    its neighbours.
    """
    poles = cl.poles
    if not is_stable(poles):
        return math.inf
    t = time_grid(gains, tau)
    y = np.abs(step_outputs(cl, t, slice(1, 2))[0])
    i = int(np.argmax(y))
    peak = float(y[i])
    if 0 < i < len(y) - 1 and math.isclose(t[i + 1] - t[i], t[i] - t[i - 1], rel_tol=1e-6):
        a, b, c = y[i - 1], y[i], y[i + 1]
        den = a - 2.0 * b + c
        if den < 0.0:
            peak = float(b - 0.125 * (a - c) ** 2 / den)
    return peak * abs(command)


def _metrics(t: np.ndarray, y: np.ndarray, target: float) -> tuple[float, float, float]:
    """(rise 10-90 % [s], overshoot [%], settling 2 % [s]) of ``y`` tracking ``target``; inf
    for a rise or settling that does not happen within ``t``."""
    if not np.all(np.isfinite(y)) or np.max(y / target) < 0.9:
        over = max(0.0, 100.0 * (np.max(y / target) - 1.0)) if np.all(np.isfinite(y)) else math.inf
        return math.inf, over, math.inf
    with _warnings.catch_warnings():
        _warnings.simplefilter("ignore")
        info = control.step_info(y, T=t, yfinal=target, SettlingTimeThreshold=0.02)
    settle = info["SettlingTime"]
    return (
        float(info["RiseTime"]),
        float(info["Overshoot"]),
        (float(settle) if np.isfinite(settle) else math.inf),
    )


def step_response(
    cl: ClosedLoop, command: float, t: np.ndarray, model: str, sign: float
) -> StepResponse:
    """The response to a rate step of ``command`` [rad/s]; deflection with the input's sign."""
    y = step_outputs(cl, t) * command
    rise, over, settle = _metrics(t, y[0], command)
    return StepResponse(
        model=model,
        t=t,
        rate_cmd=np.full_like(t, command),
        rate=y[0],
        deflection=sign * y[1],
        rise_time=rise,
        overshoot=over,
        settling_time=settle,
        peak_deflection_deg=math.degrees(float(np.max(np.abs(y[1])))),
    )


def display_time(gains: RateGains, tau: float) -> np.ndarray:
    """Times [s] for the reported responses: 12 / (zeta wn) plus 10 tau, or 4 time constants of
    the third pole unless it is an outer-loop-slow one, at most 30 s; 1000 points."""
    t_end = 12.0 / (gains.zeta * gains.wn) + 10.0 * tau
    if gains.third_pole and gains.third_pole > SLOW_FRACTION * gains.wn:
        t_end = max(t_end, 4.0 / gains.third_pole)
    return np.linspace(0.0, min(t_end, 30.0), 1000)


@dataclass(frozen=True)
class Margins:
    """Loop margins broken at the controller output (inf when never crossed).

    ``gain_margin_db`` is the smallest gain *increase* that destabilises the loop (a -180 deg
    crossing with ``|L| < 1``).  A loop around an open-loop unstable plant (a divergent spiral)
    also has a gain *reduction* margin (a crossing with ``|L| > 1``): ``gain_reduction_db``
    (negative; -inf when there is none).
    """

    gain_margin_db: float
    phase_margin_deg: float
    phase_crossover: float  # rad/s, of gain_margin_db
    gain_crossover: float  # rad/s
    gain_reduction_db: float = -math.inf

    @property
    def ok(self) -> bool:
        """Both gain margins at least 6 dB and the phase margin at least 45 deg."""
        return (
            self.gain_margin_db >= MIN_GAIN_MARGIN_DB
            and self.gain_reduction_db <= -MIN_GAIN_MARGIN_DB
            and self.phase_margin_deg >= MIN_PHASE_MARGIN_DEG
        )


def frequency_grid(sample_time: float, n: int = 700) -> np.ndarray:
    """Frequencies [rad/s] for the loop margins: 1e-2 rad/s to 4 pi / Ts (or 1e4), log-spaced."""
    top = 4.0 * math.pi / sample_time if sample_time > 0 else 1e4
    return np.geomspace(1e-2, top, n)


def rate_frequency_response(aug: control.StateSpace, omega: np.ndarray) -> np.ndarray:
    """``G(j omega)`` from the commanded deflection to the rate (first output of ``aug``).

    Independent of the gains, so the bandwidth search evaluates it once per axis.
    """
    A, B, C = (np.asarray(m, float) for m in (aug.A, aug.B, aug.C))
    n = A.shape[0]
    M = 1j * omega[:, None, None] * np.eye(n)[None] - A[None]
    x = np.linalg.solve(M, np.broadcast_to(B[None, :, :1], (omega.size, n, 1)).astype(complex))
    return (C[0] @ x)[:, 0]


def pi_frequency_response(gains: RateGains, omega: np.ndarray) -> np.ndarray:
    """``kp + ki / (j omega)``."""
    return gains.kp + gains.ki / (1j * omega)


def margins_from_response(omega: np.ndarray, loop: np.ndarray, w_min: float = 0.0) -> Margins:
    """Gain and phase margins from a loop frequency response, by log-linear interpolation
    between grid points: the phase margin as ``control.stability_margins`` (the gain crossover
    closest to instability), the gain margins split into increase / reduction (:class:`Margins`;
    for a loop without a reduction margin they equal python-control's)."""
    mag = np.abs(loop)
    phase = np.degrees(np.unwrap(np.angle(loop)))
    lw, lm = np.log(omega), np.log(np.maximum(mag, 1e-300))
    pm, wgc = math.inf, math.nan
    idx = np.nonzero(np.signbit(lm[:-1]) != np.signbit(lm[1:]))[0]
    for i in idx[omega[idx] >= w_min]:
        f = lm[i] / (lm[i] - lm[i + 1])
        ph = phase[i] + f * (phase[i + 1] - phase[i])
        m = (ph + 180.0 + 180.0) % 360.0 - 180.0  # phase margin wrapped to [-180, 180)
        if abs(m) < abs(pm):
            pm, wgc = m, float(np.exp(lw[i] + f * (lw[i + 1] - lw[i])))
    gm_db, wpc, red_db = math.inf, math.nan, -math.inf
    k = np.floor((phase + 180.0) / 360.0)  # phase crosses -180 + 360 k between changes of k
    ks = np.nonzero(k[:-1] != k[1:])[0]
    for i in ks[omega[ks] >= w_min]:
        target = 360.0 * max(k[i], k[i + 1]) - 180.0
        f = (target - phase[i]) / (phase[i + 1] - phase[i])
        g = -20.0 * (lm[i] + f * (lm[i + 1] - lm[i])) / math.log(10.0)
        if g >= 0.0 and g < gm_db:
            gm_db, wpc = g, float(np.exp(lw[i] + f * (lw[i + 1] - lw[i])))
        elif g < 0.0:
            red_db = max(red_db, g)
    return Margins(float(gm_db), float(pm), wpc, wgc, float(red_db))


def loop_margins(
    aug: control.StateSpace, gains: RateGains, omega: np.ndarray | None = None
) -> Margins:
    """Gain and phase margins of ``(kp + ki/s) * rate/command`` (the feed-forward is outside
    the loop and does not change them), on :func:`frequency_grid`, crossings below
    ``SLOW_FRACTION * wn`` ignored (a test checks them against ``control.stability_margins``)."""
    if omega is None:
        omega = frequency_grid(1e-3)
    loop = pi_frequency_response(gains, omega) * rate_frequency_response(aug, omega)
    return margins_from_response(omega, loop, SLOW_FRACTION * gains.wn)


def loop_margins_control(aug: control.StateSpace, gains: RateGains) -> Margins:
    """The same margins by python-control's polynomial method (slower: for tests)."""
    Aa, Ba, Ca = (np.asarray(m, float) for m in (aug.A, aug.B, aug.C))
    plant = control.ss(Aa, Ba, Ca[0:1], [[0.0]])
    loop = control.tf(control.ss2tf(plant)) * control.tf([gains.kp, gains.ki], [1.0, 0.0])
    with _warnings.catch_warnings():
        _warnings.simplefilter("ignore")
        gm, pm, _, wpc, wgc, _ = control.stability_margins(loop)
    gm_db = 20.0 * math.log10(gm) if np.isfinite(gm) and gm > 0 else math.inf
    return Margins(
        gain_margin_db=gm_db,
        phase_margin_deg=float(pm) if np.isfinite(pm) else math.inf,
        phase_crossover=float(wpc) if np.isfinite(wpc) else math.nan,
        gain_crossover=float(wgc) if np.isfinite(wgc) else math.nan,
    )
