"""Compiled inner loops of the design search (numba): the batched time propagation of the
closed loops and the loop margins of a batch of frequency responses.

Both are small-matrix loops (10-20 states, 240 frequencies) run thousands of times per design,
where NumPy's per-call overhead costs more than the arithmetic; compiled, they run at the
speed of the arithmetic.  Each is the plain algorithm of its NumPy reference in
``tests/test_synth_kernels.py``, which checks them against each other.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = [
    "close_loops",
    "propagate",
    "strided_propagate",
    "error_responses",
    "pi_margin_rows",
    "pi_row_margins",
    "hessenberg",
    "hessenberg_responses",
    "hessenberg_responses_stack",
    "step_quantity_rows",
    "turn_quantity_rows",
]

_JIT = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}


@numba.njit(**_JIT)
def propagate(As: np.ndarray, SB: np.ndarray, rows: np.ndarray, n: int) -> np.ndarray:
    """``Z[k+1] = As Z[k] + SB`` from ``Z[0] = 0`` for every candidate (``As`` (nc, N, N),
    ``SB`` (nc, N, q)): the rows ``rows`` of ``Z[k]``, (nc, n, q, len(rows))."""
    nc, N, _ = As.shape
    q = SB.shape[2]
    R = rows.size
    out = np.empty((nc, n, q, R))
    Z = np.zeros((q, N))
    Zn = np.zeros((q, N))
    At = np.empty((N, N))
    for c in range(nc):
        # column-major copy: the update below runs along contiguous columns (vectorisable),
        # each entry summed in the same order as a row-by-column dot product
        for i in range(N):
            for j in range(N):
                At[j, i] = As[c, i, j]
        Z[:] = 0.0
        for k in range(n):
            for a in range(q):
                for r in range(R):
                    out[c, k, a, r] = Z[a, rows[r]]
            if k == n - 1:
                break
            if q == 2:  # the search's two columns (roll, pitch) in one pass over the matrix
                for i in range(N):
                    Zn[0, i] = 0.0
                    Zn[1, i] = 0.0
                for j in range(N):
                    z0 = Z[0, j]
                    z1 = Z[1, j]
                    for i in range(N):
                        t = At[j, i]
                        Zn[0, i] += t * z0
                        Zn[1, i] += t * z1
                for i in range(N):
                    Zn[0, i] += SB[c, i, 0]
                    Zn[1, i] += SB[c, i, 1]
            else:
                for a in range(q):
                    for i in range(N):
                        Zn[a, i] = 0.0
                    for j in range(N):
                        zj = Z[a, j]
                        for i in range(N):
                            Zn[a, i] += At[j, i] * zj
                    for i in range(N):
                        Zn[a, i] += SB[c, i, a]
            Z, Zn = Zn, Z
    return out


@numba.njit(**_JIT)
def close_loops(A0, B0, which, ff, kp, ki, Rx, Cy, ns: int, L: int, Ts: float):
    """The closed loops of candidates on a stack of plants of one layout
    (:func:`synth.loops.closed_loop_stack`): ``A0`` (V, N, N), ``B0`` (V, N, 2 m) the plants'
    gain-independent parts, candidate ``c`` on plant ``which[c]`` with gains rows ``ff, kp, ki``
    (nc, m); ``Rx``, ``Cy`` (m, ns) the set-point's state dependence and the rate outputs;
    ``ns`` plant states, ``L`` delay-line length, ``Ts`` [s].  Returns ``(A, B)``."""
    nc = which.size
    N = A0.shape[1]
    m = kp.shape[1]
    A = np.empty((nc, N, N))
    B = np.empty((nc, N, B0.shape[2]))
    for c in range(nc):
        # copied by loops: a slice assignment compiles numba's shape-error formatting
        # (seconds of a machine's first run)
        w = which[c]
        for i in range(N):
            for k in range(N):
                A[c, i, k] = A0[w, i, k]
            for k in range(B0.shape[2]):
                B[c, i, k] = B0[w, i, k]
        for j in range(m):
            d0, integ = ns + j * L, ns + m * L + j
            # c_j = FF r + kp (r - y) + ki I,  r = Rx x + w
            g = ff[c, j] + kp[c, j]
            for i in range(ns):
                A[c, d0, i] = g * Rx[j, i] - kp[c, j] * Cy[j, i]
            A[c, d0, integ] = ki[c, j]
            B[c, d0, j] = g
            for i in range(ns):
                A[c, integ, i] = Ts * (Rx[j, i] - Cy[j, i])
    return A, B


@numba.njit(**_JIT)
def strided_propagate(A: np.ndarray, B: np.ndarray, rows: np.ndarray, n: int, stride: int):
    """Step responses from rest of every column of ``B`` (nc, N, q) through ``A`` (nc, N, N),
    one sample every ``stride`` steps: :func:`propagate` of ``A^s`` and ``(I + A + ... +
    A^(s-1)) B`` (a constant input held over the ``s`` steps), formed here per candidate."""
    nc, N, _ = A.shape
    q = B.shape[2]
    As = np.empty((nc, N, N))
    SB = np.empty((nc, N, q))
    P = np.empty((N, N))
    S = np.empty((N, N))
    for c in range(nc):
        P[:] = 0.0
        S[:] = 0.0
        for i in range(N):
            P[i, i] = 1.0
        for _ in range(stride):
            S += P
            P = P @ np.ascontiguousarray(A[c])
        SBc = S @ np.ascontiguousarray(B[c])
        for i in range(N):  # copied by loops, not slice assignments (see close_loops)
            for k in range(N):
                As[c, i, k] = P[i, k]
            for k in range(q):
                SB[c, i, k] = SBc[i, k]
    return propagate(As, SB, rows, n)


@numba.njit(**_JIT)
def _row_margins(omega, lw, loop, w_min, mag, out):
    """The margins of one loop frequency response ``loop`` (W,) into ``out`` (5,): gain margin
    [dB], phase margin [deg], phase crossover [rad/s], gain crossover [rad/s], gain-reduction
    margin [dB] (:func:`synth.loops.margins`); ``mag``: a work array (W,) (``|L|^2``).

    The algorithm of the NumPy reference (unwrapped phase, crossings by sign changes, log-linear
    interpolation), with the logarithms and phases taken only at the intervals that can hold a
    crossing: a gain crossing changes the side of ``|L| = 1``; a -180 deg crossing of the
    unwrapped phase needs ``Im L`` to change sign (or vanish), since two samples in the same open
    half-plane are joined by an arc of it.  The phase of an interval is measured from its first
    sample (the unwrapped phase less whole turns, which the crossings do not see)."""
    W = loop.size
    for i in range(W):  # squared: the side of |L| = 1 without a square root
        mag[i] = loop[i].real * loop[i].real + loop[i].imag * loop[i].imag
    ln10 = math.log(10.0)
    deg = 180.0 / math.pi
    pm, wgc, best = math.inf, math.nan, math.inf
    gm, wpc, red = math.inf, math.nan, -math.inf
    for i in range(W - 1):
        if omega[i] < w_min:
            continue
        z0, z1 = loop[i], loop[i + 1]
        gain_x = (mag[i] < 1.0) != (mag[i + 1] < 1.0)
        same_half = (z0.imag > 0.0 and z1.imag > 0.0) or (z0.imag < 0.0 and z1.imag < 0.0)
        if not gain_x and same_half:
            continue
        r0 = math.atan2(z0.imag, z0.real)
        r1 = math.atan2(z1.imag, z1.real)
        d = r1 - r0
        corr = 0.0  # np.unwrap's correction of this interval (period 2 pi)
        if not abs(d) < math.pi:
            dm = (d + math.pi) % (2.0 * math.pi) - math.pi
            if dm == -math.pi and d > 0:
                dm = math.pi
            corr = dm - d
        p0 = r0 * deg
        p1 = (r1 + corr) * deg
        l0 = math.log(max(abs(z0), 1e-300))
        l1 = math.log(max(abs(z1), 1e-300))
        if gain_x:
            f = l0 / (l0 - l1)
            p = p0 + f * (p1 - p0)
            pmv = (p + 360.0) % 360.0 - 180.0
            if abs(pmv) < best:
                best = abs(pmv)
                pm = pmv
                wgc = math.exp(lw[i] + f * (lw[i + 1] - lw[i]))
        k0 = math.floor((p0 + 180.0) / 360.0)
        k1 = math.floor((p1 + 180.0) / 360.0)
        if k0 != k1:
            target = 360.0 * max(k0, k1) - 180.0
            f = (target - p0) / (p1 - p0)
            g = -20.0 * (l0 + f * (l1 - l0)) / ln10
            if g >= 0.0:
                if g < gm:
                    gm = g
                    wpc = math.exp(lw[i] + f * (lw[i + 1] - lw[i]))
            elif g > red:
                red = g
    out[0], out[1], out[2], out[3], out[4] = gm, pm, wpc, wgc, red


@numba.njit(**_JIT)
def error_responses(omega, R, Y, sample_time):
    """``(D, E)`` (V, W): the error response ``R - Y`` of broken-loop responses ``R``, ``Y``
    (V, W) on ``omega`` [rad/s] and the integrator's ``D / (z - 1)``."""
    V, W = R.shape
    D = np.empty((V, W), dtype=np.complex128)
    E = np.empty((V, W), dtype=np.complex128)
    for i in range(W):
        zm1 = np.exp(1j * omega[i] * sample_time) - 1.0
        for v in range(V):
            D[v, i] = R[v, i] - Y[v, i]
            E[v, i] = D[v, i] / zm1
    return D, E


