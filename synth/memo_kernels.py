"""The design search's store and its lazy search, compiled (numba): what :class:`synth.memo.Memo`
keeps and :func:`synth.law._search` walks.

A synthesis asks its store some 400 small questions (these pairs' margins on that corner, ...);
answered by Python dicts of tuples, the bookkeeping cost more than the arithmetic it saved.
Here the store is two open-addressing hash tables in arrays, and the search runs inside it:

* the *loop* table, keyed ``(variant, kp, ki, b)`` (``b`` the feed-forward fraction for yaw,
  whose feed-forward enters the loop, else 0): per closed loop its margins, its stability and
  the rows of the pools that hold its simulated response and its matrix;
* the *quantity* table, keyed ``(variant, kp, ki, beta)``: the manoeuvre quantities.

Every number comes from the same compiled kernels as in Python (:mod:`synth.kernels`) and the
eigenvalues from LAPACK's ``dgeev``, the routine ``numpy.linalg.eigvals`` calls (bitwise equal,
``tests/test_synth_memo.py``), each per closed loop: a number never depends on which questions
came before it or on the batch it was computed in.

The arrays travel as two tuples (:class:`synth.memo.Memo` grows them between calls):

* ``st`` (the store): ``lk`` (cap, 4) loop keys, ``lu`` (cap,) slots used, ``lm`` (cap, 4)
  margins (gm_db, pm_deg, gr_db, w_gc), ``lf`` (cap, 4) int (margins known, stability -1 / 0 /
  1, response row, matrix row; -1: none), ``qk``, ``qu``, ``qv`` the quantity table (overshoot,
  peak, rise, iae), ``resp`` (P, n, q, rows) responses, ``loops`` (P, Nmax, Nmax) closed-loop
  matrices, ``cnt`` (6,) int: loops simulated, eigenvalue checks, response rows used, matrix
  rows used, loop slots used, quantity slots used;
* ``cx`` (the scenario): per variant number ``A0s`` (V, Nmax, Nmax), ``B0s`` (V, Nmax, 2 m)
  (:attr:`synth.loops.DiscretePlant.open_structure`), ``vint`` (V, 2) (states, delay-line
  length), ``Rv``, ``Dv``, ``Ev`` (V, W) the broken-loop set-point response, ``R - Y`` and
  ``(R - Y) / (z - 1)``; then ``omega``, ``log omega`` (W,), ``gains`` (3, m) the other loops'
  ff, kp, ki, ``Rx``, ``Cy`` (m, ns), ``rows`` (the simulated outputs), ``t`` (n,) [s],
  ``fpar`` (F, Ts, w_min, command, roll command, turn gain, stability bound, 0), ``ipar``
  (loop, plant states, inputs, samples, stride, pulse shift, turn 0 / 1, 0).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import types

from synth.kernels import (
    _JIT,
    close_loops,
    pi_row_margins,
    step_quantity_rows,
    strided_propagate,
    turn_quantity_rows,
)

__all__ = [
    "compiled",
    "eigvals_parts",
    "log_grid",
    "margin_rows",
    "quantity_rows",
    "stable_rows",
    "search",
    "rehash",
]

# LAPACK's dgeev through numba's own binding of SciPy's LAPACK (the routine numpy.linalg.eigvals
# calls; numba's np.linalg.eigvals refuses real matrices with complex eigenvalues)
_GEEV = types.ExternalFunction(
    "numba_ez_rgeev",
    types.intc(
        types.char,
        types.char,
        types.char,
        types.intp,
        types.CPointer(types.float64),
        types.intp,
        types.CPointer(types.float64),
        types.CPointer(types.float64),
        types.CPointer(types.float64),
        types.intp,
        types.CPointer(types.float64),
        types.intp,
    ),
)
_KIND, _NO = ord("d"), ord("N")


@numba.njit(**_JIT)
def eigvals_parts(A: np.ndarray, wr: np.ndarray, wi: np.ndarray) -> int:
    """Eigenvalues ``wr + 1j wi`` of a real square matrix (dgeev, no vectors); LAPACK's info."""
    n = A.shape[0]
    a = np.asfortranarray(A)
    vl = np.empty(1)
    vr = np.empty(1)
    return _GEEV(_KIND, _NO, _NO, n, a.ctypes, n, wr.ctypes, wi.ctypes, vl.ctypes, 1, vr.ctypes, 1)


