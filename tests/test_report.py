"""The headless report: views, markdown/HTML rendering, atomic files, errors, the full report."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from app import report as rep
from app.report import markdown_to_html, write_atomic, write_report
from app.views import draw_view, views_figure
from geometry.errors import StripsynthError

ROOT = Path(__file__).resolve().parent.parent
AIRCRAFT = ROOT / "assets" / "aircraft"


@pytest.fixture(scope="module")
def twin():
    from geometry.assembly import load_assembly
    from geometry.layout import build_aircraft
    from geometry.strips import make_strips

    ac = build_aircraft(load_assembly(AIRCRAFT / "3seg_twin.toml"))
    return ac, make_strips(ac)


# --------------------------------------------------------------------------- views


def test_views_draw_every_panel_and_strip(twin):
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    ac, strips = twin
    fig = Figure()
    ax = fig.add_subplot()
    cl = np.linspace(0.1, 0.6, strips.n)
    lines = draw_view(ax, ac, "top", strips, cl)
    assert isinstance(lines, LineCollection) and len(lines.get_segments()) == strips.n
    np.testing.assert_allclose(lines.get_array(), cl)
    # top view: horizontal = y, vertical = x; the strips span the wing tip to tip
    segs = np.concatenate(lines.get_segments())
    wing = np.array([ac.panels[i].kind == "wing" for i in strips.panel])
    y = strips.r_qc[wing, 1]
    assert segs[:, 0].min() == pytest.approx(min(strips.r_a[:, 1].min(), strips.r_b[:, 1].min()))
    assert y.max() - y.min() == pytest.approx(ac.reference.b, rel=0.02)
    # one outline per panel, control surfaces on top, bodies drawn
    assert len(ax.patches) >= len(ac.panels) + len(ac.bodies)


@pytest.mark.parametrize("view", ["top", "side", "front"])
def test_view_projection_is_a_true_view(twin, view):
    """The data limits of each view match the aircraft's extent along the view's axes."""
    from matplotlib.figure import Figure

    ac, strips = twin
    fig = Figure()
    ax = fig.add_subplot()
    draw_view(ax, ac, view, strips)
    fig.canvas.draw()
    span = np.ptp(strips.r_qc[:, 1])
    x0, x1 = ax.get_xlim()
    if view in ("top", "front"):
        assert x1 - x0 >= span  # span is horizontal
    else:
        assert x1 - x0 < span  # side: the length is horizontal, shorter than the span here


def test_views_figure_saves(tmp_path, twin):
    ac, strips = twin
    fig = views_figure(ac, strips, np.zeros(strips.n), cg=np.zeros(3), neutral_point_x=-0.05)
    from app.views import save_figure

    out = tmp_path / "v.png"
    save_figure(fig, out)
    assert out.read_bytes()[:4] == b"\x89PNG"
    assert [p.name for p in tmp_path.iterdir()] == ["v.png"]


# --------------------------------------------------------------------------- rendering, files


def test_markdown_to_html_subset():
    md = "\n".join(
        [
            "# Title <x>",
            "",
            "Some `code` and **bold** and [link](a.params).",
            "",
            "| a | b |",
            "|---|---:|",
            "| 1 | 2 |",
            "",
            "- error: bad",
            "- warning: meh",
            "",
            "![fig](f.png)",
            "",
            "```",
            "P_GAIN 0.1 <tag>",
            "```",
        ]
    )
    out = markdown_to_html(md, "t", {"f.png": b"\x89PNGdata"})
    assert "<h1>Title &lt;x&gt;</h1>" in out
    assert "<code>code</code>" in out and "<strong>bold</strong>" in out
    assert '<a href="a.params">link</a>' in out
    assert (
        '<table><thead><tr><th>a</th><th>b</th></tr></thead><tbody><tr><td class="n">1</td>' in out
    )
    assert '<li class="err">error: bad</li>' in out and '<li class="warn">' in out
    assert 'src="data:image/png;base64,iVBOR' in out
    assert "<pre><code>P_GAIN 0.1 &lt;tag&gt;</code></pre>" in out
    assert "---" not in out


def test_write_atomic_leaves_no_partial_file(tmp_path, monkeypatch):
    p = write_atomic(tmp_path / "a.md", "one")
    assert p.read_text() == "one"

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(rep.os, "replace", boom)
    with pytest.raises(OSError):
        write_atomic(p, "two")
    assert p.read_text() == "one" and [q.name for q in tmp_path.iterdir()] == ["a.md"]


def test_bad_file_raises_one_line_error(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(
        'format = 1\nname = "x"\n[flight]\nairspeed = -3.0\n[[module]]\nid = "w"\n'
        'type = "wing_segment"\n'
    )
    lines = []
    with pytest.raises(StripsynthError) as e:
        write_report(bad, tmp_path / "out", progress=lines.append)
    assert "\n" not in str(e.value) and "bad.toml" in str(e.value)
    assert not (tmp_path / "out" / "report.md").exists()


def test_missing_file_raises(tmp_path):
    with pytest.raises(FileNotFoundError):
        write_report(tmp_path / "nope.toml", tmp_path / "out", progress=lambda s: None)


# --------------------------------------------------------------------------- the full report


@pytest.fixture(scope="module")
def vtail_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    lines: list[str] = []
    written = write_report(AIRCRAFT / "5seg_vtail.toml", out, progress=lines.append)
    return out, written, lines


def test_report_writes_every_part(vtail_report):
    out, written, lines = vtail_report
    assert set(written) == {
        "md",
        "html",
        "views",
        "lift",
        "steps",
        "tradeoff",
        "poles",
        "px4",
        "ardupilot",
        "flight",
    }
    for p in written.values():
        assert p.parent == out and p.stat().st_size > 100
        assert p.stat().st_mode & 0o777 == 0o644
    for key in ("views", "lift", "steps", "tradeoff", "poles", "flight"):
        assert written[key].read_bytes()[:4] == b"\x89PNG"
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temp files left
    # one progress line per stage, ending with the total
    assert len(lines) >= 7 and all(s.startswith("report: ") for s in lines)
    assert lines[-1].startswith("report: done in")


def test_report_markdown_content(vtail_report):
    out, written, _ = vtail_report
    md = written["md"].read_text()
    for heading in (
        "## Modules",
        "## Mass, references and trim",
        "## Views",
        "## Spanwise lift distribution at trim",
        "## Stability derivatives",
        "## Modes",
        "## Rate-loop gains",
        "## Autopilot parameter files",
        "## Flight (JSBSim)",
    ):
        assert heading in md, heading
    for mid in ("center", "left2", "right2", "pod", "vtail"):
        assert f"| `{mid}` |" in md
    assert "ruddervator" in md and "| S / b / c | 0.6250 / 2.500 / 0.2500 |" in md
    for row in ("| roll_step |", "| pitch_step |", "| yaw_turn |"):  # the JSBSim flight table
        assert row in md, row
    assert re.search(r"\| Clp \| -0\.\d{4} \| per pb/2V \|", md)
    for img in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md):
        assert (out / img).is_file(), img
    # the parameter files are linked and inlined verbatim
    px4 = written["px4"].read_text()
    assert f"]({written['px4'].name})" in md and px4.strip() in md
    assert written["ardupilot"].read_text().strip() in md


def test_report_html_is_self_contained(vtail_report):
    _, written, _ = vtail_report
    html_text = written["html"].read_text()
    assert html_text.startswith("<!DOCTYPE html>")
    assert html_text.count('src="data:image/png;base64,') == 6
    assert not re.search(r'src="(?!data:)', html_text)  # no external image, script or style
    assert "<link" not in html_text and "<script" not in html_text
    assert '<td class="n">0.6250 / 2.500 / 0.2500</td>' in html_text
