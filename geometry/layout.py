"""Port graph -> lifting-surface panels and bodies in body axes (rules in ``docs/format.md``).

Body axes (``conventions``): origin at the root segment's leading edge, mid-span; x forward,
y right, z down ("up" is -z).  Lengths m, angles rad inside (degrees in params).
"""

from __future__ import annotations

import math

import numpy as np

from geometry.aircraft import Aircraft, Body, ControlSurface, Panel, Reference, cross3
from geometry.cache import LockedCache
from geometry.catalog import resolve_params
from geometry.errors import AssemblyError

#: The port whose position is a module's ``position`` when it lies unattached.
REFERENCE_PORT = {"wing_segment": "nose", "tail": "front", "vtail": "front", "pod": "rear"}
#: Where an unattached module without ``position`` is drawn: behind the aircraft, one row each.
DETACHED_ORIGIN = np.array([-2.0, 0.0, 0.0])
DETACHED_STEP = np.array([0.0, 0.8, 0.0])

_CACHE = LockedCache(32, name="aircraft")


def _outboard(sign: float, dihedral_deg: float) -> np.ndarray:
    """Unit span direction rising outboard: (0, +-cos G, -sin G) (up is -z)."""
    g = math.radians(dihedral_deg)
    return np.array([0.0, sign * math.cos(g), -math.sin(g)])


def _control(spec: dict | None, gains: dict[str, float]) -> ControlSurface | None:
    if spec is None:
        return None
    return ControlSurface(
        spec["type"], float(spec["chord_fraction"]), float(spec["max_deflection"]), gains
    )


def _wing_gains(ctype: str, side: float) -> dict[str, float]:
    """Control gains of a wing panel on ``side`` (+1 right, -1 left; conventions)."""
    return {
        "aileron": {"aileron": side},
        "flap": {"flap": 1.0},
        "elevon": {"elevator": 1.0, "aileron": side},
    }[ctype]


class _Out:
    """Accumulates panels, bodies and ports of one placement pass."""

    def __init__(self) -> None:
        self.panels: list[Panel] = []
        self.bodies: list[Body] = []
        self.ports: dict[tuple[str, str], np.ndarray] = {}


def _segment(mid: str, p: dict, anchor: np.ndarray, mode: str, out: _Out, analysed: bool):
    """Wing segment.  ``mode`` "root": ``anchor`` is the LE mid-span and the segment rises
    symmetrically (two panels if dihedral != 0); "right"/"left": ``anchor`` is the host port and
    the segment extends to +y / -y."""
    span, chord, dih = p["span"], p["chord"], p["dihedral"]
    ctrl = p["control"]
    if mode == "root":
        h = 0.5 * span
        left, right = anchor + h * _outboard(-1, dih), anchor + h * _outboard(1, dih)
        mid_le = anchor.copy()
        pieces = [(left, right)] if dih == 0 else [(left, mid_le), (mid_le, right)]
        if analysed and ctrl is not None and ctrl["type"] in ("aileron", "elevon"):
            raise AssemblyError(
                f"an {ctrl['type']} needs a side, but the root segment straddles the symmetry "
                "plane; use a flap here or put the control on an outer segment",
                module=mid,
                field="control.type",
            )
    elif mode == "right":
        left, right = anchor, anchor + span * _outboard(1, dih)
        mid_le, pieces = 0.5 * (left + right), [(anchor, right)]
    else:
        left, right = anchor + span * _outboard(-1, dih), anchor
        mid_le, pieces = 0.5 * (left + right), [(left, anchor)]
    new = []
    for a, b in pieces:
        side = float(np.sign(0.5 * (a[1] + b[1])))
        gains = _wing_gains(ctrl["type"], side) if ctrl else {}
        new.append(
            Panel(
                mid,
                "wing",
                "wing",
                a,
                b,
                chord,
                chord,
                p["incidence"],
                p["airfoil"],
                _control(ctrl, gains),
            )
        )
    out.panels += new
    cv = [q.chord_vec for q in new]
    cv_mid = cv[0] + cv[-1]
    cv_mid /= np.linalg.norm(cv_mid)
    out.ports.update(
        {
            (mid, "left"): left,
            (mid, "right"): right,
            (mid, "nose"): mid_le,
            (mid, "boom_left"): left + chord * cv[0],
            (mid, "boom_center"): mid_le + chord * cv_mid,
            (mid, "boom_right"): right + chord * cv[-1],
        }
    )