@numba.njit(**_JIT)
def log_grid(omega):
    """``log(omega)`` as the margin kernel takes it."""
    return np.log(omega)


def compiled() -> bool | None:
    """Whether numba's disk cache holds this source's compiled search (False: the first
    synthesis on this machine compiles it, about a minute; None: unknown).  Reads numba's
    cache index (``FunctionCache``'s, not a public API: any failure is "unknown")."""
    global _COMPILED
    if not _COMPILED:  # once found, it stays (reading the index costs a file read)
        try:
            _COMPILED = bool(search._cache._cache_file._load_index())
        except Exception:  # noqa: BLE001 - a hint for a progress message, never an error
            return None
    return _COMPILED


_COMPILED = False


# -- the hash tables ----------------------------------------------------------------------


@numba.njit(**_JIT)
def _find(keys, used, kb, kbits) -> int:
    """Slot of key ``kb`` (4,) (``kbits`` its bits as uint64): found (>= 0) or ``-1 - free``."""
    mask = used.size - 1
    h = np.uint64(14695981039346656037)
    for i in range(4):
        h = (h ^ kbits[i]) * np.uint64(1099511628211)
    h ^= h >> np.uint64(29)
    i = np.int64(h & np.uint64(mask))
    while used[i]:
        if keys[i, 0] == kb[0] and keys[i, 1] == kb[1] and keys[i, 2] == kb[2]:
            if keys[i, 3] == kb[3]:
                return i
        i = (i + 1) & mask
    return -1 - i


@numba.njit(**_JIT)
def _slot(keys, used, kb, kbits) -> tuple[int, bool]:
    """``(slot, new)``: the slot of key ``kb``, taken for it if the key is new."""
    s = _find(keys, used, kb, kbits)
    if s >= 0:
        return s, False
    s = -1 - s
    used[s] = True
    for i in range(4):
        keys[s, i] = kb[i]
    return s, True


@numba.njit(**_JIT)
def rehash(keys, used, cap: int):
    """The table ``keys, used`` moved into ``cap`` slots: ``(keys, used, where)``, ``where``
    the new slot of each old one (-1: unused)."""
    nk = np.zeros((cap, 4))
    nu = np.zeros(cap, np.bool_)
    where = np.full(used.size, -1, np.int64)
    kb = np.empty(4)
    kbits = kb.view(np.uint64)
    for s in range(used.size):
        if used[s]:
            for i in range(4):
                kb[i] = keys[s, i]
            where[s] = _slot(nk, nu, kb, kbits)[0]
    return nk, nu, where


@numba.njit(**_JIT)
def _loop_slot(st, kb, kbits) -> int:
    """The loop table's slot of key ``kb``, made (nothing known) if new."""
    lf, cnt = st[3], st[9]
    s, new = _slot(st[0], st[1], kb, kbits)
    if new:
        lf[s, 0] = 0
        lf[s, 1] = -1
        lf[s, 2] = -1
        lf[s, 3] = -1
        cnt[4] += 1
    return s


# -- the questions -------------------------------------------------------------------------


@numba.njit(**_JIT)
def margin_rows(st, cx, vi, kp, ki, b) -> np.ndarray:
    """Margins (K, 4) (gm_db, pm_deg, gr_db, w_gc; :func:`synth.loops.margins`) of the closed
    loops ``(vi, kp, ki, b)`` (each (K,); ``b`` 0 unless the feed-forward is in the loop),
    computed where not yet known."""
    lm, lf = st[2], st[3]
    omega, lw = cx[6], cx[7]
    F, Ts, w_min = cx[13][0], cx[13][1], cx[13][2]
    turn = cx[14][6] != 0
    W = omega.size
    K = vi.size
    out = np.empty((K, 4))
    loop = np.empty(W, dtype=np.complex128)
    mag = np.empty(W)
    m5 = np.empty(5)
    kb = np.empty(4)
    kbits = kb.view(np.uint64)
    for r in range(K):
        kb[0], kb[1], kb[2], kb[3] = vi[r], kp[r], ki[r], b[r]
        s = _loop_slot(st, kb, kbits)
        if lf[s, 0] == 0:
            v = int(vi[r])
            ff = b[r] * F if turn else F
            pi_row_margins(omega, lw, cx[3][v], cx[4][v], cx[5][v], ff, kp[r], ki[r], Ts,
                           w_min, loop, mag, m5)  # fmt: skip
            lm[s, 0], lm[s, 1], lm[s, 2], lm[s, 3] = m5[0], m5[1], m5[4], m5[3]
            lf[s, 0] = 1
        for i in range(4):
            out[r, i] = lm[s, i]
    return out


