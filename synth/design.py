"""``synthesize()``: the three rate loops from a linear model, bandwidth chosen per axis.

Bandwidth rule (per axis, unless ``wn`` is fixed in ``[design]``): the highest ``wn`` for which,
on the reduced plant *with* the actuator lag and the sample delay,

1. the placement is feasible (``kp >= 0``, ``ki > 0``, third pole stable; this sets a lower
   bound ``wn_min``, about the airframe's own mode: ``|L_p| / (2 zeta)`` in roll),
2. the closed loop is stable with gain margin >= 7 dB and phase margin >= 46 deg (the 6 dB /
   45 deg warning thresholds plus 1 dB / 1 deg of headroom for the full model;
   ``limited_by = "actuator"``: the actuator lag and the delay eat the phase),
3. the reference rate step keeps the peak surface deflection <= ``max_deflection``
   (``limited_by = "deflection"``; the peak is the limit there, to the bisection tolerance of
   1e-3 in wn, about 0.1 % in peak),
4. ``wn <= pi / (10 Ts)`` (``limited_by = "sample_rate"``: ten samples per half period).

**Yaw** (when the roll loop is designed) is searched on the coordinated turn entry of
:mod:`synth.lateral` instead (``trade_model = "coordinated"``): both lateral loops closed on the
full lateral model, the yaw-rate set-point ``g/V phi``; rule 2 uses the yaw loop broken at the
rudder with the roll loop closed, rule 3 the peak rudder of the turn entry to a coordinated turn
at ``yaw.step_deg_s``, and a fifth rule keeps the closed-loop Dutch-roll damping >=
:data:`DUTCH_ROLL_ZETA_FLOOR` x zeta and >= the airframe's (``limited_by = "damping"``).  A
yaw-rate *step* alone is not achievable (a flat turn).  Yaw's wn is not the highest acceptable
one but ``YAW_WN_RATIO * wn_P`` (``limited_by = "dutch_roll"``), ``wn_P`` the frequency at which
a P-only damper places the Dutch-roll pair at zeta (:func:`synth.gains.proportional_wn`), a
smooth function of the derivatives; only if a check fails there is it the highest acceptable wn
below that (docs/autopilot.md: the damping-threshold rule it replaced was ill-conditioned).

The search evaluates a log grid of wn (kept as the trade curve: peak deflection and phase margin
vs wn), then bisects between the last good and the first bad grid point.  If the reference step
needs more than :data:`STEADY_HEADROOM` of the limit in *steady state* (no bandwidth can fix
that), the step is reduced to that level, with a warning.  A warning is also given when the
deflection limits wn to below :data:`SLUGGISH_WN`, or to the feasibility bound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np

from geometry.conventions import G0
from synth import gains as _gains
from synth import lateral as _lat
from synth import plants as _plants
from synth import response as _resp
from synth.plants import AXIS_INPUT, SynthError
from synth.result import AXES, AxisDesign, StepResponse, SynthResult

DEFAULT_STEP_DEG_S: dict[str, float] = {"roll": 60.0, "pitch": 30.0, "yaw": 20.0}
DEFAULT_ZETA = 0.7
DEFAULT_TAU = 0.05  # s
DEFAULT_TS = 0.004  # s
#: Below this closed-loop wn [rad/s] a deflection-limited axis is reported as sluggish.
SLUGGISH_WN = 3.0
#: The reference step may use at most this fraction of the limit in steady state.
STEADY_HEADROOM = 0.8
#: Trade-curve grid: from this wn [rad/s] up to the sample-rate cap, this many points.
GRID_WN_MIN = 0.5
GRID_POINTS = 28
#: The bandwidth search asks this much more than the 6 dB / 45 deg warning thresholds.
DESIGN_HEADROOM_DB = 1.0
DESIGN_HEADROOM_DEG = 1.0
#: Relative bisection tolerance on wn (the peak deflection then matches the limit to ~0.1 %).
WN_RTOL = 1e-3
#: Full-model targets: overshoot within this many % points and rise time within this factor of
#: the reduced model's, peak deflection within this factor of the limit.
TARGET_OVERSHOOT_PTS = 10.0
TARGET_RISE_FACTOR = 1.5
TARGET_PEAK_FACTOR = 1.1
#: Yaw in the coordinated turn: ``wn = YAW_WN_RATIO * wn_P``, ``wn_P`` the frequency at which a
#: P-only yaw damper places the Dutch-roll pair at zeta (:func:`synth.gains.proportional_wn`),
#: unless a check fails there (docs/autopilot.md, "Bandwidth rule for yaw").
YAW_WN_RATIO = 1.2
#: Yaw: the closed-loop Dutch-roll damping must be at least this fraction of the design zeta
#: (and at least the airframe's); a guard, not the rule (``limited_by = "damping"``).
DUTCH_ROLL_ZETA_FLOOR = 0.6


@dataclass(frozen=True)
class AxisSpec:
    """``[design.<axis>]``: ``wn`` [rad/s] or None for "auto", ``zeta``, step [deg/s]."""

    wn: float | None = None
    zeta: float = DEFAULT_ZETA
    step_deg_s: float = 60.0


@dataclass(frozen=True)
class DesignSpec:
    """The assembly's ``[design]`` table with defaults."""

    actuator_tau: float = DEFAULT_TAU  # s
    sample_time: float = DEFAULT_TS  # s
    axes: dict[str, AxisSpec] = field(
        default_factory=lambda: {a: AxisSpec(step_deg_s=DEFAULT_STEP_DEG_S[a]) for a in AXES}
    )

    @classmethod
    def from_dict(cls, design: dict[str, Any] | None) -> DesignSpec:
        """Parse ``[design]`` (missing keys take the defaults; ``wn = "auto"`` is None)."""
        d = dict(design or {})

        def number(value, name: str, low: float = 0.0, strict: bool = True) -> float:
            try:
                x = float(value)
            except (TypeError, ValueError):
                raise SynthError(f"[design] {name}: not a number: {value!r}") from None
            if not math.isfinite(x) or x < low or (strict and x == low):
                raise SynthError(f"[design] {name}: must be {'>' if strict else '>='} {low}")
            return x

        axes = {}
        for a in AXES:
            sub = dict(d.get(a) or {})
            wn = sub.get("wn", "auto")
            auto = wn is None or (isinstance(wn, str) and wn.strip().lower() == "auto")
            axes[a] = AxisSpec(
                wn=None if auto else number(wn, f"{a}.wn"),
                zeta=number(sub.get("zeta", DEFAULT_ZETA), f"{a}.zeta"),
                step_deg_s=number(sub.get("step_deg_s", DEFAULT_STEP_DEG_S[a]), f"{a}.step_deg_s"),
            )
        return cls(
            actuator_tau=number(d.get("actuator_tau", DEFAULT_TAU), "actuator_tau", strict=False),
            sample_time=number(d.get("sample_time", DEFAULT_TS), "sample_time", strict=False),
            axes=axes,
        )

    @property
    def wn_cap(self) -> float:
        """Sample-rate cap ``pi / (10 Ts)`` [rad/s] (100 rad/s for a continuous loop)."""
        return math.pi / (10.0 * self.sample_time) if self.sample_time > 0 else 100.0


