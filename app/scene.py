"""The 3D scene of the configurator: modules, strips coloured by cl, CG/NP, axes, grid, ports.

Frames
------
viser is z-up; body axes are x forward, y right, z down. Everything of the aircraft lives under
the node ``/aircraft``, rotated by a half turn about x (:data:`AIRCRAFT_WXYZ`), so vertices and
positions are given in body axes and show up with z down: world = ``BODY_TO_WORLD @ body``.
The ground grid and the camera live in world axes.

Scene tree (stable names; the browser tests and screenshots may look them up)::

    /aircraft                      frame, rotation only
    /aircraft/axes                 body axes (red x forward, green y right, blue z down)
    /aircraft/m/<id>               one frame per module (moved while it is dragged)
    /aircraft/m/<id>/fixed         lifting surfaces without their controls
    /aircraft/m/<id>/c<k>          control surface k: frame at the hinge, rotated by the preview
    /aircraft/m/<id>/c<k>/mesh
    /aircraft/m/<id>/b<k>          booms / pod
    /aircraft/strips               finite strips, coloured by local cl at trim
    /aircraft/cg, /aircraft/np     CG and neutral-point markers (+ ``_label``)
    /aircraft/ports                free compatible ports while dragging; ``/aircraft/candidate``
    /grid                          ground grid

Rendering is split from viser callbacks: :class:`SceneView` only draws what it is given; the
app wires clicks and drags to the session.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import viser

    from aero.result import AeroResult
    from geometry.aircraft import Aircraft
    from geometry.mesh import ModuleMesh

#: Body axes -> viser world (half turn about x). ``app.screenshot`` frames views with it.
BODY_TO_WORLD = np.diag([1.0, -1.0, -1.0])
#: The same rotation as a quaternion (w, x, y, z) for the ``/aircraft`` node.
AIRCRAFT_WXYZ = (0.0, 1.0, 0.0, 0.0)

# Meshes receive no shadows: thin lofted surfaces self-shadow into black "acne" under viser's
# directional light (they still cast the ground shadow).
COLOR_SURFACE = (185, 195, 210)
COLOR_CONTROL = (255, 140, 0)
COLOR_BODY = (95, 95, 105)
COLOR_SELECTED = (70, 150, 255)
COLOR_SELECTED_BODY = (40, 100, 200)
COLOR_UNATTACHED = (225, 50, 50)
UNATTACHED_OPACITY = 0.55
COLOR_CG = (20, 20, 20)
COLOR_NP = (200, 0, 200)
COLOR_PORT = (0, 170, 255)
COLOR_CANDIDATE = (0, 210, 70)
STALE_GREY = (150, 150, 150)
#: Strips are drawn this fraction of the local chord off the surface (the quarter-chord line is
#: inside the airfoil, where the mesh would hide it).
STRIP_OFFSET = 0.09
#: Fraction of the chord (from the leading edge) the chordwise strip ticks cover.
CHORDWISE_FRACTION = 0.5
#: Line thickness as a fraction of the (median) strip width.
STRIP_FILL = 0.7


def quat_about(axis: np.ndarray, angle: float) -> tuple[float, float, float, float]:
    """Quaternion of a right-hand rotation about an axis.

    Parameters
    ----------
    axis : ndarray
        (3,) the axis (normalised here).
    angle : float
        [rad].

    Returns
    -------
    (float, float, float, float)
        (w, x, y, z).
    """
    k = np.asarray(axis, float)
    k = k / np.linalg.norm(k)
    s = math.sin(angle / 2.0)
    return (math.cos(angle / 2.0), float(k[0] * s), float(k[1] * s), float(k[2] * s))


def cl_colors(cl: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Colours of section lift coefficients on a blue -> green -> yellow -> red ramp.

    Parameters
    ----------
    cl : ndarray
        (N,) lift coefficients.
    lo, hi : float
        The ramp's ends.

    Returns
    -------
    ndarray
        (N, 3) uint8 RGB.
    """
    stops = np.array(
        [[40, 60, 230], [0, 190, 230], [40, 200, 60], [250, 210, 0], [230, 30, 30]], float
    )
    t = np.clip((np.asarray(cl, float) - lo) / max(hi - lo, 1e-9), 0.0, 1.0) * (len(stops) - 1)
    i = np.minimum(t.astype(int), len(stops) - 2)
    f = (t - i)[:, None]
    return (stops[i] * (1 - f) + stops[i + 1] * f).astype(np.uint8)


