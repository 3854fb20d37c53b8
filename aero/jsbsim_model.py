"""A JSBSim aircraft from the strip model: ``<root>/aircraft/<stem>/<stem>.xml`` + ``reset00.xml``.

What the files hold (``docs/jsbsim.md``):

* metrics: S, b, c of :class:`~geometry.aircraft.Reference`; the aerodynamic reference point
  at the CG (the tables' moments are about the CG already).
* mass_balance: mass, CG and the full inertia tensor about the CG of :mod:`geometry.mass`
  (JSBSim's default product convention; ``inertia/ixz-slugs_ft2`` is the tensor entry
  ``-sum m x z``).
* ground_reactions: four stiff BOGEY contacts (nose, wing tips, tail) so the model is complete.
* propulsion: one electric engine with a ``direct`` thruster at the CG along body x (thrust
  [lbf] = power [W] x throttle x 550 / 745.7, no torque, no propeller dynamics: the thrust our
  trim assumes), sized so that the trim thrust needs half throttle.
* flight_control: JSBSim's conventional inputs ``fcs/{aileron,elevator,rudder}-cmd-norm`` (plus
  the trim inputs ``fcs/{roll,pitch,yaw}-trim-cmd-norm``) in FlightGear's sense -- aileron +1
  rolls right, elevator +1 pitches nose down, rudder +1 yaws nose right -- scaled by each input's
  ``max_deflection`` and mixed to the surfaces with the gains of :mod:`geometry.conventions`
  (elevons, ruddervators); every surface an ``<actuator>`` with a first-order lag (servo tau),
  a rate limit and its travel limit; the aerodynamic tables see the inputs recovered from the
  surface positions (least squares of the mixer), so a saturated surface counts as such.
* aerodynamics: the tables of :mod:`aero.jsbsim_tables` (body axes).

Properties added by the model: ``fcs/<surface>-pos-rad`` / ``-pos-deg`` of each actuator and
``fcs/stripsynth/<input>-rad`` (the effective input the tables use).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aero.errors import AeroError
from aero.jsbsim_tables import COEFS, AeroTables
from aero.result import AeroResult
from geometry.conventions import G0, RHO_SEA_LEVEL
from geometry.fileio import atomic_write

#: The conventional JSBSim command of each control input, and the sign taking the command (in
#: FlightGear's sense) to our input's positive direction (conventions: aileron + = right
#: trailing edge down = roll left, so it is the opposite of aileron-cmd-norm).
COMMANDS: dict[str, tuple[str, str, float]] = {
    "aileron": ("fcs/aileron-cmd-norm", "fcs/roll-trim-cmd-norm", -1.0),
    "elevator": ("fcs/elevator-cmd-norm", "fcs/pitch-trim-cmd-norm", 1.0),
    "rudder": ("fcs/rudder-cmd-norm", "fcs/yaw-trim-cmd-norm", 1.0),
}
#: Torque-convention command (PX4's ``vehicle_torque_setpoint``, positive = positive body
#: moment) -> the conventional JSBSim command: roll and yaw pass, pitch is negated.
TORQUE_TO_COMMAND: dict[str, tuple[str, float]] = {
    "roll": ("fcs/aileron-cmd-norm", 1.0),
    "pitch": ("fcs/elevator-cmd-norm", -1.0),
    "yaw": ("fcs/rudder-cmd-norm", 1.0),
}
DEFAULT_SERVO_TAU = 0.05  # s (the synthesis' default actuator lag)
DEFAULT_RATE_LIMIT_DEG_S = 450.0  # deg/s, a typical digital servo (0.13 s / 60 deg)
AGL_M = 100.0  # m of clearance below the design altitude (the terrain is placed there)
THROTTLE_AT_TRIM = 0.5


@dataclass(frozen=True)
class Surface:
    """One actuator: the panels it moves share these input gains (conventions)."""

    name: str
    gains: dict[str, float]  # control input -> gain
    max_deflection_deg: float  # travel limit


def surfaces(aero: AeroResult) -> list[Surface]:
    """The actuated surfaces of the aircraft, one per (module, side, gains).

    Parameters
    ----------
    aero : AeroResult
        The analysis (aircraft, strips, trim, mass, density, airspeed).

    Returns
    -------
    list of Surface
        JSBSim-safe name, gains per control input, travel [deg] (the smallest of its panels).
    """
    groups: dict[tuple, list] = {}
    for p in aero.aircraft.panels:
        c = p.control
        if c is None:
            continue
        g = tuple(sorted((k, float(v)) for k, v in c.gains.items() if v and k in COMMANDS))
        if not g:
            continue
        ymid = 0.5 * (float(p.le_start[1]) + float(p.le_end[1]))
        side = "left" if ymid < -1e-9 else "right" if ymid > 1e-9 else "center"
        groups.setdefault((p.module_id, c.type, side, g), []).append(c.max_deflection_deg)
    count: dict[str, int] = {}
    for mid, typ, _side, _g in groups:
        count[f"{mid}-{typ}"] = count.get(f"{mid}-{typ}", 0) + 1
    out, used = [], set()
    for (mid, typ, side, g), lims in groups.items():
        base = f"{mid}-{typ}"
        name = _safe(base if count[base] == 1 else f"{base}-{side}")
        while name in used:  # two surfaces of one module on the same side
            name += "-2"
        used.add(name)
        out.append(Surface(name, dict(g), float(min(lims))))
    return out


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in name).lower()


def density_altitude(density: float) -> float:
    """ISA altitude of a density (inverse of ``conventions.isa_density``).

    Parameters
    ----------
    density : float
        [kg/m^3].

    Returns
    -------
    float
        [m].
    """
    k = G0 / (287.05287 * 0.0065) - 1.0
    t = 288.15 * (density / RHO_SEA_LEVEL) ** (1.0 / k)
    return (288.15 - t) / 0.0065


def _sub(parent, tag, text=None, **attrib):
    e = ET.SubElement(parent, tag, {k: str(v) for k, v in attrib.items()})
    if text is not None:
        e.text = f" {text} "
    return e


def _loc(parent, xyz_body, name=None, tag="location"):
    """Location in JSBSim's structural frame (x aft, y right, z up) from body axes [m]."""
    attrs = {"unit": "M"}
    if name:
        attrs["name"] = name
    e = _sub(parent, tag, **attrs)
    x, y, z = (float(v) for v in xyz_body)
    for t, v in (("x", -x), ("y", y), ("z", -z)):
        _sub(e, t, f"{v:.6f}")
    return e


