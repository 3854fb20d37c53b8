"""PX4 .params / ArduPilot .parm export: format, round trip (to the printed 6 significant digits,
i.e. 1e-5 relative), unit conversion, provenance, missing axes."""

from __future__ import annotations

import math

import pytest
from test_synth_support import MAX_DEFL, synthetic_linear

from synth import export as X
from synth.design import synthesize
from synth.units import ardupilot_to_px4, px4_to_ardupilot


@pytest.fixture(scope="module")
def synth():
    return synthesize(synthetic_linear(), MAX_DEFL)


@pytest.fixture()
def prov():
    return X.Provenance(
        assembly_name="synthetic",
        content_hash="ab" * 32,
        airspeed=18.0,
        max_deflection_deg=dict(MAX_DEFL),
        aero_model="coupled",
    )


def test_conversion_factor():
    """K_PX4 = K_AP * 57.2958 / 45 (docs/autopilot.md): PX4 FF 0.5 <-> AP ~0.393."""
    assert ardupilot_to_px4(1.0) == pytest.approx(57.29577951308232 / 45.0, rel=1e-15)
    assert px4_to_ardupilot(0.5) == pytest.approx(0.3927, abs=1e-4)
    for k in (1e-4, 0.05, 0.5, 3.0):
        assert ardupilot_to_px4(px4_to_ardupilot(k)) == pytest.approx(k, rel=1e-15)


def test_px4_round_trip(synth, prov, tmp_path):
    path = tmp_path / "g.params"
    X.write_px4(synth, path, prov)
    got = X.read_px4(path)
    for axis, pre in X.PX4_PREFIX.items():
        a = synth.axes[axis]
        for k, v in (("P", a.P), ("I", a.I), ("FF", a.FF), ("IMAX", a.imax)):
            assert got[f"{pre}_{k}"] == pytest.approx(v, rel=1e-5)
            assert got[f"{pre}_{k}"] == X.printed(v)
    assert got["FW_AIRSPD_TRIM"] == 18.0
    assert len(got) == 13


def test_px4_format(synth, prov):
    text = X.px4_params_text(synth, prov)
    rows = [ln for ln in text.splitlines() if not ln.startswith("#")]
    assert rows and all(ln.count("\t") == 4 for ln in rows)
    assert all(ln.split("\t")[:2] == ["1", "1"] and ln.endswith("\t9") for ln in rows)
    header = [ln for ln in text.splitlines() if ln.startswith("#")]
    joined = "\n".join(header)
    for needle in ("synthetic", "ab" * 32, "coupled", "18 m/s", "aileron 20 deg", "stripsynth"):
        assert needle in joined
    assert X.tool_version() in joined


def test_ardupilot_round_trip(synth, prov, tmp_path):
    path = tmp_path / "g.parm"
    X.write_ardupilot(synth, path, prov)
    got = X.read_ardupilot(path)
    for axis, pre in X.AP_PREFIX.items():
        a = synth.axes[axis]
        for k, v in (("P", a.P), ("I", a.I), ("FF", a.FF)):
            assert got[f"{pre}_{k}"] == pytest.approx(px4_to_ardupilot(v), rel=1e-5)
            # and back to the PX4 numbers
            assert ardupilot_to_px4(got[f"{pre}_{k}"]) == pytest.approx(v, rel=1e-5)
    assert got["YAW_RATE_ENABLE"] == 1 and got["SCALING_SPEED"] == 18.0


def test_missing_axis_is_commented_out(prov):
    res = synthesize(synthetic_linear(rudder=False), MAX_DEFL)
    px4, ap = X.px4_params_text(res, prov), X.ardupilot_parm_text(res, prov)
    assert "FW_YR_P" not in X.parse_px4(px4) and "FW_RR_P" in X.parse_px4(px4)
    assert "# yaw: not designed:" in px4 and "rudder" in px4
    parsed = X.parse_ardupilot(ap)
    assert "YAW_RATE_P" not in parsed and "YAW_RATE_ENABLE" not in parsed
    assert "# yaw: not designed:" in ap


def test_atomic_write_leaves_no_temp(synth, prov, tmp_path):
    path = tmp_path / "g.params"
    path.write_text("old")
    X.write_px4(synth, path, prov)
    assert path.read_text().startswith("# Onboard parameters")
    assert [p.name for p in tmp_path.iterdir()] == ["g.params"]


def test_small_values_keep_precision(prov):
    assert X.printed(1.234567e-5) == pytest.approx(1.234567e-5, rel=1e-5)
    assert not math.isnan(X.printed(0.0))
