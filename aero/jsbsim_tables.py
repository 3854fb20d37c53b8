"""Nonlinear coefficient tables of the strip model for a 6-DOF simulator (JSBSim).

The same 3D model and section data as :func:`aero.analysis.analyze` (rebuilt from the
:class:`~aero.result.AeroResult`), evaluated over a grid of flight states in one batched call:

* static: body-axis ``CX, CY, CZ, Cl, Cm, Cn`` over angle of attack ``ALPHA_DEG`` x sideslip
  ``BETA_DEG`` (controls at zero, no rates);
* controls: for each input, the increment ``C(alpha, delta) - C(alpha, 0)`` over the input's
  deflection range (beta 0; the elevator's from zero controls, the other inputs' about the trim
  elevator);
* rates: body-axis derivatives per ``p b/2V``, ``q c/2V``, ``r b/2V`` at each alpha (central
  differences, beta 0, the trim elevator).

Coefficients: forces over ``q S``, moments about the CG over ``q S b`` (roll, yaw) and ``q S c``
(pitch), body axes of :mod:`geometry.conventions` (x forward, y right, z down).

Section stall: the strip models are linear in the section angle of attack.  Beyond a section's
attached range (``alpha_min_deg .. alpha_max_deg`` of its :class:`~aero.result.SectionData`)
each strip's lift is replaced by the stored viscous polar's swept ``cl(alpha)`` (NeuralFoil,
``assets/airfoils/*.polar.json``), continued from the linear value at the edge of the range, and
its profile drag by the polar's ``cd``; the change of force acts at the strip's quarter chord
along its local lift / drag directions.  The circulation is not re-solved (no decambering), so
the spanwise redistribution after a section stalls is not modelled; inside the attached range
the tables are the strip model exactly.  Without a polar (thin-airfoil data) a stalled section
loses 30 % of ``cl_max`` over 5 deg past its range, then holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aero.result import AeroResult, SectionData
from aero.trim import PITCH_INPUT, body_velocity

#: Angle-of-attack grid [deg]: -10..20 in 1-deg steps (the issue's range).
ALPHA_DEG = np.arange(-10.0, 20.0 + 0.5, 1.0)
#: Sideslip grid [deg]: dense near zero, where the small-perturbation derivatives live.
BETA_DEG = np.array([-20, -15, -10, -6, -3, -1, 0, 1, 3, 6, 10, 15, 20], dtype=float)
#: Deflection grid of each input as fractions of its ``max_deflection``.
DEFLECTION_FRACTIONS = np.array([-1.0, -0.75, -0.5, -0.25, -0.1, 0.0, 0.1, 0.25, 0.5, 0.75, 1.0])
COEFS: tuple[str, ...] = ("CX", "CY", "CZ", "Cl", "Cm", "Cn")
RATE_STEP = 1e-3  # normalised rate step of the central differences
POST_STALL_LOSS = 0.3  # fraction of cl_max lost past the range without a polar
POST_STALL_SPAN_DEG = 5.0


@dataclass(frozen=True)
class AeroTables:
    """Coefficient tables (see module docstring); angles in degrees, coefficients per unit."""

    alpha_deg: np.ndarray  # (na,)
    beta_deg: np.ndarray  # (nb,)
    static: dict[str, np.ndarray]  # coef -> (na, nb)
    control_deg: dict[str, np.ndarray]  # input -> deflection grid (nd,) [deg]
    control: dict[str, dict[str, np.ndarray]]  # input -> coef -> (na, nd) increments
    rates: dict[str, dict[str, np.ndarray]]  # "p" | "q" | "r" -> coef -> (na,) per normalised rate
    airspeed: float  # m/s, where the tables were evaluated (only the Reynolds number depends on it)

    def coefficients(
        self, alpha_deg: float, beta_deg: float = 0.0, controls_deg: dict[str, float] | None = None
    ) -> dict[str, float]:
        """The coefficients the tables give at one state without rates.

        Bilinear interpolation, like JSBSim's table lookup, for checks against the strip model.

        Parameters
        ----------
        alpha_deg : float
            [deg].
        beta_deg : float
            [deg].
        controls_deg : dict of str to float, optional
            Control input -> deflection [deg].

        Returns
        -------
        dict of str to float
            "CX", "CY", "CZ", "Cl", "Cm", "Cn" (body axes).
        """
        from scipy.interpolate import RegularGridInterpolator

        out = {}
        for c in COEFS:
            f = RegularGridInterpolator((self.alpha_deg, self.beta_deg), self.static[c])
            v = float(f([[alpha_deg, beta_deg]])[0])
            for k, d in (controls_deg or {}).items():
                g = RegularGridInterpolator(
                    (self.alpha_deg, self.control_deg[k]), self.control[k][c]
                )
                v += float(g([[alpha_deg, d]])[0])
            out[c] = v
        return out


def evaluator(aero: AeroResult, altitude: float = 0.0):
    """The 3D model an analysis was computed with (same strips, sections, CG and density).

    Parameters
    ----------
    aero : AeroResult
        The analysis (aircraft, strips, trim, mass, density, airspeed).
    altitude : float
        [m] (the sections' Reynolds numbers).

    Returns
    -------
    model : CoupledModel or ClassicModel
    per : list of SectionData
        Section data of each strip, as the analysis used them.
    """
    from aero.analysis import surface_sections
    from aero.classic import ClassicModel
    from aero.coupled import CoupledModel
    from aero.forces import section_arrays

    per, _, _, _ = surface_sections(
        aero.aircraft, aero.strips, aero.airspeed, aero.density, aero.inviscid, altitude
    )
    sec = section_arrays(aero.strips, per, aero.inviscid)
    if aero.model == "coupled":
        model = CoupledModel(aero.strips, sec, aero.mass.cg, aero.density, *aero.extra["chordwise"])
    else:
        model = ClassicModel(aero.aircraft, aero.strips, sec, aero.mass.cg, aero.density)
    return model, per


def _polar_curves(sd: SectionData, base_dir) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(alpha [rad], cl, cd) of the stored sweep nearest ``sd``'s Reynolds number, or None."""
    if sd.reynolds is None or not sd.source.startswith("neuralfoil"):
        return None
    from aero.airfoil import MissingPolarError, load_polar

    try:
        doc = load_polar(sd.name, base_dir)
    except (MissingPolarError, OSError):
        return None
    rows = doc.get("rows", [])
    if not rows or "alpha_deg" not in doc:
        return None
    row = min(rows, key=lambda r: abs(math.log(r["reynolds"] / sd.reynolds)))
    a = np.radians(np.asarray(doc["alpha_deg"], float))
    return a, np.asarray(row["sweep"]["cl"], float), np.asarray(row["sweep"]["cd"], float)


def _stall_increments(per: list[SectionData], base_dir, a_att: np.ndarray, cl: np.ndarray):
    """Section ``(dcl, dcd)`` (B,N) replacing the linear section beyond its attached range.

    ``a_att`` is the angle [rad] at which the linear section gives ``cl`` (flap included)."""
    dcl = np.zeros_like(cl)
    dcd = np.zeros_like(cl)
    groups: dict[int, list[int]] = {}
    for i, sd in enumerate(per):
        groups.setdefault(id(sd), []).append(i)
    for idx in groups.values():
        sd = per[idx[0]]
        lo, hi = math.radians(sd.alpha_min_deg), math.radians(sd.alpha_max_deg)
        a = a_att[:, idx]
        over, under = a > hi, a < lo
        if not (over.any() or under.any()):
            continue
        curves = _polar_curves(sd, base_dir)
        edge = np.where(over, hi, lo)
        cl_edge = sd.cl0 + sd.cl_alpha * edge
        if curves is not None:
            pa, pcl, pcd = curves
            cl_nl = cl_edge + np.interp(a, pa, pcl) - np.interp(edge, pa, pcl)
            lin_cd = sd.cd0 + sd.cd1 * cl[:, idx] + sd.cd2 * cl[:, idx] ** 2
            d_cd = np.interp(a, pa, pcd) - lin_cd
        else:
            past = np.minimum(np.abs(a - edge) / math.radians(POST_STALL_SPAN_DEG), 1.0)
            cl_nl = cl_edge - np.sign(cl_edge) * POST_STALL_LOSS * abs(sd.cl_max) * past
            d_cd = np.zeros_like(a)
        beyond = over | under
        dcl[:, idx] = np.where(beyond, cl_nl - cl[:, idx], 0.0)
        dcd[:, idx] = np.where(beyond, np.maximum(d_cd, 0.0), 0.0)
    return dcl, dcd


def evaluate_states(aero: AeroResult, model, per, vel, omega, controls, stall: bool = True):
    """Body force and moment of the strip model with section stall, for a batch of states.

    Parameters
    ----------
    aero : AeroResult
        The analysis (aircraft, strips, trim, mass, density, airspeed).
    model : CoupledModel or ClassicModel
        From :func:`evaluator`.
    per : list of SectionData
        From :func:`evaluator`.
    vel : ndarray
        (B, 3) body-axis velocities [m/s].
    omega : ndarray
        (B, 3) body rates [rad/s].
    controls : ndarray
        (B, K) inputs [rad], in ``model.inputs`` order.
    stall : bool
        Add the strip-wise post-stall lift and drag increments (circulation not re-solved).

    Returns
    -------
    force, moment : ndarray
        (B, 3) [N] and about the CG [N m], body axes.
    """
    ld = model.evaluate(vel, omega, controls, detail=stall)
    if not stall:
        return ld.force, ld.moment
    st = aero.strips
    sec_cla = np.array([sd.cl_alpha for sd in per])
    sec_al0 = np.array([-sd.cl0 / sd.cl_alpha for sd in per])
    a_att = ld.cl / sec_cla + sec_al0  # the angle at which the linear section gives this cl
    dcl, dcd = _stall_increments(per, getattr(aero.aircraft, "base_dir", None), a_att, ld.cl)
    if not (dcl.any() or dcd.any()):
        return ld.force, ld.moment
    # q_local * area from the Kutta-Joukowski lift per span: lps * width = cl q_local area
    lift = ld.lift_per_span * st.width
    with np.errstate(divide="ignore", invalid="ignore"):
        qa = np.where(np.abs(ld.cl) > 1e-6, lift / ld.cl, 0.0)
    if np.any(qa == 0.0):  # cl ~ 0 only inside the attached range: no increment there
        qa = np.where(qa == 0.0, 0.5 * aero.density * aero.airspeed**2 * st.area, qa)
    # local flow in the strip's plane at the effective angle (conventions: atan2(V.n, V.c)),
    # lift normal to it towards the lifting side, drag along it
    ca, sa = np.cos(ld.alpha)[..., None], np.sin(ld.alpha)[..., None]
    drag_dir = ca * st.chord_vec[None] + sa * st.normal[None]
    lift_dir = -sa * st.chord_vec[None] + ca * st.normal[None]
    df = (qa * dcl)[..., None] * lift_dir + (np.abs(qa) * dcd)[..., None] * drag_dir
    rel = st.r_qc - aero.mass.cg
    dm = np.cross(rel[None], df)
    return ld.force + df.sum(axis=1), ld.moment + dm.sum(axis=1)


def _coefs(force, moment, aero: AeroResult) -> dict[str, np.ndarray]:
    ref = aero.reference
    qs = 0.5 * aero.density * aero.airspeed**2 * ref.S
    return {
        "CX": force[:, 0] / qs,
        "CY": force[:, 1] / qs,
        "CZ": force[:, 2] / qs,
        "Cl": moment[:, 0] / (qs * ref.b),
        "Cm": moment[:, 1] / (qs * ref.c),
        "Cn": moment[:, 2] / (qs * ref.b),
    }


def build_tables(aero: AeroResult, altitude: float = 0.0, stall: bool = True) -> AeroTables:
    """Evaluate every table of :class:`AeroTables` in one batched call of the strip model.

    Parameters
    ----------
    aero : AeroResult
        The analysis (aircraft, strips, trim, mass, density, airspeed).
    altitude : float
        [m] (the sections' Reynolds numbers).
    stall : bool
        With section stall (:func:`evaluate_states`).

    Returns
    -------
    AeroTables
        Coefficients over alpha, beta [deg], control increments per deflection [deg], rate
        derivatives per normalised rate.
    """
    model, per = evaluator(aero, altitude)
    V = aero.airspeed
    inputs = model.inputs
    nk = len(inputs)
    al = np.radians(ALPHA_DEG)
    be = np.radians(BETA_DEG)
    # the other inputs' and the rate tables are taken about the trim pitch control: the strip
    # forces are quadratic in the circulation, so the rudder's effect, say, depends a little
    # (~2 %) on the elevator's deflection; the design point is where the tables must agree
    trim_ctl = np.zeros(nk)
    if PITCH_INPUT in inputs:
        trim_ctl[inputs.index(PITCH_INPUT)] = math.radians(aero.trim.controls_deg[PITCH_INPUT])
    na, nb = al.size, be.size
    vel, om, ctl = [], [], []
    # static grid
    A, Bt = np.meshgrid(al, be, indexing="ij")
    vel.append(body_velocity(V, A.ravel(), Bt.ravel()))
    om.append(np.zeros((na * nb, 3)))
    ctl.append(np.zeros((na * nb, nk)))
    # control grids (beta 0)
    dgrid = {}
    used = [k for k in inputs if k in aero.max_deflection_deg and k != "flap"]
    for k in used:
        d = np.radians(aero.max_deflection_deg[k]) * DEFLECTION_FRACTIONS
        dgrid[k] = d
        Ad, Dd = np.meshgrid(al, d, indexing="ij")
        vel.append(body_velocity(V, Ad.ravel()))
        om.append(np.zeros((Ad.size, 3)))
        c = np.zeros((Ad.size, nk)) if k == PITCH_INPUT else np.tile(trim_ctl, (Ad.size, 1))
        c[:, inputs.index(k)] = Dd.ravel()
        ctl.append(c)
    # rate perturbations: +/- for p, q, r at each alpha
    rscale = {
        "p": 2 * V / aero.reference.b,
        "q": 2 * V / aero.reference.c,
        "r": 2 * V / aero.reference.b,
    }
    for j, name in enumerate("pqr"):
        for sgn in (1.0, -1.0):
            o = np.zeros((na, 3))
            o[:, j] = sgn * RATE_STEP * rscale[name]
            vel.append(body_velocity(V, al))
            om.append(o)
            ctl.append(np.tile(trim_ctl, (na, 1)))
    force, moment = evaluate_states(
        aero, model, per, np.vstack(vel), np.vstack(om), np.vstack(ctl), stall
    )
    coef = _coefs(force, moment, aero)
    pos = 0
    static = {c: coef[c][pos : pos + na * nb].reshape(na, nb) for c in COEFS}
    pos += na * nb
    control, control_deg = {}, {}
    for k in used:
        nd = dgrid[k].size
        blk = {c: coef[c][pos : pos + na * nd].reshape(na, nd) for c in COEFS}
        zero = int(np.argmin(np.abs(dgrid[k])))
        control[k] = {c: blk[c] - blk[c][:, [zero]] for c in COEFS}
        control_deg[k] = np.degrees(dgrid[k])
        pos += na * nd
    rates = {}
    for name in "pqr":
        plus = {c: coef[c][pos : pos + na] for c in COEFS}
        minus = {c: coef[c][pos + na : pos + 2 * na] for c in COEFS}
        rates[name] = {c: (plus[c] - minus[c]) / (2 * RATE_STEP) for c in COEFS}
        pos += 2 * na
    return AeroTables(ALPHA_DEG.copy(), BETA_DEG.copy(), static, control_deg, control, rates, V)
