"""The fast (stacked, factored) synthesis paths equal the one-at-a-time reference paths.

The GUI reruns the synthesis on every edit, so the bandwidth search evaluates its candidate wn
as stacks (``_Search.evaluate``, ``_TurnSearch.evaluate``), bisects speculatively, and takes step
responses on uniform grids in factored form (``synth.response.grid_factors``).  Each piece is
checked here against the plain version it replaces, and the whole synthesis against
``synth.design.BATCHED = False`` (candidates one by one, as before the speed-up).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_synth_support import MAX_DEFL, synthetic_linear

from synth import design as D
from synth import gains as G
from synth import lateral as L
from synth import plants as P
from synth import response as R
from synth.result import flatten

RTOL = 1e-9


def assert_same(a, b, rtol: float = RTOL) -> None:
    """Same structure, same strings and flags, numbers equal to ``rtol`` of each array's
    largest magnitude (pole sets compared sorted)."""
    fa, fb = flatten(a), flatten(b)
    assert fa.keys() == fb.keys()
    for k, x in fa.items():
        y = fb[k]
        if not isinstance(x, np.ndarray):
            assert x == y, k
            continue
        assert x.shape == y.shape, k
        if "poles" in k:
            x, y = np.sort_complex(x.ravel()), np.sort_complex(y.ravel())
        fin = np.isfinite(x)
        assert np.array_equal(fin, np.isfinite(y)), k
        assert np.array_equal(x[~fin], y[~fin], equal_nan=True), k
        if fin.any():
            scale = max(float(np.max(np.abs(x[fin]))), 1e-300)
            assert float(np.max(np.abs(x[fin] - y[fin]))) <= rtol * scale, k


DESIGNS = {
    "defaults": None,
    "deflection_limited": {"roll": {"step_deg_s": 250.0}, "pitch": {"step_deg_s": 120.0}},
    "fixed_and_slow": {"actuator_tau": 0.1, "sample_time": 0.01, "pitch": {"wn": 20.0}},
}


@pytest.mark.parametrize("name", DESIGNS)
def test_batched_synthesis_equals_one_at_a_time(monkeypatch, name):
    lin = synthetic_linear()
    fast = D.synthesize(lin, MAX_DEFL, DESIGNS[name])
    monkeypatch.setattr(D, "BATCHED", False)
    slow = D.synthesize(lin, MAX_DEFL, DESIGNS[name])
    assert_same(fast, slow)
    assert {a: x.limited_by for a, x in fast.axes.items()} == {
        a: x.limited_by for a, x in slow.axes.items()
    }


def _searches(lin, spec):
    res = D.synthesize(lin, MAX_DEFL)
    out = {}
    for axis in ("roll", "pitch"):
        plant = P.reduced_plant(lin, axis)
        aug = P.with_actuator_matrices(plant.ss, spec.actuator_tau, spec.sample_time)
        out[axis] = D._Search(
            plant, aug, 0.7, spec.actuator_tau, math.radians(60.0), R.frequency_grid(0.004)
        )
    plant = P.reduced_plant(lin, "yaw")
    turn = D._Turn(lin, res.axes["roll"], spec, res.axes["yaw"].command)
    out["yaw"] = D._TurnSearch(
        plant, turn.drive, turn.roll, 0.7, turn.roll_rate, turn.bank, spec.actuator_tau,
        R.frequency_grid(spec.sample_time),
    )  # fmt: skip
    return out


@pytest.mark.parametrize("axis", ["roll", "pitch", "yaw"])
def test_search_evaluate_equals_per_point(axis):
    spec = D.DesignSpec()
    search = _searches(synthetic_linear(), spec)[axis]
    wns = [float(w) for w in np.geomspace(0.5, spec.wn_cap, 28)]
    for p, q in zip(search.evaluate(wns), [search(w) for w in wns], strict=True):
        assert p.wn == q.wn and p.failure(0.4) == q.failure(0.4)
        assert_same(p, q)
    assert search.feasible_many(wns) == [search.feasible(w) for w in wns]


def test_speculative_bisection_visits_the_same_midpoints(monkeypatch):
    """Whatever the prediction, the walk ends on the one-at-a-time bisection's points."""
    spec = D.DesignSpec()
    search = _searches(synthetic_linear(), spec)["pitch"]
    grid = [float(w) for w in np.geomspace(0.5, spec.wn_cap, 28)]
    pts = search.evaluate(grid)
    limit = 0.3
    ok = lambda p: p.failure(limit) is None  # noqa: E731
    i = next(k for k in range(len(pts) - 1) if ok(pts[k]) and not ok(pts[k + 1]))
    fast = D._bisect(search, pts[i], pts[i + 1], ok, limit)
    for spread in [(0.0,), (0.3, -0.3)]:
        monkeypatch.setattr(D, "SPECULATE_SPREAD", spread)
        assert [p.wn for p in D._bisect(search, pts[i], pts[i + 1], ok, limit)] == [
            p.wn for p in fast
        ]
    monkeypatch.setattr(D, "BATCHED", False)
    slow = D._bisect(search, pts[i], pts[i + 1], ok, limit)
    assert [p.wn for p in fast] == [p.wn for p in slow]