@numba.njit(**_JIT)
def pi_margin_rows(omega, R, Y, which, ff, kp, ki, sample_time, w_min) -> np.ndarray:
    """The margins (K, 5) (:func:`_row_margins`) of the PI + FF loop transfers
    ``L = -(ff R + (kp + ki Ts / (z - 1)) (R - Y))`` of candidates ``ff, kp, ki`` (K,) on the
    broken-loop responses ``R[which], Y[which]`` (``R``, ``Y`` (V, W): one row per variant),
    each formed only while its row is measured (:func:`synth.loops.margins`)."""
    K, W = kp.size, omega.size
    out = np.empty((K, 5))
    lw = np.log(omega)
    mag = np.empty(W)
    # per variant row: the error response D = R - Y and D / (z - 1) (the integrator's), so
    # that a candidate's loop transfer is three complex multiply-adds per frequency
    D, E = error_responses(omega, R, Y, sample_time)
    loop = np.empty(W, dtype=np.complex128)
    for r in range(K):
        v = which[r]
        pi_row_margins(omega, lw, R[v], D[v], E[v], ff[r], kp[r], ki[r], sample_time, w_min,
                       loop, mag, out[r])  # fmt: skip
    return out


@numba.njit(**_JIT)
def pi_row_margins(omega, lw, R, D, E, ff, kp, ki, sample_time, w_min, loop, mag, out) -> None:
    """The margins (5,) into ``out`` (:func:`_row_margins`) of one candidate's loop transfer
    ``L = -(ff R + kp D + ki Ts E)`` from one variant's responses ``R``, ``D = R - Y`` and
    ``E = D / (z - 1)`` (W,) (:func:`error_responses`); ``loop``, ``mag`` work arrays (W,)."""
    kt = ki * sample_time
    for i in range(omega.size):
        loop[i] = -(ff * R[i] + kp * D[i] + kt * E[i])
    _row_margins(omega, lw, loop, w_min, mag, out)


