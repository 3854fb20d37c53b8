"""The JSBSim export: tables vs the strip model, JSBSim's trim vs ours, mass, open loop, mixer.

On the three reference aircraft.  Tolerances: the issue's (trim alpha 0.5 deg, elevator 1 deg;
10 s open loop: altitude 3 m, airspeed 1 m/s, bank 5 deg); table derivatives 2 % (1-deg alpha
grid, secant slopes of a nearly linear attached range); mass and inertia to JSBSim's unit
conversion round trip.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
from conftest import AIRCRAFT_DIR, REFERENCE, ROOT

FT = 0.3048


@cache
def _case(name: str):
    """(pipeline, tables, root, simulator) of a reference aircraft, built once per session."""
    import tempfile

    from aero.jsbsim_tables import build_tables
    from app.fly import Simulator, export_model, px4_params
    from app.pipeline import run_pipeline
    from geometry.assembly import load_assembly

    pipe = run_pipeline(load_assembly(AIRCRAFT_DIR / f"{name}.toml"))
    tables = build_tables(pipe.aero, pipe.assembly.altitude)
    root = tempfile.mkdtemp(prefix=f"jsbsim-{name}-")
    export_model(pipe, root, name, tables=tables)
    return pipe, tables, root, Simulator(root, name, px4_params(pipe), pipe.aero)


@pytest.fixture(params=REFERENCE)
def case(request):
    return _case(request.param)


def _cl(tables, alpha_deg, beta_deg=0.0, controls=None):
    c = tables.coefficients(alpha_deg, beta_deg, controls)
    a = math.radians(alpha_deg)
    return -c["CZ"] * math.cos(a) + c["CX"] * math.sin(a), c


def test_tables_reproduce_trim(case):
    """At our trim the tables balance the weight (Z) and the pitching moment."""
    pipe, tables, _, _ = case
    aero = pipe.aero
    tr = aero.trim
    c = tables.coefficients(tr.alpha_deg, 0.0, {"elevator": tr.elevator_deg})
    qs = 0.5 * aero.density * aero.airspeed**2 * aero.reference.S
    w = aero.mass.mass * 9.80665
    assert c["CZ"] * qs + w * math.cos(math.radians(tr.alpha_deg)) == pytest.approx(
        0.0, abs=5e-3 * w
    )
    assert c["Cm"] == pytest.approx(0.0, abs=5e-4)
    assert c["Cl"] == pytest.approx(0.0, abs=1e-9) and c["Cn"] == pytest.approx(0.0, abs=1e-9)


def test_tables_reproduce_derivatives(case):
    """Static, control and rate derivatives of the tables at trim = ours (stability axes)."""
    pipe, tables, _, _ = case
    der = pipe.aero.derivatives
    a0 = pipe.aero.trim.alpha_deg
    h = 1.0  # deg, the grid spacing
    (clp, cp), (clm, cm) = _cl(tables, a0 + h / 2), _cl(tables, a0 - h / 2)
    d = math.radians(h)
    assert (clp - clm) / d == pytest.approx(der["CL_alpha"], rel=0.02)
    assert (cp["Cm"] - cm["Cm"]) / d == pytest.approx(der["Cm_alpha"], rel=0.02)
    bp, bm = tables.coefficients(a0, 1.0), tables.coefficients(a0, -1.0)
    ar = math.radians(a0)
    db = math.radians(2.0)
    # body -> stability axes: Cl_s = Cl cos a + Cn sin a, Cn_s = Cn cos a - Cl sin a
    cl_beta = ((bp["Cl"] - bm["Cl"]) * math.cos(ar) + (bp["Cn"] - bm["Cn"]) * math.sin(ar)) / db
    cn_beta = ((bp["Cn"] - bm["Cn"]) * math.cos(ar) - (bp["Cl"] - bm["Cl"]) * math.sin(ar)) / db
    assert cl_beta == pytest.approx(der["Cl_beta"], rel=0.02)
    assert cn_beta == pytest.approx(der["Cn_beta"], rel=0.02)
    # controls: central secants over +-10 % of the travel, stability axes
    for key, inp in (("delta_e", "elevator"), ("delta_a", "aileron"), ("delta_r", "rudder")):
        dd = 0.1 * pipe.aero.max_deflection_deg[inp]
        base = {"elevator": pipe.aero.trim.elevator_deg}
        up = tables.coefficients(a0, 0.0, {**base, inp: base.get(inp, 0.0) + dd})
        dn = tables.coefficients(a0, 0.0, {**base, inp: base.get(inp, 0.0) - dd})
        d = {c: (up[c] - dn[c]) / math.radians(2 * dd) for c in ("Cl", "Cm", "Cn")}
        stab = {
            "Cl": d["Cl"] * math.cos(ar) + d["Cn"] * math.sin(ar),
            "Cm": d["Cm"],
            "Cn": d["Cn"] * math.cos(ar) - d["Cl"] * math.sin(ar),
        }
        coef = {"delta_e": "Cm", "delta_a": "Cl", "delta_r": "Cn"}[key]
        assert stab[coef] == pytest.approx(der[f"{coef}_{key}"], rel=0.02), key
    # rates: body-axis tables rotated to stability axes at the trim alpha
    body = np.array(
        [[np.interp(a0, tables.alpha_deg, tables.rates[r][c]) for r in "pr"] for c in ("Cl", "Cn")]
    )
    rot = np.array([[math.cos(ar), math.sin(ar)], [-math.sin(ar), math.cos(ar)]])
    stab = rot @ body @ rot.T
    assert stab[0, 0] == pytest.approx(der["Cl_p"], rel=0.02)
    assert stab[1, 1] == pytest.approx(der["Cn_r"], rel=0.02)
    cm_q = np.interp(a0, tables.alpha_deg, tables.rates["q"]["Cm"])
    assert cm_q == pytest.approx(der["Cm_q"], rel=0.02)


def test_tables_stall_beyond_the_attached_range(case):
    """Section stall: above the wing's attached range the lift curve bends over (CL at 20 deg
    below the linear extrapolation from trim), and inside it the tables are the linear model."""
    pipe, tables, _, _ = case
    der = pipe.aero.derivatives
    a0 = pipe.aero.trim.alpha_deg
    cl0, _ = _cl(tables, a0)
    cl20, _ = _cl(tables, 20.0)
    linear = cl0 + der["CL_alpha"] * math.radians(20.0 - a0)
    assert cl20 < 0.95 * linear
    cl5, _ = _cl(tables, a0 + 5.0)
    assert cl5 == pytest.approx(cl0 + der["CL_alpha"] * math.radians(5.0), rel=0.02)


def test_jsbsim_trim_mass_and_inertia(case):
    pipe, _, _, sim = case
    tr, mp = sim.trim, pipe.aero.mass
    assert abs(tr.alpha_deg - pipe.aero.trim.alpha_deg) < 0.5
    assert abs(tr.elevator_deg - pipe.aero.trim.elevator_deg) < 1.0
    assert tr.airspeed == pytest.approx(pipe.aero.airspeed, rel=1e-6)
    assert 0.05 < tr.throttle < 0.95
    assert tr.mass == pytest.approx(mp.mass, rel=1e-6)
    np.testing.assert_allclose(tr.inertia, mp.inertia, rtol=1e-6, atol=1e-9 * mp.Ixx)
    assert abs(mp.inertia[0, 2]) > 1e-4  # the product Ixz is there (and signed right)


def test_open_loop_holds_trim_for_10_s(case):
    """No controller: 10 s from JSBSim's trim stay level."""
    pipe, _, _, sim = case
    sim.reset()
    f = sim.fdm
    h0, v0 = f["position/h-sl-ft"] * FT, f["velocities/vt-fps"] * FT
    bank = 0.0
    for _ in range(2500):
        f.run()
        bank = max(bank, abs(f["attitude/phi-deg"]))
    assert abs(f["position/h-sl-ft"] * FT - h0) < 3.0
    assert abs(f["velocities/vt-fps"] * FT - v0) < 1.0
    assert bank < 5.0