def _boom(mid: str, p: dict, P: np.ndarray, out: _Out) -> np.ndarray:
    """Boom from ``P`` aft by boom_length to the tail root (LE, ``height`` above P), which it
    returns.  The boom rises with the tail so that it carries it (no gap in meshes or mass)."""
    root = P + np.array([-p["boom_length"], 0.0, -p["height"]])
    out.bodies.append(Body(mid, "boom", P, root, p["boom_diameter"]))
    out.ports[(mid, "front")] = P
    return root


def _tail(mid: str, p: dict, P: np.ndarray, out: _Out) -> None:
    root = _boom(mid, p, P, out)
    hz, vt = p["horizontal"], p["vertical"]
    half = np.array([0.0, 0.5 * hz["span"], 0.0])
    out.panels.append(
        Panel(
            mid,
            f"{mid}.horizontal",
            "horizontal",
            root - half,
            root + half,
            hz["chord"],
            hz["chord"],
            hz["incidence"],
            hz["airfoil"],
            _control(hz["control"], {"elevator": 1.0}),
        )
    )
    top = root + np.array([0.0, 0.0, -vt["height"]])
    out.panels.append(
        Panel(
            mid,
            f"{mid}.vertical",
            "vertical",
            root,
            top,
            vt["chord"],
            vt["chord"],
            0.0,
            vt["airfoil"],
            _control(vt["control"], {"rudder": 1.0}),
        )
    )


def _vtail(mid: str, p: dict, P: np.ndarray, out: _Out) -> None:
    root = _boom(mid, p, P, out)
    c, span, dih = p["chord"], p["span"], p["dihedral"]
    sid = f"{mid}.vtail"
    left_tip, right_tip = root + span * _outboard(-1, dih), root + span * _outboard(1, dih)
    for a, b, side in ((left_tip, root, -1.0), (root, right_tip, 1.0)):
        ctrl = _control(p["control"], {"elevator": 1.0, "rudder": side})
        out.panels.append(Panel(mid, sid, "vtail", a, b, c, c, 0.0, p["airfoil"], ctrl))


def _pod(mid: str, p: dict, P: np.ndarray, out: _Out) -> None:
    out.bodies.append(Body(mid, "pod", P + np.array([p["length"], 0.0, 0.0]), P, p["diameter"]))
    out.ports[(mid, "rear")] = P


def _place(m, p: dict, anchor: np.ndarray, mode: str, out: _Out, analysed: bool) -> None:
    if m.type == "wing_segment":
        _segment(m.id, p, anchor, mode, out, analysed)
    elif m.type == "tail":
        _tail(m.id, p, anchor, out)
    elif m.type == "vtail":
        _vtail(m.id, p, anchor, out)
    elif m.type == "pod":
        _pod(m.id, p, anchor, out)
    else:  # validated before; a new catalog type needs a layout rule here
        raise AssemblyError(f"no layout rule for type '{m.type}'", module=m.id, field="type")


def _reference(panels: list[Panel]) -> Reference:
    """S (xy-projected wing area), b (y extent), MAC c = 2/S int c^2 dy, MAC LE x."""
    S = I2 = Ix = 0.0
    ys = []
    for q in panels:
        if q.kind != "wing":
            continue
        dy = abs(float(q.le_end[1] - q.le_start[1]))
        c0, c1, x0, x1 = q.chord_start, q.chord_end, float(q.le_start[0]), float(q.le_end[0])
        S += 0.5 * (c0 + c1) * dy
        I2 += dy * (c0 * c0 + c0 * c1 + c1 * c1) / 3.0
        cm, xm = 0.5 * (c0 + c1), 0.5 * (x0 + x1)
        Ix += dy * (x0 * c0 + 4.0 * xm * cm + x1 * c1) / 6.0  # Simpson: exact for x*c quadratic
        ys += [float(q.le_start[1]), float(q.le_end[1])]
    if S <= 0.0:
        return Reference(0.0, 0.0, 0.0, 0.0)
    return Reference(S=S, b=max(ys) - min(ys), c=I2 / S, x_mac_le=Ix / S)


