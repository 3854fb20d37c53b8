"""The configurator's edit rules as pure functions: mirrored pairs, new ids, where an added
module goes, drag-and-drop snapping, field-value coercion.

Everything here takes an :class:`~geometry.assembly.Assembly` (and, where positions matter,
its :class:`~geometry.aircraft.Aircraft`) and returns ids, candidates or a new validated
Assembly; nothing holds state. :class:`app.session.Session` keeps the state (history,
selection, the explicit pairs made by Mirror) and calls these.

Mirrored pairs: two modules are a pair when their ids differ only by ``left`` <-> ``right``
(``left1`` / ``right1``, ``tail_left1`` / ``tail_right1``) or by a ``_l`` / ``_r`` suffix, or
when an explicit mapping (``pairs``, both directions) pairs them.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from geometry import assembly as ops
from geometry.aircraft import Aircraft
from geometry.assembly import Assembly
from geometry.errors import AssemblyError, StripsynthError

#: A dragged module snaps to a free compatible port when its join point is this close [m].
SNAP_RADIUS = 0.12
#: |y| below which a point lies on the symmetry plane [m].
PLANE_TOL = 1e-6
#: How far beside the aircraft (body y beyond its outermost port) a module that fits nowhere
#: is placed, unattached [m].
BESIDE_OFFSET = 0.8

Pairs = Mapping[str, str]


class EditError(StripsynthError):
    """An edit that cannot be done on this assembly (mirror the root, detach the root...)."""


@dataclass(frozen=True)
class PortCandidate:
    """A free compatible port a dragged module would snap to."""

    attach: str  # "host.port"
    position: np.ndarray  # (3,) body axes [m], where the host port is
    distance: float  # m, from the dragged module's join point


@dataclass(frozen=True)
class AddPlan:
    """One way to add a module: at ``attach`` (or unattached at ``position``) with id
    ``module_id``, plus its mirrored partner ``pair`` = (id, attach) when there is one."""

    attach: str | None
    position: tuple[float, float, float] | None
    module_id: str
    pair: tuple[str, str] | None = None


# --------------------------------------------------------------------------- names and sides


def mirror_id(module_id: str) -> str | None:
    """The naming partner of ``module_id`` (left <-> right, ``_l`` <-> ``_r``), else None."""
    if "left" in module_id:
        return module_id.replace("left", "right")
    if "right" in module_id:
        return module_id.replace("right", "left")
    for a, b in (("_l", "_r"), ("_r", "_l"), ("_L", "_R"), ("_R", "_L")):
        if module_id.endswith(a):
            return module_id[: -len(a)] + b
    return None


def mirror_port(port: str) -> str:
    """``right`` <-> ``left`` in a port name (``boom_left`` -> ``boom_right``)."""
    if "left" in port:
        return port.replace("left", "right")
    if "right" in port:
        return port.replace("right", "left")
    return port


def other_side(side: str) -> str:
    return "left" if side == "right" else "right"


def side_of_y(y: float) -> str | None:
    """The side of body ``y``: "right" (y > 0), "left", or None on the symmetry plane."""
    return "right" if y > PLANE_TOL else "left" if y < -PLANE_TOL else None


def side(aircraft: Aircraft, module_id: str) -> str | None:
    """Which side ``module_id``'s join point lies on (None: on the symmetry plane)."""
    from geometry.layout import placement

    return side_of_y(float(placement(aircraft, module_id)[1]))


def partner(asm: Assembly, module_id: str, pairs: Pairs | None = None) -> str | None:
    """The mirrored partner of ``module_id`` if it exists in ``asm`` (explicit pair first)."""
    p = (pairs or {}).get(module_id) or mirror_id(module_id)
    return p if p in asm.ids and p != module_id else None


def new_id(asm: Assembly, type_name: str, side: str | None) -> str:
    """A fresh id named for its side, so a mirrored pair survives save/open: ``right2`` (wing
    segments), ``tail_left1``, ``pod_right1``; on the plane ``tail1``. The number is free on
    both sides, so the partner's id (left <-> right) is free too."""
    ids = set(asm.ids)
    stem = {"wing_segment": ""}.get(type_name, f"{type_name}_")
    if side is None:
        stem = type_name
    n = 1
    while f"{stem}{side or ''}{n}" in ids or (side and f"{stem}{other_side(side)}{n}" in ids):
        n += 1
    return f"{stem}{side or ''}{n}"


def mirrored_attach(asm: Assembly, attach: str, pairs: Pairs | None = None) -> str:
    """The mirror image of "host.port": the host's partner (or the host itself, on the plane)
    and the mirrored port name."""
    host, port = attach.split(".", 1)
    mhost = partner(asm, host, pairs) or host
    return f"{mhost}.{mirror_port(port)}"