def test_mixer_signs_and_actuators(case):
    """FlightGear's sense at the JSBSim inputs: aileron +1 rolls right, elevator +1 pitches nose
    down, rudder +1 yaws nose right; the surfaces lag by the servo tau and stop at their
    travel."""
    pipe, _, _, sim = case
    f = sim.fdm
    for cmd, prop, sign in (
        ("fcs/aileron-cmd-norm", "velocities/p-rad_sec", 1.0),
        ("fcs/elevator-cmd-norm", "velocities/q-rad_sec", -1.0),
        ("fcs/rudder-cmd-norm", "velocities/r-rad_sec", 1.0),
    ):
        sim.reset()
        f[cmd] = 0.3
        for _ in range(25):  # 0.1 s
            f.run()
        assert sign * f[prop] > 0.0, cmd
        f[cmd] = 0.0
    # lag: JSBSim's Tustin lag filter sees a step half a sample late, then follows exp(-t/tau)
    sim.reset()
    s = next(x for x in sim.surfs if "aileron" in x.gains)
    pos = f"fcs/{s.name}-pos-rad"
    start = f[pos]
    f["fcs/aileron-cmd-norm"] = 0.1
    tau, dt = pipe.synth.actuator_tau, 1 / 250
    n = round(tau / dt)
    for _ in range(n):
        f.run()
    target = -0.1 * math.radians(pipe.aero.max_deflection_deg["aileron"]) * s.gains["aileron"]
    expected = 1 - math.exp(-(n - 0.5) * dt / tau)
    assert (f[pos] - start) / target == pytest.approx(expected, rel=0.01)
    f["fcs/aileron-cmd-norm"] = 5.0  # beyond full command: the travel limit holds
    for _ in range(250):
        f.run()
    assert abs(f[pos]) == pytest.approx(math.radians(s.max_deflection_deg), rel=1e-7)
    f["fcs/aileron-cmd-norm"] = 0.0


