"""The robust design law: PI + feed-forward gains that meet flying-quality targets on the nominal
model and keep robust targets over every corner of the uncertainty box.

Decision variables per loop: ``kp`` [rad per rad/s], ``ki`` [rad per rad] and the feed-forward
fraction ``beta`` (``FF = beta / G0``, ``G0`` the plant's steady-state rate per rad).  PX4's law
``u = FF r + P e + I int e`` has no set-point weight, so the proportional term kicks on every
step: ``FF + P`` is the effective feed-forward at the step.  ``beta < 1`` is how the law keeps
that kick, and the static-gain uncertainty (the strong-control / weak-damping corner has
``1.25 / 0.75 = 1.67`` times the nominal static gain) from overshooting; the integrator takes
the rest of the command.  ``beta = 1`` (FF = inverse static gain, PX4-autotune semantics) is
chosen whenever the targets allow it.

Targets (:class:`Targets`; the issue's numbers):

* nominal: stable, PM >= 60 deg, GM >= 10 dB, overshoot <= 10 %, ``kp > 0``, peak deflection
  of the reference manoeuvre <= ``max_deflection``;
* every corner: stable, PM >= 35 deg, GM >= 5 dB, overshoot <= 30 %.

Among the designs that meet every target the law takes the **fastest nominal response**: the
smallest integrated absolute tracking error of the reference manoeuvre (IAE, normalised by the
command: seconds; smooth in the gains, unlike the 10-90 % rise time, which jumps where a
response plateaus near 90 %), and among those within :data:`RISE_TIE` of it the **largest
integral gain** (the low-frequency disturbance rejection; Astrom and Hagglund's MIGO
criterion).

Search: a log grid over ``(kp, ki)`` (scaled by ``1/G0``) times a grid of ``beta``, on the
nominal model and an *active set* of corners, lazily and cheapest test first (:func:`_search`;
every evaluation kept in a :class:`synth.memo.Memo` for the later rounds); the best design is
then checked on every corner, and a corner it fails joins the active set (a few rounds at
most).  A local refinement around the winner follows: three shrinking lattices (x1.33, x1.15,
x1.07 in P and I, a quarter, an eighth, a sixteenth of the beta step).
When nothing meets every target, the design that misses them least is returned with
``met = False`` (the export gate refuses it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from synth.memo import MARGIN_KEYS, Memo, split_across
from synth.scenario import Evaluation, Scenario
from synth.uncertainty import Variant

#: Relative tolerance on the tracking IAE within which the larger integral gain wins.
RISE_TIE = 0.05
KP_GRID = np.geomspace(0.1, 10.0, 9)  # x 1/G0 [rad per rad/s]
KI_GRID = np.geomspace(0.3, 100.0, 11)  # x 1/G0 [rad per rad], i.e. 1/s
BETA_GRID = np.array([1.0, 0.85, 0.7, 0.55, 0.4, 0.3, 0.2])
#: Yaw (the turn entry): a damper, P-dominant; each beta is its own closed loop (the
#: coordination feeds the set-point back), so fewer of them.
YAW_KP_GRID = np.geomspace(0.5, 20.0, 14)
YAW_KI_GRID = np.geomspace(0.1, 30.0, 9)
YAW_BETA_GRID = np.array([1.0, 0.7, 0.5, 0.35, 0.2])
MAX_ROUNDS = 8


@dataclass(frozen=True)
class Targets:
    """Nominal and robust targets of one axis (overshoot in % of the command)."""

    pm_deg: float = 60.0
    gm_db: float = 10.0
    overshoot: float = 10.0
    robust_pm_deg: float = 35.0
    robust_gm_db: float = 5.0
    robust_overshoot: float = 30.0
    max_crossover: float = math.inf  # rad/s, nominal gain crossover ([design] <axis>.wn)

    def tightened(self) -> Targets:
        """What the search asks (:data:`HEADROOM`): the check then passes on a model a few %
        different (gains designed from AVL's derivatives, the design's coarser time grid)."""
        h = HEADROOM
        return replace(
            self,
            pm_deg=self.pm_deg + h["pm_deg"],
            gm_db=self.gm_db + h["gm_db"],
            overshoot=self.overshoot - h["overshoot"],
            robust_pm_deg=self.robust_pm_deg + h["pm_deg"],
            robust_gm_db=self.robust_gm_db + h["gm_db"],
            robust_overshoot=self.robust_overshoot - h["robust_overshoot"],
        )


#: Headroom of the search over the checked targets (deg, dB, % points).
HEADROOM = {"pm_deg": 2.0, "gm_db": 0.5, "overshoot": 1.0, "robust_overshoot": 3.0}


@dataclass(frozen=True)
class Design:
    """The law's choice for one loop."""

    kp: float
    ki: float
    beta: float
    ff: float  # = beta * ff_full [rad per rad/s]
    met: bool  # every nominal and robust target met
    limited_by: str  # the target that stopped a faster design
    misses: tuple[str, ...] = ()  # targets missed (met = False)
    evaluated: int = 0  # closed-loop simulations the search ran (variant x loop; benchmark)
    active: tuple[Variant, ...] = field(default_factory=tuple)
    # the design evaluated on every corner (the order of ``corners``): the checks reuse it
    corner_evaluations: tuple[Evaluation, ...] = field(default_factory=tuple, repr=False)


