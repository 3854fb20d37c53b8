"""``analyze()``: assembly (or aircraft + flight point) -> :class:`~aero.result.AeroResult`.

Strips -> 2D section data per surface Reynolds number -> the chosen 3D model (``coupled``
default, or ``classic``) -> trim -> one batched evaluation of every perturbation for the
stability derivatives and the 6-DOF linear model -> modes.  The coupled model's factored
influence matrix is cached per strip geometry (:func:`aero.coupled.cached_elements`), so
re-analysing after an edit that leaves the geometry alone (mass, CG, airspeed) skips it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from aero.airfoil import section_data
from aero.allocator import keep_freed_memory
from aero.blas import use_blas_threads
from aero.classic import ClassicModel
from aero.coupled import N_FLAP, N_MAIN, CoupledModel
from aero.derivatives import coefficients, derivative_states, derivatives_from
from aero.errors import AeroError
from aero.forces import section_arrays
from aero.linear import linear_from_loads, linear_states, name_modes
from aero.preflight import preflight
from aero.result import AeroResult, SectionData, StripLoads, Trim
from aero.trim import PITCH_INPUT, trim
from geometry.aircraft import Aircraft
from geometry.cache import LockedCache
from geometry.conventions import reynolds
from geometry.mass import MassProperties, mass_properties
from geometry.strips import DEFAULT_DENSITY, Strips, make_strips, strip_counts

MODELS = ("coupled", "classic")


def surface_sections(
    aircraft: Aircraft, strips: Strips, airspeed: float, density: float, inviscid: bool,
    altitude: float = 0.0,
) -> tuple[list, dict[str, SectionData], dict[str, SectionData], list[str]]:  # fmt: skip
    """SectionData per strip: each (surface, airfoil) at the surface's area-weighted mean chord
    Reynolds number.  Returns (per strip, by airfoil name [largest surface using it],
    by "surface:airfoil", warnings)."""
    per = [None] * strips.n
    by_name: dict[str, SectionData] = {}
    by_surf: dict[str, SectionData] = {}
    area_of: dict[str, float] = {}
    warns: list[str] = []
    base = getattr(aircraft, "base_dir", None)
    for s in range(len(strips.surface_names)):
        for a in range(len(strips.airfoil_names)):
            m = (strips.surface == s) & (strips.airfoil == a)
            if not np.any(m):
                continue
            name = strips.airfoil_names[a]
            area = float(strips.area[m].sum())
            cbar = float((strips.chord[m] * strips.area[m]).sum() / area)
            re = float(reynolds(airspeed, cbar, density, altitude))
            sd, w = section_data(name, None if inviscid else re, inviscid=inviscid, base_dir=base)
            if w and w not in warns:
                warns.append(w)
            by_surf[f"{strips.surface_names[s]}:{name}"] = sd
            if area > area_of.get(name, -1.0):
                by_name[name], area_of[name] = sd, area
            for i in np.flatnonzero(m):
                per[i] = sd
    return per, by_name, by_surf, warns


# The last few aircraft's strips: ``build_aircraft`` returns the same Aircraft object for the
# same assembly, so repeated analyses (GUI re-renders, benchmarks, design-only edits) skip the
# strip cutting.  Keyed by identity (Aircraft holds arrays: no hash); the entry keeps the object
# alive so an id is never reused while cached.
_STRIPS = LockedCache(8, name="strips")


def _strips_of(aircraft: Aircraft, density: float, spacing: str) -> Strips:
    key = (id(aircraft), float(density), spacing)
    hit = _STRIPS.get(key)
    if hit is not None and hit[0] is aircraft:
        return hit[1]
    strips = make_strips(aircraft, density, spacing=spacing)
    got = _STRIPS.put(key, (aircraft, strips))
    return got[1] if got[0] is aircraft else strips


def pitch_control(aircraft: Aircraft) -> tuple[str, tuple[str, str]]:
    """The pitch control's name ("elevator", "elevon", "ruddervator", joined by "/" when
    mixed) and the usual remedies when trim needs more than it gives: (trailing edges up,
    trailing edges down). A tailless aircraft trims nose-up with reflex, not with a tail's
    download; moving the CG aft lowers the nose-up moment needed but also the static margin."""
    panels = [p for p in aircraft.panels if p.control is not None]
    types = sorted({p.control.type for p in panels if p.control.gains.get(PITCH_INPUT)})
    name = "/".join(types) or "elevator"
    if not any(p.kind in ("horizontal", "vtail") for p in aircraft.panels):
        return name, (
            "a reflexed airfoil (less nose-down pitching moment), the CG further aft (keep a "
            "positive static margin), or a tail",
            "the CG further forward, or an airfoil with less reflex",
        )
    return name, (
        f"the CG further aft, or a larger tail or {name}",
        f"the CG further forward, or a larger tail or {name}",
    )


#: Stages :func:`analyze` reports through its ``progress`` callback, in order.
STAGES = ("strips", "influence solve", "trim", "derivatives")

Progress = Callable[[str, int], None]  # (stage, strip count)


def analyze(
    source,
    *,
    model: str | None = None,
    inviscid: bool = False,
    density: float | None = None,
    spacing: str | None = None,
    airspeed: float | None = None,
    air_density: float | None = None,
    mass: MassProperties | None = None,
    strips: Strips | None = None,
    chordwise: tuple[int, int] = (N_MAIN, N_FLAP),
    progress: Progress | None = None,
) -> AeroResult:
    """Analyse an :class:`~geometry.assembly.Assembly` or an :class:`Aircraft`.

    ``model`` "coupled" | "classic" (default: the assembly's ``[analysis] model``, else
    coupled); ``inviscid`` thin-airfoil section data, no profile drag; ``density`` strips per
    metre of panel (default the assembly's ``strip_density`` / ``DEFAULT_DENSITY``);
    ``spacing`` "uniform" | "cosine"; ``airspeed`` [m/s] and ``air_density`` [kg/m^3] override
    the assembly's flight point (required for a bare Aircraft); ``mass`` overrides
    :func:`mass_properties`; ``strips`` bypasses :func:`make_strips`; ``chordwise`` the
    (ahead, behind hinge) element counts of control strips in the coupled model ((1, 0): plain).
    ``progress(stage, n_strips)`` is called as each of :data:`STAGES` starts (after the
    preflight checks; the caller decides what is worth showing).
    Raises :class:`AeroError` when the aircraft cannot be trimmed.
    """
    use_blas_threads()  # one BLAS thread count for every analysis: reproducible numbers
    keep_freed_memory()  # freed arrays reused, not faulted in again (aero.allocator)
    return _analyze(source, model=model, inviscid=inviscid, density=density,
                    spacing=spacing, airspeed=airspeed, air_density=air_density, mass=mass,
                    strips=strips, chordwise=chordwise, progress=progress)  # fmt: skip


@dataclass(frozen=True)
class _Point:
    """The aircraft and its flight point, resolved from the source and the overrides."""

    aircraft: Aircraft
    params: dict
    airspeed: float
    rho: float
    altitude: float


def _flight_point(source, airspeed, air_density) -> _Point:
    if isinstance(source, Aircraft):
        if airspeed is None:
            raise AeroError("analyze(aircraft) needs airspeed=")
        rho = air_density if air_density is not None else 1.225
        return _Point(source, {}, airspeed, rho, 0.0)
    from geometry.layout import build_aircraft

    return _Point(
        build_aircraft(source),
        source.analysis_params,
        source.airspeed if airspeed is None else airspeed,
        source.density if air_density is None else air_density,
        source.altitude,
    )


def _analyze(source, *, model, inviscid, density, spacing, airspeed, air_density, mass, strips,
             chordwise, progress=None) -> AeroResult:  # fmt: skip
    pt = _flight_point(source, airspeed, air_density)
    aircraft, airspeed, rho = pt.aircraft, pt.airspeed, pt.rho
    model = model or pt.params.get("model", "coupled")
    if model not in MODELS:
        raise AeroError(f"unknown aero model {model!r} (choose {', '.join(MODELS)})")
    density = density or pt.params.get("strip_density", DEFAULT_DENSITY)
    spacing = spacing or pt.params.get("spacing", "uniform")
    if not aircraft.panels:
        raise AeroError("no lifting surface attached")
    mps: list[MassProperties] = [] if mass is None else [mass]

    def mass_kg() -> float:
        if not mps:
            mps.append(mass_properties(aircraft))
        return mps[0].mass

    counted: list[int] = []

    def n_strips() -> int:
        if not counted:
            n = strips.n if strips is not None else int(strip_counts(aircraft, density).sum())
            counted.append(n)
        return counted[0]

    pre = preflight(aircraft, mass_kg, n_strips)  # milliseconds: before any aerodynamics
    mp = mps[0]

    def stage(name: str) -> None:
        if progress is not None:
            progress(name, n_strips())

    stage("strips")
    if strips is None:
        strips = _strips_of(aircraft, density, spacing)
    per, by_name, by_surf, warns = surface_sections(
        aircraft, strips, airspeed, rho, inviscid, pt.altitude
    )
    warns = [*pre.warnings, *warns]
    sec = section_arrays(strips, per, inviscid)
    stage("influence solve")
    if model == "coupled":
        ev = CoupledModel(strips, sec, mp.cg, rho, *chordwise)
    else:
        ev = ClassicModel(aircraft, strips, sec, mp.cg, rho)
    stage("trim")
    tp, det = _trim(ev, aircraft, strips, sec, airspeed, mp, warns)
    stage("derivatives")
    st = _stability(ev, aircraft.reference, airspeed, rho, mp, tp)
    if st.static_margin < 0:
        warns.append(f"statically unstable: static margin {100 * st.static_margin:.1f} % of c")
    return _result(model, inviscid, aircraft, strips, mp, airspeed, rho, by_name, by_surf,
                   density, spacing, chordwise, ev.inputs, tp, det, st, warns)  # fmt: skip


def _trim(ev, aircraft: Aircraft, strips: Strips, sec, airspeed: float, mp: MassProperties,
          warns: list[str]):  # fmt: skip
    """Trim, and the strip loads at trim with the airfoil range check: a wing strip beyond
    its airfoil's valid alpha range is an error (too slow or too heavy), a tail strip a
    warning (appended to ``warns``). Returns (trim point, detailed loads)."""
    inputs = ev.inputs
    maxdef = {k: aircraft.max_deflection_deg(k) for k in inputs}
    lim = np.radians(maxdef[PITCH_INPUT]) if PITCH_INPUT in maxdef else None
    control, remedies = pitch_control(aircraft)
    # the strip loads at trim come from trim's own final evaluation (the same state)
    tp = trim(ev, airspeed, mp.mass, aircraft.reference.c, lim, control=control,
              remedies=remedies, detail=True)  # fmt: skip
    det = tp.loads
    a_loc = det.alpha[0]
    over = (a_loc > sec.alpha_max) | (a_loc < sec.alpha_min)
    if np.any(over):
        kinds = np.array([aircraft.panels[p].kind for p in strips.panel])
        worst = int(np.argmax(np.maximum(a_loc - sec.alpha_max, sec.alpha_min - a_loc)))
        sname = strips.surface_names[strips.surface[worst]]
        msg = (f"at trim, surface '{sname}' reaches a local alpha of "
               f"{np.degrees(a_loc[worst]):.1f} deg, outside its airfoil's valid range "
               f"{np.degrees(sec.alpha_min[worst]):.1f}.."
               f"{np.degrees(sec.alpha_max[worst]):.1f} deg")  # fmt: skip
        if np.any(over & (kinds == "wing")):
            raise AeroError(msg + f" (trim alpha {np.degrees(tp.alpha):.1f} deg at "
                            f"{airspeed:.1f} m/s: too slow or too heavy)")  # fmt: skip
        warns.append(msg)
    return tp, det


@dataclass(frozen=True)
class _Stability:
    derivatives: dict
    neutral_point_x: float
    static_margin: float
    linear: object
    modes: object


def _stability(ev, ref, airspeed: float, rho: float, mp: MassProperties, tp) -> _Stability:
    """One batched evaluation of every derivative and 6-DOF perturbation about the trim:
    the stability derivatives, neutral point, static margin, linear model and modes."""
    from aero.forces import Loads

    inputs = ev.inputs
    db = derivative_states(airspeed, tp.alpha, tp.controls, inputs, ref)
    lv, lo, lc, lsteps = linear_states(airspeed, tp.alpha, tp.controls, ref.b)
    nd = db.vel.shape[0]
    ld = _evaluate_distinct(ev, np.vstack([db.vel, lv]), np.vstack([db.omega, lo]),
                            np.vstack([db.controls, lc]))  # fmt: skip
    dl = Loads(ld.force[:nd], ld.moment[:nd])
    der = derivatives_from(coefficients(dl, db.vel, rho, ref), db)
    cla, cma = der["CL_alpha"], der["Cm_alpha"]
    x_np = float(mp.cg[0] + ref.c * cma / cla)  # body x forward: Cm_a = CL_a (x_np - x_cg)/c
    sm = float((mp.cg[0] - x_np) / ref.c)
    lin, _, _ = linear_from_loads(ld.force[nd:], ld.moment[nd:], lv, lo, lsteps, tp, airspeed,
                                  mp.mass, mp.inertia, inputs)  # fmt: skip
    modes = name_modes(np.linalg.eigvals(lin.lon_arrays.A), np.linalg.eigvals(lin.lat_arrays.A))
    return _Stability(der, x_np, sm, lin, modes)


def _evaluate_distinct(ev, vel: np.ndarray, omega: np.ndarray, controls: np.ndarray):
    """``ev.evaluate`` of a batch, each distinct state once: the derivative and linear-model
    batches share the trim and every control perturbation (7 of 39 rows of 5seg_vtail,
    bitwise equal states).  Rows in the batch's order; force and moment only."""
    from aero.forces import Loads

    rows = np.concatenate([vel, omega, controls], axis=1)
    first: dict[bytes, int] = {}
    which = np.array([first.setdefault(r.tobytes(), len(first)) for r in rows])
    if len(first) == len(rows):
        return ev.evaluate(vel, omega, controls)
    keep = np.unique(which, return_index=True)[1]  # the first row of each distinct state
    ld = ev.evaluate(vel[keep], omega[keep], controls[keep])
    return Loads(ld.force[which], ld.moment[which])


def _result(model, inviscid, aircraft, strips, mp, airspeed, rho, by_name, by_surf, density,
            spacing, chordwise, inputs, tp, det, st: _Stability, warns) -> AeroResult:  # fmt: skip
    ref = aircraft.reference
    der = st.derivatives
    q = 0.5 * rho * airspeed**2
    ctl_deg = {k: float(np.degrees(tp.controls[i])) for i, k in enumerate(inputs)}
    tr = Trim(
        alpha_deg=float(np.degrees(tp.alpha)),
        CL=der["CL_trim"],
        CD=der["CD_trim"],
        controls_deg=ctl_deg,
        elevator_deg=ctl_deg.get(PITCH_INPUT, 0.0),
        iterations=tp.iterations,
    )
    loads = StripLoads(
        cl=det.cl[0],
        alpha_deg=np.degrees(det.alpha[0]),
        lift_per_span=det.lift_per_span[0],
        force=det.strip_force[0],
    )
    return AeroResult(
        model=model,
        inviscid=inviscid,
        aircraft=aircraft,
        strips=strips,
        mass=mp,
        reference=ref,
        airspeed=float(airspeed),
        density=float(rho),
        airfoils=by_name,
        trim=tr,
        derivatives=der,
        neutral_point_x=st.neutral_point_x,
        static_margin=st.static_margin,
        linear=st.linear,
        modes=st.modes,
        strip_loads=loads,
        max_deflection_deg={k: aircraft.max_deflection_deg(k) for k in inputs},
        warnings=tuple(warns),
        extra={
            "thrust": tp.thrust,
            "dynamic_pressure": q,
            "airfoils_by_surface": by_surf,
            "strip_density": density,
            "spacing": spacing,
            "chordwise": tuple(chordwise) if model == "coupled" else None,
            "trim_residual": tp.residual.tolist(),
            # what a symmetric trim leaves on the lateral axes (an asymmetric aircraft): side
            # force, rolling and yawing moment coefficients about the CG, body axes
            "trim_lateral": {
                "CY": float(det.force[0][1] / (q * ref.S)),
                "Cl": float(det.moment[0][0] / (q * ref.S * ref.b)),
                "Cn": float(det.moment[0][2] / (q * ref.S * ref.b)),
            },
        },
    )
