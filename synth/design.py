"""``synthesize()``: the three rate loops from a linear model, by the law of ``[design] law``.

* ``law = "robust"`` (default, :mod:`synth.law`): P, I and the feed-forward fraction chosen for
  the fastest nominal rise that meets the nominal targets (PM >= 60 deg, GM >= 10 dB, overshoot
  <= 10 %, P > 0, peak deflection within the limit) and keeps the robust targets (stable, PM >=
  35 deg, GM >= 5 dB, overshoot <= 30 %) on every corner of ``[design.uncertainty]``;
* ``law = "px4-autotune"`` (:mod:`synth.gmvc`): what PX4's fixed-wing autotune would set after
  identifying our model in flight.

Each axis is flown as in :mod:`synth.scenario` (roll and pitch on their full models, yaw in the
coordinated turn entry with the roll loop closed), at the ``[design]`` sample time with the
servo and delay of each model variant.  Whatever the law, the gains are then checked the same
way: nominal margins and responses, every corner (the ``robust`` block), the step disturbance
(the ``disturbance`` block), IMAX from what the integrator must hold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from aero.blas import use_blas_threads
from geometry.assembly import DESIGN_DEFAULTS, DESIGN_LAWS
from geometry.conventions import G0
from geometry.errors import StripsynthError
from synth import gmvc as _gmvc
from synth import law as _law
from synth import scenario as _scn
from synth.plants import AXIS_INPUT, SynthError, reduced_plant
from synth.result import AXES, AxisDesign, StepResponse, SynthResult
from synth.uncertainty import Uncertainty, Variant

#: Defaults of ``[design]``, defined once in the file format (geometry.assembly).
DEFAULT_STEP_DEG_S: dict[str, float] = {a: float(DESIGN_DEFAULTS[a]["step_deg_s"]) for a in AXES}
DEFAULT_ZETA = float(DESIGN_DEFAULTS["roll"]["zeta"])
DEFAULT_TAU = float(DESIGN_DEFAULTS["actuator_tau"])  # s
DEFAULT_TS = float(DESIGN_DEFAULTS["sample_time"])  # s
LAWS = DESIGN_LAWS
#: The reference step may use at most this fraction of the limit in steady state.
STEADY_HEADROOM = 0.8
#: What the integrator must hold beyond the commanded rate's share: trim asymmetries up to this
#: fraction of full throw (rigging, CG, thrust line; the same size as the disturbance moment).
TRIM_BUDGET = 0.1
#: Settling band of the reported steps (fraction of the final value).
SETTLING_BAND = 0.05
#: Documented parameter ranges: PX4 (fw_rate_control_params.yaml) and ArduPilot
#: (AP_RollController / AP_PitchController / AP_YawController).
PX4_RANGES = {"P": (0.0, 10.0), "I": (0.0, 10.0), "FF": (0.0, 10.0), "IMAX": (0.0, 1.0)}
ARDUPILOT_RANGES = {
    "roll": {"P": (0.08, 0.35), "I": (0.01, 0.6), "FF": (0.0, 3.0)},
    "pitch": {"P": (0.08, 0.35), "I": (0.01, 0.6), "FF": (0.0, 3.0)},
    "yaw": {"P": (0.0, 1.0), "I": (0.0, 1.0), "FF": (0.0, 3.0)},
}


@dataclass(frozen=True)
class AxisSpec:
    """``[design.<axis>]``: ``wn`` [rad/s] (robust law: a cap on the loop's crossover
    frequency; None for "auto"), ``zeta`` (kept for the file format; the laws do not use it),
    reference step [deg/s]."""

    wn: float | None = None
    zeta: float = DEFAULT_ZETA
    step_deg_s: float = DEFAULT_STEP_DEG_S["roll"]  # each axis gets its own (DesignSpec)


@dataclass(frozen=True)
class DesignSpec:
    """The assembly's ``[design]`` table with defaults."""

    actuator_tau: float = DEFAULT_TAU  # s
    sample_time: float = DEFAULT_TS  # s
    axes: dict[str, AxisSpec] = field(
        default_factory=lambda: {a: AxisSpec(step_deg_s=DEFAULT_STEP_DEG_S[a]) for a in AXES}
    )
    law: str = "robust"
    uncertainty: Uncertainty = field(default_factory=Uncertainty)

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
        law = str(d.get("law", "robust"))
        if law not in LAWS:
            raise SynthError(f"[design] law: {law!r} is not one of {', '.join(LAWS)}")
        try:
            unc = Uncertainty.from_dict(d.get("uncertainty"))
        except StripsynthError as e:  # the field is named; the synthesis' own error type
            raise SynthError(str(e)) from None
        return cls(
            actuator_tau=number(d.get("actuator_tau", DEFAULT_TAU), "actuator_tau", strict=False),
            sample_time=number(d.get("sample_time", DEFAULT_TS), "sample_time"),
            axes=axes,
            law=law,
            uncertainty=unc,
        )

    @property
    def nominal(self) -> Variant:
        """The nominal model: the ``[design]`` servo, no extra delay."""
        return Variant(servo_tau=self.actuator_tau)


