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

The store itself and the search's inner loop are compiled (:mod:`synth.memo_kernels`: hash
tables in arrays); this class numbers the variants, hands the compiled code each variant's
plant and broken-loop responses, and grows the arrays before a question could fill them.
"""

from __future__ import annotations

import dataclasses
import itertools
import threading

import numpy as np

from synth import memo_kernels as _mk
from synth.kernels import error_responses
from synth.loops import frequency_grid
from synth.scenario import (
    DESIGN_STRIDE,
    DESIGN_WINDOW_S,
    QUANTITIES,
    SLOW_DOUBLING_S,
    Evaluation,
    Scenario,
    unstable_as_failed,
)
from synth.uncertainty import Variant

__all__ = ["MARGIN_KEYS", "Memo", "split_across"]

#: The margins kept per closed loop (:class:`synth.scenario.Evaluation`'s first fields).
MARGIN_KEYS = ("gm_db", "pm_deg", "gr_db", "w_gc")

#: Starting sizes: table slots (a power of two, kept at most half full), pool rows, variants.
#: A search reserves room for every pair it might simulate, so a design soon needs about this.
_SLOTS, _ROWS, _VARIANTS = 8192, 4096, 40

#: Stores of finished memos, per thread and layout, for the next memo to reuse: fresh arrays of
#: this size cost more in page faults than the search saves (each design makes three memos).
_spare = threading.local()


class Memo:
    """Memoised evaluations of one scenario's candidates (module docstring).

    ``simulated`` counts the closed-loop simulations run (variant x closed loop), the
    benchmark's measure of the search's work; ``eigen_checked`` the closed loops whose
    eigenvalues were found.
    """

    def __init__(self, scn: Scenario):
        self.scn = scn
        self.F = float(scn.ff[scn.loop])
        self.turn = scn.ff_in_loop
        self._variants: dict[Variant, int] = {}  # variant -> its number in the keys
        self._numbered: list[Variant] = []
        #: samples of one design response (:meth:`Scenario.simulate`'s window and stride)
        self.n = scn.samples(DESIGN_WINDOW_S, DESIGN_STRIDE)
        self._cx: list | None = None  # the scenario's arrays (memo_kernels), at the first variant
        self._st: list | None = None  # the store's arrays

    @property
    def simulated(self) -> int:
        return int(self._st[9][0]) if self._st else 0

    @property
    def eigen_checked(self) -> int:
        return int(self._st[9][1]) if self._st else 0

    # -- the arrays ---------------------------------------------------------------------------

    def _number(self, v: Variant) -> int:
        """The variant's number in the keys (its plant and responses handed over when new)."""
        vi = self._variants.get(v)
        if vi is None:
            self.register([v])
            vi = self._variants[v]
        return vi

    def register(self, variants) -> None:
        """Number the variants not numbered yet and hand their plants and broken-loop responses
        to the compiled store in one go (the design's nominal model and corners)."""
        new = [v for v in dict.fromkeys(variants) if v not in self._variants]
        if not new:
            return
        scn = self.scn
        omega = frequency_grid(scn.sample_time)
        plants = [scn.plant(v) for v in new]
        structs = [p.open_structure for p in plants]
        N = max(s[0].shape[0] for s in structs)
        if self._cx is None:
            self._start(plants[0], structs[0][2], omega, N)
        first = len(self._numbered)
        V0, N0 = self._cx[0].shape[:2]
        if first + len(new) > V0 or N > N0:
            V = V0
            while V < first + len(new):
                V *= 2
            self._grow_variants(V, max(N, N0))
        R, Y = (np.array(a) for a in zip(*(scn.broken(v, omega) for v in new), strict=True))
        D, E = error_responses(omega, R, Y, scn.sample_time)
        cx = self._cx
        for i, (v, p, (A0, B0, _)) in enumerate(zip(new, plants, structs, strict=True)):
            vi = self._variants[v] = first + i
            self._numbered.append(v)
            n = A0.shape[0]
            cx[0][vi, :n, :n], cx[1][vi, :n] = A0, B0
            cx[2][vi] = (n, 1 + p.delay)
            cx[3][vi], cx[4][vi], cx[5][vi] = R[i], D[i], E[i]

    def _start(self, p, Cy, omega, N: int) -> None:
        scn = self.scn
        j, m, W = scn.loop, p.n_inputs, omega.size
        Ts, stride = scn.sample_time, DESIGN_STRIDE
        rows = [p.rate_index[j], p.surface_index(j)] + ([3] if self.turn else [])
        shift = max(1, int(round(scn.pulse / (Ts * stride)))) if self.turn else 0
        fpar = [self.F, Ts, scn.slow_crossing, scn.command, scn.roll_command, scn.turn_gain]
        fpar += [2.0 ** (Ts / SLOW_DOUBLING_S), 0.0]
        self._cx = [
            np.zeros((_VARIANTS, N, N)),
            np.zeros((_VARIANTS, N, 2 * m)),
            np.zeros((_VARIANTS, 2), np.int64),
            np.zeros((_VARIANTS, W), complex),
            np.zeros((_VARIANTS, W), complex),
            np.zeros((_VARIANTS, W), complex),
            np.ascontiguousarray(omega),
            _mk.log_grid(np.ascontiguousarray(omega)),
            np.array([scn.ff, scn.kp, scn.ki], float),
            np.ascontiguousarray(scn._Rx(p)),
            np.ascontiguousarray(Cy),
            np.array(rows, np.int64),
            np.arange(self.n) * Ts * stride,  # as Scenario._t
            np.array(fpar, float),
            np.array([j, p.n_states, m, self.n, stride, shift, int(self.turn), 0], np.int64),
        ]
        shape = (1, 3) if self.turn else (2, 2)  # (columns, rows) of one raw response
        self._layout = (self.n, shape, N)
        spare = getattr(_spare, "stores", {}).pop(self._layout, None)
        if spare is not None:
            spare[1][:], spare[5][:], spare[9][:] = False, False, 0
            self._st = spare
            return
        self._st = [
            np.empty((_SLOTS, 4)),
            np.zeros(_SLOTS, bool),
            np.empty((_SLOTS, 4)),
            np.empty((_SLOTS, 4), np.int64),
            np.empty((_SLOTS, 4)),
            np.zeros(_SLOTS, bool),
            np.empty((_SLOTS, 4)),
            np.empty((_ROWS, self.n, *shape)),
            np.empty((_ROWS, N, N)),
            np.zeros(6, np.int64),
        ]

    def __del__(self) -> None:
        # hand the store to the thread's next memo of this layout (its answers are copies)
        try:
            st, layout = self._st, getattr(self, "_layout", None)
            if st is not None and layout is not None and layout[2] == st[8].shape[1]:
                stores = getattr(_spare, "stores", None)
                if stores is None:
                    stores = _spare.stores = {}
                stores[layout] = st
        except Exception:  # noqa: BLE001 - at interpreter exit the module may be half gone
            pass

    def _grow_variants(self, V: int, N: int) -> None:
        cx, st = self._cx, self._st
        V0, N0 = cx[0].shape[:2]
        A0s, B0s = np.zeros((V, N, N)), np.zeros((V, N, cx[1].shape[2]))
        A0s[:V0, :N0, :N0], B0s[:V0, :N0] = cx[0], cx[1]
        cx[0], cx[1] = A0s, B0s
        for i in (2, 3, 4, 5):
            cx[i] = np.concatenate([cx[i], np.zeros((V - V0, *cx[i].shape[1:]), cx[i].dtype)])
        if N > N0:
            loops = np.empty((st[8].shape[0], N, N))
            used = int(st[9][3])
            loops[:used, :N0, :N0] = st[8][:used]
            st[8] = loops

    def _reserve(self, k: int) -> None:
        """Room for ``k`` more loops, quantities, responses and matrices."""
        st = self._st
        cnt = st[9]
        for keys, used, per_slot, c in ((0, 1, (2, 3), 4), (4, 5, (6,), 5)):
            cap = st[used].size
            if 2 * (int(cnt[c]) + k) > cap:
                new = 1 << int(2 * (int(cnt[c]) + k) - 1).bit_length()
                st[keys], st[used], where = _mk.rehash(st[keys], st[used], new)
                for i in per_slot:
                    a = np.zeros((new, *st[i].shape[1:]), st[i].dtype)
                    keep = where >= 0
                    a[where[keep]] = st[i][keep]
                    st[i] = a
        for pool, c in ((7, 2), (8, 3)):
            rows = st[pool].shape[0]
            if int(cnt[c]) + k > rows:
                a = np.empty((max(2 * rows, int(cnt[c]) + k), *st[pool].shape[1:]))
                a[: int(cnt[c])] = st[pool][: int(cnt[c])]
                st[pool] = a

    def _columns(self, requests, kp, ki, betas):
        """The key columns of the requests' pairs ``(variant, ib, ic)``: ``(vi, kp, ki, b,
        beta)`` (``b`` = beta for yaw, else 0), arrays over every pair, and the pair counts."""
        kp, ki = np.asarray(kp, float), np.asarray(ki, float)
        betas = np.asarray(betas, float)
        numbers = [self._number(v) for v, _, _ in requests]
        sizes = [len(ic) for _, _, ic in requests]
        ib = np.concatenate([np.asarray(r[1], np.int64) for r in requests])
        ic = np.concatenate([np.asarray(r[2], np.int64) for r in requests])
        vi = np.repeat(np.array(numbers, float), sizes)
        beta = betas[ib]
        b = beta if self.turn else np.zeros(ib.size)
        self._reserve(ib.size)
        return (vi, kp[ic], ki[ic], np.ascontiguousarray(b), beta), sizes

    # -- the questions ------------------------------------------------------------------------

    def margins(self, v: Variant, kp, ki, betas, ib, ic) -> dict[str, np.ndarray]:
        """Loop margins (:meth:`Scenario.loop_margins`) of the pairs, arrays over the pairs."""
        return self.margins_many([(v, ib, ic)], kp, ki, betas)[0]

    def margins_many(self, requests, kp, ki, betas) -> list[dict[str, np.ndarray]]:
        """:meth:`margins` of pairs ``(variant, ib, ic)`` of several requests."""
        (vi, a, c, b, _), sizes = self._columns(requests, kp, ki, betas)
        return _split(self._margins(vi, a, c, b), sizes)

    def _margins(self, vi, a, c, b) -> dict[str, np.ndarray]:
        mg = _mk.margin_rows(tuple(self._st), tuple(self._cx), vi, a, c, b)
        return {n: mg[:, i] for i, n in enumerate(MARGIN_KEYS)}

    def quantities(
        self, requests: list[tuple[Variant, np.ndarray, np.ndarray]], kp, ki, betas
    ) -> list[dict[str, np.ndarray]]:
        """Step (roll, pitch) or turn-entry (yaw) quantities of pairs ``(variant, ib, ic)``
        (:meth:`Scenario.step_quantities`; stability not applied), every missing response
        simulated (without the disturbance, which the search does not use)."""
        if not requests:
            return []
        (vi, a, c, _, beta), sizes = self._columns(requests, kp, ki, betas)
        return _split(self._quantities(vi, a, c, beta), sizes)

    def _quantities(self, vi, a, c, beta) -> dict[str, np.ndarray]:
        q = _mk.quantity_rows(tuple(self._st), tuple(self._cx), vi, a, c, beta)
        return {n: q[:, i] for i, n in enumerate(QUANTITIES)}

    def stable(self, v: Variant, kp, ki, betas, ib, ic) -> np.ndarray:
        """Closed-loop stability (:func:`synth.scenario.rate_loop_stable`) of the pairs, bool
        over the pairs (from the simulated loops' matrices where the pair was simulated)."""
        return self.stable_many([(v, ib, ic)], kp, ki, betas)[0]

    def stable_many(self, requests, kp, ki, betas) -> list[np.ndarray]:
        """:meth:`stable` of pairs ``(variant, ib, ic)`` of several requests."""
        (vi, a, c, b, _), sizes = self._columns(requests, kp, ki, betas)
        return _split(_mk.stable_rows(tuple(self._st), tuple(self._cx), vi, a, c, b), sizes)

    def evaluations_many(self, requests, kp, ki, betas, stability: bool = True):
        """The pairs ``(variant, ib, ic)`` of each request as one :class:`synth.scenario.
        Evaluation` of shape (1, K), as the robust checks read them (margins, stability, the
        manoeuvre; the disturbance is not evaluated here: NaN).  ``stability=False``: every
        pair taken as stable (no eigenvalues; a lower bound of the shortfall,
        :func:`synth.law._least_bad`)."""
        if not requests:
            return []
        cols, sizes = self._columns(requests, kp, ki, betas)
        return _split(self._evaluation(cols, stability), sizes)

    def _evaluation(self, cols, stability: bool = True) -> Evaluation:
        """:meth:`evaluations_many` of key columns ``cols`` as one (1, K) evaluation."""
        vi, a, c, b, beta = cols
        q = self._quantities(vi, a, c, beta)
        mg = self._margins(vi, a, c, b)
        if stability:
            st = _mk.stable_rows(tuple(self._st), tuple(self._cx), vi, a, c, b)
        else:
            st = np.ones(vi.size, bool)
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
        self.register(variants)
        vi = np.array([self._variants[v] for v in variants], float)
        a, c, be = (np.full(vi.size, float(x)) for x in (kp, ki, beta))
        self._reserve(vi.size)
        return self._evaluation((vi, a, c, be if self.turn else np.zeros(vi.size), be))

    def search(self, nominal: Variant, active, kp, ki, betas, tg, chunk: int, stable_chunk: int):
        """:func:`synth.law._search` run in the store (:func:`synth.memo_kernels.search`):
        ``(beta index, candidate index)`` or None; ``tg`` the targets' array."""
        kp, ki = np.ascontiguousarray(kp, float), np.ascontiguousarray(ki, float)
        betas = np.ascontiguousarray(betas, float)
        vn = self._number(nominal)
        act = np.array([self._number(v) for v in active], np.int64)
        self._reserve(kp.size * betas.size * (1 + act.size))
        ib, ic = _mk.search(
            tuple(self._st), tuple(self._cx), vn, act, kp, ki, betas, tg, chunk, stable_chunk
        )
        return None if ib < 0 else (int(ib), int(ic))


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