@numba.njit(**_JIT)
def _closed(cx, v: int, kp, ki, b):
    """The closed loops ``(A, B)`` of candidates ``kp, ki, b`` (k,) on variant ``v``
    (:meth:`synth.scenario.Scenario.gains` and :func:`synth.loops.closed_loop_stack`)."""
    N, L = cx[2][v, 0], cx[2][v, 1]
    gains, Rx, Cy = cx[8], cx[9], cx[10]
    F, Ts = cx[13][0], cx[13][1]
    j, ns, m = cx[14][0], cx[14][1], cx[14][2]
    turn = cx[14][6] != 0
    k = kp.size
    A0 = np.ascontiguousarray(cx[0][v : v + 1, :N, :N])
    B0 = np.ascontiguousarray(cx[1][v : v + 1, :N, :])
    ff = np.empty((k, m))
    KP = np.empty((k, m))
    KI = np.empty((k, m))
    for c in range(k):
        for i in range(m):
            ff[c, i], KP[c, i], KI[c, i] = gains[0, i], gains[1, i], gains[2, i]
        if turn:
            ff[c, j] = b[c] * F
        KP[c, j], KI[c, j] = kp[c], ki[c]
    return close_loops(A0, B0, np.zeros(k, np.int64), ff, KP, KI, Rx, Cy, ns, L, Ts)


@numba.njit(**_JIT)
def _simulate(st, cx, v: int, slots, kp, ki, b) -> None:
    """Simulate the design manoeuvre of loop slots ``slots`` (k,) on variant ``v``
    (:meth:`synth.scenario.Scenario.simulate_loops` without the disturbance); keep each
    response and matrix in the pools."""
    lf, resp, loops, cnt = st[3], st[7], st[8], st[9]
    N, L = cx[2][v, 0], cx[2][v, 1]
    Ts = cx[13][1]
    j, ns, m, n, stride = cx[14][0], cx[14][1], cx[14][2], cx[14][3], cx[14][4]
    turn = cx[14][6] != 0
    k = slots.size
    A, B = _closed(cx, v, kp, ki, b)
    if turn:  # the roll-rate command's column
        Bu = np.empty((k, N, 1))
        for c in range(k):
            for i in range(N):
                Bu[c, i, 0] = B[c, i, 0]
    else:  # the FF part and the feedback part of the step
        Bu = np.zeros((k, N, 2))
        d0, integ = ns + j * L, ns + m * L + j
        for c in range(k):
            Bu[c, d0, 0] = 1.0
            Bu[c, d0, 1] = kp[c]
            Bu[c, integ, 1] = Ts
    y = strided_propagate(A, Bu, cx[11], n, stride)
    for c in range(k):
        s = slots[c]
        _copy3(y[c], resp[cnt[2]])
        lf[s, 2] = cnt[2]
        cnt[2] += 1
        for i in range(N):
            for j in range(N):
                loops[cnt[3], i, j] = A[c, i, j]
        lf[s, 3] = cnt[3]
        cnt[3] += 1
    cnt[0] += k


