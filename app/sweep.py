"""``stripsynth sweep KIT.toml -o DIR``: the pipeline on every configuration of a kit.

Writes into ``DIR`` (``docs/sweep.md``):

- ``configs/<id>.toml``: each configuration as an ordinary assembly file (``stripsynth analyze``
  on it gives its row's numbers exactly);
- ``rows/<id>.json``: one row per configuration, written (atomically, flushed to the disk) as
  it finishes (by the worker on this machine's engines, as its batch returns from a remote
  cluster): the resume and crash-safety record, with the texts of its parameter files (the
  other files are derived and rewritten by each run where they differ);
- ``results.csv`` and ``results.parquet``: the table (:func:`columns`), rebuilt from the row
  files during the run and at its end;
- ``params/<id>.params`` and ``<id>.parm`` for the configurations the safety gate passes;
- ``report.html``: plots against each axis, the unsafe configurations and why, the table.

Engines: a local process pool (default), a Dask ``LocalCluster`` (``dask="local"``) or an
existing Dask cluster (``dask="tcp://host:8786"``).  The configurations to run are first
validated on the engine (batched), then each runs the same :func:`app.pipeline.run_pipeline` on
the same assembly with one BLAS thread, so the table is the same to the last digit whatever the
engine.  A rerun skips configurations whose row was written by the same code version
(:func:`code_version`).
"""

from __future__ import annotations

import csv
import fcntl
import hashlib
import io
import itertools
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

from aero.names import KEY_DERIVATIVES
from geometry.assembly import Assembly
from geometry.errors import StripsynthError
from geometry.fileio import atomic_write
from geometry.kit import Configuration, Kit, geometry_key

#: The dynamic modes with a column pair ``<mode>_wn`` [rad/s], ``<mode>_zeta``.
MODES = ("short period", "phugoid", "roll", "spiral", "dutch roll")
#: Dask's scheduler spends about this long on each task [s]: "about 1 ms" (Dask best practices),
#: 1.6-3.8 ms measured on a loaded 2-core machine (``benchmarks/bench_sweep.py``,
#: ``docs/sweep.md``).  Batches keep its share of the wall time below MAX_OVERHEAD.
TASK_OVERHEAD_S = {"dask": 2e-3, "local": 5e-4}  # the local pool's: bench_sweep.py
CONFIG_COST_S = 0.08  # s, one pipeline run of a 5-segment aircraft (bench_sweep.py)
CHECK_COST_S = 5e-3  # s, validating one configuration (bench_sweep.py, "expand")
MAX_OVERHEAD = 0.05
#: Dask settings of the LocalCluster: its scheduler, nannies and client run in this process on
#: the cores the workers compute on, so their periodic chores are the workers' loss.  No
#: dashboard, so no statistical profiler (sampling the task thread every 10 ms costs ~5 % of a
#: configuration's CPU), no system monitor feeding it (every 0.5 s by default), event-loop
#: health ticks once a second instead of every 20 ms, and the nannies poll their workers' memory
#: once a second instead of ten times (benchmarks/bench_sweep.py: client CPU).
LOCAL_CLUSTER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
}
TABLE_REFRESH_S = 30.0  # rebuild results.csv / .parquet at most this often during a run


class SweepError(StripsynthError):
    """A sweep that cannot start (output directory in use, columns clash)."""


class WorkerLost(RuntimeError):
    """A worker process died mid-sweep (killed, out of memory); the rows written are kept."""

    def __init__(self, cause: BaseException):
        super().__init__(
            f"a worker process died ({type(cause).__name__}: {cause}); the rows "
            "written so far are kept: rerun the same command to resume"
        )


# ------------------------------------------------------------------------------------------------
# columns


def _axes_names() -> tuple[str, ...]:
    from synth.result import AXES

    return AXES


def result_columns() -> list[str]:
    """The columns every row has (after ``config``, ``base`` and the axis columns)."""
    from synth.export import AP_PREFIX, PX4_PREFIX

    cols = [
        "ok",
        "error",
        "safe",
        "unsafe_reasons",
        "mass",
        "cg_x",
        "cg_y",
        "cg_z",
        "static_margin",
        "trim_alpha_deg",
        "trim_elevator_deg",
        *KEY_DERIVATIVES,
    ]
    for m in MODES:
        cols += [f"{_mode_key(m)}_wn", f"{_mode_key(m)}_zeta"]
    for axis in _axes_names():
        cols += [f"{PX4_PREFIX[axis]}_{k}" for k in ("P", "I", "FF", "IMAX")]
    cols.append("FW_AIRSPD_TRIM")
    for axis in _axes_names():
        cols += [f"{AP_PREFIX[axis]}_{k}" for k in ("P", "I", "FF")]
    cols.append("SCALING_SPEED")
    for axis in _axes_names():
        cols += [f"{axis}_{k}" for k in MARGIN_KEYS]
    cols += ["warnings", "code_version"]
    return cols