def build_aircraft(asm) -> Aircraft:
    """Resolve an (already validated) assembly into panels and bodies in body axes.

    Results are cached per Assembly object (assemblies are immutable; edits make new ones).

    Parameters
    ----------
    asm : Assembly
        A validated :class:`~geometry.assembly.Assembly`.

    Returns
    -------
    Aircraft
        Panels, control surfaces, bodies, ports and the reference S/b/c [m^2, m, m], body axes
        (``geometry.conventions``); the same object for the same assembly.
    """
    key = id(asm)  # safe: the cache holds the assembly, so its id cannot be reused meanwhile
    hit = _CACHE.get(key)
    if hit is not None and hit[0] is asm:
        return hit[1]
    ac = _build(asm)
    got = _CACHE.put(key, (asm, ac))  # another thread's build of the same assembly may win
    return got[1] if got[0] is asm else ac


def _build(asm) -> Aircraft:
    mods = {m.id: m for m in asm.modules}
    params = {m.id: resolve_params(m.type, m.params) for m in asm.modules}
    children: dict[str, list] = {mid: [] for mid in mods}
    attachments: dict[str, tuple[str, str]] = {}
    for m in asm.modules[1:]:
        if m.host is not None and m.host[0] in mods:
            children[m.host[0]].append(m)
            attachments[m.id] = m.host
    root = asm.modules[0]

    def grow(top, anchor: np.ndarray, out: _Out, analysed: bool, order: list[str]) -> None:
        # Breadth-first from ``top``: a host is always placed before what hangs on it.
        queue = [(top, anchor, "root")]
        seen = set()
        while queue:
            m, a, mode = queue.pop(0)
            if m.id in seen:  # a cycle (validation reports it); never loop
                continue
            seen.add(m.id)
            order.append(m.id)
            _place(m, params[m.id], a, mode, out, analysed)
            for c in children[m.id]:
                port = c.host[1]
                if (m.id, port) in out.ports:
                    queue.append((c, out.ports[(m.id, port)], port))

    out, order = _Out(), []
    grow(root, np.zeros(3), out, True, order)
    attached = set(order)
    det, det_order = _Out(), []
    k = 0
    for m in asm.modules[1:]:
        if m.id in attached or m.host is not None:
            continue
        pos = m.position
        anchor = DETACHED_ORIGIN + k * DETACHED_STEP if pos is None else np.array(pos, float)
        k += pos is None
        grow(m, anchor, det, False, det_order)

    occupied = set()
    for child, (host, port) in attachments.items():
        occupied.add((host, port))
        if mods[child].type == "wing_segment":
            occupied.add((child, {"right": "left", "left": "right"}.get(port, port)))
        else:
            occupied.add((child, REFERENCE_PORT[mods[child].type]))
    rank = {m.id: i for i, m in enumerate(asm.modules)}  # panels/bodies in file order
    for o in (out, det):
        o.panels.sort(key=lambda q: rank[q.module_id])
        o.bodies.sort(key=lambda b: rank[b.module_id])
    ids_att = [m.id for m in asm.modules if m.id in attached]
    ids_det = [m.id for m in asm.modules if m.id not in attached]
    return Aircraft(
        name=asm.name,
        panels=tuple(out.panels),
        bodies=tuple(out.bodies),
        reference=_reference(out.panels),
        module_params={i: params[i] for i in ids_att},
        module_types={i: mods[i].type for i in ids_att},
        ports={**out.ports, **det.ports},
        occupied_ports=frozenset(occupied),
        unattached=tuple(ids_det),
        point_masses=tuple((pm.name, float(pm.mass), np.array(pm.position)) for pm in asm.masses),
        attachments=attachments,
        detached_panels=tuple(det.panels),
        detached_bodies=tuple(det.bodies),
        detached_params={i: params[i] for i in ids_det},
        detached_types={i: mods[i].type for i in ids_det},
        base_dir=None if asm.base_dir is None else str(asm.base_dir),
    )