def _step(t, rate, cmd, surf, model: str, target: float, limit_sign: float) -> StepResponse:
    """A reported response with python-control's step metrics (5 % settling band)."""
    reached = bool(np.any(rate * np.sign(target) >= 0.9 * abs(target))) and target != 0
    rise, overshoot, settling = math.inf, 0.0, math.inf
    if reached:  # the metrics need the 10-90 % levels crossed
        rise, overshoot, settling = step_info(t, rate, target, SETTLING_BAND)
    settled = np.abs(rate[-max(2, len(t) // 20) :] - target) <= SETTLING_BAND * abs(target)
    return StepResponse(
        model=model,
        t=t,
        rate_cmd=cmd,
        rate=rate,
        deflection=limit_sign * surf,  # the AVL sign of the control input
        rise_time=float(rise),
        overshoot=float(overshoot),
        settling_time=float(settling) if settled.all() else math.inf,
        peak_deflection_deg=float(np.degrees(np.abs(surf).max())),
    )


def step_info(t: np.ndarray, y: np.ndarray, target: float, band: float):
    """``(rise time [s], overshoot [%], settling time [s])`` of a step response ``y`` at times
    ``t`` towards ``target`` (nonzero, reached): the definitions of ``control.step_info(y, T=t,
    yfinal=target, SettlingTimeThreshold=band)`` -- the first samples at or beyond 10 % and
    90 % of the target, the sample after the last one outside the relative ``band`` (nan if
    the last is), the peak beyond the target in % of it -- computed here so that the synthesis
    does not import python-control (~1 s: scipy.signal, matplotlib); ``tests/test_synth_reference
    .py`` checks it against python-control's."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    sgn = np.sign(target)
    rise = (
        t[np.nonzero(sgn * (y - 0.9 * target) >= 0)[0][0]]
        - t[np.nonzero(sgn * (y - 0.1 * target) >= 0)[0][0]]
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        outside = np.nonzero(np.abs(y / target - 1) >= band)[0]
    settled = 0 if outside.size == 0 else outside[-1] + 1
    settling = t[settled] if settled < len(t) else math.nan
    dy = np.abs((sgn * y).max()) - np.abs(target)
    overshoot = np.abs(100.0 * dy / target) if dy > 0 else 0.0
    return float(rise), float(overshoot), float(settling)


def _continuous(poles_z: np.ndarray, Ts: float) -> np.ndarray:
    """z-plane poles as s = ln(z)/Ts (poles at the origin, the delay line, dropped)."""
    z = poles_z[np.abs(poles_z) > 1e-9]
    return np.log(z.astype(complex)) / Ts


def _loop_mode(poles_s: np.ndarray, w_gc: float) -> tuple[float, float]:
    """(wn, zeta) reported for the loop: the least damped closed-loop pole within a factor 3 of
    the crossover frequency (the loop's own mode), else the crossover and 1."""
    if not math.isfinite(w_gc):
        return math.nan, math.nan
    wn = np.abs(poles_s)
    near = (wn > w_gc / 3.0) & (wn < 3.0 * w_gc)
    if not near.any():
        return float(w_gc), 1.0
    zeta = -poles_s.real / np.maximum(wn, 1e-12)
    i = np.flatnonzero(near)[np.argmin(zeta[near])]
    return float(wn[i]), float(zeta[i])


def _reduced_response(linear, axis, kp, ki, ff, command, spec: DesignSpec, limit: float):
    """The same gains on the reduced plant (roll mode / short period / Dutch roll), nominal
    servo and sample time: a rate step."""
    rp = reduced_plant(linear, axis)
    A, B = rp.matrices.A, rp.matrices.B
    scn = _scn.Scenario(
        axis,
        "reduced",
        A,
        B,
        (A.shape[0] - 1,),
        0,
        np.array([ff]),
        np.zeros(1),
        np.zeros(1),
        np.zeros((1, A.shape[0])),
        command,
        limit,
        spec.sample_time,
    )
    t, rate, sp, surf, *_ = scn.responses(spec.nominal, kp, ki)
    return t, rate, sp, surf


@dataclass(frozen=True)
class _Axis:
    """What one axis' design and checks share: the model, the plant, how it is flown, the
    targets and the deflection scale."""

    linear: object  # aero.result.LinearModel
    axis: str
    plant: object  # synth.plants.RatePlant
    scn: _scn.Scenario
    spec: DesignSpec
    targets: _law.Targets
    F: float  # rad of deflection per rad/s, the inverse steady-state gain
    limit: float  # rad, the deflection at |u| = 1
    limit_deg: float
    command: float  # rad/s, the designed reference manoeuvre
    requested: float  # rad/s, the step the user asked for
    model: str  # "coordinated" (yaw in the turn entry) | "full"


def design_axis(
    linear,
    axis: str,
    max_deflection_deg: float,
    spec: DesignSpec,
    roll: AxisDesign | None = None,
    given: tuple[float, float, float] | None = None,
) -> AxisDesign:
    """Design one rate loop; raises :class:`SynthError` when the axis cannot be designed.

    ``roll``: the designed roll loop; with it, yaw is designed and checked in the coordinated
    turn entry (:func:`synth.scenario.turn_entry`), without it on its own.  ``given``: gains
    ``(kp_rad, ki_rad, ff_rad)`` to check instead of designing (e.g. gains designed from
    another model: ``limited_by = "given"``)."""
    warn: list[str] = []
    ax = _axis_context(linear, axis, max_deflection_deg, spec, roll, warn)
    corner_evals = None  # the law's evaluation of its design on every corner, if it has one
    if given is not None:
        kp, ki, beta = given[0], given[1], given[2] / ax.F
        limited_by = "given"
    elif spec.law == "robust":
        grids = (
            {"betas": _law.YAW_BETA_GRID, "kp_grid": _law.YAW_KP_GRID, "ki_grid": _law.YAW_KI_GRID}
            if ax.model == "coordinated"
            else {}
        )
        d = _law.design(ax.scn, spec.nominal, spec.uncertainty.corners(), ax.targets, **grids)
        kp, ki, beta, limited_by = d.kp, d.ki, d.beta, d.limited_by
        corner_evals = list(d.corner_evaluations) or None
    else:
        at = _gmvc.autotune(ax.scn.plant(spec.nominal), ax.scn.loop, ax.limit, axis)
        kp, ki, beta = at.P * ax.limit, at.I * ax.limit, at.FF * ax.limit / ax.F
        limited_by = "px4-autotune"
        if not at.sane:
            warn.append(
                f"PX4 autotune would reject these gains (P {at.P:.3g}, I {at.I:.3g}, "
                f"FF {at.FF:.3g}: its gate is 0 < P < 4, I < 10, FF < 2)"
            )
    return _check(ax, kp, ki, beta, limited_by, warn, corner_evals)


def _axis_context(linear, axis, max_deflection_deg, spec, roll, warn: list[str]) -> _Axis:
    """The :class:`_Axis` of one loop (the reference step reduced to what the surface can hold
    in steady state, with a warning in ``warn``); raises :class:`SynthError`."""
    aspec = spec.axes[axis]
    plant = reduced_plant(linear, axis)
    if not (max_deflection_deg and max_deflection_deg > 0):
        raise SynthError(f"{axis}: max deflection of the {AXIS_INPUT[axis]} must be > 0 deg")
    limit = math.radians(max_deflection_deg)
    F = 1.0 / plant.ff_gain
    requested = math.radians(aspec.step_deg_s)
    command = requested
    steady = F * requested
    if steady > STEADY_HEADROOM * limit:
        command = STEADY_HEADROOM * limit / F
        warn.append(
            f"the {aspec.step_deg_s:g} deg/s reference step needs {math.degrees(steady):.1f} deg "
            f"of {plant.control_input} in steady state (limit {max_deflection_deg:g} deg): "
            f"designed for {math.degrees(command):.1f} deg/s ({STEADY_HEADROOM:.0%} of the limit)"
        )
    Ts = spec.sample_time
    if axis == "yaw" and roll is not None:
        roll_gains = (roll.ff_rad, roll.kp_rad, roll.ki_rad)
        scn = _scn.turn_entry(linear, roll_gains, F, command, roll.command, limit, Ts)
        model = "coordinated"
    else:
        if axis == "yaw":
            warn.append(
                "no roll loop: yaw designed and checked alone (a yaw-rate step on its "
                "own ends in a flat turn)"
            )
        scn = _scn.single_loop(linear, axis, F, command, limit, Ts)
        model = "full"
    targets = _law.Targets(max_crossover=aspec.wn if aspec.wn is not None else math.inf)
    return _Axis(
        linear,
        axis,
        plant,
        scn,
        spec,
        targets,
        F,
        limit,
        float(max_deflection_deg),
        command,
        requested,
        model,
    )


def _check(ax: _Axis, kp, ki, beta, limited_by, warn, corner_evals=None) -> AxisDesign:
    """Nominal, robust and disturbance checks of the chosen gains; the :class:`AxisDesign`."""
    spec, scn, plant = ax.spec, ax.scn, ax.plant
    nominal, corners = spec.nominal, spec.uncertainty.corners()
    Ts = spec.sample_time
    ff = beta * ax.F
    ev_nom = scn.evaluate(nominal, [kp], [ki], [beta])
    if corner_evals is None:
        corner_evals = scn.evaluate_many(corners, [kp], [ki], [beta]) if corners else []
    t, rate, sp, surf, drate, dsurf, poles_z, states = scn.responses(nominal, kp, ki, beta)
    sign = plant.sign
    target = float(sp[-1]) if ax.model == "coordinated" else ax.command
    full = _step(t, rate, sp, surf, "full", target, sign)
    if ax.model == "coordinated":  # the yaw loop's own overshoot (synth.scenario.turn_overshoot)
        os_turn = float(_scn.turn_overshoot(rate[None], sp[None], np.array([target]))[0])
        full = replace(full, overshoot=os_turn)
    tr, rr, spr, sr = _reduced_response(ax.linear, ax.axis, kp, ki, ff, ax.command, spec, ax.limit)
    reduced = _step(tr, rr, spr, sr, "reduced", ax.command, sign)
    poles_s = _continuous(poles_z, Ts)
    stable = bool(_scn.rate_loop_stable(poles_z[None], Ts)[0])
    w_gc = _one(ev_nom.w_gc)
    wn, zeta = _loop_mode(poles_s, w_gc)
    robust = _robust_block(ax, corners, corner_evals, kp, ki, beta)
    disturbance = {
        "moment_fraction": _scn.DISTURBANCE_FRACTION,
        "peak_rate_deg_s": math.degrees(float(np.abs(drate).max())),
        "recovery_s": _one(ev_nom.dist_recovery),
        "peak_deflection_deg": math.degrees(float(np.abs(dsurf).max())),
        "t": t,
        "rate": drate,
        "deflection": sign * dsurf,
    }
    m_gm = min(_one(ev_nom.gm_db), -_one(ev_nom.gr_db))
    m_pm = _one(ev_nom.pm_deg)
    notes = _target_notes(ax, stable, m_pm, m_gm, full, kp, robust, len(corners))
    if notes:
        warn.append(
            "targets missed: " + "; ".join(notes) + ": do not fly these gains untested; "
            "narrow [design.uncertainty] if servo and model are known better"
        )
    P, I, FFn = kp / ax.limit, ki / ax.limit, ff / ax.limit
    imax = float(min(1.0, max(0.05, (1.0 - beta) * ax.F * ax.requested / ax.limit + TRIM_BUDGET)))
    warn += _range_warnings(ax.axis, P, I, FFn, imax)
    yaw_extra = (
        _turn_extra(scn, nominal, kp, ki, beta, states, sp, rate, surf, poles_z, spec, ax.linear)
        if ax.model == "coordinated"
        else {}
    )
    trade = _trade(scn, nominal, kp, ki, beta)
    return AxisDesign(
        axis=ax.axis,
        control_input=plant.control_input,
        wn=wn,
        zeta=zeta,
        wn_mode="auto" if spec.axes[ax.axis].wn is None else "fixed",
        limited_by=limited_by,
        P=float(P),
        I=float(I),
        FF=float(FFn),
        kp_rad=float(kp),
        ki_rad=float(ki),
        ff_rad=float(ff),
        max_deflection_deg=ax.limit_deg,
        command=float(ax.command),
        reduced=reduced,
        full=full,
        gain_margin_db=m_gm,
        phase_margin_deg=m_pm,
        trade_wn=trade[0],
        trade_peak_deg=trade[1],
        warnings=tuple(warn),
        sign=plant.sign,
        command_requested=float(ax.requested),
        wn_min=math.nan,
        wn_max=math.pi / (10.0 * Ts),
        gain_crossover=w_gc,
        gain_reduction_margin_db=_one(ev_nom.gr_db),
        stable_full=stable,
        targets_met=not notes,
        target_notes=tuple(notes),
        trade_phase_margin_deg=trade[2],
        trade_model=ax.model,
        poles={"full": poles_s},
        coordinated=yaw_extra,
        law=spec.law,
        beta=float(beta),
        imax=imax,
        robust=robust,
        disturbance=disturbance,
    )


def _robust_block(ax: _Axis, corners, evs, kp, ki, beta) -> dict:
    """The JSON ``robust`` block: the design on every corner (worst margins and overshoot, the
    worst corner, how many fail) and the two corner responses drawn behind the nominal."""
    t = ax.targets
    pm = np.array([_one(e.pm_deg) for e in evs]) if evs else np.array([math.inf])
    gm = (
        np.array([min(_one(e.gm_db), -_one(e.gr_db)) for e in evs]) if evs else np.array([math.inf])
    )
    os_ = np.array([e.overshoot[0, 0] for e in evs]) if evs else np.array([0.0])
    st = np.array([bool(e.stable[0]) for e in evs]) if evs else np.array([True])
    bad = (~st) | (pm < t.robust_pm_deg) | (gm < t.robust_gm_db) | (os_ > t.robust_overshoot)
    score = np.where(~st, 1e9, 0.0) + np.maximum(0, t.robust_pm_deg - pm) / 35.0
    score = score + np.maximum(0, t.robust_gm_db - gm) / 5.0
    score = score + np.maximum(0, os_ - t.robust_overshoot) / 30.0
    iw = int(np.argmax(score)) if bad.any() else int(np.argmin(pm))
    envelope = []
    if corners:
        # the responses drawn behind the nominal: the corners of worst overshoot and worst PM
        # (two distinct corners: if one corner is worst on both, the runner-up in overshoot)
        order = [int(i) for i in np.argsort(-os_)]
        pick = [order[0], int(np.argmin(pm))]
        if pick[1] == pick[0]:
            pick[1] = order[1] if len(order) > 1 else order[0]
        for i in pick:
            tc, rc, _, sc_, *_ = ax.scn.responses(corners[i], kp, ki, beta)
            deflection = ax.plant.sign * sc_
            envelope.append(
                {"corner": corners[i].label(), "t": tc, "rate": rc, "deflection": deflection}
            )
    return {
        "corners": len(corners),
        "worst_pm_deg": float(pm.min()),
        "worst_gm_db": float(gm.min()),
        "worst_overshoot": float(os_.max()),
        "worst_corner": corners[iw].label() if corners else "",
        "worst_corner_factors": corners[iw].to_json() if corners else {},
        "all_stable": bool(st.all()),
        "met": not bad.any(),
        "failing_corners": int(bad.sum()),
        "envelope": envelope,
    }


def _target_notes(ax: _Axis, stable, m_pm, m_gm, full, kp, robust, n_corners) -> list[str]:
    """One line per missed target (nominal at full time resolution, then the robust block)."""
    t = ax.targets
    notes = []
    if not stable:
        notes.append("closed loop unstable (nominal)")
    if m_pm < t.pm_deg:
        notes.append(f"phase margin {m_pm:.0f} deg < {t.pm_deg:g} deg")
    if m_gm < t.gm_db:
        notes.append(f"gain margin {m_gm:.1f} dB < {t.gm_db:g} dB")
    if full.overshoot > t.overshoot + 0.5:  # 0.5 points: reported at full resolution
        notes.append(f"overshoot {full.overshoot:.0f} % > {t.overshoot:g} %")
    if full.peak_deflection_deg > ax.limit_deg * 1.01:
        notes.append(
            f"peak {ax.plant.control_input} {full.peak_deflection_deg:.1f} deg > limit "
            f"{ax.limit_deg:g} deg"
        )
    if not kp > 0:
        notes.append("P is not positive")
    if not robust["met"]:
        notes.append(
            f"robust targets missed on {robust['failing_corners']} of {n_corners} corners "
            f"(worst: PM {robust['worst_pm_deg']:.0f} deg, GM {robust['worst_gm_db']:.1f} dB, "
            f"overshoot {robust['worst_overshoot']:.0f} % at {robust['worst_corner']})"
        )
    return notes


def _one(x) -> float:
    """The single value of a one-candidate evaluation array ((1,) or (1, 1))."""
    return float(np.ravel(x)[0])


def _range_warnings(axis: str, P: float, I: float, FF: float, imax: float) -> list[str]:
    """Gains outside PX4's or ArduPilot's documented ranges, with what to check."""
    from synth.units import px4_to_ardupilot

    out = []
    for name, v in (("P", P), ("I", I), ("FF", FF), ("IMAX", imax)):
        lo, hi = PX4_RANGES[name]
        if not lo <= v <= hi:
            out.append(f"PX4 {name} = {v:.3g} is outside its range {lo:g}..{hi:g}")
    ap = {"P": px4_to_ardupilot(P), "I": px4_to_ardupilot(I), "FF": px4_to_ardupilot(FF)}
    from synth.export import AP_PREFIX

    for name, v in ap.items():
        lo, hi = ARDUPILOT_RANGES[axis][name]
        if not lo <= v <= hi:
            out.append(
                f"ArduPilot {AP_PREFIX[axis]}_{name} = {v:.3g} is outside its documented tuning "
                f"range {lo:g}..{hi:g}: fine for this law, but check that SCALING_SPEED is the "
                "trim airspeed before flying"
            )
    return out


def _trade(scn, nominal, kp, ki, beta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The trade curve the GUI and report draw: the integral gain scaled x0.25..4 at the chosen
    P and feed-forward, as crossover [rad/s] vs peak deflection [deg] and phase margin [deg]."""
    scale = np.geomspace(0.25, 4.0, 9)
    e = scn.evaluate(nominal, np.full(scale.size, kp), ki * scale, [beta])
    w, pm = np.ravel(e.w_gc), np.ravel(e.pm_deg)  # (nc,) or (1, nc) (yaw)
    order = np.argsort(w)
    return w[order], np.degrees(e.peak_deflection[0])[order], pm[order]


def _turn_extra(scn, nominal, kp, ki, beta, states, sp, rate, surf, poles_z, spec, linear):
    """What the coordinated turn entry shows beyond the step metrics (yaw)."""
    V = float(linear.airspeed)
    phi_end = float(states[-1, 3])
    beta_ss = states[:, 0] / V
    _, _, _, _, _, _, _, states_off = scn.responses(nominal, 1e-12, 0.0, 0.0)
    single = _scn.single_loop(
        linear, "yaw", float(scn.ff[1]), scn.command, scn.limit, spec.sample_time
    )
    m1 = single.loop_margins(nominal, np.array([kp]), np.array([ki]))
    lat = np.linalg.eigvals(np.asarray(linear.lat_arrays.A, float))
    osc = lat[np.abs(lat.imag) > 1e-6]
    dr_open = osc[np.argmax(np.abs(osc))] if osc.size else None
    dr_closed = _dutch_roll_closed(scn, nominal, kp, ki, beta, spec.sample_time)
    kr = scn.turn_gain
    return {
        "bank_deg": math.degrees(phi_end),
        "turn_rate_deg_s": math.degrees(kr * phi_end),
        "turn_rate_ratio": float(rate[-1] / (kr * phi_end)) if phi_end else math.nan,
        "peak_rudder_deg": math.degrees(float(np.abs(surf).max())),
        "peak_sideslip_deg": math.degrees(float(np.abs(beta_ss).max())),
        "peak_sideslip_yaw_off_deg": math.degrees(float(np.abs(states_off[:, 0] / V).max())),
        "single_loop_gain_margin_db": float(min(m1["gm_db"][0], -m1["gr_db"][0])),
        "single_loop_phase_margin_deg": float(m1["pm_deg"][0]),
        "dutch_roll_zeta_open": _zeta(dr_open),
        "dutch_roll_zeta_closed": _zeta(dr_closed),
        "dutch_roll_wn_open": abs(dr_open) if dr_open is not None else math.nan,
        "dutch_roll_wn_closed": abs(dr_closed) if dr_closed is not None else math.nan,
        "g_over_v": G0 / V,
    }


def _dutch_roll_closed(scn, nominal, kp, ki, beta, Ts: float):
    """The closed-loop Dutch roll: the mode in which the sideslip ``v`` and the yaw rate ``r``
    have the largest participation factors (unit-free; a real pole when the damper over-damps
    it), as a continuous-time eigenvalue [1/s]."""
    cl = scn.closed(nominal, [kp], [ki], beta * float(scn.ff[scn.loop]))
    lam, V = np.linalg.eig(cl.A[0])
    W = np.linalg.inv(V)
    part = np.abs(V * W.T)  # part[state, mode]
    part = part / np.maximum(part.sum(axis=0, keepdims=True), 1e-300)
    keep = np.abs(lam) > 1e-6  # the delay line's poles at the origin are not modes
    score = np.where(keep, part[0] + part[2], -1.0)
    return complex(np.log(complex(lam[int(np.argmax(score))])) / Ts)


def _zeta(lam) -> float:
    return float(-lam.real / abs(lam)) if lam is not None else math.nan


def synthesize(
    linear,
    max_deflection_deg: dict[str, float],
    design: dict | None = None,
    airspeed: float | None = None,
    given: dict[str, tuple[float, float, float]] | None = None,
) -> SynthResult:
    """Rate-loop gains for every axis that can be designed.

    ``linear``: :class:`aero.result.LinearModel`; ``max_deflection_deg``: control input ->
    deflection at ``|u| = 1`` [deg]; ``design``: the assembly's ``[design]`` table (None:
    defaults); ``airspeed`` [m/s]: the trim airspeed (default ``linear.airspeed``).  An axis that
    cannot be designed is recorded in ``errors[axis]``; the others are still designed.
    ``given``: per axis ``(kp_rad, ki_rad, ff_rad)`` to check on this model instead of designing.
    """
    spec = DesignSpec.from_dict(design)
    axes: dict[str, AxisDesign] = {}
    errors: dict[str, str] = {}
    # small matrices: BLAS threads only add contention (and the GUI worker runs beside others)
    use_blas_threads()  # one BLAS thread, set once per process (aero.blas: why)
    for axis in AXES:
        try:
            limit = max_deflection_deg.get(AXIS_INPUT[axis], 0.0)
            roll = axes.get("roll") if axis == "yaw" else None
            if roll is not None and "rudder" not in tuple(linear.lat_inputs):
                roll = None  # design_axis raises the missing-rudder error
            axes[axis] = design_axis(linear, axis, limit, spec, roll, (given or {}).get(axis))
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
        law=spec.law,
        uncertainty=spec.uncertainty,
    )


def synthesize_result(aero, design: dict | None = None) -> SynthResult:
    """:func:`synthesize` on an :class:`aero.result.AeroResult` (its linear model, deflection
    limits and airspeed)."""
    return synthesize(aero.linear, dict(aero.max_deflection_deg), design, aero.airspeed)
