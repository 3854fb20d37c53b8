"""Module catalog: types of ``assets/modules/<type>.toml`` (defaults, units, limits, ports).

The catalog is data: each file names the type, the host port kind it attaches to
(``attaches_to``), its fields (``[fields.<name>]``, nested tables under ``fields``) and its ports.
Field values are in file units (m, kg, deg).  Validation of one module's overrides is here too
(:func:`check_params`), so the limits live next to the defaults.
"""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from geometry.airfoils import airfoil_path
from geometry.errors import AssemblyError

MODULE_DIR = Path(__file__).resolve().parent.parent / "assets" / "modules"

FIELD_TYPES = ("float", "string", "airfoil", "choice", "table")


@dataclass(frozen=True)
class FieldSpec:
    """One field of a module type.  ``type`` is one of :data:`FIELD_TYPES`; a ``table`` has
    nested ``fields``; an ``optional`` table is absent (None) unless given in the file."""

    name: str
    type: str
    default: Any = None
    unit: str = ""
    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    max_exclusive: bool = False
    choices: tuple[str, ...] = ()
    required: bool = False  # inside an optional table: must be given when the table is
    optional: bool = False
    description: str = ""
    fields: dict[str, FieldSpec] = field(default_factory=dict)

    def range_text(self) -> str:
        """Allowed range as text, e.g. ``(0, 5] m``."""
        lo = "-inf" if self.min is None else f"{self.min:g}"
        hi = "inf" if self.max is None else f"{self.max:g}"
        lb = "(" if self.min_exclusive or self.min is None else "["
        rb = ")" if self.max_exclusive or self.max is None else "]"
        return f"{lb}{lo}, {hi}{rb}" + (f" {self.unit}" if self.unit else "")


@dataclass(frozen=True)
class PortSpec:
    """A port: ``kind`` "span" | "nose" | "boom" (hosts others) or "mount" (the module's own)."""

    name: str
    kind: str
    description: str = ""


@dataclass(frozen=True)
class ModuleType:
    """A module type of the catalog."""

    name: str
    description: str
    attaches_to: str  # host port kind this module joins
    fields: dict[str, FieldSpec]
    ports: dict[str, PortSpec]

    def host_ports(self) -> tuple[str, ...]:
        """Ports other modules can attach to (every kind but "mount")."""
        return tuple(n for n, p in self.ports.items() if p.kind != "mount")

    def field_spec(self, path: str) -> FieldSpec:
        """Spec of a dotted field path.

        Parameters
        ----------
        path : str
            "span", "horizontal.control.type", ...

        Returns
        -------
        FieldSpec

        Raises
        ------
        KeyError
            No such field.
        """
        specs, spec = self.fields, None
        for part in path.split("."):
            if spec is not None and spec.type != "table":
                raise KeyError(path)
            spec = specs[part]
            specs = spec.fields
        assert spec is not None
        return spec


def _field(name: str, d: dict[str, Any]) -> FieldSpec:
    sub = {k: _field(k, v) for k, v in d.get("fields", {}).items()}
    ftype = d["type"]
    if ftype not in FIELD_TYPES:
        raise ValueError(f"catalog field {name}: bad type {ftype}")
    return FieldSpec(
        name=name,
        type=ftype,
        default=d.get("default"),
        unit=d.get("unit", ""),
        min=d.get("min"),
        max=d.get("max"),
        min_exclusive=d.get("min_exclusive", False),
        max_exclusive=d.get("max_exclusive", False),
        choices=tuple(d.get("choices", ())),
        required=d.get("required", False),
        optional=d.get("optional", False),
        description=d.get("description", ""),
        fields=sub,
    )


def _load(path: Path) -> ModuleType:
    d = tomllib.loads(path.read_text(encoding="utf-8"))
    return ModuleType(
        name=d["name"],
        description=d.get("description", ""),
        attaches_to=d["attaches_to"],
        fields={k: _field(k, v) for k, v in d["fields"].items()},
        ports={k: PortSpec(k, v["kind"], v.get("description", "")) for k, v in d["ports"].items()},
    )


@lru_cache(maxsize=1)
def load_catalog() -> dict[str, ModuleType]:
    """Every module type of ``assets/modules``, by name (cached; do not mutate)."""
    types = {}
    for p in sorted(MODULE_DIR.glob("*.toml")):
        mt = _load(p)
        types[mt.name] = mt
    return types


