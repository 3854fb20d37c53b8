"""JSBSim flight speed benchmark (a script, not a test): ``python benchmarks/bench_fly.py``.

Per reference aircraft, in one run: the export (strip-model tables + XML), the JSBSim load and
trim, and the wall time of a 10 s maneuver at 250 Hz (2,500 steps of JSBSim with PX4's rate
loops in Python: the reference roll-rate step held for 10 s, then 10 s wings level in moderate
turbulence under the attitude loop), median of ``--repeats``; the target is <= 1 s per 10 s.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from app.fly import Simulator, export_model, px4_params, rate_step, wings_level
from app.pipeline import run_pipeline
from geometry.assembly import load_assembly

ROOT = Path(__file__).resolve().parents[1]
AIRCRAFT = ("3seg_twin", "5seg_twin", "5seg_vtail")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print(f"{'aircraft':<12}{'export s':>10}{'load+trim s':>13}{'10 s step':>11}"
          f"{'10 s turb':>11}{'real-time x':>13}")  # fmt: skip
    for name in AIRCRAFT:
        pipe = run_pipeline(load_assembly(ROOT / "assets" / "aircraft" / f"{name}.toml"))
        ax = pipe.synth.axes["roll"]
        exp, load, step, turb = [], [], [], []
        for _ in range(args.repeats):
            with tempfile.TemporaryDirectory() as root:
                t0 = time.perf_counter()
                export_model(pipe, root, name)
                t1 = time.perf_counter()
                sim = Simulator(root, name, px4_params(pipe), pipe.aero)
                t2 = time.perf_counter()
                rate_step(sim, "roll", ax.command, 10.0)
                t3 = time.perf_counter()
                sim.reset()
                sim.turbulence("moderate")
                t4 = time.perf_counter()
                wings_level(sim, 10.0)
                t5 = time.perf_counter()
            exp.append(t1 - t0)
            load.append(t2 - t1)
            step.append(t3 - t2)
            turb.append(t5 - t4)
        m = statistics.median
        print(f"{name:<12}{m(exp):>10.3f}{m(load):>13.3f}{m(step):>11.3f}{m(turb):>11.3f}"
              f"{10.0 / max(m(step), m(turb)):>13.1f}")  # fmt: skip
    print(f"(medians of {args.repeats}; 'real-time x' = simulated / wall time of the slower run)")


if __name__ == "__main__":
    main()