def placement(aircraft: Aircraft, module_id: str) -> tuple[float, float, float]:
    """Where a module lies now, as its ``position``.

    Parameters
    ----------
    aircraft : Aircraft
    module_id : str
        An attached or unattached module.

    Returns
    -------
    (float, float, float)
        Body axes [m]: the LE mid-span of a segment, the boom front of a tail / vtail, the rear
        end of a pod.
    """
    t = aircraft.module_types.get(module_id) or aircraft.detached_types[module_id]
    p = aircraft.ports[(module_id, REFERENCE_PORT[t])]
    return (float(p[0]), float(p[1]), float(p[2]))


# ------------------------------------------------------------------------------------------------
# intersections

_SHRINK = 1e-3  # quads shrink by this fraction about their centre: touching is not crossing
_EPS = 1e-9  # m, plane tolerance


def _quads(panels) -> list[np.ndarray]:
    out = []
    for q in panels:
        cv = q.chord_vec
        a, b = np.asarray(q.le_start, float), np.asarray(q.le_end, float)
        quad = np.array([a, b, b + q.chord_end * cv, a + q.chord_start * cv])
        c = quad.mean(axis=0)
        out.append(c + (quad - c) * (1.0 - _SHRINK))
    return out


def _seg_tri(p0, p1, tri) -> bool:
    """Does segment p0-p1 meet triangle ``tri`` (3,3)?  Coplanar cases handled in 2D."""
    a, b, c = tri
    n = cross3(b - a, c - a)
    nn = np.linalg.norm(n)
    if nn < 1e-15:
        return False
    n = n / nn
    d0, d1 = float(np.dot(p0 - a, n)), float(np.dot(p1 - a, n))
    if abs(d0) < _EPS and abs(d1) < _EPS:
        u = (b - a) / np.linalg.norm(b - a)
        v = cross3(n, u)

        def to2(x):
            return np.array([np.dot(x - a, u), np.dot(x - a, v)])

        return _seg_tri_2d(to2(p0), to2(p1), [to2(a), to2(b), to2(c)])
    if d0 * d1 > 0.0 and abs(d0) >= _EPS and abs(d1) >= _EPS:
        return False
    t = d0 / (d0 - d1) if d0 != d1 else 0.0
    x = p0 + t * (p1 - p0)
    return _in_tri_3d(x, a, b, c, n)


def _in_tri_3d(x, a, b, c, n) -> bool:
    for p, q in ((a, b), (b, c), (c, a)):
        if np.dot(cross3(q - p, x - p), n) < -1e-12:
            return False
    return True


def _cross2(o, a, b) -> float:
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))


def _seg_tri_2d(p0, p1, tri) -> bool:
    def inside(x):
        s = [_cross2(tri[i], tri[(i + 1) % 3], x) for i in range(3)]
        return all(v >= 0 for v in s) or all(v <= 0 for v in s)

    if inside(p0) or inside(p1):
        return True
    for i in range(3):
        q0, q1 = tri[i], tri[(i + 1) % 3]
        d1, d2 = _cross2(q0, q1, p0), _cross2(q0, q1, p1)
        d3, d4 = _cross2(p0, p1, q0), _cross2(p0, p1, q1)
        if d1 * d2 < 0 and d3 * d4 < 0:
            return True
    return False


def _quad_quad(qa, qb) -> bool:
    tris_a = (qa[[0, 1, 2]], qa[[0, 2, 3]])
    tris_b = (qb[[0, 1, 2]], qb[[0, 2, 3]])
    for q, tris in ((qa, tris_b), (qb, tris_a)):
        for i in range(4):
            p0, p1 = q[i], q[(i + 1) % 4]
            if any(_seg_tri(p0, p1, t) for t in tris):
                return True
    return False


