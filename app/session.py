"""The headless configurator session: assembly, undo history, file, selection, one worker.

The GUI (``app.server``), the tests and the benchmark drive this object; it never imports viser.

Threading model
---------------
Edits run in the caller's thread (a viser callback, a test): they apply a pure edit op of
``geometry.assembly`` / ``geometry.edits`` under a short lock, bump ``version`` and wake the
worker. The worker thread always computes the *newest* assembly (bursts of slider events
coalesce into one run) and calls the listeners with a :class:`SessionState` snapshot *from
its thread* (the GUI renders there, so the viser event loop never waits on analysis), then
autosaves. With the default pipeline a run is pushed in three phases: "geometry" (meshes,
before any analysis), "aero" (strips, derivatives, modes; ``synth_pending``: the gains are
"updating"), then "result" from the synthesis thread, which designs the gains of the newest aero
result and publishes them only while that result is still the newest assembly's (an edit
meanwhile drops them; its own aero result follows). A ``compute`` given to the session runs in
one phase ("geometry", "result"). Long stages are announced as "progress" events
(``state.stage``). :meth:`wait_idle` returns once the newest version has been computed and
published with its gains.

Mirrored pairs
--------------
Two modules are a pair when their ids differ only by ``left`` <-> ``right`` (``left1`` /
``right1``, ``tail_left1`` / ``tail_right1``) or by a ``_l`` / ``_r`` suffix, or when
:meth:`Session.mirror` paired them explicitly (a session-level mapping, not saved in the file;
modules added by the session get side-named ids so pairs survive save/open). With
``mirror_edits`` on (the default), :meth:`Session.set_field` on one applies to both, in one
undo step.
"""

from __future__ import annotations

import logging
import os
import tempfile
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from app.recovery import Recovery, RecoveryStore
from geometry import edits
from geometry.edits import SNAP_RADIUS, EditError, PortCandidate, mirror_id, mirror_port
from geometry.errors import AssemblyError

if TYPE_CHECKING:
    from app.pipeline import PipelineResult
    from geometry.aircraft import Aircraft
    from geometry.assembly import Assembly

log = logging.getLogger(__name__)

#: Undo steps kept (the issue asks for at least 50).
HISTORY_LIMIT = 200
#: While edits stream in (an aero result within :data:`STREAM_GAP_S` of the previous one: a
#: dragged slider sends 20 per second), a synthesis starts only once no newer aero result has
#: come for this fraction of the last synthesis' duration, at most :data:`SYNTH_SETTLE_MAX_S`:
#: a 1.5 s synthesis is not started for every step only to be dropped (the CPU goes to the
#: aerodynamics of the newest step), a fast one (tens of ms) waits a few ms. A single edit's
#: synthesis starts at once.
SYNTH_SETTLE_FRACTION = 0.1
SYNTH_SETTLE_MAX_S = 0.1
STREAM_GAP_S = 0.3
#: Largest assembly file accepted from an upload [bytes].
MAX_UPLOAD_BYTES = 1_000_000
#: Export kinds of :meth:`Session.export` -> file suffix.
EXPORT_KINDS = {
    "toml": ".toml",
    "params": ".params",
    "parm": ".parm",
    "stl": ".stl",
    "glb": ".glb",
    "avl": ".avl",
    "report": ".html",
}


class SessionError(EditError):
    """A session operation that cannot be done now (nothing to save to, no gains yet...)."""


__all__ = ["SNAP_RADIUS", "PortCandidate", "Session", "SessionError", "SessionState",
           "mirror_id", "mirror_port"]  # fmt: skip


