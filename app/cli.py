"""The ``stripsynth`` command.

Exit codes: 0 success, 2 bad input (file, module, field named in one line), 1 unexpected failure.
Bare ``stripsynth`` opens the configurator with the default aircraft.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from geometry.errors import StripsynthError

EXIT_BAD_INPUT = 2


def _load(path: str):
    from geometry.assembly import load_assembly

    return load_assembly(path)


def _default_path() -> str:
    from geometry.assembly import DEFAULT_AIRCRAFT

    return str(DEFAULT_AIRCRAFT)


def _progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _stages():
    """The pipeline's stage progress on stderr, for long analyses only (app.pipeline)."""
    from app.pipeline import StageReporter

    return StageReporter(lambda m: _progress(f"analysis: {m} ..."))


# --- subcommands -------------------------------------------------------------------------------


def cmd_validate(args) -> int:
    """``stripsynth validate``: check each file, one ok/error line per file.

    Parameters
    ----------
    args : argparse.Namespace
        The ``validate`` command's arguments (:func:`build_parser`).

    Returns
    -------
    int
        Exit code: 0 all valid, 2 any invalid.
    """
    from geometry.layout import build_aircraft

    bad = 0
    for f in args.files:
        try:
            asm = _load(f)
            ac = build_aircraft(asm)
        except StripsynthError as e:
            print(f"error: {e}", file=sys.stderr)
            bad += 1
            continue
        extra = f", {len(ac.unattached)} unattached" if ac.unattached else ""
        print(
            f"ok: {f}: '{asm.name}', {len(asm.modules)} modules{extra}, "
            f"S = {ac.reference.S:.4f} m^2, b = {ac.reference.b:.3f} m"
        )
    return EXIT_BAD_INPUT if bad else 0


def _field_lines(specs, indent: str = "  ") -> list[str]:
    lines = []
    for f in specs.values():
        if f.fields:
            lines.append(
                f"{indent}{f.name}: {f.description}" + (" (optional)" if f.optional else "")
            )
            lines += _field_lines(f.fields, indent + "  ")
            continue
        default = "" if f.default is None else f" = {f.default!r}"
        unit = f" [{f.unit}]" if f.unit else ""
        if f.choices:
            rng = "one of " + "|".join(f.choices)
        else:
            rng = f.range_text() if f.type in ("float", "int") else f"({f.type})"
        lines.append(f"{indent}{f.name}{unit}{default}  {rng}  {f.description}".rstrip())
    return lines


def cmd_modules(args) -> int:
    """``stripsynth modules``: the module catalog with defaults, units and limits.

    Parameters
    ----------
    args : argparse.Namespace
        The ``modules`` command's arguments (:func:`build_parser`).

    Returns
    -------
    int
        Exit code: 0.
    """
    from geometry.catalog import load_catalog

    for t in load_catalog().values():
        print(f"{t.name}: {t.description}")
        print(f"  attaches to a '{t.attaches_to}' port; ports: " + (", ".join(t.ports) or "none"))
        print("\n".join(_field_lines(t.fields)))
        print()
    return 0


