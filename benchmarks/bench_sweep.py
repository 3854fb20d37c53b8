"""Sweep speed benchmark (a script, not a test): ``python benchmarks/bench_sweep.py``.

Sweeps a kit of the 5-segment class (``5seg_twin`` and ``5seg_vtail`` bases, boom length x
airspeed x pod mass) with each engine (the local process pool and a Dask ``LocalCluster``,
``--workers`` processes each), ``--repeats`` times into fresh directories, engines interleaved,
each sweep in a fresh Python process (as ``stripsynth sweep`` runs: nothing imported before),
and prints the medians of:

- configurations/s end to end (``run_sweep``: validation, engine start, compute, every file,
  engine shut-down) and of the run stage alone (compute, row files); ``process [s]``: the
  whole process (interpreter start, imports, reading the kit, the sweep);
- the per-stage split: client stages (expand = build + hash, check = engine start + validate
  on it, prepare = resume scan + configs/, run, table = CSV / Parquet / report, stop = the
  engine's shut-down) and, per configuration inside a worker, parse (the assembly to its
  file path; reading and validating the file only where the sweep has not validated it),
  geometry, aero, synth, the whole task;
- the CPU time of the client process and of the workers (per configuration computed: their
  start, imports, the compute and the files), less sensitive to other load on the machine;
- the parallel efficiency: run-stage rate / (workers / per-configuration task time);
- the per-configuration split of 20 configurations run one after the other in this process
  (warm), and the ideal rate it implies on ``--workers`` cores;
- each engine's scheduling cost per task (no-op tasks, same worker count), the numbers the
  batch size rule of ``app.sweep.batch_size`` uses, and the cost of one atomic file write.

``--against DIR`` also runs every sweep with the stripsynth checkout in ``DIR`` (its
``app.sweep``, same kit, same workers), interleaved with this checkout's, so a before / after
comparison sees the same load; each table then has a row per checkout and engine.

Run it alone (the machine's cores are the resource being measured).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

from app.sweep import Engine
from geometry.kit import parse_kit

ROOT = Path(__file__).resolve().parents[1]
AIRCRAFT = ROOT / "assets" / "aircraft"


def kit_text(n_boom: int, n_speed: int) -> str:
    booms = [round(0.45 + 0.2 * i / max(n_boom - 1, 1), 4) for i in range(n_boom)]
    speeds = [round(13.0 + 5.0 * i / max(n_speed - 1, 1), 4) for i in range(n_speed)]
    return f"""format = 1
name = "bench kit (5-segment class)"
bases = ["{AIRCRAFT / "5seg_twin.toml"}", "{AIRCRAFT / "5seg_vtail.toml"}"]
[[vary]]
modules = ["tail_l", "tail_r", "vtail"]
field = "boom_length"
values = {booms}
[[vary]]
flight = "airspeed"
values = {speeds}
[[vary]]
modules = ["pod"]
field = "mass"
values = [0.7, 0.9]
"""


#: One sweep in a fresh process: ``python -c SWEEP KIT OUT WORKERS DASK``, a JSON line back.
SWEEP = """
import json, resource, sys, time
t0 = time.perf_counter()
from app.sweep import run_sweep
from geometry.kit import load_kit
kit = load_kit(sys.argv[1])
c0 = resource.getrusage(resource.RUSAGE_SELF)
s = run_sweep(kit, sys.argv[2], workers=int(sys.argv[3]), dask=sys.argv[4] or None,
              progress=False, log=lambda m: None)
c1, ch = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps({"computed": s.computed, "seconds": s.seconds, "stages": s.stages,
                  "timings": s.timings, "process": time.perf_counter() - t0,
                  "client_cpu": c1.ru_utime + c1.ru_stime - c0.ru_utime - c0.ru_stime,
                  "worker_cpu": ch.ru_utime + ch.ru_stime,
                  "module": sys.modules["app.sweep"].__file__}))
"""


def sweep_process(tree: Path, kit_path: Path, out: Path, workers: int, dask: str | None):
    """One ``run_sweep`` in a fresh interpreter with ``tree`` first on its path: its summary
    (``computed``, ``seconds``, ``stages``, ``timings``), the process's wall time from its first
    line, and the CPU time of the client (during ``run_sweep``) and of its workers."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    t0 = time.perf_counter()
    cmd = [sys.executable, "-c", SWEEP, str(kit_path), str(out), str(workers), dask or ""]
    # cwd: the kit's directory (``python -c`` puts the working directory first on the path)
    done = subprocess.run(
        cmd, env=env, cwd=kit_path.parent, capture_output=True, text=True, check=False
    )
    if done.returncode != 0:
        raise SystemExit(f"sweep with {tree} failed:\n{done.stderr}")
    res = SimpleNamespace(**json.loads(done.stdout.strip().splitlines()[-1]))
    assert Path(res.module).resolve().is_relative_to(tree.resolve()), (res.module, tree)
    res.process = time.perf_counter() - t0  # interpreter start included
    return res


def _noop(batch):
    return batch


def task_overhead(dask: str | None, workers: int, n: int = 2000) -> float:
    """Wall time per no-op task [s] through an engine (submit to result, ``app.sweep.Engine``
    with its in-flight window), after a warm-up."""
    with Engine(dask, workers) as engine:
        list(engine.map(_noop, ([i] for i in range(4 * workers))))  # start the workers
        t0 = time.perf_counter()
        list(engine.map(_noop, ([i] for i in range(n))))
        return (time.perf_counter() - t0) / n