@dataclass(frozen=True)
class _Point:
    """One wn evaluated for the bandwidth search."""

    wn: float
    gains: _gains.RateGains
    peak: float  # rad (inf if unstable / infeasible)
    margins: _resp.Margins | None
    dr_zeta: float = math.nan  # closed-loop Dutch-roll damping (yaw, coordinated turn)
    zeta_min: float = 0.0  # the damping floor (yaw: DUTCH_ROLL_ZETA_FLOOR, or the airframe's)

    def failure(self, limit: float) -> str | None:
        """Why this wn is not acceptable (None if it is)."""
        if not self.gains.feasible:
            return "feasibility"
        if self.margins is None or not math.isfinite(self.peak) or not _design_ok(self.margins):
            return "actuator"  # unstable, or margins lost to the actuator lag and the delay
        if self.dr_zeta < self.zeta_min:
            return "damping"
        if self.peak > limit:
            return "deflection"
        return None


def _design_ok(m: _resp.Margins) -> bool:
    """The search's margin rule: the warning thresholds plus DESIGN_HEADROOM_* (so that the
    full model, slightly different from the searched one, still clears the thresholds)."""
    return (
        m.gain_margin_db >= _resp.MIN_GAIN_MARGIN_DB + DESIGN_HEADROOM_DB
        and m.gain_reduction_db <= -(_resp.MIN_GAIN_MARGIN_DB + DESIGN_HEADROOM_DB)
        and m.phase_margin_deg >= _resp.MIN_PHASE_MARGIN_DEG + DESIGN_HEADROOM_DEG
    )


class _Search:
    """Evaluates wn on one axis' reduced plant with actuator and delay (cached frequency
    response: only the PI factor changes with wn)."""

    def __init__(self, plant, aug, zeta: float, tau: float, command: float, omega):
        self.plant, self.aug, self.zeta, self.tau, self.command = plant, aug, zeta, tau, command
        self.omega = omega
        self.G = _resp.rate_frequency_response(aug, omega)

    def feasible(self, wn: float) -> bool:
        """Positive gains and a stable closed loop (no response computed)."""
        g = _gains.place(self.plant, wn, self.zeta)
        return g.feasible and _resp.is_stable(_resp.close_loop(self.aug, g).poles)

    def __call__(self, wn: float) -> _Point:
        """One wn, loop by loop (the reference for :meth:`evaluate`)."""
        g = _gains.place(self.plant, wn, self.zeta)
        if not g.feasible:
            return _Point(wn, g, math.inf, None)
        cl = _resp.close_loop(self.aug, g)
        peak = _resp.peak_surface(cl, g, self.tau, self.command)
        if not math.isfinite(peak):
            return _Point(wn, g, peak, None)
        loop = _resp.pi_frequency_response(g, self.omega) * self.G
        m = _resp.margins_from_response(self.omega, loop, _resp.SLOW_FRACTION * wn)
        return _Point(wn, g, peak, m)

    def feasible_many(self, wns) -> list[bool]:
        """:meth:`feasible` of each of ``wns``, the closed loops stacked."""
        gs = _gains.place_many(self.plant, wns, self.zeta)
        out = [False] * len(gs)
        idx = [i for i, g in enumerate(gs) if g.feasible]
        if idx:
            poles = np.linalg.eigvals(_resp.close_loop_batch(self.aug, [gs[i] for i in idx]).A)
            for i, p in zip(idx, poles, strict=True):
                out[i] = _resp.is_stable(p)
        return out

    def evaluate(self, wns) -> list[_Point]:
        """``[self(w) for w in wns]`` with the closed loops, their step responses and loop
        frequency responses stacked (one numpy call per step for all of ``wns``)."""
        gs = _gains.place_many(self.plant, wns, self.zeta)
        pts = [_Point(w, g, math.inf, None) for w, g in zip(wns, gs, strict=True)]
        idx = [i for i, g in enumerate(gs) if g.feasible]
        if not idx:
            return pts
        cl = _resp.close_loop_batch(self.aug, [gs[i] for i in idx])
        lam, V = np.linalg.eig(cl.A)
        stable = [j for j in range(len(idx)) if _resp.is_stable(lam[j])]
        if not stable:
            return pts
        sub = _resp.ClosedLoop(cl.A[stable], cl.B[stable], cl.C[stable], cl.D[stable])
        gsub = [gs[idx[j]] for j in stable]
        t_end = np.array([_resp.time_grid_end(g, self.tau) for g in gsub])
        t = np.linspace(0.0, t_end, _resp.TIME_POINTS, axis=-1)
        y = np.abs(_resp.step_outputs_uniform(sub, t, slice(1, 2), (lam[stable], V[stable]))[:, 0])
        kp = np.array([g.kp for g in gsub])[:, None]
        ki = np.array([g.ki for g in gsub])[:, None]
        loops = (kp + ki / (1j * self.omega)[None, :]) * self.G[None, :]
        wmin = np.array([_resp.SLOW_FRACTION * wns[idx[j]] for j in stable])
        margins = _resp.margins_from_responses(self.omega, loops, wmin)
        for r, j in enumerate(stable):
            i = idx[j]
            peak = _resp.refined_peak(t[r], y[r]) * abs(self.command)
            pts[i] = _Point(wns[i], gs[i], peak, margins[r])
        return pts


