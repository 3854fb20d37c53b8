"""The lazy search (synth.law._search with synth.memo.Memo) picks what checking every candidate
pair would pick: the reference here evaluates the whole grid on the nominal model and every
active corner (Scenario.evaluate_many) and applies the law's targets and pick rule to it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_synth_support import MAX_DEFL, synthetic_linear

from synth import law
from synth import scenario as S
from synth.design import DesignSpec, synthesize
from synth.memo import Memo
from synth.plants import reduced_plant

TS = 0.004


def _scenarios():
    lin = synthetic_linear()
    out = {}
    for axis, deg in (("roll", 60.0), ("pitch", 30.0)):
        F = 1.0 / reduced_plant(lin, axis).ff_gain
        out[axis] = S.single_loop(lin, axis, F, math.radians(deg), math.radians(20), TS)
    roll = synthesize(lin, MAX_DEFL).axes["roll"]
    F = 1.0 / reduced_plant(lin, "yaw").ff_gain
    out["yaw"] = S.turn_entry(
        lin,
        (roll.ff_rad, roll.kp_rad, roll.ki_rad),
        F,
        math.radians(20),
        roll.command,
        math.radians(25),
        TS,
    )
    return out


def _pick(ok: np.ndarray, rise: np.ndarray, ki: np.ndarray) -> tuple[int, int] | None:
    """The law's pick rule over a full mask (the reference of synth.law._search): the smallest
    feasible tracking IAE, within law.RISE_TIE of it the largest ki, the first in grid order."""
    if not ok.any():
        return None
    r = np.where(ok, rise, np.inf)
    best = r.min()
    if not math.isfinite(best):
        return None
    near = ok & (r <= best * (1.0 + law.RISE_TIE))
    score = np.where(near, ki[None, :], -np.inf)
    ib, ic = np.unravel_index(np.argmax(score), score.shape)
    return int(ib), int(ic)


def _exhaustive(scn, nominal, active, kp, ki, betas, targets):
    e, *robust = scn.evaluate_many([nominal, *active], kp, ki, betas)
    ok, _ = law._nominal_ok(e, scn.limit, targets)
    for r in robust:
        ok &= law._robust_ok(r, targets)[0]
    ok &= (kp > 0)[None]
    rise = np.where(np.isfinite(e.iae), e.iae, np.inf)
    return _pick(ok, rise, ki), int(ok.sum())


def _law_grid(scn, axis: str):
    """The law's search grid of one axis: ``(kp, ki, betas)`` (kp, ki flat, scaled by 1/G0)."""
    F = float(scn.ff[scn.loop])
    grids = (
        (law.YAW_KP_GRID, law.YAW_KI_GRID, law.YAW_BETA_GRID)
        if axis == "yaw"
        else (law.KP_GRID, law.KI_GRID, law.BETA_GRID)
    )
    KP, KI = np.meshgrid(grids[0] * F, grids[1] * F, indexing="ij")
    return KP.ravel(), KI.ravel(), grids[2]


@pytest.mark.parametrize(("axis", "tight"), [("roll", True), ("pitch", False), ("yaw", True)])
def test_lazy_search_picks_what_the_exhaustive_check_picks(axis, tight):
    scn = _scenarios()[axis]
    spec = DesignSpec.from_dict(None)
    corners = spec.uncertainty.corners()
    active = law.seed_corners(corners)
    targets = law.Targets().tightened() if tight else law.Targets()
    kp, ki, betas = _law_grid(scn, axis)
    ref, n_ok = _exhaustive(scn, spec.nominal, active, kp, ki, betas, targets)
    memo = Memo(scn)
    got = law._search(memo, spec.nominal, active, kp, ki, betas, targets)
    assert n_ok > 1  # a real choice among several feasible pairs
    assert got == ref
    # and it did less work than the exhaustive check's one simulation per pair and variant
    pairs = len(kp) * (len(betas) if axis == "yaw" else 1) * (1 + len(active))
    assert memo.simulated < pairs


def _exhaustive_least_bad(scn, nominal, active, kp, ki, betas, targets):
    """The least-bad pick by evaluating every pair on the nominal model and every active
    corner: the smallest shortfall, first in grid order."""
    e, *robust = scn.evaluate_many([nominal, *active], kp, ki, betas)
    with np.errstate(invalid="ignore"):
        s = law._shortfall(e, robust, scn.limit, targets)
    s = np.where((kp > 0)[None], s, np.inf)
    ib, ic = np.unravel_index(np.argmin(s), s.shape)
    return (float(kp[ic]), float(ki[ic]), float(betas[ib])), float(s.min())


@pytest.mark.parametrize(
    ("axis", "targets"),
    [
        # out of reach in every way (no overshoot is below -1 %): shortfalls in every term
        ("roll", law.Targets(pm_deg=88.0, gm_db=40.0, overshoot=-1.0, robust_pm_deg=85.0)),
        # margins out of reach on the corners too: the corners' terms decide among pairs
        # whose nominal bound is close, so the bound must not cut them off
        ("pitch", law.Targets(overshoot=-1.0, robust_gm_db=25.0)),
        ("yaw", law.Targets(gm_db=50.0, robust_gm_db=25.0, robust_overshoot=1.0)),
    ],
)
def test_lazy_least_bad_picks_what_the_exhaustive_shortfall_picks(axis, targets):
    scn = _scenarios()[axis]
    spec = DesignSpec.from_dict(None)
    corners = spec.uncertainty.corners()
    active = tuple(law.seed_corners(corners))
    kp, ki, betas = _law_grid(scn, axis)
    ref, s_min = _exhaustive_least_bad(scn, spec.nominal, active, kp, ki, betas, targets)
    assert 0.0 < s_min < 1e9  # a real shortfall, not every pair unstable
    memo = Memo(scn)
    d = law._least_bad(memo, spec.nominal, corners, kp, ki, betas, targets, active)
    assert (d.kp, d.ki, d.beta) == ref
    assert not d.met and d.misses
    # the staged bounds (corner margins, then the manoeuvre, then eigenvalues): eigenvalues
    # only for some of the simulated closed loops
    assert 0 < memo.eigen_checked < memo.simulated
