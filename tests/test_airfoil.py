"""2D airfoil data: thin-airfoil closed forms, flap theory, stored viscous polars, fallbacks."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from aero import airfoil as af
from geometry.airfoils import AIRFOIL_DIR

SHIPPED = ("psu94097", "n63010a")


# ---------------------------------------------------------------- helpers: NACA 4-digit files


def naca4(code: str, n: int = 120) -> tuple[np.ndarray, np.ndarray]:
    """Upper and lower surfaces (LE -> TE, cosine spacing) of a NACA 4-digit airfoil."""
    m, p, t = int(code[0]) / 100, int(code[1]) / 10, int(code[2:]) / 100
    x = 0.5 * (1 - np.cos(np.linspace(0, np.pi, n)))
    yt = 5 * t * (0.2969 * np.sqrt(x) - 0.1260 * x - 0.3516 * x**2 + 0.2843 * x**3 - 0.1036 * x**4)
    if m == 0:
        yc, dyc = np.zeros_like(x), np.zeros_like(x)
    else:
        fore = x < p
        yc = np.where(
            fore, m / p**2 * (2 * p * x - x**2), m / (1 - p) ** 2 * (1 - 2 * p + 2 * p * x - x**2)
        )
        dyc = np.where(fore, 2 * m / p**2 * (p - x), 2 * m / (1 - p) ** 2 * (p - x))
    th = np.arctan(dyc)
    upper = np.column_stack([x - yt * np.sin(th), yc + yt * np.cos(th)])
    lower = np.column_stack([x + yt * np.sin(th), yc - yt * np.cos(th)])
    return upper, lower


def write_selig(path: Path, upper: np.ndarray, lower: np.ndarray, title: str = "test") -> None:
    pts = np.vstack([upper[::-1], lower[1:]])
    path.write_text(title + "\n" + "\n".join(f"{x:.7f} {y:.7f}" for x, y in pts) + "\n")


def write_lednicer(path: Path, upper: np.ndarray, lower: np.ndarray, title: str = "test") -> None:
    body = [f"{len(upper)}. {len(lower)}.", ""]
    body += [f"{x:.7f} {y:.7f}" for x, y in upper] + [""]
    body += [f"{x:.7f} {y:.7f}" for x, y in lower]
    path.write_text(title + "\n" + "\n".join(body) + "\n")


@pytest.fixture(autouse=True)
def _fresh_caches():
    af.clear_caches()
    yield
    af.clear_caches()


# ---------------------------------------------------------------- thin-airfoil theory


def test_symmetric_airfoil_has_no_camber_terms(tmp_path):
    write_selig(tmp_path / "naca0012.dat", *naca4("0012"))
    s = af.thin_airfoil("naca0012", tmp_path)
    assert s.source == "thin-airfoil" and s.reynolds is None
    assert s.cl_alpha == pytest.approx(2 * math.pi, rel=1e-12)
    assert abs(s.cl0) < 1e-12 and abs(s.cm0) < 1e-12
    assert (s.cd0, s.cd1, s.cd2) == (0.0, 0.0, 0.0)
    assert s.thickness == pytest.approx(0.12, abs=1e-3)
    assert s.alpha_min_deg == pytest.approx(-s.alpha_max_deg)


def test_shipped_symmetric_tail_airfoil():
    s = af.thin_airfoil("n63010a")
    assert abs(s.cl0) < 1e-9 and abs(s.cm0) < 1e-9
    assert s.thickness == pytest.approx(0.10, abs=2e-3)


def test_naca2412_matches_textbook(tmp_path):
    # Textbook (Anderson, Fundamentals of Aerodynamics, NACA 2412): alpha_L0 = -2.08 deg,
    # cm_c/4 = -0.053.  The analytic mean line integrates to -2.077 deg / -0.0531 (tolerance
    # 0.005 deg / 2e-4).  From the coordinate file the mean line is the mid-line at equal x,
    # which differs from NACA's offset-normal camber line near the trailing edge (where the
    # Glauert weight is singular): -2.116 deg / -0.0528, hence 0.05 deg / 0.001 there.
    m, p = 0.02, 0.4
    x = 0.5 * (1 - np.cos(np.linspace(0, np.pi, 20001)))
    yc = np.where(
        x < p, m / p**2 * (2 * p * x - x**2), m / (1 - p) ** 2 * (1 - 2 * p + 2 * p * x - x**2)
    )
    a_l0, _, a1, a2 = af.glauert_coefficients(x, yc)
    assert math.degrees(a_l0) == pytest.approx(-2.08, abs=0.005)
    assert math.pi / 4 * (a2 - a1) == pytest.approx(-0.053, abs=2e-4)
    write_selig(tmp_path / "naca2412.dat", *naca4("2412"))
    s = af.thin_airfoil("naca2412", tmp_path)
    assert math.degrees(s.alpha_zero_lift) == pytest.approx(-2.08, abs=0.05)
    assert s.cm0 == pytest.approx(-0.053, abs=0.001)
    assert s.cl0 == pytest.approx(-2 * math.pi * s.alpha_zero_lift)


def test_glauert_integrals_exact_for_parabolic_camber():
    # z = 4h x (1 - x), dz/dx = 4h cos(t): alpha_L0 = -2h, A1 = 4h, A2 = 0, cm_c/4 = -pi h.
    h = 0.03
    x = 0.5 * (1 - np.cos(np.linspace(0, np.pi, 4001)))
    a_l0, _, a1, a2 = af.glauert_coefficients(x, 4 * h * x * (1 - x))
    assert a_l0 == pytest.approx(-2 * h, rel=1e-5)
    assert math.pi / 4 * (a2 - a1) == pytest.approx(-math.pi * h, rel=1e-5)


def test_lednicer_file_gives_the_same_as_selig(tmp_path):
    up, lo = naca4("4415")
    write_selig(tmp_path / "a_selig.dat", up, lo)
    write_lednicer(tmp_path / "a_led.dat", up, lo)
    s1 = af.thin_airfoil("a_selig", tmp_path)
    s2 = af.thin_airfoil("a_led", tmp_path)
    assert s2.cl0 == pytest.approx(s1.cl0, rel=1e-9)
    assert s2.cm0 == pytest.approx(s1.cm0, rel=1e-9)
    assert s2.thickness == pytest.approx(0.15, abs=2e-3)


def test_psu94097_zero_lift_angle():
    # Note value -4.23 deg; the exact Glauert integral of this file's piecewise-linear camber
    # line is -4.36 deg (the last 1 % of chord alone moves it by ~1 deg, so small differences in
    # trailing-edge treatment explain the gap).  Tolerance 0.15 deg.
    s = af.thin_airfoil("psu94097")
    assert math.degrees(s.alpha_zero_lift) == pytest.approx(-4.23, abs=0.15)
    assert -0.13 < s.cm0 < -0.09
    assert s.thickness == pytest.approx(0.097, abs=1e-3)
    assert s.alpha_min_deg < math.degrees(s.alpha_zero_lift) < s.alpha_max_deg
    assert 1.0 < s.cl_max < 1.8


# ---------------------------------------------------------------- flap theory


def test_flap_effectiveness_values():
    assert round(af.flap_effectiveness(0.25), 3) == 0.609
    assert af.flap_effectiveness(1.0) == pytest.approx(1.0, abs=1e-15)
    assert af.flap_effectiveness(0.0) == pytest.approx(0.0, abs=1e-15)
    cf = np.linspace(0, 1, 101)
    tau = af.flap_effectiveness(cf)
    assert tau.shape == cf.shape and np.all(np.diff(tau) > 0)
    with pytest.raises(ValueError):
        af.flap_effectiveness(1.2)


def test_flap_effectiveness_matches_glauert_integral():
    # tau is the thin-airfoil alpha_L0 of a camber line with slope -delta aft of the hinge.
    for cf in (0.2, 0.3, 0.45):
        x = np.r_[0.0, 1 - cf, 1.0]
        a_l0, _, _, _ = af.glauert_coefficients(x, np.minimum(0.0, -(x - (1 - cf))))
        assert -a_l0 == pytest.approx(af.flap_effectiveness(cf), rel=1e-12)


@pytest.mark.parametrize("cf", [0.25, 0.3])
def test_flap_moment_derivative_closed_form(cf):
    th = math.acos(2 * cf - 1)
    closed = 0.25 * (math.sin(2 * th) - 2 * math.sin(th))  # pi/4 (A2 - A1) per rad of delta
    assert af.flap_moment_derivative(cf) == pytest.approx(closed, rel=1e-12)
    # and against the numerical Glauert integrals of the deflected camber line
    delta = 0.01
    x = np.r_[0.0, 1 - cf, 1.0]
    _, _, a1, a2 = af.glauert_coefficients(x, np.r_[0.0, 0.0, -delta * cf])
    assert math.pi / 4 * (a2 - a1) / delta == pytest.approx(closed, rel=1e-9)
    assert closed < 0


def test_flap_moment_derivative_limits():
    assert af.flap_moment_derivative(0.25) == pytest.approx(-0.6495, abs=1e-4)
    assert af.flap_moment_derivative(1.0) == pytest.approx(0.0, abs=1e-15)
    assert af.flap_moment_derivative(np.array([0.1, 0.2])).shape == (2,)


def test_large_deflection_factor():
    d = np.radians([0.0, 5.0, 10.0, 20.0, 30.0, 45.0, 60.0])
    eta = af.large_deflection_factor(d)
    assert eta.shape == d.shape
    assert np.all(eta[:3] == 1.0)
    assert eta[4] == pytest.approx(0.6, abs=1e-12)
    assert np.all(np.diff(eta[2:]) < 0) and np.all(eta > 0.4)
    assert af.large_deflection_factor(-math.radians(30)) == pytest.approx(0.6)
    # continuous with zero slope at the 10 deg knee
    e = af.large_deflection_factor(np.radians([10.0, 10.01]))
    assert abs(e[1] - e[0]) < 1e-5


# ---------------------------------------------------------------- section_data and fallbacks


def test_section_data_inviscid_is_thin_airfoil():
    s, warn = af.section_data("psu94097", 2e5, inviscid=True)
    assert warn is None and s.source == "thin-airfoil"
    assert s == af.thin_airfoil("psu94097")


def test_section_data_falls_back_for_user_file(tmp_path):
    write_selig(tmp_path / "myfoil.dat", *naca4("2412"))
    s, warn = af.section_data("myfoil", 2e5, base_dir=tmp_path)
    assert s.source == "thin-airfoil"
    assert warn is not None and "myfoil" in warn and "thin-airfoil" in warn
    with pytest.raises(af.MissingPolarError):
        af.viscous("myfoil", 2e5, tmp_path)


def test_section_data_needs_reynolds_for_viscous():
    with pytest.raises(ValueError):
        af.section_data("psu94097")


def test_section_data_picks_up_edited_file(tmp_path):
    f = tmp_path / "foil.dat"
    write_selig(f, *naca4("0012"))
    s1, _ = af.section_data("foil", inviscid=True, base_dir=tmp_path)
    write_selig(f, *naca4("4412"))
    st = f.stat()
    os.utime(f, (st.st_atime, st.st_mtime + 10))
    s2, _ = af.section_data("foil", inviscid=True, base_dir=tmp_path)
    assert s1.cl0 == 0.0 and s2.cl0 > 0.3


# ---------------------------------------------------------------- stored viscous polars


@pytest.mark.parametrize("name", SHIPPED)
def test_stored_polar_file_metadata(name):
    path = AIRFOIL_DIR / f"{name}.polar.json"
    doc = json.loads(path.read_text())
    assert doc["format"] == "stripsynth-polar-1" and doc["airfoil"] == name
    assert doc["source"].startswith("neuralfoil 0.3.3")
    assert doc["generator"]["script"] == "aero.generate_polars"
    assert doc["generator"]["tool"] == "neuralfoil 0.3.3" and doc["generator"]["model_size"]
    assert len(doc["date"]) == 10
    assert doc["coordinates_sha256"] == af.file_sha256(AIRFOIL_DIR / f"{name}.dat")
    re_ = [r["reynolds"] for r in doc["rows"]]
    assert re_ == sorted(re_) and re_[0] <= 3e4 and re_[-1] >= 1e6
    n_alpha = len(doc["alpha_deg"])
    for r in doc["rows"]:
        for k in af.ROW_FIELDS:
            assert math.isfinite(r[k])
        assert r["alpha_min_deg"] < 0 < r["alpha_max_deg"]
        assert all(len(v) == n_alpha for v in r["sweep"].values())


def test_stored_polars_are_physical_at_strip_reynolds():
    # Re 1.5e5-2.6e5 (the strips): lift slope near 2 pi, a positive drag bucket, stall sensible.
    for re_ in (1.5e5, 2e5, 2.6e5):
        w = af.viscous("psu94097", re_)
        assert 5.8 < w.cl_alpha < 7.0
        assert math.degrees(w.alpha_zero_lift) == pytest.approx(-4.45, abs=0.2)  # note: -4.45
        assert -0.13 < w.cm0 < -0.09
        cd_min = w.cd0 - w.cd1**2 / (4 * w.cd2)
        assert w.cd2 > 0 and 0.006 < cd_min < 0.02
        assert 1.2 < w.cl_max < 1.7 and 10 < w.alpha_max_deg < 16
        t = af.viscous("n63010a", re_)
        assert abs(t.cl0) < 1e-6 and abs(t.cm0) < 1e-6
        assert 5.8 < t.cl_alpha < 7.6 and 0.004 < t.cd0 < 0.015
        assert t.alpha_max_deg == pytest.approx(-t.alpha_min_deg)


def test_viscous_equals_stored_rows_on_the_grid():
    doc = json.loads((AIRFOIL_DIR / "psu94097.polar.json").read_text())
    for r in doc["rows"]:
        s = af.viscous("psu94097", r["reynolds"])
        for k in af.ROW_FIELDS:
            assert getattr(s, k) == r[k], (r["reynolds"], k)
        assert "clamped" not in s.source and s.reynolds == r["reynolds"]


def test_viscous_interpolation_is_continuous_and_clamped():
    re_ = np.geomspace(3e4, 1e6, 4001)
    cl0 = np.array([af.viscous("psu94097", r).cl0 for r in re_])
    doc = json.loads((AIRFOIL_DIR / "psu94097.polar.json").read_text())
    rows = doc["rows"]
    # linear in log Re between rows: steps bounded by the local row-to-row slope
    max_jump = max(abs(b["cl0"] - a["cl0"]) for a, b in zip(rows, rows[1:], strict=False))
    assert np.max(np.abs(np.diff(cl0))) < 0.02 * max_jump
    mid = math.sqrt(rows[3]["reynolds"] * rows[4]["reynolds"])
    assert af.viscous("psu94097", mid).cl0 == pytest.approx(0.5 * (rows[3]["cl0"] + rows[4]["cl0"]))
    lo, hi = af.viscous("psu94097", 1e4), af.viscous("psu94097", 5e6)
    assert "clamped" in lo.source and "clamped" in hi.source
    assert lo.cl0 == rows[0]["cl0"] and hi.cl0 == rows[-1]["cl0"]
    assert lo.reynolds == 1e4


def test_section_data_viscous_uses_stored_polar():
    s, warn = af.section_data("psu94097", 2.03e5)
    assert warn is None and s.source == "neuralfoil 0.3.3 xlarge Re=2.03e5"
    assert s == af.viscous("psu94097", 2.03e5)


def test_stale_polar_is_not_used(tmp_path):
    # a user copy of a shipped airfoil, edited, with the old polar beside it: fall back + warn
    (tmp_path / "psu94097.dat").write_text((AIRFOIL_DIR / "psu94097.dat").read_text() + "\n")
    (tmp_path / "psu94097.polar.json").write_text((AIRFOIL_DIR / "psu94097.polar.json").read_text())
    s, warn = af.section_data("psu94097", 2e5, base_dir=tmp_path)
    assert s.source == "thin-airfoil" and warn is not None and "other coordinates" in warn


def test_generator_reduction_recovers_synthetic_polar():
    # The reduction (no NeuralFoil needed): a linear lift curve that stalls at 12 deg and a
    # quadratic drag polar must come back exactly; stall found at the cl maximum.
    from aero.generate_polars import ALPHA_SWEEP_DEG, reduce_sweep

    a = ALPHA_SWEEP_DEG
    lin = 0.4 + 6.0 * np.radians(a)
    cl = np.where(a <= 12, lin, 0.4 + 6.0 * np.radians(12.0) - 0.05 * (a - 12))
    cl = np.where(a >= -8, cl, 0.4 + 6.0 * np.radians(-8.0) + 0.05 * (-8 - a))
    cd = 0.012 - 0.01 * cl + 0.02 * cl**2
    cd = np.where((a > 12) | (a < -8), 0.1, cd)
    r = reduce_sweep(a, cl, cd, -0.1 + 0 * a, symmetric=False)
    assert r["cl0"] == pytest.approx(0.4, abs=1e-12)
    assert r["cl_alpha"] == pytest.approx(6.0, abs=1e-10)
    assert r["cm0"] == pytest.approx(-0.1)
    assert (r["cd0"], r["cd1"], r["cd2"]) == pytest.approx((0.012, -0.01, 0.02), abs=1e-10)
    assert r["alpha_max_deg"] == 12.0 and r["alpha_min_deg"] == -8.0
    assert r["cl_max"] == pytest.approx(0.4 + 6.0 * np.radians(12.0))