class _TurnSearch:
    """Evaluates a yaw wn in the coordinated turn entry (:mod:`synth.lateral`): both lateral
    loops closed on the full lateral model, the roll loop's gains fixed.  The peak is the
    rudder's, the margins those of the yaw loop broken at the rudder command, and the Dutch-roll
    damping must stay at least ``zeta_min`` (DUTCH_ROLL_ZETA_FLOOR x zeta, or the airframe's)."""

    def __init__(self, plant, drive, roll_gains, zeta, roll_rate, bank, tau, omega):
        self.plant, self.drive, self.roll, self.zeta = plant, drive, roll_gains, zeta
        self.roll_rate, self.bank, self.tau, self.omega = roll_rate, bank, tau, omega
        self.broken = _lat.BrokenYawLoop(drive, roll_gains, omega)
        z_open = _lat.damping(_lat.dutch_roll(drive.open_lat))
        self.zeta_min = max(DUTCH_ROLL_ZETA_FLOOR * zeta, z_open if math.isfinite(z_open) else 0.0)

    def _closed(self, g):
        return _lat.close_lateral(self.drive, self.roll, g)

    def feasible(self, wn: float) -> bool:
        g = _gains.place(self.plant, wn, self.zeta)
        return g.feasible and _resp.rate_loop_stable(self._closed(g).poles, wn)

    def __call__(self, wn: float) -> _Point:
        """One wn, loop by loop (the reference for :meth:`evaluate`)."""
        g = _gains.place(self.plant, wn, self.zeta)
        if not g.feasible:
            return _Point(wn, g, math.inf, None)
        cl = self._closed(g)
        eig = np.linalg.eig(cl.A)
        if not _resp.rate_loop_stable(eig[0], wn):
            return _Point(wn, g, math.inf, None)
        t = turn_time_grid(g, self.tau, self.bank / self.roll_rate)
        rudder = _lat.turn_entry_rows(cl, self.roll_rate, self.bank, t, slice(1, 2), eig)[0]
        loop = _lat.broken_loop(cl, self.drive, 1, self.omega)
        m = _resp.margins_from_response(self.omega, loop, _resp.SLOW_FRACTION * wn)
        dr = _lat.damping(_lat.dutch_roll(cl.A, eig))
        return _Point(wn, g, float(np.max(np.abs(rudder))), m, dr, self.zeta_min)

    def feasible_many(self, wns) -> list[bool]:
        """:meth:`feasible` of each of ``wns``, the closed loops stacked."""
        gs = _gains.place_many(self.plant, wns, self.zeta)
        out = [False] * len(gs)
        idx = [i for i, g in enumerate(gs) if g.feasible]
        if idx:
            cl = _lat.close_lateral_batch(self.drive, self.roll, [gs[i] for i in idx])
            for i, p in zip(idx, np.linalg.eigvals(cl.A), strict=True):
                out[i] = _resp.rate_loop_stable(p, wns[i])
        return out

    def evaluate(self, wns) -> list[_Point]:
        """``[self(w) for w in wns]``, the closed loops stacked (:meth:`_Search.evaluate`)."""
        gs = _gains.place_many(self.plant, wns, self.zeta)
        pts = [_Point(w, g, math.inf, None) for w, g in zip(wns, gs, strict=True)]
        idx = [i for i, g in enumerate(gs) if g.feasible]
        if not idx:
            return pts
        cl = _lat.close_lateral_batch(self.drive, self.roll, [gs[i] for i in idx])
        lam, V = np.linalg.eig(cl.A)
        stable = [j for j, i in enumerate(idx) if _resp.rate_loop_stable(lam[j], wns[i])]
        if not stable:
            return pts
        sub = _resp.ClosedLoop(cl.A[stable], cl.B[stable], cl.C[stable], cl.D[stable])
        eig = (lam[stable], V[stable])
        pulse = self.bank / self.roll_rate
        t_end = np.array([pulse + _resp.time_grid_end(gs[idx[j]], self.tau) for j in stable])
        t = np.linspace(0.0, t_end, _resp.TIME_POINTS, axis=-1)
        rudder = _lat.turn_entry_rows_batch(sub, self.roll_rate, self.bank, t, slice(1, 2), eig)
        peaks = np.max(np.abs(rudder[:, 0]), axis=1)
        loops = self.broken([gs[idx[j]] for j in stable])
        wmin = np.array([_resp.SLOW_FRACTION * wns[idx[j]] for j in stable])
        margins = _resp.margins_from_responses(self.omega, loops, wmin)
        drs = _lat.dutch_roll_batch(eig)
        for r, j in enumerate(stable):
            i = idx[j]
            dr = _lat.damping(drs[r])
            pts[i] = _Point(wns[i], gs[i], float(peaks[r]), margins[r], dr, self.zeta_min)
        return pts


def turn_time_grid(gains: _gains.RateGains, tau: float, pulse: float) -> np.ndarray:
    """The peak-deflection window of the turn entry: the roll pulse plus
    :func:`synth.response.time_grid`'s transient window, 400 points."""
    return np.linspace(0.0, pulse + _resp.time_grid(gains, tau)[-1], 400)


