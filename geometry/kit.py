"""Reconfigurable kits: base assemblies and axes of variation, expanded into configurations.

A kit file (TOML, ``format = 1``; ``docs/sweep.md``)::

    format = 1
    name = "trainer kit"
    bases = ["3seg_twin.toml", "5seg_vtail.toml"]   # relative to the kit file

    [[vary]]
    modules = ["tail_l", "tail_r", "vtail"]   # every listed module present in a base
    field = "boom_length"
    values = [0.5, 0.6, 0.7]

    [[vary]]
    flight = "airspeed"                        # or design = "roll.zeta", analysis = "..."
    values = [14.0, 17.0]

The configurations of a base are the Cartesian product of the axes that apply to it (a module
axis applies when at least one of its modules is in the base; flight, design and analysis axes
always apply).  Every configuration is an ordinary :class:`~geometry.assembly.Assembly`,
validated when the kit is expanded, and carries a content-hash id: the same aircraft always
gets the same id, whichever kit (or axis names) produced it.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import itertools
import math
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from geometry.assembly import (
    MODULE_KEYS,
    Assembly,
    _set_path,
    dumps_assembly,
    load_assembly,
    validate,
)
from geometry.errors import AssemblyError, StripsynthError
from geometry.fileio import read_text

FORMAT = 1
TOP_KEYS = ("format", "name", "bases", "vary")
#: What an axis varies: the key naming it in a ``[[vary]]`` table.
AXIS_KINDS = ("modules", "flight", "design", "analysis")
VARY_KEYS = (*AXIS_KINDS, "field", "values", "name")
ID_LENGTH = 12  # hex digits of sha256: 48 bits, collision-free far beyond any kit's size


class KitError(StripsynthError, ValueError):
    """Invalid kit file: ``kit.toml: vary #2 'boom_length': field 'values': message``."""

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        axis: str | None = None,
        field: str | None = None,
    ):
        self.message, self.file, self.axis, self.field = message, file, axis, field
        super().__init__(str(self))

    def __str__(self) -> str:
        parts = [self.file or "<kit>"]
        if self.axis is not None:
            parts.append(self.axis)
        if self.field is not None:
            parts.append(f"field '{self.field}'")
        return ": ".join(parts) + f": {self.message}"


@dataclass(frozen=True)
class Axis:
    """One ``[[vary]]`` table: ``kind`` "modules" (``target`` the module ids, ``field`` the
    dotted parameter), "flight" / "design" / "analysis" (``field`` the dotted key)."""

    index: int  # 1-based position in the file
    kind: str
    field: str
    values: tuple[Any, ...]
    modules: tuple[str, ...] = ()
    column: str = ""  # the result-table column (``name`` or derived, see Kit docs)

    @property
    def label(self) -> str:
        """How errors name the axis: ``vary #2 'boom_length'``."""
        return f"vary #{self.index} '{self.column}'"

    def applies(self, asm: Assembly) -> bool:
        """Whether the axis varies anything in an assembly.

        Parameters
        ----------
        asm : Assembly

        Returns
        -------
        bool
            False only for a module axis none of whose modules ``asm`` has.
        """
        return self.kind != "modules" or any(m in asm.ids for m in self.modules)

    def apply(self, asm: Assembly, value: Any) -> Assembly:
        """An assembly with this axis at one value (not validated).

        Parameters
        ----------
        asm : Assembly
        value : any
            One of the axis' values, in the unit of the field it varies.

        Returns
        -------
        Assembly
            A new assembly; as :func:`~geometry.assembly.set_flight`, setting altitude drops
            density and vice versa.
        """
        parts = self.field.split(".")
        if self.kind == "modules":
            mods = []
            for m in asm.modules:
                if m.id in self.modules:
                    params = copy.deepcopy(m.params)
                    _set_path(params, parts, value)
                    m = replace(m, params=params)
                mods.append(m)
            return replace(asm, modules=tuple(mods))
        table = copy.deepcopy(getattr(asm, self.kind))
        if self.kind == "flight":  # as set_flight: altitude and density exclude each other
            table.pop({"altitude": "density", "density": "altitude"}.get(self.field, ""), None)
        _set_path(table, parts, value)
        return replace(asm, **{self.kind: table})


