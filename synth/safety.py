"""The export safety gate: should these gains be written as autopilot parameters at all?

Refused (exit 2 on the CLI, downloads disabled in the GUI, ``--force`` writes them with one
``# UNSAFE: <reason>`` line per reason) when any of these holds:

* the pipeline could not trim or analyse the aircraft, or an axis could not be designed;
* static margin below :data:`MIN_STATIC_MARGIN` (2 % MAC): statically unstable or nearly so;
* mass or geometry asymmetric: the CG off the centreline by more than :data:`MAX_CG_OFFSET`
  (0.5 %) of the span, or the symmetric trim leaves a rolling or yawing moment that would need
  more than :data:`MAX_TRIM_DEFLECTION_DEG` of aileron or rudder to hold (no lateral trim in
  the design);
* an axis misses its nominal or robust targets (:mod:`synth.design`).

Warned (written anyway): static margin above :data:`HIGH_STATIC_MARGIN` (35 % MAC: sluggish in
pitch, large trim deflection and trim drag).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from synth.result import AXES

MIN_STATIC_MARGIN = 0.02  # fraction of the mean aerodynamic chord
HIGH_STATIC_MARGIN = 0.35
MAX_CG_OFFSET = 0.005  # fraction of the span
MAX_TRIM_DEFLECTION_DEG = 0.5  # deg of aileron / rudder to hold a lateral trim moment


@dataclass(frozen=True)
class SafetyVerdict:
    """The gate's verdict: ``reasons`` refuse the export (one line each), ``warnings`` do not."""

    safe: bool
    reasons: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()

    def to_json(self) -> dict:
        return {"safe": self.safe, "reasons": list(self.reasons), "warnings": list(self.warnings)}


def assess(aero, synth, errors: tuple[str, ...] = ()) -> SafetyVerdict:
    """The verdict for an analysis (``aero``: :class:`aero.result.AeroResult` or None, ``synth``:
    :class:`synth.result.SynthResult` or None, ``errors``: the pipeline's one-line errors)."""
    # an axis' error is listed once, below, as that axis not being designed
    axis_errors = tuple(f"{a}: " for a in (synth.errors if synth is not None else ()))
    reasons = [
        f"analysis failed: {e}" for e in errors if not (axis_errors and e.startswith(axis_errors))
    ]
    warnings: list[str] = []
    if aero is None:
        if not reasons:
            reasons.append("no aerodynamic analysis")
        return SafetyVerdict(False, tuple(reasons))
    sm = float(aero.static_margin)
    if sm < MIN_STATIC_MARGIN:
        reasons.append(
            f"static margin {100 * sm:.1f} % MAC is below {100 * MIN_STATIC_MARGIN:.0f} %: move "
            "the CG forward (ballast in the pod) or enlarge the tail"
        )
    elif sm > HIGH_STATIC_MARGIN:
        warnings.append(
            f"static margin {100 * sm:.0f} % MAC is above {100 * HIGH_STATIC_MARGIN:.0f} %: "
            "sluggish pitch, large trim elevator and trim drag; move the CG aft"
        )
    span = float(aero.reference.b)
    cg_y = float(aero.mass.cg[1])
    if abs(cg_y) > MAX_CG_OFFSET * span:
        reasons.append(
            f"asymmetric: CG {1000 * cg_y:+.0f} mm off the centreline "
            f"({100 * abs(cg_y) / span:.1f} "
            f"% of the span > {100 * MAX_CG_OFFSET:.1f} %): balance the wing"
        )
    lat = aero.extra.get("trim_lateral", {})
    der = aero.derivatives
    for coef, ctl, dname in (("Cl", "aileron", "Cl_delta_a"), ("Cn", "rudder", "Cn_delta_r")):
        c, dc = lat.get(coef), der.get(dname)
        if c is None:
            continue
        need = math.degrees(abs(c / dc)) if dc else math.inf
        if need > MAX_TRIM_DEFLECTION_DEG:
            moment = "rolling" if coef == "Cl" else "yawing"
            have = f"{need:.1f} deg of {ctl}" if math.isfinite(need) else f"a {ctl} it lacks"
            reasons.append(
                f"asymmetric: a {moment} moment at trim ({coef} = {c:+.4f}) would need {have} "
                "held: make the aircraft symmetric"
            )
    if synth is None:
        reasons.append("no gains designed")
        return SafetyVerdict(False, tuple(reasons), tuple(warnings))
    for axis in AXES:
        if axis in synth.errors:
            reasons.append(f"{axis}: not designed ({synth.errors[axis]})")
        elif axis not in synth.axes:
            reasons.append(f"{axis}: not designed")
        else:
            a = synth.axes[axis]
            if not a.targets_met:
                reasons.append(f"{axis}: " + "; ".join(a.target_notes))
    return SafetyVerdict(not reasons, tuple(dict.fromkeys(reasons)), tuple(warnings))