#: Levels of a bisection evaluated per batch when no flip point can be predicted (and in
#: :func:`_refine_feasible`): all ``2**BISECT_LEVELS - 1`` midpoints the next levels could visit
#: (:func:`_midpoints`), then the bisection walks them.  The visited midpoints, and so the
#: result, are always those of the one-at-a-time bisection.
BISECT_LEVELS = 3
#: False: evaluate wn one at a time (the reference path; ``tests/test_synth_speed.py``).
BATCHED = True


def _midpoints(lo: float, hi: float, levels: int) -> list[float]:
    """Every midpoint a bisection of ``[lo, hi]`` can visit in its next ``levels`` steps (the
    same floating-point operations as :func:`_bisect`, so the values match exactly)."""
    if levels == 0 or not (hi - lo) > WN_RTOL * lo:
        return []
    mid = math.sqrt(lo * hi)
    return [mid, *_midpoints(lo, mid, levels - 1), *_midpoints(mid, hi, levels - 1)]


def _evaluate(search, wns) -> list[_Point]:
    return search.evaluate(wns) if BATCHED else [search(w) for w in wns]


def _slack(p: _Point, limit: float) -> float:
    """How far ``p`` is inside the acceptable region (< 0: outside), the tightest of the
    bandwidth rules relative to its threshold; nan when unstable or infeasible."""
    m = p.margins
    if m is None or not p.gains.feasible or not math.isfinite(p.peak):
        return math.nan
    gm = _resp.MIN_GAIN_MARGIN_DB + DESIGN_HEADROOM_DB
    pm = _resp.MIN_PHASE_MARGIN_DEG + DESIGN_HEADROOM_DEG
    terms = [
        (m.gain_margin_db - gm) / gm,
        (-m.gain_reduction_db - gm) / gm,
        (m.phase_margin_deg - pm) / pm,
        (limit - p.peak) / limit,
    ]
    if p.zeta_min > 0.0:
        terms.append((p.dr_zeta - p.zeta_min) / p.zeta_min)
    return min((t for t in terms if not math.isnan(t)), default=math.nan)


def _path(lo: float, hi: float, flip: float) -> list[float]:
    """The midpoints a bisection of ``[lo, hi]`` visits if exactly the wn below ``flip`` are
    acceptable (the operations of :func:`_bisect`)."""
    out = []
    while (hi - lo) > WN_RTOL * lo:
        mid = math.sqrt(lo * hi)
        out.append(mid)
        lo, hi = (mid, hi) if mid < flip else (lo, mid)
    return out


def _speculate(p_lo: _Point, p_hi: _Point, limit: float | None) -> list[float]:
    """Midpoints to evaluate in one batch: the bisection paths for a few flip points around
    the log-linear interpolation of :func:`_slack` between ``p_lo`` and ``p_hi`` (their union);
    the next :data:`BISECT_LEVELS` levels of every path when that is not defined."""
    lo, hi = p_lo.wn, p_hi.wn
    s_lo, s_hi = (_slack(p, limit) for p in (p_lo, p_hi)) if limit is not None else (0.0, 0.0)
    if not (s_lo >= 0.0 > s_hi):
        return _midpoints(lo, hi, BISECT_LEVELS)
    x = math.log(lo) + s_lo / (s_lo - s_hi) * (math.log(hi) - math.log(lo))
    width = math.log(hi / lo)
    todo: dict[float, None] = {}
    for f in SPECULATE_SPREAD:
        todo.update(dict.fromkeys(_path(lo, hi, math.exp(x + f * width))))
    return list(todo)


#: Flip points of :func:`_speculate`, relative to the interpolated one in units of the bracket's
#: log width.
SPECULATE_SPREAD = (0.0,)


def _bisect(
    search: _Search, p_lo: _Point, p_hi: _Point, ok, limit: float | None = None
) -> tuple[_Point, _Point]:
    """Shrink ``[p_lo, p_hi]`` (``ok(p_lo)``, not ``ok(p_hi)``) to relative width WN_RTOL.

    Batched: the midpoints are evaluated speculatively (:func:`_speculate`); the walk below is
    the one-at-a-time bisection's, on exactly the same midpoints."""
    done: dict[float, _Point] = {}
    while (p_hi.wn - p_lo.wn) > WN_RTOL * p_lo.wn:
        w = math.sqrt(p_lo.wn * p_hi.wn)
        if w not in done:
            todo = _speculate(p_lo, p_hi, limit) if BATCHED else [w]
            todo = [v for v in todo if v not in done] or [w]
            done.update(zip(todo, _evaluate(search, todo), strict=True))
        mid = done[w]
        if ok(mid):
            p_lo = mid
        else:
            p_hi = mid
    return p_lo, p_hi


@dataclass(frozen=True)
class Bandwidth:
    """The chosen wn of one axis and the trade curve behind it."""

    wn: float
    limited_by: str
    wn_min: float
    grid: np.ndarray  # rad/s
    peak_deg: np.ndarray  # deg, nan where infeasible / unstable
    phase_margin_deg: np.ndarray  # deg, nan where infeasible / unstable
    warnings: tuple[str, ...] = ()


