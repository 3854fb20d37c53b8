"""Fly the designed gains in JSBSim: the exported 6-DOF model, PX4's controllers, turbulence.

``fly(pipe, ...)`` exports the pipeline's aircraft (:func:`aero.jsbsim_model.write_jsbsim`),
loads it in JSBSim, trims it with JSBSim's own trim (``simulation/do_simple_trim``), and flies
the maneuvers at 250 Hz with :class:`synth.px4_controller.PX4RateController` on the gains of the
PX4 parameter file the synthesis exports (:func:`synth.export.px4_params_text`, parsed back, so
the printed values are the ones flown):

* ``roll_step`` / ``pitch_step``: PX4's acro mode -- a rate step of the synthesis' reference
  size (times ``amplitude``) on one axis, the other rate loop holding zero, yaw torque 0
  (``FW_ACRO_YAW_EN = 0``): the scenario of the linear full-model steps (``AxisDesign.full``).
* ``yaw_turn``: the synthesis' coordinated turn entry (:mod:`synth.lateral`): the roll
  reference rate held until the bank of the yaw reference turn, the yaw-rate set-point from
  PX4's turn coordination, the pitch attitude loop holding the trim pitch.
* ``doublets``: roll, then pitch, then yaw rate doublets (1 s each way) of the reference sizes.
* turbulence: JSBSim's MIL-F-8785C Dryden model (``atmosphere/turb-type`` 3) at the issue's
  light / moderate / severe settings, wings level under the attitude loop.

JSBSim's trim result (``fcs/*-trim-cmd-norm``) becomes the controller's trim (PX4's
``TRIM_ROLL/PITCH/YAW``), added before the output clip as PX4 does; the integrator's
saturation flags are PX4's allocator's: the output clip, or any surface at its travel
(:meth:`Simulator.unallocated`).  Metrics compare the
rate perturbation from trim with the linear prediction over the same time window.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from geometry.errors import StripsynthError

DT = 1.0 / 250.0
FT = 0.3048
MANEUVERS = ("roll_step", "pitch_step", "yaw_turn", "doublets")
#: atmosphere/turbulence/milspec: (windspeed_at_20ft_AGL [ft/s], severity) -- JSBSim's table of
#: MIL-F-8785C figures 7 and 9 (FGWinds.h).
TURBULENCE = {"light": (25.0, 3), "moderate": (50.0, 4), "severe": (75.0, 6)}
TURB_MILSPEC = 3  # FGWinds::ttMilspec
AT_LIMIT_DEG = 0.05  # a surface within this of its travel limit counts as at the limit
AXIS_INDEX = {"roll": 0, "pitch": 1, "yaw": 2}


class FlightError(StripsynthError):
    """JSBSim rejected the model, or its trim failed (one line)."""


@contextlib.contextmanager
def _captured_output():
    """Keep the engine's banner and XML messages off stdout / stderr: the C++ streams at the
    file-descriptor level, and Python's ``sys.stdout`` / ``sys.stderr`` too (JSBSim's Python
    module may write through them).  Yields a callable returning what was written."""
    import io

    buf = tempfile.TemporaryFile(mode="w+b")
    text = io.StringIO()
    saved = [os.dup(1), os.dup(2)]
    try:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(AttributeError, ValueError, OSError):
                stream.flush()
        for fd in (1, 2):
            os.dup2(buf.fileno(), fd)
        with contextlib.redirect_stdout(text), contextlib.redirect_stderr(text):
            yield lambda: (buf.seek(0), buf.read().decode("utf-8", "replace"))[1] + text.getvalue()
    finally:
        for fd, s in zip((1, 2), saved, strict=True):
            os.dup2(s, fd)
            os.close(s)
        buf.close()


def _first_line(text: str) -> str:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    keep = [ln for ln in lines if not ln.startswith(("JSBSim", "[JSBSim", "Engine ", "Thruster"))]
    return " ".join(keep[:2]) if keep else (lines[-1] if lines else "")


@dataclass(frozen=True)
class JSBSimTrim:
    """JSBSim's own trim next to ours."""

    alpha_deg: float
    elevator_deg: float  # effective pitch input [deg] (our sign: trailing edges down +)
    throttle: float
    theta_deg: float
    airspeed: float  # m/s
    altitude: float  # m
    ours_alpha_deg: float
    ours_elevator_deg: float
    mass: float  # kg, as JSBSim holds it
    inertia: np.ndarray  # (3,3) kg m^2, body axes, as JSBSim holds it

    def to_json(self) -> dict[str, Any]:
        return {
            "alpha_deg": self.alpha_deg,
            "elevator_deg": self.elevator_deg,
            "throttle": self.throttle,
            "theta_deg": self.theta_deg,
            "airspeed": self.airspeed,
            "altitude": self.altitude,
            "ours_alpha_deg": self.ours_alpha_deg,
            "ours_elevator_deg": self.ours_elevator_deg,
        }