@dataclass(frozen=True)
class SessionState:
    """What listeners get: a consistent snapshot (never mutated)."""

    version: int  # edit counter of ``assembly``
    assembly: Assembly
    result: PipelineResult | None  # newest computed result (may be older than ``assembly``)
    valid: PipelineResult | None  # newest result with an aero analysis and gains
    path: Path | None
    dirty: bool
    selection: str | None
    can_undo: bool
    can_redo: bool
    computed_version: int = -1  # version ``result`` belongs to
    # ``result`` has its aerodynamics; its gains are being designed (progressive push): show
    # them as "updating", never an older design's gains as current
    synth_pending: bool = False
    stage: str | None = None  # the long stage running now ("influence solve (3000 strips)")

    @property
    def stale(self) -> bool:
        """The newest computed assembly failed: ``valid`` is an older analysis."""
        return self.valid is not None and self.valid is not self.result and not self.synth_pending

    @property
    def shown_aero(self):
        """The aerodynamics to draw: the current result's while its gains are designed, else
        the newest valid analysis' (stale or not)."""
        if self.synth_pending and self.result is not None:
            return self.result.aero
        return self.valid.aero if self.valid is not None else None

    @property
    def current(self) -> bool:
        """``result`` belongs to ``assembly`` (nothing newer is being computed)."""
        return self.computed_version == self.version


def _is_valid(result: PipelineResult) -> bool:
    return result.aero is not None and result.synth is not None


def default_compute(assembly: Assembly, progress=None) -> PipelineResult:
    from app.pipeline import run_pipeline

    return run_pipeline(assembly, progress=progress)


def _failed(assembly: Assembly, message: str) -> PipelineResult:
    from app.pipeline import PipelineResult

    return PipelineResult(assembly, None, None, None, errors=(message,))


Listener = Callable[[str, SessionState], None]


@dataclass
class _Worker:
    thread: threading.Thread | None = None
    synth_thread: threading.Thread | None = None  # staged (default) pipeline only
    stop: bool = False
    busy: bool = False
    synth_busy: bool = False
    synth_job: tuple[int, PipelineResult, float] | None = None  # (version, aero result, t0)
    awaiting_gains: int = -1  # version whose aero result is shown and whose gains are awaited
    job_posted: float = 0.0  # perf_counter when ``synth_job`` was posted
    streaming: bool = False  # that job followed the previous one within STREAM_GAP_S
    last_synth_s: float = 0.0  # how long the last synthesis took
    computed: int = -1  # version of the newest computed result (aero stage when staged)
    published: int = -1  # version of the newest published result
    autosaved: int = 0  # version last autosaved (0: the loaded file needs no recovery)
    owns_recovery: bool = False  # this session wrote the recovery file (so it may remove it)
    timings: list[float] = field(default_factory=list)  # compute+publish seconds, newest last