def atomic_write_cost(directory: Path, n: int = 200) -> float:
    """Median time of one ``atomic_write`` of a configuration-sized file (2 kB) [s]: the unit
    of a sweep's file cost (fsync included)."""
    from geometry.fileio import atomic_write

    times = []
    for i in range(n):
        t0 = time.perf_counter()
        atomic_write(directory / f"w{i % 10}.toml", "x" * 2000)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def serial_timings(kit, n: int) -> list[dict[str, float]]:
    """``run_one`` on the first ``n`` configurations in this process, one after the other, after
    one warm-up run (imports, airfoil tables): the per-configuration cost on one core."""
    from app.sweep import Task, run_one

    configs = kit.configurations(n + 1)
    tasks = [Task(c.id, c.toml(), f"<{c.id}>", c.assembly) for c in configs]  # as the sweep
    run_one(tasks[0])
    return [run_one(t)["timings"] for t in tasks[1:]]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--booms", type=int, default=5, help="boom length values (default 5)")
    ap.add_argument("--speeds", type=int, default=4, help="airspeed values (default 4)")
    ap.add_argument("--against", type=Path, help="another stripsynth checkout, interleaved")
    args = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    kit_path = tmp / "kit.toml"
    kit_path.write_text(kit_text(args.booms, args.speeds), encoding="utf-8")
    kit = parse_kit(kit_path.read_text(), str(kit_path))
    n = kit.count()
    trees = {"": ROOT} if args.against is None else {"this": ROOT, "against": args.against}
    print(f"kit: {n} configurations ({', '.join(kit.bases)}), {args.workers} workers, "
          f"{args.repeats} repeats, engines interleaved; cpu_count {os.cpu_count()}")  # fmt: skip
    for label, tree in trees.items():
        if label:
            print(f"{label}: {tree.resolve()}")
    engines = {"local pool": None, "dask LocalCluster": "local"}
    names = [f"{e}, {t}" if t else e for t in trees for e in engines]
    runs: dict[str, list] = {k: [] for k in names}
    try:
        for r in range(args.repeats):
            for label, tree in trees.items():
                for name, dask in engines.items():
                    out = tmp / f"out_{r}_{label}_{name.split()[0]}"
                    s = sweep_process(tree, kit_path, out, args.workers, dask)
                    assert s.computed == n, (s.computed, n)
                    runs[f"{name}, {label}" if label else name].append(s)
                    shutil.rmtree(out)
        overhead = {e: task_overhead(d, args.workers) for e, d in engines.items()}
        serial = serial_timings(kit, min(n, 20))
        write_cost = atomic_write_cost(tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    med = statistics.median
    ser_task = med(t["total"] for t in serial)
    print()
    print("| engine | configs/s end to end | configs/s run stage | parallel efficiency "
          "| e2e / ideal | process [s] | client CPU [s] | worker CPU [ms/config] |")  # fmt: skip
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for name, ss in runs.items():
        task = med(t["total"] for s in ss for t in s.timings)
        e2e = med(s.computed / s.seconds for s in ss)
        run = med(s.computed / s.stages["run"] for s in ss)
        print(f"| {name} | {e2e:.2f} | {run:.2f} | {run / (args.workers / task):.0%} "
              f"| {e2e / (args.workers / ser_task):.0%} | {med(s.process for s in ss):.2f} "
              f"| {med(s.client_cpu for s in ss):.2f} "
              f"| {1e3 * med(s.worker_cpu / s.computed for s in ss):.0f} |")  # fmt: skip
    print()
    print("per-stage split (medians over repeats; client stages for the whole kit, worker "
          "stages per configuration):")  # fmt: skip
    stage_names = ("expand", "check", "prepare", "run", "table", "stop")
    print("| engine | " + " | ".join(f"{k} [s]" for k in stage_names)
          + " | parse [ms] | geometry [ms] | aero [ms] | synth [ms] | task [ms] |")  # fmt: skip
    print("|---|" + "---:|" * (len(stage_names) + 5))
    for name, ss in runs.items():
        client = [med(s.stages.get(k, 0.0) for s in ss) for k in stage_names]
        worker = [1e3 * med(t.get(k, 0.0) for s in ss for t in s.timings)
                  for k in ("parse", "geometry", "aero", "synth", "total")]  # fmt: skip
        print(f"| {name} | " + " | ".join(f"{v:.2f}" for v in client) + " | "
              + " | ".join(f"{v:.1f}" for v in worker) + " |")  # fmt: skip
    stage = ("parse", "geometry", "aero", "synth", "total")
    ser = [1e3 * med(t.get(k, 0.0) for t in serial) for k in stage]
    print("| serial, one process, warm | " + " | ".join("" for _ in stage_names) + " | "
          + " | ".join(f"{v:.1f}" for v in ser) + " |")  # fmt: skip
    print()
    print(f"ideal rate on {args.workers} workers from the serial task time: "
          f"{args.workers / (ser[-1] / 1e3):.1f} configs/s")  # fmt: skip
    for name, o in overhead.items():
        print(f"scheduling cost per task, {name} ({args.workers} workers, no-op tasks): "
              f"{o * 1e3:.2f} ms")  # fmt: skip
    print(f"one atomic_write of a 2 kB file (fsync included): {write_cost * 1e3:.2f} ms")
    local = runs[names[0]]
    print(f"expand (build + hash) per configuration: "
          f"{1e3 * med(s.stages['expand'] for s in local) / n:.2f} ms")  # fmt: skip


if __name__ == "__main__":
    main()
