"""The resolved aircraft: lifting-surface panels and bodies in body axes (see ``conventions``).

Produced from an :class:`~geometry.assembly.Assembly` by :func:`geometry.layout.build_aircraft`;
consumed by strips, meshes, mass properties, aero and the AVL export.  Value objects: never
mutated after construction.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np


def cross3(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``np.cross`` of two 3-vectors, bitwise (the same products and differences), without its
    per-call array handling: building and checking an aircraft runs it thousands of times per
    edit (``tests/test_layout.py`` checks it equal)."""
    u0, u1, u2 = u.tolist()
    v0, v1, v2 = v.tolist()
    return np.array([u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0])


@dataclass(frozen=True)
class ControlSurface:
    """A trailing-edge control surface on a panel (or an all-flying one, ``chord_fraction == 1``).

    ``gains`` maps each control input (``conventions.CONTROL_INPUTS``) it serves to the sign
    with which the input moves this panel's flap: ``delta_f = gains[input] * delta_input``.
    """

    type: str  # "aileron" | "flap" | "elevon" | "elevator" | "rudder" | "ruddervator"
    chord_fraction: float  # hinge position as a fraction of chord from the trailing edge
    max_deflection_deg: float  # deflection at full command, |u| = 1
    gains: dict[str, float] = field(default_factory=dict)

    @property
    def all_flying(self) -> bool:
        return self.chord_fraction >= 1.0


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Panel:
    """A straight, trapezoidal lifting-surface piece between two sections.

    Sections are ordered like AVL's: left -> right for horizontal-ish surfaces, bottom -> top for
    vertical ones, so ``normal = chord_vec x span_vec`` is the lifting side (conventions).
    Leading-edge points in body axes [m]; ``incidence_deg`` rotates the chord about the span axis,
    positive leading edge towards ``normal`` (nose up on a wing).
    """

    module_id: str
    surface_id: str  # panels of one lifting surface (for per-surface 3D corrections), e.g. "wing"
    kind: str  # "wing" | "horizontal" | "vertical" | "vtail"
    le_start: np.ndarray  # (3,) m
    le_end: np.ndarray  # (3,) m
    chord_start: float  # m
    chord_end: float  # m
    incidence_deg: float
    airfoil: str  # airfoil name (a file assets/airfoils/<name>.dat or a user file)
    control: ControlSurface | None = None

    # derived vectors are computed once per panel (panels are immutable) and handed out
    # read-only: strips, junctions and meshes ask for them per panel
    @cached_property
    def span_vec(self) -> np.ndarray:
        d = np.asarray(self.le_end) - np.asarray(self.le_start)
        return _frozen(d / np.linalg.norm(d))

    @cached_property
    def chord_vec(self) -> np.ndarray:
        """Unit vector leading edge -> trailing edge, incidence included (conventions): aft (-x)
        made perpendicular to the span, then rotated by ``incidence_deg`` about ``span_vec``
        (right hand, so a positive incidence moves the leading edge towards ``normal``)."""
        s = self.span_vec
        c0 = np.array([-1.0, 0.0, 0.0])
        c0 = c0 - np.dot(c0, s) * s
        c0 /= np.linalg.norm(c0)
        n0 = cross3(c0, s)
        th = np.radians(self.incidence_deg)
        return _frozen(np.cos(th) * c0 - np.sin(th) * n0)

    @cached_property
    def normal(self) -> np.ndarray:
        """Unit ``chord_vec x span_vec``: the lifting side (-z on a wing, -y on a fin)."""
        n = cross3(self.chord_vec, self.span_vec)
        return _frozen(n / np.linalg.norm(n))

    @property
    def length(self) -> float:
        """Length along the leading edge [m]."""
        return float(np.linalg.norm(np.asarray(self.le_end) - np.asarray(self.le_start)))

    @property
    def area(self) -> float:
        """Planform area in the panel's own plane [m^2] (for an unswept panel)."""
        return 0.5 * (self.chord_start + self.chord_end) * self.length


@dataclass(frozen=True)
class Body:
    """A non-lifting solid: a tail boom (cylinder) or the pod (capsule), body axes [m]."""

    module_id: str
    kind: str  # "boom" | "pod"
    start: np.ndarray  # (3,) front end
    end: np.ndarray  # (3,) rear end
    diameter: float


@dataclass(frozen=True)
class Reference:
    """Reference quantities of the derivatives (conventions): S [m^2], b [m], c [m], and the
    wing's MAC leading edge x [m] (for neutral point / static margin in % MAC)."""

    S: float
    b: float
    c: float
    x_mac_le: float = 0.0


@dataclass(frozen=True)
class Aircraft:
    """Everything geometric about the attached modules, in body axes."""

    name: str
    panels: tuple[Panel, ...]
    bodies: tuple[Body, ...]
    reference: Reference
    module_params: dict[str, dict[str, Any]]  # id -> every field, defaults merged (file units)
    module_types: dict[str, str]  # id -> type
    ports: dict[tuple[str, str], np.ndarray]  # (module id, port name) -> position, body axes [m]
    occupied_ports: frozenset[tuple[str, str]] = frozenset()
    unattached: tuple[str, ...] = ()  # module ids excluded from analysis (no path to the root)
    point_masses: tuple[tuple[str, float, np.ndarray], ...] = ()  # (name, kg, position m)
    # child id -> (host id, host port) for every module with a valid attach (attached or not)
    attachments: dict[str, tuple[str, str]] = field(default_factory=dict)
    # Unattached modules, drawn where they lie (their ``position``), never analysed:
    detached_panels: tuple[Panel, ...] = ()
    detached_bodies: tuple[Body, ...] = ()
    detached_params: dict[str, dict[str, Any]] = field(default_factory=dict)
    detached_types: dict[str, str] = field(default_factory=dict)
    base_dir: str | None = None  # directory searched first for airfoil files (the assembly's)

    def panels_of(self, module_id: str) -> tuple[Panel, ...]:
        return tuple(p for p in self.panels if p.module_id == module_id)

    @property
    def control_inputs(self) -> tuple[str, ...]:
        """Control inputs that move at least one panel, in ``CONTROL_INPUTS`` order."""
        from geometry.conventions import CONTROL_INPUTS

        used = {k for p in self.panels if p.control for k, g in p.control.gains.items() if g}
        return tuple(k for k in CONTROL_INPUTS if k in used)

    def max_deflection_deg(self, control_input: str) -> float:
        """Smallest ``max_deflection`` over the surfaces serving ``control_input`` [deg]."""
        vals = [
            p.control.max_deflection_deg
            for p in self.panels
            if p.control and p.control.gains.get(control_input)
        ]
        if not vals:
            raise KeyError(control_input)
        return float(min(vals))
