"""``stripsynth report FILE -o DIR``: a readable report of one assembly, for people and build logs.

Writes into ``DIR``: ``report.md`` (images as files beside it), ``report.html`` (self-contained:
images embedded as base64, no network), the figures as PNG, and the PX4 ``.params`` /
ArduPilot ``.parm`` files.  Every file is written atomically (temp file + rename), so an
interrupted run never leaves a half-written file.  Bad input raises
:class:`~geometry.errors.StripsynthError` with its one-line message (the CLI exits 2).
"""

from __future__ import annotations

import base64
import hashlib
import html
import os
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from geometry.errors import StripsynthError
from geometry.fileio import atomic_write

if TYPE_CHECKING:
    from app.pipeline import PipelineResult
    from geometry.aircraft import Aircraft
    from geometry.assembly import Assembly

Progress = Callable[[str], Any]


# --------------------------------------------------------------------------- atomic files


def write_atomic(path: str | os.PathLike, data: bytes | str) -> Path:
    """:func:`geometry.fileio.atomic_write` into a directory created if needed.

    Parameters
    ----------
    path : str or os.PathLike
    data : bytes or str

    Returns
    -------
    Path
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write(path, data)


def _save_fig(fig, path: Path, dpi: int = 110) -> Path:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return write_atomic(path, buf.getvalue())


# --------------------------------------------------------------------------- markdown -> html


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1100px;
margin:2em auto;padding:0 1em;color:#1d2733;line-height:1.45}
h1{border-bottom:2px solid #cfd8e3;padding-bottom:.2em}
h2{margin-top:1.8em;border-bottom:1px solid #e3e8ee}
table{border-collapse:collapse;margin:.6em 0;font-size:.92em}
th,td{border:1px solid #cfd8e3;padding:.25em .6em}th{background:#f1f4f8}
td.n{text-align:right;font-variant-numeric:tabular-nums}
img{max-width:100%;border:1px solid #e3e8ee}pre{background:#f6f8fa;padding:.8em;overflow-x:auto;
font-size:.85em}code{background:#f6f8fa;padding:0 .2em}.warn{color:#9a5b00}.err{color:#b00020}
"""


def _inline(text: str) -> str:
    """Escape and render the inline markdown this report uses: `code`, **bold**, [a](b)."""
    out = html.escape(text, quote=False)
    out = re.sub(r"`([^`]+)`", r"<code>\1</code>", out)
    out = re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", out)
    return re.sub(r"\[([^\]]+)\]\(([^)\s]+)\)", r'<a href="\2">\1</a>', out)


_NUMERIC = re.compile(
    r"[+\-−]?[\d.]+(?:[eE][+\-]?\d+)?(?:\s*(?:/|±|,)\s*[+\-−]?[\d.]+[j]?)*[j]?\s*%?"
)


def _td(cell: str) -> str:
    """A table cell; numbers (also "a / b / c" groups) right-aligned."""
    cls = ' class="n"' if _NUMERIC.fullmatch(cell.strip()) else ""
    return f"<td{cls}>{_inline(cell)}</td>"


def _li_class(item: str) -> str:
    """Problems list items are coloured by severity."""
    if item.startswith("error"):
        return ' class="err"'
    return ' class="warn"' if item.startswith("warning") else ""