@numba.njit(**_JIT)
def quantity_rows(st, cx, vi, kp, ki, beta) -> np.ndarray:
    """Manoeuvre quantities (K, 4) (overshoot, peak, rise, iae; stability not applied) of
    ``(vi, kp, ki, beta)`` (each (K,)): responses simulated where missing (one batch per
    variant), quantities computed where missing (one kernel call)."""
    lf, qk, qu, qv, resp, cnt = st[3], st[4], st[5], st[6], st[7], st[9]
    F, cmd = cx[13][0], cx[13][3]
    turn = cx[14][6] != 0
    K = vi.size
    qs = np.empty(K, np.int64)
    need = np.empty(K, np.int64)  # new quantity slots
    nslot = np.empty(K, np.int64)  # their loop slots
    nneed = 0
    kb = np.empty(4)
    kbits = kb.view(np.uint64)
    for r in range(K):
        kb[0], kb[1], kb[2], kb[3] = vi[r], kp[r], ki[r], beta[r]
        s, new = _slot(qk, qu, kb, kbits)
        if new:
            cnt[5] += 1
            need[nneed] = s
            kb[3] = beta[r] if turn else 0.0
            nslot[nneed] = _loop_slot(st, kb, kbits)
            nneed += 1
        qs[r] = s
    if nneed:
        # the loops without a response, by variant (first come first), each simulated once
        todo = np.empty(nneed, np.int64)
        nt = 0
        for i in range(nneed):
            s = nslot[i]
            if lf[s, 2] == -1:
                lf[s, 2] = -2  # queued
                todo[nt] = s
                nt += 1
        done = np.zeros(nt, np.bool_)
        for a in range(nt):
            if done[a]:
                continue
            v = int(st[0][todo[a], 0])
            sel = np.empty(nt, np.int64)
            ns_ = 0
            for c in range(a, nt):
                if not done[c] and int(st[0][todo[c], 0]) == v:
                    sel[ns_] = todo[c]
                    ns_ += 1
                    done[c] = True
            sl = sel[:ns_]
            g = np.empty((3, ns_))
            for c in range(ns_):
                g[0, c], g[1, c], g[2, c] = st[0][sl[c], 1], st[0][sl[c], 2], st[0][sl[c], 3]
            _simulate(st, cx, v, sl, g[0].copy(), g[1].copy(), g[2].copy())
        y = np.empty((nneed, *resp.shape[1:]))
        for i in range(nneed):
            _copy3(resp[lf[nslot[i], 2]], y[i])
        if turn:
            q = turn_quantity_rows(y, cx[13][4], cx[14][5], cx[13][5], cx[12])
        else:
            bF = np.empty(nneed)
            for i in range(nneed):
                bF[i] = qk[need[i], 3] * F
            q = step_quantity_rows(y, np.arange(nneed), bF, cmd, cx[12])
        for i in range(nneed):
            for a in range(4):
                qv[need[i], a] = q[i, a]
    out = np.empty((K, 4))
    for r in range(K):
        for a in range(4):
            out[r, a] = qv[qs[r], a]
    return out


@numba.njit(**_JIT)
def _stable_matrix(A, bound: float) -> bool:
    """:func:`synth.scenario.rate_loop_stable` of one closed-loop matrix."""
    n = A.shape[0]
    wr = np.empty(n)
    wi = np.empty(n)
    if eigvals_parts(A, wr, wi) != 0:
        raise np.linalg.LinAlgError("eigenvalues did not converge")
    for i in range(n):
        mag = math.hypot(wr[i], wi[i])
        if not (mag < 1.0 or (mag < bound and abs(math.atan2(wi[i], wr[i])) < 0.1)):
            return False
    return True


@numba.njit(**_JIT)
def stable_rows(st, cx, vi, kp, ki, b) -> np.ndarray:
    """Closed-loop stability (K,) of ``(vi, kp, ki, b)``: from the kept matrix where the loop
    was simulated, else from the loop closed here."""
    lf, loops, cnt = st[3], st[8], st[9]
    bound = cx[13][6]
    K = vi.size
    out = np.empty(K, np.bool_)
    kb = np.empty(4)
    kbits = kb.view(np.uint64)
    for r in range(K):
        kb[0], kb[1], kb[2], kb[3] = vi[r], kp[r], ki[r], b[r]
        s = _loop_slot(st, kb, kbits)
        if lf[s, 1] < 0:
            v = int(vi[r])
            N = cx[2][v, 0]
            if lf[s, 3] >= 0:
                A = np.ascontiguousarray(loops[lf[s, 3], :N, :N])
            else:
                gk = np.array([kp[r], ki[r], b[r]])
                A = np.ascontiguousarray(_closed(cx, v, gk[0:1], gk[1:2], gk[2:3])[0][0])
            lf[s, 1] = 1 if _stable_matrix(A, bound) else 0
            cnt[1] += 1
        out[r] = lf[s, 1] == 1
    return out


