"""Matplotlib drawings of the aircraft for the report: top / side / front views with the strips
coloured by their local lift coefficient, and the spanwise lift distribution at trim.

Body axes (``geometry.conventions``): x forward, y right, z down.  The views are drawn as seen
by an observer: *top* from above with the nose up the page, *side* from the left with the nose
to the right, *front* from ahead (so the right wing is on the left of the picture).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from aero.result import AeroResult
    from geometry.aircraft import Aircraft, Body, Panel
    from geometry.strips import Strips

#: Projection (horizontal, vertical) of body-axis points for each view.
_PROJ = {
    "top": lambda p: np.stack([p[..., 1], p[..., 0]], axis=-1),  # y right, x up
    "side": lambda p: np.stack([p[..., 0], -p[..., 2]], axis=-1),  # x right, -z up
    "front": lambda p: np.stack([-p[..., 1], -p[..., 2]], axis=-1),  # right wing left, -z up
}
_AXIS_LABELS = {
    "top": ("y [m] (right →)", "x [m] (nose ↑)"),
    "side": ("x [m] (nose →)", "−z [m] (up)"),
    "front": ("−y [m] (seen from ahead: right wing ←)", "−z [m] (up)"),
}

SURFACE_COLOR = "#9db4c8"  # lifting surfaces
CONTROL_COLOR = "#e8a33d"  # control surfaces
BODY_COLOR = "#7a7a7a"  # booms and pod
DETACHED_ALPHA = 0.35
CL_CMAP = "coolwarm"


def _new_figure(figsize: tuple[float, float]) -> Figure:
    """A figure not registered with pyplot (no global state, no GUI backend needed)."""
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, layout="constrained")


def _panel_outline(panel: Panel) -> np.ndarray:
    """LE start, LE end, TE end, TE start (body axes)."""
    a, b, c = np.asarray(panel.le_start, float), np.asarray(panel.le_end, float), panel.chord_vec
    return np.array([a, b, b + panel.chord_end * c, a + panel.chord_start * c])


def _control_outline(panel: Panel) -> np.ndarray | None:
    """Hinge line to trailing edge of the panel's control surface, or None."""
    if panel.control is None:
        return None
    f = min(max(panel.control.chord_fraction, 0.0), 1.0)
    a, b, c = np.asarray(panel.le_start, float), np.asarray(panel.le_end, float), panel.chord_vec
    cs, ce = panel.chord_start, panel.chord_end
    return np.array([a + (1 - f) * cs * c, b + (1 - f) * ce * c, b + ce * c, a + cs * c])


def _draw_body(ax: Axes, body: Body, proj, alpha: float = 1.0) -> None:
    """A boom (cylinder) or pod (capsule) as its projected silhouette."""
    from matplotlib.patches import Circle, Polygon

    p0, p1 = proj(np.asarray(body.start, float)), proj(np.asarray(body.end, float))
    r = body.diameter / 2
    d = p1 - p0
    length = float(np.hypot(*d))
    kw = dict(facecolor=BODY_COLOR, edgecolor="#333333", linewidth=0.6, alpha=alpha, zorder=2)
    if length > 1e-9:
        n = np.array([-d[1], d[0]]) / length * r
        ax.add_patch(Polygon([p0 + n, p1 + n, p1 - n, p0 - n], closed=True, **kw))
    if body.kind == "pod" or length <= 1e-9:  # rounded ends, or a boom seen end-on
        for p in (p0, p1):
            ax.add_patch(Circle(p, r, **kw))


