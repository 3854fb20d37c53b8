"""Mass properties of the assembled aircraft (body axes, SI; see ``conventions``).

Each attached module's mass [kg] (``module_params[id]["mass"]``) is spread uniformly over the
volume of its meshes (:mod:`geometry.mesh`: panels including their control surfaces, booms,
pod); point masses are added; everything is transferred to the overall CG (parallel axis).
Per-solid volume properties are cached per geometry, so a GUI edit recomputes only what changed.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import trimesh

from geometry import mesh as _mesh
from geometry.aircraft import Aircraft
from geometry.errors import StripsynthError


@dataclass(frozen=True, eq=False)
class MassProperties:
    """Total mass [kg], CG [m] and inertia tensor about the CG [kg m^2], body axes."""

    mass: float
    cg: np.ndarray  # (3,)
    inertia: np.ndarray  # (3,3), I = sum m (|r|^2 1 - r r^T)

    @property
    def Ixx(self) -> float:
        return float(self.inertia[0, 0])

    @property
    def Iyy(self) -> float:
        return float(self.inertia[1, 1])

    @property
    def Izz(self) -> float:
        return float(self.inertia[2, 2])

    @property
    def Ixz(self) -> float:
        """Product of inertia sum m x z (Etkin's sign: the tensor entry is -Ixz)."""
        return float(-self.inertia[0, 2])


@dataclass(frozen=True, eq=False)
class Lump:
    """A rigid piece: mass [kg], centre of mass [m], inertia tensor about it [kg m^2]."""

    mass: float
    com: np.ndarray  # (3,)
    inertia: np.ndarray  # (3,3)


def solid_lump(mesh: trimesh.Trimesh, mass: float) -> Lump:
    """A mass spread uniformly over a closed mesh's volume.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Closed (watertight) mesh, body axes [m].
    mass : float
        [kg].

    Returns
    -------
    Lump
        Mass [kg], centre of mass [m] and inertia about it [kg m^2].
    """
    v, com, j = _unit_props(mesh)
    return Lump(mass, com, (mass / v) * j)


def _unit_props(mesh: trimesh.Trimesh) -> tuple[float, np.ndarray, np.ndarray]:
    """(volume [m^3], centroid [m], inertia per unit density about the centroid [m^5])."""
    mp = mesh.mass_properties  # trimesh: density 1, I = int (|r|^2 1 - r r^T) dV about com
    if not mp.volume > 0.0:
        raise StripsynthError("mesh has no positive volume: cannot spread mass over it")
    return float(mp.volume), np.array(mp.center_mass), np.array(mp.inertia)


def combine(lumps: list[Lump]) -> MassProperties:
    """Total mass, CG and inertia about the CG of rigid pieces (parallel-axis transfer).

    Parameters
    ----------
    lumps : list of Lump

    Returns
    -------
    MassProperties
        Mass [kg], CG [m], inertia tensor about the CG [kg m^2], body axes (symmetrised).

    Raises
    ------
    StripsynthError
        The total mass is not positive.
    """
    m = np.array([lp.mass for lp in lumps], dtype=float)
    total = float(m.sum())
    if not total > 0.0:
        raise StripsynthError("the aircraft has no mass (no module or point mass with mass > 0)")
    r = np.array([lp.com for lp in lumps], dtype=float)
    cg = (m[:, None] * r).sum(axis=0) / total
    d = r - cg
    inertia = sum((lp.inertia for lp in lumps), np.zeros((3, 3)))
    # Steiner: sum m (|d|^2 1 - d d^T)
    inertia = inertia + np.eye(3) * float((m * (d * d).sum(axis=1)).sum()) - (m[:, None] * d).T @ d
    return MassProperties(total, cg, 0.5 * (inertia + inertia.T))


@lru_cache(maxsize=1024)
def _panel_unit(key: tuple) -> tuple[float, np.ndarray, np.ndarray]:
    p = _mesh._panel_pieces(key)
    return _merge_unit([_unit_props(m) for m in (p.fixed, p.control) if m is not None])


@lru_cache(maxsize=256)
def _body_unit(key: tuple) -> tuple[float, np.ndarray, np.ndarray]:
    return _unit_props(_mesh._body_mesh(key))


def _merge_unit(parts: list[tuple[float, np.ndarray, np.ndarray]]):
    """Unit-density volume properties of several solids as one (volumes act as masses)."""
    mp = combine([Lump(v, c, j) for v, c, j in parts])
    return mp.mass, mp.cg, mp.inertia


@lru_cache(maxsize=256)
def _module_lump(mass: float, panel_keys: tuple, body_keys: tuple) -> Lump:
    parts = [_panel_unit(k) for k in panel_keys] + [_body_unit(k) for k in body_keys]
    v, com, j = _merge_unit(parts)
    return Lump(mass, com, (mass / v) * j)


def module_lumps(aircraft: Aircraft) -> dict[str, Lump]:
    """Mass, centre of mass and inertia of each attached module with geometry.

    Each module's ``mass`` parameter is spread over its mesh volume (cached by geometry).

    Parameters
    ----------
    aircraft : Aircraft

    Returns
    -------
    dict of str to Lump
        Per module id; unattached modules are left out.
    """
    base_dir = _mesh._base_dir(aircraft)
    skip = set(aircraft.unattached)
    keys: dict[str, tuple[list, list]] = {}
    for p in aircraft.panels:
        if p.module_id not in skip:
            keys.setdefault(p.module_id, ([], []))[0].append(_mesh._panel_key(p, base_dir))
    for b in aircraft.bodies:
        if b.module_id not in skip:
            keys.setdefault(b.module_id, ([], []))[1].append(_mesh._body_key(b))
    out = {}
    for mid, (pk, bk) in keys.items():
        mass = float(aircraft.module_params.get(mid, {}).get("mass", 0.0))
        out[mid] = _module_lump(mass, tuple(pk), tuple(bk))
    return out


def mass_properties(aircraft: Aircraft) -> MassProperties:
    """Mass properties of the aircraft: modules and point masses.

    Each attached module's mass is spread over its mesh volume, point masses are added (parallel
    axis); unattached modules are excluded.

    Parameters
    ----------
    aircraft : Aircraft

    Returns
    -------
    MassProperties
        Mass [kg], CG [m], inertia about the CG [kg m^2], body axes (``geometry.conventions``).

    Raises
    ------
    StripsynthError
        The aircraft has no mass.
    """
    lumps = list(module_lumps(aircraft).values())
    for _name, m, pos in aircraft.point_masses:
        lumps.append(Lump(float(m), np.asarray(pos, dtype=float), np.zeros((3, 3))))
    return combine(lumps)
