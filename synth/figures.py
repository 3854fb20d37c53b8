"""Matplotlib figures of a :class:`synth.result.SynthResult` (Agg; each builder returns a Figure).

Used by the headless report and available to the app: step responses per axis, the
peak-deflection vs wn trade curves, and the closed-loop pole map.
"""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from synth.result import SynthResult  # noqa: E402

_COLORS = {"reduced": "tab:blue", "full": "tab:orange"}
_AXIS_COLORS = {"roll": "tab:blue", "pitch": "tab:green", "yaw": "tab:purple"}
#: Pole-label offsets [points] per axis, so the loops' labels do not print over each other.
_LABEL_OFFSET = {"roll": (5, 4), "pitch": (5, -11), "yaw": (-62, 6)}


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
            bot.plot(
                d["t"],
                np.degrees(d["deflection"]),
                color="tab:gray",
                label=f"{a.control_input} [deg]",
            )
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
        ax.plot(
            [a.gain_crossover], [a.full.peak_deflection_deg], "*", ms=12, color=line.get_color()
        )
    ax.set_xlabel("gain crossover [rad/s]")
    ax.set_ylabel("peak deflection for the reference step [deg]")
    ax.set_title("deflection vs crossover, I scaled x0.25..4 (dotted: limits, star: chosen)")
    ax.grid(alpha=0.3, which="both")
    if synth.axes:
        ax.legend()
    return fig


#: Airframe modes each loop's full model carries (``aero.result.Mode.name``).
_AXIS_MODES = {
    "roll": ("roll", "spiral", "dutch roll"),
    "yaw": ("roll", "spiral", "dutch roll"),
    "pitch": ("short period", "phugoid"),
}


def pole_labels(axis, modes=()) -> list[tuple[complex, str]]:
    """What each closed-loop pole of ``axis``'s full model (an ``AxisDesign``) is, for the
    plot: ``"integrator"`` at the origin; ``"rate loop"`` when it matches a pole of the reduced
    closed loop if the design carries one; else the open-loop airframe mode of that axis it
    stayed near (``modes``: ``aero.result.Mode``; e.g. the Dutch roll that the roll loop leaves
    almost as it is, which otherwise reads like a badly damped rate loop); else, far from every
    airframe mode, a pole the loop made or moved (servo, integrator, a mode the loop pulled
    away): ``"rate loop"`` (``"slow mode"`` near the origin). Upper half-plane only."""
    full = np.asarray(axis.poles.get("full", []), complex)
    red = np.asarray(axis.poles.get("reduced", []), complex)
    ol = [
        (m.name, complex(m.eigenvalue)) for m in modes if m.name in _AXIS_MODES.get(axis.axis, ())
    ]
    wn = float(axis.wn)
    scale = wn if math.isfinite(wn) and wn > 0 else 1.0
    out = []
    for p in full:
        if p.imag < -1e-9:
            continue
        if abs(p) < 1e-3 * scale:
            out.append((p, "integrator"))
            continue
        if red.size and np.min(np.abs(red - p)) < 0.2 * max(abs(p), 0.1 * scale):
            out.append((p, "rate loop"))
            continue
        near = min(ol, key=lambda nm: abs(nm[1] - p), default=None)
        if near is not None and abs(near[1] - p) < 0.35 * max(abs(near[1]), 0.1 * scale):
            out.append((p, near[0]))
        elif abs(p) < 0.1 * scale:
            out.append((p, "slow mode"))
        else:
            out.append((p, "other" if red.size else "rate loop"))
    return out


def pole_figure(synth: SynthResult, modes=()) -> Figure:
    """Closed-loop poles per axis (continuous equivalents of the sampled loop: servo, delay line
    and integrator included; the fast ones outside the view). The airframe modes and each
    loop's dominant pole are labelled with the loop and what the pole is (:func:`pole_labels`;
    ``modes`` are the open-loop airframe modes, ``AeroResult.modes``)."""
    fig = Figure(figsize=(6.0, 5.0), layout="constrained")
    ax = fig.subplots()
    marks = {"full": ("+", 60)}
    lim = 1.0
    integrators = False
    # one view radius for every loop: an airframe mode outside one loop's bandwidth (the short
    # period beside a slow pitch loop) is still in the picture; the delay's poles are not
    wcs = [float(a.gain_crossover) for a in synth.axes.values() if math.isfinite(a.gain_crossover)]
    view = 4.0 * max([1.0, *wcs])
    for a in synth.axes.values():
        for key, (m, size) in marks.items():
            p = np.asarray(a.poles.get(key, []), complex)
            p = p[np.abs(p) < view]
            if not p.size:
                continue
            lim = max(lim, float(np.max(np.abs(p))))
            ax.scatter(
                p.real,
                p.imag,
                marker=m,
                s=size,
                color=_AXIS_COLORS.get(a.axis),
                label=f"{a.axis} loop",
            )
        # name the airframe modes and each loop's dominant pole; the rest is in the legend
        shown = [(p, w) for p, w in pole_labels(a, modes) if abs(p) < view]
        loop = [p for p, w in shown if w == "rate loop"]
        named = [(p, w) for p, w in shown if w not in ("rate loop", "integrator")]
        if loop:
            named.append((max(loop, key=lambda z: (z.imag, -abs(z))), "rate loop"))
        dx, dy = _LABEL_OFFSET.get(a.axis, (4, 3))
        for p, what in named:
            ax.annotate(
                f"{a.axis}: {what}",
                (p.real, p.imag),
                xytext=(dx, dy),
                textcoords="offset points",
                fontsize=7,
                color=_AXIS_COLORS.get(a.axis),
            )
        integrators |= any(w == "integrator" for _p, w in shown)
    if integrators:
        ax.annotate(
            "integrators (0)", (0.0, 0.0), xytext=(-78, -12), textcoords="offset points", fontsize=7
        )
    ax.axvline(0.0, color="k", lw=0.8)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlim(-1.1 * lim, 0.2 * lim)
    ax.set_ylim(-1.1 * lim, 1.1 * lim)
    ax.set_xlabel("real [1/s]")
    ax.set_ylabel("imag [rad/s]")
    ax.set_title("closed-loop poles (labels: loop: what the pole is)")
    ax.grid(alpha=0.3)
    if synth.axes:
        ax.legend(fontsize=7, ncol=3)
    return fig


def all_figures(synth: SynthResult) -> dict[str, Figure]:
    """``{"steps", "trade", "poles"}`` figures."""
    return {"steps": step_figure(synth), "trade": trade_figure(synth), "poles": pole_figure(synth)}
