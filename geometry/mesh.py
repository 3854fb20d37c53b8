"""Watertight trimesh meshes of the aircraft: airfoil-lofted panels, booms, pod; STL/GLB export.

Body axes and signs are those of :mod:`geometry.conventions`.  A panel is lofted from its
``le_start`` section to its ``le_end`` section (chord linear in between).  In each section the
airfoil's x runs along the panel's ``chord_vec`` and its y (upper side) along ``normal``, so the
section plane is perpendicular to ``span_vec``.  A control surface (the part of the section aft of
the hinge at ``1 - chord_fraction``) is a separate closed mesh; an all-flying surface is one whole
control mesh hinged at the quarter chord.

Meshes are cached per panel/body geometry (the GUI rebuilds on every edit); everything returned
by this module is shared with the cache and must be treated as read-only (copy before mutating).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import trimesh

from geometry.aircraft import Aircraft, Body, ControlSurface, Panel
from geometry.airfoils import airfoil_path, upper_lower
from geometry.errors import StripsynthError
from geometry.fileio import atomic_write

#: Airfoil files with at most this many distinct x stations are lofted at their own stations
#: (the section is then exactly the file's polygon); denser ones are resampled.
MAX_FILE_STATIONS = 80
#: Cosine-spaced stations of a resampled full section (area within ~5e-4 of the file's).
RESAMPLED_STATIONS = 61
#: Circumferential segments of booms and the pod.
BODY_SECTIONS = 24
#: Latitude rings of the pod's hemispherical ends (total over both ends).
POD_RINGS = 8
#: Hinge of an all-flying surface [chord fraction from the leading edge].
ALL_FLYING_HINGE = 0.25
#: Gaps thinner than this [chord units] close to a single point (leading / sharp trailing edge).
_CLOSED_GAP = 1e-9

#: Export colours (RGBA): fixed lifting surfaces, control surfaces, booms and pod.
COLOR_SURFACE = (200, 200, 200, 255)
COLOR_CONTROL = (255, 140, 0, 255)
COLOR_BODY = (80, 80, 80, 255)


class MeshExportError(StripsynthError):
    """A mesh could not be exported (e.g. unknown file type)."""


@dataclass(frozen=True, eq=False)
class ControlMesh:
    """A control surface's closed mesh (undeflected) and its hinge line ``hinge_a -> hinge_b`` [m].

    ``hinge_a`` lies in the panel's start section and ``hinge_b`` in its end section, so the
    hinge axis points along the panel's span vector.  ``panel_index`` indexes
    ``aircraft.panels`` (or ``aircraft.detached_panels`` when the module is detached).
    """

    mesh: trimesh.Trimesh
    hinge_a: np.ndarray  # (3,) m
    hinge_b: np.ndarray  # (3,) m
    control: ControlSurface
    panel_index: int


@dataclass(frozen=True, eq=False)
class ModuleMesh:
    """One module's meshes: lifting surfaces without their controls, the controls, the bodies."""

    module_id: str
    fixed: trimesh.Trimesh  # every panel of the module minus its control surfaces (may be empty)
    controls: tuple[ControlMesh, ...]
    bodies: tuple[trimesh.Trimesh, ...]  # booms, pod
    attached: bool = True  # False for modules in ``aircraft.detached_*`` (drawn, not analysed)


# --------------------------------------------------------------------------------------------
# panel frame and airfoil sections