#: Per-axis margin columns: nominal (full model) and the worst corner of the robust check.
MARGIN_KEYS = (
    "gm_db",
    "pm_deg",
    "overshoot",
    "worst_gm_db",
    "worst_pm_deg",
    "worst_overshoot",
    "worst_corner",
)
_STRING_COLUMNS = {"config", "base", "error", "unsafe_reasons", "warnings", "code_version"}
_BOOL_COLUMNS = {"ok", "safe"}


def columns(kit: Kit) -> list[str]:
    """Every column of the results table, in order.

    Parameters
    ----------
    kit : Kit

    Returns
    -------
    list of str
        ``config``, ``base``, the kit's axis columns, then :func:`result_columns`.

    Raises
    ------
    SweepError
        An axis column would shadow a result column.
    """
    cols = ["config", "base", *kit.columns]
    res = result_columns()
    for a in kit.axes:
        if a.column in res or a.column in ("config", "base"):
            raise SweepError(
                f"{kit.source}: {a.label}: column '{a.column}' is also a result "
                'column; give the axis name = "..."'
            )
    return cols + res


def _mode_key(name: str) -> str:
    return name.replace(" ", "_")


# ------------------------------------------------------------------------------------------------
# the worker side: one configuration -> one row


@lru_cache(maxsize=1)
def code_version() -> str:
    """``<version>+<hash>``: the tool version and a hash of every file that shapes a row (the
    geometry, aero and synth packages, the pipeline, this module, the module catalog and the
    airfoil data).  Rows written by another code version are recomputed on resume."""
    from synth.export import tool_version

    root = Path(__file__).resolve().parent.parent
    files: list[Path] = []
    for pkg in ("geometry", "aero", "synth"):
        files += sorted((root / pkg).glob("*.py"))
    files += [root / "app" / "pipeline.py", root / "app" / "sweep.py"]
    for d in ("modules", "airfoils"):
        files += sorted((root / "assets" / d).glob("*"))
    h = hashlib.sha256()
    for f in files:
        if f.is_file():
            h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return f"{tool_version()}+{h.hexdigest()[:10]}"


_WORKER_READY = False


def _init_worker() -> None:
    """One BLAS thread per worker process: the engines then compute identically (and two
    processes on two cores do not oversubscribe)."""
    global _WORKER_READY
    if not _WORKER_READY:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=1)
        _WORKER_READY = True


def _init_pool_worker() -> None:
    """:func:`_init_worker`, and a worker process of the local pool that ends without the
    interpreter's teardown.

    A pool worker ends when its loop returns: by then every result has gone through the pool's
    synchronous result pipe and every file it wrote is complete, so the teardown (freeing the
    caches and the compiled kernels' state, ~0.65 s a worker measured here) only delays the
    sweep command's return, which waits for its workers."""
    _init_worker()
    _exit_without_teardown()


def _exit_without_teardown() -> None:
    """End this process, when it exits, without the interpreter's teardown (the last atexit
    handler registered runs first and skips the others)."""
    import atexit

    atexit.register(_exit_now)


def _exit_now() -> None:
    for f in (sys.stdout, sys.stderr):
        try:
            f.flush()
        except (OSError, ValueError):  # closed or broken: nothing left to save
            pass
    os._exit(0)


