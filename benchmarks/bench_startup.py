"""Time from process start to the first analysis shown (a script, not a test):
``python benchmarks/bench_startup.py [FILE] [-n 5]``.

Each run is a new Python process that does what ``stripsynth serve FILE`` does (``create_app``
on a free port, no recovery) and reports, in wall-clock time since the parent started it:
the interpreter up, the server listening (URL printable), the first analysis shown (the first
render with strips, derivatives and modes: the aero push) and the gains shown (the full push).
Medians over ``-n`` processes; the numba cache and the OS file cache are warm after the first
(discarded) run, as for a user who has run stripsynth before.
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
app.wait_idle(300)
t_full = time.time()
mods = sorted(m for m in sys.modules if m.split(".")[0] in ("control", "numba", "matplotlib"))
app.stop()
print(json.dumps({"exec": t_exec, "ready": t_ready, "first": t_first, "full": t_full,
                  "heavy": sorted({m.split(".")[0] for m in mods})}))
"""

KEYS = (
    ("exec", "interpreter up"),
    ("ready", "server listening"),
    ("first", "first analysis shown (aero push)"),
    ("full", "gains shown (full push)"),
)


def one(path: str, root: Path = ROOT) -> dict:
    env = {**os.environ, "PYTHONPATH": str(root)}
    t0 = time.time()
    out = subprocess.run([sys.executable, "-c", CHILD, path], capture_output=True, text=True,
                         env=env, cwd=root, check=True).stdout  # fmt: skip
    doc = json.loads(out.strip().splitlines()[-1])
    return {k: doc[k] - t0 for k, _ in KEYS} | {"heavy": doc["heavy"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file", nargs="?", default=str(ROOT / "assets/aircraft/3seg_twin.toml"))
    ap.add_argument("-n", type=int, default=5)
    ap.add_argument("--root", type=Path, default=ROOT,
                    help="the source tree to time (e.g. an export of an older commit)")  # fmt: skip
    args = ap.parse_args(argv)
    one(args.file, args.root)  # warm-up: numba cache, OS file cache
    runs = [one(args.file, args.root) for _ in range(args.n)]
    print(f"{Path(args.file).name}: process start -> ... (median of {args.n} processes)")
    for k, label in KEYS:
        v = [r[k] for r in runs]
        print(f"  {label:34s} {1e3 * statistics.median(v):7.0f} ms  (best {1e3 * min(v):.0f})")
    print(f"  heavy packages imported by then: {', '.join(runs[-1]['heavy']) or 'none'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
