"""Accuracy report: our strip models (`coupled`, `classic`) against AVL -> docs/validation.md.

    python scripts/validation_report.py [--out docs/validation.md] [--only NAME ...]

For the three reference aircraft (assets/aircraft) and the validation set (tests/data/validation):
like-for-like analysis (``--inviscid`` section data, AVL's CLAF from the same lift slopes, same
trim CL and Cm = 0), one AVL run per aircraft on the validation lattice (4 + 8 chordwise,
Richardson for the control derivatives), derivative tables with % differences for both models,
trim and static margin, and the rate-loop gains designed from each model and from AVL.
"""

from __future__ import annotations

import datetime
import sys
import time
from pathlib import Path

from docgen import REFERENCE, ROOT, VALIDATION, doc_parser, selected

sys.path.insert(0, str(ROOT))

from aero.analysis import analyze  # noqa: E402
from aero.avl_run import VALIDATION_LATTICE, run_avl  # noqa: E402
from aero.result import DERIVATIVE_KEYS  # noqa: E402
from app.compare import GAIN_KEYS, KEY_DERIVATIVES, compare, row  # noqa: E402
from geometry.assembly import load_assembly  # noqa: E402
from geometry.fileio import atomic_write  # noqa: E402

TARGET_PCT = 10.0
FILES = REFERENCE + VALIDATION


def _pct(r) -> str:
    return f"{r.diff_pct:+.1f} %" if r.diff_pct is not None else f"{r.diff_abs:+.4f}"


def _miss(r) -> bool:
    return (r.diff_pct is not None and abs(r.diff_pct) > TARGET_PCT) or not r.sign_ok


def run_one(path: Path) -> dict:
    asm = load_assembly(path)
    t0 = time.perf_counter()
    co = analyze(asm, model="coupled", inviscid=True)
    cl = analyze(asm, model="classic", inviscid=True)
    avl = run_avl(
        co.aircraft,
        airspeed=co.airspeed,
        density=co.density,
        mass=co.mass,
        section_data=co.airfoils,
        airfoil_dir=co.aircraft.base_dir,
        **VALIDATION_LATTICE,
    )
    cmp_co = compare(co, avl, design=asm.design)
    cmp_cl = compare(cl, avl, design=asm.design)
    cmps = {"coupled": cmp_co, "classic": cmp_cl}
    return {
        "path": path,
        "asm": asm,
        "coupled": co,
        "classic": cl,
        "avl": avl,
        "cmp": cmps,
        "seconds": time.perf_counter() - t0,
    }