def choose_bandwidth(
    plant: _plants.RatePlant,
    aug: control.StateSpace,
    zeta: float,
    command: float,
    limit: float,
    spec: DesignSpec,
    fixed_wn: float | None = None,
    search=None,
    target_wn: float | None = None,
) -> Bandwidth:
    """The bandwidth rule of the module docstring; ``command`` [rad/s], ``limit`` [rad];
    ``search`` replaces the reduced-plant evaluation (yaw: :class:`_TurnSearch`).

    ``target_wn`` (yaw, coordinated): use it when it passes every check
    (``limited_by = "dutch_roll"``), else the highest acceptable wn below it."""
    if search is None:
        omega = _resp.frequency_grid(spec.sample_time)
        search = _Search(plant, aug, zeta, spec.actuator_tau, command, omega)
    cap = spec.wn_cap
    grid = np.geomspace(min(GRID_WN_MIN, 0.5 * cap), cap, GRID_POINTS)
    points = _evaluate(search, [float(w) for w in grid])
    peak_deg = np.array([math.degrees(p.peak) if p.margins else math.nan for p in points])
    pm = np.array([p.margins.phase_margin_deg if p.margins else math.nan for p in points])
    axis = plant.axis

    feas = [p.gains.feasible and p.margins is not None for p in points]
    if not any(feas):
        raise SynthError(
            f"{axis}: no wn in [{grid[0]:.2g}, {cap:.3g}] rad/s gives positive, stable PI gains "
            f"at zeta = {zeta:g}"
        )
    i0 = feas.index(True)
    wn_min = grid[i0] if i0 == 0 else _refine_feasible(search, grid[i0 - 1], grid[i0])
    trade = (grid, peak_deg, pm)
    if fixed_wn is not None:
        return Bandwidth(fixed_wn, "fixed", wn_min, *trade)

    if target_wn is not None and min(target_wn, cap) > wn_min:
        p_t = _evaluate(search, [min(float(target_wn), cap)])[0]
        if p_t.failure(limit) is None:
            return Bandwidth(p_t.wn, "dutch_roll" if target_wn < cap else "sample_rate",
                             wn_min, *trade)  # fmt: skip
        # a check fails at the target: the highest acceptable wn below it (p_t closes the
        # candidates, and p_t.wn > wn_min keeps the bracket ordered)
        points = [p for p in points if p.wn < p_t.wn] + [p_t]
        i0 = min(i0, len(points) - 1)
    # candidates: acceptable grid points below the first one over the deflection limit (the
    # margins need not be monotonic in wn on the full lateral model, the peak deflection is)
    over = [i for i in range(i0, len(points)) if points[i].peak > limit]
    i_def = over[0] if over else len(points)
    good = [i for i in range(i0, i_def) if points[i].failure(limit) is None]
    warn: list[str] = []
    ok = lambda p: p.failure(limit) is None  # noqa: E731
    if not good:
        first = _evaluate(search, [wn_min])[0]
        reason = first.failure(limit)
        if reason is not None:
            why = {
                "deflection": f"the {math.degrees(command):.0f} deg/s step needs "
                f"{math.degrees(first.peak):.1f} deg > {math.degrees(limit):.1f} deg even at",
                "actuator": "gain/phase margins below 6 dB / 45 deg (actuator lag and delay) "
                "even at",
                "damping": f"closed-loop Dutch-roll damping {first.dr_zeta:.2f} < "
                f"{first.zeta_min:.2f} even at",
            }.get(reason, "infeasible at")
            warn.append(f"{why} the lowest feasible wn = {wn_min:.2f} rad/s; using it")
            return Bandwidth(wn_min, reason, wn_min, *trade, tuple(warn))
        lo, hi = first, points[i0]
    else:
        top = good[-1]
        if top == len(points) - 1:
            return Bandwidth(cap, "sample_rate", wn_min, *trade)
        lo, hi = points[top], points[top + 1]
    p_lo, p_hi = _bisect(search, lo, hi, ok, limit)
    limited = p_hi.failure(limit) or "deflection"
    wn = p_lo.wn
    if limited == "deflection" and wn < SLUGGISH_WN:
        warn.append(
            f"deflection limits wn to {wn:.2f} rad/s (< {SLUGGISH_WN:g}): sluggish; more control "
            "power or a larger max_deflection would help"
        )
    return Bandwidth(wn, limited, wn_min, *trade, tuple(warn))


def _refine_feasible(search: _Search, bad_wn: float, good_wn: float) -> float:
    """Lowest feasible wn between an infeasible and a feasible grid point (bisection)."""
    lo, hi = bad_wn, good_wn
    done: dict[float, bool] = {}
    while hi - lo > WN_RTOL * lo:
        mid = math.sqrt(lo * hi)
        if mid not in done:
            if BATCHED:
                todo = _midpoints(lo, hi, BISECT_LEVELS)
                done.update(zip(todo, search.feasible_many(todo), strict=True))
            else:
                done[mid] = search.feasible(mid)
        if done[mid]:
            hi = mid
        else:
            lo = mid
    return hi


def _margin_notes(margins) -> list[str]:
    """The margin targets (>= 6 dB both ways, >= 45 deg) that ``margins`` misses."""
    notes = []
    if margins.gain_margin_db < _resp.MIN_GAIN_MARGIN_DB:
        notes.append(f"gain margin {margins.gain_margin_db:.1f} dB < 6 dB")
    if margins.gain_reduction_db > -_resp.MIN_GAIN_MARGIN_DB:
        notes.append(f"gain reduction margin {margins.gain_reduction_db:.1f} dB > -6 dB")
    if margins.phase_margin_deg < _resp.MIN_PHASE_MARGIN_DEG:
        notes.append(f"phase margin {margins.phase_margin_deg:.1f} deg < 45 deg")
    return notes


def _targets(a_red, a_full, margins, stable: bool, limit_deg: float) -> tuple[str, ...]:
    """Why the full model misses the targets (empty: met)."""
    notes = []
    if not stable:
        notes.append("full-model closed loop unstable")
    notes += _margin_notes(margins)
    if a_full.overshoot > a_red.overshoot + TARGET_OVERSHOOT_PTS:
        notes.append(f"overshoot {a_full.overshoot:.0f} % (reduced model {a_red.overshoot:.0f} %)")
    if not math.isfinite(a_full.rise_time):
        # e.g. a yaw-rate step with the roll loop open ends in a skidding turn that the rudder
        # cannot hold: the loop damps, but does not track
        notes.append("the rate never reaches 90 % of the command (full model)")
    elif not a_full.rise_time <= TARGET_RISE_FACTOR * a_red.rise_time:
        notes.append(f"rise time {a_full.rise_time:.3g} s (reduced model {a_red.rise_time:.3g} s)")
    if a_full.peak_deflection_deg > TARGET_PEAK_FACTOR * limit_deg:
        notes.append(f"peak deflection {a_full.peak_deflection_deg:.1f} deg > {limit_deg:g} deg")
    return tuple(notes)


