"""Result types of the rate-loop synthesis (units: SI inside; PX4 units where named)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

AXES: tuple[str, ...] = ("roll", "pitch", "yaw")


@dataclass(frozen=True)
class StepResponse:
    """A closed-loop response to a reference rate step of ``command`` [rad/s]."""

    model: str  # "reduced" | "full"
    t: np.ndarray  # s
    rate_cmd: np.ndarray  # rad/s
    rate: np.ndarray  # rad/s
    deflection: np.ndarray  # rad, of the axis' control input
    rise_time: float  # s (10-90 %)
    overshoot: float  # %
    settling_time: float  # s (2 %)
    peak_deflection_deg: float


@dataclass(frozen=True)
class AxisDesign:
    """PI + feed-forward rate loop of one axis."""

    axis: str  # "roll" | "pitch" | "yaw"
    control_input: str  # "aileron" | "elevator" | "rudder"
    wn: float  # rad/s, target closed-loop natural frequency
    zeta: float
    wn_mode: str  # "auto" | "fixed"
    # "deflection" (peak deflection = limit) | "actuator" (margins with the actuator lag and the
    # sample delay) | "sample_rate" (wn <= pi / (10 Ts)) | "feasibility" (lowest wn with
    # positive gains) | "dutch_roll" (yaw, coordinated turn: wn = YAW_WN_RATIO x the P-only
    # damper frequency, synth.design) | "damping" (yaw: the closed-loop Dutch-roll damping floor
    # caps that ratio) | "fixed" (wn from [design])
    limited_by: str
    P: float  # PX4 units: normalised output per rad/s
    I: float  # per rad
    FF: float  # per rad/s
    kp_rad: float  # rad of deflection per rad/s
    ki_rad: float  # rad of deflection per rad
    ff_rad: float  # rad of deflection per rad/s
    max_deflection_deg: float
    command: float  # rad/s, reference step used for the bandwidth choice
    reduced: StepResponse
    full: StepResponse
    gain_margin_db: float
    phase_margin_deg: float
    trade_wn: np.ndarray  # rad/s, the peak-deflection vs wn curve
    trade_peak_deg: np.ndarray  # deg (nan where the placement is infeasible or unstable)
    warnings: tuple[str, ...] = ()
    # --- added by the synthesis (defaults keep the contract's constructor valid) ---
    sign: float = 1.0  # control input = sign * torque-convention deflection
    command_requested: float = float("nan")  # rad/s, the [design] step (command may be smaller)
    wn_min: float = float("nan")  # rad/s, lowest wn with positive gains (feasibility bound)
    wn_max: float = float("nan")  # rad/s, hard cap pi / (10 Ts)
    third_pole: float | None = None  # 1/s, s = -third_pole (second-order plants)
    gain_margin_reduced_db: float = float("nan")
    phase_margin_reduced_deg: float = float("nan")
    gain_crossover: float = float("nan")  # rad/s, full model
    gain_reduction_margin_db: float = float("-inf")  # full model, open-loop unstable plants
    stable_full: bool = True
    targets_met: bool = True
    target_notes: tuple[str, ...] = ()  # why a target is missed
    trade_phase_margin_deg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    trade_model: str = "reduced"  # the model the trade curve (and the wn choice) used
    poles: dict[str, np.ndarray] = field(default_factory=dict)  # "target" | "reduced" | "full"
    # yaw with the roll loop designed: the coordinated turn entry (synth.scenario) that
    # ``full`` then shows, its numbers and the Dutch-roll damping (empty otherwise)
    coordinated: dict[str, Any] = field(default_factory=dict)
    law: str = "robust"  # "robust" | "px4-autotune" (synth.design)
    beta: float = 1.0  # FF as a fraction of the inverse steady-state gain
    imax: float = float("nan")  # PX4 FW_xR_IMAX (normalised output)
    # every corner of the uncertainty box: corners, worst_pm_deg, worst_gm_db,
    # worst_overshoot, worst_corner, met, envelope (worst corners' responses for plots)
    robust: dict[str, Any] = field(default_factory=dict)
    # step disturbance moment: moment_fraction, peak_rate_deg_s, recovery_s, t, rate, deflection
    disturbance: dict[str, Any] = field(default_factory=dict)

    @property
    def limit_rad(self) -> float:
        """``max_deflection`` [rad]."""
        return float(np.radians(self.max_deflection_deg))


@dataclass(frozen=True)
class SynthResult:
    """Gains of the three rate loops plus what was assumed."""

    axes: dict[str, AxisDesign]  # available axes only
    actuator_tau: float  # s
    sample_time: float  # s
    airspeed: float  # m/s, the trim airspeed the gains are valid at
    errors: dict[str, str] = field(default_factory=dict)  # axis -> why it could not be designed
    warnings: tuple[str, ...] = ()
    law: str = "robust"
    uncertainty: Any = None  # synth.uncertainty.Uncertainty

    def to_json(self) -> dict[str, Any]:
        """The ``gains``, ``step`` and ``margins`` blocks of ``analyze --json``."""
        gains = {name: _gains_json(a) for name, a in self.axes.items()}
        step = {name: _step_json(a) for name, a in self.axes.items()}
        margins = {name: _margins_json(a) for name, a in self.axes.items()}
        design = {
            "law": self.law,
            "actuator_tau": self.actuator_tau,
            "sample_time": self.sample_time,
        }
        if self.uncertainty is not None:
            design["uncertainty"] = self.uncertainty.to_json()
        return {
            "gains": gains,
            "step": step,
            "margins": margins,
            "synth_errors": self.errors,
            "design": design,
        }


def json_float(x) -> float | None:
    """A JSON number: inf / nan (never crossed, undefined) and None -> None."""
    return float(x) if x is not None and np.isfinite(x) else None


def _gains_json(a: AxisDesign) -> dict[str, Any]:
    """One axis' ``gains`` block."""
    out = {
        "wn": a.wn,
        "zeta": a.zeta,
        "P": a.P,
        "I": a.I,
        "FF": a.FF,
        "kp_rad": a.kp_rad,
        "ki_rad": a.ki_rad,
        "ff_rad": a.ff_rad,
        "limited_by": a.limited_by,
        "wn_mode": a.wn_mode,
        "control_input": a.control_input,
        "max_deflection_deg": a.max_deflection_deg,
        "step_deg_s": float(np.degrees(a.command)),
        "targets_met": a.targets_met,
        "law": a.law,
        "beta": a.beta,
        "IMAX": a.imax,
    }
    if a.coordinated:  # yaw in the coordinated turn entry (roll loop closed; synth.scenario)
        out["design_model"] = a.trade_model
    return out