@dataclass(frozen=True)
class Configuration:
    """One aircraft of a kit: ``base`` (the base's file stem) with ``values`` (axis column ->
    value; axes that do not apply to the base are absent).  ``airfoil_files``: the airfoil
    files it uses that are not shipped ones (coordinates and stored polar, found beside the base
    file): a copy of the configuration's file needs them beside it."""

    id: str
    base: str
    values: dict[str, Any]
    assembly: Assembly
    airfoil_files: tuple[Path, ...] = ()

    @functools.cached_property
    def text(self) -> str:
        """The configuration as an ordinary assembly file (made once)."""
        return dumps_assembly(self.assembly)

    def toml(self) -> str:
        """The configuration as an ordinary assembly file."""
        return self.text


@dataclass(frozen=True)
class Kit:
    """A parsed kit: ``bases`` (stem -> validated assembly, file order) and ``axes``."""

    name: str
    source: str
    bases: dict[str, Assembly]
    axes: tuple[Axis, ...]

    @property
    def columns(self) -> tuple[str, ...]:
        """The axis columns, in file order."""
        return tuple(a.column for a in self.axes)

    def applicable(self, base: str) -> tuple[Axis, ...]:
        """The axes that vary something in one base.

        Parameters
        ----------
        base : str
            The base's file stem.

        Returns
        -------
        tuple of Axis
            In file order.
        """
        return tuple(a for a in self.axes if a.applies(self.bases[base]))

    def count(self, base: str | None = None) -> int:
        """Number of configurations, without building them.

        Parameters
        ----------
        base : str, optional
            A base's file stem; None: all bases.

        Returns
        -------
        int
            The product of the applicable axes' value counts (summed over the bases).
        """
        if base is None:
            return sum(self.count(b) for b in self.bases)
        return math.prod(len(a.values) for a in self.applicable(base))

    def configurations(
        self, limit: int | None = None, *, validate: bool = True
    ) -> list[Configuration]:
        """Every configuration, in a fixed order.

        Bases in file order, then the product of the applicable axes in file order (the last axis
        varying fastest).

        Parameters
        ----------
        limit : int, optional
            Only the first ``limit`` configurations.
        validate : bool
            Check each one (:func:`check_configuration`; the first invalid one raises).  False
            leaves that to the caller (a sweep checks them in parallel), except when an axis varies
            an airfoil (the id needs the resolved files).

        Returns
        -------
        list of Configuration

        Raises
        ------
        KitError
            With ``validate``: the first invalid configuration, named by base and values.
        """
        validate = validate or any(a.field.split(".")[-1] == "airfoil" for a in self.axes)
        base_files = {stem: user_airfoil_files(b) for stem, b in self.bases.items()}
        out: list[Configuration] = []
        for stem, base in self.bases.items():
            axes = self.applicable(stem)
            for combo in itertools.product(*(a.values for a in axes)):
                if limit is not None and len(out) >= limit:
                    return out
                asm = base
                for a, v in zip(axes, combo, strict=True):
                    asm = a.apply(asm, v)
                values = {a.column: v for a, v in zip(axes, combo, strict=True)}
                asm = replace(asm, name=f"{base.name} [{_tag(values)}]" if values else base.name)
                files = base_files[stem]
                if validate:
                    err = check_configuration(asm)
                    if err is not None:
                        raise self.error(stem, values, err)
                    files = user_airfoil_files(asm)
                out.append(Configuration(config_id(asm, files), stem, values, asm, files))
        return out

    def error(self, base: str, values: dict[str, Any], message: str) -> KitError:
        """The one-line error of an invalid configuration.

        Parameters
        ----------
        base : str
            The base's file stem.
        values : dict
            Axis column -> value of the configuration.
        message : str
            Why it is invalid (from :func:`check_configuration`).

        Returns
        -------
        KitError
        """
        return KitError(f"base '{base}' [{_tag(values)}]: {message}", file=self.source)


def _tag(values: dict[str, Any]) -> str:
    return ", ".join(
        f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in values.items()
    )


def check_configuration(asm: Assembly) -> str | None:
    """Whether an assembly is valid, and if not why.

    Parameters
    ----------
    asm : Assembly

    Returns
    -------
    str or None
        None when valid; else the reason, module and field named, without the file.
    """
    try:
        validate(asm)
    except AssemblyError as e:
        return _strip_file(e)
    return None


def user_airfoil_files(asm: Assembly) -> tuple[Path, ...]:
    """The airfoil files a validated assembly takes from beside its file.

    Parameters
    ----------
    asm : Assembly

    Returns
    -------
    tuple of Path
        ``<name>.dat`` and its ``<name>.polar.json`` if any, for every airfoil not from the shipped
        ``assets/airfoils``; sorted by airfoil name.
    """
    from geometry.airfoils import AIRFOIL_DIR, airfoil_path
    from geometry.layout import build_aircraft

    names = sorted({str(p.airfoil) for p in build_aircraft(asm).panels})
    out: list[Path] = []
    for name in names:
        dat = airfoil_path(name, asm.base_dir)
        if dat.parent.resolve() != AIRFOIL_DIR.resolve():
            out.append(dat)
            polar = dat.with_name(dat.stem + ".polar.json")
            if polar.is_file():
                out.append(polar)
    return tuple(out)


