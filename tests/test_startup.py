"""Start-up: a first analysis that is done at once is shown in full; the panels read viser's
icons from one opened archive (the same SVG text); neither the aero path (the first analysis
shown) nor the synthesis (the gains) imports python-control or matplotlib, and the linear
model's and reduced plants' StateSpaces are built lazily from their arrays."""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
import threading
import zipfile

import numpy as np
from conftest import AIRCRAFT_DIR, ROOT

from app.pipeline import run_pipeline
from app.server import StripsynthApp
from app.session import Session
from geometry.assembly import load_assembly


def test_a_first_analysis_done_at_once_is_shown_in_full():
    asm = load_assembly(AIRCRAFT_DIR / "3seg_twin.toml")
    full = run_pipeline(asm)
    calls = []

    def instant(a):  # the worker's first run returns at once
        calls.append(a)
        return full if a == asm else run_pipeline(a)

    s = Session(asm, compute=instant, recovery=False, start=False)
    app = StripsynthApp(s)
    try:
        assert app.wait_idle(120) and calls == [asm]
        assert app.pushes >= 1
        strips = app.server.scene.get_handle_by_name("/aircraft/strips")
        assert strips.points.shape == (2 * full.aero.strips.n, 2, 3)
        for mid in asm.ids:
            assert app.server.scene.get_handle_by_name(f"/aircraft/m/{mid}") is not None
        assert "✓ up to date" in app.panels.status.content
        assert "Rate-loop gains" in app.panels.gains.content
    finally:
        app.stop()


def test_shared_icon_archive_gives_viser_the_same_svg():
    import viser._gui_api as gui_api
    import viser._icons as icons

    from app.panels import _share_icon_zip

    _share_icon_zip()
    _share_icon_zip()  # idempotent
    assert getattr(gui_api.svg_from_icon, "_stripsynth_shared", False)
    with zipfile.ZipFile(icons.ICONS_DIR / "tabler-icons.zip") as z:
        for name in ("plus", "trash", "device-floppy"):
            assert gui_api.svg_from_icon(name) == z.read(f"{name}.svg").decode("utf-8")


def _run_child(code: str) -> dict:
    """Run ``code`` in a new interpreter on this source tree; its last stdout line as JSON."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         cwd=ROOT, timeout=300)  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


SLOW = ("control", "matplotlib")  # python-control pulls scipy.signal / stats and matplotlib


def test_the_aero_pipeline_imports_neither_control_nor_matplotlib():
    doc = _run_child(
        """
import json, sys
from app.pipeline import run_aero_stage
from app.scene import aircraft_meshes
from geometry.assembly import DEFAULT_AIRCRAFT, load_assembly
r = run_aero_stage(load_assembly(DEFAULT_AIRCRAFT))
aircraft_meshes(r.aircraft)
doc = r.aero.to_json()
before = sorted({m.split(".")[0] for m in sys.modules} & {"control", "matplotlib"})
lin = r.aero.linear
lon = lin.lon  # the API's StateSpace: built (and python-control imported) only now
arr = getattr(lin, "lon_arrays", None)
print(json.dumps({"ok": r.ok, "modes": len(doc["modes"]), "before": before,
                  "statespace": type(lon).__name__, "control": "control" in sys.modules,
                  "same": arr is not None and bool((lon.A == arr.A).all())}))
"""
    )
    assert doc["ok"] and doc["modes"] >= 5
    assert doc["before"] == [], f"the aero path imported {doc['before']}"
    assert doc["statespace"] == "StateSpace" and doc["control"] and doc["same"]


def test_the_synthesis_imports_neither_control_nor_matplotlib():
    """The gains (the configurator's full push, a sweep worker's configuration) come without
    python-control (~1 s to import): the reduced plants are matrices, the step metrics the
    synthesis' own (equal to control.step_info: tests/test_synth_reference.py); ``RatePlant.ss``
    still gives python-control's state space when asked."""
    doc = _run_child(
        """
import json, sys
import numpy as np
from app.pipeline import run_pipeline
from geometry.assembly import DEFAULT_AIRCRAFT, load_assembly
from synth.plants import reduced_plant
r = run_pipeline(load_assembly(DEFAULT_AIRCRAFT))
doc = r.to_json()
before = sorted({m.split(".")[0] for m in sys.modules} & {"control", "matplotlib"})
signal = "scipy.signal" in sys.modules
rp = reduced_plant(r.aero.linear, "pitch")
ss = rp.ss  # python-control imported only now
same = all(bool(np.array_equal(getattr(ss, k), getattr(rp.matrices, k))) for k in "ABCD")
print(json.dumps({"ok": r.ok, "gains": sorted(doc["gains"]), "before": before,
                  "signal": signal, "statespace": type(ss).__name__, "same": same}))
"""
    )
    assert doc["ok"] and doc["gains"] == ["pitch", "roll", "yaw"]
    assert doc["before"] == [] and not doc["signal"], f"the synthesis imported {doc['before']}"
    assert doc["statespace"] == "StateSpace" and doc["same"]


