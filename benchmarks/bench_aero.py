"""Aero speed benchmark (a script, not a test): ``python benchmarks/bench_aero.py``.

Times trim + all stability/control derivatives + 6-DOF linear model + modes of
``assets/aircraft/5seg_vtail.toml`` at the default strip density (median of repeats, geometry
and mass properties prepared once, influence matrix cached as in the GUI), for both models; one
OptVL (AVL) run of the same aircraft at 8 chordwise / ~1,000 vortices in the same process run
(its solve time inside the worker and the wall time with export + subprocess) and the ratio;
then the coupled model's cost against strip count up to ~3,000 strips (cold = no cache, warm =
cached); cold after a one-module edit and fully cold at the default density.

First, per aircraft (``--aircraft``, default the four of ``assets/aircraft``): the **cold** and
**warm** medians of ``analyze(assembly)`` as the pipeline's aero stage times it -- cold after
``geometry.cache.clear_all()`` (every module-level cache: aircraft, strips, flap factors,
factored systems; a newly opened design) with the aircraft rebuilt outside the timing (the
pipeline's geometry stage), warm with everything cached.  ``--cold-warm`` stops there.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

from aero import coupled
from aero.analysis import analyze
from geometry.assembly import load_assembly
from geometry.layout import build_aircraft
from geometry.mass import mass_properties
from geometry.strips import DEFAULT_DENSITY, make_strips

ROOT = Path(__file__).resolve().parents[1]
# Small matrices (a few hundred strips) are faster on one BLAS thread, and a 2-core machine shared
# with other work suffers from oversubscription; override with OPENBLAS_NUM_THREADS.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def timed(fn, repeats: int, best: bool = False) -> float:
    """Median (or best) wall time of ``fn()`` [s]."""
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return min(ts) if best else statistics.median(ts)


def cold_warm(names: list[str], repeats: int) -> None:
    """Print the cold / warm ``analyze`` medians of each aircraft (see module docstring)."""
    from geometry.cache import clear_all

    print(f"analyze(assembly), medians of {repeats} (load {os.getloadavg()[0]:.2f}):")
    for name in names:
        asm = load_assembly(ROOT / "assets/aircraft" / f"{name}.toml")
        analyze(asm)  # imports, compiled kernels, airfoil polars

        def cold(asm=asm):
            clear_all()
            build_aircraft(asm)  # the pipeline's geometry stage, not timed as aero
            t = time.perf_counter()
            analyze(asm)
            return time.perf_counter() - t

        c = statistics.median(cold() for _ in range(repeats))
        w = timed(lambda asm=asm: analyze(asm), repeats)
        print(f"  {name:12s} cold {1e3 * c:6.2f} ms   warm {1e3 * w:6.2f} ms")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--no-avl", action="store_true")
    ap.add_argument("--aircraft", nargs="*", default=None, help="file stems (assets/aircraft)")
    ap.add_argument("--cold-warm", action="store_true", help="only the cold / warm medians")
    args = ap.parse_args()
    names = args.aircraft or sorted(p.stem for p in (ROOT / "assets/aircraft").glob("*.toml"))
    cold_warm(names, args.repeats)
    if args.cold_warm:
        return
    asm = load_assembly(ROOT / "assets/aircraft/5seg_vtail.toml")
    ac = build_aircraft(asm)
    mp = mass_properties(ac)
    st = make_strips(ac, DEFAULT_DENSITY)
    kw = dict(airspeed=asm.airspeed, air_density=asm.density, mass=mp, strips=st)
    print(f"5seg_vtail, {DEFAULT_DENSITY:.0f} strips/m: {st.n} strips")
    res = {}
    for model in ("classic", "coupled"):
        analyze(ac, model=model, **kw)  # warm caches

        def run(m=model):
            return analyze(ac, model=m, **kw)

        res[model] = timed(run, args.repeats)
        best = timed(run, args.repeats, best=True)
        print(f"  {model:8s} trim + derivatives + linear model + modes: "
              f"median {1e3 * res[model]:6.2f} ms, best {1e3 * best:6.2f} ms "
              f"over {args.repeats}")  # fmt: skip
    # cold: a changed geometry (right2's span edited as in the app) -> new strips, influence
    # matrices, LU, flap factors kappa (only of changed surface groups: the tails' kappa is
    # cached from the previous analysis), then trim + derivatives + linear model + modes;
    # "fully cold": every cache cleared first
    from geometry.assembly import set_field

    colds, fulls = [], []
    for i in range(max(3, args.repeats // 5)):
        for full, out in ((False, colds), (True, fulls)):
            coupled.clear_caches()
            analyze(ac, **kw)  # the aircraft before the edit (what the app analysed last)
            if full:
                coupled.clear_caches()
            a2 = set_field(asm, "right2", "span", 0.5 + 0.004 * (i + 1))
            ac2 = build_aircraft(a2)
            st2 = make_strips(ac2, DEFAULT_DENSITY)
            t = time.perf_counter()
            analyze(ac2, **dict(kw, strips=st2))
            out.append(time.perf_counter() - t)
    print(f"  coupled, cold after an edit (right2's span: influence matrices, LU, wing kappa, "
          f"then the analysis): median {1e3 * statistics.median(colds):.0f} ms, best "
          f"{1e3 * min(colds):.0f} ms over {len(colds)}")  # fmt: skip
    print(f"  coupled, fully cold (no cache): median {1e3 * statistics.median(fulls):.0f} ms, "
          f"best {1e3 * min(fulls):.0f} ms over {len(fulls)}")  # fmt: skip
    if not args.no_avl:
        from aero import avl_run

        if avl_run.optvl_available():
            r = avl_run.run_avl(ac, airspeed=asm.airspeed, density=asm.density, mass=mp,
                                nchord=8, nspan_density=24.0)  # fmt: skip
            print(
                f"  OptVL: {r.mesh['vortices']} vortices ({r.nchord} chordwise): solve "
                f"{1e3 * r.solve_seconds:.0f} ms, wall {1e3 * r.seconds:.0f} ms (subprocess)"
            )
            print(f"  ratio OptVL solve / coupled: {r.solve_seconds / res['coupled']:.0f}x, "
                  f"wall / coupled: {r.seconds / res['coupled']:.0f}x")  # fmt: skip
        else:
            print("  OptVL not installed: skipped")
    print("cost vs strip count (coupled; classic warm):")
    for dens in (24, 48, 96, 192, 384, 600):
        s = make_strips(ac, dens)
        k = dict(kw, strips=s)
        coupled.clear_caches()
        t = time.perf_counter()
        analyze(ac, **k)
        cold = time.perf_counter() - t
        warm = timed(lambda k=k: analyze(ac, **k), 5)
        cl = timed(lambda k=k: analyze(ac, model="classic", **k), 5)
        print(
            f"  {dens:4d}/m  N={s.n:5d}  coupled cold {1e3 * cold:8.1f} ms  warm "
            f"{1e3 * warm:7.1f} ms   classic {1e3 * cl:6.1f} ms"
        )


if __name__ == "__main__":
    main()
