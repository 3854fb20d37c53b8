"""Assembly files (TOML, ``format = 1``): the value object, parsing, validation, writing, edits.

An :class:`Assembly` holds exactly what the file holds (module overrides, not resolved values),
so load -> save -> load round-trips.  Every constructor path (parse, edit operations) ends in
:func:`validate`, which raises a one-line :class:`AssemblyError` naming file, module and field.
Format reference: ``docs/format.md``.  Angles are degrees in the file.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import tomli_w

from geometry.catalog import check_params, load_catalog, module_type
from geometry.conventions import isa_density
from geometry.errors import AssemblyError
from geometry.fileio import atomic_write, read_text
from geometry.strips import DEFAULT_DENSITY

FORMAT = 1
ASSETS = Path(__file__).resolve().parent.parent / "assets"
DEFAULT_AIRCRAFT = ASSETS / "aircraft" / "3seg_twin.toml"

TOP_KEYS = ("format", "name", "flight", "design", "analysis", "module", "mass")
MODULE_KEYS = ("id", "type", "attach", "position")  # everything else in [[module]] is a param
ID_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")
ATTACH_RE = re.compile(r"^([A-Za-z_][A-Za-z0-9_-]*)\.([A-Za-z_][A-Za-z0-9_]*)$")

# name -> (min, max, min_exclusive) sanity limits of the [flight] table
FLIGHT_LIMITS = {
    "airspeed": (0.0, 100.0, True),  # m/s
    "altitude": (-500.0, 11000.0, False),  # m, ISA troposphere
    "density": (0.0, 5.0, True),  # kg/m^3
}

#: Defaults of the ``[design]`` table (consumed by ``synth``).
DESIGN_DEFAULTS: dict[str, Any] = {
    "actuator_tau": 0.05,  # s, first-order servo time constant
    "sample_time": 0.004,  # s, rate-loop period
    "roll": {"wn": "auto", "zeta": 0.7, "step_deg_s": 60.0},
    "pitch": {"wn": "auto", "zeta": 0.7, "step_deg_s": 30.0},
    "yaw": {"wn": "auto", "zeta": 0.7, "step_deg_s": 20.0},
    "law": "robust",  # "robust" | "px4-autotune" (synth.design)
    # the box the gains must hold over (synth.uncertainty): factors, servo tau [s], delay [s]
    "uncertainty": {
        "control_power": [0.75, 1.25],
        "damping": [0.75, 1.25],
        "static_stability": [0.75, 1.25],
        "servo_tau": [0.03, 0.10],
        "delay": [0.0, 0.020],
    },
}
DESIGN_LAWS = ("robust", "px4-autotune")
UNCERTAINTY_LIMITS = {  # (low, high, unit) of each range's ends
    "control_power": (0.0, 10.0, ""),
    "damping": (0.0, 10.0, ""),
    "static_stability": (0.0, 10.0, ""),
    "servo_tau": (0.0, 1.0, "s"),
    "delay": (0.0, 0.1, "s"),
}
DESIGN_LIMITS = {
    "actuator_tau": (0.0, 1.0, "s"),
    "sample_time": (0.0, 0.1, "s"),
    "wn": (0.0, 200.0, "rad/s"),
    "zeta": (0.0, 3.0, ""),
    "step_deg_s": (0.0, 2000.0, "deg/s"),
}
#: Defaults of the optional ``[analysis]`` table.
ANALYSIS_DEFAULTS: dict[str, Any] = {
    "model": "coupled",
    "strip_density": DEFAULT_DENSITY,  # strips per metre of panel
    "spacing": "uniform",
}
ANALYSIS_CHOICES = {"model": ("coupled", "classic"), "spacing": ("uniform", "cosine")}


@dataclass(frozen=True)
class ModuleSpec:
    """One placed module.  ``params`` holds the overrides only, nested like the file.  A non-root
    module without ``attach`` is unattached (excluded from analysis, drawn at ``position``)."""

    id: str
    type: str
    attach: str | None = None  # "host.port"
    params: dict[str, Any] = field(default_factory=dict)
    position: tuple[float, float, float] | None = None  # m, body axes, for unattached modules

    @property
    def host(self) -> tuple[str, str] | None:
        """(host id, port) of ``attach``, None if unattached."""
        if self.attach is None:
            return None
        h, p = self.attach.split(".", 1)
        return h, p


@dataclass(frozen=True)
class PointMass:
    """A concentrated mass [kg] at ``position`` [m, body axes]."""

    name: str
    mass: float
    position: tuple[float, float, float]


@dataclass(frozen=True)
class Assembly:
    """A modular aircraft as written in its file.  The first module is the root."""

    name: str
    flight: dict[str, Any]
    design: dict[str, Any] = field(default_factory=dict)
    modules: tuple[ModuleSpec, ...] = ()
    masses: tuple[PointMass, ...] = ()
    analysis: dict[str, Any] = field(default_factory=dict)
    source: str | None = field(default=None, compare=False)  # file path or "<string>"

    # --- flight point -------------------------------------------------------------------------
    @property
    def airspeed(self) -> float:
        """Design airspeed [m/s]."""
        return float(self.flight["airspeed"])

    @property
    def altitude(self) -> float:
        """ISA altitude [m] (0 when not given)."""
        return float(self.flight.get("altitude", 0.0))

    @property
    def density(self) -> float:
        """Air density [kg/m^3]: ``flight.density`` or ISA at ``flight.altitude`` (default 0)."""
        if "density" in self.flight:
            return float(self.flight["density"])
        return float(isa_density(self.altitude))

    # --- resolved tables ----------------------------------------------------------------------
    @property
    def design_params(self) -> dict[str, Any]:
        """``[design]`` with every default filled in (see :data:`DESIGN_DEFAULTS`)."""
        out = copy.deepcopy(DESIGN_DEFAULTS)
        for k, v in self.design.items():
            if isinstance(v, dict):
                out[k].update(v)
            else:
                out[k] = v
        return out

    @property
    def analysis_params(self) -> dict[str, Any]:
        """``[analysis]`` with every default filled in (see :data:`ANALYSIS_DEFAULTS`)."""
        return {**ANALYSIS_DEFAULTS, **self.analysis}

    # --- modules ------------------------------------------------------------------------------
    @property
    def root(self) -> ModuleSpec:
        return self.modules[0]

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(m.id for m in self.modules)

    def module(self, module_id: str) -> ModuleSpec:
        """The module spec of one module.

        Parameters
        ----------
        module_id : str
            The module's id.

        Returns
        -------
        ModuleSpec

        Raises
        ------
        AssemblyError
            There is no module ``module_id`` (the message lists the ids).
        """
        for m in self.modules:
            if m.id == module_id:
                return m
        raise AssemblyError(
            f"no such module (modules: {', '.join(self.ids)})",
            file=self.source,
            module=module_id,
        )

    @property
    def base_dir(self) -> Path | None:
        """Directory of the assembly file (searched first for airfoil files), None for strings."""
        if self.source is None or self.source.startswith("<"):
            return None
        return Path(self.source).resolve().parent


# ------------------------------------------------------------------------------------------------
# parsing


def _err(msg: str, module: str | None = None, field: str | None = None) -> AssemblyError:
    return AssemblyError(msg, module=module, field=field)


def _vec3(v: Any, module: str | None, fname: str) -> tuple[float, float, float]:
    ok = isinstance(v, list) and len(v) == 3
    ok = ok and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
    if not ok or not all(math.isfinite(x) for x in v):
        raise _err(f"must be [x, y, z] in m, got {v!r}", module, fname)
    if max(abs(x) for x in v) > 100.0:
        raise _err(f"{v!r} is absurd; coordinates must be within 100 m", module, fname)
    return (float(v[0]), float(v[1]), float(v[2]))


def _from_doc(doc: dict[str, Any], source: str) -> Assembly:
    for k in doc:
        if k not in TOP_KEYS:
            raise _err(f"unknown top-level key; allowed: {', '.join(TOP_KEYS)}", field=k)
    if "format" not in doc:
        raise _err(f"missing 'format = {FORMAT}' (first line of an assembly file)", field="format")
    fmt = doc["format"]
    if isinstance(fmt, bool) or fmt != FORMAT:
        raise _err(
            f"unsupported format {fmt!r}; this version reads format = {FORMAT}", None, "format"
        )
    name = doc.get("name", Path(source).stem if not source.startswith("<") else "aircraft")
    if not isinstance(name, str):
        raise _err(f"must be a string, got {name!r}", field="name")
    tables = {}
    for key in ("flight", "design", "analysis"):
        t = doc.get(key, {})
        if not isinstance(t, dict):
            raise _err(f"must be a table [{key}]", field=key)
        tables[key] = t
    raw_modules = doc.get("module", [])
    if not isinstance(raw_modules, list) or not all(isinstance(m, dict) for m in raw_modules):
        raise _err("modules must be [[module]] tables", field="module")
    modules = []
    for i, m in enumerate(raw_modules):
        label = m.get("id") if isinstance(m.get("id"), str) else f"#{i + 1}"
        if "id" not in m:
            raise _err("missing 'id' (a unique name like \"right1\")", f"#{i + 1}", "id")
        if "type" not in m:
            known = ", ".join(load_catalog())
            raise _err(f"missing 'type' (one of: {known})", label, "type")
        if not isinstance(m["type"], str):
            raise _err(f"must be a string, got {m['type']!r}", label, "type")
        attach = m.get("attach")
        if attach is not None and not isinstance(attach, str):
            raise _err(f'must be a string "host.port", got {attach!r}', label, "attach")
        pos = m.get("position")
        pos = None if pos is None else _vec3(pos, label, "position")
        params = {k: v for k, v in m.items() if k not in MODULE_KEYS}
        modules.append(ModuleSpec(m["id"], m["type"], attach, params, pos))
    raw_masses = doc.get("mass", [])
    if not isinstance(raw_masses, list) or not all(isinstance(m, dict) for m in raw_masses):
        raise _err("point masses must be [[mass]] tables", field="mass")
    masses = []
    for i, m in enumerate(raw_masses):
        label = f"mass '{m['name']}'" if isinstance(m.get("name"), str) else f"mass #{i + 1}"
        for k in m:
            if k not in ("name", "mass", "position"):
                raise _err(
                    f"unknown field of [[mass]] {label}; allowed: name, mass, position",
                    field=f"mass.{k}",
                )
        if not isinstance(m.get("name"), str):
            raise _err(f"{label}: missing or non-string 'name'", field="mass.name")
        mv = m.get("mass")
        if isinstance(mv, bool) or not isinstance(mv, int | float):
            raise _err(f"{label}: must be a number in (0, 20] kg, got {mv!r}", field="mass.mass")
        pos = _vec3(m.get("position"), None, "mass.position")
        masses.append(PointMass(m["name"], mv, pos))
    return Assembly(
        name=name,
        flight=tables["flight"],
        design=tables["design"],
        modules=tuple(modules),
        masses=tuple(masses),
        analysis=tables["analysis"],
        source=source,
    )


def parse_assembly(text: str, source: str = "<string>") -> Assembly:
    """Parse and validate assembly TOML text.

    Parameters
    ----------
    text : str
        The TOML document (``docs/format.md``).
    source : str
        The name errors give for the file.

    Returns
    -------
    Assembly
        The validated assembly (its ``source`` is ``source``).

    Raises
    ------
    AssemblyError
        A TOML syntax error or an invalid assembly (one line naming ``source``).
    """
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise AssemblyError(f"TOML syntax error: {e}", file=source) from None
    try:
        asm = _from_doc(doc, source)
    except AssemblyError as e:
        raise e.with_file(source) from None
    return validate(asm)


def load_assembly(path: str | Path) -> Assembly:
    """Read and validate an assembly file (never modifies it).

    Parameters
    ----------
    path : str or Path
        The ``.toml`` assembly file.

    Returns
    -------
    Assembly
        The validated assembly.

    Raises
    ------
    AssemblyError
        The file cannot be read, is not UTF-8 text, or is not a valid assembly.
    """
    return parse_assembly(read_text(path, AssemblyError), str(path))


# ------------------------------------------------------------------------------------------------
# writing


def _literal(v: Any) -> str:
    """A TOML value, inline (tables as ``{ k = v }``) so each module stays one readable block."""
    if isinstance(v, dict):
        if not v:
            return "{}"
        return "{ " + ", ".join(f"{k} = {_literal(x)}" for k, x in v.items()) + " }"
    return tomli_w.dumps({"v": v})[4:].rstrip("\n")


def dumps_assembly(asm: Assembly) -> str:
    """The assembly as TOML text (deterministic; only overrides of catalog defaults are written).

    Parameters
    ----------
    asm : Assembly

    Returns
    -------
    str
        What :func:`load_assembly` reads back as the same assembly.
    """
    head: dict[str, Any] = {"format": FORMAT, "name": asm.name}
    out = [tomli_w.dumps(head)]
    for key in ("flight", "design", "analysis"):
        t = getattr(asm, key)
        if t:
            out.append("\n" + tomli_w.dumps({key: t}))
    for m in asm.modules:
        lines = ["", "[[module]]", f"id = {_literal(m.id)}", f"type = {_literal(m.type)}"]
        if m.attach is not None:
            lines.append(f"attach = {_literal(m.attach)}")
        if m.position is not None:
            lines.append(f"position = {_literal(list(m.position))}")
        lines += [f"{k} = {_literal(v)}" for k, v in m.params.items()]
        out.append("\n".join(lines) + "\n")
    for pm in asm.masses:
        lines = ["", "[[mass]]", f"name = {_literal(pm.name)}", f"mass = {_literal(pm.mass)}"]
        lines.append(f"position = {_literal(list(pm.position))}")
        out.append("\n".join(lines) + "\n")
    return "".join(out)


def save_assembly(asm: Assembly, path: str | Path) -> None:
    """Write an assembly file atomically (temp file in the same directory, then ``os.replace``).

    Parameters
    ----------
    asm : Assembly
        The assembly to write (:func:`dumps_assembly`).
    path : str or Path
        The file; an existing one keeps its permission bits.
    """
    atomic_write(path, dumps_assembly(asm))


# ------------------------------------------------------------------------------------------------
# validation


def _check_number(v: Any, lo: float, hi: float, unit: str, lo_excl: bool, field_: str) -> None:
    rng = f"{'(' if lo_excl else '['}{lo:g}, {hi:g}]" + (f" {unit}" if unit else "")
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise _err(f"must be a number in {rng}, got {v!r}", field=field_)
    if (v <= lo if lo_excl else v < lo) or v > hi:
        raise _err(f"{v:g} is out of range; allowed {rng}", field=field_)


def _validate_flight(flight: dict[str, Any]) -> None:
    for k, v in flight.items():
        if k not in FLIGHT_LIMITS:
            raise _err(
                f"unknown [flight] key; allowed: {', '.join(FLIGHT_LIMITS)}", None, f"flight.{k}"
            )
        lo, hi, excl = FLIGHT_LIMITS[k]
        unit = {"airspeed": "m/s", "altitude": "m", "density": "kg/m^3"}[k]
        _check_number(v, lo, hi, unit, excl, f"flight.{k}")
    if "airspeed" not in flight:
        raise _err("missing design airspeed (m/s) in [flight]", field="flight.airspeed")
    if "altitude" in flight and "density" in flight:
        raise _err("give either altitude (ISA) or density, not both", field="flight.density")


def _validate_design(design: dict[str, Any]) -> None:
    for k, v in design.items():
        f = f"design.{k}"
        if k in ("actuator_tau", "sample_time"):
            lo, hi, unit = DESIGN_LIMITS[k]
            _check_number(v, lo, hi, unit, True, f)
        elif k in ("roll", "pitch", "yaw"):
            if not isinstance(v, dict):
                raise _err(f"must be a table [design.{k}]", field=f)
            for kk, vv in v.items():
                ff = f"{f}.{kk}"
                if kk not in ("wn", "zeta", "step_deg_s"):
                    raise _err("unknown key; allowed: wn, zeta, step_deg_s", field=ff)
                if kk == "wn" and vv == "auto":
                    continue
                if kk == "wn" and isinstance(vv, str):
                    raise _err(
                        f"must be \"auto\" or a number in (0, 200] rad/s, got '{vv}'", field=ff
                    )
                lo, hi, unit = DESIGN_LIMITS[kk]
                _check_number(vv, lo, hi, unit, True, ff)
        elif k == "law":
            if v not in DESIGN_LAWS:
                raise _err(f"must be one of {', '.join(DESIGN_LAWS)}, got {v!r}", field=f)
        elif k == "uncertainty":
            _validate_uncertainty(v, f)
        else:
            allowed = ", ".join(DESIGN_DEFAULTS)
            raise _err(f"unknown [design] key; allowed: {allowed}", field=f)


def _validate_uncertainty(table: Any, f: str) -> None:
    """``[design.uncertainty]``: each key a ``[low, high]`` pair within its limits."""
    if not isinstance(table, dict):
        raise _err("must be a table [design.uncertainty]", field=f)
    for kk, vv in table.items():
        ff = f"{f}.{kk}"
        if kk not in UNCERTAINTY_LIMITS:
            raise _err(f"unknown key; allowed: {', '.join(UNCERTAINTY_LIMITS)}", field=ff)
        if not (isinstance(vv, list) and len(vv) == 2):
            raise _err(f"must be [low, high], got {vv!r}", field=ff)
        lo, hi, unit = UNCERTAINTY_LIMITS[kk]
        for x in vv:
            _check_number(x, lo, hi, unit, False, ff)
        if vv[0] > vv[1]:
            raise _err(f"low {vv[0]} is above high {vv[1]}", field=ff)


def _validate_analysis(analysis: dict[str, Any]) -> None:
    for k, v in analysis.items():
        f = f"analysis.{k}"
        if k in ANALYSIS_CHOICES:
            if v not in ANALYSIS_CHOICES[k]:
                raise _err(
                    f"{v!r} is not allowed; allowed: {', '.join(ANALYSIS_CHOICES[k])}", field=f
                )
        elif k == "strip_density":
            _check_number(v, 0.0, 2000.0, "strips/m", True, f)
        else:
            raise _err(f"unknown [analysis] key; allowed: {', '.join(ANALYSIS_DEFAULTS)}", field=f)


def _validate_modules(asm: Assembly) -> None:
    if not asm.modules:
        raise _err(
            "no modules: the first [[module]] (the root) must be a wing_segment", None, "module"
        )
    seen: set[str] = set()
    base_dir = asm.base_dir  # resolved once (a file-system call), not per module
    for m in asm.modules:
        if not isinstance(m.id, str) or not ID_RE.match(m.id):
            raise _err(
                f"invalid id {m.id!r}: use letters, digits, _ or -, starting with a letter",
                str(m.id),
                "id",
            )
        if m.id in seen:
            raise _err("duplicate id; every module needs its own", m.id, "id")
        seen.add(m.id)
        try:
            module_type(m.type)
            check_params(m.type, m.params, base_dir)
        except AssemblyError as e:
            raise _err(e.message, m.id, e.field) from None
    root = asm.modules[0]
    if root.type != "wing_segment":
        raise _err(
            f"the first module is the root and must be a wing_segment, not a {root.type}",
            root.id,
            "type",
        )
    if root.attach is not None:
        raise _err("the first module is the root: it cannot attach to anything", root.id, "attach")
    _validate_attach(asm)


def own_join_port(module_type_name: str, host_port: str) -> str:
    """The module's own port that joins a host port.

    Parameters
    ----------
    module_type_name : str
        The catalog type of the attaching module.
    host_port : str
        The host's port name ("left", "right", ...).

    Returns
    -------
    str
        A wing segment on ``right`` joins with its ``left`` and vice versa; other modules join
        with their single "mount" port.
    """
    if module_type_name == "wing_segment":
        return {"right": "left", "left": "right"}[host_port]
    mt = load_catalog()[module_type_name]
    return next(n for n, p in mt.ports.items() if p.kind == "mount")


def _validate_attach(asm: Assembly) -> None:
    cat = load_catalog()
    by_id = {m.id: m for m in asm.modules}
    taken: dict[tuple[str, str], str] = {}  # port -> what occupies it (for messages)
    for m in asm.modules:  # parse attach, kinds
        if m.attach is None:
            continue
        mm = ATTACH_RE.match(m.attach)
        if not mm:
            raise _err(f'"{m.attach}" is not "host.port" (e.g. "center.right")', m.id, "attach")
        host_id, port = mm.groups()
        if host_id == m.id:
            raise _err("a module cannot attach to itself", m.id, "attach")
        if host_id not in by_id:
            raise _err(
                f"no module '{host_id}' to attach to (modules: {', '.join(by_id)})", m.id, "attach"
            )
        host_t = cat[by_id[host_id].type]
        want = cat[m.type].attaches_to
        okp = [p for p, s in host_t.ports.items() if s.kind == want]
        if port not in host_t.ports:
            raise _err(
                f"a {host_t.name} has no port '{port}'; its ports: {', '.join(host_t.ports)}"
                + (f" ({m.type} attaches to: {', '.join(okp)})" if okp else ""),
                m.id,
                "attach",
            )
        kind = host_t.ports[port].kind
        if kind != want:
            allowed = f"one of {', '.join(okp)}" if okp else f"no port of a {host_t.name}"
            raise _err(
                f"a {m.type} cannot attach to '{m.attach}' (a {kind} port); it attaches to a "
                f"{want} port: {allowed}",
                m.id,
                "attach",
            )
        if m.type == "wing_segment":
            taken[(m.id, own_join_port(m.type, port))] = f"'{m.id}' joins '{host_id}' there"
    for m in asm.modules:  # occupancy (own joins claimed first, so the message names the join)
        if m.host is None:
            continue
        key = m.host
        if key in taken:
            raise _err(f"port '{m.attach}' is already taken ({taken[key]})", m.id, "attach")
        taken[key] = f"by '{m.id}'"
    rooted: set[str] = set()  # modules with a path to the root (each chain walked once)
    for m in asm.modules:  # cycles
        chain, cur = [m.id], m
        while cur.host is not None and cur.id not in rooted:
            cur = by_id[cur.host[0]]
            if cur.id in chain:
                loop = " -> ".join([*chain[chain.index(cur.id) :], cur.id])
                raise _err(f"attachment cycle {loop}: no path to the root", m.id, "attach")
            chain.append(cur.id)
        rooted.update(chain)


def validate(asm: Assembly) -> Assembly:
    """Check everything: tables, modules, ports, geometry (layout and intersections).

    Parameters
    ----------
    asm : Assembly

    Returns
    -------
    Assembly
        ``asm`` itself, when it is valid.

    Raises
    ------
    AssemblyError
        The first problem found, naming the file (``asm.source``), module and field.
    """
    from geometry.layout import build_aircraft, check_intersections

    try:
        if not isinstance(asm.name, str):
            raise _err("must be a string", field="name")
        _validate_flight(asm.flight)
        _validate_design(asm.design)
        _validate_analysis(asm.analysis)
        for pm in asm.masses:
            try:
                _check_number(pm.mass, 0.0, 20.0, "kg", True, "mass.mass")
            except AssemblyError as e:
                raise _err(f"point mass '{pm.name}': {e.message}", field="mass.mass") from None
        _validate_modules(asm)
        ac = build_aircraft(asm)
        check_intersections(ac)
    except AssemblyError as e:
        raise e.with_file(asm.source or "<assembly>") from None
    return asm


# ------------------------------------------------------------------------------------------------
# pure edit operations (each returns a new validated Assembly)


def _replace_module(asm: Assembly, new: ModuleSpec) -> tuple[ModuleSpec, ...]:
    return tuple(new if m.id == new.id else m for m in asm.modules)


def _plain(v: Any) -> Any:
    """Values as TOML can hold them: numpy scalars -> Python, tuples -> lists, dicts copied."""
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_plain(x) for x in v]
    if hasattr(v, "item") and callable(v.item):  # numpy scalar (GUI widgets may hand these)
        return v.item()
    return v


def _new_id(asm: Assembly, type_name: str) -> str:
    n = 1
    while f"{type_name}{n}" in asm.ids:
        n += 1
    return f"{type_name}{n}"


def add_module(
    asm: Assembly,
    type: str,
    attach: str | None = None,
    module_id: str | None = None,
    params: dict[str, Any] | None = None,
    position: tuple[float, float, float] | None = None,
) -> Assembly:
    """Append a module.

    Parameters
    ----------
    asm : Assembly
    type : str
        Catalog module type ("wing_segment", "tail", ...).
    attach : str, optional
        "host.port" to attach to; None leaves the module unattached at ``position``.
    module_id : str, optional
        Its id; default: the type and the first free number ("wing_segment3").
    params : dict, optional
        Overrides of the catalog defaults (catalog units: m, kg, deg).
    position : (float, float, float), optional
        Where an unattached module lies, body axes [m].

    Returns
    -------
    Assembly
        A new, validated assembly (``asm`` is unchanged).

    Raises
    ------
    AssemblyError
        The result would be invalid (one line: file, module, field).
    """
    mid = module_id if module_id is not None else _new_id(asm, type)
    pos = None if position is None else tuple(float(x) for x in position)
    spec = ModuleSpec(mid, type, attach, _plain(params or {}), pos)
    return validate(replace(asm, modules=(*asm.modules, spec)))


def remove_module(asm: Assembly, module_id: str) -> Assembly:
    """Remove a module; modules attached to it become unattached where they lie (their
    ``position`` set to their current place), keeping their params.  The root cannot go.

    Parameters
    ----------
    asm : Assembly
    module_id : str
        The module to remove (not the first, root module).

    Returns
    -------
    Assembly
        A new, validated assembly (``asm`` is unchanged).

    Raises
    ------
    AssemblyError
        The result would be invalid (one line: file, module, field).
    """
    target = asm.module(module_id)
    if target is asm.modules[0]:
        raise AssemblyError(
            "the root (first) module cannot be removed; remove the others first",
            file=asm.source,
            module=module_id,
        )
    from geometry.layout import build_aircraft, placement

    ac = build_aircraft(asm)
    mods = []
    for m in asm.modules:
        if m.id == module_id:
            continue
        if m.host is not None and m.host[0] == module_id:
            m = replace(m, attach=None, position=placement(ac, m.id))
        mods.append(m)
    return validate(replace(asm, modules=tuple(mods)))


def _set_path(d: dict[str, Any], parts: list[str], value: Any) -> None:
    if len(parts) == 1:
        if value is None:
            d.pop(parts[0], None)
        else:
            d[parts[0]] = copy.deepcopy(value)
        return
    sub = d.get(parts[0])
    if not isinstance(sub, dict):
        if value is None:
            return
        sub = {}
    sub = dict(sub)
    _set_path(sub, parts[1:], value)
    if sub:
        d[parts[0]] = sub
    else:
        d.pop(parts[0], None)


def set_field(asm: Assembly, module_id: str, field: str, value: Any) -> Assembly:
    """Override one parameter of a module, or remove the override.

    Parameters
    ----------
    asm : Assembly
    module_id : str
    field : str
        Dotted parameter path ("span", "horizontal.span", "control.max_deflection"); not one of
        the module keys (``id``, ``type``, ``attach``, ``position``).
    value : any
        The new value in the catalog's unit (m, kg, deg); None removes the override (back to the
        catalog default).

    Returns
    -------
    Assembly
        A new, validated assembly (``asm`` is unchanged).

    Raises
    ------
    AssemblyError
        The result would be invalid (one line: file, module, field).
    """
    m = asm.module(module_id)
    if field in MODULE_KEYS:
        raise AssemblyError(
            f"'{field}' is not a parameter; use set_attach / the module list",
            file=asm.source,
            module=module_id,
            field=field,
        )
    params = copy.deepcopy(m.params)
    _set_path(params, field.split("."), _plain(value))
    return validate(replace(asm, modules=_replace_module(asm, replace(m, params=params))))


def set_attach(
    asm: Assembly,
    module_id: str,
    attach: str | None,
    position: tuple[float, float, float] | None = None,
) -> Assembly:
    """Attach a module to a port, or detach it.

    Parameters
    ----------
    asm : Assembly
    module_id : str
    attach : str or None
        "host.port", or None to detach the module.
    position : (float, float, float), optional
        Where a detached module lies, body axes [m]; default: where it is now.

    Returns
    -------
    Assembly
        A new, validated assembly (``asm`` is unchanged).

    Raises
    ------
    AssemblyError
        The result would be invalid (one line: file, module, field).
    """
    m = asm.module(module_id)
    pos = None if position is None else tuple(float(x) for x in position)
    if attach is None and pos is None:
        from geometry.layout import build_aircraft, placement

        pos = placement(build_aircraft(asm), module_id)
    new = replace(m, attach=attach, position=pos)
    return validate(replace(asm, modules=_replace_module(asm, new)))


def set_flight(asm: Assembly, key: str, value: Any) -> Assembly:
    """Set one ``[flight]`` value; setting altitude drops density and vice versa.

    Parameters
    ----------
    asm : Assembly
    key : str
        "airspeed" [m/s], "altitude" [m] or "density" [kg/m^3].
    value : any
        The value; None removes the key.

    Returns
    -------
    Assembly
        A new, validated assembly (``asm`` is unchanged).

    Raises
    ------
    AssemblyError
        The result would be invalid (one line: file, module, field).
    """
    flight, value = dict(asm.flight), _plain(value)
    if value is None:
        flight.pop(key, None)
    else:
        flight[key] = value
        other = {"altitude": "density", "density": "altitude"}.get(key)
        if other:
            flight.pop(other, None)
    return validate(replace(asm, flight=flight))


def set_design(asm: Assembly, path: str, value: Any) -> Assembly:
    """Set one ``[design]`` value by dotted path.

    Parameters
    ----------
    asm : Assembly
    path : str
        "actuator_tau" [s], "sample_time" [s], "law", "roll.wn" [rad/s], "yaw.step_deg_s"
        [deg/s], ... (``docs/format.md``).
    value : any
        The value in the unit the format gives; None removes it.

    Returns
    -------
    Assembly
        A new, validated assembly (``asm`` is unchanged).

    Raises
    ------
    AssemblyError
        The result would be invalid (one line: file, module, field).
    """
    design = copy.deepcopy(asm.design)
    _set_path(design, path.split("."), _plain(value))
    return validate(replace(asm, design=design))


def set_analysis(asm: Assembly, key: str, value: Any) -> Assembly:
    """Set one ``[analysis]`` value.

    Parameters
    ----------
    asm : Assembly
    key : str
        "model", "strip_density" [strips/m] or "spacing".
    value : any
        The value; None removes it.

    Returns
    -------
    Assembly
        A new, validated assembly (``asm`` is unchanged).

    Raises
    ------
    AssemblyError
        The result would be invalid (one line: file, module, field).
    """
    analysis = dict(asm.analysis)
    _set_path(analysis, [key], _plain(value))
    return validate(replace(asm, analysis=analysis))


def free_ports(asm_or_aircraft, module_type_name: str, exclude: str | None = None) -> list[str]:
    """The ports a module type can attach to now (right kind, not occupied).

    Parameters
    ----------
    asm_or_aircraft : Assembly or Aircraft
        The design (an Aircraft saves laying it out again).
    module_type_name : str
        The catalog type that would attach.
    exclude : str, optional
        A module id: its ports and those of everything hanging on it are left out (so moving
        a module never offers a cycle).

    Returns
    -------
    list of str
        "host.port" strings, attached modules first.
    """
    from geometry.layout import build_aircraft

    ac = (
        build_aircraft(asm_or_aircraft)
        if isinstance(asm_or_aircraft, Assembly)
        else (asm_or_aircraft)
    )
    cat = load_catalog()
    want = module_type(module_type_name).attaches_to
    skip: set[str] = set()
    if exclude is not None:
        skip.add(exclude)
        grew = True
        while grew:
            grew = False
            for child, (host, _) in ac.attachments.items():
                if host in skip and child not in skip:
                    skip.add(child)
                    grew = True
    types = {**ac.module_types, **ac.detached_types}
    out = []
    for mid, t in types.items():
        if mid in skip:
            continue
        for pname, ps in cat[t].ports.items():
            if ps.kind == want and (mid, pname) not in ac.occupied_ports:
                out.append(f"{mid}.{pname}")
    return out
