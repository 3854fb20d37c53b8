"""Strip-count convergence of the coupled model (error ~ 1/N on a layout without junctions).

5seg_vtail at 48, 96 and 192 strips/m: successive differences shrink by about half (ratio
0.3..0.8; Cm_alpha 0.73), and the default 96 strips/m is within 3.5 % of the 1/N extrapolation
2 f(192) - f(96) for every key derivative (measured: max 2.2 %, Cm_delta_e; 192/m: <= 1.1 %).
Twin-boom layouts with a fin standing on a tailplane converge more slowly (docs/aero.md).
"""

from __future__ import annotations

import pytest

from aero.analysis import analyze
from geometry.assembly import load_assembly
from geometry.strips import DEFAULT_DENSITY

KEY = ("CL_alpha", "Cm_alpha", "Cn_beta", "Cl_p", "Cm_q", "Cn_r", "Cl_delta_a", "Cm_delta_e",
       "Cn_delta_r")  # fmt: skip


def test_coupled_converges_as_one_over_n():
    asm = load_assembly("assets/aircraft/5seg_vtail.toml")
    f = {d: analyze(asm, density=d).derivatives for d in (48.0, 96.0, 192.0)}
    for k in KEY:
        d1, d2 = f[48.0][k] - f[96.0][k], f[96.0][k] - f[192.0][k]
        assert 0.3 < d2 / d1 < 0.8, (k, d1, d2)
        ext = 2 * f[192.0][k] - f[96.0][k]
        assert abs(f[96.0][k] / ext - 1) < 0.035, k
        assert abs(f[192.0][k] / ext - 1) < 0.02, k


def test_default_density_is_the_studied_one():
    assert DEFAULT_DENSITY == pytest.approx(96.0)
