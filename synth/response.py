"""Closed rate loops (PI + FF, actuator, delay), their step responses, metrics and margins.

The loop: ``u_c = FF r + kp (r - y) + ki integral(r - y)`` drives the delay and the actuator
(:func:`synth.plants.with_actuator`), whose surface deflection drives the plant; ``y`` is the
axis' rate.  Everything in the torque convention (rad, rad/s); :class:`StepResponse` reports the
deflection with the control input's own (AVL) sign.

Speed: the GUI reruns the synthesis on every edit, and python-control's ``step_response`` costs
about 10 ms per call, so step responses are evaluated in closed form from the eigen-decomposition
of the closed-loop matrix, ``x(t) = V diag((exp(lambda t) - 1) / lambda) V^-1 B``, falling back
to ``control.forced_response`` when the eigenvectors are ill-conditioned; on uniform grids the
exponentials are factored (:func:`grid_factors`) and whole stacks of loops are evaluated at once
(``*_batch``, :func:`step_outputs_uniform`, :func:`margins_from_responses`).  Metrics come from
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


def close_loop_batch(aug, gains: list[RateGains]) -> ClosedLoop:
    """:func:`close_loop` for each of ``gains`` at once: a :class:`ClosedLoop` whose matrices
    carry a leading axis of ``len(gains)`` (the same numbers as the loops one by one)."""
    Aa, Ba, Ca, Da = (np.asarray(m, float) for m in (aug.A, aug.B, aug.C, aug.D))
    if Ca.shape[0] == 1:  # bare plant: the surface is the command itself
        Ca = np.vstack([Ca, np.zeros_like(Ca)])
        Da = np.vstack([Da, np.ones((1, 1))])
    n, K = Aa.shape[0], len(gains)
    c_rate, c_surf = Ca[0], Ca[1]
    d_surf = Da[1, 0]
    kp, ki, ff = (np.array([getattr(g, k) for g in gains], float) for k in ("kp", "ki", "ff"))
    cu = np.concatenate([-kp[:, None] * c_rate[None, :], ki[:, None]], axis=1)  # (K, n + 1)
    du = ff + kp
    A = np.zeros((K, n + 1, n + 1))
    A[:, :n, :n] = Aa
    A[:, :n] += Ba[None, :, 0, None] * cu[:, None, :]
    A[:, n, :n] = -c_rate
    B = np.concatenate([Ba[None, :, 0] * du[:, None], np.ones((K, 1))], axis=1)[:, :, None]
    C = np.zeros((K, 3, n + 1))
    C[:, 0, :n], C[:, 1, :n] = c_rate, c_surf
    C[:, 1] += d_surf * cu
    C[:, 2] = cu
    D = np.stack([np.zeros(K), d_surf * du, du], axis=1)[:, :, None]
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


def grid_factors(lam: np.ndarray, step: np.ndarray, n_t: int):
    """``expm1(lam * t)`` on the uniform grids ``t = i * step`` (``i < n_t``) in factored form,
    for :func:`grid_sum`; ``lam`` ``(K, n)``, ``step`` ``(K,)``.

    With ``i = a m + b`` (``m = ceil(sqrt(n_t))``), ``expm1(x + y) = (expm1(x) + 1) expm1(y) +
    expm1(x)`` exactly, so only ``2 m`` complex ``expm1`` per mode (the costly part of a step
    response) instead of ``n_t``, all well conditioned; a few ulp from :func:`numpy.expm1` of
    the products.  Real parts clipped at -60 as in :func:`step_outputs`."""
    m = int(math.ceil(math.sqrt(n_t)))
    n_a = -(-n_t // m)
    steps = step[:, None, None]

    def expm1(i: np.ndarray) -> np.ndarray:
        z = lam[:, :, None] * (steps * i)
        return np.expm1(np.maximum(z.real, -60.0) + 1j * z.imag)

    return expm1(m * np.arange(n_a, dtype=float)), expm1(np.arange(m, dtype=float)), n_t


def grid_sum(w: np.ndarray, factors) -> np.ndarray:
    """``sum_n w[k, r, n] expm1(lam[k, n] t_i)`` on :func:`grid_factors`' grids, shape ``(K, r,
    n_t)``, without forming the ``(K, n, n_t)`` exponentials: per coarse time ``a`` it is a
    ``(n,) x (n, m)`` product with the fine factors."""
    coarse, fine, n_t = factors
    K, r = w.shape[:2]
    wc = w[:, :, None, :] * np.swapaxes(coarse + 1.0, 1, 2)[:, None]  # (K, r, n_a, n)
    # einsum, not matmul: a BLAS zgemm here spins OpenBLAS threads (10x slower on a busy CPU);
    # both operands with the summed axis last is einsum's fast (inner-product) loop
    y = np.einsum("kran,kbn->krab", wc, np.ascontiguousarray(np.swapaxes(fine, 1, 2)))
    y += np.einsum("krn,kna->kra", w, coarse)[..., None]
    return y.reshape(K, r, -1)[:, :, :n_t]


def _modal_step(cl: ClosedLoop, rows, eig, col: int):
    """The pieces of a stack's unit-step response in input ``col``: ``(good, lam, coef, C, D)``
    with ``y = sum_n coef_n (exp(lam_n t) - 1) / lam_n + D`` for the loops whose eigenvectors
    are well conditioned (``good``; the others take :func:`step_outputs`' fallback)."""
    C, D = (cl.C, cl.D) if rows is None else (cl.C[:, rows], cl.D[:, rows])
    D = D[:, :, col : col + 1]
    lam, V = np.linalg.eig(cl.A) if eig is None else eig
    good = np.linalg.cond(V) < 1e8
    g = slice(None) if good.all() else np.flatnonzero(good)
    w = np.linalg.solve(V[g], cl.B[g][:, :, col : col + 1].astype(complex))[:, :, 0]
    coef = (C[g] @ V[g]) * w[:, None, :]
    return good, g, lam[g], coef, C, D


def _phi_weights(lam: np.ndarray, coef: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``coef / lam`` (0 for ``|lam| < 1e-12``) and ``coef`` of those near-zero modes (whose
    ``(exp(lam t) - 1) / lam`` is ``t``)."""
    small = np.abs(lam) < 1e-12
    inv = 1.0 / np.where(small, 1.0, lam)
    return coef * np.where(small, 0.0, inv)[:, None, :], coef * small[:, None, :]


def step_outputs_uniform(
    cl: ClosedLoop, t: np.ndarray, rows: slice | None = None, eig=None, col: int = 0
) -> np.ndarray:
    """:func:`step_outputs` of a stack of loops (:func:`close_loop_batch`) to a unit step in
    input ``col``, each on its own uniform time grid from 0 (``t``: ``np.linspace(0, t_end,
    n_t, axis=-1)``, shape ``(K, n_t)``), shape ``(K, n_rows, n_t)``; ``eig``:
    ``np.linalg.eig(cl.A)`` of the stack if already computed."""
    good, g, lam, coef, C, D = _modal_step(cl, rows, eig, col)
    out = np.empty((t.shape[0], C.shape[1], t.shape[1]))
    if good.any():
        tg = t[g]
        E = grid_factors(lam, tg[:, -1] / (t.shape[1] - 1), t.shape[1])
        w_inv, w_small = _phi_weights(lam, coef)
        y = grid_sum(w_inv, E) + w_small.sum(axis=2)[..., None] * tg[:, None]
        out[g] = y.real + D[g]
    for k in np.flatnonzero(~good):  # ill-conditioned eigenvectors: the reference path
        one = ClosedLoop(cl.A[k], cl.B[k][:, col : col + 1], cl.C[k], cl.D[k][:, col : col + 1])
        out[k] = step_outputs(one, t[k], rows)
    return out


def stacked(cl: ClosedLoop) -> ClosedLoop:
    """``cl`` as a stack of one loop (for the ``*_batch`` / ``*_uniform`` functions)."""
    return ClosedLoop(cl.A[None], cl.B[None], cl.C[None], cl.D[None])


def is_uniform_grid(t: np.ndarray) -> bool:
    """``t`` is ``np.linspace(0, t[-1], len(t))`` (what :func:`grid_expm1` evaluates on)."""
    return t.ndim == 1 and t.size > 1 and np.array_equal(t, np.linspace(0.0, t[-1], t.size))


def step_outputs_grid(cl: ClosedLoop, t: np.ndarray, rows: slice | None = None) -> np.ndarray:
    """:func:`step_outputs` of one loop, through :func:`step_outputs_uniform` when ``t`` is a
    uniform grid from 0."""
    if not is_uniform_grid(t):
        return step_outputs(cl, t, rows)
    return step_outputs_uniform(stacked(cl), t[None], rows)[0]


def time_grid(gains: RateGains, tau: float) -> np.ndarray:
    """Times [s] of the transient window the peak deflection is taken over: the placed pair's
    10 / (zeta wn) (about 7 time constants) plus the actuator's 10 tau, 400 points.

    Not the steady state: for roll and pitch the window already covers it (the feed-forward
    deflection), while the yaw plant's steady state is an artifact of holding the bank (a flat
    turn, :mod:`synth.plants`) that a slow third pole only reaches after many seconds."""
    return np.linspace(0.0, time_grid_end(gains, tau), TIME_POINTS)


#: Samples of :func:`time_grid`.
TIME_POINTS = 400


def time_grid_end(gains: RateGains, tau: float) -> float:
    """The last time [s] of :func:`time_grid`."""
    return 10.0 / (gains.zeta * gains.wn) + 10.0 * tau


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
    return refined_peak(t, np.abs(step_outputs(cl, t, slice(1, 2))[0])) * abs(command)


def refined_peak(t: np.ndarray, y: np.ndarray) -> float:
    """``max(y)`` over the grid ``t``, refined by a parabola through the largest sample and its
    neighbours (uniform grids only)."""
    i = int(np.argmax(y))
    peak = float(y[i])
    if 0 < i < len(y) - 1 and math.isclose(t[i + 1] - t[i], t[i] - t[i - 1], rel_tol=1e-6):
        a, b, c = y[i - 1], y[i], y[i + 1]
        den = a - 2.0 * b + c
        if den < 0.0:
            peak = float(b - 0.125 * (a - c) ** 2 / den)
    return peak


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
    """The response to a rate step of ``command`` [rad/s]; deflection with the input's sign.
    ``t``: a uniform grid from 0 (``np.linspace(0, t_end, n)``; else evaluated sample by
    sample, :func:`step_outputs`)."""
    y = step_outputs_grid(cl, t) * command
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

    Independent of the gains, so the bandwidth search evaluates it once per axis.  Modal form
    ``sum_n r_n / (j omega - lambda_n)`` (one eigen-decomposition instead of a solve per
    frequency), by solves when the eigenvectors are ill-conditioned
    (:func:`rate_frequency_response_solve`).
    """
    A, B, C = (np.asarray(m, float) for m in (aug.A, aug.B, aug.C))
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) >= 1e8:
        return rate_frequency_response_solve(aug, omega)
    res = (C[0] @ V) * np.linalg.solve(V, B[:, 0].astype(complex))
    return (res[None, :] / (1j * omega[:, None] - lam[None, :])).sum(axis=1)


