"""Finite-strip discretization of the lifting surfaces, as arrays (one row per strip).

Conventions (vectors, ordering, control gains) are in :mod:`geometry.conventions`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from geometry.aircraft import Aircraft
from geometry.conventions import CONTROL_INPUTS

#: Default strip density [strips per metre of panel length]; chosen in ``aero`` by the
#: convergence study (every key derivative within 2 % of its converged value).
DEFAULT_DENSITY = 96.0
#: Fewest strips on any panel.
MIN_PER_PANEL = 4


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


def _edges(n: int, spacing: str) -> np.ndarray:
    """Strip edges as fractions of a panel's length, 0..1 (n+1 values)."""
    k = np.arange(n + 1) / n
    if spacing == "uniform":
        return k
    if spacing == "cosine":
        return 0.5 * (1.0 - np.cos(np.pi * k))
    raise ValueError(f"spacing must be 'uniform' or 'cosine', not {spacing!r}")


def strip_counts(
    aircraft: Aircraft, density: float = DEFAULT_DENSITY, per_module: dict[str, int] | None = None
) -> np.ndarray:
    """Strips per panel (in ``aircraft.panels`` order), as :func:`make_strips` cuts them."""
    per_module = per_module or {}
    counts = []
    for p in aircraft.panels:
        if p.module_id in per_module:
            counts.append(max(1, int(per_module[p.module_id])))
        else:  # the small epsilon keeps 96 * 0.5 = 48 from becoming 49 through rounding
            counts.append(max(MIN_PER_PANEL, math.ceil(density * p.length - 1e-9)))
    return np.array(counts, dtype=int)


def make_strips(
    aircraft: Aircraft,
    density: float = DEFAULT_DENSITY,
    per_module: dict[str, int] | None = None,
    spacing: str = "uniform",
) -> Strips:
    """Cut every panel into strips: ``ceil(density * length)`` per panel (at least
    ``MIN_PER_PANEL``), or ``per_module[id]`` strips per panel of that module;
    ``spacing`` "uniform" or "cosine" (bunched at both panel ends).

    Chord varies linearly along each panel; ``r_a``/``r_b`` lie on the quarter-chord line at the
    strip edges, ``chord`` and ``r_le`` are taken at mid-strip (so strip areas sum exactly to the
    panel area for a linear chord)."""
    panels = aircraft.panels
    counts = strip_counts(aircraft, density, per_module)
    airfoil_names = tuple(dict.fromkeys(p.airfoil for p in panels))
    surface_names = tuple(dict.fromkeys(p.surface_id for p in panels))
    module_ids = tuple(dict.fromkeys(p.module_id for p in panels))
    cols: dict[str, list[np.ndarray]] = {k: [] for k in ("ra", "rb", "le", "c", "cv", "t")}
    for p, n in zip(panels, counts, strict=True):
        t = _edges(int(n), spacing)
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
