"""Finite-strip discretization of the lifting surfaces, as arrays (one row per strip).

Conventions (vectors, ordering, control gains) are in :mod:`geometry.conventions`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from geometry.aircraft import Aircraft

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


def make_strips(
    aircraft: Aircraft,
    density: float = DEFAULT_DENSITY,
    per_module: dict[str, int] | None = None,
    spacing: str = "uniform",
) -> Strips:
    """Cut every panel into strips: ``ceil(density * length)`` per panel (at least
    ``MIN_PER_PANEL``), or ``per_module[id]`` strips per panel of that module;
    ``spacing`` "uniform" or "cosine" (bunched at both panel ends)."""
    raise NotImplementedError  # implemented by the geometry work (issue 2)
