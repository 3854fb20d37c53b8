"""Long work reports its stages (CLI stderr, GUI status), the normal fast case stays quiet, and
the configurator pushes aerodynamics before gains without ever showing an older geometry's gains
as current."""

from __future__ import annotations

import threading
import time

from conftest import AIRCRAFT_DIR

import app.pipeline as pipeline
from aero.analysis import STAGES
from app.cli import main
from app.pipeline import StageReporter, run_pipeline
from app.recovery import RecoveryStore
from geometry.assembly import load_assembly

TWIN = AIRCRAFT_DIR / "3seg_twin.toml"


def test_stage_reporter_is_quiet_for_small_fast_runs():
    said: list[str] = []
    quiet = StageReporter(said.append, min_strips=1000, after_s=60.0)
    quiet("trim", 500)
    assert said == [] and quiet.shown == []
    quiet("influence solve", 1000)  # many strips: always said
    assert said == ["influence solve (1000 strips)"]
    late = StageReporter(said.append, min_strips=10**6, after_s=0.0)  # "long" from the start
    late("synthesis", 500)
    assert said[-1] == "synthesis (500 strips)"


def test_pipeline_reports_every_stage_in_order():
    got: list[tuple[str, int]] = []
    res = run_pipeline(load_assembly(TWIN), progress=lambda s, n: got.append((s, n)))
    stages = [(s, n) for s, n in got if n >= 0]  # without the first run's notice (below)
    assert res.ok and [s for s, _ in stages] == [*STAGES, "synthesis"]
    assert all(n == res.aero.strips.n for _, n in stages)


def test_first_run_says_the_kernels_are_compiling(monkeypatch):
    """Before a synthesis whose compiled search is not in numba's cache: a notice (n < 0),
    which a reporter shows however small and fast the run."""
    import synth.memo_kernels as mk

    run_pipeline(load_assembly(TWIN))
    assert mk.compiled() is True  # a synthesis has run: its kernels are in the cache
    monkeypatch.setattr(mk, "compiled", lambda: False)
    got: list[tuple[str, int]] = []
    run_pipeline(load_assembly(TWIN), progress=lambda s, n: got.append((s, n)))
    assert got[-2:] == [(pipeline.COMPILING, -1), ("synthesis", got[-1][1])]
    said: list[str] = []
    quiet = StageReporter(said.append, min_strips=10**6, after_s=60.0)
    quiet(pipeline.COMPILING, -1)
    quiet("synthesis", 500)
    assert said == [pipeline.COMPILING]


def test_cli_prints_stages_to_stderr_only_for_long_analyses(capsys, monkeypatch):
    assert main(["analyze", str(TWIN)]) == 0
    out, err = capsys.readouterr()
    assert "analysis:" not in err and "analysis:" not in out  # the normal case says nothing
    monkeypatch.setattr(pipeline, "PROGRESS_MIN_STRIPS", 1)  # every analysis counts as long
    assert main(["analyze", str(TWIN)]) == 0
    out2, err2 = capsys.readouterr()
    lines = [ln for ln in err2.splitlines() if ln.startswith("analysis: ")]
    assert [ln.split(": ")[1].split(" (")[0] for ln in lines] == [*STAGES, "synthesis"]
    assert out2 == out  # stdout unchanged


def _app_with_events(monkeypatch, tmp_path, synth_delay: float = 0.0):
    """A running app whose listener (after the app's own) records what each push showed."""
    from app.panels import UPDATING
    from app.server import create_app

    calls = []
    real = pipeline.run_synth_stage

    def slow_synth(partial, **kw):
        calls.append(partial.assembly)
        time.sleep(synth_delay)  # widen the window in which edits arrive during synthesis
        return real(partial, **kw)

    monkeypatch.setattr(pipeline, "run_synth_stage", slow_synth)
    app = create_app(TWIN, recovery=RecoveryStore(tmp_path))
    seen: list[tuple] = []
    lock = threading.Lock()

    def record(event, state):
        if event in ("aero", "result"):
            with lock:
                seen.append((event, state, app.panels.gains.content, app.panels.status.content))

    app.session.subscribe(record)
    return app, seen, calls, UPDATING


