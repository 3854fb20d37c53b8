"""The gains flown in JSBSim with PX4's controllers, against the synthesis' linear predictions.

Small steps (``AMPLITUDE`` of the synthesis' reference steps, so the flight stays near trim):
JSBSim's peak and 10-90 % rise time within 10 % of the linear full-model step of the same gains
(``AxisDesign.full``), which ties the tables, the mass, the controller and the linear model
together.  The yaw turn entry gets 15 %: the nonlinear run flies PX4's turn coordination with
``tan(phi)`` and the pitch attitude loop, the linear scenario neither.  Turbulence: 20 s of
moderate MIL-F-8785C turbulence wings level (seed 1, as ``stripsynth fly``; 100 m above terrain
and sea level): bank within 30 deg, pitch within 20 deg of trim, no surface at its limit for
more than 1 s in total.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import AIRCRAFT_DIR, REFERENCE
from test_jsbsim_export import _case

AMPLITUDE = 0.2


@pytest.fixture(params=REFERENCE)
def case(request):
    return _case(request.param)


@pytest.mark.parametrize("axis", ["roll", "pitch"])
def test_small_rate_steps_match_the_linear_full_model(case, axis):
    from app.fly import _compare, rate_step

    pipe, _, _, sim = case
    ax = pipe.synth.axes[axis]
    sim.reset()
    cmd = AMPLITUDE * ax.command
    # 2 s: the rate loop's own time scale (a held roll-rate step banks the aircraft past 60 deg
    # in the 5 s the synthesis reports, where the pitch axis has to work against gravity)
    h = rate_step(sim, axis, cmd, min(2.0, float(ax.full.t[-1])))
    m = _compare(axis, h, ax.full, AMPLITUDE, cmd)
    assert m.peak_nonlinear == pytest.approx(m.peak_linear, rel=0.10)
    # pitch: 15 % on the rise -- the synthesis flies the pitch loop at constant airspeed (TECS
    # holds it), JSBSim at constant throttle, so the integrator-driven end of the rise meets a
    # slowly bleeding airspeed there
    assert m.rise_nonlinear == pytest.approx(m.rise_linear, rel=0.10 if axis == "roll" else 0.15)
    # the other rate loop held its axis: no pitch (roll) rate worth the name
    other = 1 if axis == "roll" else 0
    assert np.abs(h.rate[:, other]).max() < 0.1 * m.peak_nonlinear


def test_small_turn_entry_matches_the_linear_coordinated_turn(case):
    from app.fly import _compare, yaw_turn

    pipe, _, _, sim = case
    yaw, roll = pipe.synth.axes["yaw"], pipe.synth.axes["roll"]
    target = AMPLITUDE * float(yaw.full.rate_cmd[-1])
    bank = math.radians(yaw.coordinated["bank_deg"])
    sim.reset()
    h = yaw_turn(sim, AMPLITUDE * roll.command, AMPLITUDE * bank, float(yaw.full.t[-1]))
    m = _compare("yaw", h, yaw.full, AMPLITUDE, target)
    assert m.peak_nonlinear == pytest.approx(m.peak_linear, rel=0.15)
    assert m.rise_nonlinear == pytest.approx(m.rise_linear, rel=0.15)
    # coordinated: the sideslip stays small
    assert np.degrees(np.abs(h.beta)).max() < 3.0


def test_moderate_turbulence_wings_level(case):
    from app.fly import turbulence_metrics, wings_level

    pipe, _, _, sim = case
    sim.reset()
    sim.turbulence("moderate", seed=1)
    # JSBSim's MIL-spec scales use the height above sea level: the run starts 100 m up
    assert sim.fdm["position/h-sl-ft"] * 0.3048 == pytest.approx(
        pipe.assembly.altitude + 100.0, abs=0.5
    )
    assert sim.fdm["position/h-agl-ft"] * 0.3048 == pytest.approx(100.0, abs=0.5)
    h = wings_level(sim, 20.0)
    m = turbulence_metrics(sim, h)
    assert m["max_bank_deg"] < 30.0
    assert m["max_pitch_deg"] < 20.0
    assert m["saturated_s"] <= 1.0
    assert m["rms_rate_deg_s"] > 1.0  # the turbulence is there


def test_flies_the_exported_px4_parameters(case):
    """The controller's gains are the PX4 file's printed values."""
    from synth.export import Provenance, parse_px4, px4_params_text

    pipe, _, _, sim = case
    text = px4_params_text(pipe.synth, Provenance.from_aero(pipe.aero, "x", b""))
    params = parse_px4(text)
    for i, pre in enumerate(("FW_RR", "FW_PR", "FW_YR")):
        for k in ("P", "I", "FF", "IMAX"):
            assert sim.rate.gain[k][i] == params[f"{pre}_{k}"]
    assert sim.rate.v_trim == params["FW_AIRSPD_TRIM"]


def test_cli_fly_json_and_files(tmp_path, capsys):
    from app.cli import main

    src = AIRCRAFT_DIR / "5seg_vtail.toml"
    args = ["--maneuver", "roll_step", "--amplitude", "0.2", "--turbulence", "light"]
    rc = main(["fly", str(src), *args, "--seconds", "2", "-o", str(tmp_path), "--json"])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    step = doc["maneuvers"]["roll_step"]
    for k in (
        "peak_nonlinear",
        "peak_linear",
        "rise_nonlinear",
        "rise_linear",
        "overshoot_nonlinear",
        "max_deflection_deg",
    ):
        assert isinstance(step[k], float), k
    assert step["peak_nonlinear"] == pytest.approx(step["peak_linear"], rel=0.10)
    for k in ("max_bank_deg", "max_pitch_deg", "rms_rate_deg_s", "saturated_s"):
        assert isinstance(doc["turbulence"][k], float), k
    assert doc["trim"]["alpha_deg"] == pytest.approx(doc["trim"]["ours_alpha_deg"], abs=0.5)
    for f in (
        "roll_step.csv",
        "roll_step.png",
        "turbulence.csv",
        "turbulence.png",
        "flight.json",
        "jsbsim/aircraft/5seg_vtail/5seg_vtail.xml",
    ):
        assert (tmp_path / f).is_file(), f
    rows = (tmp_path / "roll_step.csv").read_text().splitlines()
    assert rows[0].startswith("t_s,p_deg_s") and len(rows) == 1 + 500
    assert json.loads((tmp_path / "flight.json").read_text()) == doc


def test_cli_fly_bad_options(capsys):
    from app.cli import main

    src = AIRCRAFT_DIR / "3seg_twin.toml"
    assert main(["fly", str(src), "--amplitude", "-1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error:") and "amplitude" in err[-1]


def test_doublets_track_each_axis_in_turn():
    """Roll, pitch, yaw doublets of 0.2 x the reference steps: roll and pitch reach 95 % of
    +-command within each 1 s half; no surface saturates."""
    from app.fly import doublets

    pipe, _, _, sim = _case("5seg_vtail")
    cmds = {a: AMPLITUDE * d.command for a, d in pipe.synth.axes.items()}
    sim.reset()
    h = doublets(sim, cmds)
    assert h.t[-1] == pytest.approx(9.0 - 1 / 250)
    for k, axis in enumerate(("roll", "pitch")):
        i = ("roll", "pitch", "yaw").index(axis)
        first = (h.t >= 3.0 * k) & (h.t < 3.0 * k + 1.0)
        second = (h.t >= 3.0 * k + 1.0) & (h.t < 3.0 * k + 2.0)
        assert h.rate[first, i].max() >= 0.95 * cmds[axis]
        assert h.rate[second, i].min() <= -0.95 * cmds[axis]
    assert h.saturated_time() == 0.0
