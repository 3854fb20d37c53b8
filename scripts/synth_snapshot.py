"""Snapshot of every example aircraft's synthesis, for "same gains" checks across a refactor.

    python scripts/synth_snapshot.py dump OUT.json          # this checkout's results
    python scripts/synth_snapshot.py compare A.json B.json [--tol 1e-9]

``dump`` analyses the example, validation and unsafe aircraft (assets/aircraft,
tests/data/validation, tests/data/unsafe) and writes each one's synthesis JSON (robust law and
PX4-autotune law; an aircraft the analysis refuses is recorded with its error).  ``compare``
walks two snapshots and lists every value that differs by more than ``--tol`` (relative), exit
status 1 when any does.  Dump before a change (e.g. from a worktree of the old commit, with
``PYTHONPATH`` set to it), dump after, compare.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAWS = ("robust", "px4-autotune")


def _files(root: Path) -> list[Path]:
    return [
        *sorted((root / "assets" / "aircraft").glob("*.toml")),
        *sorted((root / "tests" / "data" / "validation").glob("*.toml")),
        *sorted((root / "tests" / "data" / "unsafe").glob("*.toml")),
    ]


def dump(out: Path) -> int:
    from aero.analysis import analyze
    from geometry.assembly import load_assembly
    from geometry.errors import StripsynthError
    from synth.design import synthesize_result

    snap: dict[str, object] = {}
    t0 = time.perf_counter()
    for f in _files(ROOT):
        name = str(f.relative_to(ROOT))
        try:
            aero = analyze(load_assembly(f))
        except StripsynthError as e:
            snap[name] = f"analysis refused: {e}"
            continue
        for law in LAWS:
            res = synthesize_result(aero, None if law == "robust" else {"law": law})
            snap[f"{name}|{law}"] = res.to_json()
    out.write_text(json.dumps(snap, indent=1, sort_keys=True, default=str))
    print(f"{out}: {len(snap)} entries in {time.perf_counter() - t0:.1f} s")
    return 0


def _differences(a, b, path: str, tol: float, out: list[str]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{path}/{k}: only in {'B' if k not in a else 'A'}")
            else:
                _differences(a[k], b[k], f"{path}/{k}", tol, out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: {len(a)} vs {len(b)} items")
        for i, (x, y) in enumerate(zip(a, b, strict=False)):
            _differences(x, y, f"{path}[{i}]", tol, out)
    elif isinstance(a, float) and isinstance(b, float):
        same = a == b or (math.isnan(a) and math.isnan(b))
        if not same and abs(a - b) > tol * max(abs(a), abs(b)):
            out.append(f"{path}: {a!r} vs {b!r}")
    elif a != b:
        out.append(f"{path}: {str(a)[:60]!r} vs {str(b)[:60]!r}")


def compare(a: Path, b: Path, tol: float) -> int:
    diffs: list[str] = []
    _differences(json.loads(a.read_text()), json.loads(b.read_text()), "", tol, diffs)
    for line in diffs[:50]:
        print(line)
    print(f"{len(diffs)} differences beyond {tol:g} relative")
    return 1 if diffs else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("dump", help="write this checkout's snapshot")
    d.add_argument("out", type=Path)
    c = sub.add_parser("compare", help="compare two snapshots")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    c.add_argument("--tol", type=float, default=1e-9, help="relative tolerance (default 1e-9)")
    args = ap.parse_args(argv)
    if args.cmd == "dump":
        # the modules come from PYTHONPATH (another tree) or the install; this tree last
        sys.path.append(str(ROOT))
        return dump(args.out)
    return compare(args.a, args.b, args.tol)


if __name__ == "__main__":
    raise SystemExit(main())
