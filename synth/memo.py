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

from collections import defaultdict

import numpy as np

from synth.scenario import DESIGN_STRIDE, DESIGN_WINDOW_S, Scenario
from synth.uncertainty import Variant

__all__ = ["Memo"]

_MARGIN_KEYS = ("gm_db", "pm_deg", "gr_db", "w_gc")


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
        self._responses: dict[tuple, np.ndarray] = {}
        self._stable: dict[tuple, bool] = {}
        self.simulated = 0
        #: per variant, how many pairs have failed a robust target there (the search checks
        #: the corner most likely to fail first)
        self.failures: dict[Variant, int] = defaultdict(int)
        #: samples of one design response (:meth:`Scenario.simulate`'s window and stride)
        self.n = int(round(DESIGN_WINDOW_S / (scn.sample_time * DESIGN_STRIDE))) + 1

    def _keys(self, v: Variant, kp, ki, betas, ib, ic) -> list[tuple]:
        if self.turn:
            return [(v, kp[c], ki[c], betas[b]) for b, c in zip(ib, ic, strict=True)]
        return [(v, kp[c], ki[c]) for c in ic]

    def _ff(self, key: tuple) -> float | None:
        """The closed loop's own feed-forward [rad per rad/s] (yaw), else None."""
        return key[3] * self.F if self.turn else None

    @staticmethod
    def _missing(keys: list[tuple], store: dict) -> dict[float | None, list[tuple]]:
        """The keys not yet in ``store``, without repeats, grouped by variant and feed-forward
        (one batched call per group)."""
        groups: dict[tuple, list[tuple]] = defaultdict(list)
        seen = set()
        for k in keys:
            if k not in store and k not in seen:
                seen.add(k)
                groups[(k[0], k[3] if len(k) > 3 else None)].append(k)
        return groups

    def margins(self, v: Variant, kp, ki, betas, ib, ic) -> dict[str, np.ndarray]:
        """Loop margins (:meth:`Scenario.loop_margins`) of the pairs, arrays over the pairs."""
        keys = self._keys(v, kp, ki, betas, ib, ic)
        for (var, _), ks in self._missing(keys, self._margins).items():
            a = np.array([k[1] for k in ks])
            b = np.array([k[2] for k in ks])
            mg = self.scn.loop_margins(var, a, b, self._ff(ks[0]))
            for i, k in enumerate(ks):
                self._margins[k] = tuple(float(mg[n][i]) for n in _MARGIN_KEYS)
        vals = np.array([self._margins[k] for k in keys]).reshape(len(keys), 4)
        return {n: vals[:, i] for i, n in enumerate(_MARGIN_KEYS)}

    def quantities(
        self, requests: list[tuple[Variant, np.ndarray, np.ndarray]], kp, ki, betas
    ) -> list[dict[str, np.ndarray]]:
        """Step (roll, pitch) or turn-entry (yaw) quantities of pairs ``(variant, ib, ic)``
        (:meth:`Scenario.step_quantities`; stability not applied), every missing response of
        every request simulated in one stack."""
        keys = [self._keys(v, kp, ki, betas, ib, ic) for v, ib, ic in requests]
        groups = self._missing([k for ks in keys for k in ks], self._responses)
        reqs = [
            (var, np.array([k[1] for k in ks]), np.array([k[2] for k in ks]), self._ff(ks[0]))
            for (var, _), ks in groups.items()
        ]
        for ks, y in zip(groups.values(), self.scn.simulate(reqs), strict=True):
            self.simulated += len(ks)
            for i, k in enumerate(ks):
                self._responses[k] = y[i]
        out = []
        for (_, ib, _), ks in zip(requests, keys, strict=True):
            y = np.array([self._responses[k] for k in ks]).reshape(len(ks), self.n, *self._shape)
            if self.turn:
                out.append(self.scn.turn_quantities(y))
            else:
                out.append(self.scn.step_quantities(y, np.asarray(betas, float)[ib]))
        return out

    @property
    def _shape(self) -> tuple[int, int]:
        """(columns, rows) of one raw response (:meth:`Scenario._build`)."""
        return (2, 3) if self.turn else (3, 2)

    def stable(self, v: Variant, kp, ki, betas, ib, ic) -> np.ndarray:
        """Closed-loop stability (:meth:`Scenario.stable`) of the pairs, bool over the pairs."""
        keys = self._keys(v, kp, ki, betas, ib, ic)
        for (var, _), ks in self._missing(keys, self._stable).items():
            a = np.array([k[1] for k in ks])
            b = np.array([k[2] for k in ks])
            st = self.scn.stable(var, a, b, self._ff(ks[0]))
            for i, k in enumerate(ks):
                self._stable[k] = bool(st[i])
        return np.array([self._stable[k] for k in keys], bool)
