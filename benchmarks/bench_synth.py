"""Synthesis speed benchmark (a script, not a test): ``python benchmarks/bench_synth.py``.

Times ``synth.design.synthesize_result`` (the three rate loops with the robust law: the search
over the uncertainty box, then the checks on all 32 corners; what the GUI reruns on every edit)
on each reference aircraft, and the PX4-autotune law beside it, interleaved in the same run
(median of ``--repeats``), with the ratio and the number of closed-loop simulations the search ran
(variant x closed loop, over the three axes).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from aero.analysis import analyze
from geometry.assembly import load_assembly
from synth import law as law_mod
from synth.design import synthesize_result

ROOT = Path(__file__).resolve().parents[1]
AIRCRAFT = ("3seg_twin", "5seg_twin", "5seg_vtail")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    print(f"{'aircraft':12s} {'robust [ms]':>12s} {'px4-autotune [ms]':>18s} {'ratio':>6s} "
          f"{'simulations':>12s}")  # fmt: skip
    for name in AIRCRAFT:
        aero = analyze(load_assembly(ROOT / "assets" / "aircraft" / f"{name}.toml"))
        synthesize_result(aero)  # warm the caches python-control and numpy build once
        counts: list[int] = []
        orig = law_mod.design

        def counting(*a, _orig=orig, _counts=counts, **k):
            d = _orig(*a, **k)
            _counts.append(d.evaluated)
            return d

        law_mod.design = counting
        t_rob, t_px4 = [], []
        try:
            for _ in range(args.repeats):
                counts.clear()
                t0 = time.perf_counter()
                synthesize_result(aero)
                t_rob.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                synthesize_result(aero, {"law": "px4-autotune"})
                t_px4.append(time.perf_counter() - t0)
        finally:
            law_mod.design = orig
        a, b = statistics.median(t_rob) * 1e3, statistics.median(t_px4) * 1e3
        print(f"{name:12s} {a:12.0f} {b:18.0f} {a / b:6.1f} {sum(counts):12d}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