def markdown_to_html(md: str, title: str, images: dict[str, bytes]) -> str:
    """A self-contained HTML page of the report's markdown subset (headings, tables, lists, code).

    Parameters
    ----------
    md : str
        The markdown text.
    title : str
        The page title.
    images : dict of str to bytes
        PNG file name -> contents: images the markdown names are inlined as data URLs.

    Returns
    -------
    str
    """
    lines = md.splitlines()
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("```"):
            j = i + 1
            while j < len(lines) and not lines[j].startswith("```"):
                j += 1
            out.append("<pre><code>" + html.escape("\n".join(lines[i + 1 : j])) + "</code></pre>")
            i = j + 1
            continue
        m = re.match(r"^(#{1,6}) (.*)$", line)
        if m:
            n = len(m.group(1))
            out.append(f"<h{n}>{_inline(m.group(2))}</h{n}>")
            i += 1
            continue
        m = re.match(r"^!\[([^\]]*)\]\(([^)]+)\)$", line)
        if m:
            alt, src = m.group(1), m.group(2)
            if src in images:
                src = "data:image/png;base64," + base64.b64encode(images[src]).decode("ascii")
            out.append(f'<p><img alt="{html.escape(alt)}" src="{html.escape(src)}"></p>')
            i += 1
            continue
        if line.startswith("|"):
            rows = []
            while i < len(lines) and lines[i].startswith("|"):
                cells = [c.strip() for c in lines[i].strip().strip("|").split("|")]
                if not all(re.fullmatch(r":?-{3,}:?", c) for c in cells):
                    rows.append(cells)
                i += 1
            head, body = rows[0], rows[1:]
            t = [
                "<table><thead><tr>"
                + "".join(f"<th>{_inline(c)}</th>" for c in head)
                + "</tr></thead><tbody>"
            ]
            t += ["<tr>" + "".join(_td(c) for c in r) + "</tr>" for r in body]
            out.append("".join(t) + "</tbody></table>")
            continue
        if line.startswith("- "):
            items = []
            while i < len(lines) and lines[i].startswith("- "):
                items.append(lines[i][2:])
                i += 1
            out.append(
                "<ul>" + "".join(f"<li{_li_class(s)}>{_inline(s)}</li>" for s in items) + "</ul>"
            )
            continue
        if not line.strip():
            i += 1
            continue
        para = []
        while i < len(lines) and lines[i].strip() and not re.match(r"^(#|\||```|- |!\[)", lines[i]):
            para.append(lines[i])
            i += 1
        out.append("<p>" + _inline(" ".join(para)) + "</p>")
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>\n"
        + "\n".join(out)
        + "\n</body></html>\n"
    )


# --------------------------------------------------------------------------- sections


def _fmt_value(v: Any, unit: str) -> str:
    if isinstance(v, float):
        s = f"{v:g}"
    elif isinstance(v, dict):
        return (
            "{" + ", ".join(f"{k}={_fmt_value(x, '')}" for k, x in v.items() if x is not None) + "}"
        )
    else:
        s = str(v)
    return f"{s} {unit}".strip()


def _param_text(type_name: str, params: dict[str, Any]) -> str:
    """``span 0.5 m, chord 0.25 m, ...`` with the catalog's units; nested tables inline."""
    try:
        from geometry.catalog import module_type

        fields = module_type(type_name).fields
    except Exception:  # unknown type: the assembly validation already said so
        fields = {}
    parts = []
    for k, v in params.items():
        if v is None:
            continue
        spec = fields.get(k)
        if isinstance(v, dict) and spec is not None:
            sub = ", ".join(
                f"{sk} {_fmt_value(sv, spec.fields[sk].unit if sk in spec.fields else '')}"
                for sk, sv in v.items()
                if sv is not None and not isinstance(sv, dict)
            )
            parts.append(f"{k}: ({sub})")
        else:
            parts.append(f"{k} {_fmt_value(v, spec.unit if spec else '')}")
    return ", ".join(parts)


def modules_table(assembly: Assembly, aircraft: Aircraft | None) -> str:
    """Markdown table of the modules: id, type, where attached, every resolved field.

    Parameters
    ----------
    assembly : Assembly
    aircraft : Aircraft or None
        Its resolved parameters fill the fields column (None: no fields).

    Returns
    -------
    str
    """
    rows = ["| module | type | attached to | fields |", "|---|---|---|---|"]
    unattached = set(aircraft.unattached) if aircraft is not None else set()
    for m in assembly.modules:
        params = {}
        if aircraft is not None:
            params = aircraft.module_params.get(m.id) or aircraft.detached_params.get(m.id) or {}
        where = m.attach or ("root" if m is assembly.modules[0] else "—")
        if m.id in unattached:
            where += " (**unattached: not analysed**)"
        text = _param_text(m.type, params).replace("|", "/")
        rows.append(f"| `{m.id}` | {m.type} | {where} | {text} |")
    return "\n".join(rows)