def test_the_first_aero_push_imports_neither_control_nor_matplotlib():
    """The configurator's start: the aero push is rendered before python-control is imported
    (the synthesis is held back until the check is done), and the gains follow."""
    doc = _run_child(
        """
import json, sys, threading, time
import app.pipeline as pipeline
release = threading.Event()
real = pipeline.run_synth_stage
def held(result, **kw):  # the session's synthesis thread imports this name when it starts
    assert release.wait(120)
    return real(result, **kw)
pipeline.run_synth_stage = held
from app.server import create_app
app = create_app(None, host="127.0.0.1", port=0, recovery=False, offer_recovery=False)
try:
    t0 = time.time()
    while app.pushes == 0 and time.time() - t0 < 120:
        time.sleep(0.005)
    seen = sorted({m.split(".")[0] for m in sys.modules} & {"control", "matplotlib"})
    shown = "up to date" in app.panels.status.content or "updating" in app.panels.gains.content
    strips = app.server.scene.get_handle_by_name("/aircraft/strips") is not None
    release.set()
    idle = app.wait_idle(300)
    gains = "Rate-loop gains" in app.panels.gains.content
finally:
    release.set()
    app.stop()
print(json.dumps({"pushes": app.pushes, "seen": seen, "shown": shown, "strips": strips,
                  "idle": idle, "gains": gains}))
"""
    )
    assert doc["pushes"] >= 1 and doc["strips"] and doc["shown"]
    assert doc["seen"] == [], f"imported by the first aero push: {doc['seen']}"
    assert doc["idle"] and doc["gains"]


def test_linear_model_state_spaces_are_lazy_shared_and_equal_to_the_arrays():
    import control

    from app.pipeline import run_aero_stage
    from geometry.assembly import DEFAULT_AIRCRAFT

    lin = run_aero_stage(load_assembly(DEFAULT_AIRCRAFT)).aero.linear
    assert "lon" not in vars(lin) and "lat" not in vars(lin)  # nothing built by the analysis
    got: list = []
    barrier = threading.Barrier(8)

    def read():
        barrier.wait()
        got.append((lin.lon, lin.lat))

    threads = [threading.Thread(target=read) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(a is got[0][0] and b is got[0][1] for a, b in got)  # one object per model
    for sys_, arr in ((lin.lon, lin.lon_arrays), (lin.lat, lin.lat_arrays)):
        assert isinstance(sys_, control.StateSpace)
        for m in "ABCD":
            assert np.array_equal(getattr(sys_, m), getattr(arr, m))
        assert [str(x) for x in sys_.state_labels] == list(arr.states)
        assert [str(x) for x in sys_.input_labels] == list(arr.inputs)
        assert [str(x) for x in sys_.output_labels] == list(arr.outputs)
    assert [str(x) for x in lin.lon.state_labels] == ["u", "w", "q", "theta"]
    assert [str(x) for x in lin.lat.state_labels] == ["v", "p", "r", "phi"]
    assert (lin.lon.name, lin.lat.name) == ("lon", "lat")

    # a pickle (a sweep worker's result) carries the arrays, not the StateSpaces
    back = pickle.loads(pickle.dumps(lin))
    assert "lon" not in vars(back)
    assert np.array_equal(back.lat.A, lin.lat.A) and back.lat_inputs == lin.lat_inputs

    # built from StateSpaces (the API, tests): those are the ones returned
    from aero.result import LinearModel

    given = LinearModel(lin.lon, lin.lat, lin.lon_inputs, lin.lat_inputs, lin.dimensional,
                        lin.airspeed, lin.alpha0, lin.theta0)  # fmt: skip
    assert given.lon is lin.lon and given.lat is lin.lat
    assert np.array_equal(given.lat_arrays.B, lin.lat_arrays.B)