def test_stacked_loops_equal_single_loops():
    lin = synthetic_linear()
    plant = P.reduced_plant(lin, "pitch")
    aug = P.with_actuator_matrices(plant.ss, 0.05, 0.004)
    gs = G.place_many(plant, [20.0, 30.0, 40.0], 0.7)
    assert gs == [G.place(plant, w, 0.7) for w in (20.0, 30.0, 40.0)]
    stack = R.close_loop_batch(aug, gs)
    for k, g in enumerate(gs):
        one = R.close_loop(aug, g)
        for m in "ABCD":
            np.testing.assert_array_equal(getattr(stack, m)[k], getattr(one, m))
    drive = L.lateral_drive(lin, 0.05, 0.004)
    roll = G.place(P.reduced_plant(lin, "roll"), 12.0, 0.7)
    yaws = G.place_many(P.reduced_plant(lin, "yaw"), [4.0, 6.0], 0.7)
    stack = L.close_lateral_batch(drive, roll, yaws)
    broken = L.BrokenYawLoop(drive, roll, R.frequency_grid(0.004))(yaws)
    for k, g in enumerate(yaws):
        one = L.close_lateral(drive, roll, g)
        for m in "ABCD":
            np.testing.assert_allclose(getattr(stack, m)[k], getattr(one, m), rtol=1e-14)
        ref = L.broken_loop(one, drive, 1, R.frequency_grid(0.004))
        np.testing.assert_allclose(broken[k], ref, rtol=1e-10, atol=1e-12 * np.abs(ref).max())


def test_grid_step_and_turn_entry_equal_sample_by_sample():
    lin = synthetic_linear()
    plant = P.reduced_plant(lin, "pitch")
    aug = P.with_actuator_matrices(plant.ss, 0.05, 0.004)
    g = G.place(plant, 25.0, 0.7)
    cl = R.close_loop(aug, g)
    t = np.linspace(0.0, 1.7, 1000)
    ref = R.step_outputs(cl, t)
    np.testing.assert_allclose(R.step_outputs_grid(cl, t), ref, rtol=0, atol=1e-12)
    drive = L.lateral_drive(lin, 0.05, 0.004)
    roll = G.place(P.reduced_plant(lin, "roll"), 12.0, 0.7)
    yaw = G.place(P.reduced_plant(lin, "yaw"), 5.0, 0.7)
    cl = L.close_lateral(drive, roll, yaw)
    t = np.linspace(0.0, 6.0, 1000)
    ref = L.turn_entry_rows(cl, 1.0, 0.5, t)
    fast = L.turn_entry_rows_batch(R.stacked(cl), 1.0, 0.5, t[None])[0]
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def test_margins_and_unwrap_equal_the_loop_versions():
    rng = np.random.default_rng(3)
    omega = R.frequency_grid(0.004)
    loops = np.array(
        [5.0 / (1j * omega * (1 + 1j * omega / p) ** 3) for p in (3.0, 10.0, 40.0, 200.0)]
    )
    loops = loops * np.exp(-1j * omega * 0.004)
    wmin = np.array([0.0, 0.5, 1.0, 2.0])
    for m, loop, w in zip(R.margins_from_responses(omega, loops, wmin), loops, wmin, strict=True):
        assert_same(m, R.margins_from_response(omega, loop, w), rtol=0.0)
    x = np.angle(np.exp(1j * np.cumsum(rng.normal(0.0, 2.5, (6, 700)), axis=1)))
    x[0, 5] = x[0, 4] + np.pi
    np.testing.assert_array_equal(R.unwrap(x), np.unwrap(x, axis=-1))


def test_modal_frequency_response_equals_solves():
    plant = P.reduced_plant(synthetic_linear(), "pitch")
    aug = P.with_actuator_matrices(plant.ss, 0.05, 0.004)
    omega = R.frequency_grid(0.004)
    ref = R.rate_frequency_response_solve(aug, omega)
    np.testing.assert_allclose(R.rate_frequency_response(aug, omega), ref, rtol=1e-10)