def row_of(pipe) -> dict[str, Any]:
    """The result columns of one pipeline run.

    Read from its ``analyze --json`` document (so ``stripsynth analyze configs/<id>.toml
    --json`` holds the same numbers), plus the safety verdict and the gain names of the export
    files.

    Parameters
    ----------
    pipe : PipelineResult

    Returns
    -------
    dict
        Column -> value (SI units and degrees as the column names say; None where undefined).
    """
    from synth.export import AP_PREFIX, PX4_PREFIX
    from synth.result import json_float
    from synth.units import px4_to_ardupilot

    doc = pipe.to_json()
    row: dict[str, Any] = dict.fromkeys(result_columns())
    row["ok"] = bool(pipe.ok)
    row["error"] = "; ".join(pipe.errors)
    safety = getattr(pipe, "safety", None)
    if safety is not None:
        row["safe"] = bool(safety.safe)
        row["unsafe_reasons"] = "; ".join(safety.reasons)
    else:
        row["unsafe_reasons"] = ""
    if "mass" in doc:
        row["mass"] = doc["mass"]["mass"]
        row["cg_x"], row["cg_y"], row["cg_z"] = doc["mass"]["cg"]
        row["static_margin"] = doc["static_margin"]
        row["trim_alpha_deg"] = doc["trim"]["alpha_deg"]
        row["trim_elevator_deg"] = doc["trim"]["elevator_deg"]
        for k in KEY_DERIVATIVES:
            row[k] = doc["derivatives"].get(k)
        for md in doc["modes"]:
            key = _mode_key(md["name"])
            if md["name"] in MODES and row[f"{key}_wn"] is None:
                row[f"{key}_wn"], row[f"{key}_zeta"] = md["wn"], md["zeta"]
    gains, margins, step = doc.get("gains", {}), doc.get("margins", {}), doc.get("step", {})
    for axis, g in gains.items():
        pre, ap = PX4_PREFIX[axis], AP_PREFIX[axis]
        for k in ("P", "I", "FF"):
            row[f"{pre}_{k}"] = g[k]
            row[f"{ap}_{k}"] = px4_to_ardupilot(g[k])
        row[f"{pre}_IMAX"] = g["IMAX"]  # sized by the synthesis
        m = margins[axis]
        row[f"{axis}_gm_db"], row[f"{axis}_pm_deg"] = m["gain_margin_db"], m["phase_margin_deg"]
        row[f"{axis}_overshoot"] = step[axis]["overshoot"]
        robust = m.get("robust") or {}
        for k in ("worst_gm_db", "worst_pm_deg", "worst_overshoot"):
            row[f"{axis}_{k}"] = json_float(robust.get(k))
        corner = robust.get("worst_corner")
        row[f"{axis}_worst_corner"] = None if corner is None else _corner_text(corner)
    if pipe.synth is not None:  # the gains' trim airspeed (the design point)
        row["FW_AIRSPD_TRIM"] = row["SCALING_SPEED"] = doc["flight"]["airspeed"]
    row["warnings"] = " | ".join(doc["warnings"])
    row["code_version"] = code_version()
    return row


def _corner_text(corner: Any) -> str:
    """The robust check's worst corner as one cell (a dict as ``k=v`` pairs)."""
    if isinstance(corner, dict):
        return ", ".join(
            f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in corner.items()
        )
    return str(corner)


@dataclass(frozen=True)
class Task:
    """One configuration as the worker gets it: its file text, the path it is written at (the
    assembly's ``source``: airfoil files are looked up beside it, as ``analyze`` does) and,
    when the sweep has validated it already, the assembly itself (else the text is parsed)."""

    id: str
    text: str
    source: str
    assembly: Assembly | None = None


def run_one(task: Task) -> dict[str, Any]:
    """Run the pipeline on one configuration.  Never raises: a failure is a row.

    Parameters
    ----------
    task : Task

    Returns
    -------
    dict
        ``{"row", "px4", "parm", "timings"}``: the row, the export texts of a safe
        configuration (else None), stage times [s].
    """
    from app.pipeline import run_pipeline
    from geometry.assembly import parse_assembly

    _init_worker()
    t0 = time.perf_counter()
    px4 = parm = None
    timings: dict[str, float] = {}
    try:
        if task.assembly is not None:  # validated by the sweep's check pass
            asm = replace(task.assembly, source=task.source)
        else:
            asm = parse_assembly(task.text, task.source)
        t_parse = time.perf_counter() - t0
        pipe = run_pipeline(asm)
        timings = {"parse": t_parse, **pipe.timings}
        row = row_of(pipe)
        if row["safe"] and pipe.synth is not None:
            from synth.export import Provenance, ardupilot_parm_text, px4_params_text

            prov = Provenance.from_aero(pipe.aero, pipe.assembly.name, task.text.encode())
            px4, parm = px4_params_text(pipe.synth, prov), ardupilot_parm_text(pipe.synth, prov)
    except Exception as e:  # noqa: BLE001 - a failing configuration is a row, not the end
        row = dict.fromkeys(result_columns())
        err = _one_line(e)
        row.update(
            ok=False,
            error=err,
            safe=False,
            unsafe_reasons=f"analysis failed: {err}",
            warnings="",
            code_version=code_version(),
        )
    timings["total"] = time.perf_counter() - t0
    row["config"] = task.id
    return {"row": row, "px4": px4, "parm": parm, "timings": timings}


def _one_line(e: BaseException) -> str:
    msg = " ".join(str(e).split())
    return msg if isinstance(e, StripsynthError) else f"internal error: {type(e).__name__}: {msg}"


def run_batch(tasks: list[Task], out: str | None = None) -> list[dict[str, Any]]:
    """:func:`run_one` over a batch (the unit an engine schedules).

    Parameters
    ----------
    tasks : list of Task
    out : str, optional
        The sweep directory, when the worker shares the client's filesystem: each result's files
        are then written the moment it is computed (its ``configs/`` file, then
        :func:`write_result`) and the result says so.

    Returns
    -------
    list of dict
        :func:`run_one`'s results, in ``tasks`` order.
    """
    results = []
    for t in tasks:
        if out is not None:  # the configuration's file first: a row implies its files exist
            _write_if_changed(Path(t.source), t.text)
        res = run_one(t)
        if out is not None:
            write_result(Path(out), res)
            res["written"] = True
        results.append(res)
    return results


