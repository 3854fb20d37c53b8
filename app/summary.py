"""Readable text/markdown tables of a pipeline result (CLI summary, GUI panels, report).

One formatter for every view, so units and number formats are the same everywhere.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from aero.result import AeroResult
    from app.pipeline import PipelineResult
    from synth.result import SynthResult

#: Derivatives shown to users, with their units (AVL convention, see geometry.conventions).
DERIVATIVE_ROWS: tuple[tuple[str, str, str], ...] = (
    ("CL_alpha", "CLα", "1/rad"),
    ("Cm_alpha", "Cmα", "1/rad"),
    ("CY_beta", "CYβ", "1/rad"),
    ("Cl_beta", "Clβ", "1/rad"),
    ("Cn_beta", "Cnβ", "1/rad"),
    ("Cl_p", "Clp", "per pb/2V"),
    ("Cn_p", "Cnp", "per pb/2V"),
    ("CL_q", "CLq", "per qc/2V"),
    ("Cm_q", "Cmq", "per qc/2V"),
    ("Cl_r", "Clr", "per rb/2V"),
    ("Cn_r", "Cnr", "per rb/2V"),
    ("CY_r", "CYr", "per rb/2V"),
    ("Cl_delta_a", "Clδa", "1/rad"),
    ("Cn_delta_a", "Cnδa", "1/rad"),
    ("CL_delta_e", "CLδe", "1/rad"),
    ("Cm_delta_e", "Cmδe", "1/rad"),
    ("CY_delta_r", "CYδr", "1/rad"),
    ("Cl_delta_r", "Clδr", "1/rad"),
    ("Cn_delta_r", "Cnδr", "1/rad"),
)


def _table(header: list[str], rows: list[list[str]], markdown: bool) -> str:
    if markdown:
        lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines)
    widths = [
        max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)
    ]
    fmt = "  ".join(f"{{:<{w}}}" if i == 0 else f"{{:>{w}}}" for i, w in enumerate(widths))
    return "\n".join(fmt.format(*r) for r in [header, *rows])


def aircraft_text(aero: AeroResult, markdown: bool = False) -> str:
    """Mass, CG, inertia, references and trim.

    Parameters
    ----------
    aero : AeroResult
    markdown : bool
        A markdown table instead of aligned plain text.

    Returns
    -------
    str
    """
    m, ref, t = aero.mass, aero.reference, aero.trim
    cg = ", ".join(f"{v:+.4f}" for v in m.cg)
    rows = [
        ["mass", f"{m.mass:.3f}", "kg"],
        ["CG (x, y, z)", cg, "m"],
        ["Ixx / Iyy / Izz", f"{m.Ixx:.4f} / {m.Iyy:.4f} / {m.Izz:.4f}", "kg m²"],
        ["Ixz", f"{m.Ixz:+.5f}", "kg m²"],
        ["S / b / c", f"{ref.S:.4f} / {ref.b:.3f} / {ref.c:.4f}", "m², m, m"],
        ["airspeed / density", f"{aero.airspeed:.2f} / {aero.density:.4f}", "m/s, kg/m³"],
        ["trim alpha", f"{t.alpha_deg:+.2f}", "deg"],
        ["trim CL / CD", f"{t.CL:.4f} / {t.CD:.4f}", ""],
        ["trim elevator", f"{t.elevator_deg:+.2f}", "deg"],
        ["neutral point x", f"{aero.neutral_point_x:+.4f}", "m"],
        ["static margin", f"{100 * aero.static_margin:.1f}", "% MAC"],
    ]
    return _table(["quantity", "value", "unit"], rows, markdown)


def derivatives_text(
    aero: AeroResult,
    markdown: bool = False,
    reference: dict[str, tuple[float, float]] | None = None,
) -> str:
    """Derivative table (stability axes, per rad).

    Parameters
    ----------
    aero : AeroResult
    markdown : bool
        A markdown table instead of aligned plain text.
    reference : dict of str to (float, float), optional
        Key -> (ours like for like, AVL): the AVL run is inviscid, so it is compared with our
        inviscid values, shown beside the ones in use.

    Returns
    -------
    str
    """
    header = ["derivative", "value", "unit"]
    if reference is not None:
        header += ["inviscid", "AVL", "diff"]
    rows = []
    for key, label, unit in DERIVATIVE_ROWS:
        if key not in aero.derivatives:
            continue
        v = aero.derivatives[key]
        row = [label if markdown else key, f"{v:+.4f}", unit]
        if reference is not None:
            pair = reference.get(key)
            row += (
                ["—", "—", ""]
                if pair is None
                else [f"{pair[0]:+.4f}", f"{pair[1]:+.4f}", difference_text(*pair)]
            )
        rows.append(row)
    return _table(header, rows, markdown)


def difference_text(ours: float, ref: float, floor: float = 0.02) -> str:
    """Percent difference, or the absolute one when the reference is near zero.

    Parameters
    ----------
    ours, ref : float
    floor : float
        Below this ``|ref|`` the absolute difference is given.

    Returns
    -------
    str
        ``"+1.2 %"`` or ``"+0.0012"``.
    """
    if abs(ref) < floor:
        return f"{ours - ref:+.4f} abs"
    return f"{100 * (ours - ref) / abs(ref):+.1f} %"


def modes_text(aero: AeroResult, markdown: bool = False) -> str:
    """The airframe modes: eigenvalue [1/s], wn [rad/s], zeta, stability verdict.

    Parameters
    ----------
    aero : AeroResult
    markdown : bool
        A markdown table instead of aligned plain text.

    Returns
    -------
    str
    """
    rows = []
    for md in aero.modes:
        ev = md.eigenvalue
        eig = f"{ev.real:+.3f}" + (f" ± {abs(ev.imag):.3f}j" if abs(ev.imag) > 1e-9 else "")
        if md.stable:
            verdict = "stable"
        else:
            verdict = (
                f"UNSTABLE (doubles in {md.time_to_double:.1f} s)"
                if md.time_to_double
                else "UNSTABLE"
            )
        rows.append([md.name, eig, f"{md.wn:.3f}", f"{md.zeta:.3f}", verdict])
    return _table(["mode", "eigenvalue [1/s]", "wn [rad/s]", "zeta", "verdict"], rows, markdown)


def gains_text(synth: SynthResult, markdown: bool = False) -> str:
    """The gains in PX4 and ArduPilot names, with the nominal and worst-corner checks.

    Parameters
    ----------
    synth : SynthResult
    markdown : bool
        A markdown table instead of aligned plain text.

    Returns
    -------
    str
    """
    from synth.export import AP_PREFIX, PX4_PREFIX
    from synth.units import px4_to_ardupilot

    rows = []
    for name, a in synth.axes.items():
        rb, d = a.robust, a.disturbance
        nan = float("nan")
        worst = f"{rb.get('worst_gm_db', nan):.0f} / {rb.get('worst_pm_deg', nan):.0f}"
        dist = f"{d.get('peak_rate_deg_s', nan):.1f} / {d.get('recovery_s', nan):.2f}"
        rows.append(
            [
                name,
                PX4_PREFIX[name],
                f"{a.P:.3f}",
                f"{a.I:.3f}",
                f"{a.FF:.3f}",
                f"{a.imax:.2f}",
                AP_PREFIX[name],
                f"{px4_to_ardupilot(a.P):.3f}",
                f"{px4_to_ardupilot(a.I):.3f}",
                f"{px4_to_ardupilot(a.FF):.3f}",
                f"{a.gain_margin_db:.0f} / {a.phase_margin_deg:.0f}",
                worst,
                f"{a.full.rise_time:.2f}",
                f"{a.full.overshoot:.0f} / {rb.get('worst_overshoot', nan):.0f}",
                dist,
                f"{a.full.peak_deflection_deg:.1f} / {a.max_deflection_deg:.0f}",
                "yes" if a.targets_met else "NO",
            ]
        )
    for name, msg in synth.errors.items():
        rows.append([name] + ["—"] * 15 + [msg])
    header = [
        "axis",
        "PX4",
        "P",
        "I",
        "FF",
        "IMAX",
        "ArduPilot",
        "P",
        "I",
        "FF",
        "GM/PM [dB/deg]",
        "worst GM/PM",
        "rise [s]",
        "overshoot/worst [%]",
        "dist. peak [deg/s] / back [s]",
        "peak/max defl [deg]",
        "targets",
    ]
    return _table(header, rows, markdown)


def summary_text(pipe: PipelineResult, errors: bool = True) -> str:
    """The ``stripsynth analyze`` printout.

    Parameters
    ----------
    pipe : PipelineResult
    errors : bool
        Include the errors (False: the CLI prints them to stderr, once).

    Returns
    -------
    str
    """
    out = [f"{pipe.assembly.name}"]
    if pipe.aero is not None:
        a = pipe.aero
        out += [
            "",
            f"model: {a.model}{' (inviscid)' if a.inviscid else ''}, {a.strips.n} strips",
            "",
            aircraft_text(a),
            "",
            derivatives_text(a),
            "",
            modes_text(a),
        ]
    if pipe.synth is not None:
        law = pipe.synth.law
        out += [
            "",
            f"rate-loop gains (law {law}; valid at the trim airspeed; worst = over "
            "the uncertainty box; dist. = 10 % moment step):",
            gains_text(pipe.synth),
        ]
        v = pipe.safety
        out += [
            "",
            "export: "
            + (
                "safe"
                if v.safe
                else "REFUSED (stripsynth export --force writes the files marked UNSAFE)"
            ),
        ]
        out += [f"  refused: {r}" for r in v.reasons]
        out += [f"warning: {w}" for w in v.warnings]
    if pipe.warnings:
        out += [""] + [f"warning: {w}" for w in pipe.warnings]
    if pipe.errors and errors:
        out += [""] + [f"error: {e}" for e in pipe.errors]
    return "\n".join(out)
