"""Strip-count convergence of the coupled model on the three reference aircraft.

Every panel's strip count scales with ``density`` (tails ``KIND_SCALE`` = 3x the wing's), so the
error of a derivative falls as ~1/N: successive differences at 48, 96, 192 strips/m halve (ratio
0.3..0.8) on the twin-boom layouts too, now that the fin standing on its tailplane no longer
drifts (coincident trailing legs share one core, another surface's bound leg has a chord-scale
core; docs/aero.md).  The default density is within 2 % of the 1/N extrapolation
``2 f(192) - f(96)`` for every key derivative (measured, viscous data: max 1.6 %, 5seg_twin
Cm_alpha and 3seg_twin Cl_delta_a).
"""

from __future__ import annotations

from functools import cache

import pytest

from aero.analysis import analyze
from geometry.assembly import load_assembly
from geometry.strips import DEFAULT_DENSITY, KIND_SCALE

KEY = (
    "CL_alpha",
    "Cm_alpha",
    "Cn_beta",
    "Cl_p",
    "Cm_q",
    "Cn_r",
    "Cl_delta_a",
    "Cm_delta_e",
    "Cn_delta_r",
)
REFERENCE = ("3seg_twin", "5seg_twin", "5seg_vtail")


@cache
def _derivatives(name: str, density: float) -> dict:
    asm = load_assembly(f"assets/aircraft/{name}.toml")
    return analyze(asm, density=density).derivatives


@pytest.mark.parametrize("name", REFERENCE)
def test_coupled_converges_as_one_over_n(name):
    f = {d: _derivatives(name, d) for d in (48.0, 96.0, 192.0)}
    for k in KEY:
        d1, d2 = f[48.0][k] - f[96.0][k], f[96.0][k] - f[192.0][k]
        assert 0.3 < d2 / d1 < 0.8, (k, d1, d2)


@pytest.mark.parametrize("name", REFERENCE)
def test_default_density_within_two_percent(name):
    """The default (96 strips/m, tails 288/m) vs the 1/N extrapolation from 96 and 192/m."""
    f96, f192 = _derivatives(name, 96.0), _derivatives(name, 192.0)
    default = _derivatives(name, DEFAULT_DENSITY)
    for k in KEY:
        ext = 2 * f192[k] - f96[k]
        assert abs(default[k] / ext - 1) < 0.02, (k, default[k], ext)


def test_default_density_is_the_studied_one():
    assert DEFAULT_DENSITY == pytest.approx(96.0)
    assert KIND_SCALE == {"horizontal": 3.0, "vertical": 3.0, "vtail": 3.0}
