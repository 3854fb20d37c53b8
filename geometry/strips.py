"""Finite-strip discretization of the lifting surfaces, as arrays (one row per strip).

Conventions (vectors, ordering, control gains) are in :mod:`geometry.conventions`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from geometry.aircraft import Aircraft
from geometry.cache import LockedCache
from geometry.conventions import CONTROL_INPUTS
from geometry.junctions import over_chord

#: Default strip density [strips per metre of panel length; tails ``KIND_SCALE`` times that];
#: chosen in ``aero`` by the convergence study (every key derivative of the reference aircraft
#: within 2 % of its converged value, ``tests/test_aero_convergence.py``).
DEFAULT_DENSITY = 96.0
#: Strip density of each panel kind relative to ``density`` (missing kinds: 1): tails 3x.  The
#: tail strips set the error of Cm_alpha, Cm_q and the fin derivatives (chord-scale junction
#: and wing-wake effects on small panels); wing density mostly sets Cl_delta_a and Cl_p.
KIND_SCALE: dict[str, float] = {"horizontal": 3.0, "vertical": 3.0, "vtail": 3.0}
#: Fewest strips on any panel.
MIN_PER_PANEL = 4
#: Aspect ratio up to which a surface gets the full strip density; a more slender surface gets
#: ``density * FULL_DENSITY_ASPECT_RATIO / AR``, i.e. the strips of an AR-20 surface of its
#: mean chord, but never strips wider than ``1 / MIN_STRIPS_PER_CHORD`` chords.  The spanwise
#: discretisation error of a lifting line depends on the strips per span, not per metre (the
#: validation set reaches AR 18: unchanged), so a long chain of segments does not explode into
#: tens of thousands of strips.
FULL_DENSITY_ASPECT_RATIO = 20.0
#: The coupled model's strips must stay narrower than the chord: the vortex core (0.1 x width)
#: reaches the own collocation point (c/2 behind the bound leg) at a width of 5 chords, which
#: raises the lift slope (an AR-200 wing at 0.2 strips per chord: CL_alpha +40 %).
MIN_STRIPS_PER_CHORD = 2.0


@dataclass(frozen=True, eq=False)
class Strips:
    """N strips of all attached lifting surfaces, body axes, SI.

    Vectors are (N, 3); scalars (N,).  ``r_a -> r_b`` is the strip's quarter-chord segment in the
    panel's ordering (the bound vortex of the coupled model); ``r_qc`` its midpoint.
    """

    r_a: np.ndarray  # (N,3) m
    r_b: np.ndarray  # (N,3) m
    r_qc: np.ndarray  # (N,3) m
    r_le: np.ndarray  # (N,3) m, leading edge at mid-strip
    chord: np.ndarray  # (N,) m, at mid-strip
    width: np.ndarray  # (N,) m, |r_b - r_a|
    chord_vec: np.ndarray  # (N,3) unit, LE -> TE, incidence included
    span_vec: np.ndarray  # (N,3) unit, r_a -> r_b
    normal: np.ndarray  # (N,3) unit, chord_vec x span_vec
    airfoil: np.ndarray  # (N,) int, index into airfoil_names
    airfoil_names: tuple[str, ...]
    panel: np.ndarray  # (N,) int, index into Aircraft.panels
    surface: np.ndarray  # (N,) int, index into surface_names
    surface_names: tuple[str, ...]
    module: np.ndarray  # (N,) int, index into module_ids
    module_ids: tuple[str, ...]
    control_chord_fraction: np.ndarray  # (N,) 0 where no control surface
    max_deflection: np.ndarray  # (N,) rad, 0 where no control surface
    control_gain: dict[str, np.ndarray]  # input -> (N,) signed gain, 0 where not moved

    @property
    def n(self) -> int:
        return len(self.chord)

    @property
    def area(self) -> np.ndarray:
        """Strip area in its own plane [m^2]."""
        return self.chord * self.width


def _edges(n: int, spacing: str, cuts=(), counts=None) -> np.ndarray:
    """Strip edges as fractions of a panel's length, 0..1 (n+1 values); with junction ``cuts``,
    ``counts[k]`` strips on each sub-interval, spaced within it."""
    if cuts:
        t = [0.0, *cuts, 1.0]
        parts = [
            t0 + (t1 - t0) * _edges(int(m), spacing)[:-1]
            for t0, t1, m in zip(t[:-1], t[1:], counts, strict=True)
        ]
        return np.concatenate([*parts, [1.0]])
    k = np.arange(n + 1) / n
    if spacing == "uniform":
        return k
    if spacing == "cosine":
        return 0.5 * (1.0 - np.cos(np.pi * k))
    raise ValueError(f"spacing must be 'uniform' or 'cosine', not {spacing!r}")


def junctions(aircraft: Aircraft, tol: float = 1e-3) -> list[list[float]]:
    """Where other surfaces' panels end on each panel (a fin standing on its tailplane).

    A panel end point counts when it lies in the panel's plane and over its chord
    (:func:`geometry.junctions.over_chord`) and ``tol`` inside its span.  :func:`make_strips`
    puts a strip edge there, with uniform strips on either side: the only place strips are split
    at junctions.

    Parameters
    ----------
    aircraft : Aircraft
    tol : float
        Distance [m] from the panel plane, and from its span ends, within which an end counts.

    Returns
    -------
    list of list of float
        Per panel (``aircraft.panels`` order), the sorted span fractions ``0 < t < 1``.
    """
    panels = aircraft.panels
    if not panels:
        return []
    # all panels against every panel's two leading-edge end points at once (P x 2P): a
    # 400-segment chain has 320,000 pairs
    a = np.array([p.le_start for p in panels], dtype=float)
    d = np.array([p.le_end for p in panels], dtype=float) - a
    length2 = np.einsum("pk,pk->p", d, d)
    cv = np.array([p.chord_vec for p in panels], dtype=float)
    nrm = np.cross(cv, d / np.sqrt(length2)[:, None])
    c0 = np.array([p.chord_start for p in panels])
    c1 = np.array([p.chord_end for p in panels])
    surf = np.array([p.surface_id for p in panels])
    ends = np.concatenate([a[:, None], (a + d)[:, None]], axis=1).reshape(-1, 3)
    rel = ends[None, :, :] - a[:, None, :]  # (P, 2P, 3)
    t = np.einsum("pek,pk->pe", rel, d) / length2[:, None]
    c = c0[:, None] + t * (c1 - c0)[:, None]
    hit = (np.repeat(surf, 2)[None, :] != surf[:, None]) & (t > tol) & (t < 1.0 - tol)
    hit &= over_chord(rel - t[..., None] * d[:, None, :], cv[:, None, :], nrm[:, None, :], c)
    return [sorted({round(float(x), 9) for x in t[k, hit[k]]}) for k in range(len(panels))]


_JUNCTIONS = LockedCache(16, name="junctions")


def _junctions_of(aircraft: Aircraft) -> list[list[float]]:
    """:func:`junctions`, once per Aircraft object (the strip count check and the strip cutting
    both need them; keyed by identity, the entry keeps the object alive)."""
    hit = _JUNCTIONS.get(id(aircraft))
    if hit is not None and hit[0] is aircraft:
        return hit[1]
    got = _JUNCTIONS.put(id(aircraft), (aircraft, junctions(aircraft)))
    return got[1] if got[0] is aircraft else junctions(aircraft)


def _interval_counts(n_total: float, cuts: list[float]) -> list[int]:
    """Strips per sub-interval between ``[0, *cuts, 1]`` at ``n_total`` strips per panel, each
    rounded up (the small epsilon keeps 96 * 0.5 = 48 from becoming 49 through rounding)."""
    t = [0.0, *cuts, 1.0]
    pairs = zip(t[:-1], t[1:], strict=True)
    return [max(1, math.ceil(n_total * (t1 - t0) - 1e-9)) for t0, t1 in pairs]


def aspect_scale(aircraft: Aircraft) -> dict[str, float]:
    """Strip-density factor per surface, so slender surfaces stay a few thousand strips.

    Parameters
    ----------
    aircraft : Aircraft

    Returns
    -------
    dict of str to float
        Per ``surface_id``: ``min(1, FULL_DENSITY_ASPECT_RATIO / AR)`` with ``AR = b^2 / S`` of
        the surface's panels (``b`` the summed panel lengths).
    """
    span: dict[str, float] = {}
    area: dict[str, float] = {}
    for p in aircraft.panels:
        span[p.surface_id] = span.get(p.surface_id, 0.0) + p.length
        a = p.length * 0.5 * (p.chord_start + p.chord_end)
        area[p.surface_id] = area.get(p.surface_id, 0.0) + a
    return {
        k: min(1.0, FULL_DENSITY_ASPECT_RATIO * area[k] / (b * b)) if b > 0 else 1.0
        for k, b in span.items()
    }


def _panel_cuts(aircraft: Aircraft, density: float, per_module: dict[str, int], kind_scale=None):
    """(sub-interval breakpoints, strips per sub-interval) of every panel."""
    scale = KIND_SCALE if kind_scale is None else kind_scale
    slender = aspect_scale(aircraft)
    out = []
    for p, cuts in zip(aircraft.panels, _junctions_of(aircraft), strict=True):
        if p.module_id in per_module:
            out.append((cuts, _interval_counts(max(1, int(per_module[p.module_id])), cuts)))
            continue
        dens = density * scale.get(p.kind, 1.0)
        if slender[p.surface_id] < 1.0:
            chord = 0.5 * (p.chord_start + p.chord_end)
            dens = min(dens, max(dens * slender[p.surface_id], MIN_STRIPS_PER_CHORD / chord))
        n = _interval_counts(dens * p.length, cuts)
        if sum(n) < MIN_PER_PANEL:
            n = _interval_counts(MIN_PER_PANEL, cuts)
        out.append((cuts, n))
    return out


def strip_counts(
    aircraft: Aircraft,
    density: float = DEFAULT_DENSITY,
    per_module: dict[str, int] | None = None,
    kind_scale: dict[str, float] | None = None,
) -> np.ndarray:
    """Strips per panel, as :func:`make_strips` cuts them (without building them).

    Parameters
    ----------
    aircraft, density, per_module, kind_scale
        As :func:`make_strips`.

    Returns
    -------
    ndarray of int
        Per panel, in ``aircraft.panels`` order.
    """
    cuts = _panel_cuts(aircraft, density, per_module or {}, kind_scale)
    return np.array([sum(n) for _, n in cuts], dtype=int)


def make_strips(
    aircraft: Aircraft,
    density: float = DEFAULT_DENSITY,
    per_module: dict[str, int] | None = None,
    spacing: str = "uniform",
    kind_scale: dict[str, float] | None = None,
) -> Strips:
    """Cut every attached lifting panel into strips.

    Per panel ``ceil(density * length)`` strips (tails ``KIND_SCALE`` times that, surfaces more
    slender than ``FULL_DENSITY_ASPECT_RATIO`` fewer: :func:`aspect_scale`; at least
    ``MIN_PER_PANEL``), or ``per_module[id]`` strips per panel of that module (shared out over
    the two sides of a junction, each side's share rounded up).  Junctions (:func:`junctions`: a
    fin standing on a tailplane) get a strip edge, with ``ceil(density * length)`` strips spread
    over each side (equal widths left and right of a centred fin), so no panel end lies inside a
    strip and the strips meeting there are alike.

    Chord varies linearly along each panel; ``r_a``/``r_b`` lie on the quarter-chord line at the
    strip edges, ``chord`` and ``r_le`` are taken at mid-strip (so strip areas sum exactly to the
    panel area for a linear chord).

    Parameters
    ----------
    aircraft : Aircraft
    density : float
        Wing strips per metre of panel length [1/m] (default :data:`DEFAULT_DENSITY`).
    per_module : dict of str to int, optional
        Module id -> strips per panel of that module, instead of the density.
    spacing : {"uniform", "cosine"}
        "cosine" bunches strips at both panel ends.
    kind_scale : dict of str to float, optional
        Density factor per panel kind (default :data:`KIND_SCALE`: tails 3x).

    Returns
    -------
    Strips
        Arrays over the N strips, body axes, SI (m, rad).

    Raises
    ------
    ValueError
        An unknown ``spacing``.
    """
    panels = aircraft.panels
    cuts = _panel_cuts(aircraft, density, per_module or {}, kind_scale)
    counts = np.array([sum(n) for _, n in cuts], dtype=int)
    airfoil_names = tuple(dict.fromkeys(p.airfoil for p in panels))
    surface_names = tuple(dict.fromkeys(p.surface_id for p in panels))
    module_ids = tuple(dict.fromkeys(p.module_id for p in panels))
    cols: dict[str, list[np.ndarray]] = {k: [] for k in ("ra", "rb", "le", "c", "cv", "t")}
    for p, n, (cut, per) in zip(panels, counts, cuts, strict=True):
        t = _edges(int(n), spacing, cut, per)
        a, b = np.asarray(p.le_start, float), np.asarray(p.le_end, float)
        le = a + t[:, None] * (b - a)  # (n+1, 3) leading edge at the edges
        ce = p.chord_start + t * (p.chord_end - p.chord_start)
        cv = p.chord_vec
        qc = le + 0.25 * ce[:, None] * cv
        tm = 0.5 * (t[:-1] + t[1:])
        cm = p.chord_start + tm * (p.chord_end - p.chord_start)
        cols["ra"].append(qc[:-1])
        cols["rb"].append(qc[1:])
        cols["le"].append(a + tm[:, None] * (b - a))
        cols["c"].append(cm)
        cols["cv"].append(np.broadcast_to(cv, (int(n), 3)))
    if panels:
        r_a, r_b = np.concatenate(cols["ra"]), np.concatenate(cols["rb"])
        r_le, chord = np.concatenate(cols["le"]), np.concatenate(cols["c"])
        chord_vec = np.concatenate(cols["cv"])
    else:
        r_a = r_b = r_le = chord_vec = np.zeros((0, 3))
        chord = np.zeros(0)
    d = r_b - r_a
    width = np.linalg.norm(d, axis=1)
    span_vec = d / width[:, None] if len(width) else d
    normal = np.cross(chord_vec, span_vec)
    if len(normal):
        normal /= np.linalg.norm(normal, axis=1)[:, None]

    def per_panel(values) -> np.ndarray:
        return np.repeat(np.asarray(values), counts) if panels else np.zeros(0)

    ctrl = [p.control for p in panels]
    gains = {
        k: per_panel([float(c.gains.get(k, 0.0)) if c else 0.0 for c in ctrl]).astype(float)
        for k in CONTROL_INPUTS
    }
    return Strips(
        r_a=r_a,
        r_b=r_b,
        r_qc=0.5 * (r_a + r_b),
        r_le=r_le,
        chord=chord,
        width=width,
        chord_vec=np.ascontiguousarray(chord_vec),
        span_vec=span_vec,
        normal=normal,
        airfoil=per_panel([airfoil_names.index(p.airfoil) for p in panels]).astype(int),
        airfoil_names=airfoil_names,
        panel=per_panel(np.arange(len(panels))).astype(int),
        surface=per_panel([surface_names.index(p.surface_id) for p in panels]).astype(int),
        surface_names=surface_names,
        module=per_panel([module_ids.index(p.module_id) for p in panels]).astype(int),
        module_ids=module_ids,
        control_chord_fraction=per_panel([c.chord_fraction if c else 0.0 for c in ctrl]).astype(
            float
        ),
        max_deflection=per_panel(
            [np.radians(c.max_deflection_deg) if c else 0.0 for c in ctrl]
        ).astype(float),
        control_gain=gains,
    )
