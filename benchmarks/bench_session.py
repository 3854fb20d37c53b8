"""Edit -> push latency of the configurator, server side (no browser).

Drives a :class:`app.session.Session` inside a running app (``create_app``: real viser server,
full scene + panel render in one ``server.atomic()``), times each edit from the call until the
worker has published the result with its gains (``wait_idle``), and prints medians, split into
pipeline (geometry + aero + synth) and our own overhead (edit op + meshes + render). The earlier
phases of the progressive push are timed separately: phase 1 (the edited meshes, sent before
the analysis runs) and phase 2 (strips, derivatives, modes; the Gains tab "updating…").

    python benchmarks/bench_session.py [FILE ...] [-n 15]
"""

from __future__ import annotations

import argparse
import re
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from app.recovery import RecoveryStore  # noqa: E402
from app.server import create_app  # noqa: E402


def _edits(s):
    """A span edit of the outermost mirrored wing pair, a tail chord edit, a design edit and
    undo/redo: a new value every time, as a user typing or dragging (no cache can help)."""
    ids = s.assembly.ids
    wing = max((m for m in ids if re.fullmatch(r"right\d+", m)), key=lambda m: int(m[5:]))
    tail = next(m for m in reversed(ids) if s.assembly.module(m).type in ("tail", "vtail"))
    chord = "chord" if s.assembly.module(tail).type == "vtail" else "horizontal.chord"
    return wing, {
        f"wing span ({wing} pair)": lambda i: s.set_field(wing, "span", 0.5 + 0.003 * (i + 1)),
        f"tail chord ({tail})": lambda i: s.set_field(tail, chord, 0.15 + 0.002 * (i + 1)),
        "roll zeta": lambda i: s.set_design("roll.zeta", 0.7 + 0.05 * (i % 2)),
        "undo/redo": lambda i: s.undo() if i % 2 == 0 else s.redo(),
    }


def bench(path: str, n: int) -> None:
    import tempfile

    med = statistics.median
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        app = create_app(path, recovery=RecoveryStore(d))
        try:
            app.wait_idle(300)
            first = 1e3 * (time.perf_counter() - t0)
            print(f"{Path(path).name}: first analysis + render {first:.0f} ms (in-process)")
            s = app.session
            wing, edits = _edits(s)
            for name, edit in edits.items():
                total, pipe, ours, geo, aero = [], [], [], [], []
                for i in range(n):
                    t = time.perf_counter()
                    edit(i)
                    app.wait_idle(300)
                    total.append(time.perf_counter() - t)
                    v, tg = app.geometry_pushed
                    if v == s.version:
                        geo.append(tg - t)
                    v, ta = getattr(app, "aero_pushed", (-1, 0.0))  # (older trees: none)
                    if v == s.version:
                        aero.append(ta - t)
                    p = sum(s.result.timings.values())
                    pipe.append(p)
                    ours.append(total[-1] - p)
                aero_txt = f"{1e3 * med(aero):6.1f} ms" if aero else "   n/a   "
                print(
                    f"  {name:24s} edit->geometry push {1e3 * med(geo):5.1f} ms | edit->aero "
                    f"push {aero_txt} | edit->full push {1e3 * med(total):6.1f} ms (pipeline "
                    f"{1e3 * med(pipe):6.1f} ms, session+render {1e3 * med(ours):5.1f} ms)"
                )
            # a burst like a dragged slider: 50 edits back to back, one wait
            t = time.perf_counter()
            runs0 = len(s.timings)
            for i in range(50):
                s.set_field(wing, "span", 0.5 + 0.002 * i)
            app.wait_idle(300)
            print(
                f"  burst of 50 edits: settled in {1e3 * (time.perf_counter() - t):.0f} ms, "
                f"{len(s.timings) - runs0} full pushes (coalesced)"
            )
            sel = []
            for i in range(n):
                t = time.perf_counter()
                s.select(("right1", "left1")[i % 2])
                sel.append(time.perf_counter() - t)
            print(f"  selection change (no analysis): median {1e3 * med(sel):.1f} ms")
        finally:
            app.stop()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = [str(ROOT / "assets/aircraft" / f"{n}.toml") for n in ("3seg_twin", "5seg_vtail")]
    ap.add_argument("files", nargs="*", default=default)
    ap.add_argument("-n", type=int, default=15, help="edits per kind")
    args = ap.parse_args(argv)
    for f in args.files:
        bench(f, args.n)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
