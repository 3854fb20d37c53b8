"""Time from process start to the first analysis shown (a script, not a test):
``python benchmarks/bench_startup.py [FILE] [-n 5] [--no-bytecode-cache] [--root DIR ...]``.

Each run is a new Python process that does what ``stripsynth serve FILE`` does (``create_app``
on a free port, no recovery) and reports, in wall-clock time since the parent started it:
the interpreter up, the server listening (URL printable), the meshes shown (the geometry push),
the first analysis shown (the first render with strips, derivatives and modes: the aero push)
and the gains shown (the full push).  Medians over ``-n`` processes; the numba cache, the
bytecode cache and the OS file cache are warm after the first (discarded) run, as for a user
who has run stripsynth before.  ``--no-bytecode-cache`` keeps ``PYTHONDONTWRITEBYTECODE`` as
the environment has it (this sandbox sets it: every stripsynth module is then compiled from
source at each start, ~0.1 s more).  Several ``--root`` trees (e.g. an export of an older
commit) are timed interleaved, one process of each in turn, so they share the machine's load.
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

ROOT = Path(__file__).resolve().parent.parent

CHILD = r"""
import time
t_exec = time.time()
import json, sys
from app.server import create_app
app = create_app(sys.argv[1], host="127.0.0.1", port=0, recovery=False, offer_recovery=False)
t_ready = time.time()
while app.pushes == 0:
    time.sleep(0.002)
t_first = time.time()
shown = {m.split(".")[0] for m in list(sys.modules)}  # by the aero push (give or take 2 ms)
app.wait_idle(300)
t_full = time.time()
# geometry_pushed: a perf_counter stamp (absent in older trees: then the aero push's time)
stamp = getattr(app, "geometry_pushed", (0, time.perf_counter()))[1]
t_geom = t_full - (time.perf_counter() - stamp)
mods = {m.split(".")[0] for m in sys.modules}
app.stop()
heavy = ("control", "numba", "matplotlib", "scipy", "trimesh")
print(json.dumps({"exec": t_exec, "ready": t_ready, "geometry": min(t_geom, t_first),
                  "first": t_first, "full": t_full,
                  "heavy_first": sorted(m for m in heavy if m in shown),
                  "heavy": sorted(m for m in heavy if m in mods)}))
"""

KEYS = (
    ("exec", "interpreter up"),
    ("ready", "server listening"),
    ("geometry", "meshes shown (geometry push)"),
    ("first", "first analysis shown (aero push)"),
    ("full", "gains shown (full push)"),
)


def one(path: str, root: Path = ROOT, bytecode_cache: bool = True) -> dict:
    """One new process serving ``path`` from the source tree ``root``: the times [s] of
    :data:`KEYS` since it was started, and the heavy packages it had imported."""
    env = {**os.environ, "PYTHONPATH": str(root)}
    if bytecode_cache:  # as a user's install: .pyc files written once, then read
        env.pop("PYTHONDONTWRITEBYTECODE", None)
    t0 = time.time()
    out = subprocess.run([sys.executable, "-c", CHILD, path], capture_output=True, text=True,
                         env=env, cwd=root, check=True).stdout  # fmt: skip
    doc = json.loads(out.strip().splitlines()[-1])
    return {k: doc[k] - t0 for k, _ in KEYS} | {"heavy": doc["heavy"],
                                                "heavy_first": doc["heavy_first"]}  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file", nargs="?", default=str(ROOT / "assets/aircraft/3seg_twin.toml"))
    ap.add_argument("-n", type=int, default=5)
    ap.add_argument("--root", type=Path, action="append",
                    help="a source tree to time (default this one); repeat to compare")  # fmt: skip
    ap.add_argument("--no-bytecode-cache", action="store_true",
                    help="keep PYTHONDONTWRITEBYTECODE from the environment")  # fmt: skip
    args = ap.parse_args(argv)
    roots = args.root or [ROOT]
    cache = not args.no_bytecode_cache
    for root in roots:
        one(args.file, root, cache)  # warm-up: numba cache, bytecode cache, OS file cache
    runs: dict[Path, list[dict]] = {root: [] for root in roots}
    for _ in range(args.n):
        for root in roots:  # interleaved: the trees share the machine's load
            runs[root].append(one(args.file, root, cache))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    mode = "bytecode cache on" if cache else "PYTHONDONTWRITEBYTECODE as in the environment"
    print(f"{Path(args.file).name}: process start -> ... (median of {args.n} processes; "
          f"{mode}; load average {load:.2f} on {os.cpu_count()} cores)")  # fmt: skip
    for root in roots:
        if len(roots) > 1:
            print(f" {root}")
        for k, label in KEYS:
            v = [r[k] for r in runs[root]]
            print(f"  {label:34s} {1e3 * statistics.median(v):7.0f} ms  (best {1e3 * min(v):.0f})")
        last = runs[root][-1]
        print(f"  heavy packages by the aero push:  {', '.join(last['heavy_first']) or 'none'}")
        print(f"  heavy packages by the full push:  {', '.join(last['heavy']) or 'none'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