@numba.njit(**_JIT)
def hessenberg_responses(H: np.ndarray, b: np.ndarray, C: np.ndarray, z: np.ndarray):
    """``C (z I - H)^-1 b`` at every ``z`` for an upper Hessenberg ``H`` (k, k): (len(z),
    len(C)) complex.  Gaussian elimination with partial pivoting between neighbouring rows,
    O(k^2) per frequency (the frequency responses of the loop margins)."""
    k = H.shape[0]
    nz = z.size
    out = np.empty((nz, C.shape[0]), dtype=np.complex128)
    M = np.empty((k, k), dtype=np.complex128)
    x = np.empty(k, dtype=np.complex128)
    for f in range(nz):
        for i in range(k):
            for j in range(k):
                M[i, j] = -H[i, j]
            M[i, i] += z[f]
            x[i] = b[i]
        # forward elimination: only the subdiagonal entry is below the pivot
        for i in range(k - 1):
            a, d = M[i + 1, i], M[i, i]  # squared magnitudes: no square root per row
            if a.real * a.real + a.imag * a.imag > d.real * d.real + d.imag * d.imag:
                for j in range(i, k):
                    t = M[i, j]
                    M[i, j] = M[i + 1, j]
                    M[i + 1, j] = t
                t = x[i]
                x[i] = x[i + 1]
                x[i + 1] = t
            if M[i + 1, i] != 0:
                r = M[i + 1, i] / M[i, i]
                for j in range(i + 1, k):
                    M[i + 1, j] -= r * M[i, j]
                x[i + 1] -= r * x[i]
        for i in range(k - 1, -1, -1):
            s = x[i]
            for j in range(i + 1, k):
                s -= M[i, j] * x[j]
            x[i] = s / M[i, i]
        for c in range(C.shape[0]):
            s = 0.0 + 0.0j
            for i in range(k):
                s += C[c, i] * x[i]
            out[f, c] = s
    return out