def _num(x: float) -> str:
    return f"{x:.8g}"


def _table_2d(parent, row_prop, col_prop, rows, cols, data, row_scale, col_scale):
    t = _sub(parent, "table")
    _sub(t, "independentVar", row_prop, lookup="row")
    _sub(t, "independentVar", col_prop, lookup="column")
    lines = ["", "        " + " ".join(_num(c * col_scale) for c in cols)]
    for r, vals in zip(rows, data, strict=True):
        lines.append(f"{_num(r * row_scale)} " + " ".join(_num(v) for v in vals))
    _sub(t, "tableData").text = "\n".join(lines) + "\n"


def _table_1d(parent, row_prop, rows, data, row_scale):
    t = _sub(parent, "table")
    _sub(t, "independentVar", row_prop, lookup="row")
    lines = [""] + [f"{_num(r * row_scale)} {_num(v)}" for r, v in zip(rows, data, strict=True)]
    _sub(t, "tableData").text = "\n".join(lines) + "\n"


_AXES = {"CX": "X", "CY": "Y", "CZ": "Z", "Cl": "ROLL", "Cm": "PITCH", "Cn": "YAW"}
_LENGTH = {"Cl": "metrics/bw-ft", "Cm": "metrics/cbarw-ft", "Cn": "metrics/bw-ft"}
_RATE = {
    "p": ("aero/bi2vel", "velocities/p-aero-rad_sec"),
    "q": ("aero/ci2vel", "velocities/q-aero-rad_sec"),
    "r": ("aero/bi2vel", "velocities/r-aero-rad_sec"),
}
D2R = math.pi / 180.0


def _aerodynamics(root, tables: AeroTables, inputs: list[str]):
    aero = _sub(root, "aerodynamics")
    for c in COEFS:
        ax = _sub(aero, "axis", name=_AXES[c], frame="BODY")

        def head(name, desc, _ax=ax, _c=c):
            f = _sub(_ax, "function", name=f"aero/coefficient/{_c}_{name}")
            _sub(f, "description", desc)
            p = _sub(f, "product")
            _sub(p, "property", "aero/qbar-psf")
            _sub(p, "property", "metrics/Sw-sqft")
            if _c in _LENGTH:
                _sub(p, "property", _LENGTH[_c])
            return p

        p = head("basic", f"{c}(alpha, beta), controls neutral, no rates")
        _table_2d(
            p,
            "aero/alpha-rad",
            "aero/beta-rad",
            tables.alpha_deg,
            tables.beta_deg,
            tables.static[c],
            D2R,
            D2R,
        )
        for k in inputs:
            p = head(k, f"{c} increment of the {k}(alpha, input)")
            _table_2d(
                p,
                "aero/alpha-rad",
                f"fcs/stripsynth/{k}-rad",
                tables.alpha_deg,
                tables.control_deg[k],
                tables.control[k][c],
                D2R,
                D2R,
            )
        for r, (scale, rate) in _RATE.items():
            p = head(r, f"d{c}/d({r} normalised)(alpha)")
            _sub(p, "property", scale)
            _sub(p, "property", rate)
            _table_1d(p, "aero/alpha-rad", tables.alpha_deg, tables.rates[r][c], D2R)