def module_type(name: str) -> ModuleType:
    """One module type of the catalog.

    Parameters
    ----------
    name : str
        "wing_segment", "tail", ...

    Returns
    -------
    ModuleType

    Raises
    ------
    AssemblyError
        Unknown type (the message lists the known ones).
    """
    cat = load_catalog()
    if name not in cat:
        known = ", ".join(cat)
        raise AssemblyError(f"unknown module type '{name}' (known: {known})", field="type")
    return cat[name]


def _defaults(specs: dict[str, FieldSpec]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, s in specs.items():
        if s.type == "table":
            out[k] = None if s.optional else _defaults(s.fields)
        else:
            out[k] = s.default
    return out


def _merge(specs: dict[str, FieldSpec], overrides: dict[str, Any]) -> dict[str, Any]:
    out = _defaults(specs)
    for k, v in overrides.items():
        s = specs.get(k)
        if s is None:
            continue  # unknown fields are reported by check_params
        if s.type == "table":
            if isinstance(v, dict):
                out[k] = _merge(s.fields, v)
        elif s.type == "float" and isinstance(v, int | float) and not isinstance(v, bool):
            out[k] = float(v)
        else:
            out[k] = v
    return out


def resolve_params(type_name: str, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Every field of a module type: catalog defaults deep-merged with the overrides.

    An optional table (a segment's ``control``) is None unless overridden, then filled with its
    defaults.

    Parameters
    ----------
    type_name : str
    overrides : dict, optional
        The module's parameters from the file.

    Returns
    -------
    dict
        In file units (m, kg, deg), floats as float.
    """
    mt = module_type(type_name)
    return _merge(mt.fields, copy.deepcopy(overrides or {}))


def _check_value(spec: FieldSpec, path: str, v: Any, type_name: str, base_dir) -> None:
    def err(msg: str) -> AssemblyError:
        return AssemblyError(msg, field=path)

    if spec.type == "table":
        if not isinstance(v, dict):
            raise err(f"must be a table, e.g. {path} = {{ ... }}, got {_show(v)}")
        _check_table(spec.fields, v, path + ".", type_name, base_dir)
        if spec.optional:
            missing = [k for k, s in spec.fields.items() if s.required and k not in v]
            if missing:
                choices = ", ".join(spec.fields[missing[0]].choices)
                raise AssemblyError(
                    f"missing '{missing[0]}' (one of: {choices})",
                    field=f"{path}.{missing[0]}",
                )
        return
    if spec.type == "float":
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise err(f"must be a number in {spec.range_text()}, got {_show(v)}")
        if not math.isfinite(v):
            raise err(f"must be a finite number in {spec.range_text()}, got {v}")
        lo_bad = spec.min is not None and (v <= spec.min if spec.min_exclusive else v < spec.min)
        hi_bad = spec.max is not None and (v >= spec.max if spec.max_exclusive else v > spec.max)
        if lo_bad or hi_bad:
            raise err(f"{v:g} is out of range; allowed {spec.range_text()}")
        return
    if not isinstance(v, str):
        raise err(f"must be a string, got {_show(v)}")
    if spec.type == "choice" and v not in spec.choices:
        what = "control type" if spec.name == "type" else "value"
        raise err(
            f"{what} '{v}' is not allowed on a {type_name}; allowed: {', '.join(spec.choices)}"
        )
    if spec.type == "airfoil":
        try:
            airfoil_path(v, base_dir)
        except AssemblyError as e:
            raise err(e.message) from None


def _check_table(specs, d: dict, prefix: str, type_name: str, base_dir) -> None:
    for k, v in d.items():
        s = specs.get(k)
        if s is None:
            allowed = ", ".join(specs)
            raise AssemblyError(
                f"unknown field for a {type_name}; allowed here: {allowed}", field=prefix + k
            )
        _check_value(s, prefix + k, v, type_name, base_dir)


def check_params(
    type_name: str, overrides: dict[str, Any], base_dir: str | Path | None = None
) -> None:
    """Check a module's parameter overrides against the catalog.

    Parameters
    ----------
    type_name : str
    overrides : dict
        The module's parameters from the file.
    base_dir : str or Path, optional
        Where the assembly's own airfoil files live.

    Raises
    ------
    AssemblyError
        Naming the dotted field: unknown field, wrong type, out-of-range value, disallowed
        choice or unknown airfoil.
    """
    mt = module_type(type_name)
    _check_table(mt.fields, overrides, "", type_name, base_dir)


def _show(v: Any) -> str:
    if isinstance(v, bool):
        return f"boolean {str(v).lower()}"
    if isinstance(v, str):
        return f"string '{v}'"
    if isinstance(v, dict):
        return "a table"
    if isinstance(v, list):
        return "an array"
    return repr(v)