def _draw_outlines(ax: Axes, aircraft: Aircraft, view: str, proj) -> None:
    """Panels (control surfaces on top) and bodies, detached ones faint, far to near (painter's
    order for the view direction, so near parts cover far ones)."""
    from matplotlib.patches import Polygon

    panels = [(p, 1.0) for p in aircraft.panels]
    panels += [(p, DETACHED_ALPHA) for p in getattr(aircraft, "detached_panels", ())]
    bodies = [(b, 1.0) for b in aircraft.bodies]
    bodies += [(b, DETACHED_ALPHA) for b in getattr(aircraft, "detached_bodies", ())]
    depth_axis = {"top": (2, 1.0), "side": (1, -1.0), "front": (0, -1.0)}[view]

    def depth(points: np.ndarray) -> float:
        i, s = depth_axis
        return float(-s * np.mean(points[..., i]))

    items = []
    for p, alpha in panels:
        items.append((depth(_panel_outline(p)), "panel", p, alpha))
    for b, alpha in bodies:
        items.append((depth(np.array([b.start, b.end], float)), "body", b, alpha))
    for _, kind, obj, alpha in sorted(items, key=lambda t: t[0], reverse=True):
        if kind == "body":
            _draw_body(ax, obj, proj, alpha)
            continue
        ax.add_patch(
            Polygon(
                proj(_panel_outline(obj)),
                closed=True,
                facecolor=SURFACE_COLOR,
                edgecolor="#2b3d4f",
                linewidth=0.7,
                alpha=alpha,
                zorder=1,
            )
        )
        ctrl = _control_outline(obj)
        if ctrl is not None:
            ax.add_patch(
                Polygon(
                    proj(ctrl),
                    closed=True,
                    facecolor=CONTROL_COLOR,
                    edgecolor="#7a4b00",
                    linewidth=0.5,
                    alpha=alpha,
                    zorder=1.5,
                )
            )


def _draw_strips(ax: Axes, strips: Strips, proj, cl, cl_range):
    """Strip edges as thin chordwise lines (at r_a; the last strip of each panel also at r_b)
    and the quarter-chord segments, coloured by ``cl`` when given; returns the segments'
    ``LineCollection``."""
    from matplotlib.collections import LineCollection

    c = strips.chord[:, None] * strips.chord_vec
    edges = np.stack([strips.r_a - 0.25 * c, strips.r_a + 0.75 * c], axis=1)
    ends = np.stack([strips.r_b - 0.25 * c, strips.r_b + 0.75 * c], axis=1)
    last = np.r_[strips.panel[1:] != strips.panel[:-1], True]
    chordwise = np.concatenate([edges, ends[last]])
    ax.add_collection(
        LineCollection(proj(chordwise), colors="#34495e", linewidths=0.2, alpha=0.35, zorder=3)
    )
    segs = proj(np.stack([strips.r_a, strips.r_b], axis=1))
    if cl is not None:
        lo, hi = cl_range or (float(np.min(cl)), float(np.max(cl)))
        if hi - lo < 1e-6:
            lo, hi = lo - 0.05, hi + 0.05
        if lo < 0 < hi:  # diverging map: white at cl = 0
            lo, hi = -max(-lo, hi), max(-lo, hi)
        lines = LineCollection(segs, cmap=CL_CMAP, linewidths=2.2, zorder=4)
        lines.set_array(np.asarray(cl, float))
        lines.set_clim(lo, hi)
    else:
        lines = LineCollection(segs, colors="#1f4e79", linewidths=1.5, zorder=4)
    ax.add_collection(lines)
    return lines


def _draw_cg_np(ax: Axes, view: str, proj, cg, neutral_point_x) -> None:
    """The CG (circled cross) and, in the top and side views, the neutral point (triangle)."""
    if cg is not None:
        (h, v) = proj(np.asarray(cg, float))
        ax.plot(
            [h],
            [v],
            marker="o",
            markersize=8,
            markerfacecolor="white",
            markeredgecolor="black",
            zorder=6,
            label="CG",
        )
        ax.plot([h], [v], marker="+", markersize=8, color="black", zorder=7)
    if neutral_point_x is not None and view in ("top", "side"):
        np_pt = np.array([neutral_point_x, 0.0, 0.0 if cg is None else float(cg[2])])
        (h, v) = proj(np_pt)
        ax.plot([h], [v], marker="^", markersize=8, color="#c0392b", zorder=6, label="NP")