def _flight_control(
    root,
    aero: AeroResult,
    surfs: list[Surface],
    inputs: list[str],
    servo_tau: float,
    rate_limit_deg_s: float,
):
    fcs = _sub(root, "flight_control", name="stripsynth")
    ch = _sub(fcs, "channel", name="commands")
    # conventional command + trim, clipped to +-1, scaled to our input [rad]
    for k in inputs:
        cmd, trim, sign = COMMANDS[k]
        s = _sub(ch, "summer", name=f"fcs/stripsynth/{k}-cmd-sum")
        _sub(s, "input", cmd)
        _sub(s, "input", trim)
        clip = _sub(s, "clipto")
        _sub(clip, "min", "-1")
        _sub(clip, "max", "1")
        g = _sub(ch, "pure_gain", name=f"fcs/stripsynth/{k}-cmd-rad")
        _sub(g, "input", f"fcs/stripsynth/{k}-cmd-sum")
        _sub(g, "gain", _num(sign * math.radians(aero.max_deflection_deg[k])))
    ch = _sub(fcs, "channel", name="surfaces")
    for s in surfs:
        lim = math.radians(s.max_deflection_deg)
        f = _sub(ch, "fcs_function", name=f"fcs/{s.name}-cmd-rad")
        fn = _sub(f, "function")
        sm = _sub(fn, "sum")
        _sub(sm, "value", "0")  # <sum> needs two arguments
        for k, g in s.gains.items():
            pr = _sub(sm, "product")
            _sub(pr, "value", _num(g))
            _sub(pr, "property", f"fcs/stripsynth/{k}-cmd-rad")
        clip = _sub(f, "clipto")
        _sub(clip, "min", _num(-lim))
        _sub(clip, "max", _num(lim))
        a = _sub(ch, "actuator", name=f"fcs/{s.name}-actuator")
        _sub(a, "input", f"fcs/{s.name}-cmd-rad")
        _sub(a, "lag", _num(1.0 / servo_tau))
        _sub(a, "rate_limit", _num(math.radians(rate_limit_deg_s)))
        clip = _sub(a, "clipto")
        _sub(clip, "min", _num(-lim))
        _sub(clip, "max", _num(lim))
        _sub(a, "output", f"fcs/{s.name}-pos-rad")
        d = _sub(ch, "pure_gain", name=f"fcs/{s.name}-pos-deg")
        _sub(d, "input", f"fcs/{s.name}-pos-rad")
        _sub(d, "gain", _num(180.0 / math.pi))
    # effective inputs from the surface positions: least squares of the mixer
    G = np.array([[s.gains.get(k, 0.0) for k in inputs] for s in surfs])
    demix = np.linalg.pinv(G) if G.size else np.zeros((len(inputs), 0))
    ch = _sub(fcs, "channel", name="effective inputs")
    for i, k in enumerate(inputs):
        f = _sub(ch, "fcs_function", name=f"fcs/stripsynth/{k}-rad")
        sm = _sub(_sub(f, "function"), "sum")
        _sub(sm, "value", "0")
        for j, s in enumerate(surfs):
            if abs(demix[i, j]) > 1e-12:
                pr = _sub(sm, "product")
                _sub(pr, "value", _num(demix[i, j]))
                _sub(pr, "property", f"fcs/{s.name}-pos-rad")


def _contacts(root, aero: AeroResult):
    ac, mp = aero.aircraft, aero.mass
    pts = np.array([p.le_start for p in ac.panels] + [p.le_end for p in ac.panels], float)
    for b in ac.bodies:
        pts = np.vstack([pts, b.start, b.end])
    below = mp.cg[2] + 0.05  # 5 cm below the CG (z down)
    nose = [pts[:, 0].max(), 0.0, below]
    tail = [pts[:, 0].min(), 0.0, below]
    left = [mp.cg[0], pts[:, 1].min(), below]
    right = [mp.cg[0], pts[:, 1].max(), below]
    k = mp.mass * G0 / 0.01  # N/m: 1 cm static deflection on one contact
    c = 2.0 * math.sqrt(k * mp.mass)  # critically damped
    gr = _sub(root, "ground_reactions")
    for name, xyz in (("NOSE", nose), ("LEFT_TIP", left), ("RIGHT_TIP", right), ("TAIL", tail)):
        ct = _sub(gr, "contact", type="BOGEY", name=name)
        _loc(ct, xyz)
        _sub(ct, "static_friction", "0.8")
        _sub(ct, "dynamic_friction", "0.5")
        _sub(ct, "rolling_friction", "0.05")
        _sub(ct, "spring_coeff", _num(k), unit="N/M")
        _sub(ct, "damping_coeff", _num(c), unit="N/M/SEC")
        _sub(ct, "max_steer", "0", unit="DEG")
        _sub(ct, "brake_group", "NONE")
        _sub(ct, "retractable", "0")