def legend_html(lo: float, hi: float, stale: bool) -> str:
    """The strip colour legend (a CSS gradient with the cl range).

    Parameters
    ----------
    lo, hi : float
        The cl range.
    stale : bool
        Mark it stale (the colours are of the last valid analysis).

    Returns
    -------
    str
    """
    ramp = "rgb(40,60,230),rgb(0,190,230),rgb(40,200,60),rgb(250,210,0),rgb(230,30,30)"
    note = " (stale)" if stale else ""
    return (
        "<div style='font-size:0.8em'>strip colour: local c<sub>l</sub> at trim" + note + "<br>"
        f"<div style='height:10px;background:linear-gradient(to right,{ramp})'></div>"
        f"<span>{lo:.2f}</span><span style='float:right'>{hi:.2f}</span></div>"
    )


@dataclass
class _ModuleNodes:
    key: tuple  # identity of the meshes drawn (meshes are cached by geometry.mesh)
    frame: Any
    fixed: Any | None
    controls: list[tuple[Any, Any, Any]]  # (hinge frame, mesh handle, ControlMesh)
    bodies: list[Any]
    attached: bool


@dataclass
class SceneView:
    """Draws a session state into ``server.scene`` (server-level: every tab sees it)."""

    server: viser.ViserServer
    on_click: Callable[[str], None] | None = None  # module id clicked
    on_drag: Callable[[str, Any], None] | None = None  # (module id, SceneNodeDragEvent), async
    modules: dict[str, _ModuleNodes] = field(default_factory=dict)
    selection: str | None = None
    preview: dict[str, float] = field(default_factory=dict)  # control input -> rad
    cl_range: tuple[float, float] = (0.0, 1.0)

    def __post_init__(self) -> None:
        sc = self.server.scene
        sc.configure_environment_map(None)  # cheap headless rendering (notes/viser.md)
        sc.world_axes.visible = False
        sc.add_grid(
            "/grid",
            width=4.0,
            height=4.0,
            cell_size=0.25,
            section_size=1.0,
            position=(0.0, 0.0, -0.45),
        )
        self.root = sc.add_frame("/aircraft", show_axes=False, wxyz=AIRCRAFT_WXYZ)
        self.axes = sc.add_frame("/aircraft/axes", axes_length=0.25, axes_radius=0.006)
        self.strips = None
        self.cg = sc.add_icosphere("/aircraft/cg", radius=0.022, color=COLOR_CG, visible=False)
        # CG and NP lie a few cm apart: CG's text above its marker, NP's below its own (screen
        # space), so the two stay readable from every view
        self.cg_label = sc.add_label(
            "/aircraft/cg_label", "CG", anchor="bottom-center", visible=False
        )
        self.np_marker = sc.add_icosphere(
            "/aircraft/np", radius=0.018, color=COLOR_NP, visible=False
        )
        self.np_label = sc.add_label("/aircraft/np_label", "NP", anchor="top-center", visible=False)
        self.ports = None
        self.candidate = sc.add_icosphere(
            "/aircraft/candidate", radius=0.035, color=COLOR_CANDIDATE, visible=False
        )
        self.server.initial_camera.position = (-1.6, -2.2, 1.5)
        self.server.initial_camera.look_at = (-0.25, 0.0, 0.0)

    # ---------------------------------------------------------------- modules
    def _colors(self, mid: str, attached: bool) -> tuple[tuple, tuple, float]:
        if not attached:
            return COLOR_UNATTACHED, COLOR_UNATTACHED, UNATTACHED_OPACITY
        if mid == self.selection:
            return COLOR_SELECTED, COLOR_SELECTED_BODY, 1.0
        return COLOR_SURFACE, COLOR_BODY, 1.0

    def _bind(self, handle: Any, mid: str) -> None:
        if self.on_click is not None:
            handle.on_click(lambda _e, m=mid: self.on_click(m))
        if self.on_drag is not None:

            async def drag(e, m=mid):  # async: phases arrive in order (notes/viser.md §1)
                await self.on_drag(m, e)

            handle.on_drag(drag)

    def _add_module(self, mid: str, mm: ModuleMesh, frame: Any = None) -> _ModuleNodes:
        sc = self.server.scene
        base = f"/aircraft/m/{mid}"
        surf, body, opacity = self._colors(mid, mm.attached)
        if frame is None:
            frame = sc.add_frame(base, show_axes=False)
        fixed = None
        if len(mm.fixed.faces):
            fixed = sc.add_mesh_simple(
                f"{base}/fixed",
                np.asarray(mm.fixed.vertices, np.float32),
                np.asarray(mm.fixed.faces, np.uint32),
                color=surf,
                opacity=opacity,
                receive_shadow=False,
            )
            self._bind(fixed, mid)
        controls = []
        for k, cm in enumerate(mm.controls):
            a = np.asarray(cm.hinge_a, float)
            hinge = sc.add_frame(f"{base}/c{k}", show_axes=False, position=a)
            color = COLOR_UNATTACHED if not mm.attached else COLOR_CONTROL
            h = sc.add_mesh_simple(
                f"{base}/c{k}/mesh",
                np.asarray(cm.mesh.vertices - a, np.float32),
                np.asarray(cm.mesh.faces, np.uint32),
                color=color,
                opacity=opacity,
                receive_shadow=False,
            )
            self._bind(h, mid)
            controls.append((hinge, h, cm))
        bodies = []
        for k, b in enumerate(mm.bodies):
            h = sc.add_mesh_simple(
                f"{base}/b{k}",
                np.asarray(b.vertices, np.float32),
                np.asarray(b.faces, np.uint32),
                color=body,
                opacity=opacity,
                receive_shadow=False,
            )
            self._bind(h, mid)
            bodies.append(h)
        nodes = _ModuleNodes(_mesh_key(mm), frame, fixed, controls, bodies, mm.attached)
        self._apply_preview(nodes)
        return nodes

    def set_modules(self, meshes: dict[str, ModuleMesh]) -> None:
        """Show exactly these modules; unchanged meshes keep their nodes (only recoloured)."""
        for mid in list(self.modules):
            if mid not in meshes:
                self.modules.pop(mid).frame.remove()
        for mid, mm in meshes.items():
            nodes = self.modules.get(mid)
            if nodes is not None and _same(nodes.key, _mesh_key(mm)):
                nodes.frame.position = (0.0, 0.0, 0.0)  # a drag that changed nothing
                continue
            frame = None
            if nodes is not None:
                # keep the module's frame node and replace its children: a re-added frame did
                # not reliably drop the client-side offset of a finished drag
                for h in (nodes.fixed, *(c[0] for c in nodes.controls), *nodes.bodies):
                    if h is not None:
                        h.remove()
                frame = nodes.frame
                frame.position = (0.0, 0.0, 0.0)
            self.modules[mid] = self._add_module(mid, mm, frame)
        self._recolor()

    def _recolor(self) -> None:
        for mid, n in self.modules.items():
            surf, body, _ = self._colors(mid, n.attached)
            if n.fixed is not None:
                n.fixed.color = surf
            for h in n.bodies:
                h.color = body

    def set_selection(self, mid: str | None) -> None:
        self.selection = mid
        self._recolor()

    def reset_offset(self, mid: str) -> None:
        n = self.modules.get(mid)
        if n is not None:
            n.frame.position = (0.0, 0.0, 0.0)

    # ---------------------------------------------------------------- control preview
    def _apply_preview(self, n: _ModuleNodes) -> None:
        from geometry.mesh import control_deflection

        for hinge, _h, cm in n.controls:
            d = control_deflection(cm.control, self.preview) if n.attached else 0.0
            hinge.wxyz = quat_about(np.asarray(cm.hinge_b) - np.asarray(cm.hinge_a), d)

    def set_preview(self, deflections: dict[str, float]) -> None:
        """Draw every control surface at ``deflections`` (control input -> rad)."""
        self.preview = dict(deflections)
        for n in self.modules.values():
            self._apply_preview(n)

    # ---------------------------------------------------------------- analysis overlays
    def set_analysis(self, aero: AeroResult | None, stale: bool) -> tuple[float, float] | None:
        """Strips coloured by local cl at trim, CG and NP markers; returns the cl range."""
        sc = self.server.scene
        if aero is None:
            if self.strips is not None:
                self.strips.visible = False
            for h in (self.cg, self.cg_label, self.np_marker, self.np_label):
                h.visible = False
            return None
        s = aero.strips
        cl = np.asarray(aero.strip_loads.cl, float)
        lo, hi = (float(cl.min()), float(cl.max())) if len(cl) else (0.0, 1.0)
        if hi - lo < 1e-6:
            lo, hi = lo - 0.05, hi + 0.05
        off = (STRIP_OFFSET * s.chord)[:, None] * s.normal
        qa, qb = s.r_a + off, s.r_b + off
        le = s.r_le + off
        # chordwise ticks over the front half only: the rear shows the mesh, controls, selection
        te = le + (CHORDWISE_FRACTION * s.chord)[:, None] * s.chord_vec
        pts = np.concatenate([np.stack([qa, qb], 1), np.stack([le, te], 1)]).astype(np.float32)
        col = cl_colors(cl, lo, hi)
        if stale:
            col = (0.35 * col + 0.65 * np.array(STALE_GREY)).astype(np.uint8)
        col = np.concatenate([col, col])
        cols = np.repeat(col[:, None, :], 2, axis=1)
        # world-unit thickness just under the strip width: the ticks read as one band per strip
        # (a cl map over the front half) at any zoom, with hairline gaps between strips
        width = float(np.median(s.width)) if len(s.width) else 0.01
        self.strips = sc.add_line_segments(
            "/aircraft/strips", pts, cols, thickness=STRIP_FILL * width, thickness_units="world"
        )
        cg = np.asarray(aero.mass.cg, float)
        npt = np.array([aero.neutral_point_x, 0.0, cg[2]])
        self.cg.position, self.cg_label.position = cg, cg + [0, 0, -0.03]
        self.np_marker.position, self.np_label.position = npt, npt + [0, 0, 0.03]
        for h in (self.cg, self.cg_label, self.np_marker, self.np_label):
            h.visible = True
        self.cl_range = (lo, hi)
        return lo, hi

    # ---------------------------------------------------------------- drag feedback
    def show_ports(self, points: np.ndarray | None) -> None:
        """Free compatible ports while dragging (None hides them)."""
        sc = self.server.scene
        if points is None or len(points) == 0:
            if self.ports is not None:
                self.ports.visible = False
            return
        self.ports = sc.add_point_cloud(
            "/aircraft/ports",
            np.asarray(points, np.float32),
            colors=COLOR_PORT,
            point_size=0.03,
            point_shape="circle",
        )

    def show_candidate(self, position: np.ndarray | None) -> None:
        if position is None:
            self.candidate.visible = False
        else:
            self.candidate.position = tuple(float(v) for v in position)
            self.candidate.visible = True

    def move_module(self, mid: str, offset_body: np.ndarray) -> None:
        n = self.modules.get(mid)
        if n is not None:
            n.frame.position = tuple(float(v) for v in offset_body)