def test_ruddervator_mixing():
    """The V-tail's two surfaces move together with elevator, oppositely with rudder."""
    _, _, _, sim = _case("5seg_vtail")
    f = sim.fdm
    rv = [s for s in sim.surfs if "ruddervator" in s.name]
    assert len(rv) == 2
    sim.reset()
    base = [f[f"fcs/{s.name}-pos-rad"] for s in rv]
    f["fcs/rudder-cmd-norm"] = 0.2
    for _ in range(250):
        f.run()
    d = [f[f"fcs/{s.name}-pos-rad"] - b for s, b in zip(rv, base, strict=True)]
    assert d[0] == pytest.approx(-d[1], rel=1e-6)
    assert abs(d[0]) == pytest.approx(0.2 * math.radians(20.0), rel=0.02)
    assert f["fcs/stripsynth/rudder-rad"] == pytest.approx(0.2 * math.radians(20.0), rel=0.02)
    f["fcs/rudder-cmd-norm"] = 0.0


def test_cli_export_jsbsim(tmp_path):
    from app.cli import main

    src = AIRCRAFT_DIR / "3seg_twin.toml"
    assert main(["export", str(src), "--jsbsim", str(tmp_path)]) == 0
    folder = tmp_path / "aircraft" / "3seg_twin"
    for f in (
        "3seg_twin.xml",
        "reset00.xml",
        "Engines/stripsynth_motor.xml",
        "Engines/stripsynth_direct.xml",
    ):
        assert (folder / f).is_file(), f
    import jsbsim

    from app.fly import _captured_output

    with _captured_output():
        fdm = jsbsim.FGFDMExec(str(tmp_path))
        fdm.set_debug_level(0)
        assert fdm.load_model("3seg_twin")


def test_rejected_model_is_one_line_error(tmp_path):
    """A model JSBSim cannot parse gives a FlightError naming the problem, and the CLI exits 2."""
    from app.fly import FlightError, Simulator, px4_params

    pipe, _, root, _ = _case("3seg_twin")
    import shutil

    bad = tmp_path / "root"
    shutil.copytree(root, bad)
    xml = bad / "aircraft" / "3seg_twin" / "3seg_twin.xml"
    xml.write_text(xml.read_text()[:3000])  # truncated
    with pytest.raises(FlightError) as e:
        Simulator(bad, "3seg_twin", px4_params(pipe), pipe.aero)
    msg = str(e.value)
    assert "\n" not in msg and "3seg_twin" in msg and "rejected" in msg
    with pytest.raises(FlightError) as e:
        Simulator(bad, "no_such_model", px4_params(pipe), pipe.aero)
    assert "could not load" in str(e.value) and "\n" not in str(e.value)


