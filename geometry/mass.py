"""Mass properties of the assembled aircraft (body axes, SI; see ``conventions``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from geometry.aircraft import Aircraft


@dataclass(frozen=True, eq=False)
class MassProperties:
    """Total mass [kg], CG [m] and inertia tensor about the CG [kg m^2], body axes."""

    mass: float
    cg: np.ndarray  # (3,)
    inertia: np.ndarray  # (3,3), I = sum m (|r|^2 1 - r r^T)

    @property
    def Ixx(self) -> float:
        return float(self.inertia[0, 0])

    @property
    def Iyy(self) -> float:
        return float(self.inertia[1, 1])

    @property
    def Izz(self) -> float:
        return float(self.inertia[2, 2])

    @property
    def Ixz(self) -> float:
        """Product of inertia sum m x z (Etkin's sign: the tensor entry is -Ixz)."""
        return float(-self.inertia[0, 2])


def mass_properties(aircraft: Aircraft) -> MassProperties:
    """Each module's mass spread over its mesh volume, plus point masses (parallel axis)."""
    raise NotImplementedError  # implemented by the geometry work (issue 2)