#: Coordinated turn: the steady yaw rate must equal the coordinated-turn rate k_r phi (g/V phi
#: at small pitch) within this fraction, in the turn entry's display window.
TURN_RATE_RTOL = 0.02


class _Turn:
    """The coordinated turn entry of the yaw design (:mod:`synth.lateral`): the roll rate is the
    roll loop's reference step, held until the bank of a ``command`` [rad/s] coordinated turn."""

    def __init__(self, linear, roll: AxisDesign, spec: DesignSpec, command: float):
        tau, ts = spec.actuator_tau, spec.sample_time
        self.drive = _lat.lateral_drive(linear, tau, ts)
        self.drive_red = _lat.lateral_drive(linear, tau, ts, reduced=True)
        self.roll = _gains.RateGains(roll.wn, roll.zeta, roll.kp_rad, roll.ki_rad, roll.ff_rad)
        self.roll_rate = roll.command
        self.k_r = self.drive.turn_gains[0]
        self.bank = command / self.k_r
        self.pulse = self.bank / self.roll_rate
        self.sign = self.drive.signs[1]

    def _entries(self, loops, t) -> list[dict[str, np.ndarray]]:
        """:func:`synth.lateral.turn_entry` of each of ``loops`` (same shapes), stacked."""
        cl = _resp.ClosedLoop(*(np.stack([getattr(c, k) for c in loops]) for k in "ABCD"))
        if not _resp.is_uniform_grid(t):
            return [_lat.turn_entry(c, self.roll_rate, self.bank, t) for c in loops]
        ys = _lat.turn_entry_rows_batch(cl, self.roll_rate, self.bank, np.stack([t] * len(loops)))
        return [dict(zip(_lat.OUTPUTS, y, strict=True)) for y in ys]

    def _response(self, cl, t, model: str, y=None) -> tuple[StepResponse, dict[str, np.ndarray]]:
        if y is None:
            y = _lat.turn_entry(cl, self.roll_rate, self.bank, t)
        target = float(y["r_cmd"][-1])
        rise, over, settle = _resp._metrics(t, y["r"], target)
        step = StepResponse(
            model=model, t=t, rate_cmd=y["r_cmd"], rate=y["r"], deflection=self.sign * y["rudder"],
            rise_time=rise, overshoot=over, settling_time=settle,
            peak_deflection_deg=math.degrees(float(np.max(np.abs(y["rudder"])))),
        )  # fmt: skip
        return step, y

    def check(self, g: _gains.RateGains, t: np.ndarray, omega: np.ndarray):
        """Responses (reduced, full), yaw-loop margins (reduced, full), poles and the scenario's
        numbers (bank, turn rate, sideslip, Dutch-roll damping) of the yaw gains ``g``."""
        cl = _lat.close_lateral(self.drive, self.roll, g)
        cl_red = _lat.close_lateral(self.drive_red, self.roll, g)
        no_yaw = _lat.close_lateral(self.drive, self.roll, None)
        y_full, y_red, y0 = self._entries([cl, cl_red, no_yaw], t)
        ful, y = self._response(cl, t, "full", y_full)
        red, _ = self._response(cl_red, t, "reduced", y_red)
        m_full = _resp.margins_from_response(
            omega, _lat.broken_loop(cl, self.drive, 1, omega), _resp.SLOW_FRACTION * g.wn
        )
        m_red = _resp.margins_from_response(
            omega, _lat.broken_loop(cl_red, self.drive_red, 1, omega), _resp.SLOW_FRACTION * g.wn
        )
        yaw_only = _lat.close_lateral(self.drive, None, g, coordinated=False)
        dr = {
            "open_loop": _lat.dutch_roll(self.drive.open_lat),
            "yaw_loop": _lat.dutch_roll(yaw_only.A),
            "both_loops": _lat.dutch_roll(cl.A),
        }
        phi, r = float(y["phi"][-1]), float(y["r"][-1])
        extra = {
            "r_final": float(y["r_cmd"][-1]),
            "roll_rate_deg_s": math.degrees(self.roll_rate),
            "pulse_s": self.pulse,
            "bank_deg": math.degrees(phi),
            "turn_rate_deg_s": math.degrees(r),
            "coordinated_rate_deg_s": math.degrees(G0 / self.drive.airspeed * phi),
            "turn_rate_ratio": r / (G0 / self.drive.airspeed * phi),
            "rudder_steady_deg": math.degrees(abs(float(y["rudder"][-1]))),
            "sideslip_peak_deg": math.degrees(float(np.max(np.abs(y["beta"])))),
            "sideslip_peak_no_yaw_loop_deg": math.degrees(float(np.max(np.abs(y0["beta"])))),
            "yaw_rate_peak_no_yaw_loop_deg_s": math.degrees(float(np.max(y0["r"]))),
            "tracking_error_peak_deg_s": math.degrees(float(np.max(np.abs(y["r"] - y["r_cmd"])))),
            "dutch_roll": {k: (v, _lat.damping(v)) for k, v in dr.items()},
            "reduced_margins": m_red,
        }
        return (red, ful), (m_red, m_full), (cl_red.poles, cl.poles), extra