def _b(x: np.ndarray, like: np.ndarray) -> np.ndarray:
    """``x`` ((nc,) or (nb, nc)) broadcast to the (nb, nc) shape of ``like``."""
    return np.broadcast_to(x if np.ndim(x) == 2 else np.asarray(x)[None], like.shape)


def _target_masks(
    e: Evaluation, pm_deg: float, gm_db: float, overshoot: float, prefix: str = ""
) -> dict[str, np.ndarray]:
    """Per target (named ``prefix`` + phase_margin, gain_margin, stability, overshoot) its
    (nb, nc) mask on one evaluation."""
    o = e.overshoot
    return {
        f"{prefix}phase_margin": _b(e.pm_deg >= pm_deg, o),
        f"{prefix}gain_margin": _b((e.gm_db >= gm_db) & (e.gr_db <= -gm_db), o),
        f"{prefix}stability": _b(e.stable, o),
        f"{prefix}overshoot": o <= overshoot,
    }


def _nominal_ok(e: Evaluation, limit: float, t: Targets) -> tuple[np.ndarray, dict]:
    """(nb, nc) mask of the nominal targets, and per target its own mask (for reasons)."""
    masks = _target_masks(e, t.pm_deg, t.gm_db, t.overshoot)
    masks["deflection"] = e.peak_deflection <= limit * (1.0 + 1e-9)
    masks["crossover"] = _b(~(e.w_gc > t.max_crossover), e.overshoot)
    return np.logical_and.reduce(list(masks.values())), masks


def _robust_ok(e: Evaluation, t: Targets) -> tuple[np.ndarray, dict]:
    """:func:`_nominal_ok` of the robust targets (one corner)."""
    masks = _target_masks(e, t.robust_pm_deg, t.robust_gm_db, t.robust_overshoot, "robust_")
    return np.logical_and.reduce(list(masks.values())), masks


def _shortfall(e_nom: Evaluation, robust: list[Evaluation], limit: float, t: Targets):
    """A scalar per (beta, candidate): how far the worst target is missed (0 = all met)."""

    def over(x, lim):  # relative excess, >= 0
        return np.maximum(0.0, (x - lim) / max(abs(lim), 1e-9))

    def under(x, lim):
        return np.maximum(0.0, (lim - x) / max(abs(lim), 1e-9))

    s = over(e_nom.overshoot, t.overshoot) + over(e_nom.peak_deflection, limit)
    s = s + _b(under(e_nom.pm_deg, t.pm_deg) + under(e_nom.gm_db, t.gm_db), s)
    s = s + _b(np.where(e_nom.stable, 0.0, 10.0), s)
    for e in robust:
        s = s + _robust_excess(e, t)
    return np.where(np.isfinite(s), s, 1e9)


def design(
    scn: Scenario,
    nominal: Variant,
    corners: list[Variant],
    targets: Targets = Targets(),
    betas: np.ndarray = BETA_GRID,
    kp_grid: np.ndarray = KP_GRID,
    ki_grid: np.ndarray = KI_GRID,
) -> Design:
    """The robust law on one scenario (module docstring); grids scaled by the inverse
    steady-state gain ``ff``.  The search asks ``targets.tightened()`` first; where nothing
    meets those, the checked targets themselves (no headroom), and only then the least-bad."""
    memo = Memo(scn)  # the responses do not depend on the targets: both searches share them
    scn.prepare([nominal, *corners])
    memo.register([nominal, *corners])
    grids = (betas, kp_grid, ki_grid)
    d = _design(memo, nominal, corners, targets.tightened(), *grids, least_bad=False)
    if d is None:
        d = _design(memo, nominal, corners, targets, *grids)
    return replace(d, evaluated=memo.simulated)