def _seg_seg_dist(p1, q1, p2, q2) -> float:
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = float(d1 @ d1), float(d2 @ d2), float(d2 @ r)
    c, b = float(d1 @ r), float(d1 @ d2)
    denom = a * e - b * b
    s = np.clip((b * f - c * e) / denom, 0.0, 1.0) if denom > 1e-15 else 0.0
    t = (b * s + f) / e if e > 1e-15 else 0.0
    if t < 0.0:
        t, s = 0.0, np.clip(-c / a, 0.0, 1.0)
    elif t > 1.0:
        t, s = 1.0, np.clip((b - c) / a, 0.0, 1.0)
    return float(np.linalg.norm(p1 + d1 * s - (p2 + d2 * t)))


def _parts(aircraft: Aircraft) -> dict[str, tuple[list, list]]:
    parts: dict[str, tuple[list, list]] = {mid: ([], []) for mid in aircraft.module_types}
    for q, quad in zip(aircraft.panels, _quads(aircraft.panels), strict=True):
        parts[q.module_id][0].append((q.kind, quad))
    for b in aircraft.bodies:
        s, e = np.asarray(b.start, float), np.asarray(b.end, float)
        c = 0.5 * (s + e)  # shrink bodies too: a boom touching a panel at its port is fine
        parts[b.module_id][1].append(
            (b.kind, c + (s - c) * (1 - _SHRINK), c + (e - c) * (1 - _SHRINK), b.diameter)
        )
    return parts


def _box(quads, bodies) -> tuple[np.ndarray, np.ndarray]:
    pts = [q for _, q in quads] + [np.array([s, e]) for _, s, e, _ in bodies]
    allp = np.vstack(pts)
    r = max([0.5 * d for *_, d in bodies], default=0.0)
    return allp.min(axis=0) - r, allp.max(axis=0) + r


def check_intersections(aircraft: Aircraft) -> None:
    """Check that no two attached modules not joined at a port cross each other.

    Panel quadrilaterals (LE/TE corners) are tested against each other and against body axes,
    and bodies against bodies (axis distance < mean diameter).

    Parameters
    ----------
    aircraft : Aircraft

    Raises
    ------
    AssemblyError
        Naming the two modules that cross.
    """
    joined = {frozenset((c, h)) for c, (h, _) in aircraft.attachments.items()}
    parts = _parts(aircraft)
    ids = [i for i in aircraft.module_types if parts[i][0] or parts[i][1]]
    if not ids:
        return
    boxes = [_box(*parts[i]) for i in ids]
    lo = np.array([b[0] for b in boxes]) - 1e-9
    hi = np.array([b[1] for b in boxes])
    # bounding boxes that overlap, all pairs at once (a 400-segment chain has 80,000 pairs);
    # (j, i) with i < j in the order of the pair loop, so the first hit reported is the same
    overlap = np.all(lo[:, None, :] <= hi[None, :, :], axis=2)
    overlap &= overlap.T
    for j, i in zip(*np.nonzero(np.tril(overlap, -1)), strict=True):
        a_id, b_id = ids[i], ids[j]
        if frozenset((a_id, b_id)) in joined:
            continue
        hit = _first_hit(parts[a_id], parts[b_id])
        if hit:
            raise AssemblyError(
                f"intersects module '{a_id}' (its {hit[1]} crosses the {hit[0]} of "
                f"'{a_id}'); move or resize one of them",
                module=b_id,
                field="attach",
            )


def _first_hit(pa, pb) -> tuple[str, str] | None:
    (qa, ba), (qb, bb) = pa, pb
    for ka, a in qa:
        for kb, b in qb:
            if _quad_quad(a, b):
                return f"{ka} panel", f"{kb} panel"
    for (kq, quad), (kb, s, e, _), flip in [(q, b, False) for q in qa for b in bb] + [
        (q, b, True) for q in qb for b in ba
    ]:
        tris = (quad[[0, 1, 2]], quad[[0, 2, 3]])
        if any(_seg_tri(s, e, t) for t in tris):
            return (f"{kb}", f"{kq} panel") if flip else (f"{kq} panel", f"{kb}")
    for ka, s1, e1, d1 in ba:
        for kb, s2, e2, d2 in bb:
            if _seg_seg_dist(s1, e1, s2, e2) < 0.5 * (d1 + d2):
                return ka, kb
    return None
