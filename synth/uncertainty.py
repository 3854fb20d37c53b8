"""The uncertainty set the rate-loop gains must hold over (``[design.uncertainty]``).

Each factor is a range ``[low, high]``; the corners of the box are every combination of the
ends (2^5 = 32 with the defaults).  Factors act on the full model the loops are checked on:

* ``control_power``: every control column of ``B`` (the surface's moment and force per rad);
* ``damping``: the rate dampings ``L_p``, ``M_q``, ``N_r`` (diagonal entries of ``A``);
* ``static_stability``: ``M_alpha`` (``M_w`` in the lon model) and ``N_beta`` (``N_v``);
* ``servo_tau`` [s]: the servo time constant (replaces ``[design] actuator_tau``);
* ``delay`` [s]: transport delay added to the one sample of computation (gyro filter, PWM frame).

The sample time is the ``[design]`` one at every corner.  Defaults: the issue's set
(x0.75-1.25, 0.03-0.10 s, 0-20 ms); a user with fast digital servos can narrow ``servo_tau``.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass, fields, replace

import numpy as np

from geometry.assembly import DESIGN_DEFAULTS
from geometry.errors import StripsynthError

#: Default ranges: the file format's ``[design.uncertainty]`` defaults, defined once in
#: :data:`geometry.assembly.DESIGN_DEFAULTS` (which also validates the table).
DEFAULT_RANGES: dict[str, tuple[float, float]] = {
    k: (float(v[0]), float(v[1])) for k, v in DESIGN_DEFAULTS["uncertainty"].items()
}

#: State indices in the linear models (aero.result.LinearModel): lon (u, w, q, theta),
#: lat (v, p, r, phi); the pitch loop's model at constant airspeed (w, q, theta).
_DAMPING = {"lon": (2,), "lat": (1, 2), "lon_speed_held": (1,)}
_STABILITY = {"lon": (2, 1), "lat": (2, 0), "lon_speed_held": (1, 0)}  # (row, col): M_w, N_v


@dataclass(frozen=True)
class Variant:
    """One point of the uncertainty box (the nominal model is all factors 1, delay 0)."""

    control_power: float = 1.0
    damping: float = 1.0
    static_stability: float = 1.0
    servo_tau: float = 0.05  # s
    delay: float = 0.0  # s

    def apply(self, A: np.ndarray, B: np.ndarray, model: str) -> tuple[np.ndarray, np.ndarray]:
        """``(A, B)`` of a lon or lat model with this variant's factors applied (any other
        ``model``, e.g. a reduced plant, only takes the nominal variant)."""
        A = np.array(A, float)
        B = np.array(B, float) * self.control_power
        if model not in _DAMPING:
            if (self.control_power, self.damping, self.static_stability) != (1.0, 1.0, 1.0):
                raise ValueError(f"no uncertainty factors for a {model!r} model")
            return A, B
        for i in _DAMPING[model]:
            A[i, i] *= self.damping
        A[_STABILITY[model]] *= self.static_stability
        return A, B

    def label(self) -> str:
        """Short text, e.g. ``power x1.25, damping x0.75, stability x1.25, tau 0.10 s, +20 ms``."""
        return (
            f"power x{self.control_power:g}, damping x{self.damping:g}, "
            f"stability x{self.static_stability:g}, tau {self.servo_tau:.3g} s, "
            f"+{1000 * self.delay:.0f} ms"
        )

    def to_json(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}


@dataclass(frozen=True)
class Uncertainty:
    """The ranges of ``[design.uncertainty]`` (each ``(low, high)``)."""

    control_power: tuple[float, float] = DEFAULT_RANGES["control_power"]
    damping: tuple[float, float] = DEFAULT_RANGES["damping"]
    static_stability: tuple[float, float] = DEFAULT_RANGES["static_stability"]
    servo_tau: tuple[float, float] = DEFAULT_RANGES["servo_tau"]
    delay: tuple[float, float] = DEFAULT_RANGES["delay"]

    @classmethod
    def from_dict(cls, table: dict | None) -> Uncertainty:
        """Parse ``[design.uncertainty]`` (missing keys: defaults)."""
        u = cls()
        for key, value in dict(table or {}).items():
            if key not in DEFAULT_RANGES:
                allowed = ", ".join(DEFAULT_RANGES)
                raise StripsynthError(
                    f"[design.uncertainty] {key}: unknown key; allowed: {allowed}"
                )
            u = replace(u, **{key: parse_range(value, f"design.uncertainty.{key}")})
        return u

    def corners(self) -> list[Variant]:
        """Every corner of the box (duplicates removed when a range is a single value)."""
        return list(self._corners)

    @functools.cached_property
    def _corners(self) -> tuple[Variant, ...]:
        # made once per box: a synthesis asks for them per axis and per check
        names = [f.name for f in fields(self)]
        ends = [sorted(set(getattr(self, n))) for n in names]
        return tuple(Variant(**dict(zip(names, c, strict=True))) for c in itertools.product(*ends))

    def to_json(self) -> dict[str, list[float]]:
        return {f.name: [float(v) for v in getattr(self, f.name)] for f in fields(self)}


def parse_range(value, name: str) -> tuple[float, float]:
    """``[low, high]`` (or one number for a point) -> ``(low, high)``, finite, ``0 <= low <=
    high``; raises :class:`StripsynthError` naming ``name``."""
    seq = value if isinstance(value, (list, tuple)) else [value]
    try:
        vals = [float(v) for v in seq]
    except (TypeError, ValueError):
        raise StripsynthError(f"{name}: must be [low, high] numbers, got {value!r}") from None
    if len(vals) == 1:
        vals = vals * 2
    if len(vals) != 2 or not all(math.isfinite(v) and v >= 0 for v in vals):
        raise StripsynthError(f"{name}: must be [low, high] with 0 <= low <= high, got {value!r}")
    lo, hi = vals
    if lo > hi:
        raise StripsynthError(f"{name}: low {lo:g} is above high {hi:g}")
    return lo, hi
