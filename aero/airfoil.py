"""2D section data for the strips: thin-airfoil theory, stored viscous polars, flap theory.

Two sources, named in every :class:`~aero.result.SectionData` they produce (``source``):

* ``"thin-airfoil"`` — :func:`thin_airfoil`: inviscid thin-airfoil theory from the camber line of
  the coordinate file (what a vortex-lattice code assumes): ``cl_alpha = 2 pi``, ``cl0`` and
  ``cm0`` from the Glauert integrals, no profile drag.  Works for any coordinate file.
* ``"neuralfoil 0.3.3 ..."`` — :func:`viscous`: coefficients fitted to a NeuralFoil sweep on a
  Reynolds grid, stored in ``<name>.polar.json`` beside the ``.dat`` file by
  :mod:`aero.generate_polars` (dev-time only), interpolated here in log Re.

:func:`section_data` picks one (falling back to thin-airfoil, with a warning, when no polar file
exists).  Angles are measured from the coordinate file's x axis (the chord line the geometry
uses), in radians unless a name ends in ``_deg``.  Formulas and numbers: ``docs/airfoils.md``.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from aero.result import SectionData
from geometry.airfoils import airfoil_path, camber_thickness

THIN_AIRFOIL = "thin-airfoil"
POLAR_SUFFIX = ".polar.json"

# Attached-flow heuristic for thin-airfoil warnings (no stall in the theory; see _stall_estimate).
_STALL_DELTA_PER_TC_DEG = 100.0  # deg of |alpha - alpha_ideal| per unit t/c before stall
_STALL_DELTA_RANGE_DEG = (6.0, 12.0)
_CL_MAX_KNOCKDOWN = 0.75  # the real lift curve bends over before stall


class MissingPolarError(LookupError):
    """No usable stored viscous polar for an airfoil (absent, or made for other coordinates)."""


# --------------------------------------------------------------------------------------------
# Thin-airfoil theory
# --------------------------------------------------------------------------------------------


def glauert_coefficients(x: np.ndarray, camber: np.ndarray) -> tuple[float, float, float, float]:
    """Thin-airfoil integrals of a camber line ``camber(x)`` (unit chord, x ascending 0..1).

    Returns ``(alpha_L0, alpha_ideal, A1, A2)`` [rad, rad, -, -] with
    ``alpha_L0 = 1/pi int dz/dx (1 - cos t) dt``, ``alpha_ideal = 1/pi int dz/dx dt`` and
    ``An = 2/pi int dz/dx cos(n t) dt`` over ``x = (1 - cos t)/2``.  The camber line is taken as
    piecewise linear between the given points, so each segment's slope is constant and its
    integrals are exact in ``t`` — no differentiation noise and no trailing-edge singularity.
    """
    x = np.asarray(x, dtype=float)
    z = np.asarray(camber, dtype=float)
    keep = np.concatenate([[True], np.diff(x) > 1e-12])  # drop repeated stations
    x, z = x[keep], z[keep]
    slope = np.diff(z) / np.diff(x)
    t = np.arccos(np.clip(1.0 - 2.0 * x, -1.0, 1.0))
    t0, t1 = t[:-1], t[1:]
    alpha_l0 = np.sum(slope * ((t1 - np.sin(t1)) - (t0 - np.sin(t0)))) / math.pi
    alpha_ideal = np.sum(slope * (t1 - t0)) / math.pi
    a1 = 2.0 / math.pi * np.sum(slope * (np.sin(t1) - np.sin(t0)))
    a2 = 1.0 / math.pi * np.sum(slope * (np.sin(2 * t1) - np.sin(2 * t0)))
    return float(alpha_l0), float(alpha_ideal), float(a1), float(a2)


def _stall_estimate(alpha_l0: float, alpha_ideal: float, thickness: float):
    """Heuristic attached-flow range ``(alpha_min_deg, alpha_max_deg, cl_max)`` for warnings.

    Thin-airfoil theory has no stall.  Its leading-edge singularity is proportional to
    ``alpha - alpha_ideal``, and leading-edge stall of thin low-Re sections sets in when that
    loading gets too large for the nose radius (which grows with t/c).  So the valid range is
    ``alpha_ideal +- d`` with ``d = 100 * t/c`` deg clipped to 6..12 deg (NACA 0010: +-10 deg,
    roughly its low-Re stall angle), and ``cl_max = 0.75 * 2 pi (alpha_max - alpha_L0)`` (the
    real lift curve bends over before stall).  Calibrated on the two shipped airfoils against
    NeuralFoil at Re 2e5 (stall angle within ~1.5 deg, cl_max within ~2 %); ``alpha_ideal`` is
    sensitive to the leading-edge points of the file, so treat this as a rough estimate, for
    warnings only.
    """
    d = math.radians(float(np.clip(_STALL_DELTA_PER_TC_DEG * thickness, *_STALL_DELTA_RANGE_DEG)))
    a_min, a_max = alpha_ideal - d, alpha_ideal + d
    cl_max = _CL_MAX_KNOCKDOWN * 2.0 * math.pi * (a_max - alpha_l0)
    return math.degrees(a_min), math.degrees(a_max), cl_max


def thin_airfoil(name: str, base_dir: str | Path | None = None) -> SectionData:
    """Inviscid thin-airfoil section data from the camber line of an airfoil file.

    ``cl_alpha = 2 pi`` /rad; ``cl0 = -2 pi alpha_L0`` with the Glauert zero-lift angle
    ``alpha_L0`` (rad, from the file's x axis); ``cm0 = pi/4 (A2 - A1)`` about c/4 (independent
    of alpha in this theory); ``cd0 = cd1 = cd2 = 0`` (no profile drag); ``thickness`` the
    maximum t/c; valid alpha range and ``cl_max`` from the heuristic in :func:`_stall_estimate`.
    Works for any Selig or Lednicer file, symmetric or cambered.

    Parameters
    ----------
    name : str
        The airfoil (file stem).
    base_dir : str or Path, optional
        The assembly file's directory (its own airfoil files come first).

    Returns
    -------
    SectionData
    """
    path = airfoil_path(name, base_dir)
    return _thin_cached(name, str(path), path.stat().st_mtime)


@lru_cache(maxsize=128)
def _thin_cached(name: str, path: str, mtime: float) -> SectionData:
    p = Path(path)
    # Dense cosine grid: camber_thickness interpolates linearly between the file's points, so
    # this resolves the file's own piecewise-linear camber line to well under 0.01 deg.
    x, camber, thick = camber_thickness(p.stem, p.parent, n=2001)
    alpha_l0, alpha_ideal, a1, a2 = glauert_coefficients(x, camber)
    t_max = float(thick.max())
    a_min, a_max, cl_max = _stall_estimate(alpha_l0, alpha_ideal, t_max)
    return SectionData(
        name=name,
        cl0=-2.0 * math.pi * alpha_l0,
        cl_alpha=2.0 * math.pi,
        cm0=math.pi / 4.0 * (a2 - a1),
        cd0=0.0,
        cd1=0.0,
        cd2=0.0,
        alpha_min_deg=a_min,
        alpha_max_deg=a_max,
        cl_max=cl_max,
        source=THIN_AIRFOIL,
        reynolds=None,
        thickness=t_max,
    )


# --------------------------------------------------------------------------------------------
# Stored viscous polars
# --------------------------------------------------------------------------------------------

#: Per-Reynolds-number fields of a polar file row that map onto SectionData.
ROW_FIELDS: tuple[str, ...] = (
    "cl0",
    "cl_alpha",
    "cm0",
    "cd0",
    "cd1",
    "cd2",
    "alpha_min_deg",
    "alpha_max_deg",
    "cl_max",
)


def polar_path(dat_path: str | Path) -> Path:
    """Where the stored polar of a coordinate file lives: ``<name>.polar.json`` beside it."""
    p = Path(dat_path)
    return p.with_name(p.stem + POLAR_SUFFIX)


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes (ties a polar file to the coordinates it was made from)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@lru_cache(maxsize=64)
def _load_polar(path: str, mtime: float, dat_path: str, dat_mtime: float) -> dict:
    doc = json.loads(Path(path).read_text(encoding="utf-8"))
    want = doc.get("coordinates_sha256")
    if want is not None and want != file_sha256(dat_path):
        raise MissingPolarError(
            f"{Path(path).name} was generated for other coordinates than {Path(dat_path).name}; "
            "rerun `python -m aero.generate_polars`"
        )
    rows = sorted(doc["rows"], key=lambda r: r["reynolds"])
    doc["_re"] = np.array([r["reynolds"] for r in rows], dtype=float)
    doc["_table"] = {k: np.array([r[k] for r in rows], dtype=float) for k in ROW_FIELDS}
    return doc


def load_polar(name: str, base_dir: str | Path | None = None) -> dict:
    """The parsed polar document of an airfoil (``<name>.polar.json``).

    Parameters
    ----------
    name : str
    base_dir : str or Path, optional
        The assembly file's directory (its own airfoil files come first).

    Returns
    -------
    dict

    Raises
    ------
    MissingPolarError
        The airfoil has no polar file.
    """
    dat = airfoil_path(name, base_dir)
    pol = polar_path(dat)
    if not pol.is_file():
        raise MissingPolarError(f"no stored polar {pol.name} beside {dat}")
    return _load_polar(str(pol), pol.stat().st_mtime, str(dat), dat.stat().st_mtime)


def _re_text(re: float) -> str:
    """Reynolds number as ``2.0e5`` / ``1.55e5`` (3 significant figures, trailing zeros cut)."""
    mant, exp = f"{re:.2e}".split("e")
    mant = mant.rstrip("0")
    mant = mant + "0" if mant.endswith(".") else mant
    return f"{mant}e{int(exp)}"


def viscous(name: str, reynolds: float, base_dir: str | Path | None = None) -> SectionData:
    """Viscous section data of an airfoil at a chord Reynolds number.

    Each coefficient is interpolated linearly in ``log10(Re)`` between the stored rows (so the
    result equals a row exactly on the grid and is continuous between), and held at the end row
    outside the grid; ``source`` then says ``clamped``.

    Parameters
    ----------
    name : str
    reynolds : float
        Chord Reynolds number.
    base_dir : str or Path, optional
        The assembly file's directory (its own airfoil files come first).

    Returns
    -------
    SectionData

    Raises
    ------
    MissingPolarError
        The airfoil has no (current) polar file.
    """
    doc = load_polar(name, base_dir)
    re_grid, table = doc["_re"], doc["_table"]
    re = float(reynolds)
    if not re > 0.0:
        raise ValueError(f"Reynolds number must be positive, got {reynolds}")
    lre = np.clip(math.log10(re), math.log10(re_grid[0]), math.log10(re_grid[-1]))
    vals = {k: float(np.interp(lre, np.log10(re_grid), v)) for k, v in table.items()}
    re_used = 10.0**lre
    src = f"{doc['source']} Re={_re_text(re)}"
    if abs(re_used - re) > 1e-9 * re:
        src += f" (clamped to the grid edge Re={_re_text(re_used)})"
    return SectionData(
        name=name,
        **vals,
        source=src,
        reynolds=re,
        thickness=float(doc.get("thickness", 0.0)),
    )


# --------------------------------------------------------------------------------------------
# Choosing a source
# --------------------------------------------------------------------------------------------


def _round_sig(x: float, digits: int = 3) -> float:
    return float(f"{x:.{digits - 1}e}")


def section_data(
    name: str,
    reynolds: float | None = None,
    inviscid: bool = False,
    base_dir: str | Path | None = None,
) -> tuple[SectionData, str | None]:
    """Section data of an airfoil, and a warning (or None).

    ``inviscid=True``: :func:`thin_airfoil`.  Otherwise the stored viscous polar at ``reynolds``
    (rounded to 3 significant figures, so strips of nearly equal chord share one cache entry);
    if the airfoil has no usable polar file, thin-airfoil data and a warning saying so (a
    user-dropped coordinate file always works).  Cached by (file path, mtime, rounded Re), so
    editing a file is picked up.

    Parameters
    ----------
    name : str
    reynolds : float, optional
        Chord Reynolds number (needed unless ``inviscid``).
    inviscid : bool
    base_dir : str or Path, optional
        The assembly file's directory (its own airfoil files come first).

    Returns
    -------
    (SectionData, str or None)
    """
    dat = airfoil_path(name, base_dir)
    if inviscid:
        return _thin_cached(name, str(dat), dat.stat().st_mtime), None
    if reynolds is None:
        raise ValueError("viscous section data needs a Reynolds number (or inviscid=True)")
    pol = polar_path(dat)
    pol_mtime = pol.stat().st_mtime if pol.is_file() else None
    return _section_cached(
        name, str(dat), dat.stat().st_mtime, pol_mtime, _round_sig(float(reynolds))
    )


@lru_cache(maxsize=1024)
def _section_cached(
    name: str, dat: str, mtime: float, pol_mtime: float | None, reynolds: float
) -> tuple[SectionData, str | None]:
    base = Path(dat).parent
    try:
        return replace(viscous(Path(dat).stem, reynolds, base), name=name), None
    except MissingPolarError as exc:
        warn = (
            f"airfoil '{name}': {exc}; using inviscid thin-airfoil data (no profile drag) — "
            "run `python -m aero.generate_polars` for viscous data"
        )
        return _thin_cached(name, dat, mtime), warn


def clear_caches() -> None:
    """Forget every cached section (tests; files are also re-read when their mtime changes)."""
    for f in (_thin_cached, _load_polar, _section_cached):
        f.cache_clear()


# --------------------------------------------------------------------------------------------
# Control surfaces
# --------------------------------------------------------------------------------------------


def _theta_f(cf):
    cf = np.asarray(cf, dtype=float)
    if np.any((cf < 0.0) | (cf > 1.0)):
        raise ValueError("flap chord fraction must be within 0..1")
    return np.arccos(2.0 * cf - 1.0)


def flap_effectiveness(cf):
    """Thin-airfoil flap effectiveness ``tau = d(alpha_eff)/d(delta)`` for chord fraction ``cf``.

    ``tau = 1 - (theta_f - sin theta_f)/pi`` with ``theta_f = arccos(2 cf - 1)`` (Glauert; the
    hinge at ``x = 1 - cf``): ``d cl/d delta = cl_alpha * tau``.  ``tau(0.25) = 0.609``; ``cf = 1``
    (all-flying surface) gives 1, i.e. the deflection adds to alpha.  Scalar or array.
    """
    th = _theta_f(cf)
    tau = 1.0 - (th - np.sin(th)) / math.pi
    return float(tau) if np.ndim(tau) == 0 else tau


def flap_moment_derivative(cf):
    """Thin-airfoil ``d cm_c/4 / d delta`` [per rad] of a plain flap of chord fraction ``cf``.

    From ``cm_c/4 = pi/4 (A2 - A1)`` with the flap's camber slope ``-delta`` aft of the hinge:
    ``d cm/d delta = -sin(theta_f) (1 - cos theta_f) / 2`` (``theta_f`` as in
    :func:`flap_effectiveness`).  Negative for a trailing-edge-down (positive) deflection;
    ``-0.650`` at ``cf = 0.25``; 0 for an all-flying surface pivoting about c/4.  Scalar or array.
    """
    th = _theta_f(cf)
    d = -0.5 * np.sin(th) * (1.0 - np.cos(th))
    return float(d) if np.ndim(d) == 0 else d


# Large-deflection correction: shape of the DATCOM/Roskam plain-flap chart (see docstring).
ETA_LINEAR_LIMIT_DEG = 10.0
ETA_ASYMPTOTE = 0.4
ETA_WIDTH_DEG = 20.0 / math.sqrt(2.0)  # puts eta(30 deg) at exactly 0.6


def large_deflection_factor(delta_rad):
    """Empirical plain-flap effectiveness reduction ``eta(delta)`` (1 = linear theory holds).

    Thin-airfoil theory over-predicts the lift of a plain flap once the flow separates off its
    upper surface.  The classic correction (USAF DATCOM 6.1.1.1, "empirical correction for lift
    effectiveness of plain trailing-edge flaps"; Roskam, *Airplane Design* VI, fig. 8.13) is
    about 1 up to 10-12 deg and falls to ~0.6 at 30 deg and ~0.45 at 60 deg.  Used here as a
    smooth closed form with the chart's shape (not a digitisation, and without its weak
    dependence on cf), with d = |delta| in degrees::

        eta = 1                                          for d <= 10
        eta = 0.4 + 0.6 / (1 + ((d - 10) / 14.14)**2)    for d >  10

    (continuous with zero slope at 10 deg; eta(20) = 0.80, eta(30) = 0.60, eta(45) = 0.48).
    The effective flap lift is ``cl_alpha * tau * eta(delta) * delta``.  Not meant for
    all-flying surfaces (cf = 1), whose limit is the section's stall (alpha range).
    Scalar or array.
    """
    d = np.abs(np.degrees(np.asarray(delta_rad, dtype=float)))
    excess = np.maximum(d - ETA_LINEAR_LIMIT_DEG, 0.0) / ETA_WIDTH_DEG
    eta = ETA_ASYMPTOTE + (1.0 - ETA_ASYMPTOTE) / (1.0 + excess**2)
    return float(eta) if np.ndim(eta) == 0 else eta