def _inertia_table(aero) -> str:
    i = aero.mass.inertia
    rows = ["| kg m² | x | y | z |", "|---|---|---|---|"]
    for name, r in zip("xyz", i, strict=True):
        rows.append(f"| {name} | " + " | ".join(f"{v:+.5f}" for v in r) + " |")
    return "\n".join(rows)


def _timings_text(pipe: PipelineResult, extra: dict[str, float]) -> str:
    t = {**pipe.timings, **extra}
    return ", ".join(f"{k} {v:.2f} s" for k, v in t.items())


# --------------------------------------------------------------------------- the report


def _load(path: str | os.PathLike) -> Assembly:
    from geometry.assembly import load_assembly

    return load_assembly(path)


def _synth_figures(synth, modes=()) -> dict[str, Any]:
    """The synthesis figures by report key, from :mod:`synth.figures` (``modes``: the
    open-loop airframe modes, to name the closed-loop poles)."""
    from synth import figures

    return {
        "steps": figures.step_figure(synth),
        "tradeoff": figures.trade_figure(synth),
        "poles": figures.pole_figure(synth, modes),
    }


def _write_params(
    pipe: PipelineResult, content: bytes, stem: Path, written: dict[str, Path]
) -> dict[str, tuple[str, str]]:
    """Write ``<stem>.params`` (PX4) and ``<stem>.parm`` (ArduPilot), marked ``# UNSAFE`` with
    the gate's reasons unless it passed; record them in ``written`` (keys ``px4``,
    ``ardupilot``).  Returns key -> (file name, text) for the report's listing."""
    from synth.export import Provenance, ardupilot_parm_text, px4_params_text

    prov = Provenance.from_aero(pipe.aero, pipe.assembly.name, content)
    verdict = pipe.safety
    unsafe = () if verdict.safe else verdict.reasons
    texts = {}
    for key, suffix, text in (
        ("px4", ".params", px4_params_text(pipe.synth, prov, unsafe)),
        ("ardupilot", ".parm", ardupilot_parm_text(pipe.synth, prov, unsafe)),
    ):
        written[key] = write_atomic(stem.with_name(stem.name + suffix), text)
        texts[key] = (written[key].name, text)
    return texts


def write_report(
    assembly_path: str | os.PathLike,
    out_dir: str | os.PathLike,
    progress: Progress = print,
    force: bool = False,
    flight: bool = True,
    refused: list[str] | None = None,
) -> dict[str, Path]:
    """Analyse an assembly file and write the report.

    Parameters
    ----------
    assembly_path : str or os.PathLike
        The assembly file.
    out_dir : str or os.PathLike
        The output directory (created if needed).
    progress : callable
        Gets one line per stage.
    force : bool
        Write the parameter files even when the safety gate refuses them, marked
        ``# UNSAFE`` (:mod:`synth.safety`).
    flight : bool
        Include the JSBSim section (:mod:`app.fly`).
    refused : list of str, optional
        Receives the gate's reasons when it kept the parameter files back.

    Returns
    -------
    dict of str to Path
        The written files by role: ``md``, ``html``, ``views``, ``lift``, and when gains could
        be designed ``steps``, ``tradeoff``, ``poles``, ``flight``, plus ``px4``, ``ardupilot``
        when the gate passes (or with ``force``).

    Raises
    ------
    StripsynthError
        The file is invalid or the aircraft cannot be analysed (no trim).
    """
    import matplotlib

    matplotlib.use("Agg", force=False)  # headless; a no-op if a backend is already chosen

    from app import views
    from app.pipeline import run_pipeline

    out = Path(out_dir)
    src = Path(assembly_path)
    t_start = time.perf_counter()
    progress(f"report: reading {src}")
    content = src.read_bytes()
    assembly = _load(src)

    progress("report: analysis (geometry, aerodynamics, gains)")
    pipe = run_pipeline(assembly)
    if pipe.aero is None:
        raise StripsynthError(
            "; ".join(pipe.errors) or f"{src}: the aircraft could not be analysed"
        )
    aero, synth = pipe.aero, pipe.synth
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    images: dict[str, bytes] = {}
    extra_t: dict[str, float] = {}

    def figure(key: str, fig, stem: str) -> str:
        p = _save_fig(fig, out / f"{stem}.png")
        fig.clear()
        written[key] = p
        images[p.name] = p.read_bytes()
        return p.name

    t0 = time.perf_counter()
    progress("report: top / side / front views with strips")
    views_png = figure("views", views.views_figure_for(aero), "views")
    progress("report: spanwise lift distribution at trim")
    lift_png = figure("lift", views.lift_distribution_figure(aero), "lift_distribution")
    extra_t["views"] = time.perf_counter() - t0

    synth_pngs: dict[str, str] = {}
    params_texts: dict[str, tuple[str, str]] = {}
    verdict = pipe.safety  # the parameter files only when the gate passes (or forced)
    if not (verdict.safe or force) and refused is not None:
        refused.extend(verdict.reasons)
    if synth is not None and synth.axes:
        t0 = time.perf_counter()
        progress("report: step responses, deflection vs wn, pole map")
        for key, fig in _synth_figures(synth, aero.modes).items():
            synth_pngs[key] = figure(key, fig, key)
        extra_t["synth figures"] = time.perf_counter() - t0

        progress("report: PX4 .params and ArduPilot .parm")
        if verdict.safe or force:
            params_texts = _write_params(pipe, content, out / src.stem, written)

    flight_md = ""
    if flight and synth is not None and synth.axes:
        t0 = time.perf_counter()
        progress("report: JSBSim flight (PX4 rate loops, reference steps, moderate turbulence)")
        flight_md = _flight_section(pipe, figure)
        extra_t["flight"] = time.perf_counter() - t0

    progress("report: report.md, report.html")
    md = _markdown(pipe, src, content, views_png, lift_png, synth_pngs, params_texts)
    md = md.replace("@@FLIGHT@@\n", flight_md)
    md = md.replace("@@TIMINGS@@", _timings_text(pipe, {**extra_t}))
    written["md"] = write_atomic(out / "report.md", md)
    written["html"] = write_atomic(
        out / "report.html", markdown_to_html(md, f"stripsynth report: {assembly.name}", images)
    )
    progress(f"report: done in {time.perf_counter() - t_start:.1f} s ({out})")
    return written


