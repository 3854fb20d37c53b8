"""The compiled store of the design search (synth.memo over synth.memo_kernels): its answers are
the scenario's own evaluations (synth.scenario, the Python reference), whatever the order and
the batches of the questions, and its eigenvalues are numpy's bitwise."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_synth_support import synthetic_linear

from synth import law
from synth import memo_kernels as mk
from synth import scenario as S
from synth.design import DesignSpec, synthesize
from synth.memo import Memo
from synth.plants import reduced_plant

TS = 0.004
MAX_DEFL = {"aileron": 20.0, "elevator": 20.0, "rudder": 25.0}


def test_eigenvalues_are_numpys_bitwise():
    rng = np.random.default_rng(7)
    complex_seen = 0
    for _ in range(200):
        n = int(rng.integers(2, 23))
        A = rng.standard_normal((n, n)) * 0.4
        wr, wi = np.empty(n), np.empty(n)
        assert mk.eigvals_parts(A, wr, wi) == 0
        ref = np.linalg.eigvals(A)
        assert np.array_equal(wr + 1j * wi, ref.astype(complex))
        complex_seen += bool(np.any(wi))
    assert complex_seen > 100  # the case numba's own eigvals refuses


def test_tables_keep_every_key_through_growth():
    rng = np.random.default_rng(3)
    keys = rng.standard_normal((3000, 4))
    keys[:, 0] = rng.integers(0, 40, 3000)
    k, u = np.zeros((8, 4)), np.zeros(8, bool)
    for i, key in enumerate(keys):  # insert, doubling at half full
        if 2 * (i + 1) > u.size:
            k, u, where = mk.rehash(k, u, 2 * u.size)
            assert np.count_nonzero(where >= 0) == i
        kb = np.ascontiguousarray(key)
        s = mk._find(k, u, kb, kb.view(np.uint64))
        assert s < 0  # new
        u[-1 - s], k[-1 - s] = True, key
    for key in keys:
        kb = np.ascontiguousarray(key)
        s = mk._find(k, u, kb, kb.view(np.uint64))
        assert s >= 0 and np.array_equal(k[s], key)
    assert np.count_nonzero(u) == len(keys)


def _scenario(axis: str):
    lin = synthetic_linear()
    if axis != "yaw":
        F = 1.0 / reduced_plant(lin, axis).ff_gain
        return S.single_loop(lin, axis, F, math.radians(60), math.radians(20), TS)
    roll = synthesize(lin, MAX_DEFL).axes["roll"]
    F = 1.0 / reduced_plant(lin, "yaw").ff_gain
    roll_gains = (roll.ff_rad, roll.kp_rad, roll.ki_rad)
    return S.turn_entry(lin, roll_gains, F, math.radians(20), roll.command, math.radians(25), TS)


@pytest.mark.parametrize("axis", ["roll", "pitch", "yaw"])
def test_answers_are_the_scenarios_in_any_order(axis):
    """Margins, manoeuvre and stability of a grid on the nominal model and two corners (one
    with a transport delay: a larger closed loop) equal Scenario.evaluate_many's, asked all at
    once or in shuffled small batches."""
    scn = _scenario(axis)
    spec = DesignSpec.from_dict(None)
    corners = spec.uncertainty.corners()
    variants = [spec.nominal, corners[0], corners[-1]]
    assert len({scn.plant(v).delay for v in variants}) == 2
    F = float(scn.ff[scn.loop])
    kp = np.geomspace(0.2, 8.0, 5) * F
    ki = np.geomspace(0.5, 40.0, 4) * F
    KP, KI = (a.ravel() for a in np.meshgrid(kp, ki, indexing="ij"))
    betas = np.array([1.0, 0.6, 0.3])
    ref = scn.evaluate_many(variants, KP, KI, betas)
    ib, ic = (a.ravel() for a in np.divmod(np.arange(betas.size * KP.size), KP.size))

    def check(memo, v, e, sel):
        (q,) = memo.quantities([(v, ib[sel], ic[sel])], KP, KI, betas)
        mg = memo.margins(v, KP, KI, betas, ib[sel], ic[sel])
        st = memo.stable(v, KP, KI, betas, ib[sel], ic[sel])

        def at(x):  # the reference at the pairs (margins (nc,) unless yaw)
            return x[ib[sel], ic[sel]] if np.ndim(x) == 2 else x[ic[sel]]

        assert np.array_equal(mg["pm_deg"], at(e.pm_deg))
        assert np.array_equal(mg["gm_db"], at(e.gm_db))
        assert np.array_equal(st, at(e.stable))
        assert np.array_equal(q["iae"], at(e.iae), equal_nan=True)
        assert np.array_equal(q["rise"], at(e.rise_time), equal_nan=True)
        ok = at(e.stable) & np.isfinite(q["peak"])  # elsewhere the reference fails it (inf)
        assert np.array_equal(q["overshoot"][ok], at(e.overshoot)[ok], equal_nan=True)

    everything = np.arange(ib.size)
    memo = Memo(scn)
    for v, e in zip(variants, ref, strict=True):
        check(memo, v, e, everything)
    n_all = memo.simulated
    rng = np.random.default_rng(11)
    memo = Memo(scn)
    for _ in range(2):  # shuffled batches, every pair asked twice
        for v, e in zip(variants, ref, strict=True):
            for sel in np.array_split(rng.permutation(ib.size), 7):
                check(memo, v, e, sel)
    assert memo.simulated == n_all  # each closed loop simulated once, however asked
    assert n_all == len(variants) * KP.size * (betas.size if scn.ff_in_loop else 1)


def test_store_grows_without_losing_answers():
    """A memo whose tables and pools start small answers the search as a fresh one does."""
    scn = _scenario("roll")
    spec = DesignSpec.from_dict(None)
    corners = spec.uncertainty.corners()
    F = float(scn.ff[scn.loop])
    KP, KI = np.meshgrid(law.KP_GRID * F, law.KI_GRID * F, indexing="ij")
    kp, ki = KP.ravel(), KI.ravel()
    targets = law.Targets().tightened()
    a = law._search(Memo(scn), spec.nominal, corners[:4], kp, ki, law.BETA_GRID, targets)
    small = Memo(scn)
    small._number(spec.nominal)
    st = small._st  # 8 slots and 1-row pools: the search's first question must grow them
    st[0], st[1] = np.zeros((8, 4)), np.zeros(8, bool)
    st[2], st[3] = np.zeros((8, 4)), np.zeros((8, 4), np.int64)
    st[4], st[5], st[6] = np.zeros((8, 4)), np.zeros(8, bool), np.zeros((8, 4))
    st[7], st[8] = st[7][:1], st[8][:1]
    b = law._search(small, spec.nominal, corners[:4], kp, ki, law.BETA_GRID, targets)
    assert a is not None and a == b
    assert small._st[1].size > 8 and small._st[8].shape[0] > 1


def test_stable_order_is_numpys_stable_argsort():
    rng = np.random.default_rng(2)
    for n in (0, 1, 2, 3, 7, 16, 17, 100, 631):
        x = rng.integers(0, max(n // 3, 1), n).astype(float)  # many ties
        assert np.array_equal(mk._stable_order(x), np.argsort(x, kind="stable"))
        y = rng.standard_normal(n)
        assert np.array_equal(mk._stable_order(y), np.argsort(y, kind="stable"))