def cmd_export(args) -> int:
    """``stripsynth export``: meshes, autopilot parameters (through the gate), AVL, JSBSim.

    Parameters
    ----------
    args : argparse.Namespace
        The ``export`` command's arguments (:func:`build_parser`).

    Returns
    -------
    int
        Exit code: 0 success, 2 bad input (one line on stderr).
    """
    from app.pipeline import run_pipeline
    from geometry.layout import build_aircraft

    wanted = [k for k in ("stl", "glb", "px4", "ardupilot", "avl", "jsbsim") if getattr(args, k)]
    if not wanted:
        print(
            "error: nothing to export: give --stl, --glb, --px4, --ardupilot, --avl or --jsbsim",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    asm = _load(args.file)
    aircraft = build_aircraft(asm)
    if args.stl or args.glb:
        from geometry.mesh import export_mesh

        for out in (args.stl, args.glb):
            if out:
                export_mesh(aircraft, out)
                print(f"wrote {out}")
    refused = False
    if args.px4 or args.ardupilot:
        pipe = run_pipeline(asm, model=args.model, progress=_stages())
        verdict = pipe.safety
        for w in verdict.warnings:
            print(f"warning: {w}", file=sys.stderr)
        if not verdict.safe and not args.force:
            _print_refusal(verdict.reasons)
            refused = True
        elif pipe.synth is None or pipe.aero is None:
            raise StripsynthError("; ".join(pipe.errors) or "no gains could be designed")
        else:
            from synth.export import Provenance, write_ardupilot, write_px4

            unsafe = () if verdict.safe else verdict.reasons
            prov = Provenance.from_aero(pipe.aero, asm.name, Path(args.file).read_bytes())
            if args.px4:
                write_px4(pipe.synth, args.px4, prov, unsafe)
                print(f"wrote {args.px4}" + (" (UNSAFE)" if unsafe else ""))
            if args.ardupilot:
                write_ardupilot(pipe.synth, args.ardupilot, prov, unsafe)
                print(f"wrote {args.ardupilot}" + (" (UNSAFE)" if unsafe else ""))
    if args.avl:
        from aero.avl_export import write_avl
        from geometry.mass import mass_properties

        mass = mass_properties(aircraft)
        for p in write_avl(
            aircraft, args.avl, mass=mass, nchord=args.avl_nchord, density=asm.density
        ):
            print(f"wrote {p}")
    if args.jsbsim:
        print(f"wrote {_export_jsbsim(asm, args)}")
    return EXIT_BAD_INPUT if refused else 0


def _export_jsbsim(asm, args) -> Path:
    from aero.jsbsim_model import DEFAULT_SERVO_TAU
    from app.fly import export_model
    from app.pipeline import run_pipeline

    pipe = run_pipeline(asm, model=args.model)
    if pipe.aero is None:
        raise StripsynthError("; ".join(pipe.errors) or "no aerodynamic model")
    tau = pipe.synth.actuator_tau if pipe.synth is not None else DEFAULT_SERVO_TAU
    return export_model(
        pipe, args.jsbsim, Path(args.file).stem, servo_tau=tau, rate_limit_deg_s=args.servo_rate
    )


def cmd_fly(args) -> int:
    """``stripsynth fly``: the exported gains flown in JSBSim (table or ``--json``).

    Parameters
    ----------
    args : argparse.Namespace
        The ``fly`` command's arguments (:func:`build_parser`).

    Returns
    -------
    int
        Exit code: 0 success, 2 bad input (one line on stderr).
    """
    from app.fly import MANEUVERS, fly, write_outputs
    from app.pipeline import run_pipeline

    asm = _load(args.file)
    pipe = run_pipeline(asm, model=args.model)
    if pipe.synth is None:
        raise StripsynthError("; ".join(pipe.errors) or "no gains could be designed")
    maneuvers = MANEUVERS if args.maneuver == "all" else (args.maneuver,)
    root = Path(args.out) / "jsbsim" if args.out else None
    report = fly(
        pipe,
        maneuvers,
        args.turbulence,
        args.seconds,
        args.amplitude,
        root=root,
        stem=Path(args.file).stem,
        gyro_noise=args.gyro_noise,
        gyro_cutoff_hz=args.gyro_cutoff,
        progress=_progress,
    )
    if args.out:
        for p in write_outputs(report, args.out):
            print(f"wrote {p}", file=sys.stderr if args.json else sys.stdout)
    if args.json:
        json.dump(report.to_json(), sys.stdout, indent=2)
        print()
    else:
        from app.fly import summary_text

        print(summary_text(report))
    return 0


def cmd_analyze(args) -> int:
    """``stripsynth analyze``: trim, derivatives, modes and gains (table or ``--json``).

    Parameters
    ----------
    args : argparse.Namespace
        The ``analyze`` command's arguments (:func:`build_parser`).

    Returns
    -------
    int
        Exit code: 0 success, 2 bad input (one line on stderr).
    """
    from app.pipeline import run_pipeline
    from app.summary import summary_text

    asm = _load(args.file)
    pipe = run_pipeline(asm, model=args.model, inviscid=args.inviscid, progress=_stages())
    doc = pipe.to_json() if args.json else None
    comparison = None
    if args.compare == "avl" and pipe.aero is not None:
        from app.compare import compare_assembly

        _progress("running AVL (OptVL) at the same trim, like for like (inviscid 2D data) ...")
        comparison = compare_assembly(asm, model=pipe.aero.model)[0]
        if doc is not None:
            doc["avl"] = comparison.avl_json
            doc["comparison"] = comparison.to_json()
    if args.json:  # errors are in the document ("errors"), not on stderr as well
        from app.pipeline import json_numbers

        json.dump(json_numbers(doc), sys.stdout, indent=2, default=float)
        print()
    else:  # the tables to stdout, each error once, to stderr
        print(summary_text(pipe, errors=False))
        if comparison is not None:
            print()
            print(comparison.to_markdown())
        for e in pipe.errors:
            print(f"error: {e}", file=sys.stderr)
    if pipe.aero is None:  # geometry or trim failed: nothing useful was produced
        return EXIT_BAD_INPUT
    return 0


def cmd_serve(args) -> int:
    """``stripsynth serve``: the browser configurator, until interrupted.

    Parameters
    ----------
    args : argparse.Namespace
        The ``serve`` command's arguments (:func:`build_parser`).

    Returns
    -------
    int
        Exit code: 0.
    """
    from app.server import serve

    serve(args.file, host=args.host, port=args.port, token=args.token, workspace=args.workspace)
    return 0


def cmd_report(args) -> int:
    """``stripsynth report``: report.md / report.html with figures and parameter files.

    Parameters
    ----------
    args : argparse.Namespace
        The ``report`` command's arguments (:func:`build_parser`).

    Returns
    -------
    int
        Exit code: 0 success, 2 bad input or parameters refused by the gate.
    """
    from app.report import write_report

    refused: list[str] = []
    written = write_report(
        args.file, args.out, progress=_progress, force=args.force, refused=refused
    )
    for p in written.values():
        print(f"wrote {p}")
    if refused:
        _print_refusal(refused)
        return EXIT_BAD_INPUT
    return 0


def _print_refusal(reasons) -> None:
    """The safety gate's refusal on stderr: one line per reason, then what was not written."""
    for r in reasons:
        print(f"error: refused: {r}", file=sys.stderr)
    print(
        "error: no autopilot parameters written (--force writes them marked UNSAFE)",
        file=sys.stderr,
    )


def cmd_screenshot(args) -> int:
    """``stripsynth screenshot``: the configurator scene rendered to a PNG in headless Chromium.

    Parameters
    ----------
    args : argparse.Namespace
        The ``screenshot`` command's arguments (:func:`build_parser`).

    Returns
    -------
    int
        Exit code: 0 success, 2 bad input (one line on stderr).
    """
    from app.screenshot import screenshot

    try:
        w, h = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        print(f"error: --size '{args.size}' is not WIDTHxHEIGHT, e.g. 1280x800", file=sys.stderr)
        return EXIT_BAD_INPUT
    out = screenshot(args.file, args.out, view=args.view, size=(w, h), panel=args.panel)
    print(f"wrote {out}")
    return 0


def cmd_sweep(args) -> int:
    """``stripsynth sweep``: every configuration of a kit (``--dry-run``: the counts only).

    Parameters
    ----------
    args : argparse.Namespace
        The ``sweep`` command's arguments (:func:`build_parser`).

    Returns
    -------
    int
        Exit code: 0 success, 2 bad input, 1 a dead worker (rows kept for the resume).
    """
    from app.sweep import dry_run_text, run_sweep
    from geometry.kit import load_kit

    for flag in ("workers", "limit"):
        v = getattr(args, flag)
        if v is not None and v < 1:
            print(f"error: --{flag} must be at least 1, got {v}", file=sys.stderr)
            return EXIT_BAD_INPUT
    kit = load_kit(args.kit)
    if args.dry_run:
        print(dry_run_text(kit, args.limit))
        return 0
    if not args.out:
        print("error: sweep: give the output directory, -o DIR", file=sys.stderr)
        return EXIT_BAD_INPUT
    from app.sweep import WorkerLost

    try:
        s = run_sweep(kit, args.out, workers=args.workers, dask=args.dask, limit=args.limit)
    except WorkerLost as e:  # not bad input: exit 1, one line
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(
        f"{s.total} configurations: {s.computed} computed, {s.skipped} done already; "
        f"{s.ok} ok, {s.safe} safe; {s.rate:.2f} configs/s on the {s.engine}"
    )
    print(f"wrote {s.out / 'results.csv'}, {s.out / 'results.parquet'}, {s.out / 'report.html'}")
    return 0


# --- parser ------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The ``stripsynth`` argument parser: one sub-command per ``cmd_*`` (``func`` default).

    Returns
    -------
    argparse.ArgumentParser
    """
    p = argparse.ArgumentParser(
        prog="stripsynth",
        description="Modular fixed-wing configurator: strip-theory aerodynamics to PX4/ArduPilot "
        "rate-loop gains. Without a command, opens the configurator with the default aircraft.",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    _add_serve(sub)
    _add_validate(sub)
    _add_modules(sub)
    _add_analyze(sub)
    _add_export(sub)
    _add_fly(sub)
    _add_report(sub)
    _add_screenshot(sub)
    _add_sweep(sub)
    return p


def _add_serve(sub) -> None:
    """The ``serve`` command's arguments."""
    s = sub.add_parser("serve", help="open the browser configurator (default command)")
    s.add_argument("file", nargs="?", help="assembly file (default: the 3-segment twin-tail)")
    s.add_argument("--port", type=int, default=8080, help="port (default 8080; next free if busy)")
    s.add_argument(
        "--host",
        default="127.0.0.1",
        help="interface to bind (default 127.0.0.1); any other address needs the "
        "access token (generated and printed in the URL unless --token)",
    )
    s.add_argument(
        "--token",
        default=None,
        help="access token clients must present (turns the gate on, also on 127.0.0.1)",
    )
    s.add_argument(
        "--workspace",
        default=None,
        metavar="DIR",
        help="the only directory the browser may save into (default: the opened "
        "file's directory; for a new design or a bundled example: the user data "
        "directory's stripsynth folder)",
    )
    s.set_defaults(func=cmd_serve)


def _add_validate(sub) -> None:
    """The ``validate`` command's arguments."""
    s = sub.add_parser("validate", help="check assembly files")
    s.add_argument("files", nargs="+", metavar="FILE")
    s.set_defaults(func=cmd_validate)


def _add_modules(sub) -> None:
    """The ``modules`` command's arguments."""
    s = sub.add_parser("modules", help="list the module catalog with defaults and units")
    s.set_defaults(func=cmd_modules)


def _add_analyze(sub) -> None:
    """The ``analyze`` command's arguments."""
    s = sub.add_parser("analyze", help="trim, derivatives, modes and gains of an assembly")
    s.add_argument("file")
    s.add_argument("--json", action="store_true", help="print the JSON document")
    s.add_argument("--model", choices=MODELS, default=None, help="3D model (default coupled)")
    s.add_argument(
        "--inviscid",
        action="store_true",
        help="2D data from thin-airfoil theory, no profile drag (like AVL)",
    )
    s.add_argument("--compare", choices=("avl",), help="also run AVL (needs stripsynth[avl])")
    s.set_defaults(func=cmd_analyze)


def _add_export(sub) -> None:
    """The ``export`` command's arguments."""
    s = sub.add_parser("export", help="write meshes, autopilot parameters or an AVL model")
    s.add_argument("file")
    s.add_argument("--stl", metavar="OUT.stl")
    s.add_argument("--glb", metavar="OUT.glb")
    s.add_argument("--px4", metavar="OUT.params", help="PX4 / QGroundControl parameter file")
    s.add_argument("--ardupilot", metavar="OUT.parm", help="ArduPilot parameter file")
    s.add_argument("--avl", metavar="OUT.avl", help="AVL geometry (+ .mass, airfoil files)")
    s.add_argument("--avl-nchord", type=int, default=8, help="AVL chordwise panels (default 8)")
    s.add_argument("--jsbsim", metavar="DIR", help="JSBSim root: DIR/aircraft/<stem>/<stem>.xml")
    s.add_argument(
        "--servo-rate",
        type=float,
        default=450.0,
        metavar="DEG_S",
        help="JSBSim servo rate limit (default 450 deg/s)",
    )
    s.add_argument("--model", choices=MODELS, default=None)
    s.add_argument("--force", action="store_true", help=FORCE_HELP)
    s.set_defaults(func=cmd_export)


def _add_fly(sub) -> None:
    """The ``fly`` command's arguments."""
    s = sub.add_parser("fly", help="fly the gains in JSBSim (PX4 rate loops, 250 Hz)")
    s.add_argument("file")
    s.add_argument(
        "--maneuver",
        default="all",
        choices=("roll_step", "pitch_step", "yaw_turn", "doublets", "all"),
    )
    s.add_argument("--turbulence", default="none", choices=("none", "light", "moderate", "severe"))
    s.add_argument(
        "--seconds",
        type=float,
        default=None,
        metavar="S",
        help="run length (default: the linear window; turbulence 20 s)",
    )
    s.add_argument(
        "--amplitude",
        type=float,
        default=1.0,
        help="fraction of the synthesis' reference steps (default 1)",
    )
    s.add_argument(
        "--gyro-noise",
        type=float,
        default=0.0,
        metavar="RAD_S",
        help="gyro white noise, standard deviation [rad/s] (default 0)",
    )
    s.add_argument(
        "--gyro-cutoff",
        type=float,
        default=0.0,
        metavar="HZ",
        help="gyro low pass as PX4's IMU_GYRO_CUTOFF (default 0: none)",
    )
    s.add_argument("-o", "--out", metavar="DIR", help="write CSV, figures, flight.json, model")
    s.add_argument("--json", action="store_true", help="print the JSON document")
    s.add_argument("--model", choices=MODELS, default=None)
    s.set_defaults(func=cmd_fly)


def _add_report(sub) -> None:
    """The ``report`` command's arguments."""
    s = sub.add_parser("report", help="write report.md / report.html with figures and params")
    s.add_argument("file")
    s.add_argument("-o", "--out", required=True, metavar="DIR")
    s.add_argument("--force", action="store_true", help=FORCE_HELP)
    s.set_defaults(func=cmd_report)


def _add_screenshot(sub) -> None:
    """The ``screenshot`` command's arguments."""
    s = sub.add_parser("screenshot", help="render the configurator scene to a PNG (headless)")
    s.add_argument("file")
    s.add_argument("-o", "--out", required=True, metavar="OUT.png")
    s.add_argument("--view", choices=("iso", "top", "front", "side"), default="iso")
    s.add_argument("--size", default="1280x800", help="WIDTHxHEIGHT pixels (default 1280x800)")
    s.add_argument("--panel", action="store_true", help="include the GUI panel (default: scene)")
    s.set_defaults(func=cmd_screenshot)


def _add_sweep(sub) -> None:
    """The ``sweep`` command's arguments."""
    s = sub.add_parser("sweep", help="gains for every configuration of a kit (docs/sweep.md)")
    s.add_argument("kit", metavar="KIT.toml")
    s.add_argument(
        "-o",
        "--out",
        metavar="DIR",
        help="output directory (required unless --dry-run); rerunning resumes",
    )
    s.add_argument("--workers", type=int, help="processes (default: every core)")
    s.add_argument(
        "--dask",
        metavar="ADDRESS|local",
        help="run on a Dask cluster: 'local' (a LocalCluster) or tcp://host:8786",
    )
    s.add_argument("--limit", type=int, metavar="N", help="only the first N configurations")
    s.add_argument("--dry-run", action="store_true", help="print the count per base and stop")
    s.set_defaults(func=cmd_sweep)


#: The 3D models a command can be told to use (``--model``).
MODELS = ("coupled", "classic")
FORCE_HELP = "write parameters the safety gate refuses, marked '# UNSAFE: <reason>'"


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``stripsynth`` command; bare ``stripsynth`` serves the default aircraft.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit code: 0 success, 2 bad input (file, module, field named in one line), 1 an
        unexpected failure, 130 interrupted.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        args = parser.parse_args(["serve", *([] if argv is None else argv)])
    if getattr(args, "file", "") is None:
        args.file = _default_path()
    try:
        return args.func(args)
    except StripsynthError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (FileNotFoundError, IsADirectoryError, PermissionError) as e:
        print(f"error: {e.filename}: {e.strerror}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