def rate_frequency_response_solve(aug: control.StateSpace, omega: np.ndarray) -> np.ndarray:
    """:func:`rate_frequency_response` by a linear solve per frequency (the reference)."""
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
    k = np.floor((phase + 180.0) / 360.0)  # phase crosses -180 + 360 k between changes of k
    cross = np.signbit(lm[:-1]) != np.signbit(lm[1:])
    return _margins_at(omega, lw, lm, phase, k, cross, k[:-1] != k[1:], w_min)


def margins_from_responses(omega: np.ndarray, loops: np.ndarray, w_min) -> list[Margins]:
    """:func:`margins_from_response` of each row of ``loops`` (shape ``(K, len(omega))``),
    ``w_min`` one per row, all crossings of all rows interpolated at once (the same formulas
    and the same choice of crossing as the loop over crossings of :func:`_margins_at`)."""
    K = loops.shape[0]
    mag = np.abs(loops)
    phase = np.degrees(unwrap(np.angle(loops)))
    lw, lm = np.log(omega), np.log(np.maximum(mag, 1e-300))
    k = np.floor((phase + 180.0) / 360.0)
    w_min = np.broadcast_to(np.asarray(w_min, float), (K,))
    above = omega[None, :-1] >= w_min[:, None]
    # phase margin: at each gain crossover; per row the first one of smallest |margin|
    r, i = np.nonzero((np.signbit(lm[:, :-1]) != np.signbit(lm[:, 1:])) & above)
    f = lm[r, i] / (lm[r, i] - lm[r, i + 1])
    ph = phase[r, i] + f * (phase[r, i + 1] - phase[r, i])
    m = (ph + 180.0 + 180.0) % 360.0 - 180.0
    pm, wgc = np.full(K, math.inf), np.full(K, math.nan)
    first = _first_min(r, np.abs(m))
    pm[r[first]] = m[first]
    wgc[r[first]] = np.exp(lw[i[first]] + f[first] * (lw[i[first] + 1] - lw[i[first]]))
    # gain margins: at each -180 + 360 k crossing; increase: first smallest g >= 0, reduction:
    # largest g < 0
    r, i = np.nonzero((k[:, :-1] != k[:, 1:]) & above)
    target = 360.0 * np.maximum(k[r, i], k[r, i + 1]) - 180.0
    f = (target - phase[r, i]) / (phase[r, i + 1] - phase[r, i])
    g = -20.0 * (lm[r, i] + f * (lm[r, i + 1] - lm[r, i])) / math.log(10.0)
    gm, wpc, red = np.full(K, math.inf), np.full(K, math.nan), np.full(K, -math.inf)
    pos = np.flatnonzero(g >= 0.0)
    first = pos[_first_min(r[pos], g[pos])]
    gm[r[first]] = g[first]
    wpc[r[first]] = np.exp(lw[i[first]] + f[first] * (lw[i[first] + 1] - lw[i[first]]))
    neg = g < 0.0
    np.maximum.at(red, r[neg], g[neg])
    return [
        Margins(float(gm[q]), float(pm[q]), float(wpc[q]), float(wgc[q]), float(red[q]))
        for q in range(K)
    ]


