"""Cost of the cheap checks before any aerodynamics (a script, not a test):
``python benchmarks/bench_preflight.py [-n 50]``.

Per aircraft (the reference aircraft and a 161-segment chain with a tail, 80 m of wing), the
median over ``-n`` runs of: the symmetry check (``aero.preflight.symmetry_warning``), the
plausibility check (wing loading, mass per span), and the whole ``preflight`` (mass properties
and strip counts included, warm caches as after the first edit). Each must cost milliseconds.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from aero.errors import AeroError  # noqa: E402
from aero.preflight import plausibility_warnings, preflight, symmetry_warning  # noqa: E402
from geometry.assembly import load_assembly, parse_assembly  # noqa: E402
from geometry.layout import build_aircraft  # noqa: E402
from geometry.mass import mass_properties  # noqa: E402
from geometry.strips import strip_counts  # noqa: E402


def chain_text(n: int) -> str:
    """``n`` default wing segments in one straight chain, a conventional tail on the root."""
    lines = ["format = 1", 'name = "chain"', "[flight]", "airspeed = 15.0",
             "[[module]]", 'id = "center"', 'type = "wing_segment"']  # fmt: skip
    for side in ("left", "right"):
        prev = "center"
        for k in range(1, (n - 1) // 2 + 1):
            lines += ["[[module]]", f'id = "{side}{k}"', 'type = "wing_segment"',
                      f'attach = "{prev}.{side}"']  # fmt: skip
            prev = f"{side}{k}"
    lines += ["[[module]]", 'id = "tail"', 'type = "tail"', 'attach = "center.boom_center"']
    return "\n".join(lines) + "\n"


def _median_ms(fn, n: int) -> float:
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1e3 * statistics.median(ts)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=50)
    args = ap.parse_args(argv)
    cases = {p.stem: load_assembly(p) for p in sorted((ROOT / "assets/aircraft").glob("*.toml"))}
    cases["chain of 161"] = parse_assembly(chain_text(161), "chain.toml")
    for name, asm in cases.items():
        ac = build_aircraft(asm)
        mass = mass_properties(ac).mass

        def whole(ac=ac) -> None:
            try:
                preflight(ac, lambda: mass_properties(ac).mass,
                          lambda: int(strip_counts(ac).sum()))  # fmt: skip
            except AeroError:
                pass  # refused (the chain's 80 m span): refusing is the check's answer

        whole()
        plaus_us = 1e3 * _median_ms(lambda ac=ac, m=mass: plausibility_warnings(ac, m), args.n)
        print(f"{name:14s} {len(ac.panels):4d} panels: symmetry "
              f"{_median_ms(lambda ac=ac: symmetry_warning(ac), args.n):6.2f} ms, plausibility "
              f"{plaus_us:5.1f} "
              f"us, whole preflight {_median_ms(whole, args.n):6.2f} ms")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
