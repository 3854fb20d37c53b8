"""The whole pipeline in one call: assembly -> geometry -> strips -> aero -> synth.

Used by the CLI, the GUI session and the report, so all three show the same numbers. Errors a
user can cause (bad geometry, untrimmable, no control) are collected as one-line messages; the
stages that could run still return their results.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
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


#: Stage progress is worth showing for an analysis of at least this many strips (the dense
#: influence solve grows as N^3: ~0.2 s at 1,500 strips, seconds at the 4,000 limit) ...
PROGRESS_MIN_STRIPS = 1500
#: ... or once this long has passed since the run started [s] (the normal case, ~500 strips,
#: finishes its aerodynamics in tens of ms and says nothing).
PROGRESS_AFTER_S = 1.0

#: ``progress(stage, n_strips)``: the stages of :data:`aero.analysis.STAGES`, then "synthesis";
#: ``n_strips`` < 0: a notice to show whatever the size (the first run's kernel compilation).
Progress = Callable[[str, int], None]

#: What the synthesis says before it compiles its kernels (first run on a machine).
COMPILING = "compiling the synthesis kernels for this machine (first run only, about a minute)"


def kernels_compiled() -> bool | None:
    """Whether numba's cache beside ``synth/`` holds the compiled search, read from the file
    system alone (for a process that does not import numba: the sweep's client).  None when
    numba keeps its cache elsewhere (``NUMBA_CACHE_DIR``, a read-only tree) or for another
    reason cannot be told; a cache of older sources counts as compiled (the worker that finds
    it stale recompiles without notice).  In-process: :func:`synth.memo_kernels.compiled`."""
    import importlib.util
    import os
    import sys
    from pathlib import Path

    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    spec = importlib.util.find_spec("synth")
    if spec is None or not spec.submodule_search_locations:
        return None
    pkg = Path(list(spec.submodule_search_locations)[0])
    cache = pkg / "__pycache__"
    if not os.access(cache if cache.exists() else pkg, os.W_OK):
        return None
    v = sys.version_info
    return any(cache.glob(f"memo_kernels.search-*.py{v.major}{v.minor}.nbi"))


class StageReporter:
    """A ``progress`` callback that passes ``"<stage> (<N> strips)"`` on to ``report`` only for
    long work: :data:`PROGRESS_MIN_STRIPS` strips or more, or :data:`PROGRESS_AFTER_S` after it
    was created (restart it with :meth:`restart` for a new run)."""

    def __init__(self, report: Callable[[str], None], min_strips: int | None = None,
                 after_s: float | None = None):  # fmt: skip
        self.report = report
        self.min_strips = PROGRESS_MIN_STRIPS if min_strips is None else min_strips
        self.after_s = PROGRESS_AFTER_S if after_s is None else after_s
        self.t0 = time.perf_counter()
        self.shown: list[str] = []  # stages reported (tests)

    def restart(self) -> None:
        self.t0 = time.perf_counter()

    def __call__(self, stage: str, n_strips: int) -> None:
        if n_strips < 0:  # a notice: always shown
            self.shown.append(stage)
            self.report(stage)
        elif n_strips >= self.min_strips or time.perf_counter() - self.t0 >= self.after_s:
            self.shown.append(stage)
            self.report(f"{stage} ({n_strips} strips)")


def run_pipeline(
    assembly: Assembly,
    *,
    model: str | None = None,
    inviscid: bool = False,
    synthesize: bool = True,
    progress: Progress | None = None,
) -> PipelineResult:
    """Run every stage that can run. ``model`` defaults to the file's ``[analysis] model``,
    then "coupled".  Thread-safe; every stage runs under one BLAS thread count
    (:func:`aero.blas.use_blas_threads`), so results do not depend on what other threads run.
    ``progress(stage, n_strips)`` is called as each stage starts (see :class:`StageReporter`
    for a callback that stays quiet on fast runs)."""
    result = run_aero_stage(assembly, model=model, inviscid=inviscid, progress=progress)
    if synthesize:
        result = run_synth_stage(result, progress=progress)
    return result


def run_aero_stage(
    assembly: Assembly,
    *,
    model: str | None = None,
    inviscid: bool = False,
    progress: Progress | None = None,
) -> PipelineResult:
    """Geometry and aerodynamics only (``synth`` None): what the configurator shows first."""
    from aero.analysis import analyze
    from aero.blas import use_blas_threads
    from geometry.layout import build_aircraft

    use_blas_threads()
    errors: list[str] = []
    warnings: list[str] = []
    timings: dict[str, float] = {}
    aircraft = aero = None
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
            aero = analyze(assembly, model=model, inviscid=inviscid, progress=progress)
            warnings += list(aero.warnings)
        except StripsynthError as e:
            errors.append(str(e))
        timings["aero"] = time.perf_counter() - t0

    return PipelineResult(
        assembly=assembly,
        aircraft=aircraft,
        aero=aero,
        synth=None,
        errors=tuple(errors),
        warnings=tuple(warnings),
        timings=timings,
    )


def run_synth_stage(result: PipelineResult, *, progress: Progress | None = None) -> PipelineResult:
    """The gains for an aero stage's result (returned unchanged when it has no aero)."""
    if result.aero is None:
        return result
    from aero.blas import use_blas_threads
    from synth.design import synthesize_result

    use_blas_threads()
    errors, warnings = list(result.errors), list(result.warnings)
    synth = None
    if progress is not None:
        from synth.memo_kernels import compiled

        if compiled() is False:
            progress(COMPILING, -1)
        progress("synthesis", int(result.aero.strips.n))
    t0 = time.perf_counter()
    try:
        synth = synthesize_result(result.aero, getattr(result.assembly, "design", None))
        errors += [f"{axis}: {msg}" for axis, msg in synth.errors.items()]
        warnings += list(synth.warnings)
    except StripsynthError as e:
        errors.append(str(e))
    timings = {**result.timings, "synth": time.perf_counter() - t0}
    return replace(result, synth=synth, errors=tuple(errors), warnings=tuple(warnings),
                   timings=timings)  # fmt: skip