def write_result(out: Path, res: dict[str, Any]) -> None:
    """The parameter files (if any), then the row file, each atomically: a row on disk means its
    configuration's files are complete.

    Only the row is flushed to the disk (fsync): it holds the parameter files' texts too, so it
    is the durable record and the parameter files are derived from it (each run rewrites a
    done row's files, :func:`_todo`, so an OS crash that lost them costs nothing); one flush
    per configuration.  Parameter files left from an earlier run of a configuration that is
    now unsafe are removed: no file for an aircraft the gate stops.

    Parameters
    ----------
    out : Path
        The sweep directory.
    res : dict
        A :func:`run_one` result.
    """
    cid = res["row"]["config"]
    _write_params(out, cid, res["px4"], res["parm"])
    doc = {"row": res["row"], "timings": res["timings"], "px4": res["px4"], "parm": res["parm"]}
    atomic_write(out / "rows" / f"{cid}.json", json.dumps(doc))


def _write_params(out: Path, cid: str, px4: str | None, parm: str | None) -> None:
    """``params/<cid>.params`` and ``.parm`` as given (None: neither file exists afterwards)."""
    for ext, text in (("params", px4), ("parm", parm)):
        path = out / "params" / f"{cid}.{ext}"
        if text is None:
            path.unlink(missing_ok=True)
        else:
            _write_if_changed(path, text)


# ------------------------------------------------------------------------------------------------
# engines