def test_progressive_push_aero_first_then_gains(monkeypatch, tmp_path):
    app, seen, _calls, updating = _app_with_events(monkeypatch, tmp_path)
    try:
        assert app.wait_idle(120)
        seen.clear()
        s = app.session
        s.set_field("right1", "span", 0.61)
        assert app.wait_idle(120)
        events = [e for e, *_ in seen]
        assert events == ["aero", "result"], events
        (_, st_a, gains_a, status_a), (_, st_r, gains_r, status_r) = seen
        # phase 2: this geometry's derivatives, gains "updating" (not the previous ones)
        assert st_a.synth_pending and not st_a.stale and st_a.result.synth is None
        assert st_a.result.assembly == s.assembly and st_a.shown_aero is st_a.result.aero
        assert gains_a == updating and "gains updating" in status_a
        # phase 3: the same result's gains
        assert not st_r.synth_pending and st_r.result.synth is not None
        assert st_r.result.aero is st_a.result.aero
        assert "Rate-loop gains" in gains_r and "✓ up to date" in status_r
        assert not app.panels.download_buttons["params"].disabled
    finally:
        app.stop()


def test_fast_edits_coalesce_and_old_gains_are_never_current(monkeypatch, tmp_path):
    app, seen, calls, updating = _app_with_events(monkeypatch, tmp_path, synth_delay=0.3)
    try:
        assert app.wait_idle(120)
        seen.clear()
        calls.clear()
        s = app.session
        for i in range(12):  # a dragged slider: faster than one synthesis
            s.set_field("right1", "span", 0.55 + 0.005 * i)
            time.sleep(0.05)
        assert app.wait_idle(120)
        final = s.assembly
        assert s.result.assembly == final and s.result.synth is not None
        assert len(calls) < 12  # only some versions were designed; the last one was
        assert calls[-1] == final
        for event, st, gains, _status in seen:
            if event == "result":  # gains shown as current belong to the shown assembly
                assert st.result.assembly == st.assembly and st.current
            else:
                assert gains == updating
        assert [e for e, *_ in seen][-1] == "result"
    finally:
        app.stop()


def test_a_crashing_synthesis_is_a_message_not_updating_forever(monkeypatch, tmp_path):
    from app.panels import UPDATING
    from app.server import create_app

    def broken(partial, **kw):
        raise RuntimeError("boom")

    monkeypatch.setattr(pipeline, "run_synth_stage", broken)
    app = create_app(TWIN, recovery=RecoveryStore(tmp_path))
    try:
        assert app.wait_idle(120)
        st = app.session.state()
        assert not st.synth_pending and st.result.aero is not None and st.result.synth is None
        assert any("internal error: RuntimeError: boom" in e for e in st.result.errors)
        assert app.panels.gains.content != UPDATING
        assert "internal error" in app.panels.status.content
        assert app.panels.download_buttons["params"].disabled
    finally:
        app.stop()


def _app_with_status(tmp_path):
    """A running app, and the status line's text at each "progress" event (a list it fills)."""
    from app.server import create_app

    app = create_app(TWIN, recovery=RecoveryStore(tmp_path))
    shown: list[str] = []
    app.session.subscribe(lambda e, st: shown.append(app.panels.status.content) if e == "progress"
                          else None)  # fmt: skip
    return app, shown


def test_gui_status_shows_the_long_stages(monkeypatch, tmp_path):
    monkeypatch.setattr(pipeline, "PROGRESS_MIN_STRIPS", 1)  # every analysis counts as long
    app, shown = _app_with_status(tmp_path)
    try:
        assert app.wait_idle(120)
        shown.clear()
        app.session.set_field("right1", "span", 0.62)
        assert app.wait_idle(120)
        n = app.session.result.aero.strips.n
        for stage in STAGES:
            assert any(f"computing… ({stage} ({n} strips))" in s for s in shown), stage
        assert any(f"gains updating… (synthesis ({n} strips))" in s for s in shown)
        assert "strips))" not in app.panels.status.content  # done: no stage left on show
    finally:
        app.stop()


def test_first_run_compile_notice_reaches_status_and_terminal(monkeypatch, tmp_path, capsys):
    """The configurator's first synthesis on a machine: the notice in the status line and on
    the terminal that started it (a minute without either would look like a hang)."""
    import synth.memo_kernels as mk

    app, shown = _app_with_status(tmp_path)
    try:
        assert app.wait_idle(120)
        capsys.readouterr()
        monkeypatch.setattr(mk, "compiled", lambda: False)
        app.session.set_field("right1", "span", 0.63)
        assert app.wait_idle(120)
        assert any(pipeline.COMPILING in s for s in shown)
        assert f"stripsynth: {pipeline.COMPILING}" in capsys.readouterr().err
    finally:
        app.stop()
