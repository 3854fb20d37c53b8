"""The whole pipeline in one call: assembly -> geometry -> strips -> aero -> synth.

Used by the CLI, the GUI session and the report, so all three show the same numbers. Errors a
user can cause (bad geometry, untrimmable, no control) are collected as one-line messages; the
stages that could run still return their results.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from geometry.errors import StripsynthError

if TYPE_CHECKING:
    from aero.result import AeroResult
    from geometry.aircraft import Aircraft
    from geometry.assembly import Assembly
    from synth.result import SynthResult
    from synth.safety import SafetyVerdict


@dataclass(frozen=True)
class PipelineResult:
    """What one run produced; ``None`` for a stage that failed or was not reached."""

    assembly: Assembly
    aircraft: Aircraft | None
    aero: AeroResult | None
    synth: SynthResult | None
    errors: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    timings: dict[str, float] = field(default_factory=dict)  # stage -> seconds

    @property
    def ok(self) -> bool:
        return not self.errors

    @property
    def safety(self) -> SafetyVerdict:
        """The export safety gate's verdict (:mod:`synth.safety`)."""
        from synth.safety import assess

        return assess(self.aero, self.synth, self.errors)

    def to_json(self) -> dict:
        """The ``stripsynth analyze --json`` document."""
        doc: dict = {"name": self.assembly.name}
        if self.aero is not None:
            doc.update(self.aero.to_json())
        if self.synth is not None:
            doc.update(self.synth.to_json())
        doc["safety"] = self.safety.to_json()
        doc["errors"] = list(self.errors)
        doc["warnings"] = list(self.warnings)  # aero's and synth's, collected by run_pipeline
        return json_numbers(doc)


#: Significant digits of the numbers in JSON documents.
JSON_DIGITS = 12


def json_numbers(obj: Any, digits: int = JSON_DIGITS) -> Any:
    """``obj`` with every float rounded to ``digits`` significant digits (containers copied):
    an input that went through a unit conversion comes back as given (a 30 deg/s step is
    30.0, not 29.999999999999996 after deg -> rad -> deg), and no result needs more digits."""
    if isinstance(obj, float):
        return float(f"{obj:.{digits}g}") if math.isfinite(obj) else obj
    if isinstance(obj, dict):
        return {k: json_numbers(v, digits) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_numbers(v, digits) for v in obj]
    if isinstance(obj, np.floating | np.integer | np.ndarray):
        return json_numbers(obj.tolist(), digits)
    return obj


def run_pipeline(
    assembly: Assembly,
    *,
    model: str | None = None,
    inviscid: bool = False,
    synthesize: bool = True,
) -> PipelineResult:
    """Run every stage that can run. ``model`` defaults to the file's ``[analysis] model``,
    then "coupled".  Thread-safe; every stage runs under one BLAS thread count
    (:func:`aero.blas.use_blas_threads`), so results do not depend on what other threads run."""
    from aero.blas import use_blas_threads

    use_blas_threads()
    return _run(assembly, model=model, inviscid=inviscid, synthesize=synthesize)


def _run(assembly: Assembly, *, model: str | None, inviscid: bool, synthesize: bool):
    from aero.analysis import analyze
    from geometry.layout import build_aircraft
    from synth.design import synthesize_result

    errors: list[str] = []
    warnings: list[str] = []
    timings: dict[str, float] = {}
    aircraft = aero = synth = None
    analysis = getattr(assembly, "analysis", {}) or {}
    model = model or analysis.get("model", "coupled")

    t0 = time.perf_counter()
    try:
        aircraft = build_aircraft(assembly)
    except StripsynthError as e:
        errors.append(str(e))
    timings["geometry"] = time.perf_counter() - t0

    if aircraft is not None:
        t0 = time.perf_counter()
        try:
            aero = analyze(assembly, model=model, inviscid=inviscid)
            warnings += list(aero.warnings)
        except StripsynthError as e:
            errors.append(str(e))
        timings["aero"] = time.perf_counter() - t0

    if aero is not None and synthesize:
        t0 = time.perf_counter()
        try:
            synth = synthesize_result(aero, getattr(assembly, "design", None))
            errors += [f"{axis}: {msg}" for axis, msg in synth.errors.items()]
            warnings += list(synth.warnings)
        except StripsynthError as e:
            errors.append(str(e))
        timings["synth"] = time.perf_counter() - t0

    return PipelineResult(
        assembly=assembly,
        aircraft=aircraft,
        aero=aero,
        synth=synth,
        errors=tuple(errors),
        warnings=tuple(warnings),
        timings=timings,
    )