def batch_size(n: int, workers: int, *, distributed: bool, cost_s: float = CONFIG_COST_S) -> int:
    """Items per task.

    The client (local pool) or the scheduler (Dask) handles tasks one at a time, so its share of
    the wall time is ``workers * TASK_OVERHEAD_S / (batch * cost_s)``: the batch keeps that
    below MAX_OVERHEAD, but small enough to leave 4 tasks per worker for load balance.
    Configurations on the local pool come out in batches of one: each row is written when it is
    computed.

    Parameters
    ----------
    n : int
        Items to run.
    workers : int
    distributed : bool
        Dask (True) or the local pool.
    cost_s : float
        Cost of one item [s].

    Returns
    -------
    int
    """
    overhead = TASK_OVERHEAD_S["dask" if distributed else "local"]
    need = math.ceil(workers * overhead / (MAX_OVERHEAD * cost_s))
    return max(1, min(need, n // (4 * workers) or 1))


def _batches(items: list, size: int) -> Iterator[list]:
    for i in range(0, len(items), size):
        yield items[i : i + size]


class Engine:
    """Worker processes to map batches over: a local process pool (``dask`` None), a Dask
    ``LocalCluster`` (``"local"``) or an existing Dask cluster (``"tcp://host:8786"``).  Use as a
    context manager; :meth:`map` keeps at most 4 tasks per worker in flight, so memory stays
    bounded for any kit size."""

    def __init__(self, dask: str | None, workers: int):
        self.dask, self.workers = dask, workers
        self._pool = self._client = self._cluster = None

    @property
    def name(self) -> str:
        if self.dask is None:
            return "local pool"
        return "dask LocalCluster" if self.dask == "local" else f"dask {self.dask}"

    @property
    def distributed(self) -> bool:
        return self.dask is not None

    def __enter__(self) -> Engine:
        if self.dask is None:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            # spawn: the workers start clean (no copied threads or locks of the parent)
            ctx = multiprocessing.get_context("spawn")
            self._pool = ProcessPoolExecutor(
                self.workers, mp_context=ctx, initializer=_init_pool_worker
            )
            return self
        import logging

        import dask
        from dask.distributed import Client, LocalCluster

        if self.dask == "local":
            # one single-threaded worker process per core, like the local pool; the workers'
            # shutdown chatter (heartbeats to a closed scheduler) is not the user's concern
            with dask.config.set(LOCAL_CLUSTER_CONFIG):
                self._cluster = LocalCluster(
                    n_workers=self.workers,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    silence_logs=logging.CRITICAL,
                )
                self._client = Client(self._cluster)
            # the LocalCluster's workers end with this sweep: without the teardown, as the pool's
            self._client.run(_exit_without_teardown)
        else:
            try:
                self._client = Client(self.dask, timeout=10)
            except (OSError, TimeoutError, ValueError) as e:
                raise SweepError(f"--dask {self.dask}: cannot connect: {e}") from None
            self.workers = sum(self._client.nthreads().values()) or self.workers
        return self

    def __exit__(self, *exc) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()

    def submit(self, fn: Callable[..., Any], *args: Any) -> Callable[[], Any]:
        """Start ``fn(*args)`` on a worker now.

        Parameters
        ----------
        fn : callable
            Run on one of the engine's workers (picklable).
        *args
            Its arguments.

        Returns
        -------
        callable
            Waits for ``fn``'s result and returns it (raises what ``fn`` raised).
        """
        if self._pool is not None:
            return self._pool.submit(fn, *args).result
        return self._client.submit(fn, *args, pure=False).result

    def map(self, fn: Callable[[list], Any], batches: Iterable[list]) -> Iterator[Any]:
        """``fn(batch)`` of every batch, in the order they finish.

        Parameters
        ----------
        fn : callable
            Run on the engine's workers (picklable).
        batches : iterable of list

        Returns
        -------
        iterator
            ``fn``'s results.
        """
        batches = iter(batches)
        window = 4 * self.workers
        if self._pool is not None:
            from concurrent.futures import FIRST_COMPLETED, wait
            from concurrent.futures.process import BrokenProcessPool

            try:
                pending = {self._pool.submit(fn, b) for b in itertools.islice(batches, window)}
                while pending:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for f in done:
                        nxt = next(batches, None)
                        if nxt is not None:
                            pending.add(self._pool.submit(fn, nxt))
                        yield f.result()
            except BrokenProcessPool as e:
                raise WorkerLost(e) from None
            return
        from dask.distributed import as_completed

        ac = as_completed(
            [self._client.submit(fn, b, pure=False) for b in itertools.islice(batches, window)]
        )
        for fut in ac:
            result = fut.result()
            fut.release()
            nxt = next(batches, None)
            if nxt is not None:
                ac.add(self._client.submit(fn, nxt, pure=False))
            yield result


def check_batch(items: list[tuple[int, Assembly]]) -> list[tuple[int, str]]:
    """Which assemblies of a batch are invalid (``geometry.kit.check_configuration``).

    Parameters
    ----------
    items : list of (int, Assembly)
        Index and assembly.

    Returns
    -------
    list of (int, str)
        Index and why, of every invalid one.
    """
    from geometry.kit import check_configuration

    out = []
    for i, asm in items:
        err = check_configuration(asm)
        if err is not None:
            out.append((i, err))
    return out


# ------------------------------------------------------------------------------------------------
# files


@dataclass
class SweepSummary:
    """What a sweep did: counts, the engine, wall time, where the table is."""

    out: Path
    total: int
    skipped: int  # done already (same code version)
    computed: int
    ok: int
    safe: int
    engine: str
    seconds: float
    timings: list[dict[str, float]] = field(default_factory=list)  # per computed configuration
    #: client-side stages [s]: "expand" (build every configuration, hash its id), "check"
    #: (engine start, validate the ones to run on it), "prepare" (read rows/ for the resume,
    #: write configs/), "run" (compute, write rows), "table" (results.csv / .parquet and
    #: report.html), "stop" (the engine's shut-down)
    stages: dict[str, float] = field(default_factory=dict)

    @property
    def rate(self) -> float:
        """Configurations computed per second of the whole sweep's wall time (validation, engine
        start, compute, files)."""
        return self.computed / self.seconds if self.seconds > 0 else float("nan")


def _write_if_changed(path: Path, data: str | bytes) -> None:
    """:func:`atomic_write` unless ``path`` already holds ``data`` (a rerun rewrites nothing).

    Not flushed to the disk: every file written here is derived (from the kit, or from a row
    file, which is) and every run rewrites what differs, so an OS crash costs nothing that the
    next run does not restore."""
    raw = data.encode("utf-8") if isinstance(data, str) else data
    try:
        if path.read_bytes() == raw:
            return
    except OSError:
        pass
    atomic_write(path, raw, fsync=False)


def _read_row(path: Path) -> dict[str, Any] | None:
    """A row file (:func:`write_result`'s keys), or None when it is missing, unreadable or
    incomplete (then the configuration reruns)."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) and {"row", "px4", "parm"} <= doc.keys() else None


def _table_rows(
    configs: list[Configuration], rows: dict[str, dict[str, Any]], cols: list[str]
) -> list[dict[str, Any]]:
    out = []
    for c in configs:
        r = rows.get(c.id)
        if r is None:
            continue
        full = dict.fromkeys(cols)
        full.update({k: v for k, v in r.items() if k in full})
        full.update(config=c.id, base=c.base, **c.values)
        out.append(full)
    return out


def _csv_cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v) if isinstance(v, float) else str(v)  # repr: floats round-trip exactly


def write_table(out: Path, table: list[dict[str, Any]], cols: list[str]) -> None:
    """``results.csv`` and ``results.parquet`` (both atomic).

    Parameters
    ----------
    out : Path
        The sweep directory.
    table : list of dict
        The rows.
    cols : list of str
        The columns, in order (:func:`columns`).
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    data = {c: [r[c] for r in table] for c in cols}  # column by column: one type each
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    w.writerows(zip(*(_csv_cells(v) for v in data.values()), strict=True))
    atomic_write(out / "results.csv", buf.getvalue())

    arrays = {}
    for c, vals in data.items():
        t = _arrow_type(c, vals)
        if t == pa.string():
            vals = [None if v is None else str(v) for v in vals]
        arrays[c] = pa.array(vals, type=t)
    sink = pa.BufferOutputStream()
    pq.write_table(pa.table(arrays), sink)
    atomic_write(out / "results.parquet", sink.getvalue().to_pybytes())


def _csv_cells(values: list[Any]) -> list[str]:
    """:func:`_csv_cell` of a column's values (a column of floats and gaps, most of them, in
    one pass)."""
    if all(v is None or type(v) is float for v in values):
        return ["" if v is None else float.__repr__(v) for v in values]
    return [_csv_cell(v) for v in values]


def _arrow_type(c: str, values: list[Any]):
    """The Parquet type of a column: string, bool or float64."""
    import pyarrow as pa

    if c in _STRING_COLUMNS or c.endswith("_worst_corner"):
        return pa.string()
    if c in _BOOL_COLUMNS:
        return pa.bool_()
    if any(isinstance(v, str) for v in values):  # an axis of strings (design wn "auto", ...)
        return pa.string()
    return pa.float64()


def read_csv(path: str | os.PathLike) -> list[dict[str, Any]]:
    """The rows of a ``results.csv`` with their types back (for tests and scripts).

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    list of dict
        Floats exact, booleans, None for an empty cell.
    """
    out = []
    with open(path, newline="", encoding="utf-8") as f:
        for r in csv.DictReader(f):
            row: dict[str, Any] = {}
            for k, v in r.items():
                if v == "":
                    row[k] = None
                elif k in _BOOL_COLUMNS:
                    row[k] = v == "true"
                elif k in _STRING_COLUMNS or k.endswith("_worst_corner"):
                    row[k] = v
                else:
                    try:
                        row[k] = float(v)
                    except ValueError:
                        row[k] = v
            out.append(row)
    return out


class _DirLock:
    """An exclusive lock on ``DIR/.sweep.lock``: two sweeps never write one directory (the OS
    drops the lock when the process dies, also by SIGKILL)."""

    def __init__(self, out: Path):
        self.path = out / ".sweep.lock"
        self.fd: int | None = None

    def __enter__(self):
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self.fd)
            raise SweepError(f"{self.path.parent}: another sweep is writing here") from None
        return self

    def __exit__(self, *exc):
        assert self.fd is not None
        fcntl.flock(self.fd, fcntl.LOCK_UN)
        os.close(self.fd)


def _stale_temp_files(d: Path) -> Iterable[Path]:
    """Temporary files of :func:`atomic_write` left by a killed run (``.<name>.<rand>.tmp``)."""
    return d.glob(".*.tmp")


# ------------------------------------------------------------------------------------------------
# the sweep


def run_sweep(
    kit: Kit,
    out: str | os.PathLike,
    *,
    workers: int | None = None,
    dask: str | None = None,
    limit: int | None = None,
    progress: bool = True,
    log: Callable[[str], Any] | None = None,
) -> SweepSummary:
    """Run (or resume) the sweep of a kit; see the module docstring.

    Every configuration still to run is validated (on the engine, in parallel) before any is
    analysed and before anything is written.

    Parameters
    ----------
    kit : Kit
    out : str or os.PathLike
        The output directory; rerunning resumes (rows of the same code version are kept).
    workers : int, optional
        Processes of the local pool or of ``dask="local"`` (default: every core).
    dask : str, optional
        "local" (a LocalCluster) or a scheduler address ``tcp://host:8786``; default the local
        pool.
    limit : int, optional
        Only the first ``limit`` configurations (in the kit's order).
    progress : bool
        Log progress lines.
    log : callable, optional
        Where they go (default stderr).

    Returns
    -------
    SweepSummary

    Raises
    ------
    KitError
        The first invalid configuration.
    WorkerLost
        A worker process died (rows written so far are kept for the resume).
    """
    import contextlib

    t_start = time.perf_counter()
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    workers = workers or os.cpu_count() or 1
    configs = kit.configurations(limit, validate=False)
    stages = {"expand": time.perf_counter() - t_start}
    cols = columns(kit)
    out = Path(out)
    version = code_version()
    engine = Engine(dask, workers)
    with contextlib.ExitStack() as stack:
        todo = _todo(configs, out, version)[1]
        if todo:
            stack.enter_context(engine)
            t0 = time.perf_counter()
            _check(kit, configs, todo, engine)
            stages["check"] = time.perf_counter() - t0
        for d in (out, out / "configs", out / "rows", out / "params"):
            d.mkdir(parents=True, exist_ok=True)
        stack.enter_context(_DirLock(out))
        t0 = time.perf_counter()
        for d in ("configs", "rows", "params"):
            for p in _stale_temp_files(out / d):
                p.unlink(missing_ok=True)
        rows, todo = _todo(configs, out, version, repair=True)  # again, under the lock
        # workers on this machine write the files of what they compute, in parallel
        shared_fs = engine.dask in (None, "local")
        _write_configs(kit, configs, out, skip={c.id for c in todo} if shared_fs else set())
        skipped = len(rows)
        stages["prepare"] = time.perf_counter() - t0
        n_workers = engine.workers if todo else workers
        log(
            f"{kit.name}: {len(configs)} configurations, {skipped} done already, "
            f"{len(todo)} to run on the {engine.name} ({n_workers} workers)"
        )
        if todo and shared_fs:
            from app.pipeline import COMPILING, kernels_compiled

            if kernels_compiled() is False:  # a minute without results would look like a hang
                log(f"{COMPILING}: each worker compiles them before its first result")
        t0 = time.perf_counter()
        timings = _run(configs, todo, engine, out, rows, cols, progress) if todo else []
        stages["run"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        table = _table_rows(configs, rows, cols)
        # the report's figures (its cost) on this machine's idle workers, while the table is
        # written here
        figures = _render_figures(kit, table, engine) if todo and shared_fs else {}
        write_table(out, table, cols)
        from app.sweep_report import write_sweep_report

        images = {}
        for column, wait in figures.items():
            try:
                images[column] = wait()
            except Exception:  # noqa: BLE001 - then the report renders it here (or says why)
                pass
        write_sweep_report(out / "report.html", kit, table, cols, images)
        stages["table"] = time.perf_counter() - t0
        t0 = time.perf_counter()  # the engine's shut-down and the lock's release, below
    stages["stop"] = time.perf_counter() - t0
    return SweepSummary(
        out=out,
        total=len(configs),
        skipped=skipped,
        computed=len(todo),
        ok=sum(bool(r["ok"]) for r in table),
        safe=sum(r["safe"] is True for r in table),
        engine=engine.name,
        seconds=time.perf_counter() - t_start,
        timings=timings,
        stages=stages,
    )


def _render_figures(
    kit: Kit, table: list[dict[str, Any]], engine: Engine
) -> dict[str, Callable[[], bytes]]:
    """Start the report's figure of every axis on the engine (:func:`app.sweep_report.axis_png`
    from the columns it reads); axis column -> waits for its PNG."""
    from app.sweep_report import axis_png, figure_rows

    bases = tuple(kit.bases)
    return {
        a.column: engine.submit(axis_png, bases, figure_rows(table, a.column), a.column)
        for a in kit.axes
    }


def _todo(
    configs: list[Configuration], out: Path, version: str, *, repair: bool = False
) -> tuple[dict[str, dict[str, Any]], list[Configuration]]:
    """(rows done already with ``version``, by id; the configurations still to run, each id
    once: two bases that give the same aircraft are computed once).  ``repair``: also rewrite
    each done row's parameter files as its row records them (what a power loss after the
    row's flush, or a user's edit, changed; under the lock only)."""
    rows: dict[str, dict[str, Any]] = {}
    todo: list[Configuration] = []
    queued: set[str] = set()
    for c in configs:
        if c.id in rows or c.id in queued:
            continue
        old = _read_row(out / "rows" / f"{c.id}.json")
        if old is not None and old["row"].get("code_version") == version:
            rows[c.id] = old["row"]
            if repair:
                _write_params(out, c.id, old["px4"], old["parm"])
        else:
            todo.append(c)
            queued.add(c.id)
    return rows, todo


def _check(
    kit: Kit, configs: list[Configuration], todo: list[Configuration], engine: Engine
) -> None:
    """Validate ``todo`` on the engine; raise the kit error of the first invalid one (in kit
    order)."""
    items = list(enumerate(c.assembly for c in todo))
    size = batch_size(
        len(items), engine.workers, distributed=engine.distributed, cost_s=CHECK_COST_S
    )
    bad = [e for errs in engine.map(check_batch, _batches(items, size)) for e in errs]
    if bad:
        i, why = min(bad)
        raise kit.error(todo[i].base, todo[i].values, why)


def _write_configs(
    kit: Kit, configs: list[Configuration], out: Path, skip: set[str] = frozenset()
) -> None:
    """``configs/<id>.toml`` of every configuration but those in ``skip`` (their workers write
    them), and the user airfoil files beside them."""
    airfoils: dict[str, Path] = {}  # file name in configs/ -> where it came from
    for c in configs:
        for f in c.airfoil_files:
            prev = airfoils.setdefault(f.name, f)
            if prev != f and prev.read_bytes() != f.read_bytes():
                raise SweepError(
                    f"{kit.source}: two bases use different airfoil files named "
                    f"{f.name} ({prev}, {f}); rename one"
                )
        if c.id not in skip:
            _write_if_changed(out / "configs" / f"{c.id}.toml", c.toml())
    for name, f in airfoils.items():
        _write_if_changed(out / "configs" / name, f.read_bytes())


def _run(configs, todo, engine, out, rows, cols, progress) -> list[dict[str, float]]:
    """Compute ``todo`` on the engine; each result's files are written as it is computed (by
    the worker on this machine's engines, else as its batch returns); ``rows`` gets them."""
    import functools

    from tqdm import tqdm

    tasks = [Task(c.id, c.toml(), str(out / "configs" / f"{c.id}.toml"), c.assembly) for c in todo]
    size = batch_size(len(tasks), engine.workers, distributed=engine.distributed)
    cap = max(size, len(tasks) // (4 * engine.workers))  # still 4 batches per worker
    batches = geometry_batches(tasks, [geometry_key(c.assembly) for c in todo], size, cap)
    batches = balanced_batches(batches, engine.workers, size)
    shared_fs = engine.dask in (None, "local")
    fn = functools.partial(run_batch, out=str(out) if shared_fs else None)
    timings: list[dict[str, float]] = []
    next_table = time.perf_counter() + TABLE_REFRESH_S
    with tqdm(
        total=len(tasks), unit="config", file=sys.stderr, disable=not progress, dynamic_ncols=True
    ) as bar:
        for batch in engine.map(fn, batches):
            for res in batch:
                if not res.get("written"):
                    write_result(out, res)
                rows[res["row"]["config"]] = res["row"]
                timings.append(res["timings"])
            bar.update(len(batch))
            if time.perf_counter() > next_table:
                t0 = time.perf_counter()
                write_table(out, _table_rows(configs, rows, cols), cols)
                next_table = next_table_refresh(t0, time.perf_counter())
    return timings


def next_table_refresh(start: float, end: float) -> float:
    """When to rebuild the table files next during a run, after a rebuild from ``start`` to
    ``end`` [s, ``time.perf_counter``]: :data:`TABLE_REFRESH_S` later, or later still when the
    rebuild is long (a large kit's table: ~0.1 ms a row), so it takes at most
    :data:`MAX_OVERHEAD` of the client's time, the time the client shares the cores with the
    workers.

    Parameters
    ----------
    start, end : float

    Returns
    -------
    float
    """
    return end + max(TABLE_REFRESH_S, (end - start) / MAX_OVERHEAD)


def geometry_batches(items: list, keys: list[str], size: int, cap: int) -> list[list]:
    """Batches that keep configurations of one lifting geometry together.

    One worker then computes the geometry's influence matrices once and reuses them
    (:func:`geometry.kit.geometry_key`).

    Parameters
    ----------
    items : list
    keys : list of str
        The geometry key of each item.
    size : int
        At least this many items per batch (the overhead rule, :func:`batch_size`).
    cap : int
        At most this many per batch.

    Returns
    -------
    list of list
    """
    groups: dict[str, list] = {}
    for item, k in zip(items, keys, strict=True):
        groups.setdefault(k, []).append(item)
    out: list[list] = []
    for g in groups.values():
        for i in range(0, len(g), cap):
            chunk = g[i : i + cap]
            if out and len(out[-1]) < size:
                out[-1] += chunk  # a batch below the overhead rule takes the next group too
            else:
                out.append(chunk)
    return out


def balanced_batches(batches: list[list], workers: int, size: int) -> list[list]:
    """The batches in submission order for an even finish: largest first, and the last ones
    (``workers`` x the largest batch's worth of items) split into batches of ``size``.

    The engines hand the next batch to whichever worker is free, so the workers then finish
    within about one small batch of each other instead of one large one.  A split batch stays
    in one lifting geometry (each piece comes from one batch of :func:`geometry_batches`).

    Parameters
    ----------
    batches : list of list
    workers : int
    size : int
        The smallest batch the overhead rule allows (:func:`batch_size`).

    Returns
    -------
    list of list
        The same items, each once.
    """
    order = sorted(batches, key=len, reverse=True)  # stable: kit order among equal sizes
    if not order:
        return order
    tail = workers * len(order[0])
    head: list[list] = []
    split: list[list] = []
    for b in reversed(order):
        if tail > 0 and len(b) > size:
            split[:0] = [b[i : i + size] for i in range(0, len(b), size)]
        else:
            (split if tail > 0 else head).insert(0, b)
        tail -= len(b)
    return head + split


def dry_run_text(kit: Kit, limit: int | None = None) -> str:
    """The configuration count per base (after validating every configuration).

    Parameters
    ----------
    kit : Kit
    limit : int, optional
        Only the first ``limit`` configurations.

    Returns
    -------
    str
    """
    configs = kit.configurations(limit)
    lines = [f"{kit.name}: {len(configs)} configurations"]
    for stem in kit.bases:
        axes = kit.applicable(stem)
        n = sum(c.base == stem for c in configs)
        dims = " x ".join(f"{len(a.values)} {a.column}" for a in axes) or "no axes"
        lines.append(f"  {stem}: {n}  ({dims})")
    return "\n".join(lines)
