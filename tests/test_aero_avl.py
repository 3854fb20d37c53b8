"""Coupled model against a live OptVL (AVL) run on the three reference aircraft.

Like for like: inviscid thin-airfoil section data on both sides (AVL's CLAF from our cl_alpha),
AVL at the AVL helper's validation lattice (4 chordwise, Richardson-extrapolated control
derivatives).  Signs must agree and the key derivatives within 10 % (measured: <= 6.2 %,
the largest being Cm_alpha of the twin-boom layouts; table in docs/aero.md).
"""

from __future__ import annotations

import pytest

from aero.analysis import analyze
from aero.result import DERIVATIVE_KEYS
from geometry.assembly import load_assembly

avl_run = pytest.importorskip("aero.avl_run")
if not avl_run.optvl_available():
    pytest.skip("optvl not installed", allow_module_level=True)

KEY = ("CL_alpha", "Cm_alpha", "Cl_p", "Cm_q", "Cn_r", "Cn_beta", "Cl_delta_a", "Cm_delta_e",
       "Cn_delta_r", "CY_beta", "Cl_beta", "CY_delta_r")  # fmt: skip


@pytest.mark.parametrize("name", ["3seg_twin", "5seg_twin", "5seg_vtail"])
def test_coupled_matches_avl(name):
    asm = load_assembly(f"assets/aircraft/{name}.toml")
    ours = analyze(asm, inviscid=True)
    avl = avl_run.run_avl(ours.aircraft, airspeed=ours.airspeed, density=ours.density,
                          mass=ours.mass, section_data=ours.airfoils,
                          **avl_run.VALIDATION_LATTICE)  # fmt: skip
    for k in KEY:
        a, b = ours.derivatives[k], avl.derivatives[k]
        assert a * b > 0, (k, a, b)
        assert abs(a / b - 1) < 0.10, (k, a, b)
    for k in DERIVATIVE_KEYS:  # every sign that is not ~0 in AVL
        b = avl.derivatives[k]
        if abs(b) > 0.01:
            assert ours.derivatives[k] * b > 0, (k, ours.derivatives[k], b)
