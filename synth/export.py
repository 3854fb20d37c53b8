"""PX4 / QGroundControl ``.params`` and ArduPilot ``.parm`` files of the rate-loop gains.

PX4 (tab separated, ``#`` comments; read by QGC and Mission Planner)::

    1	1	FW_RR_P	0.0235	9

with ``9`` = MAV_PARAM_TYPE_REAL32.  Written: ``FW_{RR,PR,YR}_{P,I,FF,IMAX}`` and
``FW_AIRSPD_TRIM`` (the gains are only valid with airspeed scaling about that speed).

ArduPilot (``NAME VALUE`` lines): ``{RLL,PTCH,YAW}_RATE_{P,I,FF}``, ``YAW_RATE_ENABLE 1`` (when
the yaw loop was designed) and ``SCALING_SPEED``; gains converted with
``K_AP = K_PX4 * 45 / 57.2958`` (:func:`synth.units.px4_to_ardupilot`, ``docs/autopilot.md``).

IMAX (PX4 ``FW_xR_IMAX``, fraction of full throw): sized by the synthesis from what the
integrator must hold (the commanded rate's share the feed-forward leaves to it, plus a trim
budget; :mod:`synth.design`).  ArduPilot's ``*_RATE_IMAX`` is not written (its units follow
AC_PID's internal scaling; the PX4 value is in the header).

Unsafe designs (:mod:`synth.safety`) are only written with ``unsafe`` reasons, one
``# UNSAFE: <reason>`` line each at the very top of both files.

Both files start with a provenance header (tool version, assembly name and sha256 of its TOML
text, airspeed, deflection limits, aero model, actuator and sample time); axes that could not be
designed are left out with a ``#`` comment saying why.  Values are printed with 6 significant
digits (REAL32 holds about 7); :func:`read_px4` / :func:`read_ardupilot` parse them back.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

from geometry.fileio import atomic_write
from synth.result import AXES, SynthResult
from synth.units import px4_to_ardupilot

#: PX4 parameter prefix of each axis, ArduPilot's.
PX4_PREFIX: dict[str, str] = {"roll": "FW_RR", "pitch": "FW_PR", "yaw": "FW_YR"}
AP_PREFIX: dict[str, str] = {"roll": "RLL_RATE", "pitch": "PTCH_RATE", "yaw": "YAW_RATE"}
MAV_PARAM_TYPE_REAL32 = 9
MAV_PARAM_TYPE_INT32 = 6


@functools.lru_cache(maxsize=1)
def tool_version() -> str:
    """The installed stripsynth version ("unknown" when not installed; read once per process:
    a sweep writes it into every configuration's files)."""
    try:
        return metadata.version("stripsynth")
    except metadata.PackageNotFoundError:
        return "unknown"


@dataclass(frozen=True)
class Provenance:
    """Where the gains came from (written as the files' header)."""

    assembly_name: str
    content_hash: str  # sha256 hex of the assembly TOML text
    airspeed: float  # m/s, trim airspeed of the design
    max_deflection_deg: dict[str, float] = field(default_factory=dict)  # input -> deg at |u| = 1
    aero_model: str = ""  # "coupled" | "classic" | "avl"
    tool_version: str = field(default_factory=tool_version)

    @classmethod
    def from_aero(cls, aero, assembly_name: str, content: bytes) -> Provenance:
        """Provenance of gains designed from ``aero`` (an ``AeroResult``) for the assembly whose
        file text is ``content``."""
        return cls(
            assembly_name=assembly_name,
            content_hash=hashlib.sha256(content).hexdigest(),
            airspeed=aero.airspeed,
            max_deflection_deg=dict(aero.max_deflection_deg),
            aero_model=aero.model,
        )

    def lines(self, synth: SynthResult) -> list[str]:
        """Header lines without the comment character."""
        limits = ", ".join(f"{k} {v:g} deg" for k, v in self.max_deflection_deg.items())
        return [
            f"stripsynth {self.tool_version}: rate-loop gains from geometry (not flight-tested)",
            f"assembly: {self.assembly_name}",
            f"assembly sha256: {self.content_hash}",
            f"aero model: {self.aero_model}",
            f"trim airspeed: {self.airspeed:.6g} m/s (gains valid with airspeed scaling to it)",
            f"max deflection at |u| = 1: {limits or 'n/a'}",
            f"actuator tau: {synth.actuator_tau:g} s, rate-loop sample time: "
            f"{synth.sample_time:g} s",
        ]


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def _axis_comment(synth: SynthResult, axis: str) -> list[str]:
    if axis in synth.errors:
        return [f"{axis}: not designed: {synth.errors[axis]}"]
    if axis not in synth.axes:
        return [f"{axis}: not designed"]
    a = synth.axes[axis]
    rb = a.robust
    out = [
        f"{axis}: law {a.law} (limited by {a.limited_by}), FF = {a.beta:.2f} x inverse static "
        f"gain, IMAX {a.imax:.3g}; nominal GM {a.gain_margin_db:.1f} dB, PM "
        f"{a.phase_margin_deg:.0f} deg, overshoot {a.full.overshoot:.0f} %"
        + (
            f"; worst of {rb['corners']} corners: GM {rb['worst_gm_db']:.1f} dB, PM "
            f"{rb['worst_pm_deg']:.0f} deg, overshoot {rb['worst_overshoot']:.0f} %"
            if rb
            else ""
        )
    ]
    out += [f"{axis}: WARNING: {w}" for w in a.warnings]
    return out


def _unsafe_lines(unsafe) -> list[str]:
    return [f"# UNSAFE: {r}" for r in unsafe]


def px4_params_text(synth: SynthResult, prov: Provenance, unsafe: tuple[str, ...] = ()) -> str:
    """The QGroundControl ``.params`` text (``unsafe``: the safety gate's reasons, if the user
    forced the export)."""
    lines = _unsafe_lines(unsafe)
    lines += [
        "# Onboard parameters for Vehicle 1",
        "#",
        "# Stack: PX4 Pro",
        "# Vehicle: Fixed Wing",
    ]
    lines += [f"# {s}" for s in prov.lines(synth)]
    lines += [
        "# gains in PX4 units (normalised output per rad/s, per rad); keep FW_ARSP_SCALE_EN = 1"
    ]
    for axis in AXES:
        lines += [f"# {s}" for s in _axis_comment(synth, axis)]
    lines += ["#", "# Vehicle-Id Component-Id Name Value Type"]
    rows: list[tuple[str, float]] = []
    for axis in AXES:
        a = synth.axes.get(axis)
        if a is None:
            continue
        pre = PX4_PREFIX[axis]
        rows += [(f"{pre}_P", a.P), (f"{pre}_I", a.I), (f"{pre}_FF", a.FF), (f"{pre}_IMAX", a.imax)]
    rows.append(("FW_AIRSPD_TRIM", synth.airspeed))
    lines += [f"1\t1\t{n}\t{_fmt(v)}\t{MAV_PARAM_TYPE_REAL32}" for n, v in rows]
    return "\n".join(lines) + "\n"


def ardupilot_parm_text(synth: SynthResult, prov: Provenance, unsafe: tuple[str, ...] = ()) -> str:
    """The ArduPilot ``.parm`` text (``unsafe`` as :func:`px4_params_text`)."""
    lines = _unsafe_lines(unsafe)
    lines += [f"# {s}" for s in prov.lines(synth)]
    lines += ["# gains converted from PX4 units: K_AP = K_PX4 * 45 / 57.2958"]
    for axis in AXES:
        lines += [f"# {s}" for s in _axis_comment(synth, axis)]
    rows: list[tuple[str, str]] = []
    for axis in AXES:
        a = synth.axes.get(axis)
        if a is None:
            continue
        pre = AP_PREFIX[axis]
        rows += [
            (f"{pre}_{k}", _fmt(px4_to_ardupilot(v)))
            for k, v in (("P", a.P), ("I", a.I), ("FF", a.FF))
        ]
    if "yaw" in synth.axes:
        rows.append(("YAW_RATE_ENABLE", "1"))
    rows.append(("SCALING_SPEED", _fmt(synth.airspeed)))
    lines += [f"{n} {v}" for n, v in rows]
    return "\n".join(lines) + "\n"


def write_px4(
    synth: SynthResult, path: str | os.PathLike, prov: Provenance, unsafe: tuple[str, ...] = ()
) -> None:
    """Write :func:`px4_params_text` to ``path`` atomically."""
    atomic_write(path, px4_params_text(synth, prov, unsafe))


def write_ardupilot(
    synth: SynthResult, path: str | os.PathLike, prov: Provenance, unsafe: tuple[str, ...] = ()
) -> None:
    """Write :func:`ardupilot_parm_text` to ``path`` atomically."""
    atomic_write(path, ardupilot_parm_text(synth, prov, unsafe))


def parse_px4(text: str) -> dict[str, float]:
    """``NAME -> value`` of a QGC ``.params`` text (comments and blank lines skipped)."""
    out = {}
    for line in text.splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        cols = line.split("\t")
        if len(cols) < 4:
            raise ValueError(f"not a QGC parameter line: {line!r}")
        out[cols[2]] = float(cols[3])
    return out


def parse_ardupilot(text: str) -> dict[str, float]:
    """``NAME -> value`` of an ArduPilot ``.parm`` text (``NAME VALUE``, also ``NAME,VALUE``)."""
    out = {}
    for line in text.splitlines():
        s = line.split("#", 1)[0].strip()
        if not s:
            continue
        parts = s.replace(",", " ").split()
        if len(parts) < 2:
            raise ValueError(f"not an ArduPilot parameter line: {line!r}")
        out[parts[0]] = float(parts[1])
    return out


def read_px4(path: str | os.PathLike) -> dict[str, float]:
    """Parameters of a QGC ``.params`` file."""
    return parse_px4(Path(path).read_text(encoding="utf-8"))


def read_ardupilot(path: str | os.PathLike) -> dict[str, float]:
    """Parameters of an ArduPilot ``.parm`` file."""
    return parse_ardupilot(Path(path).read_text(encoding="utf-8"))


def printed(x: float) -> float:
    """``x`` as it appears in the files (for round-trip comparisons)."""
    return float(_fmt(x)) if math.isfinite(x) else x
