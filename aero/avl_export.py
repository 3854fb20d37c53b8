"""Write an :class:`~geometry.aircraft.Aircraft` as an AVL geometry file (plain AVL 3.x syntax).

What is exported (see ``docs/avl.md``)
--------------------------------------
* Every lifting panel, converted from body axes (x fwd, y right, z down) to AVL's geometry axes
  (X aft, Y right, Z up): ``X = -x, Y = y, Z = -z``.  Panels are ordered like AVL sections
  (left -> right, bottom -> top), so AVL's normals and control signs match ours unchanged.
* One ``SURFACE`` per run of contiguous panels of one lifting surface that share airfoil,
  incidence, chord at the joints and control definition: a control's gain is interpolated
  linearly between sections in AVL, so a run of constant gain must not share a section with a
  panel of another gain (the V-tail pitfall).  Both sides are written explicitly: no
  ``YDUPLICATE``, so ``SgnDup`` is irrelevant (written as 1).
* Sections at every panel end (module joints, control-surface ends) plus, at a free tip, one
  short extra interval with sine spacing bunched at the tip (Cl_p / CL_alpha convergence).
* Per section ``AFILE`` with a bare file name: a normalised Selig copy of our coordinate file is
  written beside the ``.avl`` (AVL resolves it from the *working directory*, so run from there),
  and ``CLAF = cl_alpha / 2 pi`` when section data are given (like for like with ``--inviscid``).
* One AVL control per input (``aileron``, ``elevator``, ``rudder``, ``flap``) with the gain from
  ``ControlSurface.gains``; elevons and ruddervators get two ``CONTROL`` lines on one hinge.  The
  hinge is at ``x/c = 1 - chord_fraction``; an all-flying surface (``chord_fraction >= 1``) uses
  ``Xhinge = 0``: every chordwise vortex's normal rotates, i.e. the deflection acts as incidence
  (AVL tilts normals instead of moving geometry, so the pivot point is irrelevant).
* Header: ``Sref, Cref, Bref`` = ``aircraft.reference`` S, c, b; ``Xref, Yref, Zref`` = the CG.
* Bodies (booms, pod) are not exported: the strip model has none either (like for like).

Lattice: ``nchord`` chordwise vortices (cosine), ``nspan_density`` strips per metre of panel
length (at least ``min_span`` per interval), ``spacing`` "uniform" (default: uniform spanwise
spacing keeps wing trailing legs from bunching right ahead of tails on booms at the joints,
the Cm_alpha pitfall) or "cosine".
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aero.result import SectionData
from geometry.aircraft import Aircraft, Panel
from geometry.airfoils import load_coordinates
from geometry.conventions import CONTROL_INPUTS, G0
from geometry.errors import StripsynthError
from geometry.fileio import atomic_write
from geometry.mass import MassProperties

#: AVL's array limits (OptVL 2.5 build; stock AVL 3.40 has the same or larger).
LIMITS = {"vortices": 5000, "strips": 500, "sections": 301, "surfaces": 100, "controls": 30}
MAX_CHORDWISE = 50
DEFAULT_NCHORD = 8
DEFAULT_SPAN_DENSITY = 40.0  # strips per metre of panel length (wing)
#: Tails need ~3x the wing's strip density: Cm_alpha and Cm_q were 4 % from converged with tails
#: at 40 /m and < 1 % at 120 /m, while wing density beyond 40 /m changed nothing (docs/avl.md).
DEFAULT_DENSITY_BY_KIND = {"horizontal": 120.0, "vertical": 120.0, "vtail": 120.0}
DEFAULT_CSPACE = 0.0  # uniform chordwise: control derivatives converge cleanly as 1/N
_JOIN_TOL = 1e-6  # m, joint coincidence
_SPACE = {"uniform": 0.0, "cosine": 1.0}


class AvlExportError(StripsynthError):
    """The aircraft cannot be written as a valid AVL model (e.g. array limits exceeded)."""


@dataclass(frozen=True)
class AvlSection:
    """One AVL ``SECTION``, AVL geometry axes [m, deg]."""

    xyz_le: tuple[float, float, float]
    chord: float
    ainc_deg: float
    airfoil: str  # bare file stem written beside the .avl
    claf: float | None
    nspan: int  # strips of the interval that starts here (ignored on a surface's last section)
    sspace: float
    controls: tuple[tuple[str, float, float], ...]  # (name, gain, xhinge)


@dataclass(frozen=True)
class AvlSurface:
    """One AVL ``SURFACE``: a run of panels with constant control definition."""

    name: str
    component: int
    nchord: int
    cspace: float
    sections: tuple[AvlSection, ...]
    panels: tuple[int, ...]  # indices into Aircraft.panels

    @property
    def n_strips(self) -> int:
        return sum(s.nspan for s in self.sections[:-1])


@dataclass(frozen=True)
class AvlModel:
    """Everything an ``.avl`` file holds, before rendering."""

    title: str
    sref: float
    cref: float
    bref: float
    xyz_ref: tuple[float, float, float]  # AVL axes [m]
    cdp: float
    surfaces: tuple[AvlSurface, ...]
    airfoils: dict[str, np.ndarray] = field(default_factory=dict)  # stem -> (M,2) Selig coords

    @property
    def n_strips(self) -> int:
        return sum(s.n_strips for s in self.surfaces)

    @property
    def n_vortices(self) -> int:
        return sum(s.n_strips * s.nchord for s in self.surfaces)

    @property
    def n_sections(self) -> int:
        return sum(len(s.sections) for s in self.surfaces)

    @property
    def controls(self) -> tuple[str, ...]:
        """Control names in AVL's order (order of first appearance in the file)."""
        seen: list[str] = []
        for s in self.surfaces:
            for sec in s.sections:
                for name, _, _ in sec.controls:
                    if name not in seen:
                        seen.append(name)
        return tuple(seen)

    def sizes(self) -> dict[str, int]:
        return {
            "vortices": self.n_vortices,
            "strips": self.n_strips,
            "sections": self.n_sections,
            "surfaces": len(self.surfaces),
            "controls": len(self.controls),
        }

    def check_limits(self) -> None:
        """Raise :class:`AvlExportError` before AVL would hit a Fortran STOP (kills Python)."""
        over = [f"{k} {v} > {LIMITS[k]}" for k, v in self.sizes().items() if v > LIMITS[k]]
        if over:
            raise AvlExportError(
                "AVL array limits exceeded: " + ", ".join(over) + " (lower nchord/nspan_density)"
            )


