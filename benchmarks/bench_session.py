"""Edit -> push latency of the configurator, server side (no browser).

Drives a :class:`app.session.Session` inside a running app (``create_app``: real viser server,
full scene + panel render in one ``server.atomic()``), times each edit from the call until the
worker has published the result (``wait_idle``), and prints medians, split into pipeline
(geometry + aero + synth) and our own overhead (edit op + meshes + render). Phase 1 of a push
(the edited meshes, sent before the analysis runs) is timed separately.

    python benchmarks/bench_session.py [FILE] [-n 15]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from app.recovery import RecoveryStore  # noqa: E402
from app.server import create_app  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file", nargs="?", default=str(ROOT / "assets/aircraft/5seg_vtail.toml"))
    ap.add_argument("-n", type=int, default=15, help="edits per kind")
    args = ap.parse_args(argv)

    import tempfile

    with tempfile.TemporaryDirectory() as d:
        app = create_app(args.file, recovery=RecoveryStore(d))
        try:
            t0 = time.perf_counter()
            app.wait_idle(300)
            first = 1e3 * (time.perf_counter() - t0)
            print(f"{Path(args.file).name}: first analysis + render {first:.0f} ms")
            s = app.session
            edits = {
                # a new value every time, as a user typing or dragging: no cache can help
                "wing span (pair)": lambda i: s.set_field("right2", "span", 0.5 + 0.003 * (i + 1)),
                "tail chord": lambda i: s.set_field(
                    s.assembly.ids[-1], "chord", 0.15 + 0.002 * (i + 1)
                ),
                "roll zeta": lambda i: s.set_design("roll.zeta", 0.7 + 0.05 * (i % 2)),
                "undo/redo": lambda i: s.undo() if i % 2 == 0 else s.redo(),
            }
            for name, edit in edits.items():
                total, pipe, ours, geo = [], [], [], []
                for i in range(args.n):
                    t = time.perf_counter()
                    edit(i)
                    app.wait_idle(300)
                    total.append(time.perf_counter() - t)
                    v, tg = app.geometry_pushed
                    if v == s.version:
                        geo.append(tg - t)
                    r = s.result
                    p = sum(r.timings.values())
                    pipe.append(p)
                    ours.append(total[-1] - p)
                med = statistics.median
                print(
                    f"  {name:18s} edit->geometry push {1e3 * med(geo):5.1f} ms | "
                    f"edit->full push {1e3 * med(total):6.1f} ms (pipeline "
                    f"{1e3 * med(pipe):6.1f} ms, session+render {1e3 * med(ours):5.1f} ms)"
                )
            # a burst like a dragged slider: 50 edits back to back, one wait
            t = time.perf_counter()
            runs0 = len(s.timings)
            for i in range(50):
                s.set_field("right2", "span", 0.5 + 0.002 * i)
            app.wait_idle(300)
            print(
                f"  burst of 50 edits: settled in {1e3 * (time.perf_counter() - t):.0f} ms, "
                f"{len(s.timings) - runs0} pipeline runs (coalesced)"
            )
            sel = []
            for i in range(args.n):
                t = time.perf_counter()
                s.select(("right1", "left1")[i % 2])
                sel.append(time.perf_counter() - t)
            print(f"  selection change (no analysis): median {1e3 * statistics.median(sel):.1f} ms")
        finally:
            app.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