def subtree(asm: Assembly, module_id: str) -> list[str]:
    """``module_id`` and every module hanging on it (directly or through others), in file
    order after it."""
    kids = [module_id]
    for m in asm.modules:
        if m.host is not None and m.host[0] in kids and m.id not in kids:
            kids.append(m.id)
    return kids


# --------------------------------------------------------------------------- field values


def coerce_field(asm: Assembly, module_id: str, field_path: str, value: Any) -> Any:
    """A value typed into a GUI field -> the catalog type (a number for float fields; text is
    parsed). Raises :class:`AssemblyError` for an unknown field or text that is no number;
    ``None`` (reset to the default) passes through."""
    from geometry.catalog import module_type

    try:
        spec = module_type(asm.module(module_id).type).field_spec(field_path)
    except KeyError:
        raise AssemblyError("no such field", module=module_id, field=field_path) from None
    if value is None or spec.type != "float":
        return value
    if isinstance(value, str):
        try:
            return float(value.strip())
        except ValueError:
            raise AssemblyError(
                f"must be a number in {spec.range_text()}, got '{value}'",
                module=module_id,
                field=field_path,
            ) from None
    if isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    return value


def set_field_pair(
    asm: Assembly, module_id: str, field_path: str, value: Any, partner_id: str | None = None
) -> Assembly:
    """Set a field (coerced) on ``module_id`` and, when given, on its partner: one new
    Assembly (one undo step). ``None`` resets the field to the catalog default. A pair is
    validated once, as a whole (the geometry check is most of an edit's cost, and the
    half-edited aircraft in between is no state anyone sees); a bad value is still refused
    naming ``module_id``."""
    value = coerce_field(asm, module_id, field_path, value)
    if partner_id is None:
        return ops.set_field(asm, module_id, field_path, value)
    from geometry.catalog import check_params

    if field_path in ops.MODULE_KEYS:  # (set_field's own refusal)
        return ops.set_field(asm, module_id, field_path, value)
    mods = {m.id: m for m in asm.modules}
    for mid in (module_id, partner_id):
        m = asm.module(mid)
        params = copy.deepcopy(m.params)
        ops._set_path(params, field_path.split("."), ops._plain(value))
        if mid == module_id:  # the edited module's refusal, as validate words it
            try:
                check_params(m.type, params, asm.base_dir)
            except AssemblyError as e:
                raise AssemblyError(e.message, file=asm.source or "<assembly>", module=mid,
                                    field=e.field) from None  # fmt: skip
        mods[mid] = replace(m, params=params)
    return ops.validate(replace(asm, modules=tuple(mods[m.id] for m in asm.modules)))


# --------------------------------------------------------------------------- add and mirror


def add_plans(
    asm: Assembly,
    aircraft: Aircraft,
    type_name: str,
    near: str,
    *,
    mirrored: bool = True,
    pairs: Pairs | None = None,
) -> list[AddPlan]:
    """Where to try adding a ``type_name`` module, best first: the free compatible ports of
    ``near``, then of the root, then any, nearest to ``near`` first; off the symmetry plane
    and with ``mirrored``, first with the partner on the mirrored port, then alone; last,
    unattached beside the aircraft. (Whether a port works, e.g. without intersections, is
    found by trying: :func:`apply_add`.)"""
    from geometry.layout import placement

    asm.module(near)  # AssemblyError for an unknown id
    free = ops.free_ports(aircraft, type_name)
    ref = np.asarray(placement(aircraft, near), float)
    root = asm.modules[0].id

    def dist(a: str) -> float:
        h, p = a.split(".", 1)
        return float(np.linalg.norm(np.asarray(aircraft.ports[(h, p)]) - ref))

    def owner(a: str) -> str:
        return a.split(".", 1)[0]

    order = sorted(free, key=lambda a: (owner(a) != near, owner(a) != root, dist(a)))
    plans: list[AddPlan] = []
    for a in order:
        h, p = a.split(".", 1)
        s = side_of_y(float(np.asarray(aircraft.ports[(h, p)])[1]))
        mid = new_id(asm, type_name, s)
        if mirrored and s is not None:
            m_at, m_id = mirrored_attach(asm, a, pairs), mirror_id(mid)
            if m_at in free and m_at != a and m_id is not None and m_id not in asm.ids:
                plans.append(AddPlan(a, None, mid, (m_id, m_at)))
        plans.append(AddPlan(a, None, mid))
    plans.append(AddPlan(None, beside(aircraft), new_id(asm, type_name, None)))
    return plans


def beside(aircraft: Aircraft) -> tuple[float, float, float]:
    """A free spot right of the aircraft (for a module that fits nowhere)."""
    pts = np.array(list(aircraft.ports.values()) or [[0.0, 0.0, 0.0]])
    return (float(pts[:, 0].mean()), float(pts[:, 1].max()) + BESIDE_OFFSET, 0.0)