def motor_power_watts(aero: AeroResult) -> float:
    """Electric power for which the trim thrust is ``THROTTLE_AT_TRIM`` of full throttle.

    The direct thruster's thrust [lbf] is the power in ft lbf/s.

    Parameters
    ----------
    aero : AeroResult
        The analysis (aircraft, strips, trim, mass, density, airspeed).

    Returns
    -------
    float
        [W].
    """
    thrust_lbf = max(float(aero.extra.get("thrust", 0.0)), 0.05 * aero.mass.mass * G0) / 4.4482216
    return thrust_lbf / THROTTLE_AT_TRIM * 745.7 / 550.0


def model_xml(
    aero: AeroResult,
    tables: AeroTables,
    name: str,
    servo_tau: float = DEFAULT_SERVO_TAU,
    rate_limit_deg_s: float = DEFAULT_RATE_LIMIT_DEG_S,
) -> str:
    """The ``<fdm_config>`` document (see the module docstring).

    Parameters
    ----------
    aero : AeroResult
        The analysis (aircraft, strips, trim, mass, density, airspeed).
    tables : AeroTables
        The coefficient tables (:func:`aero.jsbsim_tables.build_tables`).
    name : str
        The model name (JSBSim-safe).
    servo_tau : float
        First-order actuator time constant [s], > 0.
    rate_limit_deg_s : float
        Surface rate limit [deg/s], > 0.

    Returns
    -------
    str
        The aircraft XML.

    Raises
    ------
    AeroError
        A servo time constant or rate limit that is not positive.
    """
    if not servo_tau > 0:
        raise AeroError(f"servo tau must be > 0 s, got {servo_tau!r}")
    if not rate_limit_deg_s > 0:
        raise AeroError(f"servo rate limit must be > 0 deg/s, got {rate_limit_deg_s!r}")
    inputs = [k for k in COMMANDS if k in tables.control]
    if "elevator" not in inputs:
        raise AeroError("no pitch control: JSBSim's trim needs an elevator, elevon or ruddervator")
    surfs = surfaces(aero)
    ref, mp = aero.reference, aero.mass
    root = ET.Element("fdm_config", name=name, version="2.0", release="ALPHA")
    hdr = _sub(root, "fileheader")
    _sub(hdr, "author", "stripsynth")
    _sub(
        hdr,
        "description",
        f"{name}: strip-model tables at {aero.airspeed:g} m/s ({aero.model} model)",
    )
    met = _sub(root, "metrics")
    _sub(met, "wingarea", _num(ref.S), unit="M2")
    _sub(met, "wingspan", _num(ref.b), unit="M")
    _sub(met, "chord", _num(ref.c), unit="M")
    _loc(met, mp.cg, "AERORP")
    _loc(met, mp.cg, "EYEPOINT")
    _loc(met, mp.cg, "VRP")
    mb = _sub(root, "mass_balance")
    inertia = mp.inertia
    # JSBSim's default (negated_crossproduct_inertia="true") tensor is [[ixx, -ixy, ixz],
    # [-ixy, iyy, -iyz], [ixz, -iyz, izz]]: ixz is the tensor entry itself (= -Ixz of Etkin's
    # sign; ``inertia/ixz-slugs_ft2`` reports that entry), ixy and iyz their negatives
    for tag, v in (
        ("ixx", inertia[0, 0]),
        ("iyy", inertia[1, 1]),
        ("izz", inertia[2, 2]),
        ("ixy", -inertia[0, 1]),
        ("ixz", inertia[0, 2]),
        ("iyz", -inertia[1, 2]),
    ):
        _sub(mb, tag, _num(v), unit="KG*M2")
    _sub(mb, "emptywt", _num(mp.mass), unit="KG")
    _loc(mb, mp.cg, "CG")
    _contacts(root, aero)
    prop = _sub(root, "propulsion")
    eng = _sub(prop, "engine", file="stripsynth_motor")
    _loc(eng, mp.cg)
    o = _sub(eng, "orient", unit="DEG")
    for t in ("roll", "pitch", "yaw"):
        _sub(o, t, "0")
    th = _sub(eng, "thruster", file="stripsynth_direct")
    _loc(th, mp.cg)
    o = _sub(th, "orient", unit="DEG")
    for t in ("roll", "pitch", "yaw"):
        _sub(o, t, "0")
    _flight_control(root, aero, surfs, inputs, servo_tau, rate_limit_deg_s)
    _aerodynamics(root, tables, inputs)
    ET.indent(root, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def reset_xml(aero: AeroResult, altitude: float) -> str:
    """Initial conditions: level flight at the design airspeed and (density) altitude.

    Wings level, heading north, our trim alpha; the terrain ``AGL_M`` below.

    Parameters
    ----------
    aero : AeroResult
        The analysis (aircraft, strips, trim, mass, density, airspeed).
    altitude : float
        Above sea level [m].

    Returns
    -------
    str
        ``reset00.xml``.
    """
    root = ET.Element("initialize", name="reset00")
    _sub(root, "latitude", "47.0", unit="DEG")
    _sub(root, "longitude", "8.0", unit="DEG")
    _sub(root, "elevation", _num(altitude - AGL_M), unit="M")
    _sub(root, "altitudeMSL", _num(altitude), unit="M")
    _sub(root, "vt", _num(aero.airspeed / 0.3048), unit="FT/SEC")
    _sub(root, "alpha", _num(aero.trim.alpha_deg), unit="DEG")
    _sub(root, "beta", "0", unit="DEG")
    _sub(root, "gamma", "0", unit="DEG")
    _sub(root, "phi", "0", unit="DEG")
    _sub(root, "psi", "0", unit="DEG")
    _sub(root, "running", "-1")
    ET.indent(root, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def engine_xml(aero: AeroResult) -> str:
    """The electric engine file (power from :func:`motor_power_watts`).

    Parameters
    ----------
    aero : AeroResult
        The analysis (aircraft, strips, trim, mass, density, airspeed).

    Returns
    -------
    str
    """
    return (
        '<?xml version="1.0"?>\n<electric_engine name="stripsynth_motor">\n'
        f'  <power unit="WATTS"> {_num(motor_power_watts(aero))} </power>\n'
        "</electric_engine>\n"
    )


THRUSTER_XML = '<?xml version="1.0"?>\n<direct name="stripsynth_direct">\n</direct>\n'


def write_jsbsim(
    aero: AeroResult,
    root_dir: str | Path,
    stem: str,
    *,
    altitude: float | None = None,
    servo_tau: float = DEFAULT_SERVO_TAU,
    rate_limit_deg_s: float = DEFAULT_RATE_LIMIT_DEG_S,
    tables: AeroTables | None = None,
) -> Path:
    """Write a JSBSim root: ``aircraft/<stem>/<stem>.xml``, ``reset00.xml``, ``Engines/``.

    Parameters
    ----------
    aero : AeroResult
        The analysis (aircraft, strips, trim, mass, density, airspeed).
    root_dir : str or Path
        The JSBSim root directory (created if needed).
    stem : str
        The model name (made JSBSim-safe: letters, digits, ``-``, ``_``).
    altitude : float, optional
        [m]; default the ISA altitude of the analysis' density.
    servo_tau : float
        Actuator time constant [s].
    rate_limit_deg_s : float
        Surface rate limit [deg/s].
    tables : AeroTables, optional
        Precomputed tables; default built here.

    Returns
    -------
    Path
        The aircraft's XML file.

    Raises
    ------
    AeroError
        An empty name, an invalid servo, or a root that cannot be created.
    """
    from aero.jsbsim_tables import build_tables

    stem = _safe(stem)
    if not stem:
        raise AeroError("JSBSim model name is empty")
    alt = density_altitude(aero.density) if altitude is None else float(altitude)
    tables = build_tables(aero, alt) if tables is None else tables
    folder = Path(root_dir) / "aircraft" / stem
    try:
        (folder / "Engines").mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise AeroError(f"{root_dir}: cannot create the JSBSim root: {e.strerror}") from e
    xml = model_xml(aero, tables, stem, servo_tau, rate_limit_deg_s)
    atomic_write(folder / "Engines" / "stripsynth_motor.xml", engine_xml(aero))
    atomic_write(folder / "Engines" / "stripsynth_direct.xml", THRUSTER_XML)
    atomic_write(folder / "reset00.xml", reset_xml(aero, alt))
    return atomic_write(folder / f"{stem}.xml", xml)