@dataclass(frozen=True)
class History:
    """Time histories of one run, SI and radians (``surfaces`` [rad] by actuator name)."""

    name: str
    t: np.ndarray
    rate: np.ndarray  # (n,3) body p q r [rad/s]
    rate_sp: np.ndarray  # (n,3)
    attitude: np.ndarray  # (n,3) phi theta psi [rad]
    airspeed: np.ndarray  # m/s
    altitude: np.ndarray  # m
    alpha: np.ndarray  # rad
    beta: np.ndarray  # rad
    torque: np.ndarray  # (n,3) PX4 torque set-point [-1, 1]
    surfaces: dict[str, np.ndarray]
    limits_deg: dict[str, float]

    def saturated_time(self) -> float:
        """Seconds with at least one surface at its travel limit."""
        at = np.zeros(self.t.size, bool)
        for k, v in self.surfaces.items():
            at |= np.abs(np.degrees(v)) >= self.limits_deg[k] - AT_LIMIT_DEG
        return float(at.sum() * DT)

    def max_deflection_deg(self) -> float:
        return max(
            (float(np.degrees(np.abs(v)).max()) for v in self.surfaces.values()), default=0.0
        )

    def csv_text(self) -> str:
        cols = (
            "t_s p_deg_s q_deg_s r_deg_s p_sp_deg_s q_sp_deg_s r_sp_deg_s phi_deg theta_deg "
            "psi_deg airspeed_m_s altitude_m alpha_deg beta_deg u_roll u_pitch u_yaw"
        ).split()
        cols += [f"{k}_deg" for k in self.surfaces]
        data = np.column_stack(
            [
                self.t,
                np.degrees(self.rate),
                np.degrees(self.rate_sp),
                np.degrees(self.attitude),
                self.airspeed,
                self.altitude,
                np.degrees(self.alpha),
                np.degrees(self.beta),
                self.torque,
            ]
            + [np.degrees(v) for v in self.surfaces.values()]
        )
        lines = [",".join(cols)] + [",".join(f"{x:.6g}" for x in row) for row in data]
        return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class StepMetrics:
    """Nonlinear (JSBSim) vs linear full-model step of one axis."""

    axis: str
    command: float  # rad/s, the step flown
    peak_nonlinear: float  # rad/s (perturbation from trim)
    peak_linear: float
    rise_nonlinear: float  # s, 10-90 %
    rise_linear: float
    overshoot_nonlinear: float  # %
    overshoot_linear: float
    max_deflection_deg: float  # largest surface deflection from zero during the run

    def to_json(self) -> dict[str, Any]:
        from synth.result import json_float

        return {
            "axis": self.axis,
            "command_deg_s": math.degrees(self.command),
            "peak_nonlinear": json_float(math.degrees(self.peak_nonlinear)),
            "peak_linear": json_float(math.degrees(self.peak_linear)),
            "rise_nonlinear": json_float(self.rise_nonlinear),
            "rise_linear": json_float(self.rise_linear),
            "overshoot_nonlinear": json_float(self.overshoot_nonlinear),
            "overshoot_linear": json_float(self.overshoot_linear),
            "max_deflection_deg": self.max_deflection_deg,
            "units": "peaks deg/s, rise s, overshoot %",
        }


@dataclass(frozen=True)
class FlightReport:
    """Everything ``stripsynth fly`` produces."""

    trim: JSBSimTrim
    steps: dict[str, StepMetrics]  # roll_step | pitch_step | yaw_turn
    doublets: dict[str, float] = field(default_factory=dict)
    turbulence: dict[str, Any] = field(default_factory=dict)
    histories: dict[str, History] = field(default_factory=dict)
    wall_s: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        man: dict[str, Any] = {k: m.to_json() for k, m in self.steps.items()}
        if self.doublets:
            man["doublets"] = dict(self.doublets)
        doc = {"maneuvers": man, "trim": self.trim.to_json()}
        if self.turbulence:
            doc["turbulence"] = dict(self.turbulence)
        return doc


def px4_params(pipe) -> dict[str, float]:
    """The PX4 parameters exactly as ``stripsynth export --px4`` prints them, parsed back.

    Parameters
    ----------
    pipe : PipelineResult
        A pipeline result with aero and gains (:func:`app.pipeline.run_pipeline`).

    Returns
    -------
    dict of str to float
        PX4 parameter name -> value (PX4's units).
    """
    from synth.export import Provenance, parse_px4, px4_params_text

    prov = Provenance.from_aero(pipe.aero, pipe.assembly.name, b"")
    return parse_px4(px4_params_text(pipe.synth, prov))