def draw_view(
    ax: Axes,
    aircraft: Aircraft,
    view: str,
    strips: Strips | None = None,
    cl: np.ndarray | None = None,
    cl_range: tuple[float, float] | None = None,
    cg: np.ndarray | None = None,
    neutral_point_x: float | None = None,
):
    """Draw one view of an aircraft on a matplotlib axes.

    Strips are drawn as their quarter-chord segments (coloured by ``cl`` when given) with thin
    chordwise lines at the strip edges.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    aircraft : Aircraft
    view : {"top", "side", "front"}
    strips : Strips, optional
    cl : ndarray, optional
        (N,) section lift coefficient per strip (the colour).
    cl_range : (float, float), optional
        Colour limits (default the range of ``cl``; symmetric about 0 when it spans 0).
    cg : ndarray, optional
        (3,) CG, body axes [m].
    neutral_point_x : float, optional
        Neutral point, body x [m].

    Returns
    -------
    matplotlib.collections.LineCollection or None
        The strips coloured by ``cl`` (for a colour bar), or None without ``cl``.
    """
    proj = _PROJ[view]
    _draw_outlines(ax, aircraft, view, proj)
    lines = None
    if strips is not None and strips.n:
        lines = _draw_strips(ax, strips, proj, cl, cl_range)
    _draw_cg_np(ax, view, proj, cg, neutral_point_x)
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.margins(0.04)
    ax.set_xlabel(_AXIS_LABELS[view][0])
    ax.set_ylabel(_AXIS_LABELS[view][1])
    ax.set_title(view)
    ax.grid(True, linewidth=0.3, alpha=0.5)
    return lines if cl is not None else None


def _extent(aircraft: Aircraft) -> np.ndarray:
    """Body-axis bounding-box size (dx, dy, dz) of panels and bodies [m]."""
    pts = [_panel_outline(p) for p in aircraft.panels]
    pts += [np.array([b.start, b.end], float) for b in aircraft.bodies]
    if not pts:
        return np.ones(3)
    allp = np.concatenate(pts)
    return np.maximum(np.ptp(allp, axis=0), 0.05)