def geometry_key(asm: Assembly) -> str:
    """A hash shared by configurations with the same lifting geometry.

    The assembly without its flight point, design settings, point masses and module ``mass``
    values, none of which moves a strip.  Such configurations reuse each other's cached
    aerodynamic influence matrices, so a sweep runs them one after the other in one process.

    Parameters
    ----------
    asm : Assembly

    Returns
    -------
    str
        :data:`ID_LENGTH` hex digits of sha256.
    """
    mods = tuple(
        replace(m, params={k: v for k, v in m.params.items() if k != "mass"}) for m in asm.modules
    )
    bare = replace(asm, name="", flight={}, design={}, masses=(), modules=mods, source=None)
    return hashlib.sha256(dumps_assembly(bare).encode("utf-8")).hexdigest()[:ID_LENGTH]


def config_id(asm: Assembly, airfoil_files: tuple[Path, ...] = ()) -> str:
    """Content hash of an assembly: two assemblies that analyse the same share it.

    The sha256 of its file text without the name (same modules, values, flight, design,
    analysis), and of the bytes of the user airfoil files it uses.

    Parameters
    ----------
    asm : Assembly
    airfoil_files : tuple of Path
        Its user airfoil files (:func:`user_airfoil_files`).

    Returns
    -------
    str
        :data:`ID_LENGTH` hex digits.
    """
    h = hashlib.sha256(dumps_assembly(replace(asm, name="", source=None)).encode("utf-8"))
    for f in airfoil_files:
        h.update(b"\0" + f.name.encode() + b"\0" + f.read_bytes())
    return h.hexdigest()[:ID_LENGTH]


def _strip_file(e: AssemblyError) -> str:
    """An assembly error without its file part (the kit names the base instead)."""
    parts = [] if e.module is None else [f"module '{e.module}'"]
    parts += [] if e.field is None else [f"field '{e.field}'"]
    return ": ".join([*parts, e.message])


def _plain_value(v: Any, where: dict[str, Any]) -> Any:
    """A kit value as an assembly holds it: TOML scalars only; integers as floats, so
    ``values = [14]`` and ``[14.0]`` give the same configuration (every numeric field is a
    float)."""
    if isinstance(v, bool) or isinstance(v, str):
        return v
    if isinstance(v, int | float):
        if not math.isfinite(v):
            raise KitError(f"{v!r} is not a finite number", **where)
        return float(v)
    raise KitError(f"values must be numbers or strings, got {v!r}", **where)


def _axis(i: int, t: Any, source: str) -> Axis:
    label = f"vary #{i}"
    if not isinstance(t, dict):
        raise KitError("must be a [[vary]] table", file=source, axis=label)
    for k in t:
        if k not in VARY_KEYS:
            raise KitError(
                f"unknown key; allowed: {', '.join(VARY_KEYS)}", file=source, axis=label, field=k
            )
    kinds = [k for k in AXIS_KINDS if k in t]
    if len(kinds) != 1:
        raise KitError(
            'give exactly one of modules = [...] (with field), flight = "key", '
            'design = "key", analysis = "key"',
            file=source,
            axis=label,
        )
    kind = kinds[0]
    modules: tuple[str, ...] = ()
    if kind == "modules":
        mods = t["modules"]
        if not isinstance(mods, list) or not mods or not all(isinstance(m, str) for m in mods):
            raise KitError(
                "must be a non-empty list of module ids", file=source, axis=label, field="modules"
            )
        modules = tuple(mods)
        fld = t.get("field")
        if not isinstance(fld, str) or not fld:
            raise KitError(
                'missing or non-string (the module parameter, e.g. "boom_length")',
                file=source,
                axis=label,
                field="field",
            )
        if fld.split(".")[0] in MODULE_KEYS:
            raise KitError(
                f"'{fld}' is not a module parameter", file=source, axis=label, field="field"
            )
        column = f"{modules[0]}.{fld}" if len(modules) == 1 else fld
    else:
        if "field" in t:
            raise KitError(
                f"a {kind} axis names its key in '{kind}', not in 'field'",
                file=source,
                axis=label,
                field="field",
            )
        fld = t[kind]
        if not isinstance(fld, str) or not fld:
            raise KitError(
                f'must be a string (e.g. {kind} = "airspeed")', file=source, axis=label, field=kind
            )
        column = f"{kind}.{fld}"
    name = t.get("name", column)
    if not isinstance(name, str) or not name:
        raise KitError(
            "must be a non-empty string (the result column)", file=source, axis=label, field="name"
        )
    label = f"vary #{i} '{name}'"
    vals = t.get("values")
    if not isinstance(vals, list) or not vals:
        raise KitError("must be a non-empty list", file=source, axis=label, field="values")
    where = {"file": source, "axis": label, "field": "values"}
    values = tuple(_plain_value(v, where) for v in vals)
    if len(set(values)) != len(values):
        raise KitError(f"duplicate values in {vals!r}", **where)
    return Axis(i, kind, fld, values, modules, name)


