"""Subprocess entry of :func:`aero.avl_run.run_avl`: one OptVL solve per geometry file.

Run as ``python _avl_worker.py SPEC.json OUT.json`` with the export directory as the working
directory (AVL resolves ``AFILE`` names from there).  It imports nothing of stripsynth, so it
works from any directory; its results go to ``OUT.json`` because AVL's Fortran prints to fd 1.

Why a subprocess: every ``OVLSolver`` loads a private copy of the AVL library whose large static
arrays are never freed (~60 MB at 1,000 vortices, ~0.5 GB at 3,000); a fresh process per run
gives the memory back, and a Fortran ``STOP`` cannot kill the caller.
"""

from __future__ import annotations

import json
import sys
import time


def _solve(geo: str, spec: dict) -> dict:
    from optvl import OVLSolver

    t0 = time.perf_counter()
    ovl = OVLSolver(geo_file=geo)
    names = list(ovl.get_control_names())
    ovl.set_parameter("Mach", 0.0)
    ovl.set_parameter("velocity", float(spec["velocity"]))
    ovl.set_parameter("density", float(spec["density"]))
    # variables are changed only through constraints (set_variable is ignored once a
    # constraint on alpha exists: OptVL pitfall)
    ovl.set_constraint("beta", "beta", 0.0)
    for rate in ("roll rate", "pitch rate", "yaw rate"):
        ovl.set_constraint(rate, rate, 0.0)
    ovl.set_constraint("alpha", "CL", float(spec["CL"]))
    trim = spec.get("trim_control")
    for c in names:
        if c == trim:
            ovl.set_constraint(c, "Cm", 0.0)
        else:
            ovl.set_constraint(c, c, float(spec.get("fixed", {}).get(c, 0.0)))
    ovl.execute_run()
    out = {
        "geo": geo,
        "forces": {k: float(v) for k, v in ovl.get_total_forces().items()},
        "stab": {k: float(v) for k, v in ovl.get_stab_derivs().items()},
        "body": {k: float(v) for k, v in ovl.get_body_axis_derivs().items()},
        "control": {k: float(v) for k, v in ovl.get_control_stab_derivs().items()},
        "deflections": {k: float(v) for k, v in ovl.get_control_deflections().items()},
        "alpha_deg": float(ovl.get_variable("alpha")),
        "controls": names,
        "surfaces": list(ovl.get_surface_names()),
        "mesh": {k: int(v) for k, v in ovl.get_mesh_data().items()},
        "reference": {
            k: (v.tolist() if hasattr(v, "tolist") else float(v))
            for k, v in ovl.get_reference_data().items()
        },
        "seconds": time.perf_counter() - t0,
    }
    return out


def main(argv: list[str]) -> int:
    spec_path, out_path = argv[1], argv[2]
    with open(spec_path, encoding="utf-8") as f:
        spec = json.load(f)
    results = [_solve(geo, spec) for geo in spec["geometry"]]
    sys.stdout.flush()
    with open(out_path, "w", encoding="utf-8") as f:
        json.dump({"cases": results}, f)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
