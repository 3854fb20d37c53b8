"""Factored influence systems of the ``coupled`` model: the full one (one LU of ``A``, the
operator ``B_t``) and the mirror-paired one of a symmetric aircraft (two half-size LUs, the
operator's half blocks; :mod:`aero.mirror` says why and finds the pairs).

Both are solved from several threads at once on cached factors, and both call LAPACK's
``getrf`` / ``getrs`` directly: SciPy's ``lu_factor`` / ``lu_solve`` wrappers cost ~40 us a call,
as much as a half-size solve of the trim's three states.  The gathers and scatters between the
strips and the pairs' sums and differences are compiled (one pass each, with the operations of
the NumPy formulas ``tests/test_aero_mirror.py`` keeps as their reference).
"""

from __future__ import annotations

import warnings

import numba
import numpy as np
from scipy.linalg import LinAlgWarning
from scipy.linalg.lapack import dgetrf, dgetrs

from aero.mirror import Pairs


class DenseLU:
    """LU factors of a square matrix, solved from several threads at once.

    The matrix's transpose is factored: a C-ordered matrix's transpose is Fortran-ordered,
    which LAPACK factors in place (``lu_factor`` of the C-ordered matrix copies it first: an
    extra N^2 array and its page faults), and ``A x = b`` is then the transposed solve."""

    def __init__(self, a: np.ndarray) -> None:
        """``a`` (n,n) C-ordered float64, overwritten by the factors."""
        self._lu, self._piv, info = dgetrf(a.T, overwrite_a=1)
        if info < 0:  # pragma: no cover - a LAPACK argument error
            raise ValueError(f"illegal value in argument {-info} of getrf")
        if info > 0:  # as scipy.linalg.lu_factor
            msg = f"Diagonal number {info} is exactly zero. Singular matrix."
            warnings.warn(msg, LinAlgWarning, stacklevel=2)

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """``A x = rhs`` (n,) or (n,B) (Fortran-ordered (n,B) avoids a copy).

        SciPy's LAPACK wrapper of ``getrs`` (1.17) turns the 0-based pivots into 1-based ones
        *in place* around the call and back afterwards, so concurrent solves with one shared
        ``piv`` corrupt it (wrong solutions, heap corruption: 4 threads gave Cl_p 3 % off and
        crashes); each call gets its own copy of the pivots (N integers)."""
        x, info = dgetrs(self._lu, self._piv.copy(), rhs, trans=1)
        if info != 0:  # pragma: no cover - a LAPACK argument error
            raise ValueError(f"illegal value in argument {-info} of getrs")
        return x


class DenseSystem:
    """The full system: LU of ``A`` and, optionally, the full operator ``B`` (m,n)."""

    def __init__(self, a: np.ndarray, b: np.ndarray | None = None) -> None:
        self._lu = DenseLU(a)
        self._b = b

    def solve(self, rhs: np.ndarray, symmetric=None) -> np.ndarray:
        """``A^-1 rhs`` (n,B) (``symmetric`` is for :class:`PairedSystem`: ignored)."""
        return self._lu.solve(rhs)

    def apply(self, g: np.ndarray, symmetric=None) -> np.ndarray:
        """``B g`` (m,B)."""
        return self._b @ g