@numba.njit(**_JIT)
def _copy3(src, dst) -> None:
    """``dst[...] = src`` of two (n, q, r) arrays, as a loop (a slice assignment compiles
    numba's shape-checking machinery, seconds of a first run)."""
    for i in range(src.shape[0]):
        for j in range(src.shape[1]):
            for k in range(src.shape[2]):
                dst[i, j, k] = src[i, j, k]


@numba.njit(**_JIT)
def _stable_order(x) -> np.ndarray:
    """The stable ascending order of ``x`` (finite), as ``np.argsort(x, kind="stable")``: a
    bottom-up merge sort of the indices, ties kept in index order (numba's own mergesort costs
    seconds to compile)."""
    n = x.size
    a = np.arange(n)
    b = np.empty(n, np.int64)
    width = 1
    while width < n:
        for lo in range(0, n, 2 * width):
            mid, hi = min(lo + width, n), min(lo + 2 * width, n)
            i, j, k = lo, mid, lo
            while i < mid and j < hi:
                if x[a[j]] < x[a[i]]:  # strictly smaller only: ties keep the left one first
                    b[k] = a[j]
                    j += 1
                else:
                    b[k] = a[i]
                    i += 1
                k += 1
            while i < mid:
                b[k] = a[i]
                i += 1
                k += 1
            while j < hi:
                b[k] = a[j]
                j += 1
                k += 1
        a, b = b, a
        width *= 2
    return a


# -- the search (synth.law._search) ---------------------------------------------------------


@numba.njit(**_JIT)
def _pairs(v: int, kp, ki, betas, ib, ic, turn: bool):
    """The keys' columns of pairs ``(ib, ic)`` on variant ``v``: ``(vi, kp, ki, b, beta)``."""
    K = ib.size
    vi = np.full(K, float(v))
    a = np.empty(K)
    c = np.empty(K)
    b = np.zeros(K)
    be = np.empty(K)
    for r in range(K):
        a[r], c[r], be[r] = kp[ic[r]], ki[ic[r]], betas[ib[r]]
        if turn:
            b[r] = be[r]
    return vi, a, c, b, be


@numba.njit(**_JIT)
def _robust(st, cx, act, kp, ki, betas, ib, ic, tg) -> np.ndarray:
    """The robust margins, then the manoeuvre of the pairs
    with every margin met, on every active corner (stability is the caller's)."""
    turn = cx[14][6] != 0
    K = ib.size
    met = np.ones(K, np.bool_)
    if act.size == 0:
        return met
    for v in act:
        vi, a, c, b, _ = _pairs(v, kp, ki, betas, ib, ic, turn)
        mg = margin_rows(st, cx, vi, a, c, b)
        for r in range(K):
            met[r] &= (mg[r, 1] >= tg[3]) & (mg[r, 0] >= tg[4]) & (mg[r, 2] <= -tg[4])
    # each corner simulates only the pairs that every corner before it has passed: a pair
    # that misses one corner is out whatever the others say (the same pick, fewer simulations)
    idx = np.flatnonzero(met)
    for v in act:
        if idx.size == 0:
            break
        vi, a, c, _, be = _pairs(v, kp, ki, betas, ib[idx], ic[idx], turn)
        q = quantity_rows(st, cx, vi, a, c, be)
        for r in range(idx.size):
            if not (q[r, 0] <= tg[5] and np.isfinite(q[r, 1])):
                met[idx[r]] = False
        idx = idx[met[idx]]
    return met


@numba.njit(**_JIT)
def _stable_all(st, cx, variants, kp, ki, betas, ib, ic) -> np.ndarray:
    """Bool over pairs: stable on every one of ``variants``."""
    turn = cx[14][6] != 0
    ok = np.ones(ib.size, np.bool_)
    for v in variants:
        vi, a, c, b, _ = _pairs(v, kp, ki, betas, ib, ic, turn)
        ok &= stable_rows(st, cx, vi, a, c, b)
    return ok


@numba.njit(**_JIT)
def _rank(j, ki, ic, flat) -> np.ndarray:
    """``j`` in the pick's order: larger ki first, then grid order."""
    o = j[_stable_order(flat[j].astype(np.float64))]
    neg = np.empty(o.size)
    for r in range(o.size):
        neg[r] = -ki[ic[o[r]]]
    return o[_stable_order(neg)]


