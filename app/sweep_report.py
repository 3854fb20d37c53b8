"""``DIR/report.html`` of a sweep: gains and margins against each axis, the unsafe
configurations and why, and the table.  Self-contained (images embedded), written atomically.

The figures are the report's cost (~0.5 s each): :func:`axis_png` renders one from the few
columns it reads (:func:`figure_rows`), so a sweep has its workers render them in parallel while
it writes the table files (``app.sweep``)."""

from __future__ import annotations

import io
import os
from collections.abc import Sequence
from typing import Any

from app.report import markdown_to_html
from geometry.fileio import atomic_write
from geometry.kit import Kit

#: Rows of the table shown in the page (the CSV / Parquet files hold all of them).
MAX_TABLE_ROWS = 500
#: Columns of the page's table (the files hold every column).
PAGE_COLUMNS = (
    "ok",
    "safe",
    "static_margin",
    "trim_alpha_deg",
    "FW_RR_P",
    "FW_RR_I",
    "FW_RR_FF",
    "FW_PR_P",
    "FW_PR_I",
    "FW_PR_FF",
    "FW_YR_P",
    "FW_YR_I",
    "FW_YR_FF",
    "roll_pm_deg",
    "pitch_pm_deg",
    "yaw_pm_deg",
)
GAINS = (
    ("FW_RR_P", "roll P"),
    ("FW_PR_P", "pitch P"),
    ("FW_YR_P", "yaw P"),
    ("FW_RR_FF", "roll FF"),
    ("FW_PR_FF", "pitch FF"),
    ("FW_YR_FF", "yaw FF"),
)
AXES = ("roll", "pitch", "yaw")


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    fig.clear()
    return buf.getvalue()


def figure_rows(table: list[dict[str, Any]], column: str) -> list[dict[str, Any]]:
    """The rows of the table with only the columns :func:`axis_figure` reads for one axis.

    Parameters
    ----------
    table : list of dict
        The sweep's rows.
    column : str
        The axis column.

    Returns
    -------
    list of dict
    """
    keys = [column, "base", "ok", "safe", *(c for c, _ in GAINS)]
    keys += [f"{a}_{k}" for a in AXES for k in ("pm_deg", "worst_pm_deg")]
    return [{k: r.get(k) for k in keys} for r in table]


def axis_png(bases: Sequence[str], table: list[dict[str, Any]], column: str) -> bytes:
    """:func:`axis_figure` as PNG bytes (what the report embeds).

    Parameters
    ----------
    bases : sequence of str
        The kit's base stems, in file order (one colour each).
    table : list of dict
        The sweep's rows, or their :func:`figure_rows`.
    column : str
        The axis column on the x axis.

    Returns
    -------
    bytes
    """
    return _png(_axis_figure(tuple(bases), table, column))


def axis_figure(kit: Kit, table: list[dict[str, Any]], column: str):
    """Gains and phase margins of every configuration against one axis of the kit.

    Gains on top, phase margins below (nominal filled, worst corner hollow), one colour per
    base; unsafe configurations marked x.

    Parameters
    ----------
    kit : Kit
    table : list of dict
        The sweep's rows (:func:`app.sweep.read_csv` types).
    column : str
        The axis column on the x axis.

    Returns
    -------
    matplotlib.figure.Figure
    """
    return _axis_figure(tuple(kit.bases), table, column)