def _turn_targets(a_red, a_full, margins, stable, limit_deg, extra) -> tuple[str, ...]:
    """Why the coordinated turn entry misses the yaw targets (empty: met).

    The targets of a turn coordinator and Dutch-roll damper: stable; margins of the yaw loop
    (roll loop closed) >= 6 dB / 45 deg; the yaw rate reaches 90 % of the turn rate and settles
    on ``g/V phi`` within TURN_RATE_RTOL; the rudder within TARGET_PEAK_FACTOR of its limit;
    a closed-loop Dutch roll at least as damped as the airframe's; less peak sideslip and less
    yaw-rate overshoot than the same turn entry with the yaw loop open.  The overshoot is *not*
    compared with the decoupled (reduced) model's, which lacks the adverse yaw ``N_p p`` by
    construction (docs/autopilot.md)."""
    notes = []
    if not stable:
        notes.append("closed loops unstable (full lateral model)")
    notes += _margin_notes(margins)
    if not math.isfinite(a_full.rise_time):
        notes.append("the yaw rate never reaches 90 % of the turn rate")
    ratio = extra["turn_rate_ratio"]
    if not abs(ratio - 1.0) <= TURN_RATE_RTOL:
        notes.append(f"steady yaw rate {ratio:.3f} x the coordinated g/V phi")
    if a_full.peak_deflection_deg > TARGET_PEAK_FACTOR * limit_deg:
        notes.append(f"peak rudder {a_full.peak_deflection_deg:.1f} deg > {limit_deg:g} deg")
    z_open, z_cl = extra["dutch_roll"]["open_loop"][1], extra["dutch_roll"]["both_loops"][1]
    if not z_cl >= z_open:
        notes.append(f"closed-loop Dutch-roll damping {z_cl:.2f} < the airframe's {z_open:.2f}")
    if not extra["sideslip_peak_deg"] < extra["sideslip_peak_no_yaw_loop_deg"]:
        notes.append("more peak sideslip than with the yaw loop open")
    over_open = 100.0 * (
        extra["yaw_rate_peak_no_yaw_loop_deg_s"] / math.degrees(extra["r_final"]) - 1
    )
    if not a_full.overshoot <= max(over_open, 0.0):
        notes.append(f"yaw-rate overshoot {a_full.overshoot:.0f} % > {over_open:.0f} % with the "
                     "yaw loop open")  # fmt: skip
    return tuple(notes)


def design_axis(
    linear,
    axis: str,
    max_deflection_deg: float,
    spec: DesignSpec,
    roll: AxisDesign | None = None,
) -> AxisDesign:
    """Design one rate loop; raises :class:`SynthError` when the axis cannot be designed.

    ``roll``: the designed roll loop; with it, yaw is designed and checked in the coordinated
    turn entry (:mod:`synth.lateral`), without it on its own (the Dutch-roll plant)."""
    aspec = spec.axes[axis]
    plant = _plants.reduced_plant(linear, axis)
    if not (max_deflection_deg and max_deflection_deg > 0):
        raise SynthError(f"{axis}: max deflection of the {AXIS_INPUT[axis]} must be > 0 deg")
    full, sign = _plants.full_matrices(linear, axis)
    tau, ts = spec.actuator_tau, spec.sample_time
    aug_red = _plants.with_actuator_matrices(plant.ss, tau, ts)
    aug_full = _plants.with_actuator_matrices(full, tau, ts)
    limit = math.radians(max_deflection_deg)
    requested = math.radians(aspec.step_deg_s)
    command, warn = requested, []
    search_model, aug_search = "reduced", aug_red
    per_rate = abs(_gains.feedforward(plant))  # steady-state deflection per rad/s (yaw: in a
    steady = per_rate * requested  # coordinated turn; plants docstring)
    if steady > STEADY_HEADROOM * limit:
        command = STEADY_HEADROOM * limit / per_rate
        warn.append(
            f"the {aspec.step_deg_s:g} deg/s reference step needs {math.degrees(steady):.1f} deg "
            f"of {plant.control_input} in steady state (limit {max_deflection_deg:g} deg): the "
            f"bandwidth is chosen for a {math.degrees(command):.1f} deg/s step "
            f"({STEADY_HEADROOM:.0%} of the limit)"
        )
    turn = None
    search = None
    if axis == "yaw" and roll is not None:
        turn = _Turn(linear, roll, spec, command)
        search = _TurnSearch(
            plant, turn.drive, turn.roll, aspec.zeta, turn.roll_rate, turn.bank, tau,
            _resp.frequency_grid(ts),
        )  # fmt: skip
        search_model = "coordinated"
    elif axis == "yaw":
        warn.append(
            "no roll loop: yaw designed and checked alone (a yaw-rate step on its own ends in "
            "a flat turn)"
        )
    target = None
    if search_model == "coordinated":
        target = YAW_WN_RATIO * _gains.proportional_wn(plant, aspec.zeta)
    bw = choose_bandwidth(
        plant, aug_search, aspec.zeta, command, limit, spec, aspec.wn, search=search,
        target_wn=target,
    )  # fmt: skip
    warn += list(bw.warnings)
    g = _gains.place(plant, bw.wn, aspec.zeta)
    if not g.feasible:
        raise SynthError(
            f"{axis}: wn = {bw.wn:g} rad/s (fixed in [design]) needs kp = {g.kp:.3g}, ki = "
            f"{g.ki:.3g}"
            + (f", third pole {-g.third_pole:.3g}" if g.third_pole else "")
            + f": use wn >= {bw.wn_min:.2f} rad/s at zeta = {aspec.zeta:g}"
        )
    P, I, FF = _gains.to_px4(g, limit)

    t = _resp.display_time(g, tau)
    cl_red, cl_full = _resp.close_loop(aug_red, g), _resp.close_loop(aug_full, g)
    poles_full = cl_full.poles
    stable = _resp.rate_loop_stable(poles_full, g.wn)
    omega = _resp.frequency_grid(ts)
    m_single = _resp.loop_margins(aug_full, g, omega)  # this loop alone on the full model
    extra: dict[str, Any] = {}
    if turn is None:
        red = _resp.step_response(cl_red, command, t, "reduced", sign)
        ful = _resp.step_response(cl_full, command, t, "full", sign)
        m_red = _resp.loop_margins(aug_red, g, omega)
        m_full = m_single
        poles_red = cl_red.poles
    else:
        t = np.linspace(0.0, min(t[-1] + turn.pulse, 30.0), t.size)
        (red, ful), (m_red, m_full), (poles_red, poles_full), extra = turn.check(g, t, omega)
        stable = _resp.rate_loop_stable(poles_full, g.wn)
        extra["single_loop_margins"] = m_single
    for lam in _resp.slow_divergent(poles_full, g.wn):
        if lam.imag >= 0:
            warn.append(
                f"slow divergent mode {lam.real:+.3f}{lam.imag:+.3f}j 1/s on the full model "
                f"(time to double {math.log(2) / lam.real:.0f} s): an outer (attitude) loop "
                "must hold it"
            )
    if not stable:
        warn.append("UNSTABLE on the full model with these gains: do not fly them")
    if g.zeta_placed is not None:
        warn.append(
            f"the airframe's damping exceeds the target: P = 0, the pair placed at wn "
            f"{g.wn:.2f} rad/s has zeta {g.zeta_placed:.2f} > {aspec.zeta:g}. P = 0 is where "
            "the pole placement clamps, not an optimum: a small P at the same I raises the phase "
            "margin and lowers the overshoot (docs/autopilot.md, 'Roll: P = 0')"
        )
    warn += [f"{n} (full model)" for n in _margin_notes(m_full)]
    if turn is None:
        notes = _targets(red, ful, m_full, stable, max_deflection_deg)
    else:
        notes = _turn_targets(red, ful, m_full, stable, max_deflection_deg, extra)
    reduced_poles = np.linalg.eigvals(
        _resp.close_loop(_plants.with_actuator_matrices(plant.ss, 0.0, 0.0), g).A
    )
    return AxisDesign(
        axis=axis,
        control_input=plant.control_input,
        wn=float(bw.wn),
        zeta=float(aspec.zeta),
        wn_mode="auto" if aspec.wn is None else "fixed",
        limited_by=bw.limited_by,
        P=float(P),
        I=float(I),
        FF=float(FF),
        kp_rad=float(g.kp),
        ki_rad=float(g.ki),
        ff_rad=float(g.ff),
        max_deflection_deg=float(max_deflection_deg),
        command=float(command),
        reduced=red,
        full=ful,
        gain_margin_db=float(m_full.gain_margin_db),
        phase_margin_deg=float(m_full.phase_margin_deg),
        trade_wn=bw.grid,
        trade_peak_deg=bw.peak_deg,
        warnings=tuple(warn),
        sign=sign,
        command_requested=float(requested),
        wn_min=float(bw.wn_min),
        wn_max=float(spec.wn_cap),
        third_pole=g.third_pole,
        gain_margin_reduced_db=float(m_red.gain_margin_db),
        phase_margin_reduced_deg=float(m_red.phase_margin_deg),
        gain_crossover=float(m_full.gain_crossover),
        gain_reduction_margin_db=float(m_full.gain_reduction_db),
        stable_full=stable,
        targets_met=not notes,
        target_notes=notes,
        trade_phase_margin_deg=bw.phase_margin_deg,
        trade_model=search_model,
        poles={
            "target": g.target_poles(),
            "placed": reduced_poles,  # reduced plant, no actuator: equals "target"
            "reduced": poles_red,  # with actuator and delay (yaw: coordinated, decoupled)
            "full": poles_full,
        },
        coordinated=extra,
    )