def _design(
    memo: Memo, nominal, corners, targets, betas, kp_grid, ki_grid, least_bad: bool = True
) -> Design | None:
    """One search of :func:`design` for ``targets`` as given; when nothing meets them, the
    least-bad design (``least_bad``) or None (the tightened search: the plain one follows)."""
    scn = memo.scn
    F = float(scn.ff[scn.loop])
    KP, KI = np.meshgrid(kp_grid * F, ki_grid * F, indexing="ij")
    kp, ki = KP.ravel(), KI.ravel()
    active: list[Variant] = [v for v in seed_corners(corners) if v in corners]
    for _ in range(MAX_ROUNDS):
        choice = _search(memo, nominal, active, kp, ki, betas, targets)
        if choice is None:
            break
        ib, ic = choice
        cand = (float(kp[ic]), float(ki[ic]), float(betas[ib]))
        step_b = (betas[max(ib - 1, 0)] - betas[min(ib + 1, len(betas) - 1)]) / 4
        for rk, db in ((1.33, step_b), (1.15, step_b / 2), (1.07, step_b / 4)):
            # refine around the winner: a shrinking 3 x 3 x 3 lattice in (kp, ki, beta), so
            # that nearby airframes land on nearby gains rather than on grid points
            f = np.array([1 / rk, 1.0, rk])
            kp2 = np.repeat(cand[0] * f, 3)
            ki2 = np.tile(cand[1] * f, 3)
            b2 = np.unique(np.clip(cand[2] + np.array([-db, 0.0, db]), 0.05, 1.0))[::-1]
            choice2 = _search(memo, nominal, active, kp2, ki2, b2, targets)
            if choice2 is not None:
                jb, jc = choice2
                cand = (float(kp2[jc]), float(ki2[jc]), float(b2[jb]))
        worst, stacked = _failing_corner(memo, corners, cand, targets)
        if worst is None:
            why = _limited_by(memo, nominal, active, cand, targets)
            return Design(
                cand[0],
                cand[1],
                cand[2],
                cand[2] * F,
                True,
                why,
                active=tuple(active),
                corner_evaluations=tuple(split_across(stacked)) if corners else (),
            )
        if worst in active:
            break
        active.append(worst)
    if not least_bad:
        return None
    # nothing meets every target: the design that misses them least, on every corner
    return _least_bad(memo, nominal, corners, kp, ki, betas, targets, tuple(active))


def seed_corners(corners: list[Variant]) -> list[Variant]:
    """The corners that bind most often (measured on the validation aircraft): the largest
    static gain (strong control, weak damping, weak stability) with the slowest and with the
    fastest servo, both with the longest delay, and the weakest control with strong
    stability.  The search starts from them and adds any other corner a design fails."""
    if not corners:
        return []
    lo = {k: min(getattr(c, k) for c in corners) for k in _FIELDS}
    hi = {k: max(getattr(c, k) for c in corners) for k in _FIELDS}
    strong = dict(
        control_power=hi["control_power"],
        damping=lo["damping"],
        static_stability=lo["static_stability"],
        delay=hi["delay"],
    )
    weak = dict(
        control_power=lo["control_power"],
        damping=lo["damping"],
        static_stability=hi["static_stability"],
        delay=lo["delay"],
    )
    return [
        Variant(**strong, servo_tau=hi["servo_tau"]),
        Variant(**strong, servo_tau=lo["servo_tau"]),
        Variant(**weak, servo_tau=lo["servo_tau"]),
    ]


_FIELDS = ("control_power", "damping", "static_stability", "servo_tau", "delay")


#: Candidate pairs checked on the active corners per batch, in order of nominal tracking IAE.
CHUNK = 16
#: Pairs checked for stability (and, for the tie, on the active corners) per batch.
STABLE_CHUNK = 2


