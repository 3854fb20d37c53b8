"""Figure builders run headless and draw every designed axis."""

from __future__ import annotations

from test_synth_support import MAX_DEFL, synthetic_linear

from synth.design import synthesize
from synth.figures import all_figures


def test_figures_build_and_render(tmp_path):
    res = synthesize(synthetic_linear(rudder=False), MAX_DEFL)
    figs = all_figures(res)
    assert set(figs) == {"steps", "trade", "poles"}
    # per axis: rate (with the worst corners), deflection, disturbance response
    assert len(figs["steps"].axes) == 3 * len(res.axes)
    top = figs["steps"].axes[0]
    assert len(top.lines) == 2 + 1 + 2  # two worst corners, the command, reduced and full
    for name, fig in figs.items():
        out = tmp_path / f"{name}.png"
        fig.savefig(out, dpi=60)
        assert out.stat().st_size > 1000