def views_figure(
    aircraft: Aircraft,
    strips: Strips | None = None,
    cl: np.ndarray | None = None,
    cg: np.ndarray | None = None,
    neutral_point_x: float | None = None,
    title: str | None = None,
) -> Figure:
    """Top view across the full width, front and side views below, one ``cl`` colour bar.

    Parameters
    ----------
    aircraft : Aircraft
    strips : Strips, optional
    cl : ndarray, optional
        (N,) section lift coefficient per strip.
    cg : ndarray, optional
        (3,) CG, body axes [m].
    neutral_point_x : float, optional
        Body x [m].
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    dx, dy, dz = _extent(aircraft)
    fig = _new_figure((11.0, 8.5))
    gs = fig.add_gridspec(2, 2, height_ratios=[1.9, 1.0], width_ratios=[max(dy, 0.1), max(dx, 0.1)])
    axes = {
        "top": fig.add_subplot(gs[0, :]),
        "front": fig.add_subplot(gs[1, 0]),
        "side": fig.add_subplot(gs[1, 1]),
    }
    cl_range = None
    if cl is not None and len(cl):
        cl_range = (float(np.min(cl)), float(np.max(cl)))
    mappable = None
    for view, ax in axes.items():
        m = draw_view(ax, aircraft, view, strips, cl, cl_range, cg, neutral_point_x)
        mappable = mappable or m
    if mappable is not None:
        fig.colorbar(mappable, ax=list(axes.values()), shrink=0.6, label="local section cl at trim")
    if cg is not None or neutral_point_x is not None:
        axes["top"].legend(loc="upper right", fontsize=8)
    if title:
        fig.suptitle(title)
    return fig


def views_figure_for(aero: AeroResult) -> Figure:
    """:func:`views_figure` of an analysis result (strips coloured by cl at trim, CG, NP).

    Parameters
    ----------
    aero : AeroResult

    Returns
    -------
    matplotlib.figure.Figure
    """
    return views_figure(
        aero.aircraft,
        aero.strips,
        aero.strip_loads.cl,
        cg=aero.mass.cg,
        neutral_point_x=aero.neutral_point_x,
        title=f"{aero.aircraft.name}: {aero.strips.n} strips, cl at trim "
        f"(α = {aero.trim.alpha_deg:+.2f}°, CL = {aero.trim.CL:.3f})",
    )


def _vertical(strips: Strips) -> np.ndarray:
    """Strips on (near-)vertical surfaces: no lift at symmetric trim, no meaningful y axis."""
    return np.abs(strips.span_vec[:, 1]) < 0.3


def lift_distribution_figure(aero: AeroResult) -> Figure:
    """Spanwise lift per unit span [N/m] and local cl at trim against y, per lifting surface,
    with the elliptic distribution carrying the same wing lift for comparison.

    Parameters
    ----------
    aero : AeroResult

    Returns
    -------
    matplotlib.figure.Figure
    """
    strips, loads, ac = aero.strips, aero.strip_loads, aero.aircraft
    fig = _new_figure((9.0, 6.5))
    ax_l, ax_c = fig.subplots(2, 1, sharex=True)
    y = strips.r_qc[:, 1]
    vertical = _vertical(strips)
    colors = ["#1f77b4", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf"]
    skipped = []
    for k, name in enumerate(strips.surface_names):
        on = strips.surface == k
        if not on.any():
            continue
        if np.all(vertical[on]):
            skipped.append(name)
            continue
        color = colors[k % len(colors)]
        first = True
        for pi in np.unique(strips.panel[on]):  # one line per panel: no lines across gaps
            sel = on & (strips.panel == pi)
            order = np.argsort(y[sel])
            label = name if first else None
            ax_l.plot(y[sel][order], loads.lift_per_span[sel][order], color=color, label=label)
            ax_c.plot(y[sel][order], loads.cl[sel][order], color=color, label=label)
            first = False

    wing = np.array([ac.panels[i].kind == "wing" for i in strips.panel]) if strips.n else []
    if np.any(wing):
        b = aero.reference.b
        lift = float(np.sum(loads.lift_per_span[wing] * strips.width[wing]))
        yy = np.linspace(-b / 2, b / 2, 201)
        ell = 4 * lift / (np.pi * b) * np.sqrt(np.clip(1 - (2 * yy / b) ** 2, 0, None))
        ax_l.plot(yy, ell, "--", color="gray", linewidth=1, label="elliptic, same wing lift")
    ax_l.set_ylabel("lift per span [N/m]")
    ax_c.set_ylabel("local section cl")
    ax_c.set_xlabel("y [m] (right →)")
    for ax in (ax_l, ax_c):
        ax.grid(True, linewidth=0.3, alpha=0.6)
        ax.axhline(0, color="black", linewidth=0.5)
    note = f" (not shown: {', '.join(skipped)}, vertical)" if skipped else ""
    ax_l.legend(fontsize=8, loc="best")
    ax_l.set_title(
        f"Spanwise loading at trim: V = {aero.airspeed:.1f} m/s, α = {aero.trim.alpha_deg:+.2f}°,"
        f" CL = {aero.trim.CL:.3f}{note}",
        fontsize=10,
    )
    return fig


def save_figure(fig: Figure, path, dpi: int = 110) -> None:
    """Write a figure as PNG atomically (temp file beside ``path``, then rename).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or os.PathLike
    dpi : int
    """
    import io

    from app.report import write_atomic

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    write_atomic(path, buf.getvalue())
