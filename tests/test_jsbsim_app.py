"""The configurator's Flight tab: the button flies the current gains in JSBSim off the event loop
(never on an edit) and shows the table of the run."""

from __future__ import annotations


def test_flight_tab_flies_on_demand(app):
    tab = app.panels.flight_tab
    assert tab.result.content == "_not flown yet_"  # nothing flown by loading or analysing
    tab.turbulence.value = "light"
    tab.button.value = True  # the click callback, synchronously: starts the run
    assert tab.thread is not None and tab.thread.name == "stripsynth-flight"
    tab.thread.join(120)
    assert not tab.busy
    md = tab.result.content
    for row in ("| roll_step |", "| pitch_step |", "| yaw_turn |"):
        assert row in md, md
    assert "light turbulence" in md and tab.status.content.startswith("flown in")
    t, cmd, flown, lin = tab.plots["roll_step"].data  # JSBSim against the linear prediction
    assert len(t) > 100 and max(flown) > 0.9 * max(cmd) and max(lin) > max(cmd)