def unwrap(p: np.ndarray) -> np.ndarray:
    """``np.unwrap(p, axis=-1)`` (the same numbers), the modulo taken only where a jump needs
    one (``np.mod`` of every sample is most of ``np.unwrap``'s cost)."""
    dd = np.diff(p, axis=-1)
    jump = np.abs(dd) >= math.pi
    correct = np.zeros_like(dd)
    if jump.any():
        d = dd[jump]
        dmod = np.mod(d + math.pi, 2.0 * math.pi) - math.pi
        dmod[(dmod == -math.pi) & (d > 0)] = math.pi
        correct[jump] = dmod - d
    up = np.array(p, dtype=float)
    up[..., 1:] = p[..., 1:] + np.cumsum(correct, axis=-1)
    return up


def _first_min(rows: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Per distinct ``rows`` (sorted, as from ``np.nonzero``), the position of the first
    smallest of ``values``."""
    if rows.size == 0:
        return rows
    order = np.lexsort((np.arange(rows.size), values, rows))
    ro = rows[order]
    return order[np.r_[True, ro[1:] != ro[:-1]]]


def _margins_at(omega, lw, lm, phase, k, cross, kcross, w_min: float) -> Margins:
    """The crossings of one loop (:func:`margins_from_responses`)."""
    pm, wgc = math.inf, math.nan
    idx = np.flatnonzero(cross)
    for i in idx[omega[idx] >= w_min]:
        f = lm[i] / (lm[i] - lm[i + 1])
        ph = phase[i] + f * (phase[i + 1] - phase[i])
        m = (ph + 180.0 + 180.0) % 360.0 - 180.0  # phase margin wrapped to [-180, 180)
        if abs(m) < abs(pm):
            pm, wgc = m, float(np.exp(lw[i] + f * (lw[i + 1] - lw[i])))
    gm_db, wpc, red_db = math.inf, math.nan, -math.inf
    ks = np.flatnonzero(kcross)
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