def to_avl_axes(r) -> tuple[float, float, float]:
    """Body axes (x fwd, y right, z down) to AVL's geometry axes (X aft, Y right, Z up).

    Parameters
    ----------
    r : array_like
        (3,) point [m].

    Returns
    -------
    (float, float, float)
        ``(-x, y, -z)`` [m].
    """
    x, y, z = (float(v) for v in r)
    return (-x, y, -z)


def _stem(name: str) -> str:
    """A file stem AVL can read (no blanks: AVL reads the file name up to whitespace)."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name)


def _control_lines(panel: Panel) -> tuple[tuple[str, float, float], ...]:
    c = panel.control
    if c is None:
        return ()
    xhinge = 0.0 if c.all_flying else 1.0 - float(c.chord_fraction)
    return tuple(
        (name, float(c.gains[name]), xhinge)
        for name in CONTROL_INPUTS
        if float(c.gains.get(name, 0.0)) != 0.0
    )


def _signature(panel: Panel) -> tuple:
    return (panel.surface_id, panel.airfoil, round(panel.incidence_deg, 9), _control_lines(panel))


def _runs(aircraft: Aircraft) -> list[list[int]]:
    """Group panels into runs of contiguous, compatible panels (in the aircraft's order)."""
    runs: list[list[int]] = []
    for i, p in enumerate(aircraft.panels):
        if runs:
            q = aircraft.panels[runs[-1][-1]]
            joined = np.linalg.norm(np.asarray(q.le_end) - np.asarray(p.le_start)) < _JOIN_TOL
            if (
                joined
                and _signature(q) == _signature(p)
                and abs(q.chord_end - p.chord_start) < 1e-9
            ):
                runs[-1].append(i)
                continue
        runs.append([i])
    return runs


def _free_ends(aircraft: Aircraft) -> set[tuple[int, int]]:
    """(panel index, 0 start | 1 end) of panel ends touching no other panel (tips)."""
    pts = [
        (i, k, np.asarray(pt))
        for i, p in enumerate(aircraft.panels)
        for k, pt in ((0, p.le_start), (1, p.le_end))
    ]
    free = set()
    for i, k, pt in pts:
        if not any(j != i and np.linalg.norm(pt - q) < 1e-4 for j, _, q in pts):
            free.add((i, k))
    return free


def _attachments(aircraft: Aircraft) -> dict[int, list[float]]:
    """Panel index -> fractions along its leading edge where another panel's end touches it
    (a fin standing on a tailplane): a section goes there so that the other panel's trailing
    leg runs along a strip edge, not through a control point."""
    ends = [np.asarray(pt, float) for p in aircraft.panels for pt in (p.le_start, p.le_end)]
    out: dict[int, list[float]] = {}
    for i, p in enumerate(aircraft.panels):
        a, d = np.asarray(p.le_start, float), np.asarray(p.le_end, float) - np.asarray(p.le_start)
        for pt in ends:
            t = float(np.dot(pt - a, d) / np.dot(d, d))
            if 0.02 < t < 0.98 and np.linalg.norm(a + t * d - pt) < 1e-4:
                out.setdefault(i, []).append(t)
    return out


def _components(aircraft: Aircraft) -> dict[int, int]:
    """Panel index -> AVL component (1-based): panels connected through shared or touching
    points form one component (a wing; a fin standing on its tailplane), so that AVL treats
    their mutual influence without the finite vortex core used between separate components."""
    n = len(aircraft.panels)
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    segs = [(np.asarray(p.le_start, float), np.asarray(p.le_end, float)) for p in aircraft.panels]
    for i, (a, b) in enumerate(segs):
        for j in range(n):
            if j == i:
                continue
            for pt in segs[j]:
                d = b - a
                t = min(1.0, max(0.0, float(np.dot(pt - a, d) / np.dot(d, d))))
                if np.linalg.norm(a + t * d - pt) < 1e-4:
                    parent[find(i)] = find(j)
    roots = {r: k + 1 for k, r in enumerate(dict.fromkeys(find(i) for i in range(n)))}
    return {i: roots[find(i)] for i in range(n)}


def _component_ids(aircraft: Aircraft, components: str) -> dict[int, int]:
    """AVL component index (from 1) per panel index: ``"connected"`` or ``"surface"``."""
    if components == "connected":
        return _components(aircraft)
    if components == "surface":
        ids = {
            sid: k + 1 for k, sid in enumerate(dict.fromkeys(p.surface_id for p in aircraft.panels))
        }
        return {i: ids[p.surface_id] for i, p in enumerate(aircraft.panels)}
    raise ValueError(f"components must be 'connected' or 'surface', not {components!r}")


def _panel_sections(
    p: Panel,
    strips: float,
    tips: tuple[bool, bool],
    attached: list[float],
    *,
    tip_fraction: float,
    min_span: int,
    sspace: float,
) -> list[tuple[np.ndarray, float, int, float]]:
    """The AVL sections a panel starts: ``(LE [m, body axes], chord [m], nspan, sspace)`` each.

    Breakpoints along the panel are the attachments of other panels (``attached``, fractions of
    its length) and, at a free tip (``tips``: start, end), a short sine-spaced interval bunched
    at the tip (+sine bunches at an interval's start, -sine at its end).  ``strips`` is the
    panel's strip count at uniform density; each interval gets its share (at least
    ``min_span``, 3 in a tip interval at twice the density).
    """
    a, b = np.asarray(p.le_start, float), np.asarray(p.le_end, float)
    tip0, tip1 = tips
    lo, hi = (tip_fraction if tip0 else 0.0), (1 - tip_fraction if tip1 else 1.0)
    inner = sorted({round(t, 6) for t in attached if lo + 1e-3 < t < hi - 1e-3})
    brk = [0.0] + ([lo] if tip0 else []) + inner + ([hi] if tip1 else []) + [1.0]
    cuts = []
    for k in range(len(brk) - 1):
        f0, f1 = brk[k], brk[k + 1]
        if tip0 and k == 0:
            cuts.append((f0, max(3, math.ceil(2 * strips * (f1 - f0))), 2.0))
        elif tip1 and k == len(brk) - 2:
            cuts.append((f0, max(3, math.ceil(2 * strips * (f1 - f0))), -2.0))
        else:
            cuts.append((f0, max(min_span, math.ceil(strips * (f1 - f0) - 1e-9)), sspace))
    return [
        (a + f * (b - a), p.chord_start + f * (p.chord_end - p.chord_start), nn, sp)
        for f, nn, sp in cuts
    ]


def avl_model(
    aircraft: Aircraft,
    *,
    section_data: Mapping[str, SectionData] | None = None,
    mass: MassProperties | None = None,
    nchord: int = DEFAULT_NCHORD,
    nspan_density: float = DEFAULT_SPAN_DENSITY,
    spacing: str = "uniform",
    min_span: int = 2,
    tip_fraction: float = 0.1,
    cspace: float = DEFAULT_CSPACE,
    density_by_kind: Mapping[str, float] | None = None,
    components: str = "connected",
    cdp: float = 0.0,
    airfoil_dir: str | Path | None = None,
) -> AvlModel:
    """Build the AVL model of ``aircraft`` (see the module docstring for the choices).

    Parameters
    ----------
    aircraft : Aircraft
        The aircraft in body axes.
    section_data : mapping of str to SectionData, optional
        Per airfoil name; when given, each section gets ``CLAF = cl_alpha / 2 pi``.
    mass : MassProperties, optional
        Its CG is the reference point (default: the origin).
    nchord : int
        Chordwise vortices per surface (1 to :data:`MAX_CHORDWISE`).
    nspan_density : float
        Spanwise strips per metre of panel length [1/m].
    spacing : {"uniform", "cosine"}
        Spanwise spacing within an interval.
    min_span : int
        Fewest strips in an interval.
    tip_fraction : float
        Length of the extra sine-spaced interval at each free tip, as a fraction of that
        panel's length (0 disables it).
    cspace : float
        AVL's chordwise spacing parameter (1 cosine, 0 uniform).
    density_by_kind : mapping of str to float, optional
        Strips per metre [1/m] per panel kind ("wing", "horizontal", "vertical", "vtail"),
        overriding ``nspan_density``; default :data:`DEFAULT_DENSITY_BY_KIND` for tails.
    components : {"connected", "surface"}
        "connected" (default): touching panels, e.g. a fin on its tailplane, form one AVL
        component; "surface": one component per ``surface_id`` (AVL then applies its finite
        vortex core between fin and tailplane, which suppresses the endplate effect and does
        not converge with the lattice; kept only to show the sensitivity, docs/avl.md).
    cdp : float
        AVL's profile drag coefficient ``CDp``.
    airfoil_dir : str or Path, optional
        Where the assembly's own airfoil files live (geometry.airfoils search order).

    Returns
    -------
    AvlModel
        Surfaces, sections, reference values and airfoil coordinates; not yet checked against
        AVL's limits (:meth:`AvlModel.check_limits`).
    """
    if spacing not in _SPACE:
        raise ValueError(f"spacing must be one of {sorted(_SPACE)}, not {spacing!r}")
    if not 1 <= nchord <= MAX_CHORDWISE:
        raise AvlExportError(f"nchord {nchord} outside 1..{MAX_CHORDWISE}")
    if not aircraft.panels:
        raise AvlExportError("the aircraft has no lifting panels")
    sspace = _SPACE[spacing]
    dens = dict(DEFAULT_DENSITY_BY_KIND if density_by_kind is None else density_by_kind)
    free = _free_ends(aircraft) if tip_fraction > 0 else set()
    attached = _attachments(aircraft)
    comp = _component_ids(aircraft, components)
    airfoils: dict[str, np.ndarray] = {}

    def claf(name: str) -> float | None:
        if section_data is None or name not in section_data:
            return None
        return float(section_data[name].cl_alpha) / (2.0 * math.pi)

    surfaces = []
    for run in _runs(aircraft):
        panels = [aircraft.panels[i] for i in run]
        p0 = panels[0]
        stem = _stem(p0.airfoil)
        if stem not in airfoils:
            airfoils[stem] = load_coordinates(p0.airfoil, airfoil_dir)
        ctrl = _control_lines(p0)

        common = dict(ainc_deg=float(p0.incidence_deg), airfoil=stem, claf=claf(p0.airfoil))
        pts: list[tuple[np.ndarray, float, int, float]] = []  # (LE, chord, nspan, sspace)
        for i, p in zip(run, panels, strict=True):
            pts += _panel_sections(
                p,
                dens.get(p.kind, nspan_density) * p.length,
                ((i, 0) in free, (i, 1) in free),
                attached.get(i, []),
                tip_fraction=tip_fraction,
                min_span=min_span,
                sspace=sspace,
            )
        pl = panels[-1]
        pts.append((np.asarray(pl.le_end, float), pl.chord_end, 0, sspace))
        sections = [
            AvlSection(
                to_avl_axes(le), float(c), nspan=int(n), sspace=float(sp), controls=ctrl, **common
            )
            for le, c, n, sp in pts
        ]
        name = f"{p0.surface_id}:{p0.module_id}" + (
            f"-{panels[-1].module_id}" if len(run) > 1 else ""
        )
        surfaces.append(
            AvlSurface(
                _stem(name), comp[run[0]], int(nchord), float(cspace), tuple(sections), tuple(run)
            )
        )

    ref = aircraft.reference
    xyz_ref = to_avl_axes(mass.cg) if mass is not None else (0.0, 0.0, 0.0)
    return AvlModel(
        title=aircraft.name or "stripsynth",
        sref=float(ref.S),
        cref=float(ref.c),
        bref=float(ref.b),
        xyz_ref=xyz_ref,
        cdp=float(cdp),
        surfaces=tuple(surfaces),
        airfoils=airfoils,
    )


def _f(v: float) -> str:
    return f"{v:.8g}" if v != 0 else "0.0"


def render(model: AvlModel) -> str:
    """The ``.avl`` text of a model (plain AVL syntax, ``#`` comments).

    Parameters
    ----------
    model : AvlModel

    Returns
    -------
    str
    """
    L = [
        model.title,
        "#Mach",
        "0.0",
        "#IYsym  IZsym  Zsym   (no symmetry: both sides are written explicitly)",
        "0  0  0.0",
        "#Sref  Cref  Bref",
        f"{_f(model.sref)}  {_f(model.cref)}  {_f(model.bref)}",
        "#Xref  Yref  Zref   (CG; AVL axes: X aft, Y right, Z up)",
        "  ".join(_f(v) for v in model.xyz_ref),
        "#CDp",
        _f(model.cdp),
    ]
    for s in model.surfaces:
        L += [
            "#" + "=" * 70,
            "SURFACE",
            s.name,
            "#Nchord  Cspace",
            f"{s.nchord}  {_f(s.cspace)}",
            "COMPONENT",
            str(s.component),
        ]
        for sec in s.sections:
            L += [
                "#Xle  Yle  Zle  Chord  Ainc  Nspan  Sspace",
                "SECTION",
                "  ".join(_f(v) for v in (*sec.xyz_le, sec.chord, sec.ainc_deg))
                + f"  {sec.nspan}  {_f(sec.sspace)}",
                "AFILE",
                f"{sec.airfoil}.dat",
            ]
            if sec.claf is not None:
                L += ["CLAF", f"{sec.claf:.6f}"]
            for name, gain, xh in sec.controls:
                L += [
                    "#Cname  Cgain  Xhinge  HingeVec  SgnDup",
                    "CONTROL",
                    f"{name}  {_f(gain)}  {_f(xh)}  0.0 0.0 0.0  1.0",
                ]
    return "\n".join(L) + "\n"


def airfoil_text(stem: str, coords: np.ndarray) -> str:
    """Selig-format coordinate file (title line, then x y from TE over the upper side).

    Parameters
    ----------
    stem : str
        The title line (the airfoil's file stem).
    coords : ndarray
        (n, 2) normalised coordinates.

    Returns
    -------
    str
    """
    return stem + "\n" + "".join(f"{x:.6f} {y:.6f}\n" for x, y in coords)


def mass_text(mass: MassProperties, *, density: float = 1.225, g: float = G0) -> str:
    """AVL ``.mass`` file: one lumped item at the CG with the inertia about it (AVL axes).

    AVL's products are ``Ixy = sum m x y`` etc. in its own axes (X = -x, Z = -z), so ``Ixz``
    keeps its sign and ``Ixy``, ``Iyz`` flip relative to our body-axis products.

    Parameters
    ----------
    mass : MassProperties
    density : float
        [kg/m^3].
    g : float
        [m/s^2].

    Returns
    -------
    str
    """
    inertia = np.asarray(mass.inertia, float)
    pxy, pxz, pyz = -inertia[0, 1], -inertia[0, 2], -inertia[1, 2]  # sum m r_i r_j, body axes
    x, y, z = to_avl_axes(mass.cg)
    row = [mass.mass, x, y, z, inertia[0, 0], inertia[1, 1], inertia[2, 2], -pxy, pxz, -pyz]
    return "\n".join(
        [
            "# stripsynth mass file (SI)",
            "Lunit = 1.0 m",
            "Munit = 1.0 kg",
            "Tunit = 1.0 s",
            f"g   = {g:.6g}",
            f"rho = {density:.6g}",
            "#  mass   x   y   z   Ixx   Iyy   Izz   Ixy   Ixz   Iyz",
            "  ".join(_f(float(v)) for v in row),
            "",
        ]
    )


def avl_text(aircraft: Aircraft, **kw) -> str:
    """The ``.avl`` text of ``aircraft``.

    Parameters
    ----------
    aircraft : Aircraft
        The aircraft in body axes.
    **kw
        :func:`avl_model`'s keyword arguments.

    Returns
    -------
    str
        The geometry file (:func:`render`).
    """
    return render(avl_model(aircraft, **kw))


def write_model(
    model: AvlModel, path: str | Path, *, mass: MassProperties | None = None, density: float = 1.225
) -> list[Path]:
    """Write an AVL model, its airfoil ``.dat`` files beside it and its ``.mass``; atomic.

    Parameters
    ----------
    model : AvlModel
    path : str or Path
        The ``.avl`` file (its directory is created).
    mass : MassProperties, optional
        When given, ``<stem>.mass`` is written too.
    density : float
        [kg/m^3], in the ``.mass`` file.

    Returns
    -------
    list of Path
        The written files, ``.avl`` first.

    Raises
    ------
    AvlExportError
        The lattice exceeds AVL's array limits.
    """
    model.check_limits()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    written = []
    for stem, coords in model.airfoils.items():
        p = path.parent / f"{stem}.dat"
        atomic_write(p, airfoil_text(stem, coords))
        written.append(p)
    atomic_write(path, render(model))
    written.insert(0, path)
    if mass is not None:
        mp = path.with_suffix(".mass")
        atomic_write(mp, mass_text(mass, density=density))
        written.append(mp)
    return written


def write_avl(
    aircraft: Aircraft,
    path: str | Path,
    *,
    mass: MassProperties | None = None,
    density: float = 1.225,
    **kw,
) -> list[Path]:
    """Write ``aircraft`` as an AVL geometry file, its airfoil files beside it and its mass file.

    Parameters
    ----------
    aircraft : Aircraft
        The aircraft in body axes.
    path : str or Path
        The ``.avl`` file; the airfoil ``.dat`` files go beside it.
    mass : MassProperties, optional
        When given, ``<stem>.mass`` is written too, and the CG is the reference point.
    density : float
        Air density in the ``.mass`` file [kg/m^3].
    **kw
        :func:`avl_model`'s other keyword arguments (``section_data``, ``nchord``,
        ``nspan_density``, ``spacing``, ``cdp``, ...).

    Returns
    -------
    list of Path
        The written files, ``.avl`` first.

    Raises
    ------
    AvlExportError
        The lattice would exceed AVL's array limits.
    """
    model = avl_model(aircraft, mass=mass, **kw)
    return write_model(model, path, mass=mass, density=density)