def _markdown(
    pipe: PipelineResult,
    src: Path,
    content: bytes,
    views_png: str,
    lift_png: str,
    synth_pngs: dict[str, str],
    params_texts: dict[str, tuple[str, str]],
) -> str:
    from app.summary import aircraft_text, derivatives_text, modes_text

    try:
        from importlib.metadata import version

        ver = version("stripsynth")
    except Exception:
        ver = "?"
    aero, synth, asm = pipe.aero, pipe.synth, pipe.assembly
    sha = hashlib.sha256(content).hexdigest()
    md = [
        f"# {asm.name}",
        "",
        f"stripsynth {ver} report of `{src.name}` (sha256 `{sha[:16]}`): {aero.model} strip model"
        f"{' (inviscid)' if aero.inviscid else ''}, {aero.strips.n} strips, design point "
        f"V = {aero.airspeed:.2f} m/s, ρ = {aero.density:.4f} kg/m³. "
        "Units and signs: body axes x forward, y right, z down; derivatives in stability axes "
        "per radian (AVL convention).",
        "",
    ]
    if pipe.errors or pipe.warnings:
        md += ["## Problems", ""]
        md += [f"- error: {e}" for e in pipe.errors]
        md += [f"- warning: {w}" for w in pipe.warnings]
        md += [""]
    md += [
        "## Modules",
        "",
        modules_table(asm, pipe.aircraft),
        "",
        "## Mass, references and trim",
        "",
        aircraft_text(aero, markdown=True),
        "",
        "Inertia tensor about the CG, body axes (off-diagonal entries are −Ixy, −Ixz, −Iyz):",
        "",
        _inertia_table(aero),
        "",
        "## Views",
        "",
        "Strips drawn as their quarter-chord segments, coloured by the local section lift "
        "coefficient at trim; control surfaces in orange; CG (circle) and neutral point "
        "(triangle).",
        "",
        f"![top, front and side views]({views_png})",
        "",
        "## Spanwise lift distribution at trim",
        "",
        f"![spanwise lift distribution]({lift_png})",
        "",
        "## Stability derivatives",
        "",
        derivatives_text(aero, markdown=True),
        "",
        "## Modes",
        "",
        modes_text(aero, markdown=True),
        "",
    ]
    if synth is not None:
        md += _gains_section(synth, synth_pngs)
    md += _gate_section(pipe.safety, params_texts)
    md += ["@@FLIGHT@@", "## Run", "", "Stage times: @@TIMINGS@@.", ""]
    return "\n".join(md)


