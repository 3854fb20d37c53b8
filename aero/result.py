"""Result types of the aerodynamic analysis: one type whichever 3D model (or AVL) produced it.

Units and signs: :mod:`geometry.conventions`.  Immutable dataclasses; ``to_json`` gives the
documented ``stripsynth analyze --json`` keys.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from geometry.aircraft import Aircraft, Reference
from geometry.mass import MassProperties
from geometry.strips import Strips

if TYPE_CHECKING:
    import control

#: Keys of ``AeroResult.derivatives`` that the JSON contract requires (stability axes, per rad,
#: rates normalised p b/2V, q c/2V, r b/2V; control derivatives per rad of the input).
DERIVATIVE_KEYS: tuple[str, ...] = (
    "CL_alpha",
    "Cm_alpha",
    "CY_beta",
    "Cl_beta",
    "Cn_beta",
    "Cl_p",
    "Cn_p",
    "Cm_q",
    "CL_q",
    "Cl_r",
    "Cn_r",
    "CY_r",
    "Cl_delta_a",
    "Cn_delta_a",
    "Cm_delta_e",
    "CL_delta_e",
    "Cn_delta_r",
    "CY_delta_r",
    "Cl_delta_r",
)


@dataclass(frozen=True)
class SectionData:
    """Linearised 2D section coefficients of one airfoil at one Reynolds number.

    ``cl = cl0 + cl_alpha * alpha`` (alpha in rad, from the chord line); ``cm0`` about the
    quarter chord; ``cd = cd0 + cd1 * cl + cd2 * cl**2``.  ``source`` names where the numbers came
    from ("thin-airfoil" or "neuralfoil Re=..."), ``reynolds`` the Reynolds number (None for
    inviscid).
    """

    name: str
    cl0: float
    cl_alpha: float  # per rad
    cm0: float
    cd0: float
    cd1: float
    cd2: float
    alpha_min_deg: float
    alpha_max_deg: float
    cl_max: float
    source: str
    reynolds: float | None = None
    thickness: float = 0.0  # max t/c

    @property
    def alpha_zero_lift(self) -> float:
        """Zero-lift angle [rad]."""
        return -self.cl0 / self.cl_alpha


@dataclass(frozen=True)
class Trim:
    """Level-flight trim at the design point."""

    alpha_deg: float
    CL: float
    CD: float
    controls_deg: dict[str, float]  # input -> deflection at trim [deg]
    elevator_deg: float  # trim deflection of the pitch control (elevator/elevon/ruddervator)
    iterations: int = 0

    def to_json(self) -> dict[str, Any]:
        return {
            "alpha_deg": self.alpha_deg,
            "CL": self.CL,
            "CD": self.CD,
            "elevator_deg": self.elevator_deg,
            "controls_deg": dict(self.controls_deg),
        }


@dataclass(frozen=True)
class Mode:
    """One dynamic mode of the linear model."""

    name: str  # "short period" | "phugoid" | "roll" | "spiral" | "dutch roll" | other
    eigenvalue: complex  # 1/s
    wn: float  # rad/s
    zeta: float
    time_constant: float | None  # s, for real modes (1/|lambda|)
    time_to_double: float | None  # s, for unstable modes
    stable: bool


@dataclass(frozen=True, eq=False)
class StateArrays:
    """A linear state space as plain numpy arrays, with its labels.

    ``x' = A x + B u``, ``y = C x + D u``: ``A`` (n, n), ``B`` (n, m), ``C`` (p, n), ``D``
    (p, m), in the units of the states / inputs named by ``states``, ``inputs``, ``outputs``
    (for :class:`LinearModel`: SI, rad).  What the analysis and the synthesis read: building a
    ``control.StateSpace`` would import python-control (scipy.signal, scipy.stats, matplotlib:
    over a second at start-up), which only API users asking for ``linear.lon`` / ``.lat`` pay.
    Compared by identity (``eq=False``: array fields have no truth value).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    name: str = ""

    @classmethod
    def from_statespace(cls, sys: control.StateSpace) -> StateArrays:
        """The arrays and labels of a python-control ``StateSpace`` (copied, float)."""
        return cls(
            A=np.array(sys.A, float),
            B=np.array(sys.B, float),
            C=np.array(sys.C, float),
            D=np.array(sys.D, float),
            states=tuple(str(s) for s in sys.state_labels),
            inputs=tuple(str(s) for s in sys.input_labels),
            outputs=tuple(str(s) for s in sys.output_labels),
            name=str(sys.name),
        )

    def to_statespace(self) -> control.StateSpace:
        """The same system as a python-control ``StateSpace`` (imports python-control)."""
        import control  # here, not at module level: see the class docstring

        return control.ss(
            self.A,
            self.B,
            self.C,
            self.D,
            states=list(self.states),
            inputs=list(self.inputs),
            outputs=list(self.outputs),
            name=self.name or None,
        )


class _LazyStateSpace:
    """``LinearModel.lon`` / ``.lat``: the ``control.StateSpace`` of ``<name>_arrays``, built on
    first access and then kept in the instance (a non-data descriptor: later reads find the
    instance's ``__dict__`` entry and never come here).  One lock for every model, so two
    threads asking at once get the same object (python-control's import inside it is slow but
    happens once per process)."""

    _lock = threading.Lock()

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, obj: Any, owner: type | None = None) -> Any:
        if obj is None:
            return self
        cache = obj.__dict__  # a frozen dataclass: write the instance dict directly
        try:
            return cache[self.name]
        except KeyError:
            pass
        with self._lock:
            if self.name not in cache:
                cache[self.name] = getattr(obj, f"{self.name}_arrays").to_statespace()
            return cache[self.name]


