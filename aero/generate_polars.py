"""Generate the stored viscous polars ``<name>.polar.json`` with NeuralFoil (dev-time only).

Usage::

    python -m aero.generate_polars                 # every shipped airfoil
    python -m aero.generate_polars psu94097 myfoil --base-dir path/to/assembly/dir

For each airfoil and each Reynolds number of :data:`RE_GRID`, NeuralFoil (model
``xlarge``, n_crit 9, free transition) is swept over :data:`ALPHA_SWEEP_DEG` and reduced to the
linearised :class:`~aero.result.SectionData` coefficients (see :func:`reduce_sweep`).  The file is
written beside the ``.dat`` file and records the tool, its version, the model, the date and the
SHA-256 of the coordinate file (the runtime ignores a polar whose coordinates changed).  The
runtime (:func:`aero.airfoil.viscous`) only reads these files; NeuralFoil is never imported
outside this script.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import re
import sys
from pathlib import Path

import numpy as np

from aero.airfoil import file_sha256, polar_path, thin_airfoil
from geometry.airfoils import AIRFOIL_DIR, airfoil_path, camber_thickness, load_coordinates

#: Chord Reynolds numbers of the stored rows (the strips fly at ~1.5e5-2.6e5).
RE_GRID: tuple[float, ...] = (3e4, 5e4, 1e5, 1.5e5, 2e5, 3e5, 5e5, 1e6)
#: Angle-of-attack sweep [deg].
ALPHA_SWEEP_DEG = np.round(np.arange(-15.0, 20.0001, 0.25), 2)
MODEL_SIZE = "xlarge"  # NeuralFoil's most accurate network (~XFOIL within its scatter)
N_CRIT = 9.0  # e^N transition criterion of a clean wind tunnel / calm air
#: Linear-fit window [deg]: cambered airfoils cover cruise lift; symmetric ones (tails) sit
#: around zero, where a symmetric window keeps cl0 = 0.
FIT_WINDOW_CAMBERED_DEG = (-4.0, 6.0)
FIT_WINDOW_SYMMETRIC_DEG = (-5.0, 5.0)
SYMMETRIC_CAMBER = 0.005  # max camber / c below which an airfoil counts as symmetric
STALL_LOOKAHEAD = 4  # sweep steps (1 deg) a local cl extremum must hold to count as stall
#: The drag polar is fitted over the contiguous range around the drag minimum where
#: cd <= DRAG_RANGE_FACTOR * cd_min (attached, low-drag flow: no laminar-separation or stall
#: drag rise), inside the stall angles.
DRAG_RANGE_FACTOR = 2.0
FORMAT = "stripsynth-polar-1"


def _neuralfoil():
    try:
        import neuralfoil
    except ImportError:  # pragma: no cover - depends on the dev environment
        sys.exit(
            "aero.generate_polars needs NeuralFoil (a dev-time dependency): "
            "pip install 'neuralfoil==0.3.3'  (or: pip install -e '.[dev]')"
        )
    return neuralfoil


def _first_extremum(cl: np.ndarray, start: int, step: int) -> int:
    """Index of the first local cl maximum (step=+1) or minimum (step=-1) walking from start.

    An extremum must not be exceeded within the next :data:`STALL_LOOKAHEAD` points, so small
    wiggles of a laminar-bubble lift curve do not count.  Falls back to the sweep's end.
    """
    v = cl if step > 0 else -cl  # a minimum walking down is a maximum of -cl
    i = start
    while 0 <= i + step < len(v):
        stop = i + step * (STALL_LOOKAHEAD + 1)
        ahead = v[i + step : stop : step] if step > 0 else v[max(stop + 1, 0) : i][::-1]
        if np.all(ahead <= v[i]):
            return i
        i += step
    return i


def reduce_sweep(
    alpha_deg: np.ndarray, cl: np.ndarray, cd: np.ndarray, cm: np.ndarray, symmetric: bool
) -> dict[str, float]:
    """Linearised coefficients from one Reynolds number's sweep.

    * ``cl0``, ``cl_alpha`` [/rad]: least-squares line through cl over the fit window
      (:data:`FIT_WINDOW_CAMBERED_DEG` or :data:`FIT_WINDOW_SYMMETRIC_DEG`); ``cm0``: mean of
      cm_c/4 there (its slope is stored as ``cm_alpha`` for information).
    * ``cl_max`` / ``alpha_max_deg``: first local maximum of cl above the window (stall);
      ``alpha_min_deg``: first local minimum below it (negative stall).
    * ``cd0, cd1, cd2``: least-squares ``cd = cd0 + cd1 cl + cd2 cl^2`` over the attached range:
      the contiguous alphas around the drag minimum with ``cd <= 2 cd_min``
      (:data:`DRAG_RANGE_FACTOR`), inside the stall angles.  ``cd0`` is therefore the fitted
      drag at ``cl = 0``, not the minimum drag (``cd_min`` is stored too).
    """
    a = np.asarray(alpha_deg, dtype=float)
    lo, hi = FIT_WINDOW_SYMMETRIC_DEG if symmetric else FIT_WINDOW_CAMBERED_DEG
    win = (a >= lo - 1e-9) & (a <= hi + 1e-9)
    slope, intercept = np.polyfit(np.radians(a[win]), cl[win], 1)
    cm_slope, cm_int = np.polyfit(np.radians(a[win]), cm[win], 1)
    i_hi = _first_extremum(cl, int(np.flatnonzero(win)[-1]), +1)
    i_lo = _first_extremum(cl, int(np.flatnonzero(win)[0]), -1)
    i_cd = i_lo + int(np.argmin(cd[i_lo : i_hi + 1]))
    limit = DRAG_RANGE_FACTOR * cd[i_cd]
    j_lo, j_hi = i_cd, i_cd
    while j_lo > i_lo and cd[j_lo - 1] <= limit:
        j_lo -= 1
    while j_hi < i_hi and cd[j_hi + 1] <= limit:
        j_hi += 1
    d_lo, d_hi = a[j_lo], a[j_hi]
    dw = (a >= d_lo - 1e-9) & (a <= d_hi + 1e-9)
    cd2, cd1, cd0 = np.polyfit(cl[dw], cd[dw], 2)
    cl_fit = intercept + slope * np.radians(a[win])
    cd_fit = cd0 + cd1 * cl[dw] + cd2 * cl[dw] ** 2
    return {
        "cl0": float(intercept),
        "cl_alpha": float(slope),
        "cm0": float(np.mean(cm[win])),
        "cm_alpha": float(cm_slope),
        "cd0": float(cd0),
        "cd1": float(cd1),
        "cd2": float(cd2),
        "alpha_min_deg": float(a[i_lo]),
        "alpha_max_deg": float(a[i_hi]),
        "cl_max": float(cl[i_hi]),
        "cl_min": float(cl[i_lo]),
        "alpha_zero_lift_deg": float(math.degrees(-intercept / slope)),
        "cl_fit_rms": float(np.sqrt(np.mean((cl[win] - cl_fit) ** 2))),
        "drag_fit_alpha_deg": [float(d_lo), float(d_hi)],
        "cd_fit_rms": float(np.sqrt(np.mean((cd[dw] - cd_fit) ** 2))),
        "cd_min": float(cd[i_cd]),
        "cl_cd_min": float(cl[i_cd]),
    }


def generate(name: str, base_dir: str | Path | None = None) -> dict:
    """The polar document of airfoil ``name`` (not yet written)."""
    nf = _neuralfoil()
    dat = airfoil_path(name, base_dir)
    coords = load_coordinates(name, base_dir)
    _, camber, thick = camber_thickness(name, base_dir, n=401)
    symmetric = float(np.max(np.abs(camber))) < SYMMETRIC_CAMBER
    tool = f"neuralfoil {nf.__version__}"
    rows = []
    for re_ in RE_GRID:
        out = nf.get_aero_from_coordinates(
            coords, ALPHA_SWEEP_DEG, re_, n_crit=N_CRIT, model_size=MODEL_SIZE
        )
        cl, cd, cm = (np.asarray(out[k], dtype=float) for k in ("CL", "CD", "CM"))
        conf = np.asarray(out["analysis_confidence"], dtype=float)
        row = {"reynolds": re_, **reduce_sweep(ALPHA_SWEEP_DEG, cl, cd, cm, symmetric)}
        lo, hi = FIT_WINDOW_SYMMETRIC_DEG if symmetric else FIT_WINDOW_CAMBERED_DEG
        win = (ALPHA_SWEEP_DEG >= lo) & (ALPHA_SWEEP_DEG <= hi)
        row["confidence_min_fit"] = float(conf[win].min())
        row["sweep"] = {
            "cl": [round(float(v), 4) for v in cl],
            "cd": [round(float(v), 5) for v in cd],
            "cm": [round(float(v), 4) for v in cm],
            "confidence": [round(float(v), 2) for v in conf],
        }
        rows.append(row)
    thin = thin_airfoil(name, base_dir)
    return {
        "format": FORMAT,
        "airfoil": name,
        "coordinates_file": dat.name,
        "coordinates_sha256": file_sha256(dat),
        "source": f"{tool} {MODEL_SIZE}",
        "generator": {
            "script": "aero.generate_polars",
            "tool": tool,
            "model_size": MODEL_SIZE,
            "n_crit": N_CRIT,
            "transition": "free (xtr_upper = xtr_lower = 1)",
        },
        "date": _dt.date.today().isoformat(),
        "symmetric": symmetric,
        "thickness": round(float(thick.max()), 5),
        "fit": {
            "linear_window_deg": list(
                FIT_WINDOW_SYMMETRIC_DEG if symmetric else FIT_WINDOW_CAMBERED_DEG
            ),
            "stall": "first local cl extremum outside the window (holding for 1 deg)",
            "drag": "cd = cd0 + cd1 cl + cd2 cl^2, least squares over drag_fit_alpha_deg "
            f"(contiguous range around cd_min with cd <= {DRAG_RANGE_FACTOR:g} cd_min)",
        },
        "thin_airfoil": {
            "cl0": thin.cl0,
            "cm0": thin.cm0,
            "alpha_zero_lift_deg": math.degrees(thin.alpha_zero_lift),
        },
        "units": "cl_alpha and cm_alpha per rad; angles deg; coefficients about c/4",
        "alpha_deg": [float(v) for v in ALPHA_SWEEP_DEG],
        "rows": rows,
    }


def _round(obj, digits: int = 6):
    """Round floats to ``digits`` significant figures (stable, diff-friendly files).

    Round-off residue (|x| < 1e-10, e.g. cl0 of a symmetric airfoil) is written as 0.
    """
    if isinstance(obj, float):
        return 0.0 if abs(obj) < 1e-10 else float(f"{obj:.{digits}g}")
    if isinstance(obj, dict):
        return {k: _round(v, digits) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_round(v, digits) for v in obj]
    return obj


def dumps(doc: dict) -> str:
    """JSON text with two-space indents and each list of numbers on one line."""
    text = json.dumps(_round(doc), indent=2)
    # Collapse number lists (json.dumps puts one element per line).
    return (
        re.sub(
            r"\[\s*([-0-9.eE+,\s]+?)\s*\]",
            lambda m: "[" + ", ".join(s.strip() for s in m.group(1).split(",")) + "]",
            text,
        )
        + "\n"
    )


def write(name: str, base_dir: str | Path | None = None) -> Path:
    """Generate and write ``<name>.polar.json`` beside the coordinate file; returns its path."""
    doc = generate(name, base_dir)
    out = polar_path(airfoil_path(name, base_dir))
    out.write_text(dumps(doc), encoding="utf-8")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m aero.generate_polars", description=__doc__)
    ap.add_argument("names", nargs="*", help="airfoil names (default: every shipped .dat)")
    ap.add_argument("--base-dir", default=None, help="directory searched before the shipped one")
    args = ap.parse_args(argv)
    names = args.names or sorted(p.stem for p in AIRFOIL_DIR.glob("*.dat"))
    for name in names:
        path = write(name, args.base_dir)
        doc = json.loads(path.read_text(encoding="utf-8"))
        r = min(doc["rows"], key=lambda r: abs(math.log(r["reynolds"] / 2e5)))
        print(
            f"{path}: {doc['source']}; Re={r['reynolds']:.0e}: cl0={r['cl0']:.4f} "
            f"cl_alpha={r['cl_alpha']:.3f}/rad cm0={r['cm0']:.4f} cd0={r['cd0']:.5f} "
            f"cl_max={r['cl_max']:.3f} at {r['alpha_max_deg']:.2f} deg"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