@numba.njit(**_JIT)
def search(st, cx, nominal: int, act, kp, ki, betas, tg, chunk: int, stable_chunk: int):
    """:func:`synth.law._search` (its docstring): the pick ``(beta index, candidate index)``
    or ``(-1, -1)``.  ``tg``: pm, gm, overshoot, robust pm, gm, overshoot, max crossover,
    the deflection limit with its tolerance, the tie factor ``1 + RISE_TIE``."""
    turn = cx[14][6] != 0
    nb, nc = betas.size, kp.size
    n0 = 0
    ib = np.empty(nb * nc, np.int64)
    ic = np.empty(nb * nc, np.int64)
    for p in range(nb * nc):
        if kp[p % nc] > 0:
            ib[n0], ic[n0] = p // nc, p % nc
            n0 += 1
    ib, ic = ib[:n0].copy(), ic[:n0].copy()
    vi, a, c, b, be = _pairs(nominal, kp, ki, betas, ib, ic, turn)
    mg = margin_rows(st, cx, vi, a, c, b)
    keep = np.empty(n0, np.bool_)
    for r in range(n0):
        keep[r] = (mg[r, 1] >= tg[0]) & (mg[r, 0] >= tg[1]) & (mg[r, 2] <= -tg[1])
        keep[r] &= not (mg[r, 3] > tg[6])
    ib, ic = ib[keep], ic[keep]
    vi, a, c, b, be = _pairs(nominal, kp, ki, betas, ib, ic, turn)
    q = quantity_rows(st, cx, vi, a, c, be)
    keep = np.empty(ib.size, np.bool_)
    for r in range(ib.size):
        keep[r] = (q[r, 0] <= tg[2]) & (q[r, 1] <= tg[7]) & np.isfinite(q[r, 3])
    ib, ic, iae = ib[keep], ic[keep], q[:, 3][keep]
    order = _stable_order(iae)
    ib, ic, iae = ib[order], ic[order], iae[order]  # in IAE order from here
    n = iae.size
    variants = np.empty(1 + act.size, np.int64)
    variants[0] = nominal
    for i in range(act.size):
        variants[1 + i] = act[i]
    first = np.empty(0, np.int64)
    checked = np.zeros(n, np.bool_)
    end = 0
    while first.size == 0 and end < n:
        sel = np.arange(end, min(end + chunk, n))
        end = sel[-1] + 1
        robust = sel[_robust(st, cx, act, kp, ki, betas, ib[sel], ic[sel], tg)]
        checked[sel] = True
        checked[robust] = False  # met the active corners: stability still to see
        for i in range(0, robust.size, stable_chunk):
            part = robust[i : i + stable_chunk]
            ok = _stable_all(st, cx, variants, kp, ki, betas, ib[part], ic[part])
            checked[part] = True
            if ok.any():
                first = part[ok]
                break
    if first.size == 0:
        return -1, -1
    flat = ib * nc + ic
    lim = iae[first[0]] * tg[8]
    window = np.flatnonzero(iae <= lim)
    met = first[iae[first] <= lim]
    pick = _rank(met, ki, ic, flat)[0]
    todo = window[~checked[window]]
    todo = _rank(todo, ki, ic, flat)
    ki_pick, fp = ki[ic[pick]], flat[pick]
    before = np.empty(todo.size, np.bool_)
    for r in range(todo.size):  # (-ki, grid position) before the pick's
        kj = ki[ic[todo[r]]]
        before[r] = (kj > ki_pick) or (kj == ki_pick and flat[todo[r]] < fp)
    todo = todo[before]
    for i in range(0, todo.size, stable_chunk):
        part = todo[i : i + stable_chunk]
        ok = _robust(st, cx, act, kp, ki, betas, ib[part], ic[part], tg)
        idx = np.flatnonzero(ok)
        if idx.size:
            s = _stable_all(st, cx, variants, kp, ki, betas, ib[part[idx]], ic[part[idx]])
            for r in range(idx.size):
                if not s[r]:
                    ok[idx[r]] = False
        if ok.any():
            pick = part[np.flatnonzero(ok)[0]]
            break
    return ib[pick], ic[pick]
