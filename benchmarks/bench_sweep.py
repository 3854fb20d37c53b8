"""Sweep speed benchmark (a script, not a test): ``python benchmarks/bench_sweep.py``.

Sweeps a kit of the 5-segment class (``5seg_twin`` and ``5seg_vtail`` bases, boom length x
airspeed x pod mass) with each engine (the local process pool and a Dask ``LocalCluster``,
``--workers`` processes each), ``--repeats`` times into fresh directories, engines interleaved,
and prints the medians of:

- configurations/s end to end (validation, engine start, compute, every file) and of the run
  stage alone (compute, row files);
- the per-stage split: client stages (expand = build + hash, check = engine start + validate
  on it, prepare = resume scan + configs/, run, table = CSV / Parquet / report) and, per
  configuration inside a worker, parse (the assembly to its file path; reading and validating
  the file only where the sweep has not validated it), geometry, aero, synth, the whole task;
- the parallel efficiency: run-stage rate / (workers / per-configuration task time);
- the per-configuration split of 20 configurations run one after the other in this process
  (warm), and the ideal rate it implies on ``--workers`` cores;
- each engine's scheduling cost per task (no-op tasks, same worker count), the numbers the
  batch size rule of ``app.sweep.batch_size`` uses, and the cost of one atomic file write.

Run it alone (the machine's cores are the resource being measured).
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from app.sweep import Engine, run_sweep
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
    args = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    kit_path = tmp / "kit.toml"
    kit_path.write_text(kit_text(args.booms, args.speeds), encoding="utf-8")
    kit = parse_kit(kit_path.read_text(), str(kit_path))
    n = kit.count()
    print(f"kit: {n} configurations ({', '.join(kit.bases)}), {args.workers} workers, "
          f"{args.repeats} repeats, engines interleaved; cpu_count {os.cpu_count()}")  # fmt: skip
    engines = {"local pool": None, "dask LocalCluster": "local"}
    runs: dict[str, list] = {e: [] for e in engines}
    try:
        for r in range(args.repeats):
            for name, dask in engines.items():
                out = tmp / f"out_{r}_{name.split()[0]}"
                s = run_sweep(kit, out, workers=args.workers, dask=dask, progress=False,
                              log=lambda m: None)  # fmt: skip
                assert s.computed == n, (s.computed, n)
                runs[name].append(s)
                shutil.rmtree(out)
        overhead = {e: task_overhead(d, args.workers) for e, d in engines.items()}
        serial = serial_timings(kit, min(n, 20))
        write_cost = atomic_write_cost(tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    med = statistics.median
    print()
    print("| engine | configs/s end to end | configs/s run stage | parallel efficiency |")
    print("|---|---:|---:|---:|")
    for name, ss in runs.items():
        task = med(t["total"] for s in ss for t in s.timings)
        e2e = med(s.computed / s.seconds for s in ss)
        run = med(s.computed / s.stages["run"] for s in ss)
        print(f"| {name} | {e2e:.2f} | {run:.2f} | {run / (args.workers / task):.0%} |")
    print()
    print("per-stage split (medians over repeats; client stages for the whole kit, worker "
          "stages per configuration):")  # fmt: skip
    stage_names = ("expand", "check", "prepare", "run", "table")
    print("| engine | " + " | ".join(f"{k} [s]" for k in stage_names)
          + " | parse [ms] | geometry [ms] | aero [ms] | synth [ms] | task [ms] |")  # fmt: skip
    print("|---|" + "---:|" * (len(stage_names) + 5))
    for name, ss in runs.items():
        client = [med(s.stages[k] for s in ss) for k in stage_names]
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
    local = runs["local pool"]
    print(f"expand (build + hash) per configuration: "
          f"{1e3 * med(s.stages['expand'] for s in local) / n:.2f} ms")  # fmt: skip


if __name__ == "__main__":
    main()
