"""Cheap checks before any aerodynamics: what would make the analysis fail or run for minutes is
found from the aircraft's panels and mass alone, in well under a millisecond per module, and
reported as the usual one-line error. What the analysis can still do (no roll control, left
and right not mirror images, a wing loading or mass per span outside this kit's class) is a
one-line warning instead (``python benchmarks/bench_preflight.py`` times every check).

The limits say what this kit is for (small fixed-wing drones built from the catalog's modules);
beyond them the strip models are neither fast nor checked against AVL.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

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

#: Left and right "match" when every panel (corners, chords, incidence, control) and every
#: module's mass lump has a mirror image about the x-z plane within this tolerance: 1 mm, 1 g,
#: 0.001 deg, 0.1 % of chord for hinge fractions. Far below what a builder can hold, far above
#: the layout's round-off; a deliberately asymmetric aircraft (one segment more on a side,
#: ballast off the centreline) is well beyond it. Asymmetric aircraft are analysed (warned
#: here); ``synth.safety`` refuses their export afterwards, from the trim moments and CG.
SYMMETRY_TOL = 1e-3

# Plausibility for this kit class (warned, not refused): the reference and validation aircraft
# (assets/aircraft, tests/data/validation) have wing loadings 2.1-4.0 kg/m^2 and 0.5-1.0 kg
# per metre of span; the strip models and the gain design were checked on that class only.
#: Below it a wing of bare catalog segments alone (0.15 kg on 0.5 x 0.25 m: 1.2 kg/m^2) is
#: heavier: masses are missing (battery, pod), so trim, inertias and gains describe an aircraft
#: that cannot be built.
MIN_WING_LOADING = 1.0  # kg/m^2
#: Above it the stall speed at CL_max 1.2, sea level, is 14 m/s and more: beyond hand or
#: bungee launch, so beyond what this kit is for (and 4x the validation set's heaviest).
MAX_WING_LOADING = 15.0  # kg/m^2
#: Half the lightest bare-segment wing (0.3 kg/m): a mass table left out.
MIN_MASS_PER_SPAN = 0.15  # kg/m
#: 5x the validation set's heaviest: the wing's root bending load (~ m g b / 8) grows with mass
#: per span times span, so this is a structure the segment joiners were not built for.
MAX_MASS_PER_SPAN = 5.0  # kg/m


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
    warns += plausibility_warnings(aircraft, mass)
    sym = symmetry_warning(aircraft)
    if sym is not None:
        warns.append(sym)
    return Preflight(warnings=tuple(warns))


def plausibility_warnings(aircraft: Aircraft, mass: float) -> list[str]:
    """Wing loading and mass per span outside this kit's class (see the bounds above)."""
    out = []
    ref = aircraft.reference
    checks = (
        ("wing loading", mass / ref.S, "kg/m^2", MIN_WING_LOADING, MAX_WING_LOADING),
        ("mass per span", mass / ref.b, "kg/m", MIN_MASS_PER_SPAN, MAX_MASS_PER_SPAN),
    )
    for what, v, unit, lo, hi in checks:
        if not lo <= v <= hi:
            side = "below" if v < lo else "above"
            hint = ("missing module or [mass] masses?" if v < lo
                    else "check the module masses and the [mass] table")  # fmt: skip
            out.append(f"implausible for this kit: {what} {v:.2f} {unit} is {side} its range "
                       f"{lo:g}..{hi:g} {unit} ({hint})")  # fmt: skip
    return out


def _codes(values: list) -> np.ndarray:
    """Categorical values -> integers (equal values, equal codes)."""
    index: dict = {}
    return np.array([index.setdefault(v, len(index)) for v in values], float)


def _mirror(p: np.ndarray) -> np.ndarray:
    return p * np.array([1.0, -1.0, 1.0])


def _unmatched(a: np.ndarray, images: list[np.ndarray], tol: float) -> np.ndarray:
    """Rows of ``a`` that no row of any of ``images`` matches within ``tol`` (column-wise):
    ``images[k][i]`` is row i's mirror image in the k-th orientation."""
    from scipy.spatial import cKDTree  # nearest row in the max norm: O(N log N)

    tree = cKDTree(a)
    hit = np.zeros(len(a), bool)
    for im in images:
        d, _ = tree.query(im, k=1, p=np.inf)
        hit |= d <= tol
    return ~hit


def asymmetric_modules(aircraft: Aircraft, tol: float = SYMMETRY_TOL) -> list[str]:
    """Modules whose panels or mass lump have no mirror image about the x-z plane (file
    order). A panel's image is its corners with y negated (either section order: left-right
    surfaces swap their ends, fins keep bottom-top), the same chords, incidence, airfoil,
    control type, hinge fraction and deflection limit; a module's lump is its mass at the mean
    of its panel corners and body ends; point masses are their own lumps."""
    bad: set[str] = set()
    panels = aircraft.panels
    if panels:
        ls = np.array([p.le_start for p in panels], float)
        le = np.array([p.le_end for p in panels], float)
        cs = np.array([[p.chord_start] for p in panels])
        ce = np.array([[p.chord_end] for p in panels])
        ctl = [p.control for p in panels]
        inv = np.column_stack([
            [p.incidence_deg for p in panels],
            [c.chord_fraction if c else -1.0 for c in ctl],
            [c.max_deflection_deg if c else -1.0 for c in ctl],
            _codes([p.airfoil for p in panels]),
            _codes([c.type if c else None for c in ctl]),
            _codes([p.kind for p in panels]),
        ])  # fmt: skip
        a = np.hstack([ls, le, cs, ce, inv])
        swap = np.hstack([_mirror(le), _mirror(ls), ce, cs, inv])
        keep = np.hstack([_mirror(ls), _mirror(le), cs, ce, inv])
        for i in np.flatnonzero(_unmatched(a, [swap, keep], tol)):
            bad.add(panels[i].module_id)
    pts: dict[str, list[np.ndarray]] = {}
    for p in panels:
        cv = np.asarray(p.chord_vec)  # leading -> trailing edge
        pts.setdefault(p.module_id, []).extend(
            [p.le_start, p.le_end, p.le_start + cv * p.chord_start, p.le_end + cv * p.chord_end]
        )
    for b in aircraft.bodies:
        pts.setdefault(b.module_id, []).extend([b.start, b.end])
    names = list(pts)
    lumps = [[*np.mean(pts[m], axis=0), aircraft.module_params.get(m, {}).get("mass", 0.0)]
             for m in names]  # fmt: skip
    for name, m, pos in aircraft.point_masses:
        names.append(f"point mass '{name}'")
        lumps.append([*np.asarray(pos, float), float(m)])
    if lumps:
        lm = np.array(lumps, float)
        image = np.column_stack([_mirror(lm[:, :3]), lm[:, 3]])
        for i in np.flatnonzero(_unmatched(lm, [image], tol)):
            bad.add(names[i])
    order = {m: k for k, m in enumerate(aircraft.module_types)}
    return sorted(bad, key=lambda m: (order.get(m, len(order)), m))


def symmetry_warning(aircraft: Aircraft, tol: float = SYMMETRY_TOL) -> str | None:
    """One line naming the modules whose left and right do not match, or None."""
    bad = asymmetric_modules(aircraft, tol)
    if not bad:
        return None
    shown = ", ".join(bad[:8]) + (f" and {len(bad) - 8} more" if len(bad) > 8 else "")
    return (f"asymmetric: left and right differ (beyond {1000 * tol:g} mm / g) at {shown}: the "
            "aircraft rolls or yaws at trim, and the export gate refuses such gains")  # fmt: skip