class PairedSystem:
    """A mirror-symmetric system (:mod:`aero.mirror`) as two half-size LUs, and optionally an
    operator ``B`` (d blocks of n rows, one per direction) as its halves' sums and differences.

    Parameters
    ----------
    pairs : Pairs
        Of the n unknowns.
    a_sum, a_diff : (n/2, n/2) C-ordered arrays
        ``P + Q`` and ``P - Q`` of the matrix (overwritten by their factors).
    b_sum, b_diff : (d, n/2, n/2) C-ordered arrays, optional
        ``(P + Q)/2`` and ``(P - Q)/2`` of each block of the operator (the 1/2 of
        ``x = (sigma + delta)/2``; kept, not copied).
    b_rows : list of (n/2,) arrays
        The sign of each block's partner rows relative to its representative rows.
    """

    def __init__(self, pairs: Pairs, a_sum, a_diff, b_sum=None, b_diff=None, b_rows=()):
        self.pairs = pairs
        self._sum, self._diff = DenseLU(a_sum), DenseLU(a_diff)
        if b_sum is not None:
            d, m, _ = b_sum.shape
            self._bs = b_sum.reshape(d * m, m)
            self._bd = b_diff.reshape(d * m, m)
            self._rows = np.ascontiguousarray(np.stack([np.asarray(r, float) for r in b_rows]))

    def solve(self, rhs: np.ndarray, symmetric: np.ndarray | None = None) -> np.ndarray:
        """``A^-1 rhs`` (n,B) from the two half solves, Fortran-ordered (as LAPACK's own
        result; the caller works on its transpose (B,n)).

        ``symmetric`` (B,) bool marks columns known to be mirror-symmetric (``rhs[hp] = s
        rhs[h]`` in exact arithmetic: a symmetric flight state of a symmetric aircraft); their
        difference half is rounding noise and is taken as zero (only the sum is solved)."""
        p = self.pairs
        su, di = _fold(rhs, p.h, p.hp, p.sign)
        sig = self._sum.solve(su)
        if symmetric is None or not symmetric.any():
            dlt = self._diff.solve(di)
        else:
            dlt = np.zeros(sig.shape, order="F")
            asym = ~symmetric
            if asym.any():
                dlt[:, asym] = self._diff.solve(np.asfortranarray(di[:, asym]))
        return _unfold(sig, dlt, p.h, p.hp, p.sign)

    def apply(self, g: np.ndarray, symmetric: np.ndarray | None = None) -> np.ndarray:
        """``B g`` (d n, B) from the half blocks; ``symmetric`` columns (as :meth:`solve`
        returns them: an exactly zero difference half) skip the difference block."""
        p = self.pairs
        su, di = _fold(g, p.h, p.hp, p.sign)
        ps = self._bs @ su
        if symmetric is None or not symmetric.any():
            pd = self._bd @ di
        else:
            pd = np.zeros(ps.shape)
            asym = ~symmetric
            if asym.any():
                pd[:, asym] = self._bd @ di[:, asym]
        return _unfold_blocks(ps, pd, p.h, p.hp, self._rows)


# The gathers and scatters of PairedSystem, one compiled pass each, with the operations of the
# NumPy formulas (fold_numpy / unfold_numpy / unfold_blocks_numpy below: the tests' reference).
@numba.njit(cache=True, nogil=True, error_model="numpy")
def _fold(r, h, hp, s):
    m, nb = h.shape[0], r.shape[1]
    su = np.empty((nb, m)).T  # Fortran order: getrs takes it without a copy
    di = np.empty((nb, m)).T
    for b in range(nb):
        for k in range(m):
            a = r[h[k], b]
            c = r[hp[k], b] * s[k]
            su[k, b] = a + c
            di[k, b] = a - c
    return su, di


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _unfold(sig, dlt, h, hp, s):
    m, nb = sig.shape
    out = np.empty((nb, 2 * m)).T
    for b in range(nb):
        for k in range(m):
            out[h[k], b] = 0.5 * (sig[k, b] + dlt[k, b])
            out[hp[k], b] = 0.5 * (sig[k, b] - dlt[k, b]) * s[k]
    return out


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _unfold_blocks(ps, pd, h, hp, rows):
    m = h.shape[0]
    nb = ps.shape[1]
    out = np.empty((rows.shape[0] * 2 * m, nb))
    for d in range(rows.shape[0]):
        for k in range(m):
            i, ip, r = d * 2 * m + h[k], d * 2 * m + hp[k], d * m + k
            rs = rows[d, k]
            for b in range(nb):
                out[i, b] = ps[r, b] + pd[r, b]
                out[ip, b] = (ps[r, b] - pd[r, b]) * rs
    return out


def fold_numpy(r, h, hp, s):
    """Reference of ``_fold``: ``(r[h] + r[hp] s, r[h] - r[hp] s)``."""
    rh, rp = r[h], r[hp] * s[:, None]
    return rh + rp, rh - rp


def unfold_numpy(sig, dlt, h, hp, s):
    """Reference of ``_unfold``: the unknowns (n,B) from the halves' sum and difference."""
    out = np.empty((2 * len(h), sig.shape[1]))
    out[h] = 0.5 * (sig + dlt)
    out[hp] = 0.5 * (sig - dlt) * s[:, None]
    return out


def unfold_blocks_numpy(ps, pd, h, hp, rows):
    """Reference of ``_unfold_blocks``: the operator's rows (d n, B) from the half blocks."""
    n, m = 2 * len(h), len(h)
    out = np.empty((len(rows) * n, ps.shape[1]))
    for d, rs in enumerate(rows):
        a, b = ps[d * m : (d + 1) * m], pd[d * m : (d + 1) * m]
        out[d * n + h] = a + b
        out[d * n + hp] = (a - b) * rs[:, None]
    return out