def _gains_section(synth, synth_pngs: dict[str, str]) -> list[str]:
    """Markdown lines of the "Rate-loop gains" section and its figures."""
    from app.summary import gains_text

    md = [
        "## Rate-loop gains",
        "",
        f"PX4 units, valid at the trim airspeed {synth.airspeed:.1f} m/s; actuator time "
        f"constant {synth.actuator_tau * 1000:.0f} ms, sample time "
        f"{synth.sample_time * 1000:.1f} ms.",
        "",
        gains_text(synth, markdown=True),
        "",
    ]
    captions = {
        "steps": "Step responses (rate command, response, the worst corners faint; deflection "
        "with its limit; the 10 % moment disturbance)",
        "tradeoff": "Peak deflection against the loop's crossover (integral gain scaled)",
        "poles": "Closed-loop poles",
    }
    for key, name in synth_pngs.items():
        md += [f"### {captions[key]}", "", f"![{captions[key]}]({name})", ""]
    return md


def _gate_section(verdict, params_texts: dict[str, tuple[str, str]]) -> list[str]:
    """Markdown lines of the safety gate's refusal and warnings, and the parameter files."""
    md: list[str] = []
    if not verdict.safe:
        md += ["## Export refused by the safety gate", ""]
        md += [f"- {r}" for r in verdict.reasons]
        md += [
            "",
            "No autopilot parameters are written unless forced (`--force`; the files "
            "then start with one `# UNSAFE: <reason>` line per reason).",
            "",
        ]
    if verdict.warnings:
        md += ["## Safety warnings", ""] + [f"- {w}" for w in verdict.warnings] + [""]
    if params_texts:
        md += ["## Autopilot parameter files", ""]
        for key, (name, text) in params_texts.items():
            label = "PX4 / QGroundControl" if key == "px4" else "ArduPilot"
            md += [f"{label}: [{name}]({name})", "", "```", text.rstrip("\n"), "```", ""]
    return md


def _flight_section(pipe: PipelineResult, figure) -> str:
    """Markdown of the "Flight (JSBSim)" section (its figure saved through ``figure``)."""
    from app.fly import flight_figure, fly, markdown_table

    try:
        rep = fly(pipe, ("roll_step", "pitch_step", "yaw_turn"), "moderate")
    except StripsynthError as e:  # a model JSBSim rejects: the report says so, the rest stands
        return f"## Flight (JSBSim)\n\nnot flown: {e}\n\n"
    png = figure("flight", flight_figure(rep, pipe.synth), "flight")
    t, tr = rep.turbulence, rep.trim
    intro = (
        "The exported model (`stripsynth export --jsbsim`) flown in JSBSim at 250 Hz with PX4's "
        "rate controller on the parameters above (acro steps of the reference sizes; the "
        "coordinated turn entry; `stripsynth fly`, docs/jsbsim.md).  JSBSim's own trim: alpha "
        f"{tr.alpha_deg:.2f} deg (ours {tr.ours_alpha_deg:.2f}), elevator "
        f"{tr.elevator_deg:.2f} deg (ours {tr.ours_elevator_deg:.2f}), throttle "
        f"{tr.throttle:.2f}."
    )
    gusts = (
        f"Moderate MIL-F-8785C turbulence, {t['seconds']:.0f} s wings level: max bank "
        f"{t['max_bank_deg']:.1f} deg, max pitch {t['max_pitch_deg']:.1f} deg from trim, rms "
        f"body rate {t['rms_rate_deg_s']:.0f} deg/s, a surface at its limit for "
        f"{t['saturated_s']:.2f} s."
    )
    parts = ["## Flight (JSBSim)", intro, markdown_table(rep), gusts, f"![JSBSim flight]({png})"]
    return "\n\n".join(parts) + "\n\n"
