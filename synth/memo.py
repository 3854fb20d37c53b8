"""What the design search has evaluated: each closed loop's margins, responses and stability on
each variant, computed once and only when asked for.

The robust law (:mod:`synth.law`) filters candidates cheapest test first (the loop margins,
then the simulated manoeuvre, then the closed-loop eigenvalues) and revisits candidates across
its rounds (the refinement lattices share their centre; a new active corner leaves the nominal
model's numbers as they were), so every quantity is memoised per variant and closed loop.

A closed loop is identified by its gains: ``(kp, ki)`` for roll and pitch, whose feed-forward
stays outside the loop (one simulation serves every feed-forward fraction ``beta``), and
``(kp, ki, beta)`` for yaw, whose feed-forward enters the loop through the turn coordination
(:attr:`synth.scenario.Scenario.ff_in_loop`).  Queries take candidate pairs as flat index
arrays ``(ib, ic)`` into ``betas`` and ``(kp, ki)``; results are arrays over the pairs.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections import defaultdict

import numpy as np

from synth.scenario import (
    DESIGN_STRIDE,
    DESIGN_WINDOW_S,
    QUANTITIES,
    Evaluation,
    Scenario,
    stable_loops,
    unstable_as_failed,
)
from synth.uncertainty import Variant

__all__ = ["MARGIN_KEYS", "Memo", "split_across"]

#: The margins kept per closed loop (:class:`synth.scenario.Evaluation`'s first fields).
MARGIN_KEYS = ("gm_db", "pm_deg", "gr_db", "w_gc")


class Memo:
    """Memoised evaluations of one scenario's candidates (module docstring).

    ``simulated`` counts the closed-loop simulations run (variant x closed loop), the
    benchmark's measure of the search's work.
    """

    def __init__(self, scn: Scenario):
        self.scn = scn
        self.F = float(scn.ff[scn.loop])
        self.turn = scn.ff_in_loop
        self._margins: dict[tuple, tuple[float, ...]] = {}
        self._responses: dict[tuple, np.ndarray] = {}  # roll, pitch: per closed loop
        self._quantity: dict[tuple, list[float]] = {}  # per closed loop and beta
        self._loops: dict[tuple, np.ndarray] = {}  # closed-loop matrices of the simulated
        self._stable: dict[tuple, bool] = {}
        self._variants: dict[Variant, int] = {}  # variant -> its number in the keys
        self._numbered: list[Variant] = []
        self.simulated = 0
        #: samples of one design response (:meth:`Scenario.simulate`'s window and stride)
        self.n = scn.samples(DESIGN_WINDOW_S, DESIGN_STRIDE)

    def _number(self, v: Variant) -> int:
        """The variant's number in the keys (numbers hash faster than variants)."""
        vi = self._variants.get(v)
        if vi is None:
            vi = self._variants[v] = len(self._numbered)
            self._numbered.append(v)
        return vi

    def _keys_many(self, requests, kp, ki, betas) -> list[list[tuple]]:
        """The keys of each request's pairs ``(variant, ib, ic)``, one per pair: (variant
        number, kp, ki[, beta]) (the gains listed once)."""
        kp, ki, betas = kp.tolist(), ki.tolist(), np.asarray(betas, float).tolist()
        out = []
        for v, ib, ic in requests:
            vi = self._number(v)
            if self.turn:
                pairs = zip(ib.tolist(), ic.tolist(), strict=True)
                out.append([(vi, kp[c], ki[c], betas[b]) for b, c in pairs])
            else:
                out.append([(vi, kp[c], ki[c]) for c in ic.tolist()])
        return out

    def _missing(self, keys: list[tuple], store: dict):
        """The keys not yet in ``store``, without repeats, grouped by variant: ``[(variant,
        keys, kp, ki, ff_loop), ...]`` with the gains as arrays (ff_loop None for roll and
        pitch, else one per key)."""
        groups: dict[int, dict[tuple, None]] = defaultdict(dict)
        for k in keys:
            if k not in store:
                groups[k[0]][k] = None
        if not groups:
            return []
        # the gains of every missing key in one array, then a slice per variant
        g = np.array([k for ks in groups.values() for k in ks])
        kp, ki = g[:, 1].copy(), g[:, 2].copy()
        ff = g[:, 3] * self.F if self.turn else None
        out, a = [], 0
        for vi, ks in groups.items():
            b = a + len(ks)
            f = None if ff is None else ff[a:b]
            out.append((self._numbered[vi], list(ks), kp[a:b], ki[a:b], f))
            a = b
        return out

    def margins(self, v: Variant, kp, ki, betas, ib, ic) -> dict[str, np.ndarray]:
        """Loop margins (:meth:`Scenario.loop_margins`) of the pairs, arrays over the pairs."""
        return self.margins_many([(v, ib, ic)], kp, ki, betas)[0]

    def margins_many(self, requests, kp, ki, betas) -> list[dict[str, np.ndarray]]:
        """:meth:`margins` of pairs ``(variant, ib, ic)`` of several requests, every missing
        one in one compiled call."""
        keys = self._keys_many(requests, kp, ki, betas)
        return _split(self._margins_flat(keys), [len(ks) for ks in keys])

    def _margins_flat(self, keys: list[list[tuple]]) -> dict[str, np.ndarray]:
        """The margins of every key of ``keys`` (per request), arrays over them all."""
        flat = [k for ks in keys for k in ks]
        groups = self._missing(flat, self._margins)
        if groups:
            mg = self.scn.loop_margins_many([(var, a, b, ff) for var, _, a, b, ff in groups])
            vals = np.column_stack([mg[n] for n in MARGIN_KEYS]).tolist()
            self._margins.update(zip([k for g in groups for k in g[1]], vals, strict=True))
        vals = np.array([self._margins[k] for k in flat]).reshape(len(flat), 4)
        return {n: vals[:, i] for i, n in enumerate(MARGIN_KEYS)}

    def quantities(
        self, requests: list[tuple[Variant, np.ndarray, np.ndarray]], kp, ki, betas
    ) -> list[dict[str, np.ndarray]]:
        """Step (roll, pitch) or turn-entry (yaw) quantities of pairs ``(variant, ib, ic)``
        (:meth:`Scenario.step_quantities`; stability not applied), every missing response of
        every request simulated in one stack (without the disturbance, which the search does
        not use)."""
        if not requests:
            return []
        keys = self._keys_many(requests, kp, ki, betas)
        return _split(self._quantities_flat(keys, requests, betas), [len(ks) for ks in keys])

    def _quantities_flat(self, keys, requests, betas) -> dict[str, np.ndarray]:
        """:meth:`quantities` of every key of ``keys`` (per request), arrays over them all.

        The quantities are kept per closed loop and feed-forward fraction (for yaw the key is
        both); a roll or pitch response is kept for the fractions asked later."""
        flat = [k for ks in keys for k in ks]
        if self.turn:
            qkeys = flat
        else:
            bl = np.asarray(betas, float).tolist()
            ib = [b for r in requests for b in np.asarray(r[1]).tolist()]
            qkeys = [(*k, bl[b]) for k, b in zip(flat, ib, strict=True)]
        store = self._quantity
        need = list(dict.fromkeys(qk for qk in qkeys if qk not in store))
        if need:
            rkeys = need if self.turn else [qk[:3] for qk in need]
            groups = self._missing(rkeys, self._responses)
            reqs = [(var, a, b, ff) for var, _, a, b, ff in groups]
            ys, loops = self.scn.simulate_loops(reqs, disturbance=False)
            fresh: dict[tuple, np.ndarray] = {}
            for (_, ks, *_), y, A in zip(groups, ys, loops, strict=True):
                self.simulated += len(ks)
                fresh.update(zip(ks, y, strict=True))
                self._loops.update(zip(ks, A, strict=True))
            if not self.turn:  # a yaw key's quantities are all its response is needed for
                self._responses.update(fresh)
            got = self._responses if not fresh else {**self._responses, **fresh}
            y = np.array([got[k] for k in rkeys]).reshape(len(rkeys), self.n, *self._shape)
            if self.turn:
                q = self.scn.turn_quantities(y)
            else:
                q = self.scn.step_quantities(y, np.array([qk[3] for qk in need]))
            vals = np.column_stack([q[n] for n in QUANTITIES]).tolist()
            store.update(zip(need, vals, strict=True))
        vals = np.array([store[qk] for qk in qkeys], float).reshape(len(qkeys), 4)
        return {n: vals[:, i] for i, n in enumerate(QUANTITIES)}

    @property
    def _shape(self) -> tuple[int, int]:
        """(columns, rows) of one raw response (:meth:`Scenario._build`, no disturbance)."""
        return (1, 3) if self.turn else (2, 2)

    def stable(self, v: Variant, kp, ki, betas, ib, ic) -> np.ndarray:
        """Closed-loop stability (:meth:`Scenario.stable`) of the pairs, bool over the pairs
        (from the simulated loops' matrices where the pair was simulated)."""
        return self.stable_many([(v, ib, ic)], kp, ki, betas)[0]

    def stable_many(self, requests, kp, ki, betas) -> list[np.ndarray]:
        """:meth:`stable` of pairs ``(variant, ib, ic)`` of several requests, the simulated
        ones' eigenvalues in one call per state size."""
        keys = self._keys_many(requests, kp, ki, betas)
        return _split(self._stable_flat(keys), [len(ks) for ks in keys])

    def _stable_flat(self, keys: list[list[tuple]]) -> np.ndarray:
        """:meth:`stable` of every key of ``keys`` (per request), bool over them all."""
        flat = [k for ks in keys for k in ks]
        new = [k for k in dict.fromkeys(flat) if k not in self._stable]
        self._stable_from_loops([k for k in new if k in self._loops])
        for var, ks, a, b, ff in self._missing(new, self._stable):
            st = self.scn.stable(var, a, b, ff)
            self._stable.update(zip(ks, st.tolist(), strict=True))
        return np.array([self._stable[k] for k in flat], bool)

    def evaluations_many(self, requests, kp, ki, betas, stability: bool = True):
        """The pairs ``(variant, ib, ic)`` of each request as one :class:`synth.scenario.
        Evaluation` of shape (1, K), as the robust checks read them (margins, stability, the
        manoeuvre; the disturbance is not evaluated here: NaN), every request's responses
        simulated in one stack and their eigenvalues found in one call per state size.
        ``stability=False``: every pair taken as stable (no eigenvalues; a lower bound of the
        shortfall, :func:`synth.law._least_bad`)."""
        if not requests:
            return []
        keys = self._keys_many(requests, kp, ki, betas)
        return _split(
            self._evaluation_flat(keys, requests, betas, stability), [len(ks) for ks in keys]
        )

    def _evaluation_flat(self, keys, requests, betas, stability: bool = True) -> Evaluation:
        """:meth:`evaluations_many` of every key of ``keys`` as one (1, K) evaluation."""
        q = self._quantities_flat(keys, requests, betas)
        mg = self._margins_flat(keys)
        if stability:
            st = self._stable_flat(keys)
        else:
            st = np.ones(q["iae"].size, bool)
        os_, peak = unstable_as_failed(st, q)
        nan = np.full((1, st.size), np.nan)
        margins = [mg[n][None] for n in MARGIN_KEYS]
        rows = (st[None], os_[None], peak[None], q["rise"][None], q["iae"][None])
        return Evaluation(*margins, *rows, nan, nan)

    def evaluations(self, variants: list[Variant], kp: float, ki: float, beta: float):
        """One design on each of ``variants``: one (1, 1) evaluation each
        (:meth:`evaluation_across`, split)."""
        return split_across(self.evaluation_across(variants, kp, ki, beta))

    def evaluation_across(self, variants: list[Variant], kp: float, ki: float, beta: float):
        """One design on each of ``variants`` as one (1, len(variants)) evaluation, the variants
        side by side (:func:`split_across` gives :meth:`evaluations`' list of them)."""
        i0 = np.zeros(1, int)
        reqs = [(v, i0, i0) for v in variants]
        g = (np.array([kp]), np.array([ki]), np.array([beta]))
        return self._evaluation_flat(self._keys_many(reqs, *g), reqs, g[2])

    def _stable_from_loops(self, keys: list[tuple]) -> None:
        """Stability of simulated keys from their stored closed-loop matrices, one eigenvalue
        call per state size (the corners' delays give different sizes)."""
        by_size: dict[int, list[tuple]] = defaultdict(list)
        for k in keys:
            by_size[self._loops[k].shape[0]].append(k)
        for ks in by_size.values():
            st = stable_loops(np.array([self._loops[k] for k in ks]), self.scn.sample_time)
            self._stable.update(zip(ks, st.tolist(), strict=True))


_EVALUATION_FIELDS = tuple(f.name for f in dataclasses.fields(Evaluation))


def _split(flat, sizes: list[int]):
    """What was computed over every pair at once (a dict of arrays, an array, or a (1, K)
    evaluation) split back into one per request (``sizes``: the requests' pair counts)."""
    ends = list(itertools.accumulate(sizes))
    bounds = list(zip([0, *ends[:-1]], ends, strict=True))
    if isinstance(flat, Evaluation):
        fields = [getattr(flat, f) for f in _EVALUATION_FIELDS]
        return [Evaluation(*(x[:, a:b] for x in fields)) for a, b in bounds]
    if isinstance(flat, dict):
        return [{n: x[a:b] for n, x in flat.items()} for a, b in bounds]
    return [flat[a:b] for a, b in bounds]


def split_across(e: Evaluation) -> list[Evaluation]:
    """A (1, V) evaluation of one design on V variants (:meth:`Memo.evaluation_across`) as V
    evaluations of shape (1, 1)."""
    return _split(e, [1] * e.stable.shape[-1])