class Session:
    """One user's configurator state (see the module docstring).

    ``compute`` (default :func:`app.pipeline.run_pipeline`) maps an assembly to a result;
    ``recovery`` is a :class:`RecoveryStore`, or None to disable autosave; ``start=False``
    leaves the worker stopped until :meth:`start` (tests of pure edits)."""

    def __init__(
        self,
        assembly: Assembly | str | os.PathLike | None = None,
        path: str | os.PathLike | None = None,
        *,
        compute: Callable[[Assembly], PipelineResult] | None = None,
        recovery: RecoveryStore | None | bool = True,
        start: bool = True,
        mirror_edits: bool = True,
    ):
        from geometry import assembly as ops

        self._ops = ops
        if assembly is None:
            assembly = ops.DEFAULT_AIRCRAFT
        if isinstance(assembly, str | os.PathLike):
            path = assembly if path is None else path
            assembly = ops.load_assembly(assembly)
        self._lock = threading.RLock()
        self._cond = threading.Condition(self._lock)
        # serialises the worker's autosave with save(): a save must never be followed by a
        # stale autosave that re-creates the recovery file of the edits it just saved
        self._autosave_lock = threading.Lock()
        self._assembly: Assembly = assembly
        self._saved: Assembly | None = assembly  # what the file on disk holds (dirty = differs)
        self._path: Path | None = Path(path) if path is not None else None
        self._undo: list[tuple[Assembly, str | None]] = []
        self._redo: list[tuple[Assembly, str | None]] = []
        self._selection: str | None = None
        self._version = 0
        self._result: PipelineResult | None = None
        self._valid: PipelineResult | None = None
        self._pairs: dict[str, str] = {}  # explicit mirror pairs (both directions)
        self.last_added: tuple[str, ...] = ()  # ids the newest add_module created
        self.mirror_edits = mirror_edits
        self._compute = compute or default_compute
        # the default pipeline runs in two stages on two threads (progressive push): the
        # worker publishes geometry + aerodynamics, the synthesis thread then adds the gains
        self._staged = compute is None
        self._publish_lock = threading.Lock()  # worker-thread emits, in version order
        self._stage: str | None = None
        self._listeners: list[Listener] = []
        self._w = _Worker()
        self._aircraft_cache: tuple[Assembly, Aircraft] | None = None
        if recovery is True:
            recovery = RecoveryStore()
        self.recovery: RecoveryStore | None = recovery or None
        if start:
            self.start()

    # ------------------------------------------------------------------ properties / snapshot
    @property
    def assembly(self) -> Assembly:
        return self._assembly

    @property
    def path(self) -> Path | None:
        return self._path

    @property
    def dirty(self) -> bool:
        return self._saved is None or self._assembly != self._saved

    @property
    def selection(self) -> str | None:
        return self._selection

    @property
    def version(self) -> int:
        return self._version

    @property
    def result(self) -> PipelineResult | None:
        return self._result

    @property
    def valid_result(self) -> PipelineResult | None:
        return self._valid

    @property
    def timings(self) -> list[float]:
        """Worker seconds per run (compute + publish), newest last (benchmark)."""
        return list(self._w.timings)

    def state(self) -> SessionState:
        with self._lock:
            return SessionState(
                version=self._version,
                assembly=self._assembly,
                result=self._result,
                valid=self._valid,
                path=self._path,
                dirty=self.dirty,
                selection=self._selection,
                can_undo=bool(self._undo),
                can_redo=bool(self._redo),
                computed_version=self._w.computed,
                synth_pending=self._synth_pending(),
                stage=self._stage,
            )

    def _synth_pending(self) -> bool:
        """Lock held: the shown result has its aerodynamics and its gains are being designed."""
        r = self._result
        return (
            r is not None
            and r.synth is None
            and self._w.awaiting_gains >= 0
            and self._w.awaiting_gains == self._w.computed
        )

    def subscribe(self, listener: Listener) -> Callable[[], None]:
        """Call ``listener(event, state)`` on "edit" / "selection" / "file" (caller's thread),
        "geometry" (worker thread, before computing ``state.assembly``) and "result" (worker
        thread, ``state.result`` computed). Returns an unsubscribe function."""
        self._listeners.append(listener)
        return lambda: self._listeners.remove(listener)

    def _emit(self, event: str, state: SessionState | None = None) -> None:
        state = state or self.state()
        for fn in list(self._listeners):
            try:
                fn(event, state)
            except Exception:  # a broken view must not take the session down
                log.error("session listener failed on %s:\n%s", event, traceback.format_exc())

    # ------------------------------------------------------------------ worker
    def start(self) -> None:
        """Start the worker (and, for the default pipeline, the synthesis thread; idempotent)."""
        with self._lock:
            if self._w.thread is not None:
                return
            self._w.stop = False
            self._w.thread = threading.Thread(
                target=self._run, name="stripsynth-session", daemon=True
            )
            self._w.thread.start()
            if self._staged:
                self._w.synth_thread = threading.Thread(
                    target=self._run_synth, name="stripsynth-synthesis", daemon=True
                )
                self._w.synth_thread.start()

    def close(self, timeout: float = 10.0) -> None:
        """Stop and join the worker; remove the recovery file unless there are unsaved edits."""
        with self._cond:
            self._w.stop = True
            self._cond.notify_all()
            threads = (self._w.thread, self._w.synth_thread)
        for t in threads:
            if t is not None and t is not threading.current_thread():
                t.join(timeout)
        with self._lock:
            self._w.thread = self._w.synth_thread = None
        if self.recovery is not None and self._w.owns_recovery and not self.dirty:
            self.recovery.remove(self._path)

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Block until the newest assembly has been computed and published (True), or timeout.
        With the default pipeline "published" means with its gains (both stages)."""
        with self._cond:
            if self._w.thread is None:
                return self._w.published == self._version
            return self._cond.wait_for(
                lambda: (
                    self._w.published == self._version
                    and not self._w.busy
                    and not self._w.synth_busy
                ),
                timeout,
            )

    def _on_progress(self, message: str) -> None:
        """A long stage started (``app.pipeline.StageReporter`` decides what is long): the
        "progress" event (worker thread) shows it in the status line."""
        with self._lock:
            self._stage = message
        self._emit("progress")

    def _run(self) -> None:
        from app.pipeline import StageReporter

        reporter = StageReporter(self._on_progress)
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._w.stop or self._w.computed != self._version)
                if self._w.stop:
                    return
                version, asm = self._version, self._assembly
                self._w.busy = True
                state = self.state()
            t0 = time.perf_counter()
            # phase 1: the new geometry (cheap) goes out before the analysis (slow) runs
            with self._publish_lock:
                self._emit("geometry", state)
            reporter.restart()
            result = self._compute_safely(asm, reporter)
            staged = self._staged and result.aero is not None and result.synth is None
            with self._publish_lock:
                with self._cond:
                    self._result = result
                    self._stage = None
                    if _is_valid(result):
                        self._valid = result
                    self._w.computed = version
                    self._w.awaiting_gains = version if staged else -1
                    if staged:  # phase 3 (the gains) on the synthesis thread
                        self._w.synth_job = (version, result, t0)
                        now = time.perf_counter()
                        self._w.streaming = now - self._w.job_posted < STREAM_GAP_S
                        self._w.job_posted = now
                    state = self.state()
                    self._cond.notify_all()
                # phase 2: strips, derivatives, modes (gains "updating" when staged)
                self._emit("aero" if staged else "result", state)
            self._autosave()  # before "published", so an idle session has its recovery on disk
            with self._cond:
                if not staged:
                    self._published(version, t0)
                self._w.busy = False
                self._cond.notify_all()

    def _compute_safely(self, asm: Assembly, reporter) -> PipelineResult:
        """The (first stage of the) pipeline; an exception is a bug, shown as a message."""
        try:
            if self._staged:
                from app.pipeline import run_aero_stage

                return run_aero_stage(asm, progress=reporter)
            return self._compute(asm)
        except Exception as e:  # the pipeline collects user errors; this is a bug
            log.error("pipeline crashed:\n%s", traceback.format_exc())
            return _failed(asm, f"internal error: {type(e).__name__}: {e}")

    def _published(self, version: int, t0: float) -> None:
        """Lock held: ``version`` is on screen with everything computed for it."""
        self._w.published = version
        self._w.timings.append(time.perf_counter() - t0)
        del self._w.timings[:-1000]

    def _wait_for_settled_job(self) -> bool:
        """Lock held: wait for a synthesis job; while edits stream in, until it has had no newer
        one for the settle time (see :data:`SYNTH_SETTLE_FRACTION`). False: the session stops."""
        while True:
            self._cond.wait_for(lambda: self._w.stop or self._w.synth_job is not None)
            if self._w.stop:
                return False
            if not self._w.streaming:
                return True
            settle = min(SYNTH_SETTLE_MAX_S, SYNTH_SETTLE_FRACTION * self._w.last_synth_s)
            left = self._w.job_posted + settle - time.perf_counter()
            if left <= 0:
                return True
            self._cond.wait(left)  # a newer job (or any edit) wakes us: look again

    def _run_synth(self) -> None:
        """The synthesis thread: gains for the newest aero result; published only while that
        result is still the newest assembly's (an edit meanwhile drops them: its own aero
        result follows and gets its own gains)."""
        from app.pipeline import StageReporter, run_synth_stage

        reporter = StageReporter(self._on_progress)
        while True:
            with self._cond:
                if not self._wait_for_settled_job():
                    return
                version, partial, t0 = self._w.synth_job
                self._w.synth_job = None
                self._w.synth_busy = True
            reporter.t0 = t0  # "long" counts from the edit's run, not from this stage
            ts = time.perf_counter()
            try:
                result = run_synth_stage(partial, progress=reporter)
            except Exception as e:  # a bug: say so, keep the aerodynamics
                log.error("synthesis crashed:\n%s", traceback.format_exc())
                result = replace(partial, errors=(*partial.errors, f"internal error: "
                                                  f"{type(e).__name__}: {e}"))  # fmt: skip
            self._w.last_synth_s = time.perf_counter() - ts
            with self._publish_lock:
                with self._cond:
                    current = version == self._version and self._w.synth_job is None
                    if current:
                        self._result = result
                        self._w.awaiting_gains = -1
                        self._stage = None
                        if _is_valid(result):
                            self._valid = result
                    state = self.state()
                if current:
                    self._emit("result", state)
            with self._cond:
                if current:
                    self._published(version, t0)
                self._w.synth_busy = False
                self._cond.notify_all()

    def _autosave(self) -> None:
        if self.recovery is None:
            return
        with self._autosave_lock:
            self._autosave_locked()

    def _autosave_locked(self) -> None:
        with self._lock:
            if self._w.autosaved == self._version:
                return
            version, asm, path, dirty = self._version, self._assembly, self._path, self.dirty
        try:
            if dirty:
                self.recovery.write(self._ops.dumps_assembly(asm), path)
                self._w.owns_recovery = True
            elif self._w.owns_recovery:  # undone back to the saved file
                self.recovery.remove(path)
            self._w.autosaved = version
        except OSError as e:
            log.warning("autosave failed: %s", e)

    # ------------------------------------------------------------------ edit plumbing
    def _set(self, new: Assembly, selection: str | None, *, record: bool = True) -> bool:
        """Make ``new`` current (one undo step unless ``record`` is False). Lock held."""
        if new == self._assembly and selection == self._selection:
            return False
        if record:
            self._undo.append((self._assembly, self._selection))
            del self._undo[:-HISTORY_LIMIT]
            self._redo.clear()
        self._assembly = new
        if selection is not None and selection not in new.ids:
            selection = None
        self._selection = selection
        self._version += 1
        self._cond.notify_all()
        return True

    def _edit(self, fn: Callable[[Assembly], Assembly], selection: Any = ...) -> Assembly:
        """Apply a pure edit op; AssemblyError propagates and nothing changes. ``selection``:
        the new selection (default: unchanged), or a callable giving it after ``fn`` ran."""
        with self._lock:
            new = fn(self._assembly)
            sel = self._selection if selection is ... else selection
            if callable(sel):
                sel = sel()
            changed = self._set(new, sel)
        if changed:
            self._emit("edit")
        return new

    def aircraft(self) -> Aircraft:
        """The current assembly's aircraft (cached per assembly; cheap, no analysis)."""
        from geometry.layout import build_aircraft

        asm = self._assembly
        cache = self._aircraft_cache
        if cache is not None and cache[0] is asm:
            return cache[1]
        ac = build_aircraft(asm)
        self._aircraft_cache = (asm, ac)
        return ac

    def _aircraft_of(self, asm: Assembly) -> Aircraft:
        """The aircraft of ``asm`` (the session's cache when it is the current assembly)."""
        if asm is self._assembly:
            return self.aircraft()
        from geometry.layout import build_aircraft

        return build_aircraft(asm)

    def _module(self, module_id: str):
        return self._assembly.module(module_id)

    def _root_id(self) -> str:
        return self._assembly.modules[0].id

    # ------------------------------------------------------------------ selection
    def select(self, module_id: str | None) -> None:
        """Select a module (None clears). Unknown ids raise AssemblyError."""
        with self._lock:
            if module_id is not None:
                self._module(module_id)
            if module_id == self._selection:
                return
            self._selection = module_id
        self._emit("selection")

    # ------------------------------------------------------------------ mirror pairs
    def partner(self, module_id: str) -> str | None:
        """The mirrored partner of ``module_id`` if it exists in the assembly."""
        return edits.partner(self._assembly, module_id, self._pairs)

    # ------------------------------------------------------------------ edit operations
    # (the rules are pure functions of geometry.edits; the session adds lock, history, ids
    # of explicit pairs and selection)
    def add_module(self, type_name: str, near: str | None = None) -> str:
        """Add a ``type_name`` module at the free compatible port of ``near`` (default: the
        selection) nearest to it, else of the root, else the nearest free one anywhere (ports
        where it would intersect something are skipped), else unattached beside the aircraft.
        With ``mirror_edits`` on, a module added off the symmetry plane comes with its mirrored
        partner on the mirrored port (one undo step; :attr:`last_added` lists both), so the
        aircraft stays symmetric. Selects the (first) new module and returns its id."""
        near = near or self._selection or self._root_id()
        chosen: list[edits.AddPlan] = []

        def op(a: Assembly) -> Assembly:
            plans = edits.add_plans(a, self._aircraft_of(a), type_name, near,
                                    mirrored=self.mirror_edits, pairs=self._pairs)  # fmt: skip
            new, plan = edits.add_first_fit(a, type_name, plans)
            chosen.append(plan)
            return new

        self._edit(op, selection=lambda: chosen[-1].module_id)
        plan = chosen[-1]
        self.last_added = (plan.module_id, *((plan.pair[0],) if plan.pair else ()))
        return plan.module_id

    def asymmetry(self) -> float:
        """Lateral CG offset of the current aircraft [m] (body y; 0 for a mirror-symmetric
        one): an aircraft that is not symmetric rolls at trim."""
        from geometry.mass import mass_properties

        return float(mass_properties(self.aircraft()).cg[1])

    def _subtree(self, module_id: str) -> list[str]:
        return edits.subtree(self._assembly, module_id)

    def delete(self, module_id: str | None = None) -> None:
        """Remove a module (default: the selection); what hung on it becomes unattached."""
        module_id = module_id or self._selection
        if module_id is None:
            raise SessionError("nothing selected to delete")
        self._edit(lambda a: self._ops.remove_module(a, module_id), selection=None)

    def mirror(self, module_id: str | None = None) -> str:
        """Create (or re-sync) the mirrored partner of a module; returns the partner's id.
        The partner gets the same params, the mirrored port (its host's partner, or the same
        host on the symmetry plane) and, when unattached, the mirrored position."""
        module_id = module_id or self._selection
        if module_id is None:
            raise SessionError("select a module to mirror")
        got: list[str] = []

        def op(a: Assembly) -> Assembly:
            try:
                new, pid = edits.mirror_module(a, self._aircraft_of(a), module_id, self._pairs)
            except EditError as e:
                raise SessionError(str(e)) from None
            got.append(pid)
            return new

        self._edit(op)
        pid = got[-1]
        self._pairs[module_id], self._pairs[pid] = pid, module_id
        return pid

    def set_field(self, module_id: str, field_path: str, value: Any) -> None:
        """Set a module field (dotted path, file units); the mirrored partner too (one undo
        step). A bad value raises AssemblyError and nothing changes. ``None`` resets the field
        to the catalog default (or removes an optional table)."""
        partner = self.partner(module_id) if self.mirror_edits else None
        self._edit(lambda a: edits.set_field_pair(a, module_id, field_path, value, partner))

    def set_flight(self, key: str, value: Any) -> None:
        self._edit(lambda a: self._ops.set_flight(a, key, value))

    def set_design(self, path: str, value: Any) -> None:
        """``[design]`` value by dotted path ("roll.wn" = number or "auto", "pitch.zeta")."""
        self._edit(lambda a: self._ops.set_design(a, path, value))

    # ------------------------------------------------------------------ drag and drop
    def join_point(self, module_id: str) -> np.ndarray:
        """Where the module is now (``layout.placement``: the point a drag moves) [m]."""
        from geometry.layout import placement

        return np.asarray(placement(self.aircraft(), module_id), float)

    def candidate_port(self, module_id: str, position) -> PortCandidate | None:
        """The free compatible port the module would snap to if dropped with its join point at
        ``position`` (body axes), or None. Its own current port counts as free."""
        with self._lock:
            return edits.snap_candidate(self._assembly, self.aircraft(), module_id, position)

    def drag_release(self, module_id: str, position) -> str | None:
        """Drop a dragged module with its join point at ``position``: attach it to the
        candidate port (returned), or detach it to lie there (returns None)."""
        got: list[str | None] = []

        def op(a: Assembly) -> Assembly:
            try:
                new, attach = edits.drop(a, self._aircraft_of(a), module_id, position)
            except EditError as e:
                raise SessionError(str(e)) from None
            got.append(attach)
            return new

        # detached: selected with the edit; attached: selected after it (as a click would)
        self._edit(op, selection=lambda: self._selection if got[-1] else module_id)
        if got[-1] is not None:
            self.select(module_id)
        return got[-1]

    # ------------------------------------------------------------------ history
    def undo(self) -> bool:
        with self._lock:
            if not self._undo:
                return False
            asm, sel = self._undo.pop()
            self._redo.append((self._assembly, self._selection))
            self._set(asm, sel, record=False)
        self._emit("edit")
        return True

    def redo(self) -> bool:
        with self._lock:
            if not self._redo:
                return False
            asm, sel = self._redo.pop()
            self._undo.append((self._assembly, self._selection))
            self._set(asm, sel, record=False)
        self._emit("edit")
        return True

    # ------------------------------------------------------------------ files
    def _replace_all(self, asm: Assembly, path: Path | None, saved: Assembly | None) -> None:
        """New document: history cleared (undo does not cross files)."""
        with self._lock:
            old_path, was_dirty = self._path, self.dirty
            if self.recovery is not None and not was_dirty and self._w.owns_recovery:
                self.recovery.remove(old_path)
            self._w.owns_recovery = False
            self._undo.clear()
            self._redo.clear()
            self._pairs.clear()
            self._path, self._saved = path, saved
            self._set(asm, None, record=False)
            if self._version == self._w.published:  # identical assembly: still republish
                self._version += 1
                self._cond.notify_all()
        self._emit("file")

    def new(self) -> None:
        """Start from the default aircraft, untitled (Save needs a path)."""
        asm = self._ops.load_assembly(self._ops.DEFAULT_AIRCRAFT)
        asm = replace(asm, source=None)
        self._replace_all(asm, None, asm)

    def open(self, path: str | os.PathLike) -> None:
        """Load an assembly file (AssemblyError on a bad file; nothing changes then)."""
        asm = self._ops.load_assembly(path)
        self._replace_all(asm, Path(path), asm)

    def open_bytes(self, name: str, content: bytes) -> None:
        """Load an uploaded file (size-limited, same validation as the CLI); untitled."""
        if len(content) > MAX_UPLOAD_BYTES:
            raise SessionError(
                f"{name}: {len(content)} bytes is too large for an assembly file "
                f"(limit {MAX_UPLOAD_BYTES})"
            )
        try:
            text = content.decode("utf-8")
        except UnicodeDecodeError:
            raise AssemblyError("not a UTF-8 text file", file=name) from None
        asm = self._ops.parse_assembly(text, source=name)
        asm = replace(asm, source=None)
        self._replace_all(asm, None, None)

    def restore(self, recovery: Recovery) -> None:
        """Load a recovery file's assembly in place of the current one (unsaved: dirty)."""
        text = recovery.text()
        asm = self._ops.parse_assembly(text, source=str(recovery.path))
        asm = replace(asm, source=str(recovery.original) if recovery.original else None)
        with self._lock:
            self._undo.append((self._assembly, self._selection))
            self._redo.clear()
            self._set(asm, None, record=False)
        self._emit("file")

    def save(self, path: str | os.PathLike | None = None) -> Path:
        """Write the assembly (atomic) to ``path`` or the current file; becomes the file."""
        target = Path(path) if path is not None else self._path
        if target is None:
            raise SessionError("the assembly has no file yet: use Save as")
        with self._lock:
            asm = self._assembly
            old = self._path
        self._ops.save_assembly(asm, target)
        with self._lock:
            self._saved = asm
            self._path = target
        if self.recovery is not None:
            with self._autosave_lock:
                self.recovery.remove(target)
                if old != target:
                    self.recovery.remove(old)
        self._emit("file")
        return target

    def find_recovery(self) -> Recovery | None:
        """A recovery file left for the current path (e.g. after a crash)."""
        if self.recovery is None:
            return None
        return self.recovery.find(self._path)

    def discard_recovery(self) -> None:
        if self.recovery is not None:
            self.recovery.remove(self._path)

    # ------------------------------------------------------------------ exports
    def export_filename(self, kind: str) -> str:
        stem = (
            self._path.stem
            if self._path
            else "".join(c if c.isalnum() or c in "-_" else "_" for c in self._assembly.name)
            or "aircraft"
        )
        return stem + EXPORT_KINDS[kind]

    def _current_result(self) -> PipelineResult:
        """The result of the current assembly (waits briefly for the worker)."""
        self.wait_idle(60.0)
        with self._lock:
            r = self._result
            if r is None or r.assembly != self._assembly:
                raise SessionError("the analysis of the current assembly is not ready yet")
            return r

    def provenance(self, result: PipelineResult):
        from synth.export import Provenance

        text = self._ops.dumps_assembly(result.assembly).encode()
        return Provenance.from_aero(result.aero, result.assembly.name, text)

    def export(self, kind: str) -> bytes:
        """The current assembly as ``kind`` (see :data:`EXPORT_KINDS`) -> file bytes.
        Gains and AVL need the current analysis; a failed one raises SessionError."""
        if kind not in EXPORT_KINDS:
            raise SessionError(f"unknown export '{kind}' (choose from {', '.join(EXPORT_KINDS)})")
        asm = self._assembly
        if kind == "toml":
            return self._ops.dumps_assembly(asm).encode()
        if kind in ("stl", "glb"):
            from geometry.mesh import export_mesh

            with tempfile.TemporaryDirectory() as d:
                p = export_mesh(self.aircraft(), Path(d) / f"aircraft.{kind}")
                return Path(p).read_bytes()
        r = self._current_result()
        if kind in ("params", "parm"):
            if r.synth is None or r.aero is None:
                raise SessionError("no gains: " + ("; ".join(r.errors) or "synthesis failed"))
            verdict = r.safety
            if not verdict.safe:  # the same gate as `stripsynth export` (synth.safety)
                raise SessionError("refused: " + "; ".join(verdict.reasons))
            from synth import export as sx

            fn = sx.px4_params_text if kind == "params" else sx.ardupilot_parm_text
            return fn(r.synth, self.provenance(r)).encode()
        if kind == "avl":
            if r.aircraft is None:
                raise SessionError("no aircraft: " + "; ".join(r.errors))
            from aero.avl_export import avl_text

            kw: dict[str, Any] = {}
            if r.aero is not None:
                kw = {"section_data": r.aero.airfoils, "mass": r.aero.mass}
            return avl_text(r.aircraft, **kw).encode()
        # report (app.report works from a file: the saved one when clean, else a temp copy)
        from app.report import write_report

        with tempfile.TemporaryDirectory() as d:
            src = self._path if (self._path is not None and not self.dirty) else None
            if src is None:
                src = Path(d) / "aircraft.toml"
                src.write_text(self._ops.dumps_assembly(asm), encoding="utf-8")
            files = write_report(src, Path(d) / "report", progress=lambda _m: None)
            return Path(files["html"]).read_bytes()
