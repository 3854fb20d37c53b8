"""Result types of the rate-loop synthesis (units: SI inside; PX4 units where named)."""

from __future__ import annotations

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
    limited_by: str  # "deflection" | "actuator" | "fixed"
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
    trade_peak_deg: np.ndarray  # deg
    warnings: tuple[str, ...] = ()


@dataclass(frozen=True)
class SynthResult:
    """Gains of the three rate loops plus what was assumed."""

    axes: dict[str, AxisDesign]  # available axes only
    actuator_tau: float  # s
    sample_time: float  # s
    airspeed: float  # m/s, the trim airspeed the gains are valid at
    errors: dict[str, str] = field(default_factory=dict)  # axis -> why it could not be designed
    warnings: tuple[str, ...] = ()

    def to_json(self) -> dict[str, Any]:
        """The ``gains``, ``step`` and ``margins`` blocks of ``analyze --json``."""
        gains, step, margins = {}, {}, {}
        for name, a in self.axes.items():
            gains[name] = {
                "wn": a.wn,
                "zeta": a.zeta,
                "P": a.P,
                "I": a.I,
                "FF": a.FF,
                "kp_rad": a.kp_rad,
                "ki_rad": a.ki_rad,
                "ff_rad": a.ff_rad,
                "limited_by": a.limited_by,
            }
            step[name] = {
                m.model: {
                    "rise_time": m.rise_time,
                    "overshoot": m.overshoot,
                    "settling_time": m.settling_time,
                    "peak_deflection_deg": m.peak_deflection_deg,
                    "model": m.model,
                }
                for m in (a.reduced, a.full)
            }
            # the contract's flat keys report the full model
            step[name].update({k: v for k, v in step[name]["full"].items()})
            margins[name] = {
                "gain_margin_db": a.gain_margin_db,
                "phase_margin_deg": a.phase_margin_deg,
            }
        return {"gains": gains, "step": step, "margins": margins, "synth_errors": self.errors}