def parse_kit(text: str, source: str = "<kit>") -> Kit:
    """Parse and validate kit TOML text.

    The file, every base assembly, every axis value on every base it applies to
    (``docs/sweep.md``).

    Parameters
    ----------
    text : str
        The kit document.
    source : str
        The kit file's path: errors name it, and base paths are relative to its directory.

    Returns
    -------
    Kit

    Raises
    ------
    KitError
        One line: file, axis, field.
    """
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise KitError(f"TOML syntax error: {e}", file=source) from None
    for k in doc:
        if k not in TOP_KEYS:
            raise KitError(
                f"unknown top-level key; allowed: {', '.join(TOP_KEYS)}", file=source, field=k
            )
    fmt = doc.get("format")
    if isinstance(fmt, bool) or fmt != FORMAT:
        raise KitError(
            f"missing or unsupported format {fmt!r}; this version reads format = {FORMAT}",
            file=source,
            field="format",
        )
    name = doc.get("name", Path(source).stem)
    if not isinstance(name, str):
        raise KitError(f"must be a string, got {name!r}", file=source, field="name")
    raw_bases = doc.get("bases")
    if (
        not isinstance(raw_bases, list)
        or not raw_bases
        or not all(isinstance(b, str) for b in raw_bases)
    ):
        raise KitError(
            "must be a non-empty list of assembly file paths", file=source, field="bases"
        )
    here = Path(source).parent if not source.startswith("<") else Path.cwd()
    bases: dict[str, Assembly] = {}
    for b in raw_bases:
        path = Path(b) if Path(b).is_absolute() else here / b
        stem = path.stem
        if stem in bases:
            raise KitError(
                f"two bases named '{stem}': give the files distinct names",
                file=source,
                field="bases",
            )
        try:
            bases[stem] = load_assembly(path)
        except AssemblyError as e:
            raise KitError(f"base '{b}': {e}", file=source, field="bases") from None
    raw_vary = doc.get("vary", [])
    if not isinstance(raw_vary, list):
        raise KitError("must be [[vary]] tables", file=source, field="vary")
    axes = tuple(_axis(i + 1, t, source) for i, t in enumerate(raw_vary))
    seen: dict[str, Axis] = {}
    for a in axes:
        if a.column in seen:
            raise KitError(
                f'same column as {seen[a.column].label}; give one of them name = "..."',
                file=source,
                axis=a.label,
            )
        seen[a.column] = a
        if a.kind == "modules" and not any(a.applies(base) for base in bases.values()):
            raise KitError(
                f"none of the modules {', '.join(a.modules)} is in any base",
                file=source,
                axis=a.label,
                field="modules",
            )
    kit = Kit(name, source, bases, axes)
    _check_axis_values(kit)
    return kit


def _check_axis_values(kit: Kit) -> None:
    """Each axis value alone on each base it applies to, so a bad value is named by its axis
    (combinations are checked when the configurations are built)."""
    for stem, base in kit.bases.items():
        for a in kit.applicable(stem):
            for v in a.values:
                try:
                    validate(a.apply(base, v))
                except AssemblyError as e:
                    raise KitError(
                        f"{v!r} on base '{stem}': {_strip_file(e)}", file=kit.source, axis=a.label
                    ) from None


def load_kit(path: str | Path) -> Kit:
    """Read and validate a kit file (never modifies it or its bases).

    Parameters
    ----------
    path : str or Path
        The kit ``.toml`` file.

    Returns
    -------
    Kit

    Raises
    ------
    KitError
        The file cannot be read, is not UTF-8 text, or is not a valid kit.
    """
    return parse_kit(read_text(path, KitError), str(path))
