"""Matplotlib figures of a :class:`synth.result.SynthResult` (Agg; each builder returns a Figure).

Used by the headless report and available to the app: step responses per axis, the
peak-deflection vs wn trade curves, and the closed-loop pole map.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from synth.result import SynthResult  # noqa: E402

_COLORS = {"reduced": "tab:blue", "full": "tab:orange"}
_AXIS_COLORS = {"roll": "tab:blue", "pitch": "tab:green", "yaw": "tab:purple"}


def step_figure(synth: SynthResult) -> Figure:
    """Per axis: commanded and achieved rate [deg/s] (reduced and full model, the worst corners
    of the uncertainty box faint behind), the surface deflection [deg] with its limit, and the
    response to the step disturbance moment (10 % of full throw)."""
    axes = list(synth.axes.values())
    fig = Figure(figsize=(4.2 * max(1, len(axes)), 8.0), layout="constrained")
    if not axes:
        fig.text(0.5, 0.5, "no axis designed", ha="center")
        return fig
    grid = fig.subplots(3, len(axes), squeeze=False, sharex="col")
    for j, a in enumerate(axes):
        top, mid, bot = grid[0, j], grid[1, j], grid[2, j]
        for e in a.robust.get("envelope", []):
            top.plot(e["t"], np.degrees(e["rate"]), color="tab:orange", alpha=0.25, lw=1)
            mid.plot(e["t"], np.degrees(e["deflection"]), color="tab:orange", alpha=0.25, lw=1)
        top.plot(a.full.t, np.degrees(a.full.rate_cmd), "k--", lw=1, label="command")
        for r in (a.reduced, a.full):
            top.plot(r.t, np.degrees(r.rate), color=_COLORS[r.model], label=r.model)
            mid.plot(r.t, np.degrees(r.deflection), color=_COLORS[r.model], label=r.model)
        for s in (1, -1):
            mid.axhline(s * a.max_deflection_deg, color="tab:red", ls=":", lw=1)
        d = a.disturbance
        if "t" in d:
            bot.plot(d["t"], np.degrees(d["rate"]), color="tab:orange", label="rate [deg/s]")
            bot.plot(d["t"], np.degrees(d["deflection"]), color="tab:gray",
                     label=f"{a.control_input} [deg]")  # fmt: skip
            bot.legend(fontsize=8)
        rb = a.robust
        top.set_title(
            f"{a.axis}: PM {a.phase_margin_deg:.0f} deg (worst {rb.get('worst_pm_deg', 0):.0f}), "
            f"overshoot {a.full.overshoot:.0f} % (worst {rb.get('worst_overshoot', 0):.0f})",
            fontsize=9,
        )
        top.set_ylabel("rate [deg/s]")
        mid.set_ylabel(f"{a.control_input} [deg]")
        bot.set_ylabel("10 % moment step")
        bot.set_xlabel("t [s]")
        top.legend(fontsize=8)
        for ax in (top, mid, bot):
            ax.grid(alpha=0.3)
    return fig


def trade_figure(synth: SynthResult) -> Figure:
    """Peak surface deflection [deg] vs the loop's crossover [rad/s] per axis as the integral
    gain is scaled x0.25..4 at the chosen P and FF, the limit, and the chosen design."""
    fig = Figure(figsize=(6.0, 4.0), layout="constrained")
    ax = fig.subplots()
    for a in synth.axes.values():
        ok = np.isfinite(a.trade_peak_deg)
        (line,) = ax.semilogx(a.trade_wn[ok], a.trade_peak_deg[ok], "o-", ms=3, label=a.axis)
        ax.axhline(a.max_deflection_deg, color=line.get_color(), ls=":", lw=1)
        ax.plot([a.gain_crossover], [a.full.peak_deflection_deg], "*", ms=12,
                color=line.get_color())  # fmt: skip
    ax.set_xlabel("gain crossover [rad/s]")
    ax.set_ylabel("peak deflection for the reference step [deg]")
    ax.set_title("deflection vs crossover, I scaled x0.25..4 (dotted: limits, star: chosen)")
    ax.grid(alpha=0.3, which="both")
    if synth.axes:
        ax.legend()
    return fig


def pole_figure(synth: SynthResult) -> Figure:
    """Closed-loop poles per axis (continuous equivalents of the sampled loop: servo, delay line
    and integrator included; the fast ones outside the view)."""
    fig = Figure(figsize=(6.0, 5.0), layout="constrained")
    ax = fig.subplots()
    marks = {"full": ("+", 60)}
    lim = 1.0
    for a in synth.axes.values():
        for key, (m, size) in marks.items():
            p = np.asarray(a.poles.get(key, []), complex)
            p = p[np.abs(p) < 4.0 * max(a.gain_crossover, 1.0)]
            if not p.size:
                continue
            lim = max(lim, float(np.max(np.abs(p))))
            ax.scatter(p.real, p.imag, marker=m, s=size, color=_AXIS_COLORS.get(a.axis),
                       label=f"{a.axis} loop")  # fmt: skip
    ax.axvline(0.0, color="k", lw=0.8)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlim(-1.1 * lim, 0.2 * lim)
    ax.set_ylim(-1.1 * lim, 1.1 * lim)
    ax.set_xlabel("real [1/s]")
    ax.set_ylabel("imag [rad/s]")
    ax.set_title("closed-loop poles")
    ax.grid(alpha=0.3)
    if synth.axes:
        ax.legend(fontsize=7, ncol=3)
    return fig


def all_figures(synth: SynthResult) -> dict[str, Figure]:
    """``{"steps", "trade", "poles"}`` figures."""
    return {"steps": step_figure(synth), "trade": trade_figure(synth), "poles": pole_figure(synth)}