def _search(memo: Memo, nominal, active, kp, ki, betas, targets: Targets):
    """The pick ``(beta index, candidate index)`` among the pairs meeting the nominal targets
    and the robust ones on every active corner (the smallest tracking IAE; within
    :data:`RISE_TIE` of it the largest ki, then the first in grid order), or None.

    Lazily, cheapest test first: nominal margins, then the nominal manoeuvre.  Then, in order
    of tracking IAE, the survivors are checked on the active corners (margins, then manoeuvre;
    :data:`CHUNK` pairs at a time) and those left for stability (nominal and active corners'
    eigenvalues, :data:`STABLE_CHUNK` at a time), until the first that meets every target:
    the smallest IAE.  The pick is the largest integral gain within :data:`RISE_TIE` of it
    (the first in grid order on equal gains), so the pairs of that window are then taken in
    that order and only until the first that meets every target: a pair later in that order
    can no longer be the pick.  The pick equals that of checking every pair
    (``tests/test_synth_search.py``).  The walk runs compiled, in the memo's store
    (:func:`synth.memo_kernels.search`)."""
    t = targets
    tg = np.array(
        [
            t.pm_deg,
            t.gm_db,
            t.overshoot,
            t.robust_pm_deg,
            t.robust_gm_db,
            t.robust_overshoot,
            t.max_crossover,
            memo.scn.limit * (1.0 + 1e-9),
            1.0 + RISE_TIE,
        ]
    )
    return memo.search(nominal, active, kp, ki, betas, tg, CHUNK, STABLE_CHUNK)


def _failing_corner(memo: Memo, corners, cand, targets: Targets):
    """``(corner, evaluation)``: the corner where ``cand`` misses a robust target by most
    (the first such; None: it meets them all), and ``cand`` evaluated on every corner (one
    (1, V) evaluation, the corners side by side; None without corners)."""
    if not corners:
        return None, None
    # the corners side by side as one (1, V) evaluation: the rules applied once
    stacked = memo.evaluation_across(corners, *cand)
    ok, _ = _robust_ok(stacked, targets)
    if ok.all():
        return None, stacked
    excess = _robust_excess(stacked, targets)[0]
    worst, worst_s = None, 0.0
    for i in np.flatnonzero(~ok[0]):
        if worst is None or excess[i] > worst_s:
            worst, worst_s = corners[i], float(excess[i])
    return worst, stacked


def _robust_excess(e: Evaluation, t: Targets) -> np.ndarray:
    """(nb, nc): how far the robust targets are missed on one corner (0 = met, inf where a
    quantity is)."""
    over = np.maximum(0.0, (e.overshoot - t.robust_overshoot) / t.robust_overshoot)
    under = np.maximum(0.0, (t.robust_pm_deg - e.pm_deg) / t.robust_pm_deg) + np.maximum(
        0.0, (t.robust_gm_db - e.gm_db) / t.robust_gm_db
    )
    return over + _b(under, over) + _b(np.where(e.stable, 0.0, 10.0), over)


def _limited_by(memo: Memo, nominal, active, cand, targets: Targets) -> str:
    """Which target a faster design would miss: the first target that the chosen design with
    a third more integral gain misses (nominal model, then the active corners)."""
    kp, ki, beta = cand
    evals = memo.evaluations([nominal, *active], kp, ki * 1.33, beta)
    _, masks = _nominal_ok(evals[0], memo.scn.limit, targets)
    masks = dict(masks)
    for ev in evals[1:]:
        for k, m in _robust_ok(ev, targets)[1].items():
            masks[k] = masks.get(k, True) & m
    for name, m in masks.items():
        if not m[0, 0]:
            return name
    return "tracking"  # more integral gain meets every target but does not track better


@dataclass(frozen=True)
class _Part:
    idx: np.ndarray  # pair numbers
    bound: float  # the smallest lower bound of their shortfalls


def _by_bound(idx: np.ndarray, bound: np.ndarray, size: int = CHUNK):
    """The pairs ``idx`` in order of ``bound``, :data:`CHUNK` at a time (with each chunk's
    smallest bound)."""
    order = np.argsort(bound, kind="stable")
    for i in range(0, order.size, size):
        o = order[i : i + size]
        yield _Part(idx[o], float(bound[o[0]]))