def section(res: dict) -> list[str]:
    asm, avl = res["asm"], res["avl"]
    co, cl = res["cmp"]["coupled"], res["cmp"]["classic"]
    rel = res["path"].relative_to(ROOT)
    m = res["coupled"].mass
    L = [
        f"## {asm.name}",
        "",
        f"`{rel}` — {asm.airspeed:g} m/s, mass {m.mass:.3f} kg, S = {avl.reference.S:.4g} m², "
        f"b = {avl.reference.b:.4g} m, c = {avl.reference.c:.4g} m; AVL lattice "
        f"{avl.raw['sizes']['vortices']} vortices / {avl.mesh['strips']} strips "
        f"(+ the 2x chordwise run), AVL {avl.seconds:.1f} s.",
        "",
        "| derivative | AVL | coupled | Δ | classic | Δ |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for k in DERIVATIVE_KEYS:
        a, b = co.get(k), cl.get(k)
        mark = lambda r, key=k: " ❌" if key in KEY_DERIVATIVES and _miss(r) else ""  # noqa: E731
        kk = f"**{k}**" if k in KEY_DERIVATIVES else k
        L.append(
            f"| {kk} | {a.avl:.4g} | {a.ours:.4g} | {_pct(a)}{mark(a)} | {b.ours:.4g} | "
            f"{_pct(b)}{mark(b)} |"
        )
    L += ["", "| trim | AVL | coupled | Δ | classic | Δ |", "|---|---:|---:|---:|---:|---:|"]
    trim_rows = zip((*co.trim, co.static_margin_pct), (*cl.trim, cl.static_margin_pct), strict=True)
    for a, b in trim_rows:  # static margin in % MAC, as everywhere people read it
        L.append(f"| {a.key} | {a.avl:.4g} | {a.ours:.4g} | {_pct(a)} | {b.ours:.4g} | {_pct(b)} |")
    if co.gains:
        L += [
            "",
            "| gain (PX4) | from AVL | coupled | Δ | classic | Δ |",
            "|---|---:|---:|---:|---:|---:|",
        ]
        for axis, rows in co.gains.items():
            crow = {r.key: r for r in cl.gains.get(axis, ())}
            for r in rows:
                c2 = crow.get(r.key)
                # classic gains against the same AVL gains (designed from the coupled base)
                c2 = row(r.key, c2.ours, r.avl, 1e-3) if c2 is not None else None
                ctext = f"{c2.ours:.4g} | {_pct(c2)}" if c2 else "— | —"
                L.append(f"| {axis} {r.key} | {r.avl:.4g} | {r.ours:.4g} | {_pct(r)} | {ctext} |")
    notes = list(dict.fromkeys((*co.notes, *cl.notes)))
    L += [""] + [f"- {n}" for n in notes] + ([""] if notes else [])
    return L


def summary(results: list[dict]) -> list[str]:
    L = [
        "## Summary: `coupled` on the key derivatives (Δ in % of AVL; ❌ = outside ±10 % or "
        "wrong sign)",
        "",
        "| aircraft | " + " | ".join(KEY_DERIVATIVES) + " | gains worst |",
        "|---|" + "---:|" * (len(KEY_DERIVATIVES) + 1),
    ]
    for res in results:
        c = res["cmp"]["coupled"]
        cells = []
        for k in KEY_DERIVATIVES:
            r = c.get(k)
            cells.append((_pct(r) if abs(r.avl) > 1e-9 else "n/a") + (" ❌" if _miss(r) else ""))
        g = [
            (f"{a} {r.key}", r)
            for a, rows in c.gains.items()
            for r in rows
            if r.diff_pct is not None and r.key in GAIN_KEYS
        ]
        gw = max(g, key=lambda x: abs(x[1].diff_pct)) if g else None
        gtxt = f"{gw[0]} {gw[1].diff_pct:+.1f} %" if gw else "—"
        if gw and abs(gw[1].diff_pct) > GAIN_TARGET_PCT:
            gtxt += " ❌"
        L.append(f"| {res['asm'].name} | " + " | ".join(cells) + f" | {gtxt} |")
    L += [
        "",
        "Same for `classic` (the source study's per-surface corrections):",
        "",
        "| aircraft | " + " | ".join(KEY_DERIVATIVES) + " |",
        "|---|" + "---:|" * len(KEY_DERIVATIVES),
    ]
    for res in results:
        c = res["cmp"]["classic"]
        cells = [_pct(c.get(k)) + (" ❌" if _miss(c.get(k)) else "") for k in KEY_DERIVATIVES]
        L.append(f"| {res['asm'].name} | " + " | ".join(cells) + " |")
    return L + [""]


GAIN_TARGET_PCT = 10.0


def verdict(results: list[dict]) -> list[str]:
    """The targets of the accuracy report, counted from the results (never asserted by hand).
    Gains: AVL's gains flown on our model meet every nominal and robust target there
    (``Comparison.cross``); a missing or failed axis counts as a miss."""
    deriv_ok, gain_misses = [], []
    for res in results:
        c = res["cmp"]["coupled"]
        deriv_ok.append(not any(_miss(c.get(k)) for k in KEY_DERIVATIVES))
        for axis in ("roll", "pitch", "yaw"):
            x = c.cross.get(axis)
            if x is None or not x["targets_met"]:
                why = "; ".join(x["notes"]) if x else "not designed"
                gain_misses.append(f"{res['asm'].name}: {axis} ({why})")
    n = len(results)
    missed = {m.split(":")[0] for m in gain_misses}
    L = [
        "## Verdict",
        "",
        f"- Key derivatives within 10 % of AVL with the right sign (`coupled`): "
        f"**{sum(deriv_ok)} of {n}** aircraft.",
        f"- Gains designed from AVL's derivatives meet every target flown on our model (all "
        f"three axes): **{n - len(missed)} of {n}** aircraft"
        + (" — misses: " + "; ".join(gain_misses) if gain_misses else "")
        + ".",
    ]
    return L + [""]


DISCUSSION = """## Discussion

- **`coupled` derivatives meet the target on every aircraft here** (see the verdict above for
  the gains).  The wing terms (CL_alpha,
  Cl_p, Cl_delta_a) agree to 1-4 %: the coupled horseshoe system captures the spanwise induction
  that `classic` lacks.
- **Largest remaining differences** (see the summary table) are the tail terms: Cm_alpha and
  Cm_delta_e (3-4 %, the tailless elevon layout's Cm_delta_e ~7 %) and, on twin-boom layouts,
  the fin terms Cn_beta / Cn_r / Cn_delta_r (~3-4 %, a fin standing on a tailplane; see
  docs/aero.md on junctions).  The tail sits in the wing's wake, and its loading
  is resolved chordwise by AVL (4-8 panels) but by one collocation point per strip (plus the
  flap elements) by us; a flap's lift on a low-aspect-ratio tail is where one-point theory is
  least accurate.  More chordwise elements on tail strips, or a 3D flap-effectiveness factor
  fitted against AVL, would close them.
- **Trim elevator** differs by up to ~0.5 deg (tens of % of a small number): it is
  -Cm0/Cm_delta_e, and the camber moment Cm0 of the PSU 94-097 wing comes from thin-airfoil
  theory on our side and from AVL's chordwise camber-slope sampling on the other; AVL's own value
  still moves by 0.06 deg from 8 to 16 chordwise panels.  Trim alpha agrees to ~0.2 deg.
- **Gains** (the robust law, docs/autopilot.md): the law's optimum is flat (many designs meet
  every target with nearly the same tracking), so two models a few % apart may land on gains
  some 10-40 % apart in P or FF that fly alike; the integral gain, which carries the tracking, is
  the best determined.  What the verdict counts is whether AVL's gains, flown on our model, meet
  every nominal and robust target there: with a +-25 % uncertainty box that is the question a
  builder needs answered.  An aircraft without a roll control (1seg_vtail) has no coordinated
  turn to design yaw in: its yaw (and roll) count as misses.
- **Where the gain verdict misses**: structural ones first -- 1seg_vtail has no aileron and
  3seg_elevon no rudder, so an axis is not designed (the export gate refuses both aircraft: a
  missing axis is a miss everywhere).  Then the yaw turn entry, which the robust law designs at
  the edge of its targets (the search's 2 deg / 3 point headroom is smaller than what a few %
  of Dutch-roll derivatives move there): AVL's yaw gains flown on our model keep 30 deg of PM
  (3seg_short_arm) or overshoot 31 % (7seg_twin) at one or three of the 32 corners; our own
  gains meet every target on both.  3seg_elevon's pitch (tailless: the elevons' moment and lift
  come from the same surface) with AVL's gains overshoots at the strong-control corners.
- **`classic`** (the source study's per-surface corrections) is 30-100 % off on Cl_p and
  Cl_delta_a (no spanwise induction), 35-78 % on Cn_beta / Cn_r / Cn_delta_r (no sidewash, no
  fin-tailplane interaction, V-tail panels treated independently) and up to 47 % on Cm_alpha
  (a single downwash gradient): it is kept for comparison only.
- **AVL's own accuracy** (docs/avl.md): with the validation lattice every key derivative is within
  ~0.5 % of a 2x finer lattice; the control derivatives converge only ~1/N chordwise and are
  Richardson-extrapolated.  Two modelling choices matter by more than that and are AVL's
  intended use: a fin standing on a tailplane is one AVL *component* with it (otherwise AVL's
  finite vortex core suppresses the endplate effect: Cn_beta -26 %, and it does not converge),
  and the tailplane has a section where the fin stands.  Bodies (booms, pod) are in neither model.
- Not covered: viscous effects (both sides inviscid here), stall, propeller slipstream, swept or
  tapered planforms (the module catalog has none).
"""


def main(argv=None) -> int:
    args = doc_parser(__doc__.splitlines()[0], ROOT / "docs" / "validation.md").parse_args(argv)
    files = selected(FILES, args.only)
    results = []
    for f in files:
        res = run_one(f)
        print(f"{f.stem}: {res['seconds']:.1f} s", file=sys.stderr)
        results.append(res)
    L = [
        "# Validation against AVL",
        "",
        f"Generated by `scripts/validation_report.py` on {datetime.date.today()} "
        "(OptVL / AVL 3.x; see `docs/avl.md` for the export and the lattice study).",
        "Like for like: thin-airfoil (`--inviscid`) section data in our models, AVL sections "
        "with the same airfoil camber (AFILE) and `CLAF = cl_alpha / 2π`, the same reference "
        "S/b/c and CG, trimmed at the same CL (L = W) with Cm = 0 by the elevator. Derivatives: "
        "stability axes, per rad, rates p b/2V, q c/2V, r b/2V. Δ = (ours − AVL) / |AVL|; an "
        "absolute difference is given where |AVL| < 0.02. Gains: the same synthesis run on our "
        "linear model and on that model with AVL's derivatives substituted (`app/compare.py`).",
        "",
    ]
    L += summary(results)
    L += verdict(results)
    L += [DISCUSSION.rstrip(), ""]
    for res in results:
        L += section(res)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(out, "\n".join(L).rstrip() + "\n")
    print(f"wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
