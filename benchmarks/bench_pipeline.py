"""Whole-pipeline speed (a script, not a test): ``python benchmarks/bench_pipeline.py``.

For each aircraft (default: 3seg_twin and 5seg_vtail), all in one process run:

* **cold** ``app.pipeline.run_pipeline``: every module-level cache cleared first
  (``geometry.cache.clear_all``: aircraft, strips, influence blocks, flap factors, factored
  systems), as for a newly opened design; airfoil polars stay loaded (files read once per
  process); median and best of ``--repeats``, with the per-stage split (geometry / aero / synth
  from ``PipelineResult.timings``);
* **warm**: the same assembly again (everything cached, as a GUI re-render);
* **OptVL** on the same aircraft in the same run (``aero.avl_run.run_avl``, 8 chordwise x 24
  strips/m as ``benchmarks/bench_aero.py``): its load + trim + derivatives inside the worker,
  and the wall time with export and subprocess; the ratios OptVL / cold pipeline.

With ``--session`` it then runs ``benchmarks/bench_session.py`` (the configurator's edit ->
geometry / aero / full push latencies) on the same aircraft, with ``--startup``
``benchmarks/bench_startup.py`` (process start -> first analysis shown); ``--all`` both.
Run it alone on the machine: medians, not means, but a loaded machine still slows everything.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from app.pipeline import run_pipeline  # noqa: E402
from geometry.assembly import load_assembly  # noqa: E402
from geometry.cache import clear_all  # noqa: E402

STAGES = ("geometry", "aero", "synth")


def _runs(asm, repeats: int, cold: bool) -> tuple[list[float], dict[str, list[float]]]:
    walls, stages = [], {k: [] for k in STAGES}
    for _ in range(repeats):
        if cold:
            clear_all()
        t = time.perf_counter()
        res = run_pipeline(asm)
        walls.append(time.perf_counter() - t)
        for k in STAGES:
            stages[k].append(res.timings.get(k, 0.0))
        if not res.ok:
            raise SystemExit(f"{asm.name}: {res.errors}")
    return walls, stages


def _ms(x: float) -> str:
    return f"{1e3 * x:6.1f} ms"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", default=["3seg_twin", "5seg_vtail"])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--no-avl", action="store_true")
    ap.add_argument("--session", action="store_true", help="also run bench_session.py")
    ap.add_argument("--startup", action="store_true", help="also run bench_startup.py")
    ap.add_argument("--all", action="store_true", help="--session and --startup")
    args = ap.parse_args(argv)
    med = statistics.median
    t0 = time.perf_counter()
    run_pipeline(load_assembly(ROOT / "assets/aircraft/3seg_twin.toml"))  # imports, JIT cache
    print(f"first pipeline in this process (imports, compiled kernels): "
          f"{_ms(time.perf_counter() - t0)}")  # fmt: skip
    for name in args.names:
        path = ROOT / "assets/aircraft" / f"{name}.toml"
        asm = load_assembly(path)
        run_pipeline(asm)
        cw, cs = _runs(asm, args.repeats, cold=True)
        ww, ws = _runs(asm, args.repeats, cold=False)
        split = " / ".join(f"{k} {1e3 * med(cs[k]):.1f}" for k in STAGES)
        print(f"{name}:")
        print(f"  cold pipeline (new design): median {_ms(med(cw))}, best {_ms(min(cw))} "
              f"over {args.repeats}  [{split} ms]")  # fmt: skip
        wsplit = " / ".join(f"{k} {1e3 * med(ws[k]):.1f}" for k in STAGES)
        print(f"  warm pipeline (cached):     median {_ms(med(ww))}, best {_ms(min(ww))}"
              f"  [{wsplit} ms]")  # fmt: skip
        if args.no_avl:
            continue
        from aero import avl_run

        if not avl_run.optvl_available():
            print("  OptVL not installed: no ratio")
            continue
        res = run_pipeline(asm)
        ac, aero = res.aircraft, res.aero
        r = avl_run.run_avl(ac, airspeed=aero.airspeed, density=aero.density, mass=aero.mass,
                            nchord=8, nspan_density=24.0)  # fmt: skip
        print(f"  OptVL ({r.mesh['vortices']} vortices): load + trim + derivatives "
              f"{_ms(r.solve_seconds)}, wall {_ms(r.seconds)} (export + subprocess)")  # fmt: skip
        print(f"  ratio OptVL / cold pipeline: {r.solve_seconds / med(cw):.1f}x (solve), "
              f"{r.seconds / med(cw):.1f}x (wall); OptVL solve / cold aero: "
              f"{r.solve_seconds / med(cs['aero']):.1f}x")  # fmt: skip
    files = [str(ROOT / "assets/aircraft" / f"{n}.toml") for n in args.names]
    if args.session or args.all:
        import bench_session

        bench_session.main([*files, "-n", str(args.repeats)])
    if args.startup or args.all:
        import bench_startup

        bench_startup.main([files[0]])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
