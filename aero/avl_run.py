"""Run AVL (through OptVL) on an aircraft at the design-point trim, in a subprocess.

:func:`run_avl` exports the aircraft (:mod:`aero.avl_export`) into a directory, runs
``aero/_avl_worker.py`` there (AVL resolves airfoil files from the working directory; every
``OVLSolver`` leaks its static arrays, so each run gets a fresh process), captures AVL's Fortran
output and raises :class:`AvlRunError` when it reports an error (a missing airfoil file only
prints ``File OPEN error`` and AVL would silently fly a flat plate).

Trim: ``CL = W / (q S)`` by alpha and ``Cm = 0`` by the elevator (the ``elevator`` input, which
elevons and ruddervators also serve), other controls at 0.  The derivatives are returned with
exactly the keys of :data:`aero.result.DERIVATIVE_KEYS` and their units: stability axes, per
radian (AVL's control derivatives are per degree and are converted), rates per ``p b/2V``,
``q c/2V``, ``r b/2V`` (AVL's own normalisation).

Richardson option: AVL's control derivatives converge only ~1/N with the chordwise count (the
hinge jump is smeared over one panel), so with ``richardson=True`` the aircraft is also solved at
``2 * nchord``; ``derivatives`` then holds ``2 f(2N) - f(N)`` for the control derivatives and the
``2N`` values for everything else (those converge faster than 1/N, so extrapolating them would
overshoot), ``trim`` is the ``2N`` trim, and ``derivatives_n`` keeps the plain ``N`` values.
``nchord=4, richardson=True`` (:data:`VALIDATION_LATTICE`) is within 0.5 % of the same
extrapolation from 8 and 16 chordwise at a tenth of the cost (``docs/avl.md``).
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from aero.avl_export import DEFAULT_NCHORD, DEFAULT_SPAN_DENSITY, AvlModel, avl_model, write_model
from aero.result import DERIVATIVE_KEYS, SectionData, Trim
from geometry.aircraft import Aircraft, Reference
from geometry.conventions import G0
from geometry.errors import StripsynthError
from geometry.mass import MassProperties

WORKER = Path(__file__).resolve().parent / "_avl_worker.py"
INSTALL_HINT = "AVL comparison needs OptVL: pip install stripsynth[avl]  (or: pip install optvl)"
#: The lattice the comparison, the report and the tests use.
VALIDATION_LATTICE: dict[str, Any] = {"nchord": 4, "richardson": True}
_PER_DEG = 180.0 / math.pi  # AVL control derivative per deg -> per rad

#: our key -> (OptVL dictionary, OptVL key, factor).  "{c}" is filled with the control name.
_KEYS: dict[str, tuple[str, str, float]] = {
    "CL_alpha": ("stab", "dCL/dalpha", 1.0),
    "Cm_alpha": ("stab", "dCm/dalpha", 1.0),
    "CY_beta": ("stab", "dCY/dbeta", 1.0),
    "Cl_beta": ("stab", "dCl'/dbeta", 1.0),
    "Cn_beta": ("stab", "dCn'/dbeta", 1.0),
    "Cl_p": ("stab", "dCl'/dp'", 1.0),
    "Cn_p": ("stab", "dCn'/dp'", 1.0),
    "Cm_q": ("stab", "dCm/dq'", 1.0),
    "CL_q": ("stab", "dCL/dq'", 1.0),
    "Cl_r": ("stab", "dCl'/dr'", 1.0),
    "Cn_r": ("stab", "dCn'/dr'", 1.0),
    "CY_r": ("stab", "dCY/dr'", 1.0),
    "Cl_delta_a": ("control", "dCl'/daileron", _PER_DEG),
    "Cn_delta_a": ("control", "dCn'/daileron", _PER_DEG),
    "Cm_delta_e": ("control", "dCm/delevator", _PER_DEG),
    "CL_delta_e": ("control", "dCL/delevator", _PER_DEG),
    "Cn_delta_r": ("control", "dCn'/drudder", _PER_DEG),
    "CY_delta_r": ("control", "dCY/drudder", _PER_DEG),
    "Cl_delta_r": ("control", "dCl'/drudder", _PER_DEG),
}
# Extra derivatives kept for diagnostics (same units), not part of the contract.
_EXTRA: dict[str, tuple[str, str, float]] = {
    "CD_alpha": ("stab", "dCD/dalpha", 1.0),
    "Cm_beta": ("stab", "dCm/dbeta", 1.0),
    "Cl_alpha": ("stab", "dCl'/dalpha", 1.0),
    "Cm_delta_a": ("control", "dCm/daileron", _PER_DEG),
    "CL_delta_a": ("control", "dCL/daileron", _PER_DEG),
    "Cm_delta_r": ("control", "dCm/drudder", _PER_DEG),
    "Cl_delta_e": ("control", "dCl'/delevator", _PER_DEG),
    "Cn_delta_e": ("control", "dCn'/delevator", _PER_DEG),
    "CL_delta_f": ("control", "dCL/dflap", _PER_DEG),
    "Cm_delta_f": ("control", "dCm/dflap", _PER_DEG),
}


class AvlRunError(StripsynthError):
    """OptVL is missing, AVL reported an error, or the run failed or timed out."""


@dataclass(frozen=True)
class AvlResult:
    """AVL's trim and derivatives in stripsynth's conventions (``geometry.conventions``)."""

    trim: Trim
    derivatives: dict[str, float]  # DERIVATIVE_KEYS (0.0 where the control is absent)
    extra_derivatives: dict[str, float]
    neutral_point_x: float  # m, body axes (x forward)
    static_margin: float  # fraction of c
    reference: Reference
    airspeed: float  # m/s
    density: float  # kg/m^3
    CL_target: float
    controls: tuple[str, ...]  # AVL control names
    surfaces: tuple[str, ...]
    mesh: dict[str, int]  # vortices, strips, surfaces, ... as AVL counted them
    nchord: int
    nspan_density: float
    seconds: float  # wall time of the whole run (export + subprocess)
    solve_seconds: float  # OptVL load + trim + derivatives, inside the worker
    avl_path: Path | None  # kept export (None when it was in a temporary directory)
    log: str  # AVL's Fortran output
    richardson: bool = False
    derivatives_n: dict[str, float] | None = None  # plain N-lattice values when richardson
    raw: dict[str, Any] = field(default_factory=dict, repr=False)

    def to_json(self) -> dict[str, Any]:
        """The ``avl`` block of ``analyze --compare avl --json`` (aero part)."""
        return {
            "model": "avl",
            "trim": self.trim.to_json(),
            "derivatives": dict(self.derivatives),
            "richardson": self.richardson,
            "neutral_point_x": self.neutral_point_x,
            "static_margin": self.static_margin,  # fraction of c (kept for existing readers)
            "static_margin_pct_mac": 100.0 * self.static_margin,
            "lattice": {"nchord": self.nchord, "nspan_density": self.nspan_density, **self.mesh},
            "seconds": self.seconds,
        }


def optvl_available() -> bool:
    """True when ``optvl`` can be imported (checked lazily; the package is an optional extra)."""
    try:
        import optvl  # noqa: F401
    except ImportError:
        return False
    return True


def require_optvl() -> None:
    """Raise :class:`AvlRunError` with the install hint when ``optvl`` is missing."""
    if not optvl_available():
        raise AvlRunError(INSTALL_HINT)


_ERROR_RE = re.compile(r"error|not found|cannot|\*\*\*", re.IGNORECASE)


def _check_log(log: str) -> None:
    bad = [ln.strip() for ln in log.splitlines() if _ERROR_RE.search(ln)]
    if bad:
        raise AvlRunError("AVL reported: " + " | ".join(dict.fromkeys(bad))[:600])


def _convert(case: dict) -> tuple[dict[str, float], dict[str, float]]:
    def pick(table):
        out = {}
        for key, (blk, k, fac) in table.items():
            v = case[blk].get(k)
            out[key] = 0.0 if v is None else float(v) * fac
        return out

    return pick(_KEYS), pick(_EXTRA)


def solve_files(
    workdir: str | Path,
    geometry: list[str],
    *,
    airspeed: float,
    density: float,
    CL: float,
    trim_control: str | None = "elevator",
    timeout: float = 120.0,
) -> tuple[list[dict], str]:
    """Solve ``.avl`` files in one OptVL worker process.

    Parameters
    ----------
    workdir : str or Path
        The directory holding the files and their airfoil files (AVL resolves them from the
        working directory); the run files are written there.
    geometry : list of str
        ``.avl`` file names relative to ``workdir``.
    airspeed : float
        [m/s].
    density : float
        [kg/m^3].
    CL : float
        The lift coefficient to trim to.
    trim_control : str or None
        The control that trims Cm = 0 ("elevator"); None: alpha only.
    timeout : float
        [s].

    Returns
    -------
    cases : list of dict
        The worker's raw result per file.
    log : str
        AVL's output.

    Raises
    ------
    AvlRunError
        OptVL is missing, the worker failed or timed out, or AVL reported an error.
    """
    wd = Path(workdir)
    spec = {"geometry": list(geometry), "velocity": airspeed, "density": density, "CL": CL}
    spec["trim_control"] = trim_control
    (wd / "run_spec.json").write_text(json.dumps(spec), encoding="utf-8")
    try:
        proc = subprocess.run(
            [sys.executable, str(WORKER), "run_spec.json", "run_out.json"],
            cwd=wd,
            capture_output=True,
            text=True,
            timeout=timeout,
        )
    except subprocess.TimeoutExpired as e:
        raise AvlRunError(f"AVL run timed out after {timeout:g} s") from e
    log = proc.stdout + proc.stderr
    if proc.returncode != 0:
        if "No module named 'optvl'" in log:
            raise AvlRunError(INSTALL_HINT)
        tail = "\n".join(log.strip().splitlines()[-8:])
        raise AvlRunError(f"AVL worker failed (exit {proc.returncode}):\n{tail}")
    _check_log(proc.stdout)
    cases = json.loads((wd / "run_out.json").read_text(encoding="utf-8"))["cases"]
    return cases, log


def run_model(
    model: AvlModel,
    *,
    airspeed: float,
    density: float,
    CL: float,
    models_2n: AvlModel | None = None,
    workdir: str | Path | None = None,
    timeout: float = 120.0,
    stem: str = "aircraft",
) -> tuple[list[dict], str, Path, float]:
    """Write an AVL model (and its 2x chordwise copy) and solve them in one worker process.

    Parameters
    ----------
    model : AvlModel
    airspeed : float
        [m/s].
    density : float
        [kg/m^3].
    CL : float
        The lift coefficient to trim to.
    models_2n : AvlModel, optional
        The same model with twice the chordwise vortices (Richardson extrapolation).
    workdir : str or Path, optional
        Keep the files there; default a temporary directory, removed afterwards.
    timeout : float
        [s].
    stem : str
        File name stem of the ``.avl`` files.

    Returns
    -------
    cases : list of dict
        The worker's raw cases (``model`` first).
    log : str
        AVL's output.
    workdir : Path
        Where the files were written.
    seconds : float
        Wall time [s].
    """
    require_optvl()
    t0 = time.perf_counter()
    tmp = None
    if workdir is None:
        tmp = tempfile.TemporaryDirectory(prefix="stripsynth-avl-")
        workdir = tmp.name
    wd = Path(workdir)
    try:
        geos = [write_model(model, wd / f"{stem}.avl")[0].name]
        if models_2n is not None:
            geos.append(write_model(models_2n, wd / f"{stem}_2n.avl")[0].name)
        trim = "elevator" if "elevator" in model.controls else None
        cases, log = solve_files(
            wd, geos, airspeed=airspeed, density=density, CL=CL, trim_control=trim, timeout=timeout
        )
        return cases, log, wd, time.perf_counter() - t0
    finally:
        if tmp is not None:
            tmp.cleanup()


def _derivatives(cases: list[dict], richardson: bool) -> tuple[dict, dict, dict | None]:
    """Derivatives of the finest lattice solved (the last case), key and extra ones; with
    ``richardson`` the control derivatives extrapolated ``2 f(2N) - f(N)`` from the first case
    (they converge ~1/N in the chordwise count), and the coarse ones returned too."""
    derivs, extra = _convert(cases[-1])
    if not richardson:
        return derivs, extra, None
    derivs_n, extra_n = _convert(cases[0])
    for table, coarse in ((derivs, derivs_n), (extra, extra_n)):
        for k in table:
            if "_delta_" in k:
                table[k] = 2.0 * table[k] - coarse[k]
    return derivs, extra, derivs_n


def _check_trim(forces: dict, has_elevator: bool, cl_target: float) -> None:
    """:class:`AvlRunError` unless AVL trimmed Cm = 0 (when it has an elevator) and the CL."""
    if has_elevator and abs(forces["Cm"]) > 1e-4:
        raise AvlRunError(f"AVL could not trim Cm = 0 (Cm = {forces['Cm']:.4f})")
    if abs(forces["CL"] - cl_target) > 1e-4 * max(1.0, cl_target):
        raise AvlRunError(f"AVL could not trim CL = {cl_target:.4f} (CL = {forces['CL']:.4f})")


def run_avl(
    aircraft: Aircraft,
    *,
    airspeed: float,
    density: float,
    mass: MassProperties,
    section_data: Mapping[str, SectionData] | None = None,
    nchord: int = DEFAULT_NCHORD,
    nspan_density: float = DEFAULT_SPAN_DENSITY,
    spacing: str = "uniform",
    richardson: bool = False,
    cdp: float = 0.0,
    workdir: str | Path | None = None,
    airfoil_dir: str | Path | None = None,
    timeout: float = 120.0,
    **export_kw,
) -> AvlResult:
    """Trim an aircraft in AVL and return trim and derivatives in our conventions.

    Parameters
    ----------
    aircraft : Aircraft
    airspeed : float
        [m/s].
    density : float
        [kg/m^3].
    mass : MassProperties
        Its CG is the reference point and its weight sets the CL to trim to.
    section_data : mapping of str to SectionData, optional
        Sets each section's ``CLAF`` to ``cl_alpha / 2 pi``; pass the ``--inviscid`` data for a
        like-for-like comparison.
    nchord : int
        Chordwise vortices.
    nspan_density : float
        Spanwise strips per metre of the wing [1/m].
    spacing : {"uniform", "cosine"}
        Spanwise spacing.
    richardson : bool
        Also solve at ``2 nchord`` and extrapolate the control derivatives.
    cdp : float
        AVL's profile drag ``CDp``.
    workdir : str or Path, optional
        Keep the export (``aircraft.avl``, airfoils, run files) there; by default a temporary
        directory is used and removed.
    airfoil_dir : str or Path, optional
        Where the assembly's own airfoil files live.
    timeout : float
        [s].
    **export_kw
        Other :func:`~aero.avl_export.avl_model` keywords.

    Returns
    -------
    AvlResult
        Trim, derivatives (stability axes, per rad; ``aero.result.DERIVATIVE_KEYS``), neutral
        point [m, body x], static margin (fraction of c), timings, log.

    Raises
    ------
    AvlRunError
        OptVL missing, an AVL error, a timeout, or a trim AVL could not reach.
    AvlExportError
        The lattice exceeds AVL's array limits.
    """
    require_optvl()
    t0 = time.perf_counter()
    kw = dict(section_data=section_data, mass=mass, nspan_density=nspan_density, spacing=spacing)
    kw.update(cdp=cdp, airfoil_dir=airfoil_dir, **export_kw)
    model = avl_model(aircraft, nchord=nchord, **kw)
    model.check_limits()
    model_2n = None
    if richardson:
        model_2n = avl_model(aircraft, nchord=2 * nchord, **kw)
        model_2n.check_limits()
    ref = aircraft.reference
    q = 0.5 * density * airspeed**2
    cl_target = mass.mass * G0 / (q * ref.S)
    cases, log, wd, _ = run_model(
        model,
        airspeed=airspeed,
        density=density,
        CL=cl_target,
        models_2n=model_2n,
        workdir=workdir,
        timeout=timeout,
    )
    c = cases[-1]  # the finest lattice solved: trim and non-control derivatives come from it
    derivs, extra, derivs_n = _derivatives(cases, richardson)
    forces, stab = c["forces"], c["stab"]
    defl = {k: float(v) for k, v in c["deflections"].items()}
    _check_trim(forces, "elevator" in defl, cl_target)
    trim = Trim(
        alpha_deg=float(c["alpha_deg"]),
        CL=float(forces["CL"]),
        CD=float(forces["CD"]),
        controls_deg=defl,
        elevator_deg=float(defl.get("elevator", 0.0)),
    )
    return AvlResult(
        trim=trim,
        derivatives={k: derivs[k] for k in DERIVATIVE_KEYS},
        extra_derivatives=extra,
        neutral_point_x=-float(stab["neutral point"]),  # AVL X aft -> body x forward
        static_margin=float(stab["static margin"]),
        reference=ref,
        airspeed=float(airspeed),
        density=float(density),
        CL_target=float(cl_target),
        controls=tuple(c["controls"]),
        surfaces=tuple(c["surfaces"]),
        mesh=c["mesh"],
        nchord=int(nchord),
        richardson=bool(richardson),
        nspan_density=float(nspan_density),
        seconds=time.perf_counter() - t0,
        solve_seconds=float(sum(x["seconds"] for x in cases)),
        avl_path=None if workdir is None else Path(wd) / "aircraft.avl",
        log=log,
        derivatives_n=None if derivs_n is None else {k: derivs_n[k] for k in DERIVATIVE_KEYS},
        raw={"cases": cases, "sizes": model.sizes()},
    )


__all__ = ["AvlResult", "AvlRunError", "INSTALL_HINT", "optvl_available", "run_avl"]
