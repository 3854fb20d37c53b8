"""Synthesis speed benchmark (a script, not a test): ``python benchmarks/bench_synth.py``.

Times ``synth.design.synthesize_result`` (the three rate loops, what the GUI reruns on every
edit) on each reference aircraft: the batched search (the default) and the one-candidate-at-a-
time path it replaced (``synth.design.BATCHED = False``), interleaved in the same run (median of
``--repeats``), with the ratio, and checks that both give the same result (largest difference
relative to each array's magnitude over every number of the ``SynthResult``: gains, wn, margins,
metrics, step responses, trade curves, poles).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

import synth.design as design_mod
from aero.analysis import analyze
from geometry.assembly import load_assembly
from synth.design import synthesize_result
from synth.result import flatten

ROOT = Path(__file__).resolve().parents[1]
AIRCRAFT = ("3seg_twin", "5seg_twin", "5seg_vtail")


def difference(a, b) -> tuple[float, str, int]:
    """(largest relative difference, where, number of leaves); raises on a structural or
    non-numeric difference."""
    fa, fb = flatten(a), flatten(b)
    if fa.keys() != fb.keys():
        raise AssertionError(f"different fields: {sorted(set(fa) ^ set(fb))}")
    worst, where = 0.0, ""
    for k, x in fa.items():
        y = fb[k]
        if not isinstance(x, np.ndarray):
            if x != y:
                raise AssertionError(f"{k}: {x!r} != {y!r}")
            continue
        if x.shape != y.shape:
            raise AssertionError(f"{k}: shape {x.shape} != {y.shape}")
        if "poles" in k:
            x, y = np.sort_complex(x.ravel()), np.sort_complex(y.ravel())
        fin = np.isfinite(x)
        same_nonfinite = np.array_equal(x[~fin], y[~fin], equal_nan=True)
        if not (np.array_equal(fin, np.isfinite(y)) and same_nonfinite):
            raise AssertionError(f"{k}: different inf / nan")
        if fin.any():
            d = float(np.max(np.abs(x[fin] - y[fin]))) / max(float(np.max(np.abs(x[fin]))), 1e-300)
            if d > worst:
                worst, where = d, k
    return worst, where, len(fa)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()

    def sequential(aero, design):
        design_mod.BATCHED = False
        try:
            return synthesize_result(aero, design)
        finally:
            design_mod.BATCHED = True

    print(f"synthesize_result, median of {args.repeats} (old = BATCHED False)")
    print(f"{'aircraft':12s} {'new ms':>8s} {'old ms':>8s} {'ratio':>7s}  max rel diff")
    for name in AIRCRAFT:
        asm = load_assembly(str(ROOT / "assets" / "aircraft" / f"{name}.toml"))
        aero = analyze(asm)
        design = getattr(asm, "design", None)
        new_res, old_res = synthesize_result(aero, design), sequential(aero, design)
        t_new, t_old = [], []
        for _ in range(args.repeats):  # interleaved: the same machine load for both
            t = time.perf_counter()
            synthesize_result(aero, design)
            t_new.append(time.perf_counter() - t)
            t = time.perf_counter()
            sequential(aero, design)
            t_old.append(time.perf_counter() - t)
        m_new, m_old = statistics.median(t_new) * 1e3, statistics.median(t_old) * 1e3
        worst, where, n = difference(new_res, old_res)
        print(
            f"{name:12s} {m_new:8.1f} {m_old:8.1f} {m_old / m_new:6.2f}x  {worst:.1e} "
            f"({n} fields; at {where or '-'})"
        )


if __name__ == "__main__":
    main()
