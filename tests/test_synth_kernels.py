"""The compiled kernels (synth.kernels) against their plain NumPy algorithms, kept here as the
reference: the loop margins (synth.loops.margins) of random and of real loop frequency
responses, the batched time propagation of closed loops, the Hessenberg frequency responses.
Equal to rounding (1e-9 relative)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_synth_support import synthetic_linear

from synth import loops as L
from synth import scenario as S
from synth.kernels import hessenberg, hessenberg_responses, propagate
from synth.uncertainty import Uncertainty

TS = 0.004


def loop_transfer(R, Y, ff, kp, ki, omega, sample_time):
    """``L(e^{j w Ts})`` (nc, len(omega)) of PI + FF candidates (nc,) broken at the controller
    output, from the responses of synth.loops.broken_loop_response (the reference of the fused
    kernel)."""
    z = np.exp(1j * omega * sample_time)
    ff, kp, ki = (np.asarray(a, float)[:, None] for a in (ff, kp, ki))
    return -(ff * R[None] + (kp + ki * sample_time / (z[None] - 1.0)) * (R - Y)[None])


def _first_min(rows: np.ndarray, values: np.ndarray) -> np.ndarray:
    if rows.size == 0:
        return rows
    order = np.lexsort((np.arange(rows.size), values, rows))
    ro = rows[order]
    return order[np.r_[True, ro[1:] != ro[:-1]]]


def reference_margins(omega, loops, w_min=0.0):
    """The margins in NumPy: unwrapped phase, crossings found by sign changes, log-linear
    interpolation (the algorithm of synth.loops.margins)."""
    loops = np.atleast_2d(loops)
    K = loops.shape[0]
    mag = np.abs(loops)
    phase = np.degrees(np.unwrap(np.angle(loops), axis=-1))
    lw, lm = np.log(omega), np.log(np.maximum(mag, 1e-300))
    above = omega[None, :-1] >= w_min
    r, i = np.nonzero((np.signbit(lm[:, :-1]) != np.signbit(lm[:, 1:])) & above)
    f = lm[r, i] / (lm[r, i] - lm[r, i + 1])
    ph = phase[r, i] + f * (phase[r, i + 1] - phase[r, i])
    pmv = (ph + 360.0) % 360.0 - 180.0
    pm, wgc = np.full(K, math.inf), np.full(K, math.nan)
    first = _first_min(r, np.abs(pmv))
    pm[r[first]] = pmv[first]
    wgc[r[first]] = np.exp(lw[i[first]] + f[first] * (lw[i[first] + 1] - lw[i[first]]))
    k = np.floor((phase + 180.0) / 360.0)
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
    return {"gm_db": gm, "pm_deg": pm, "w_pc": wpc, "w_gc": wgc, "gr_db": red}


def _same(a, b):
    for key in ("gm_db", "pm_deg", "w_pc", "w_gc", "gr_db"):
        np.testing.assert_allclose(a[key], b[key], rtol=1e-9, atol=1e-9, err_msg=key)


def test_margins_of_real_loops_equal_the_numpy_algorithm():
    """Roll and the coupled yaw loop of a synthetic aircraft on every corner, a grid of gains
    (crossings above and below 0 dB, several -180 deg crossings, a slow-crossing floor)."""
    lin = synthetic_linear()
    omega = L.frequency_grid(TS)
    kp = np.geomspace(0.002, 2.0, 25)
    ki = np.geomspace(0.01, 20.0, 25)
    scenarios = [
        S.single_loop(lin, "roll", 0.05, 0.5, math.radians(20), TS),
        S.turn_entry(
            lin, (0.05, 0.05, 0.5), 0.1, math.radians(20), math.radians(60), math.radians(25), TS
        ),
    ]
    n_gm = 0
    for scn in scenarios:
        for v in Uncertainty().corners()[::5]:
            R, Y = L.broken_loop_response(
                scn.plant(v), scn.loop, omega, (scn.ff, scn.kp, scn.ki), scn._Rx(scn.plant(v))
            )
            ff = np.full(kp.size, 0.03)
            loops = loop_transfer(R, Y, ff, kp, ki, omega, TS)
            for w_min in (0.0, 1.2):
                got = L.margins(omega, R, Y, ff, kp, ki, TS, w_min)
                _same(got, reference_margins(omega, loops, w_min))
                n_gm += int(np.isfinite(got["gm_db"]).sum())
    assert n_gm > 50  # the comparison covered finite gain margins, not only "never crossed"


def test_margins_of_random_responses_equal_the_numpy_algorithm():
    rng = np.random.default_rng(7)
    omega = np.geomspace(0.05, 700.0, 240)
    phase = np.cumsum(rng.normal(-0.05, 0.3, (200, omega.size)), axis=1)
    mag = np.exp(np.cumsum(rng.normal(-0.02, 0.4, (200, omega.size)), axis=1) + 1.0)
    loops = mag * np.exp(1j * phase)
    # each row measured on its own: ff = 1, kp = ki = 0 makes the loop transfer -R = loops
    got = {k: [] for k in ("gm_db", "pm_deg", "w_pc", "w_gc", "gr_db")}
    for row in loops:
        m = L.margins(omega, -row, np.zeros_like(row), [1.0], [0.0], [0.0], TS)
        for k in got:
            got[k].append(m[k][0])
    got = {k: np.array(v) for k, v in got.items()}
    _same(got, reference_margins(omega, loops))
    assert np.isfinite(got["pm_deg"]).any() and np.isfinite(got["gm_db"]).any()


@pytest.mark.parametrize("q", [1, 2, 3])
def test_propagate_equals_the_matrix_recursion(q):
    rng = np.random.default_rng(3)
    nc, N, n = 5, 9, 40
    A = rng.normal(0, 0.3, (nc, N, N))
    SB = rng.normal(0, 1.0, (nc, N, q))
    rows = np.array([0, 4, 8])
    got = propagate(A, SB, rows, n)
    Z = np.zeros((nc, N, q))
    for k in range(n):
        np.testing.assert_allclose(
            got[:, k], np.swapaxes(Z[:, rows, :], 1, 2), rtol=1e-12, atol=1e-12
        )
        Z = A @ Z + SB


@pytest.mark.parametrize("stride", [1, 3])
def test_strided_columns_equal_sample_by_sample_simulation(stride):
    """simulate_columns with a stride: every stride-th sample of the per-sample recursion."""
    lin = synthetic_linear()
    scn = S.single_loop(lin, "pitch", 0.05, 0.5, math.radians(20), TS)
    v = Uncertainty().corners()[-1]
    A, Bu, rows = scn._build(
        [scn.plant(v)], np.zeros(2, np.int64), np.array([0.02, 0.05]), np.array([0.3, 0.9]), None
    )
    n = 30
    got = S.simulate_columns(A, Bu, n, rows, stride)
    Z = np.zeros_like(Bu)
    ref = []
    for _ in range(n * stride):
        ref.append(np.swapaxes(Z[:, rows, :], 1, 2))
        Z = A @ Z + Bu
    ref = np.stack(ref[::stride], axis=1)
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12)


def test_hessenberg_reduction_and_its_frequency_responses():
    """A = Q H Q^T with H upper Hessenberg and Q orthogonal; C (zI - H)^-1 b equal to a dense
    solve at every z (the broken-loop responses)."""
    rng = np.random.default_rng(11)
    A = rng.normal(0, 0.4, (11, 11))
    H, Q = hessenberg(A)
    np.testing.assert_allclose(Q @ H @ Q.T, A, atol=1e-13)
    np.testing.assert_allclose(Q.T @ Q, np.eye(11), atol=1e-13)
    assert np.abs(np.tril(H, -2)).max() == 0.0
    b, C = rng.normal(size=11), rng.normal(size=(2, 11))
    z = np.exp(1j * np.geomspace(0.01, 3.1, 50))
    got = hessenberg_responses(
        H.astype(complex), (Q.T @ b).astype(complex), (C @ Q).astype(complex), z
    )
    ref = np.array([C @ np.linalg.solve(zz * np.eye(11) - A, b) for zz in z])
    np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-12)


def test_fused_pi_margins_equal_margins_of_the_loop_transfers():
    lin = synthetic_linear()
    scn = S.turn_entry(
        lin, (0.05, 0.05, 0.5), 0.1, math.radians(20), math.radians(60), math.radians(25), TS
    )
    omega = np.asarray(L.frequency_grid(TS))
    v = Uncertainty().corners()[-1]
    p = scn.plant(v)
    R, Y = L.broken_loop_response(p, 1, omega, (scn.ff, scn.kp, scn.ki), scn._Rx(p))
    kp, ki = np.geomspace(0.01, 1.0, 60), np.geomspace(0.01, 3.0, 60)[::-1].copy()
    ff = np.linspace(0.0, 0.2, 60)
    got = L.margins(omega, R, Y, ff, kp, ki, TS, 1.0)
    _same(got, reference_margins(omega, loop_transfer(R, Y, ff, kp, ki, omega, TS), 1.0))
    assert np.isfinite(got["pm_deg"]).sum() > 10


def step_metrics(t: np.ndarray, y: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, ...]:
    """Overshoot [% of target] and 10-90 % rise time [s] of responses ``y`` (..., n) sampled at
    ``t``, ``target`` of shape ``y.shape[:-1]`` (the NumPy rule of the compiled quantities)."""
    tgt = np.asarray(target, float)[..., None]
    rel = y / np.where(tgt == 0, np.nan, tgt)
    os_ = np.maximum(np.nanmax(rel, axis=-1) - 1.0, 0.0) * 100.0
    i10 = np.argmax(rel >= 0.1, axis=-1)
    i90 = np.argmax(rel >= 0.9, axis=-1)
    reached = (rel >= 0.9).any(axis=-1)
    rise = np.where(reached, t[i90] - t[i10], np.inf)
    return os_, rise


def reference_step_quantities(scn, y, betas, stride=S.DESIGN_STRIDE):
    """The rate-step quantities in NumPy (the algorithm of Scenario.step_quantities)."""
    t = np.arange(y.shape[1]) * scn.sample_time * stride
    cmd, F = scn.command, float(scn.ff[scn.loop])
    bF = np.asarray(betas, float)[..., None] * F
    step_rate = (bF * y[..., 0, 0] + y[..., 1, 0]) * cmd
    step_surf = (bF * y[..., 0, 1] + y[..., 1, 1]) * cmd
    os_, rise = step_metrics(t, step_rate, np.full(step_rate.shape[:-1], cmd))
    iae = np.abs(cmd - step_rate).sum(axis=-1) * (t[1] - t[0]) / abs(cmd)
    peak = np.abs(step_surf).max(axis=-1)
    return {"overshoot": os_, "peak": peak, "rise": rise, "iae": iae}


def reference_turn_quantities(scn, y3, stride=S.DESIGN_STRIDE):
    """The turn-entry quantities in NumPy (the algorithm of Scenario.turn_quantities)."""
    t = np.arange(y3.shape[1]) * scn.sample_time * stride
    shift = max(1, int(round(scn.pulse / (scn.sample_time * stride))))
    y = y3[:, :, 0, :] * scn.roll_command
    y = y - np.concatenate([np.zeros((y.shape[0], shift, 3)), y[:, :-shift]], axis=1)
    target = scn.turn_gain * y[:, -1, 2]
    _, rise = step_metrics(t, y[:, :, 0], target)
    os_ = S.turn_overshoot(y[:, :, 0], scn.turn_gain * y[:, :, 2], target)
    err = np.abs(scn.turn_gain * y[:, :, 2] - y[:, :, 0]).sum(axis=-1)
    iae = err * (t[1] - t[0]) / np.abs(np.where(target == 0, np.nan, target))
    peak = np.abs(y[:, :, 1]).max(axis=1)
    return {"overshoot": os_, "peak": peak, "rise": rise, "iae": iae}


def _same_quantities(got, ref):
    for key in ("overshoot", "peak", "rise", "iae"):
        np.testing.assert_allclose(got[key], ref[key], rtol=1e-9, atol=1e-12, err_msg=key)


def test_step_and_turn_quantities_equal_the_numpy_algorithm():
    """Simulated responses of a grid of gains (well damped to unstable) on several corners,
    betas broadcast to (nb, nc), and rows holding NaN and inf samples."""
    lin = synthetic_linear()
    kp = np.geomspace(0.002, 5.0, 30)
    ki = np.geomspace(0.01, 80.0, 30)[::-1].copy()
    roll = S.single_loop(lin, "roll", 0.05, 0.5, math.radians(20), TS)
    yaw = S.turn_entry(
        lin, (0.05, 0.05, 0.5), 0.1, math.radians(20), math.radians(60), math.radians(25), TS
    )
    betas = np.array([[1.0], [0.55], [0.2]])
    n_over = 0
    for v in Uncertainty().corners()[::7]:
        (y,) = roll.simulate([(v, kp, ki, None)])
        got = roll.step_quantities(y, betas)
        _same_quantities(got, reference_step_quantities(roll, y, betas))
        assert got["overshoot"].shape == (3, kp.size)
        n_over += int((got["overshoot"] > 30).sum())
        (y3,) = yaw.simulate([(v, kp, ki, 0.1 * yaw.ff[1])])
        _same_quantities(yaw.turn_quantities(y3), reference_turn_quantities(yaw, y3))
    assert n_over > 0  # the grid reached overshooting designs, not only sluggish ones
    y = roll.simulate([(Uncertainty().corners()[0], kp[:4], ki[:4], None)])[0].copy()
    y[0, 5:, 1, 0] = np.nan
    y[1, 7, :, 1] = np.nan
    y[2, 9:, 0, 0] = np.inf
    with np.errstate(invalid="ignore"):
        _same_quantities(
            roll.step_quantities(y, np.full(4, 0.7)),
            reference_step_quantities(roll, y, np.full(4, 0.7)),
        )
