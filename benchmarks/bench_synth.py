"""Synthesis speed benchmark (a script, not a test): ``python benchmarks/bench_synth.py``.

Times ``synth.design.synthesize_result`` (the three rate loops with the robust law: the search
over the uncertainty box, then the checks on all 32 corners; what the GUI reruns on every edit)
on each reference aircraft, and the PX4-autotune law beside it, interleaved in the same run
(median of ``--repeats``), with the ratio and the number of closed-loop simulations the search ran
(variant x closed loop, over the three axes).

``--root DIR`` (repeatable): compare source trees instead (e.g. an export of an older commit,
``git worktree add /tmp/old <commit>``): each tree times the robust law in its own process, the
trees interleaved ``--rounds`` times so that they share the machine's load; medians of wall and
CPU time (the CPU time is less disturbed by other processes on a shared machine) and the ratio
to the first tree.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
AIRCRAFT = ("3seg_twin", "5seg_twin", "5seg_vtail")


def _robust_times(repeats: int) -> dict[str, list[list[float]]]:
    """Per aircraft ``[wall times, CPU times]`` [s] of the robust law (this process's tree)."""
    from aero.analysis import analyze
    from geometry.assembly import load_assembly
    from synth.design import synthesize_result

    out = {}
    for name in AIRCRAFT:
        aero = analyze(load_assembly(ROOT / "assets" / "aircraft" / f"{name}.toml"))
        synthesize_result(aero)  # warm: compiled kernels, python-control's first calls
        wall, cpu = [], []
        for _ in range(repeats):
            w, c = time.perf_counter(), time.process_time()
            synthesize_result(aero)
            wall.append(time.perf_counter() - w)
            cpu.append(time.process_time() - c)
        out[name] = [wall, cpu]
    return out


def _compare(roots: list[Path], repeats: int, rounds: int) -> int:
    runs: dict[Path, dict[str, list[list[float]]]] = {r: {} for r in roots}
    for _ in range(rounds):
        for root in roots:  # interleaved: the trees share the machine's load
            env = {**os.environ, "PYTHONPATH": str(root)}
            cmd = [sys.executable, str(Path(__file__).resolve()), "--json", str(repeats)]
            res = subprocess.run(cmd, env=env, cwd=root, capture_output=True, text=True)
            if res.returncode:
                raise SystemExit(f"{root}: {res.stderr.strip().splitlines()[-1]}")
            for name, (w, c) in json.loads(res.stdout).items():
                acc = runs[root].setdefault(name, [[], []])
                acc[0] += w
                acc[1] += c
    med = statistics.median
    print(f"{'tree':40s} " + " ".join(f"{n + ' wall/cpu [ms]':>26s}" for n in AIRCRAFT))
    base = runs[roots[0]]
    for root in roots:
        cells = []
        for name in AIRCRAFT:
            w, c = (1e3 * med(x) for x in runs[root][name])
            ratio = med(base[name][1]) / med(runs[root][name][1])
            cells.append(f"{w:7.0f} /{c:5.0f} (x{ratio:4.2f})")
        print(f"{str(root)[-40:]:40s} " + " ".join(f"{c:>26s}" for c in cells))
    print(f"(x: CPU-time speed-up over the first tree; {rounds} rounds x {repeats} repeats; "
          f"load average {os.getloadavg()[0]:.1f})")  # fmt: skip
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--root", type=Path, action="append", help="source trees to compare")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds (--root)")
    ap.add_argument("--json", type=int, metavar="REPEATS", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.json is not None:  # one tree's times, for --root
        print(json.dumps(_robust_times(args.json)))
        return 0
    if args.root:
        return _compare([r.resolve() for r in args.root], args.repeats, args.rounds)
    sys.path.insert(0, str(ROOT))
    from aero.analysis import analyze
    from geometry.assembly import load_assembly
    from synth import law as law_mod
    from synth.design import synthesize_result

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