def synthesize(
    linear,
    max_deflection_deg: dict[str, float],
    design: dict | None = None,
    airspeed: float | None = None,
) -> SynthResult:
    """Rate-loop gains for every axis that can be designed.

    ``linear``: :class:`aero.result.LinearModel`; ``max_deflection_deg``: control input ->
    deflection at ``|u| = 1`` [deg]; ``design``: the assembly's ``[design]`` table (None:
    defaults); ``airspeed`` [m/s]: the trim airspeed (default ``linear.airspeed``).  An axis that
    cannot be designed is recorded in ``errors[axis]``; the others are still designed.
    """
    spec = DesignSpec.from_dict(design)
    axes: dict[str, AxisDesign] = {}
    errors: dict[str, str] = {}
    for axis in AXES:
        try:
            limit = max_deflection_deg.get(AXIS_INPUT[axis], 0.0)
            roll = axes.get("roll") if axis == "yaw" else None
            if roll is not None and "rudder" not in tuple(linear.lat_inputs):
                roll = None  # design_axis raises the missing-rudder error
            axes[axis] = design_axis(linear, axis, limit, spec, roll)
        except SynthError as e:
            msg = str(e)
            errors[axis] = msg[len(axis) + 2 :] if msg.startswith(f"{axis}: ") else msg
    warnings = tuple(f"{n}: {w}" for n, a in axes.items() for w in a.warnings)
    return SynthResult(
        axes=axes,
        actuator_tau=spec.actuator_tau,
        sample_time=spec.sample_time,
        airspeed=float(linear.airspeed if airspeed is None else airspeed),
        errors=errors,
        warnings=warnings,
    )


def synthesize_result(aero, design: dict | None = None) -> SynthResult:
    """:func:`synthesize` on an :class:`aero.result.AeroResult` (its linear model, deflection
    limits and airspeed)."""
    return synthesize(aero.linear, dict(aero.max_deflection_deg), design, aero.airspeed)


def synthesize_strict(
    linear,
    max_deflection_deg: dict[str, float],
    design: dict | None = None,
    airspeed: float | None = None,
    axes: tuple[str, ...] = AXES,
) -> SynthResult:
    """:func:`synthesize`, raising :class:`SynthError` if any of ``axes`` could not be designed."""
    result = synthesize(linear, max_deflection_deg, design, airspeed)
    missing = [a for a in axes if a in result.errors]
    if missing:
        raise SynthError("; ".join(f"{a}: {result.errors[a]}" for a in missing))
    return result