def apply_add(asm: Assembly, type_name: str, plan: AddPlan) -> Assembly:
    """The assembly with ``plan``'s module (and partner) added; AssemblyError if invalid."""
    asm = ops.add_module(asm, type_name, attach=plan.attach, module_id=plan.module_id,
                         position=plan.position)  # fmt: skip
    if plan.pair is not None:
        asm = ops.add_module(asm, type_name, attach=plan.pair[1], module_id=plan.pair[0])
    return asm


def add_first_fit(asm: Assembly, type_name: str, plans: list[AddPlan]) -> tuple[Assembly, AddPlan]:
    """The first plan that gives a valid assembly (the first plan's error if none does)."""
    first: AssemblyError | None = None
    for plan in plans:
        try:
            return apply_add(asm, type_name, plan), plan
        except AssemblyError as e:
            first = first or e
    assert first is not None
    raise first


def mirror_module(
    asm: Assembly, aircraft: Aircraft, module_id: str, pairs: Pairs | None = None
) -> tuple[Assembly, str]:
    """Create (or re-sync) the mirrored partner of ``module_id``: the same params, the mirrored
    port (the host's partner, or the same host on the symmetry plane) and, when unattached, the
    mirrored position. Returns (new assembly, partner id). :class:`EditError` for the root or a
    module on the symmetry plane without a partner."""
    m = asm.module(module_id)
    if module_id == asm.modules[0].id:
        raise EditError(f"'{module_id}' is the root (on the symmetry plane)")
    existing = partner(asm, module_id, pairs)
    if existing is None and side(aircraft, module_id) is None:
        raise EditError(f"'{module_id}' lies on the symmetry plane: nothing to mirror")
    if existing is not None:
        p = asm.module(existing)
        new = replace(p, params=copy.deepcopy(m.params))
        mods = tuple(new if x.id == existing else x for x in asm.modules)
        return ops.validate(replace(asm, modules=mods)), existing
    pid = mirror_id(module_id) or f"{module_id}_mirror"
    attach = mirrored_attach(asm, m.attach, pairs) if m.attach else None
    pos = None
    if m.attach is None and m.position is not None:
        pos = (m.position[0], -m.position[1], m.position[2])
    new_asm = ops.add_module(asm, m.type, attach=attach, module_id=pid, params=m.params,
                             position=pos)  # fmt: skip
    return new_asm, pid


# --------------------------------------------------------------------------- drag and drop


def snap_candidate(
    asm: Assembly, aircraft: Aircraft, module_id: str, position, radius: float = SNAP_RADIUS
) -> PortCandidate | None:
    """The free compatible port ``module_id`` would snap to if dropped with its join point at
    ``position`` (body axes), or None (the root never snaps). Its own current port counts as
    free; of coincident ports (``center.boom_left`` / ``left1.boom_right``) the current one
    wins."""
    from geometry.assembly import own_join_port
    from geometry.layout import placement

    m = asm.module(module_id)
    if module_id == asm.modules[0].id:
        return None
    join = np.asarray(placement(aircraft, module_id), float)
    delta = np.asarray(position, float) - join
    cands = ops.free_ports(aircraft, m.type, exclude=module_id)
    if m.attach is not None and m.attach not in cands:
        cands.append(m.attach)
    best, best_rank = None, 0.0
    for a in cands:
        host, port = a.split(".", 1)
        hp = aircraft.ports.get((host, port))
        own = aircraft.ports.get((module_id, own_join_port(m.type, port)))
        if hp is None:
            continue
        # the port the module would join with, moved by the drag
        mine = (np.asarray(own) if own is not None else join) + delta
        d = float(np.linalg.norm(np.asarray(hp) - mine))
        rank = d - (1e-3 if a == m.attach else 0.0)
        if d <= radius and (best is None or rank < best_rank):
            best, best_rank = PortCandidate(a, np.asarray(hp, float), d), rank
    return best


def drop(
    asm: Assembly, aircraft: Aircraft, module_id: str, position
) -> tuple[Assembly, str | None]:
    """Release a dragged module with its join point at ``position``: attached to the snap
    candidate (returns its "host.port"), else detached to lie there (None). The root cannot
    be detached (:class:`EditError`). An unchanged attach returns ``asm`` itself."""
    cand = snap_candidate(asm, aircraft, module_id, position)
    if cand is not None:
        if cand.attach == asm.module(module_id).attach:
            return asm, cand.attach
        return ops.set_attach(asm, module_id, cand.attach), cand.attach
    if module_id == asm.modules[0].id:
        raise EditError(f"'{module_id}' is the root: it cannot be detached")
    pos = tuple(float(v) for v in position)
    return ops.set_attach(asm, module_id, None, position=pos), None