class Simulator:
    """One JSBSim instance of an exported model, trimmed, with PX4's controllers."""

    def __init__(
        self,
        root: str | Path,
        stem: str,
        params: dict[str, float],
        aero,
        gyro_noise: float = 0.0,
        gyro_cutoff_hz: float = 0.0,
        seed: int = 0,
    ):
        import jsbsim

        from aero.jsbsim_model import surfaces
        from synth.px4_controller import Gyro, PX4AttitudeController, PX4RateController

        self.root, self.stem, self.aero = Path(root), stem, aero
        with _captured_output() as out:
            fdm = jsbsim.FGFDMExec(str(self.root))
            fdm.set_debug_level(0)
            fdm.set_dt(DT)  # before loading: the actuators' lag filters take dt when built
            try:
                ok = fdm.load_model(stem)
            except Exception as e:  # JSBSim's own exception types (LogExceptionError, ...)
                raise FlightError(
                    f"{self.root}: JSBSim rejected model '{stem}': {_first_line(str(e))}"
                ) from e
            if not ok:
                raise FlightError(
                    f"{self.root}: JSBSim could not load model '{stem}': {_first_line(out())}"
                )
            try:
                if not fdm.load_ic("reset00", True):
                    raise FlightError(
                        f"{self.root}: JSBSim could not read reset00.xml of "
                        f"'{stem}': {_first_line(out())}"
                    )
            except FlightError:
                raise
            except Exception as e:
                raise FlightError(
                    f"{self.root}: JSBSim rejected reset00.xml of '{stem}': {_first_line(str(e))}"
                ) from e
        self.fdm = fdm
        self.params = params
        self.rate = PX4RateController(params, DT)
        self.att = PX4AttitudeController(params)
        self.gyro = Gyro(DT, gyro_noise, gyro_cutoff_hz, seed)
        self.seed = seed
        self.surfs = surfaces(aero)
        self._allocation()
        self._trim_moved = False
        self._ic = (fdm["ic/h-sl-ft"], fdm["ic/terrain-elevation-ft"])
        self.trim = self._trim()

    def _trim(self) -> JSBSimTrim:
        fdm = self.fdm
        with _captured_output() as out:
            fdm.run_ic()
            fdm["propulsion/set-running"] = -1
            try:
                fdm["simulation/do_simple_trim"] = 1
            except Exception as e:
                why = [ln.strip() for ln in out().splitlines() if "trimmable" in ln]
                raise FlightError(
                    f"{self.root}: JSBSim's trim of '{self.stem}' failed at "
                    f"{self.aero.airspeed:g} m/s: {_first_line(str(e))}"
                    + (f" ({why[0]})" if why else "")
                ) from e
        k = 1.35594  # JSBSim's slug ft^2 -> kg m^2
        rows = (("xx", "xy", "xz"), ("xy", "yy", "yz"), ("xz", "yz", "zz"))
        i = np.array([[fdm[f"inertia/i{c}-slugs_ft2"] for c in row] for row in rows]) * k
        # GetIxy/Ixz/Iyz return the tensor entries (FGMassBalance.h)
        return JSBSimTrim(
            alpha_deg=fdm["aero/alpha-deg"],
            elevator_deg=math.degrees(fdm["fcs/stripsynth/elevator-rad"]),
            throttle=fdm["fcs/throttle-pos-norm"],
            theta_deg=fdm["attitude/theta-deg"],
            airspeed=fdm["velocities/vt-fps"] * FT,
            altitude=fdm["position/h-sl-ft"] * FT,
            ours_alpha_deg=self.aero.trim.alpha_deg,
            ours_elevator_deg=self.aero.trim.elevator_deg,
            mass=fdm["inertia/mass-slugs"] * 14.5939,
            inertia=i,
        )

    def reset(self, raised: bool = False) -> None:
        """Back to the trimmed initial state of ``reset00.xml`` (re-trimmed: JSBSim's trim is
        deterministic).

        Parameters
        ----------
        raised : bool
            The same, ``AGL_M`` higher, above terrain at the design altitude (for the turbulence
            runs: JSBSim's MIL-spec model takes its height from the altitude above sea level,
            ``FGWinds::Turbulence(in.AltitudeASL)``, so at the design altitude it would see a height
            of 0 over terrain below sea level).
        """
        from aero.jsbsim_model import AGL_M

        fdm = self.fdm
        fdm["atmosphere/turb-type"] = 0
        fdm["fcs/aileron-cmd-norm"] = fdm["fcs/elevator-cmd-norm"] = 0.0
        fdm["fcs/rudder-cmd-norm"] = 0.0
        with _captured_output():
            fdm.reset_to_initial_conditions(0)
            h, ground = self._ic
            if raised:
                h, ground = h + AGL_M / FT, h
            fdm["ic/terrain-elevation-ft"] = ground
            fdm["ic/h-sl-ft"] = h
            fdm.run_ic()
            fdm["propulsion/set-running"] = -1
            fdm["simulation/do_simple_trim"] = 1
        self.rate.reset()
        self._trim_moved = False

    def state(self) -> dict[str, Any]:
        f = self.fdm
        return {
            "rate": np.array(
                [f["velocities/p-rad_sec"], f["velocities/q-rad_sec"], f["velocities/r-rad_sec"]]
            ),
            "att": np.array(
                [f["attitude/phi-rad"], f["attitude/theta-rad"], f["attitude/psi-rad"]]
            ),
            "V": f["velocities/vt-fps"] * FT,
        }

    def _allocation(self) -> None:
        """The mixer as the FCS has it: surfaces x inputs gains, limits, least-squares inverse."""
        from aero.jsbsim_model import COMMANDS

        self.alloc_inputs = [k for k in COMMANDS if k in self.aero.max_deflection_deg]
        self.alloc_G = np.array(
            [[s.gains.get(k, 0.0) for k in self.alloc_inputs] for s in self.surfs]
        ).reshape(len(self.surfs), -1)
        self.alloc_pinv = np.linalg.pinv(self.alloc_G) if self.alloc_G.size else self.alloc_G.T
        self.alloc_lim = np.radians([s.max_deflection_deg for s in self.surfs])
        self.alloc_max = np.radians([self.aero.max_deflection_deg[k] for k in self.alloc_inputs])
        axis = {"aileron": 0, "elevator": 1, "rudder": 2}
        self.alloc_axis = np.array([axis[k] for k in self.alloc_inputs], int)
        # our input [rad] = sign x torque-convention command x max_deflection (aero.jsbsim_model)
        self.alloc_sign = np.array(
            [{"aileron": -1.0, "elevator": -1.0, "rudder": 1.0}[k] for k in self.alloc_inputs]
        )

    def unallocated(self, u: np.ndarray) -> np.ndarray:
        """PX4's ``unallocated_torque``: what the surfaces cannot deliver of a torque set-point.

        The set-point minus what the surfaces deliver once each is clipped to its travel (elevons,
        ruddervators: one saturated surface limits two axes).

        Parameters
        ----------
        u : ndarray
            (3,) torque set-point, trim included, normalised [-1, 1].

        Returns
        -------
        ndarray
            (3,) in the same units.
        """
        out = np.zeros(3)
        if not self.alloc_inputs:
            return out
        d_in = self.alloc_sign * np.clip(u[self.alloc_axis], -1.0, 1.0) * self.alloc_max
        d_s = self.alloc_G @ d_in
        excess = self.alloc_pinv @ (d_s - np.clip(d_s, -self.alloc_lim, self.alloc_lim))
        out[self.alloc_axis] = self.alloc_sign * excess / self.alloc_max
        return out

    def _move_trim(self) -> None:
        """JSBSim's trim result becomes the controller's trim (PX4's TRIM_ROLL/PITCH/YAW, added
        before the output clip); the FCS trim inputs go to 0 so it is not counted twice."""
        if self._trim_moved:
            return
        f = self.fdm
        r, p, y = (f[f"fcs/{k}-trim-cmd-norm"] for k in ("roll", "pitch", "yaw"))
        self.rate.trim = np.array([r, -p, y])  # pitch: nose-down command -> torque convention
        for k in ("roll", "pitch", "yaw"):
            f[f"fcs/{k}-trim-cmd-norm"] = 0.0
        self._trim_moved = True

    def fly(self, name: str, seconds: float, setpoint) -> History:
        """Run from the current state under PX4's rate controller.

        Parameters
        ----------
        name : str
            The run's name (in the History).
        seconds : float
            [s].
        setpoint : callable
            ``setpoint(t, state) -> (rate_sp, mask)``: rate set-point (3,) [rad/s] and a (3,) bool
            mask; axes with mask False get their trim only.

        Returns
        -------
        History
            The run at 250 Hz (rates, set-points, attitude, airspeed, altitude, deflections).
        """
        from aero.jsbsim_model import TORQUE_TO_COMMAND

        f = self.fdm
        self._move_trim()
        # torque convention -> JSBSim's commands (pitch: nose-down positive)
        commands = [(prop, sign, AXIS_INDEX[ax]) for ax, (prop, sign) in TORQUE_TO_COMMAND.items()]
        n = int(round(seconds / DT))
        rec = {k: np.zeros((n, 3)) for k in ("rate", "sp", "att", "u")}
        sc = {k: np.zeros(n) for k in ("V", "h", "alpha", "beta")}
        surf = {s.name: np.zeros(n) for s in self.surfs}
        props = [f"fcs/{s.name}-pos-rad" for s in self.surfs]
        for i in range(n):
            st = self.state()
            sp, mask = setpoint(i * DT, st)
            meas = self.gyro.measure(st["rate"])
            u = self.rate.update(meas, sp, st["V"])
            u = np.where(mask, u, self.rate.trim)
            un = self.unallocated(u)  # the allocator's saturation flags, next sample
            self.rate.set_saturation(
                self.rate.sat_pos | (un > 1e-9), self.rate.sat_neg | (un < -1e-9)
            )
            for prop, sign, k in commands:
                f[prop] = sign * u[k]
            rec["rate"][i], rec["sp"][i], rec["att"][i], rec["u"][i] = st["rate"], sp, st["att"], u
            sc["V"][i] = st["V"]
            sc["h"][i] = f["position/h-sl-ft"] * FT
            sc["alpha"][i] = f["aero/alpha-rad"]
            sc["beta"][i] = f["aero/beta-rad"]
            for s, p in zip(self.surfs, props, strict=True):
                surf[s.name][i] = f[p]
            f.run()
        rec["att"][:, 2] = np.unwrap(rec["att"][:, 2])  # heading without the 360-deg jumps
        return History(
            name,
            np.arange(n) * DT,
            rec["rate"],
            rec["sp"],
            rec["att"],
            sc["V"],
            sc["h"],
            sc["alpha"],
            sc["beta"],
            rec["u"],
            surf,
            {s.name: s.max_deflection_deg for s in self.surfs},
        )

    def turbulence(self, level: str, seed: int | None = None) -> None:
        """Reset to the raised trim (:meth:`reset`) and switch JSBSim's MIL-F-8785C turbulence on.

        Parameters
        ----------
        level : {"light", "moderate", "severe"}
        seed : int, optional
            The turbulence seed (default the simulator's).
        """
        w20, sev = TURBULENCE[level]
        self.reset(raised=True)
        f = self.fdm
        f["simulation/randomseed"] = self.seed if seed is None else seed
        f["atmosphere/turb-type"] = TURB_MILSPEC
        f["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = w20
        f["atmosphere/turbulence/milspec/severity"] = sev


def _crossing(t: np.ndarray, y: np.ndarray, level: float) -> float:
    """First time ``y`` reaches ``level`` (linear interpolation between samples), inf if never."""
    i = np.flatnonzero(y >= level)
    if i.size == 0:
        return math.inf
    k = int(i[0])
    if k == 0:
        return float(t[0])
    return float(t[k - 1] + (level - y[k - 1]) / (y[k] - y[k - 1]) * (t[k] - t[k - 1]))


def interpolated_step_metrics(
    t: np.ndarray, y: np.ndarray, target: float
) -> tuple[float, float, float]:
    """Peak, 10-90 % rise time and overshoot of one response, crossings interpolated.

    The same definitions as ``control.step_info`` with ``yfinal = target``, but the 10 % and
    90 % crossings are interpolated between samples.  That is why this is not the synthesis'
    rule (``synth.kernels.step_quantity_rows``): that one takes the first sample at or above
    each level, which is right on the synthesis' own grid but would make the 250 Hz JSBSim
    histories and the 1000-point linear responses differ by up to 4 ms of sample quantisation;
    here both are measured the same way.  It also returns the peak, which the flight tables
    print.

    Parameters
    ----------
    t : ndarray
        Sample times [s], increasing.
    y : ndarray
        The response at ``t`` (rate [rad/s], from its initial value).
    target : float
        The commanded step (> 0, same unit as ``y``).

    Returns
    -------
    peak : float
        Largest ``y`` (nan for an empty response).
    rise : float
        10-90 % rise time [s] (inf if ``y`` never reaches 90 % of ``target``).
    overshoot : float
        ``max(0, 100 (peak / target - 1))`` [%].
    """
    peak = float(np.max(y)) if y.size else math.nan
    rise = _crossing(t, y, 0.9 * target) - _crossing(t, y, 0.1 * target)
    over = max(0.0, 100.0 * (peak / target - 1.0))
    return peak, (rise if math.isfinite(rise) else math.inf), over


#: Length of the step maneuvers [s]: the rate loop's own time scale.
STEP_SECONDS = 2.0


def _compare(axis: str, hist: History, full, amplitude: float, target: float) -> StepMetrics:
    """JSBSim against the linear response over the window both cover."""
    i = AXIS_INDEX[axis]
    t_end = min(float(full.t[-1]), float(hist.t[-1]))
    m = hist.t <= t_end + 1e-9
    y = hist.rate[m, i] - hist.rate[0, i]
    peak, rise, over = interpolated_step_metrics(hist.t[m], y, target)
    ml = full.t <= t_end + 1e-9
    lpeak, lrise, lover = interpolated_step_metrics(full.t[ml], full.rate[ml] * amplitude, target)
    return StepMetrics(
        axis=axis,
        command=float(target),
        peak_nonlinear=peak,
        peak_linear=lpeak,
        rise_nonlinear=rise,
        rise_linear=lrise,
        overshoot_nonlinear=over,
        overshoot_linear=lover,
        max_deflection_deg=hist.max_deflection_deg(),
    )


def rate_step(sim: Simulator, axis: str, command: float, seconds: float) -> History:
    """PX4 acro: a rate step on one axis, the other of roll/pitch held at 0.

    Parameters
    ----------
    sim : Simulator
        A trimmed simulator (reset before each maneuver).
    axis : {"roll", "pitch", "yaw"}
    command : float
        [rad/s].
    seconds : float
        [s].

    Returns
    -------
    History
        The run at 250 Hz (rates, set-points, attitude, airspeed, altitude, deflections).
    """
    i = AXIS_INDEX[axis]
    sp = np.zeros(3)
    sp[i] = command
    mask = np.array([True, True, axis == "yaw"])
    return sim.fly(f"{axis}_step", seconds, lambda t, st: (sp, mask))


def yaw_turn(sim: Simulator, roll_rate: float, bank: float, seconds: float) -> History:
    """The coordinated turn entry: a roll rate until the bank, then p = 0.

    Pitch and yaw set-points come from PX4's attitude loop (turn coordination, trim pitch).

    Parameters
    ----------
    sim : Simulator
        A trimmed simulator (reset before each maneuver).
    roll_rate : float
        [rad/s].
    bank : float
        [rad].
    seconds : float
        [s].

    Returns
    -------
    History
        The run at 250 Hz (rates, set-points, attitude, airspeed, altitude, deflections).
    """
    pulse = bank / roll_rate
    theta0 = math.radians(sim.trim.theta_deg)
    mask = np.ones(3, bool)

    def sp(t, st):
        phi, theta, _ = st["att"]
        rates = sim.att.update(phi, theta, bank, theta0, st["V"])
        rates[0] = roll_rate if t < pulse else 0.0
        return rates, mask

    return sim.fly("yaw_turn", seconds, sp)


def doublets(sim: Simulator, commands: dict[str, float], seconds_each: float = 1.0) -> History:
    """Rate doublets on each axis in turn, all three rate loops closed.

    +c for ``seconds_each``, -c as long, then 0 as long.

    Parameters
    ----------
    sim : Simulator
        A trimmed simulator (reset before each maneuver).
    commands : dict of str to float
        Axis -> doublet amplitude [rad/s].
    seconds_each : float
        [s].

    Returns
    -------
    History
        The run at 250 Hz (rates, set-points, attitude, airspeed, altitude, deflections).
    """
    order = [a for a in ("roll", "pitch", "yaw") if a in commands]
    span = 3 * seconds_each
    mask = np.ones(3, bool)

    def sp(t, st):
        out = np.zeros(3)
        k = int(t // span)
        if k < len(order):
            tau = t - k * span
            c = commands[order[k]]
            out[AXIS_INDEX[order[k]]] = (
                c if tau < seconds_each else (-c if tau < 2 * seconds_each else 0.0)
            )
        return out, mask

    return sim.fly("doublets", span * len(order), sp)


def wings_level(sim: Simulator, seconds: float) -> History:
    """The attitude loop holding wings level at the trim pitch (all three rate loops).

    Parameters
    ----------
    sim : Simulator
        A trimmed simulator (reset before each maneuver).
    seconds : float
        [s].

    Returns
    -------
    History
        The run at 250 Hz (rates, set-points, attitude, airspeed, altitude, deflections).
    """
    theta0 = math.radians(sim.trim.theta_deg)
    mask = np.ones(3, bool)

    def sp(t, st):
        phi, theta, _ = st["att"]
        return sim.att.update(phi, theta, 0.0, theta0, st["V"]), mask

    return sim.fly("turbulence", seconds, sp)


def turbulence_metrics(sim: Simulator, hist: History) -> dict[str, Any]:
    """The turbulence run's numbers.

    Parameters
    ----------
    sim : Simulator
        Its trim pitch is the reference.
    hist : History
        The wings-level run.

    Returns
    -------
    dict
        ``max_bank_deg``, ``max_pitch_deg`` (from the trim pitch), ``rms_rate_deg_s`` (of
        ``|(p, q, r)|``), ``saturated_s`` (a surface at its limit), ``seconds``, ``units``.
    """
    theta0 = math.radians(sim.trim.theta_deg)
    return {
        "max_bank_deg": float(np.degrees(np.abs(hist.attitude[:, 0]).max())),
        "max_pitch_deg": float(np.degrees(np.abs(hist.attitude[:, 1] - theta0).max())),
        "rms_rate_deg_s": float(np.degrees(np.sqrt(np.mean(np.sum(hist.rate**2, axis=1))))),
        "saturated_s": hist.saturated_time(),
        "seconds": float(hist.t[-1] + DT),
        "units": "max_pitch_deg from the trim pitch; rms of |(p, q, r)|",
    }


def export_model(pipe, root: str | Path, stem: str, **kw) -> Path:
    """Write the JSBSim root for a pipeline result (its aero must exist).

    Parameters
    ----------
    pipe : PipelineResult
        A pipeline result with aero and gains (:func:`app.pipeline.run_pipeline`).
    root : str or Path
        The JSBSim root directory.
    stem : str
        The model name.
    **kw
        :func:`aero.jsbsim_model.write_jsbsim` keywords (``servo_tau``, ...).

    Returns
    -------
    Path
        The aircraft XML.
    """
    from aero.jsbsim_model import write_jsbsim

    if pipe.aero is None:
        raise StripsynthError("; ".join(pipe.errors) or "no aerodynamic model")
    return write_jsbsim(
        pipe.aero,
        root,
        stem,
        altitude=pipe.assembly.altitude if "density" not in pipe.assembly.flight else None,
        **kw,
    )


def _check_fly_args(pipe, maneuvers, turbulence: str, amplitude: float, seconds) -> None:
    """:class:`StripsynthError` (one line) for what :func:`fly` cannot fly."""
    if pipe.synth is None or pipe.aero is None:
        raise StripsynthError("; ".join(pipe.errors) or "no gains to fly")
    bad = [m for m in maneuvers if m not in MANEUVERS]
    if bad:
        raise StripsynthError(f"unknown maneuver {bad[0]!r} (choose {', '.join(MANEUVERS)})")
    if turbulence not in ("none", *TURBULENCE):
        raise StripsynthError(f"unknown turbulence {turbulence!r} (none|light|moderate|severe)")
    if not (amplitude > 0 and math.isfinite(amplitude)):
        raise StripsynthError(f"amplitude must be > 0, got {amplitude!r}")
    if seconds is not None and not (seconds > 0 and math.isfinite(seconds)):
        raise StripsynthError(f"seconds must be > 0, got {seconds!r}")


def _doublet_metrics(h: History, axes) -> dict[str, float]:
    """The doublets run's numbers: max deflection [deg], time at a limit [s], peak rate per
    designed axis [deg/s], max bank [deg]."""
    return {
        "max_deflection_deg": h.max_deflection_deg(),
        "saturated_s": h.saturated_time(),
        **{
            f"peak_{a}_deg_s": float(np.degrees(np.abs(h.rate[:, AXIS_INDEX[a]]).max()))
            for a in axes
        },
        "max_bank_deg": float(np.degrees(np.abs(h.attitude[:, 0]).max())),
    }


def fly(
    pipe,
    maneuvers=MANEUVERS,
    turbulence: str = "none",
    seconds: float | None = None,
    amplitude: float = 1.0,
    root: str | Path | None = None,
    stem: str = "aircraft",
    gyro_noise: float = 0.0,
    gyro_cutoff_hz: float = 0.0,
    seed: int = 1,
    progress=None,
    param_overrides: dict | None = None,
) -> FlightReport:
    """Export (into ``root`` or a temporary directory), trim and fly (module docstring).

    Parameters
    ----------
    pipe : PipelineResult
        A pipeline result with aero and gains (:func:`app.pipeline.run_pipeline`).
    maneuvers : sequence of str
        Of :data:`MANEUVERS`.
    turbulence : {"none", "light", "moderate", "severe"}
        A wings-level run in that turbulence after the maneuvers.
    seconds : float, optional
        Each step maneuver's length [s] (default :data:`STEP_SECONDS`, the rate loop's own time
        scale: a held 30 deg/s pitch step flown for 5 s is a loop through the stall at fixed
        throttle) and the turbulence run's (default 20 s).
    amplitude : float
        Scales the synthesis' reference steps.
    root : str or Path, optional
        Keep the JSBSim model there.
    stem : str
        The model name.
    gyro_noise : float
        Gyro white noise, standard deviation [rad/s].
    gyro_cutoff_hz : float
        Gyro low pass as PX4's IMU_GYRO_CUTOFF [Hz] (0: none).
    seed : int
        Noise and turbulence seed.
    progress : callable, optional
        ``progress(msg)`` before each run.
    param_overrides : dict, optional
        PX4 parameters replacing those of the exported file (what-if runs).

    Returns
    -------
    FlightReport
        JSBSim's trim, step metrics against the linear full model, doublet and turbulence
        numbers, the histories and wall times [s].

    Raises
    ------
    StripsynthError
        No gains, an unknown maneuver or turbulence level, a bad amplitude or length, or a
        model JSBSim rejects or cannot trim (:class:`FlightError`).
    """
    import time

    _check_fly_args(pipe, maneuvers, turbulence, amplitude, seconds)
    axes = pipe.synth.axes
    say = progress or (lambda msg: None)
    with contextlib.ExitStack() as stack:
        if root is None:
            root = stack.enter_context(tempfile.TemporaryDirectory(prefix="stripsynth-jsbsim-"))
        say("exporting the JSBSim model")
        export_model(pipe, root, stem, servo_tau=pipe.synth.actuator_tau)
        params = {**px4_params(pipe), **(param_overrides or {})}
        sim = Simulator(root, stem, params, pipe.aero, gyro_noise, gyro_cutoff_hz, seed)
        steps, hists, walls, dbl, turb = {}, {}, {}, {}, {}

        def window(ax):
            return seconds if seconds is not None else min(STEP_SECONDS, float(ax.full.t[-1]))

        for m in maneuvers:
            say(f"flying {m}")
            t0 = time.perf_counter()
            if m in ("roll_step", "pitch_step"):
                axis = m.split("_")[0]
                if axis not in axes:
                    continue
                ax = axes[axis]
                sim.reset()
                h = rate_step(sim, axis, amplitude * ax.command, window(ax))
                steps[m] = _compare(axis, h, ax.full, amplitude, amplitude * ax.command)
            elif m == "yaw_turn":
                if "yaw" not in axes or "roll" not in axes or not axes["yaw"].coordinated:
                    continue
                ax, roll = axes["yaw"], axes["roll"]
                target = float(ax.full.rate_cmd[-1]) * amplitude
                bank = float(ax.coordinated.get("bank_deg", 0.0))
                bank = math.radians(bank) if bank else target * pipe.aero.airspeed / 9.80665
                sim.reset()
                h = yaw_turn(sim, amplitude * roll.command, amplitude * bank, window(ax))
                steps[m] = _compare("yaw", h, ax.full, amplitude, target)
            else:
                sim.reset()
                h = doublets(sim, {a: amplitude * d.command for a, d in axes.items()})
                dbl = _doublet_metrics(h, axes)
            hists[m] = h
            walls[m] = time.perf_counter() - t0
        if turbulence != "none":
            say(f"flying {turbulence} turbulence")
            t0 = time.perf_counter()
            sim.reset()
            sim.turbulence(turbulence)
            h = wings_level(sim, seconds if seconds is not None else 20.0)
            turb = {"level": turbulence, **turbulence_metrics(sim, h)}
            hists["turbulence"] = h
            walls["turbulence"] = time.perf_counter() - t0
    return FlightReport(sim.trim, steps, dbl, turb, hists, walls)


def write_outputs(report: FlightReport, out_dir: str | Path) -> list[Path]:
    """CSV per run, one figure per run and ``flight.json``; every file through ``atomic_write``.

    Parameters
    ----------
    report : FlightReport
    out_dir : str or Path
        Created if needed.

    Returns
    -------
    list of Path
        The written files.
    """
    import json

    from geometry.fileio import atomic_write

    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise StripsynthError(f"{out}: cannot create the output directory: {e.strerror}") from e
    written = []
    for name, h in report.histories.items():
        written.append(atomic_write(out / f"{name}.csv", h.csv_text()))
        fig = history_figure(h)
        import io

        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110)
        written.append(atomic_write(out / f"{name}.png", buf.getvalue()))
    written.append(atomic_write(out / "flight.json", json.dumps(report.to_json(), indent=2) + "\n"))
    return written


def history_figure(h: History):
    """Four panels: rates with set-points, attitude, deflections with limits, airspeed and altitude.

    Parameters
    ----------
    h : History

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.0, 9.0), layout="constrained")
    ax = fig.subplots(4, 1, sharex=True)
    for i, (n, c) in enumerate(zip("pqr", ("tab:blue", "tab:green", "tab:purple"), strict=True)):
        ax[0].plot(h.t, np.degrees(h.rate[:, i]), color=c, label=n)
        ax[0].plot(h.t, np.degrees(h.rate_sp[:, i]), color=c, ls="--", lw=0.8)
    ax[0].set_ylabel("rate [deg/s]")
    ax[0].legend(loc="upper right", fontsize=8)
    for i, n in enumerate(("phi", "theta", "psi")):
        ax[1].plot(h.t, np.degrees(h.attitude[:, i]), label=n)
    ax[1].set_ylabel("attitude [deg]")
    ax[1].legend(loc="upper right", fontsize=8)
    for k, v in h.surfaces.items():
        (ln,) = ax[2].plot(h.t, np.degrees(v), label=k)
        for s in (1, -1):
            ax[2].axhline(s * h.limits_deg[k], color=ln.get_color(), ls=":", lw=0.8)
    ax[2].set_ylabel("deflection [deg]")
    ax[2].legend(loc="upper right", fontsize=7)
    ax[3].plot(h.t, h.airspeed, color="tab:red", label="airspeed [m/s]")
    a2 = ax[3].twinx()
    a2.plot(h.t, h.altitude, color="tab:gray", label="altitude [m]")
    ax[3].set_ylabel("airspeed [m/s]")
    a2.set_ylabel("altitude [m]")
    ax[3].set_xlabel("t [s]")
    fig.suptitle(f"JSBSim: {h.name}")
    return fig


def _step_cells(m: StepMetrics, width: str = "") -> list[str]:
    """One step maneuver's numbers as table cells, ``width`` characters each (e.g. "9").

    Command, peak JSBSim / linear [deg/s], rise JSBSim / linear [s], overshoot JSBSim / linear
    [%], max deflection [deg]; a measure that is not finite (never reached) is "-".
    """

    def num(x: float, fmt: str) -> str:
        return format(x, width + fmt) if np.isfinite(x) else "-"

    return [
        format(math.degrees(m.command), width + ".1f"),
        num(math.degrees(m.peak_nonlinear), ".1f"),
        num(math.degrees(m.peak_linear), ".1f"),
        num(m.rise_nonlinear, ".3f"),
        num(m.rise_linear, ".3f"),
        num(m.overshoot_nonlinear, ".0f"),
        num(m.overshoot_linear, ".0f"),
        format(m.max_deflection_deg, width + ".1f"),
    ]


def summary_text(report: FlightReport) -> str:
    """Plain-text table of a flight (CLI).

    Parameters
    ----------
    report : FlightReport

    Returns
    -------
    str
    """
    tr = report.trim
    lines = [
        f"JSBSim trim: alpha {tr.alpha_deg:.2f} deg (ours {tr.ours_alpha_deg:.2f}), elevator "
        f"{tr.elevator_deg:.2f} deg (ours {tr.ours_elevator_deg:.2f}), throttle {tr.throttle:.2f}",
        "",
        f"{'maneuver':<11}{'step':>9}{'peak NL':>9}{'peak lin':>9}{'rise NL':>9}{'rise lin':>9}"
        f"{'over NL':>9}{'over lin':>9}{'max defl':>9}",
        f"{'':<11}{'deg/s':>9}{'deg/s':>9}{'deg/s':>9}{'s':>9}{'s':>9}{'%':>9}{'%':>9}{'deg':>9}",
    ]
    for name, m in report.steps.items():
        lines.append(f"{name:<11}" + "".join(_step_cells(m, width="9")))
    if report.doublets:
        d = report.doublets
        lines.append(
            f"doublets: max deflection {d['max_deflection_deg']:.1f} deg, at a limit "
            f"{d['saturated_s']:.2f} s, max bank {d['max_bank_deg']:.1f} deg"
        )
    if report.turbulence:
        t = report.turbulence
        lines.append(
            f"turbulence ({t['level']}, {t['seconds']:.0f} s, wings level): max bank "
            f"{t['max_bank_deg']:.1f} deg, max pitch {t['max_pitch_deg']:.1f} deg from trim, rms "
            f"rate {t['rms_rate_deg_s']:.1f} deg/s, a surface at its limit {t['saturated_s']:.2f} s"
        )
    return "\n".join(lines)


def flight_figure(report: FlightReport, synth):
    """The report's figure: each step maneuver in JSBSim against the linear full model, and the
    turbulence run's bank and pitch.

    Parameters
    ----------
    report : FlightReport
    synth : SynthResult
        The gains flown (their linear full-model steps are drawn).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    panels = [k for k in ("roll_step", "pitch_step", "yaw_turn") if k in report.steps]
    panels += ["turbulence"] if "turbulence" in report.histories else []
    fig = Figure(figsize=(4.2 * max(1, len(panels)), 3.6), layout="constrained")
    if not panels:
        fig.text(0.5, 0.5, "nothing flown", ha="center")
        return fig
    axs = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, key in zip(axs, panels, strict=True):
        h = report.histories[key]
        if key == "turbulence":
            ax.plot(h.t, np.degrees(h.attitude[:, 0]), label="bank")
            ax.plot(h.t, np.degrees(h.attitude[:, 1]), label="pitch")
            ax.set_title(f"{report.turbulence.get('level', '')} turbulence, wings level")
            ax.set_ylabel("deg")
        else:
            m = report.steps[key]
            i = AXIS_INDEX[m.axis]
            full = synth.axes[m.axis].full
            amp = m.command / float(
                synth.axes[m.axis].command if key != "yaw_turn" else full.rate_cmd[-1]
            )
            ax.plot(h.t, np.degrees(h.rate[:, i] - h.rate[0, i]), label="JSBSim")
            ax.plot(full.t, np.degrees(full.rate * amp), ls="--", label="linear (full model)")
            ax.plot(full.t, np.degrees(full.rate_cmd * amp), color="gray", lw=0.8, label="command")
            ax.set_xlim(0, float(full.t[-1]))
            ax.set_title(key.replace("_", " "))
            ax.set_ylabel(f"{'pqr'[i]} [deg/s]")
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=7)
    return fig


def markdown_table(report: FlightReport) -> str:
    """The report's "Flight (JSBSim)" table.

    Parameters
    ----------
    report : FlightReport

    Returns
    -------
    str
    """
    rows = [
        "| maneuver | step [deg/s] | peak JSBSim / linear [deg/s] | rise JSBSim / linear [s] "
        "| overshoot JSBSim / linear [%] | max deflection [deg] |",
        "|---|---|---|---|---|---|",
    ]
    for name, m in report.steps.items():
        c = _step_cells(m)
        rows.append(
            f"| {name} | {c[0]} | {c[1]} / {c[2]} | {c[3]} / {c[4]} | {c[5]} / {c[6]} | {c[7]} |"
        )
    return "\n".join(rows)
