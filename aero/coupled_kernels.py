"""Compiled strip-wise steps of :meth:`aero.coupled.CoupledModel.evaluate` (numba), with the
NumPy formulas they replace (the references of ``tests/test_aero_fast.py``).

An evaluation is a few BLAS products (state maps, the solve, ``B_t``, the totals) and about
forty elementwise (B,N) operations between them; for the trim's three states or the
derivatives' forty, numpy's per-operation cost (a pass over memory and a temporary each) was
most of the evaluation.  Each kernel here is one pass, with the same operations in the same
order as its NumPy formula (IEEE arithmetic, no fastmath: the same roundings).
"""

from __future__ import annotations

import numba
import numpy as np


def boundary_rhs_numpy(vc, alpha_l0, flap_weight, d_eff):
    """Right-hand side (B,N) of the boundary condition: ``-(V.n + |V_perp| (-alpha_L0 +
    flap_weight delta_eff))`` from ``vc`` (B,3N) = (V.n, V.t1, V.t2) at the collocation points."""
    n = alpha_l0.shape[0]
    vn, c1, c2 = vc[:, :n], vc[:, n : 2 * n], vc[:, 2 * n :]
    vpm = np.sqrt(c1 * c1 + c2 * c2)
    return -(vn + vpm * (-alpha_l0 + flap_weight * d_eff))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def boundary_rhs(vc, alpha_l0, flap_weight, d_eff):
    """:func:`boundary_rhs_numpy`, one pass."""
    nb = vc.shape[0]
    n = alpha_l0.shape[0]
    out = np.empty((nb, n))
    for b in range(nb):
        for i in range(n):
            c1 = vc[b, n + i]
            c2 = vc[b, 2 * n + i]
            vpm = np.sqrt(c1 * c1 + c2 * c2)
            out[b, i] = -(vc[b, i] + vpm * (-alpha_l0[i] + flap_weight[i] * d_eff[b, i]))
    return out


def strip_coefficients_numpy(g, vind, vm, ocn, d_eff, sec, chord, qa, qac, rho):
    """Per-strip factors (B,5N) of the totals ``coef @ fm`` (:class:`aero.coupled.CoupledModel`):
    ``rho G a1, rho G a2`` (Kutta-Joukowski), ``D a1, D a2`` (profile drag along the in-plane
    flow), ``q c^2 w cm`` (section moment), from the circulation ``g`` (B,N), the induced flow
    ``vind`` (2N,B) and the state's flow ``vm`` (B,2N) along (t1, t2) at the bound midpoints,
    ``ocn = omega . (chord_vec x normal)`` (B,N) and the flap deflections ``d_eff`` (B,N)."""
    n = chord.shape[0]
    a1 = vm[:, :n] + vind[:n].T
    a2 = vm[:, n:] + vind[n:].T
    vsm2 = a1 * a1 + a2 * a2
    vsm = np.sqrt(vsm2)
    cl = 2.0 * g / (vsm * chord)
    dcm_q = -sec.cla / 16.0 * (-chord * ocn / vsm)
    cd = sec.cd0 + sec.cd1 * cl + sec.cd2 * cl * cl
    q = qa * vsm2
    dr = q * cd / vsm
    cm = sec.cm0 + sec.cm_delta * d_eff + dcm_q
    rg = rho * g
    return np.concatenate([rg * a1, rg * a2, dr * a1, dr * a2, qac * vsm2 * cm], axis=1)


def strip_coefficients(g, vind, vm, ocn, d_eff, sec, chord, qa, qac, rho):
    """:func:`strip_coefficients_numpy`, one compiled pass."""
    return _strip_coefficients(
        np.ascontiguousarray(g),
        np.ascontiguousarray(vind.T),  # (B,2N): the kernel reads rows
        vm,
        ocn,
        d_eff,
        chord,
        sec.cla,
        sec.cd0,
        sec.cd1,
        sec.cd2,
        sec.cm0,
        sec.cm_delta,
        qa,
        qac,
        float(rho),
    )


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _strip_coefficients(g, vind, vm, ocn, d_eff, chord, cla, cd0, cd1, cd2, cm0, cmd, qa, qac, rho):
    nb, n = g.shape
    out = np.empty((nb, 5 * n))
    for b in range(nb):
        for i in range(n):
            a1 = vm[b, i] + vind[b, i]
            a2 = vm[b, n + i] + vind[b, n + i]
            vsm2 = a1 * a1 + a2 * a2
            vsm = np.sqrt(vsm2)
            cl = 2.0 * g[b, i] / (vsm * chord[i])
            dcm_q = -cla[i] / 16.0 * (-chord[i] * ocn[b, i] / vsm)
            cd = cd0[i] + cd1[i] * cl + cd2[i] * cl * cl
            dr = qa[i] * vsm2 * cd / vsm
            cm = cm0[i] + cmd[i] * d_eff[b, i] + dcm_q
            rg = rho * g[b, i]
            out[b, i] = rg * a1
            out[b, n + i] = rg * a2
            out[b, 2 * n + i] = dr * a1
            out[b, 3 * n + i] = dr * a2
            out[b, 4 * n + i] = qac[i] * vsm2 * cm
    return out