def panel_frame(panel: Panel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit vectors of a panel, incidence included (``geometry.conventions``).

    Parameters
    ----------
    panel : Panel

    Returns
    -------
    chord_vec, span_vec, normal : ndarray
        (3,) unit vectors, body axes: LE -> TE, along the LE line, and their cross product.
    """
    return _frame(
        tuple(np.asarray(panel.le_start, float)),
        tuple(np.asarray(panel.le_end, float)),
        float(panel.incidence_deg),
    )


def _frame(le_start: tuple, le_end: tuple, incidence_deg: float):
    s = np.subtract(le_end, le_start)
    s = s / np.linalg.norm(s)
    # Untwisted chord: body -x (aft) made perpendicular to the span axis.
    c0 = np.array([-1.0, 0.0, 0.0]) - (-s[0]) * s
    if np.linalg.norm(c0) < 1e-9:
        raise StripsynthError("panel span axis is along body x: no chord direction")
    c0 /= np.linalg.norm(c0)
    # Incidence: right-hand rotation about the span axis (trailing edge towards -normal).
    a = math.radians(incidence_deg)
    c = c0 * math.cos(a) + np.cross(s, c0) * math.sin(a)
    return c, s, np.cross(c, s)


def _airfoil_source(name: str, base_dir: str | None) -> tuple[str, float]:
    """(path, mtime) of an airfoil file: part of the cache keys, so an edited file re-meshes."""
    path = airfoil_path(name, base_dir)
    return str(path), path.stat().st_mtime


@lru_cache(maxsize=64)
def _surfaces(source: tuple[str, float]) -> tuple[np.ndarray, np.ndarray]:
    path = Path(source[0])
    return upper_lower(path.stem, path.parent)  # the file's own directory is searched first


def _stations(source: tuple[str, float], xa: float, xb: float):
    """Stations ``x`` in [xa, xb] with lower/upper y [chord units].

    The file's own stations are used when there are few (inserting points on the coordinate
    polygon's edges keeps its area exact); denser files are resampled cosine-spaced.
    """
    upper, lower = _surfaces(source)
    xs = np.union1d(upper[:, 0], lower[:, 0])
    xs = xs[(xs > xa + 1e-9) & (xs < xb - 1e-9)]
    if len(np.union1d(upper[:, 0], lower[:, 0])) > MAX_FILE_STATIONS:
        n = max(4, round(RESAMPLED_STATIONS * (xb - xa)))
        xs = xa + (xb - xa) * 0.5 * (1.0 - np.cos(np.linspace(0.0, np.pi, n)))[1:-1]
    x = np.concatenate([[xa], xs, [xb]])
    return x, np.interp(x, lower[:, 0], lower[:, 1]), np.interp(x, upper[:, 0], upper[:, 1])


@lru_cache(maxsize=256)
def _section_topology(n: int, closed_start: bool, closed_end: bool):
    """Ring order and faces of a loft between two sections with ``n`` stations each.

    Station ``i`` has a lower vertex ``i`` and an upper vertex ``n + i`` (the lower one when the
    gap is closed there, only possible at the ends).  Returns ``(ring, faces)``: ``ring`` the
    section's vertex ids in order (lower LE->TE, upper TE->LE), ``faces`` triangles over
    ``2 * len(ring)`` loft vertices (start ring then end ring), oriented consistently.
    """
    lo = np.arange(n)
    up = n + np.arange(n)
    if closed_start:
        up[0] = lo[0]
    if closed_end:
        up[-1] = lo[-1]
    ring = list(lo) + [u for u in up[::-1] if u >= n]
    pos = {v: k for k, v in enumerate(ring)}
    m = len(ring)
    faces = []
    for j in range(m):  # side quads between the two rings
        a, b = j, (j + 1) % m
        faces += [(a, b, b + m), (a, b + m, a + m)]
    cap = []
    for i in range(n - 1):  # cap: quads between consecutive stations, split in two
        q = (pos[lo[i]], pos[lo[i + 1]], pos[up[i + 1]], pos[up[i]])
        for t in ((q[0], q[1], q[2]), (q[0], q[2], q[3])):
            if len(set(t)) == 3:
                cap.append(t)
    cap = np.array(cap)
    faces = np.vstack([np.array(faces), cap[:, ::-1], cap + m])  # start cap reversed
    return np.array(ring), faces


def _loft(
    frame: tuple[np.ndarray, np.ndarray, np.ndarray],
    le: tuple[np.ndarray, np.ndarray],
    chords: tuple[float, float],
    x: np.ndarray,
    yl: np.ndarray,
    yu: np.ndarray,
) -> trimesh.Trimesh:
    """Closed, outward-oriented loft of the section piece ``(x, yl, yu)`` between two sections."""
    c, _, nrm = frame
    gap = yu - yl
    ring, faces = _section_topology(len(x), bool(gap[0] < _CLOSED_GAP), bool(gap[-1] < _CLOSED_GAP))
    px = np.concatenate([x, x])[ring]
    py = np.concatenate([yl, yu])[ring]
    local = px[:, None] * c + py[:, None] * nrm  # (m, 3) per unit chord
    verts = np.vstack([le[0] + chords[0] * local, le[1] + chords[1] * local])
    mesh = trimesh.Trimesh(vertices=verts, faces=faces, process=False)
    if mesh.volume < 0.0:  # orientation depends on the frame's handedness relative to the ring
        mesh = trimesh.Trimesh(vertices=verts, faces=faces[:, ::-1], process=False)
    return mesh


@dataclass(frozen=True, eq=False)
class _PanelPieces:
    fixed: trimesh.Trimesh | None
    control: trimesh.Trimesh | None
    hinge_a: np.ndarray | None
    hinge_b: np.ndarray | None


def _panel_key(panel: Panel, base_dir: str | None) -> tuple:
    cf = None if panel.control is None else float(panel.control.chord_fraction)
    return (
        tuple(float(v) for v in panel.le_start),
        tuple(float(v) for v in panel.le_end),
        float(panel.chord_start),
        float(panel.chord_end),
        float(panel.incidence_deg),
        _airfoil_source(str(panel.airfoil), base_dir),
        cf,
    )


@lru_cache(maxsize=1024)
def _panel_pieces(key: tuple) -> _PanelPieces:
    le_start, le_end, c_start, c_end, incidence, source, cf = key
    frame = _frame(le_start, le_end, incidence)
    le = (np.array(le_start), np.array(le_end))
    chords = (c_start, c_end)

    def piece(xa: float, xb: float) -> trimesh.Trimesh:
        return _loft(frame, le, chords, *_stations(source, xa, xb))

    if cf is None or cf <= 0.0:
        return _PanelPieces(piece(0.0, 1.0), None, None, None)
    x_h = ALL_FLYING_HINGE if cf >= 1.0 else 1.0 - cf
    fixed = None if cf >= 1.0 else piece(0.0, x_h)
    control = piece(0.0, 1.0) if cf >= 1.0 else piece(x_h, 1.0)
    upper, lower = _surfaces(source)
    y_h = 0.5 * (
        np.interp(x_h, upper[:, 0], upper[:, 1]) + np.interp(x_h, lower[:, 0], lower[:, 1])
    )
    c, _, nrm = frame
    hinge = x_h * c + y_h * nrm  # on the camber line at the hinge, per unit chord
    return _PanelPieces(fixed, control, le[0] + c_start * hinge, le[1] + c_end * hinge)


# --------------------------------------------------------------------------------------------
# bodies


def _body_key(body: Body) -> tuple:
    return (
        str(body.kind),
        tuple(float(v) for v in body.start),
        tuple(float(v) for v in body.end),
        float(body.diameter),
    )


@lru_cache(maxsize=256)
def _body_mesh(key: tuple) -> trimesh.Trimesh:
    kind, start, end, diameter = key
    start, end = np.array(start), np.array(end)
    r = 0.5 * diameter
    if kind == "pod":
        axis = end - start
        length = float(np.linalg.norm(axis))
        # Capsule of overall length `length` (hemispheres included), centred between the ends;
        # a pod shorter than its diameter becomes an ellipsoid of revolution.
        tf = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], axis / length)
        tf[:3, 3] = 0.5 * (start + end)
        mesh = trimesh.creation.capsule(
            height=max(length - diameter, 0.0), radius=r, count=[POD_RINGS, BODY_SECTIONS]
        )
        if length < diameter:
            mesh.apply_scale([1.0, 1.0, length / diameter])
        mesh.apply_transform(tf)
    else:  # boom (and any other body): a plain cylinder
        mesh = trimesh.creation.cylinder(radius=r, segment=[start, end], sections=BODY_SECTIONS)
    return mesh


def body_mesh(body: Body) -> trimesh.Trimesh:
    """Closed mesh of a boom (cylinder) or the pod (capsule); shared, read-only.

    Parameters
    ----------
    body : Body

    Returns
    -------
    trimesh.Trimesh
        Body axes [m].
    """
    return _body_mesh(_body_key(body))


# --------------------------------------------------------------------------------------------
# per-panel / per-module API


def _base_dir(aircraft: Aircraft) -> str | None:
    d = getattr(aircraft, "base_dir", None)
    return None if d is None else str(d)


def panel_meshes(
    panel: Panel, base_dir: str | None = None
) -> tuple[trimesh.Trimesh | None, trimesh.Trimesh | None]:
    """Closed meshes of one panel, the control surface separate; shared, read-only.

    Parameters
    ----------
    panel : Panel
    base_dir : str, optional
        Where the assembly's own airfoil files live (``geometry.airfoils`` search order).

    Returns
    -------
    fixed, control : trimesh.Trimesh or None
        The panel without its control surface and the control surface (either may be None),
        body axes [m].
    """
    p = _panel_pieces(_panel_key(panel, base_dir))
    return p.fixed, p.control


def _concat(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """Concatenate without merging vertices (coincident faces of separate solids stay separate,
    so each solid stays closed and the result watertight)."""
    meshes = [m for m in meshes if m is not None and len(m.faces)]
    if not meshes:
        return trimesh.Trimesh()
    if len(meshes) == 1:
        return meshes[0]
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    verts = np.vstack([m.vertices for m in meshes])
    faces = np.vstack([m.faces + o for m, o in zip(meshes, offsets, strict=True)])
    return trimesh.Trimesh(vertices=verts, faces=faces, process=False)


@lru_cache(maxsize=256)
def _concat_cached(keys: tuple) -> trimesh.Trimesh:
    return _concat([_panel_pieces(k).fixed for k in keys])


def _module_mesh(
    module_id: str,
    panels: list[tuple[int, Panel]],
    bodies: list[Body],
    base_dir: str | None,
    attached: bool,
) -> ModuleMesh:
    keys = tuple(_panel_key(p, base_dir) for _, p in panels)
    controls = []
    for (i, p), k in zip(panels, keys, strict=True):
        pieces = _panel_pieces(k)
        if pieces.control is not None:
            controls.append(
                ControlMesh(pieces.control, pieces.hinge_a, pieces.hinge_b, p.control, i)
            )
    return ModuleMesh(
        module_id=module_id,
        fixed=_concat_cached(keys),
        controls=tuple(controls),
        bodies=tuple(body_mesh(b) for b in bodies),
        attached=attached,
    )


def module_meshes(aircraft: Aircraft, include_detached: bool = True) -> dict[str, ModuleMesh]:
    """Meshes of every module that has geometry, keyed by module id, in module order.

    Attached modules come from ``aircraft.panels``/``bodies``; detached ones (``attached=False``)
    from ``aircraft.detached_panels``/``detached_bodies`` when the Aircraft has them.

    Parameters
    ----------
    aircraft : Aircraft
    include_detached : bool
        Also the unattached modules (drawn, not analysed).

    Returns
    -------
    dict of str to ModuleMesh
    """
    base_dir = _base_dir(aircraft)
    groups = [(aircraft.panels, aircraft.bodies, True)]
    if include_detached:
        groups.append(
            (
                getattr(aircraft, "detached_panels", ()),
                getattr(aircraft, "detached_bodies", ()),
                False,
            )
        )
    out: dict[str, ModuleMesh] = {}
    for panels, bodies, attached in groups:
        by_module: dict[str, tuple[list, list]] = {}
        for i, p in enumerate(panels):
            by_module.setdefault(p.module_id, ([], []))[0].append((i, p))
        for b in bodies:
            by_module.setdefault(b.module_id, ([], []))[1].append(b)
        for mid, (ps, bs) in by_module.items():
            if mid not in out:
                out[mid] = _module_mesh(mid, ps, bs, base_dir, attached)
    ids = list(aircraft.module_types) + list(getattr(aircraft, "detached_types", {}))
    order = {m: k for k, m in enumerate(ids)}
    return dict(sorted(out.items(), key=lambda kv: order.get(kv[0], len(order))))


def rotate_about(vertices: np.ndarray, a: np.ndarray, b: np.ndarray, angle: float) -> np.ndarray:
    """Points rotated right-handedly about an axis (Rodrigues).

    Parameters
    ----------
    vertices : ndarray
        (N, 3) points [m].
    a, b : ndarray
        (3,) two points on the axis, which runs ``a -> b`` [m].
    angle : float
        [rad].

    Returns
    -------
    ndarray
        (N, 3) rotated points [m].
    """
    k = np.asarray(b, float) - np.asarray(a, float)
    k /= np.linalg.norm(k)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    rot = np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * (kx @ kx)  # Rodrigues
    return (np.asarray(vertices) - a) @ rot.T + a


def deflect(control_mesh: ControlMesh, delta_rad: float) -> trimesh.Trimesh:
    """The control surface rotated about its hinge.

    Parameters
    ----------
    control_mesh : ControlMesh
    delta_rad : float
        Deflection [rad]; positive: right-hand about the span vector, trailing edge towards
        ``-normal`` (``geometry.conventions``).

    Returns
    -------
    trimesh.Trimesh
        A new mesh, unless ``delta_rad`` is 0 (then the shared one).
    """
    if delta_rad == 0.0:
        return control_mesh.mesh
    verts = rotate_about(
        control_mesh.mesh.vertices, control_mesh.hinge_a, control_mesh.hinge_b, delta_rad
    )
    return trimesh.Trimesh(vertices=verts, faces=control_mesh.mesh.faces, process=False)


def control_deflection(control: ControlSurface, deflections: dict[str, float] | None) -> float:
    """A surface's own deflection ``delta_f = sum gain * deflections[input]``.

    Parameters
    ----------
    control : ControlSurface
    deflections : dict of str to float, optional
        Control input ("aileron", "elevator", ...) -> deflection [rad]; each surface moves by
        ``gain * deflections[input]`` (default: none deflected).

    Returns
    -------
    float
        [rad].
    """
    if not deflections:
        return 0.0
    return float(sum(g * deflections.get(k, 0.0) for k, g in control.gains.items()))


def _parts(aircraft: Aircraft, deflections: dict[str, float] | None, include_detached: bool):
    """``(module id, role, mesh)`` for every solid; role "surface" | "control" | "body"."""
    for mid, mm in module_meshes(aircraft, include_detached).items():
        if len(mm.fixed.faces):
            yield mid, "surface", mm.fixed
        for cm in mm.controls:
            d = control_deflection(cm.control, deflections) if mm.attached else 0.0
            yield mid, "control", deflect(cm, d)
        for b in mm.bodies:
            yield mid, "body", b


def aircraft_mesh(
    aircraft: Aircraft,
    deflections: dict[str, float] | None = None,
    include_detached: bool = False,
) -> trimesh.Trimesh:
    """All attached modules in one mesh, each control surface deflected.

    Parameters
    ----------
    aircraft : Aircraft
    deflections : dict of str to float, optional
        Control input ("aileron", "elevator", ...) -> deflection [rad]; each surface moves by
        ``gain * deflections[input]`` (default: none deflected).
    include_detached : bool
        Also the unattached modules (undeflected).

    Returns
    -------
    trimesh.Trimesh
        Body axes [m].
    """
    return _concat([m for _, _, m in _parts(aircraft, deflections, include_detached)])


# --------------------------------------------------------------------------------------------
# export

_ROLE_COLOR = {"surface": COLOR_SURFACE, "control": COLOR_CONTROL, "body": COLOR_BODY}


def aircraft_scene(
    aircraft: Aircraft, deflections: dict[str, float] | None = None
) -> trimesh.Scene:
    """A coloured scene, one node per solid named ``<module>/<role><k>`` (for GLB).

    Parameters
    ----------
    aircraft : Aircraft
    deflections : dict of str to float, optional
        Control input ("aileron", "elevator", ...) -> deflection [rad]; each surface moves by
        ``gain * deflections[input]`` (default: none deflected).

    Returns
    -------
    trimesh.Scene
        Body axes [m]; roles "surface", "control", "body".
    """
    scene = trimesh.Scene()
    count: dict[tuple[str, str], int] = {}
    for mid, role, mesh in _parts(aircraft, deflections, include_detached=False):
        k = count[(mid, role)] = count.get((mid, role), -1) + 1
        m = trimesh.Trimesh(vertices=mesh.vertices.copy(), faces=mesh.faces.copy(), process=False)
        m.visual = trimesh.visual.ColorVisuals(m, face_colors=_ROLE_COLOR[role])
        name = f"{mid}/{role}{k}"
        scene.add_geometry(m, node_name=name, geom_name=name)
    return scene


def export_bytes(
    aircraft: Aircraft, file_type: str, deflections: dict[str, float] | None = None
) -> bytes:
    """The assembled aircraft as mesh file contents.

    Parameters
    ----------
    aircraft : Aircraft
    file_type : str
        "stl" (binary, one mesh) or "glb" (coloured scene); a leading dot is allowed.
    deflections : dict of str to float, optional
        Control input ("aileron", "elevator", ...) -> deflection [rad]; each surface moves by
        ``gain * deflections[input]`` (default: none deflected).

    Returns
    -------
    bytes

    Raises
    ------
    MeshExportError
        An unknown ``file_type``.
    """
    kind = file_type.lower().lstrip(".")
    if kind == "stl":
        return aircraft_mesh(aircraft, deflections).export(file_type="stl")
    if kind == "glb":
        return aircraft_scene(aircraft, deflections).export(file_type="glb")
    raise MeshExportError(f"unknown mesh file type '{file_type}' (use .stl or .glb)")


def export_mesh(
    aircraft: Aircraft, path: str | os.PathLike, deflections: dict[str, float] | None = None
) -> Path:
    """Write the assembled aircraft as a mesh file, atomically.

    Parameters
    ----------
    aircraft : Aircraft
    path : str or os.PathLike
        ``.stl`` (binary, one mesh) or ``.glb`` (coloured scene), in an existing directory.
    deflections : dict of str to float, optional
        Control input ("aileron", "elevator", ...) -> deflection [rad]; each surface moves by
        ``gain * deflections[input]`` (default: none deflected).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    MeshExportError
        An unknown suffix or a missing directory.
    """
    path = Path(path)
    if path.suffix.lower() not in (".stl", ".glb"):
        raise MeshExportError(f"{path}: unknown mesh file type '{path.suffix}' (use .stl or .glb)")
    data = export_bytes(aircraft, path.suffix, deflections)
    if not path.parent.is_dir():
        raise MeshExportError(f"{path}: cannot write: no directory {path.parent}")
    return atomic_write(path, data)
