"""Airfoil coordinate files: finding them by name and reading them (Selig or Lednicer format).

A name ``foo`` resolves to ``foo.dat`` in the assembly file's directory, then in an
``airfoils/`` folder beside it, then in the shipped ``assets/airfoils/``.  Coordinates are in
chord units, x from 0 (leading edge) to 1 (trailing edge), y up.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from geometry.errors import AssemblyError

ASSETS = Path(__file__).resolve().parent.parent / "assets"
AIRFOIL_DIR = ASSETS / "airfoils"


def search_dirs(base_dir: str | Path | None = None) -> tuple[Path, ...]:
    """Directories searched for ``<name>.dat``, most specific first.

    Parameters
    ----------
    base_dir : str or Path, optional
        The assembly file's directory (its own airfoil files come first).

    Returns
    -------
    tuple of Path
    """
    dirs: list[Path] = []
    if base_dir is not None:
        base = Path(base_dir)
        dirs += [base, base / "airfoils"]
    dirs.append(AIRFOIL_DIR)
    return tuple(dirs)


def airfoil_path(name: str, base_dir: str | Path | None = None) -> Path:
    """Path of the coordinate file of an airfoil.

    Parameters
    ----------
    name : str
        Airfoil name: the file stem of ``<name>.dat``.
    base_dir : str or Path, optional
        The assembly file's directory (its own airfoil files come first).

    Returns
    -------
    Path

    Raises
    ------
    AssemblyError
        No such file in the search directories.
    """
    for d in search_dirs(base_dir):
        p = d / f"{name}.dat"
        if p.is_file():
            return p
    known = ", ".join(available_airfoils(base_dir))
    raise AssemblyError(f"unknown airfoil '{name}' (no {name}.dat found; known: {known})")


def available_airfoils(base_dir: str | Path | None = None) -> tuple[str, ...]:
    """Names of every airfoil file found in the search directories.

    Parameters
    ----------
    base_dir : str or Path, optional
        The assembly file's directory (its own airfoil files come first).

    Returns
    -------
    tuple of str
        Sorted.
    """
    names = {p.stem for d in search_dirs(base_dir) if d.is_dir() for p in d.glob("*.dat")}
    return tuple(sorted(names))


@lru_cache(maxsize=64)
def _read(path: str, mtime: float) -> tuple[str, np.ndarray]:
    text = Path(path).read_text(encoding="utf-8", errors="replace").splitlines()
    title, rows = "", []
    for i, line in enumerate(text):
        parts = line.replace(",", " ").split()
        try:
            vals = [float(v) for v in parts]
        except ValueError:
            if i == 0:
                title = line.strip()
                continue
            raise AssemblyError(f"line {i + 1} is not two numbers", file=path) from None
        if len(vals) == 0:
            continue
        if len(vals) != 2:
            raise AssemblyError(f"line {i + 1} is not two numbers", file=path)
        rows.append(vals)
    pts = np.array(rows, dtype=float)
    if len(pts) < 6:
        raise AssemblyError("fewer than 6 coordinate points", file=path)
    if pts[0, 0] > 1.5:  # Lednicer: first row holds the point counts of upper and lower surface
        nu, nl = int(pts[0, 0]), int(pts[0, 1])
        upper, lower = pts[1 : 1 + nu], pts[1 + nu : 1 + nu + nl]
        pts = np.vstack([upper[::-1], lower[1:]])
    return title, pts


def load_coordinates(name: str, base_dir: str | Path | None = None) -> np.ndarray:
    """An airfoil's coordinates, normalised to unit chord.

    Parameters
    ----------
    name : str
        Airfoil name: the file stem of ``<name>.dat``.
    base_dir : str or Path, optional
        The assembly file's directory (its own airfoil files come first).

    Returns
    -------
    ndarray
        (M, 2) points, Selig order (TE -> upper -> LE -> lower -> TE).
    """
    p = airfoil_path(name, base_dir)
    _, pts = _read(str(p), p.stat().st_mtime)
    x0, x1 = pts[:, 0].min(), pts[:, 0].max()
    pts = (pts - [x0, 0.0]) / (x1 - x0)
    return pts


def upper_lower(name: str, base_dir: str | Path | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Upper and lower surfaces of an airfoil, each ordered from the leading to the trailing edge.

    Parameters
    ----------
    name : str
        Airfoil name: the file stem of ``<name>.dat``.
    base_dir : str or Path, optional
        The assembly file's directory (its own airfoil files come first).

    Returns
    -------
    upper, lower : ndarray
        (K, 2) each, unit chord.
    """
    pts = load_coordinates(name, base_dir)
    i_le = int(np.argmin(pts[:, 0]))
    upper = pts[: i_le + 1][::-1]
    lower = pts[i_le:]
    if upper[:, 1].mean() < lower[:, 1].mean():  # file ran TE -> lower -> LE -> upper
        upper, lower = lower, upper
    return upper, lower


def camber_thickness(
    name: str, base_dir: str | Path | None = None, n: int = 201
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Camber and thickness of an airfoil on a cosine-spaced chord grid.

    Parameters
    ----------
    name : str
        Airfoil name: the file stem of ``<name>.dat``.
    base_dir : str or Path, optional
        The assembly file's directory (its own airfoil files come first).
    n : int
        Grid points.

    Returns
    -------
    x, camber, thickness : ndarray
        (n,) each, fractions of the chord.
    """
    upper, lower = upper_lower(name, base_dir)
    x = 0.5 * (1.0 - np.cos(np.linspace(0.0, np.pi, n)))
    yu = np.interp(x, upper[:, 0], upper[:, 1])
    yl = np.interp(x, lower[:, 0], lower[:, 1])
    return x, 0.5 * (yu + yl), yu - yl
