"""Horseshoe elements of the strips: one per strip at its quarter chord, or -- on control
strips, for the 3D flap factor (:mod:`aero.flap3d`) -- ``n_main`` elements ahead of the hinge and
``n_flap`` behind it, calibrated on the isolated 2D section.

Single element: the collocation point lies on the chord line ``d = c cl_alpha / (4 pi)`` behind
the bound leg (the 3/4 chord for 2 pi: an isolated 2D section then reproduces ``cl_alpha``
exactly).  Resolved control strip: each element has its bound leg at its own quarter chord and
its collocation point ``s * (element chord)/2`` behind it; the flap sets the normal velocity of
the elements behind the hinge; ``s`` and a flap scale are calibrated (:func:`calibrate`) so that
the isolated section gives exactly ``cl_alpha`` and ``cl_alpha tau``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import brentq

from aero.forces import SectionArrays
from geometry.strips import Strips


@dataclass(frozen=True, eq=False)
class Sections:
    """The two section arrays (N,) :func:`layout` needs: lift slope [1/rad] and ``tau``."""

    cla: np.ndarray
    tau: np.ndarray


#: Chordwise elements ahead of / behind the hinge on control-surface strips (0 < cf < 1).
N_MAIN = 2
N_FLAP = 2


def _element_fractions(cf: float, n_main: int, n_flap: int) -> np.ndarray:
    """Chord-fraction boundaries (n+1,) of the elements of a control strip, hinge at 1 - cf."""
    h = 1.0 - cf
    return np.concatenate([np.linspace(0.0, h, n_main + 1), np.linspace(h, 1.0, n_flap + 1)[1:]])


def _solve_2d(edges: np.ndarray, s: float, rhs: np.ndarray) -> float:
    """2D discrete-vortex section (unit chord, unit speed): total Gamma for normal-velocity
    boundary values ``rhs`` (the local angle at each element)."""
    dx = np.diff(edges)
    xv = edges[:-1] + 0.25 * dx
    xc = xv + 0.5 * s * dx
    a = -1.0 / (2.0 * np.pi * (xc[:, None] - xv[None, :]))
    return float(np.linalg.solve(a, -rhs).sum())


@lru_cache(maxsize=256)
def calibrate(cf: float, cla: float, tau: float, n_main: int, n_flap: int) -> tuple[float, float]:
    """(s, k): collocation scale and flap scale making the isolated chordwise-resolved section
    give ``cl = cla (alpha + tau delta)`` (``cl = 2 Gamma / (V c)``)."""
    edges = _element_fractions(cf, n_main, n_flap)
    n = len(edges) - 1
    ones = np.ones(n)

    def lift_slope(s):
        return 2.0 * _solve_2d(edges, s, ones) - cla

    s = brentq(lift_slope, 0.2, 1.45, xtol=1e-13)
    flap = np.zeros(n)
    flap[n_main:] = 1.0
    cl_flap = 2.0 * _solve_2d(edges, s, flap)
    return s, cla * tau / cl_flap


def layout(strips: Strips, sec: Sections | SectionArrays, n_main: int, n_flap: int):
    """Horseshoe elements of every strip: (strip index, r_a, r_b, r_col, flap weight) (E,...).
    Control strips (0 < cf < 1) get ``n_main + n_flap`` chordwise elements when that is > 1,
    in strip order."""
    cf = np.asarray(strips.control_chord_fraction, dtype=float)
    resolved = (cf > 0.0) & (cf < 1.0) & (n_main + n_flap > 1)
    ne = np.where(resolved, n_main + n_flap, 1)
    idx = np.repeat(np.arange(strips.n), ne)
    shift = np.zeros(len(idx))  # of the bound leg from c/4, in chords
    col = np.repeat(strips.chord * sec.cla / (4.0 * np.pi), ne)  # collocation behind it [m]
    fw = np.repeat(np.asarray(sec.tau, dtype=float), ne)
    if np.any(resolved):
        first = np.concatenate([[0], np.cumsum(ne)[:-1]])
        # resolved strips grouped by (cf, cla, tau), each group calibrated once (a dict of a few
        # dozen tuples: numpy's unique over rows cost more than the rest of the layout)
        which = np.flatnonzero(resolved)
        keys = zip(
            np.round(cf, 6)[which].tolist(),
            np.asarray(sec.cla, float)[which].tolist(),
            np.asarray(sec.tau, float)[which].tolist(),
            strict=True,
        )
        groups: dict[tuple[float, float, float], list[int]] = {}
        for i, key in zip(which.tolist(), keys, strict=True):
            groups.setdefault(key, []).append(i)
        for (cfu, cla, tau), members in groups.items():
            s, k = calibrate(cfu, cla, tau, n_main, n_flap)
            edges = _element_fractions(cfu, n_main, n_flap)
            dx = np.diff(edges)
            xv = edges[:-1] + 0.25 * dx
            r = first[members][:, None] + np.arange(n_main + n_flap)[None, :]
            shift[r] = xv - 0.25
            col[r] = (0.5 * s * dx)[None, :] * strips.chord[idx[r]]
            fw[r] = np.where(np.arange(len(dx)) >= n_main, k, 0.0)[None, :]
        shift *= strips.chord[idx]
    cvec = strips.chord_vec[idx]
    r_a = strips.r_a[idx] + shift[:, None] * cvec
    r_b = strips.r_b[idx] + shift[:, None] * cvec
    r_col = 0.5 * (r_a + r_b) + col[:, None] * cvec
    return idx, r_a, r_b, r_col, fw
