"""The configurator's Flight tab: the current gains flown in JSBSim on demand (``app.fly``).

Never on an edit: the "Fly in JSBSim" button starts one background run (export, JSBSim trim, the
reference steps and the chosen turbulence, a few seconds) on the last valid analysis, like the
AVL check; the tab shows its progress and then the table of ``app.fly.markdown_table``.
"""

from __future__ import annotations

import logging
import threading
import traceback
from typing import Any

import numpy as np
import viser
import viser.uplot as vu

log = logging.getLogger(__name__)
MANEUVERS = ("roll_step", "pitch_step", "yaw_turn")


class FlightTab:
    """The widgets of the tab (built inside it) and the run they start."""

    def __init__(self, gui, app: Any):
        self.app = app
        gui.add_markdown(
            "The gains flown in JSBSim at 250 Hz with PX4's rate loops: the reference rate steps, "
            "the coordinated turn entry and turbulence, against the linear prediction "
            "(docs/jsbsim.md). Runs on demand only."
        )
        self.turbulence = gui.add_dropdown(
            "Turbulence", ("none", "light", "moderate", "severe"), initial_value="moderate"
        )
        self.button = gui.add_button("Fly in JSBSim", icon=viser.Icon.PLANE)
        self.button.on_click(lambda e: self.fly(e.client))
        self.status = gui.add_markdown("")
        self.result = gui.add_markdown("_not flown yet_")
        empty = (np.zeros(2),) * 4
        self.plots = {}
        for key in MANEUVERS:  # the flown rate against the linear full model, same step
            self.plots[key] = gui.add_uplot(
                empty,
                (
                    vu.Series(label="t [s]"),
                    vu.Series(label="command [deg/s]", stroke="#888", dash=(6, 4), width=1.5),
                    vu.Series(label="JSBSim [deg/s]", stroke="#1f77b4", width=2),
                    vu.Series(label="linear [deg/s]", stroke="#ff7f0e", dash=(4, 3), width=1.5),
                ),
                scales={"x": vu.Scale(time=False)},
                title=key.replace("_", " "),
                aspect=1.8,
            )
        self.busy = False
        self.thread: threading.Thread | None = None

    def fly(self, client: Any = None, wait: bool = False) -> None:
        """Start the run on a background thread (one at a time); ``wait`` joins it (tests)."""
        if self.busy:
            return
        r = self.app.session.valid_result
        if r is None or r.synth is None or not r.synth.axes:
            self.status.content = "<span style='color:#c00'>⚠ no gains to fly yet</span>"
            return
        self.busy = True
        turbulence = self.turbulence.value
        self.status.content = "starting…"

        def progress(msg: str) -> None:
            self.status.content = f"{msg}…"

        def run() -> None:
            from app.fly import fly, markdown_table

            try:
                rep = fly(r, MANEUVERS, turbulence, progress=progress)
                lines = [
                    f"**{r.assembly.name}** — JSBSim trim alpha {rep.trim.alpha_deg:.2f} deg "
                    f"(ours {rep.trim.ours_alpha_deg:.2f}), elevator "
                    f"{rep.trim.elevator_deg:.2f} deg (ours {rep.trim.ours_elevator_deg:.2f})",
                    "",
                    markdown_table(rep),
                ]
                t = rep.turbulence
                if t:
                    lines += [
                        "",
                        f"{t['level']} turbulence, {t['seconds']:.0f} s wings level: "
                        f"max bank {t['max_bank_deg']:.1f} deg, max pitch "
                        f"{t['max_pitch_deg']:.1f} deg, a surface at its limit "
                        f"{t['saturated_s']:.2f} s",
                    ]
                self.result.content = "\n".join(lines)
                self._plot(rep, r.synth)
                self.status.content = f"flown in {sum(rep.wall_s.values()):.1f} s of simulation"
            except Exception as e:  # one line for the user, the traceback in the log
                log.error("%s", traceback.format_exc())
                self.status.content = f"<span style='color:#c00'>⚠ flight failed: {e}</span>"
                if client is not None:
                    try:
                        client.add_notification("stripsynth", f"flight failed: {e}", color="red")
                    except Exception:
                        pass
            finally:
                self.busy = False

        self.thread = threading.Thread(target=run, name="stripsynth-flight", daemon=True)
        self.thread.start()
        if wait:
            self.thread.join()

    def _plot(self, rep, synth) -> None:
        """Each step's rate perturbation in JSBSim with the linear prediction on its grid."""
        for key, plot in self.plots.items():
            m = rep.steps.get(key)
            if m is None:
                continue
            ax = synth.axes[m.axis]
            h = rep.histories[key]
            i = ("roll", "pitch", "yaw").index(m.axis)
            full = ax.full
            ref = float(full.rate_cmd[-1]) if key == "yaw_turn" else float(ax.command)
            t = h.t[h.t <= float(full.t[-1]) + 1e-9]
            amp = m.command / ref
            lin = np.interp(t, full.t, np.degrees(full.rate) * amp)
            cmd = np.interp(t, full.t, np.degrees(full.rate_cmd) * amp)
            flown = np.degrees(h.rate[: t.size, i] - h.rate[0, i])
            plot.data = (t, cmd, flown, lin)