def _axis_figure(bases: tuple[str, ...], table: list[dict[str, Any]], column: str):
    from matplotlib.figure import Figure

    # fixed margins, not a layout engine: that draws the figure twice (layout, then the PNG)
    fig = Figure(figsize=(10, 6.5))
    fig.subplots_adjust(left=0.065, right=0.975, bottom=0.075, top=0.955, wspace=0.17, hspace=0.32)
    ax_p, ax_ff, ax_pm, ax_wpm = fig.subplots(2, 2).ravel()
    rows = [r for r in table if r.get(column) is not None]
    values = sorted({r[column] for r in rows}, key=lambda v: (isinstance(v, str), v))
    numeric = all(isinstance(v, int | float) for v in values)
    # bases side by side around each value (a fraction of the closest spacing), not on top
    step = min((b - a for a, b in zip(values, values[1:], strict=False)), default=1.0)
    step = step if numeric else 1.0
    nb = len(bases)
    shift = {b: (i - (nb - 1) / 2) * 0.25 * step / max(nb - 1, 1) for i, b in enumerate(bases)}
    at = (lambda v: v) if numeric else (lambda v: values.index(v))
    colours = {b: f"C{i}" for i, b in enumerate(bases)}
    for ax, gains in ((ax_p, GAINS[:3]), (ax_ff, GAINS[3:])):
        for (col, label), marker in zip(gains, ("o", "s", "^"), strict=True):
            for base, c in colours.items():
                pts = [
                    (at(r[column]) + shift[base], r[col])
                    for r in rows
                    if r["base"] == base and r[col] is not None
                ]
                if pts:
                    ax.scatter(
                        *zip(*pts, strict=True),
                        color=c,
                        marker=marker,
                        s=22,
                        label=f"{label}, {base}",
                    )
        ax.set_ylabel("PX4 gain")
        ax.grid(alpha=0.3)
    ax_p.set_title("P gains")
    ax_ff.set_title("feed-forward gains")
    for ax, key, title in (
        (ax_pm, "pm_deg", "phase margin, nominal"),
        (ax_wpm, "worst_pm_deg", "phase margin, worst corner"),
    ):
        for axis, marker in zip(AXES, ("o", "s", "^"), strict=True):
            for base, c in colours.items():
                pts = [
                    (at(r[column]) + shift[base], r[f"{axis}_{key}"])
                    for r in rows
                    if r["base"] == base and r[f"{axis}_{key}"] is not None
                ]
                if pts:
                    ax.scatter(
                        *zip(*pts, strict=True),
                        color=c,
                        marker=marker,
                        s=22,
                        label=f"{axis}, {base}",
                    )
        bad = [at(r[column]) + shift[r["base"]] for r in rows if r["safe"] is False or not r["ok"]]
        if not any(r[f"{a}_{key}"] is not None for r in rows for a in AXES):
            ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center", color="0.5")
        if bad:
            ax.scatter(
                bad, [0.0] * len(bad), color="#b00020", marker="x", s=40, label="unsafe / failed"
            )
        ax.set_title(title)
        ax.set_ylabel("deg")
        ax.grid(alpha=0.3)
    for ax in (ax_p, ax_ff, ax_pm, ax_wpm):
        ax.set_xlabel(column)
        ax.set_xticks([at(v) for v in values], [f"{v:g}" if numeric else str(v) for v in values])
    ax_p.legend(fontsize=6, ncol=2)
    ax_pm.legend(fontsize=6, ncol=2)
    return fig


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v).replace("|", "/")


def write_sweep_report(
    path: str | os.PathLike,
    kit: Kit,
    table: list[dict[str, Any]],
    cols: list[str],
    images: dict[str, bytes] | None = None,
) -> None:
    """Write the sweep's ``report.html`` (see the module docstring).

    Parameters
    ----------
    path : str or os.PathLike
        The HTML file.
    kit : Kit
    table : list of dict
        The sweep's rows.
    cols : list of str
        The table's columns, in order.
    images : dict, optional
        Axis column -> its figure's PNG (:func:`axis_png`) rendered elsewhere; the axes not in
        it are rendered here.
    """
    images_in = images or {}
    n_ok = sum(bool(r["ok"]) for r in table)
    n_safe = sum(r["safe"] is True for r in table)
    n_unsafe = sum(r["safe"] is False for r in table)
    md = [f"# Sweep: {kit.name}", ""]
    md.append(
        f"{len(table)} configurations of {len(kit.bases)} bases ({', '.join(kit.bases)}): "
        f"{n_ok} analysed, {len(table) - n_ok} failed; {n_safe} pass the safety gate, "
        f"{n_unsafe} do not.  Full table: `results.csv`, `results.parquet`; each "
        "configuration's file: `configs/<config>.toml`; parameters of the safe ones: "
        "`params/`."
    )
    images: dict[str, bytes] = {}
    md += ["", "## Gains and margins against each axis", ""]
    for a in kit.axes:
        name = f"axis_{a.index}.png"
        png = images_in.get(a.column)
        images[name] = png if png is not None else axis_png(kit.bases, table, a.column)
        md += [f"### {a.column}", "", f"![{a.column}]({name})", ""]
    bad = [r for r in table if not r["ok"] or r["safe"] is False]
    md += ["## Unsafe or failed configurations", ""]
    if bad:
        md += [
            "| config | base | " + " | ".join(kit.columns) + " | why |",
            "|---|---|" + "---|" * len(kit.columns) + "---|",
        ]
        for r in bad[:MAX_TABLE_ROWS]:
            why = r["error"] if not r["ok"] else r["unsafe_reasons"]
            md.append(
                f"| {r['config']} | {r['base']} | "
                + " | ".join(_cell(r[c]) for c in kit.columns)
                + f" | {_cell(why)} |"
            )
    else:
        md.append("None.")
    shown = table[:MAX_TABLE_ROWS]
    md += [
        "",
        f"## Table ({len(shown)} of {len(table)} rows, {len(PAGE_COLUMNS)} of {len(cols)} columns)",
        "",
    ]
    head = ["config", "base", *kit.columns, *PAGE_COLUMNS]
    md += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    md += ["| " + " | ".join(_cell(r.get(c)) for c in head) + " |" for r in shown]
    atomic_write(path, markdown_to_html("\n".join(md) + "\n", f"Sweep: {kit.name}", images))