def test_cli_bad_file_exit_2(tmp_path, capsys):
    from app.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text("format = 1\nname = 'x'\n[[module]]\nid = 'a'\ntype = 'nope'\n")
    assert main(["fly", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and "bad.toml" in err[0]
    assert main(["export", str(bad), "--jsbsim", str(tmp_path / "out")]) == 2


def test_elevon_mixing_and_trim(tmp_path):
    """A tailless elevon wing (the inviscid validation aircraft): JSBSim trims it like we do, and
    aileron-cmd-norm > 0 raises the right elevon, lowers the left about the trim elevator and
    rolls right."""
    from app.fly import Simulator, export_model, px4_params
    from app.pipeline import run_pipeline
    from geometry.assembly import load_assembly

    src = ROOT / "tests" / "data" / "validation" / "3seg_elevon.toml"
    pipe = run_pipeline(load_assembly(src), inviscid=True)
    export_model(pipe, tmp_path, "elevon")
    sim = Simulator(tmp_path, "elevon", px4_params(pipe), pipe.aero)
    assert abs(sim.trim.alpha_deg - pipe.aero.trim.alpha_deg) < 0.5
    assert abs(sim.trim.elevator_deg - pipe.aero.trim.elevator_deg) < 1.0
    f = sim.fdm
    el = {s.name: s for s in sim.surfs}
    assert set(el) == {"left1-elevon", "right1-elevon"}
    f["fcs/aileron-cmd-norm"] = 0.2
    for _ in range(250):
        f.run()
    left, right = (math.degrees(f[f"fcs/{n}-pos-rad"]) for n in ("left1-elevon", "right1-elevon"))
    trim = sim.trim.elevator_deg
    assert left - trim == pytest.approx(0.2 * 25.0, rel=0.02)
    assert right - trim == pytest.approx(-0.2 * 25.0, rel=0.02)
    assert math.degrees(f["fcs/stripsynth/aileron-rad"]) == pytest.approx(-5.0, rel=0.02)
    assert f["velocities/p-rad_sec"] > 0.0
    f["fcs/aileron-cmd-norm"] = 0.0
    # PX4's allocator flags: roll and pitch torque together drive the right elevon past its
    # travel, so both axes have unallocated torque of the commanded sign (closed form: the
    # right elevon asks e + a = -(0.8 + 0.8) x 25 deg, gets -25 deg; least squares splits the
    # 15 deg excess evenly between the elevator and aileron inputs: 7.5 / 25 = 0.3 each)
    np.testing.assert_allclose(
        sim.unallocated(np.array([0.8, 0.8, 0.0])), [0.3, 0.3, 0.0], atol=1e-12
    )
    np.testing.assert_allclose(sim.unallocated(np.array([0.4, 0.4, 0.0])), 0.0, atol=1e-12)


def test_unallocated_is_zero_for_separate_surfaces():
    """Conventional ailerons / elevators / rudders: each surface serves one input with travel =
    its input's full command, so only the output clip limits (no unallocated torque)."""
    _, _, _, sim = _case("3seg_twin")
    for u in ([1.0, -1.0, 1.0], [0.3, 0.7, -0.2], [5.0, 5.0, 5.0]):
        np.testing.assert_allclose(sim.unallocated(np.array(u)), 0.0, atol=1e-12)


def test_density_altitude_inverts_isa():
    from aero.jsbsim_model import density_altitude
    from geometry.conventions import isa_density

    for h in (-300.0, 0.0, 1500.0, 4000.0):
        assert density_altitude(isa_density(h)) == pytest.approx(h, abs=1e-6)


def test_failed_trim_is_one_line_error(tmp_path):
    """A model JSBSim cannot trim (the motor edited to no power): FlightError, one line."""
    import re
    import shutil

    from app.fly import FlightError, Simulator, px4_params

    pipe, _, root, _ = _case("3seg_twin")
    bad = tmp_path / "root"
    shutil.copytree(root, bad)
    motor = bad / "aircraft" / "3seg_twin" / "Engines" / "stripsynth_motor.xml"
    motor.write_text(
        re.sub(r"<power unit=\"WATTS\">[^<]*<", '<power unit="WATTS"> 0 <', motor.read_text())
    )
    with pytest.raises(FlightError) as e:
        Simulator(bad, "3seg_twin", px4_params(pipe), pipe.aero)
    msg = str(e.value)
    assert "trim" in msg and "failed" in msg and "\n" not in msg