def _step_json(a: AxisDesign) -> dict[str, Any]:
    """One axis' ``step`` block: per model, the contract's flat keys (the full model), the
    disturbance and, for yaw in the turn entry, the turn's numbers."""
    out: dict[str, Any] = {
        m.model: {
            "rise_time": json_float(m.rise_time),
            "overshoot": json_float(m.overshoot),
            "settling_time": json_float(m.settling_time),
            "peak_deflection_deg": json_float(m.peak_deflection_deg),
            "model": m.model,
        }
        for m in (a.reduced, a.full)
    }
    out.update(dict(out["full"].items()))
    keys = ("moment_fraction", "peak_rate_deg_s", "recovery_s", "peak_deflection_deg")
    out["disturbance"] = {k: json_float(a.disturbance[k]) for k in keys if k in a.disturbance}
    c = a.coordinated
    if c:
        out["scenario"] = "coordinated_turn_entry"
        out["coordinated_turn"] = {
            k: json_float(v)
            for k, v in c.items()
            if isinstance(v, float) and not k.startswith(("single_loop", "dutch_roll"))
        }
    return out


_ROBUST_KEYS = (
    "corners",
    "worst_pm_deg",
    "worst_gm_db",
    "worst_overshoot",
    "worst_corner",
    "worst_corner_factors",
    "all_stable",
    "met",
    "failing_corners",
)


def _margins_json(a: AxisDesign) -> dict[str, Any]:
    """One axis' ``margins`` block (full model; the robust block; yaw's single-loop margins
    and Dutch roll)."""
    rb = a.robust
    out: dict[str, Any] = {
        "gain_margin_db": json_float(a.gain_margin_db),
        "phase_margin_deg": json_float(a.phase_margin_deg),
        "reduced": {
            "gain_margin_db": json_float(a.gain_margin_reduced_db),
            "phase_margin_deg": json_float(a.phase_margin_reduced_deg),
        },
        "gain_reduction_margin_db": json_float(a.gain_reduction_margin_db),
        "stable": a.stable_full,
        "robust": {
            k: (json_float(rb[k]) if isinstance(rb[k], float) else rb[k])
            for k in _ROBUST_KEYS
            if k in rb
        },
        "targets_met": a.targets_met,
        "target_notes": list(a.target_notes),
    }
    c = a.coordinated
    if c:
        out["single_loop"] = {  # yaw loop alone, aileron fixed
            "gain_margin_db": json_float(c["single_loop_gain_margin_db"]),
            "phase_margin_deg": json_float(c["single_loop_phase_margin_deg"]),
        }
        out["dutch_roll"] = {
            "zeta_open": json_float(c["dutch_roll_zeta_open"]),
            "zeta_closed": json_float(c["dutch_roll_zeta_closed"]),
            "wn_open": json_float(c["dutch_roll_wn_open"]),
            "wn_closed": json_float(c["dutch_roll_wn_closed"]),
        }
    return out


def flatten(x: Any, prefix: str = "", out: dict | None = None) -> dict[str, Any]:
    """Every leaf of a (nested) result, keyed by its path: numbers as arrays, strings / flags /
    None as they are.  For comparing two results number by number (tests, benchmarks)."""
    out = {} if out is None else out
    if dataclasses.is_dataclass(x):
        for f in dataclasses.fields(x):
            flatten(getattr(x, f.name), f"{prefix}.{f.name}", out)
    elif isinstance(x, dict):
        for k, v in x.items():
            flatten(v, f"{prefix}[{k}]", out)
    elif isinstance(x, (tuple, list)) and not all(isinstance(v, (int, float)) for v in x):
        for i, v in enumerate(x):
            flatten(v, f"{prefix}[{i}]", out)
    elif x is None or isinstance(x, (str, bool)):
        out[prefix] = x
    else:
        out[prefix] = np.asarray(x)
    return out
