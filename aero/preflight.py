"""Cheap checks before any aerodynamics: what would make the analysis fail or run for minutes is
found from the aircraft's panels and mass alone, in well under a millisecond per module, and
reported as the usual one-line error.

The limits say what this kit is for (small fixed-wing drones built from the catalog's modules);
beyond them the strip models are neither fast nor checked against AVL.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from aero.errors import AeroError
from aero.trim import PITCH_INPUT
from geometry.aircraft import Aircraft

#: Largest tip-to-tip span analysed [m] (the validation set reaches 4.5 m).
MAX_SPAN_M = 20.0
#: Largest take-off mass analysed [kg] (the small-drone class; the reference aircraft ~1.5 kg).
MAX_MASS_KG = 50.0
#: Most strips analysed: a fully cold analysis costs about 1 s at this size on a 2-core machine;
#: above it the dense influence system (N^2 memory, N^3 factorisation) takes minutes.
MAX_STRIPS = 4000

#: The input a roll loop moves (``geometry.conventions.CONTROL_INPUTS``).
ROLL_INPUT = "aileron"


@dataclass(frozen=True)
class Preflight:
    """Outcome of :func:`preflight`: ``warnings`` (one line each) for what the analysis can
    still do without (no roll control: the roll loop cannot be designed)."""

    warnings: tuple[str, ...] = ()


def _serves(aircraft: Aircraft, control_input: str) -> bool:
    return any(p.control and p.control.gains.get(control_input) for p in aircraft.panels)


def preflight(
    aircraft: Aircraft, mass_kg: Callable[[], float], n_strips: Callable[[], int]
) -> Preflight:
    """Check that ``aircraft`` can be analysed before any aerodynamics, cheapest check first.

    Parameters
    ----------
    aircraft : Aircraft
        The laid-out aircraft (attached modules only).
    mass_kg : callable
        Returns its mass [kg] (called only once the control and span checks pass).
    n_strips : callable
        Returns the strip count the analysis would use (``geometry.strips.strip_counts``;
        called last).

    Returns
    -------
    Preflight
        Warnings for what the analysis can do without.

    Raises
    ------
    AeroError
        No lifting surface, no pitch control (level-flight trim impossible), a span or mass
        beyond this kit's range, or more than :data:`MAX_STRIPS` strips.
    """
    if not aircraft.panels:  # (analyze checks this before computing the mass)
        raise AeroError("no lifting surface attached")
    if not _serves(aircraft, PITCH_INPUT):
        raise AeroError("no pitch control: no elevator, elevon or ruddervator on the aircraft")
    span = float(aircraft.reference.b)
    if span > MAX_SPAN_M:
        raise AeroError(f"span {span:.1f} m is beyond this kit's range (at most {MAX_SPAN_M:g} m): "
                        f"check the assembly's wing segments")  # fmt: skip
    mass = float(mass_kg())
    if not 0.0 < mass <= MAX_MASS_KG:
        raise AeroError(f"mass {mass:.2f} kg is outside this kit's range (0..{MAX_MASS_KG:g} "
                        f"kg): check the [mass] table and module masses")  # fmt: skip
    n = int(n_strips())
    if n > MAX_STRIPS:
        raise AeroError(f"{n} strips exceed the analysis limit of {MAX_STRIPS}: lower "
                        f"[analysis] strip_density")  # fmt: skip
    warns = []
    if not _serves(aircraft, ROLL_INPUT):
        warns.append("no roll control: no aileron or elevon on the aircraft (the roll rate loop "
                     "cannot be designed)")  # fmt: skip
    return Preflight(warnings=tuple(warns))