@numba.njit(**_JIT)
def _reflect_columns(M: np.ndarray, v: np.ndarray, start: int, vn: float) -> None:
    """``M <- M P`` in place, ``P = I - 2 v v^T / vn`` with ``v`` zero before ``start``."""
    k = v.size
    for i in range(M.shape[0]):
        s = 0.0
        for j in range(start, k):
            s += M[i, j] * v[j]
        s *= 2.0 / vn
        for j in range(start, k):
            M[i, j] -= s * v[j]


@numba.njit(**_JIT)
def hessenberg(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(H, Q)`` with ``A = Q H Q^T``, ``H`` upper Hessenberg, ``Q`` orthogonal (Householder
    reflections; a small real matrix)."""
    k = A.shape[0]
    H = A.copy()
    Q = np.eye(k)
    v = np.empty(k)
    for c in range(k - 2):
        alpha = 0.0
        for i in range(c + 1, k):
            alpha += H[i, c] * H[i, c]
        alpha = math.sqrt(alpha)
        if alpha == 0.0:
            continue
        if H[c + 1, c] > 0:
            alpha = -alpha
        vn = 0.0
        for i in range(k):
            v[i] = 0.0
        v[c + 1] = H[c + 1, c] - alpha
        for i in range(c + 2, k):
            v[i] = H[i, c]
        for i in range(c + 1, k):
            vn += v[i] * v[i]
        if vn == 0.0:
            continue
        # H = P H P, Q = Q P with P = I - 2 v v^T / (v^T v)
        for j in range(k):
            s = 0.0
            for i in range(c + 1, k):
                s += v[i] * H[i, j]
            s *= 2.0 / vn
            for i in range(c + 1, k):
                H[i, j] -= s * v[i]
        _reflect_columns(H, v, c + 1, vn)
        _reflect_columns(Q, v, c + 1, vn)
        for i in range(c + 2, k):
            H[i, c] = 0.0
    return H, Q


@numba.njit(**_JIT)
def hessenberg_responses_stack(A: np.ndarray, g: np.ndarray, C: np.ndarray, z: np.ndarray):
    """``C (z I - A_v)^-1 g_v`` of each of a stack ``A`` (V, k, k), ``g`` (V, k): (V, len(z),
    len(C)) complex; per matrix its Hessenberg form ``A = Q H Q^T`` (:func:`hessenberg`) and
    :func:`hessenberg_responses` of ``(H, Q^T g, C Q)``."""
    V = A.shape[0]
    out = np.empty((V, z.size, C.shape[0]), dtype=np.complex128)
    for v in range(V):
        H, Q = hessenberg(np.ascontiguousarray(A[v]))
        b = (Q.T @ np.ascontiguousarray(g[v])).astype(np.complex128)
        CQ = (C @ Q).astype(np.complex128)
        r = hessenberg_responses(H.astype(np.complex128), b, CQ, z)
        for f in range(z.size):  # copied by a loop, not a slice assignment (see close_loops)
            for c in range(C.shape[0]):
                out[v, f, c] = r[f, c]
    return out


@numba.njit(**_JIT)
def _rise(t, rel) -> float:
    """10-90 % rise time [s] of a response relative to its target (first samples at or above
    each level; inf if 90 % is never reached)."""
    i10, i90 = -1, -1
    for k in range(rel.size):
        if i10 < 0 and rel[k] >= 0.1:
            i10 = k
        if rel[k] >= 0.9:
            i90 = k
            break
    if i90 < 0:
        return math.inf
    return t[i90] - t[max(i10, 0)]


@numba.njit(**_JIT)
def step_quantity_rows(y, which, bF, cmd, t) -> np.ndarray:
    """Rate-step quantities (K, 4) -- overshoot [%], peak deflection [rad], 10-90 % rise [s],
    IAE [s] -- of pairs ``k``: response ``y[which[k]]`` ((nc, n, 2, 2): columns FF part and
    feedback part, rows rate and surface) with the feed-forward ``bF[k]`` [rad per rad/s]
    (:meth:`synth.scenario.Scenario.step_quantities`; NaN as NumPy's: the overshoot ignores
    NaN samples, the peak and the IAE do not)."""
    K, n = which.size, t.size
    out = np.empty((K, 4))
    rate = np.empty(n)
    rel = np.empty(n)
    dt = t[1] - t[0]
    for r in range(K):
        c, b = which[r], bF[r]
        top, have, peak, err = -math.inf, False, 0.0, 0.0
        for k in range(n):
            rate[k] = (b * y[c, k, 0, 0] + y[c, k, 1, 0]) * cmd
            surf = abs((b * y[c, k, 0, 1] + y[c, k, 1, 1]) * cmd)
            rel[k] = rate[k] / cmd if cmd != 0 else math.nan
            if rel[k] == rel[k]:
                have = True
                top = max(top, rel[k])
            peak = surf if surf != surf or surf > peak or k == 0 else peak
            err += abs(cmd - rate[k])
        out[r, 0] = max(top - 1.0, 0.0) * 100.0 if have else math.nan
        out[r, 1] = peak
        out[r, 2] = _rise(t, rel)
        out[r, 3] = err * dt / abs(cmd)
    return out


@numba.njit(**_JIT)
def turn_quantity_rows(y3, roll_command, shift, turn_gain, t) -> np.ndarray:
    """Turn-entry quantities (K, 4) as :func:`step_quantity_rows` of raw responses ``y3`` (K,
    n, 1, 3) (rows yaw rate, rudder, bank) to a roll-rate step: the pulse's response is the
    step's less the step's ``shift`` samples later; the target the final turn rate
    ``turn_gain * phi[-1]``, the overshoot above the highest set-point given
    (:func:`synth.scenario.turn_overshoot`) (:meth:`synth.scenario.Scenario.turn_quantities`)."""
    K, n = y3.shape[0], t.size
    out = np.empty((K, 4))
    r = np.empty(n)
    sp = np.empty(n)
    rel = np.empty(n)
    dt = t[1] - t[0]
    for c in range(K):
        peak = 0.0
        for k in range(n):
            a = y3[c, k, 0, 0] * roll_command
            u = y3[c, k, 0, 1] * roll_command
            f = y3[c, k, 0, 2] * roll_command
            if k >= shift:
                a -= y3[c, k - shift, 0, 0] * roll_command
                u -= y3[c, k - shift, 0, 1] * roll_command
                f -= y3[c, k - shift, 0, 2] * roll_command
            r[k] = a
            sp[k] = turn_gain * f
            u = abs(u)
            peak = u if u != u or u > peak or k == 0 else peak
        target = sp[n - 1]
        tgt = target if target != 0 else math.nan
        rmax, spmax, err = r[0], sp[0], 0.0
        for k in range(n):
            rel[k] = r[k] / tgt
            rmax = r[k] if r[k] != r[k] or r[k] > rmax else rmax
            spmax = sp[k] if sp[k] != sp[k] or sp[k] > spmax else spmax
            err += abs(sp[k] - r[k])
        out[c, 0] = max(0.0, (rmax - spmax) / abs(tgt)) * 100.0
        if (rmax - spmax) / abs(tgt) != (rmax - spmax) / abs(tgt):
            out[c, 0] = math.nan
        out[c, 1] = peak
        out[c, 2] = _rise(t, rel)
        out[c, 3] = err * dt / abs(tgt)
    return out