def _margin_bound(memo: Memo, e0: Evaluation, ib, ic, sel, active, kp, ki, betas, limit, t):
    """A lower bound of :func:`_shortfall` of pairs ``sel`` (into ``ib, ic``) from the nominal
    model without its stability term (``e0``: every pair's) and the active corners' margins
    alone: the corners taken as stable and without overshoot (the terms that can only add)."""
    mgs = memo.margins_many([(v, ib[sel], ic[sel]) for v in active], kp, ki, betas)
    zero = np.zeros((1, sel.size))
    ok = np.ones((1, sel.size), bool)
    robust = [Evaluation(*(mg[n][None] for n in MARGIN_KEYS), ok, *[zero] * 6) for mg in mgs]
    nom = Evaluation(*(getattr(e0, f.name)[:, sel] for f in fields(Evaluation)))
    with np.errstate(invalid="ignore"):
        return np.minimum(_shortfall(nom, robust, limit, t)[0], 1e9)


def _least_bad(memo: Memo, nominal, corners, kp, ki, betas, targets, active) -> Design:
    """No design meets every target: the grid point with the smallest shortfall
    (:func:`_shortfall`) over the nominal model and the active corners (ties to the first in
    grid order), then its misses over every corner.

    Lazily: the nominal margins and manoeuvre of every pair give a lower bound of its shortfall
    (the nominal terms without the stability term; the corners only add to it), and pairs are
    taken in order of that bound until the next bound is above the best shortfall found.  A
    batch is first evaluated on the active corners without eigenvalues (a tighter lower bound:
    stability only adds), and only its pairs whose tighter bound can still reach the best are
    completed (their eigenvalues), in that bound's order: the pick of a complete evaluation of
    every pair."""
    scn = memo.scn
    nb, nc = len(betas), len(kp)
    ib, ic = np.divmod(np.arange(nb * nc), nc)
    keep = kp[ic] > 0
    ib, ic = ib[keep], ic[keep]
    (e0,) = memo.evaluations_many([(nominal, ib, ic)], kp, ki, betas, stability=False)
    with np.errstate(invalid="ignore"):
        bound = _shortfall(e0, [], scn.limit, targets)[0]
    bound = np.minimum(bound, 1e9)  # what _shortfall makes of a non-finite shortfall
    order = np.argsort(bound, kind="stable")
    best, pick = (math.inf, math.inf), -1  # (shortfall, grid position) of the pick
    start, size = 0, CHUNK
    while start < order.size:
        sel = order[start : start + size]
        if bound[sel[0]] > best[0]:
            break
        start, size = start + sel.size, 2 * size  # doubling: few batches where bounds tie
        # tighter bounds, cheapest first: the active corners' margins (no simulation), then
        # their manoeuvre (no eigenvalues); each pair completed only while its bound can
        # still reach the best
        mb = _margin_bound(memo, e0, ib, ic, sel, active, kp, ki, betas, scn.limit, targets)
        for part in _by_bound(sel, mb):
            if part.bound > best[0]:
                break
            reqs = [(v, ib[part.idx], ic[part.idx]) for v in [nominal, *active]]
            e, *robust = memo.evaluations_many(reqs, kp, ki, betas, stability=False)
            with np.errstate(invalid="ignore"):
                tight = np.minimum(_shortfall(e, robust, scn.limit, targets)[0], 1e9)
            for sub in _by_bound(part.idx, tight):
                if sub.bound > best[0]:
                    break
                reqs = [(v, ib[sub.idx], ic[sub.idx]) for v in [nominal, *active]]
                e, *robust = memo.evaluations_many(reqs, kp, ki, betas)
                with np.errstate(invalid="ignore"):
                    s = _shortfall(e, robust, scn.limit, targets)[0]
                flat = ib[sub.idx] * nc + ic[sub.idx]
                k = np.lexsort((flat, s))[0]  # smallest shortfall, then grid order
                if (s[k], flat[k]) < best:
                    best, pick = (float(s[k]), int(flat[k])), int(sub.idx[k])
    jb, jc = int(ib[pick]), int(ic[pick])
    cand = (float(kp[jc]), float(ki[jc]), float(betas[jb]))
    e, *evals = memo.evaluations([nominal, *corners], *cand)
    misses = []
    _, masks = _nominal_ok(e, scn.limit, targets)
    misses += [k for k, m in masks.items() if not m[0, 0]]
    for r in evals:
        _, rm = _robust_ok(r, targets)
        misses += [k for k, m in rm.items() if not m[0, 0] and k not in misses]
    F = float(scn.ff[scn.loop])
    return Design(
        cand[0],
        cand[1],
        cand[2],
        cand[2] * F,
        False,
        misses[0] if misses else "grid",
        tuple(misses),
        0,
        active,
        tuple(evals),
    )