@dataclass(frozen=True, eq=False, init=False)
class LinearModel:
    """Small-perturbation model about trim, body axes at the trim attitude, SI units.

    ``lon``: states (u [m/s], w [m/s], q [rad/s], theta [rad]); inputs the pitch control
    (``lon_inputs``, rad).  ``lat``: states (v [m/s], p [rad/s], r [rad/s], phi [rad]); inputs
    (``lat_inputs``, rad: "aileron", "rudder" where present).  ``dimensional`` holds the body-axis
    dimensional derivatives (per unit mass or inertia, e.g. ``L_p`` [1/s], ``L_delta_a``
    [1/s^2], ``M_alpha`` [1/s^2], ``Z_w`` [1/s], ``N_r``, ``N_beta``, ``N_delta_r``, ``Y_v``...),
    already with the inertia coupling (primed L', N') folded in where it applies.

    ``lon`` / ``lat`` are python-control ``StateSpace`` objects, built on first access from
    ``lon_arrays`` / ``lat_arrays`` (:class:`StateArrays`, what stripsynth itself reads), so an
    analysis never imports python-control.  The constructor takes either form for ``lon`` /
    ``lat``; a ``StateSpace`` given is the one ``.lon`` / ``.lat`` return.
    """

    lon_arrays: StateArrays
    lat_arrays: StateArrays
    lon_inputs: tuple[str, ...]
    lat_inputs: tuple[str, ...]
    dimensional: dict[str, float]
    airspeed: float  # m/s
    alpha0: float  # rad, trim angle of attack
    theta0: float  # rad, trim pitch attitude (= alpha0 in level flight)

    lon = _LazyStateSpace()
    lat = _LazyStateSpace()

    def __init__(
        self,
        lon: StateArrays | control.StateSpace,
        lat: StateArrays | control.StateSpace,
        lon_inputs: tuple[str, ...],
        lat_inputs: tuple[str, ...],
        dimensional: dict[str, float],
        airspeed: float,
        alpha0: float,
        theta0: float,
    ) -> None:
        set_ = object.__setattr__  # frozen
        for name, sys in (("lon", lon), ("lat", lat)):
            if isinstance(sys, StateArrays):
                set_(self, f"{name}_arrays", sys)
            else:  # a python-control StateSpace (API users, tests): kept as the one returned
                set_(self, f"{name}_arrays", StateArrays.from_statespace(sys))
                self.__dict__[name] = sys
        set_(self, "lon_inputs", tuple(lon_inputs))
        set_(self, "lat_inputs", tuple(lat_inputs))
        set_(self, "dimensional", dimensional)
        set_(self, "airspeed", airspeed)
        set_(self, "alpha0", alpha0)
        set_(self, "theta0", theta0)

    def __getstate__(self) -> dict[str, Any]:
        # the StateSpaces stay out of a pickle (a sweep worker's result): the unpickling process
        # rebuilds them from the arrays if it ever asks, instead of importing python-control
        return {k: v for k, v in self.__dict__.items() if k not in ("lon", "lat")}


@dataclass(frozen=True)
class StripLoads:
    """Strip-level results at trim, for drawing and the report."""

    cl: np.ndarray  # (N,) local section lift coefficient
    alpha_deg: np.ndarray  # (N,) local effective angle of attack
    lift_per_span: np.ndarray  # (N,) N/m, along the local lift direction
    force: np.ndarray  # (N,3) N, body axes


@dataclass(frozen=True)
class AeroResult:
    """Everything the analysis produces for one assembly at its design point."""

    model: str  # "coupled" | "classic" | "avl"
    inviscid: bool
    aircraft: Aircraft
    strips: Strips
    mass: MassProperties
    reference: Reference
    airspeed: float  # m/s
    density: float  # kg/m^3
    airfoils: dict[str, SectionData]
    trim: Trim
    derivatives: dict[str, float]  # DERIVATIVE_KEYS and more
    neutral_point_x: float  # m, body axes
    static_margin: float  # fraction of c
    linear: LinearModel
    modes: tuple[Mode, ...]
    strip_loads: StripLoads
    max_deflection_deg: dict[str, float]  # control input -> limit at |u| = 1
    warnings: tuple[str, ...] = ()
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The ``analyze --json`` document (aero part)."""
        m = self.mass
        return {
            "model": self.model,
            "inviscid": self.inviscid,
            "reference": {"S": self.reference.S, "b": self.reference.b, "c": self.reference.c},
            "mass": {
                "mass": m.mass,
                "cg": [float(v) for v in m.cg],
                "Ixx": m.Ixx,
                "Iyy": m.Iyy,
                "Izz": m.Izz,
                "Ixz": m.Ixz,
            },
            "flight": {"airspeed": self.airspeed, "density": self.density},
            "airfoils": {
                k: {"cl0": a.cl0, "cl_alpha": a.cl_alpha, "cm0": a.cm0, "source": a.source}
                for k, a in self.airfoils.items()
            },
            "trim": self.trim.to_json(),
            "derivatives": {k: float(v) for k, v in self.derivatives.items()},
            "neutral_point_x": self.neutral_point_x,
            "static_margin": self.static_margin,  # fraction of c (kept for existing readers)
            "static_margin_pct_mac": 100.0 * self.static_margin,
            "modes": [
                {
                    "name": md.name,
                    "real": float(md.eigenvalue.real),
                    "imag": float(md.eigenvalue.imag),
                    "wn": md.wn,
                    "zeta": md.zeta,
                    "stable": md.stable,
                }
                for md in self.modes
            ],
            "warnings": list(self.warnings),
        }