def _mesh_key(mm: ModuleMesh) -> tuple:
    """geometry.mesh caches meshes per panel/body geometry: same objects <=> same geometry.
    The key holds the objects themselves (so their ids cannot be reused while drawn)."""
    return (
        mm.attached,
        mm.fixed,
        *(c.mesh for c in mm.controls),
        *(b for b in mm.bodies),
        *(tuple(np.round(c.hinge_a, 9)) for c in mm.controls),
    )


def _same(a: tuple, b: tuple) -> bool:
    return len(a) == len(b) and all(
        x is y or (isinstance(x, bool | tuple) and x == y) for x, y in zip(a, b, strict=True)
    )


def world_to_body(v) -> np.ndarray:
    """A viser world vector in body axes (the inverse of :data:`BODY_TO_WORLD`).

    Parameters
    ----------
    v : array_like
        (3,).

    Returns
    -------
    ndarray
    """
    return BODY_TO_WORLD.T @ np.asarray(v, float)


def aircraft_meshes(aircraft: Aircraft) -> dict[str, ModuleMesh]:
    """The meshes the scene draws, per module (:func:`geometry.mesh.module_meshes`).

    Parameters
    ----------
    aircraft : Aircraft

    Returns
    -------
    dict of str to ModuleMesh
    """
    from geometry.mesh import module_meshes

    return module_meshes(aircraft, include_detached=True)
