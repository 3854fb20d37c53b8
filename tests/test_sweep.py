"""Kit files and ``stripsynth sweep``: counts, one-line errors, engines equal to single
``analyze`` runs, resume, crash safety (SIGKILL), the table files."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from aero.names import KEY_DERIVATIVES
from app.cli import main
from app.sweep import Task, read_csv, run_one, run_sweep
from geometry.kit import load_kit, parse_kit

ROOT = Path(__file__).resolve().parent.parent
AIRCRAFT = ROOT / "assets" / "aircraft"
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _kit(tmp_path: Path, body: str, bases=("3seg_twin",), name: str = "kit.toml") -> Path:
    lines = ["format = 1", 'name = "test kit"']
    lines.append("bases = [" + ", ".join(f'"{AIRCRAFT / b}.toml"' for b in bases) + "]")
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n" + body, encoding="utf-8")
    return p


def _airspeeds_x_pod_masses(airspeeds: list[float]) -> str:
    """A kit body: ``airspeeds`` [m/s] x pod masses 0.8 and 0.9 kg."""
    return f"""
[[vary]]
flight = "airspeed"
values = {airspeeds}

[[vary]]
modules = ["pod"]
field = "mass"
values = [0.8, 0.9]
"""


#: 3 airspeeds (5 m/s is untrimmable: a failing row) x 2 pod masses on the 3-segment twin.
SMALL = _airspeeds_x_pod_masses([5.0, 14.0, 17.0])
#: 3 airspeeds x 2 pod masses, all flying: the kit the kill tests interrupt.
SIX = _airspeeds_x_pod_masses([13.0, 15.0, 17.0])


# --------------------------------------------------------------------------- kit files


def test_count_is_the_product_of_the_axes_that_apply(tmp_path, capsys):
    # boom_length applies to the twin (tail_l, tail_r) only, span to the V-tail only; flight
    # and design axes to both: 3 x 2 x 2 + 2 x 2 x 2 = 20
    body = """
[[vary]]
modules = ["tail_l", "tail_r"]
field = "boom_length"
values = [0.5, 0.6, 0.7]

[[vary]]
modules = ["vtail"]
field = "span"
values = [0.4, 0.5]

[[vary]]
flight = "airspeed"
values = [14, 17]

[[vary]]
design = "roll.zeta"
values = [0.6, 0.8]
"""
    kit = load_kit(_kit(tmp_path, body, bases=("3seg_twin", "5seg_vtail")))
    assert kit.count("3seg_twin") == 3 * 2 * 2
    assert kit.count("5seg_vtail") == 2 * 2 * 2
    configs = kit.configurations()
    assert len(configs) == kit.count() == 20
    assert len({c.id for c in configs}) == 20
    twin = [c for c in configs if c.base == "3seg_twin"]
    assert {tuple(c.values) for c in twin} == {
        ("boom_length", "flight.airspeed", "design.roll.zeta")
    }
    c = twin[-1]  # the last axis varies fastest: the last configuration has every last value
    assert c.values == {"boom_length": 0.7, "flight.airspeed": 17.0, "design.roll.zeta": 0.8}
    assert c.assembly.module("tail_l").params["boom_length"] == 0.7
    assert c.assembly.module("tail_r").params["boom_length"] == 0.7
    assert c.assembly.airspeed == 17.0
    assert c.assembly.design_params["roll"]["zeta"] == 0.8
    assert main(["sweep", str(kit.source), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "test kit: 20 configurations" in out
    assert "3seg_twin: 12" in out and "5seg_vtail: 8" in out


def test_config_id_is_the_content(tmp_path):
    a = load_kit(_kit(tmp_path, SMALL, name="a.toml")).configurations()
    # the same aircraft from a kit with the axes reversed, integer values and a column name
    body = """
[[vary]]
modules = ["pod"]
field = "mass"
values = [0.9, 0.8]
name = "battery"

[[vary]]
flight = "airspeed"
values = [17, 14, 5]
"""
    b = load_kit(_kit(tmp_path, body, name="b.toml")).configurations()
    key = lambda c: (c.assembly.airspeed, c.assembly.module("pod").params["mass"])  # noqa: E731
    ids_a = {key(c): c.id for c in a}
    ids_b = {key(c): c.id for c in b}
    assert ids_a == ids_b and len(set(ids_a.values())) == 6
    again = load_kit(_kit(tmp_path, SMALL, name="a.toml")).configurations()
    assert [c.id for c in again] == [c.id for c in a]


@pytest.mark.parametrize(
    ("body", "expected"),
    [
        ("[[vary]]\nflight = 'airspeed'\n", "vary #1 'flight.airspeed': field 'values'"),
        ("[[vary]]\nflight = 'airspeed'\nvalues = [14.0, 14.0]\n", "duplicate values"),
        ("[[vary]]\nflight = 'speed'\nvalues = [14.0]\n", "field 'flight.speed'"),
        (
            "[[vary]]\nflight = 'airspeed'\nvalues = [14.0, 120.0]\n",
            "vary #1 'flight.airspeed': 120.0 on base '3seg_twin': field 'flight.airspeed'",
        ),
        (
            "[[vary]]\nmodules = ['tail_l']\nfield = 'boom_length'\nvalues = [0.5, 6.0]\n",
            "vary #1 'tail_l.boom_length': 6.0 on base '3seg_twin': module 'tail_l': "
            "field 'boom_length': 6 is out of range",
        ),
        (
            "[[vary]]\nmodules = ['tail_l']\nfield = 'boom_lenght'\nvalues = [0.5]\n",
            "module 'tail_l': field 'boom_lenght'",
        ),
        (
            "[[vary]]\nmodules = ['vee']\nfield = 'boom_length'\nvalues = [0.5]\n",
            "vary #1 'vee.boom_length': field 'modules': none of the modules vee is in any base",
        ),
        (
            "[[vary]]\nmodules = ['pod']\nfield = 'attach'\nvalues = ['x']\n",
            "field 'field': 'attach' is not a module parameter",
        ),
        (
            "[[vary]]\nflight = 'airspeed'\ndesign = 'roll.zeta'\nvalues = [1.0]\n",
            "vary #1: give exactly one of",
        ),
        (
            "[[vary]]\nmodules = ['pod']\nfield = 'mass'\nvalues = [0.8]\n"
            "[[vary]]\nmodules = ['pod']\nfield = 'mass'\nvalues = [0.9]\nname = 'pod.mass'\n",
            "vary #2 'pod.mass': same column as vary #1 'pod.mass'",
        ),
        (
            "[[vary]]\nmodules = ['pod', 'tail_l']\nfield = 'mass'\nvalues = [0.8]\n",
            "vary #1 'mass': column 'mass' is also a result column",
        ),
        ("colour = 'red'\n", "field 'colour': unknown top-level key"),
        ("[[vary\n", "TOML syntax error"),
    ],
)
def test_bad_kit_is_one_line_exit_2(tmp_path, capsys, body, expected):
    path = _kit(tmp_path, body)
    rc = main(["sweep", str(path), "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"error: {path}: ") and expected in err, err
    assert not (tmp_path / "out" / "rows").exists() or not any(
        (tmp_path / "out" / "rows").iterdir()
    )


def test_bad_base_and_bad_combination(tmp_path, capsys):
    path = tmp_path / "kit.toml"
    path.write_text('format = 1\nbases = ["missing.toml"]\n', encoding="utf-8")
    assert main(["sweep", str(path), "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "field 'bases': base 'missing.toml'" in err
    assert main(["sweep", str(tmp_path / "nope.toml"), "--dry-run"]) == 2
    assert "nope.toml: cannot read" in capsys.readouterr().err
    # each value is valid alone, the combination is not: both tailplanes at 0.6 m overlap
    body = """
[[vary]]
modules = ["tail_l"]
field = "horizontal.span"
values = [0.3, 0.6]
[[vary]]
modules = ["tail_r"]
field = "horizontal.span"
values = [0.3, 0.6]
"""
    kit = _kit(tmp_path, body)
    assert main(["sweep", str(kit), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert err.startswith(
        f"error: {kit}: base '3seg_twin' [tail_l.horizontal.span=0.6, "
        "tail_r.horizontal.span=0.6]: module 'tail_r': field 'attach': intersects"
    ), err
    assert not (tmp_path / "out").exists()  # nothing written before every configuration is valid


def test_failing_configuration_is_a_row():
    row = run_one(Task("x", "format = 1\n[flight]\nairspeed = 15.0\n", "<test>"))["row"]
    assert row["ok"] is False and "no modules" in row["error"] and row["config"] == "x"
    assert row["FW_RR_P"] is None and row["code_version"]
    assert row["safe"] is False and row["unsafe_reasons"].startswith("analysis failed: ")


def test_columns_without_the_aero_stack_in_the_client(tmp_path):
    """The client's columns come without importing the pipeline (trimesh, scipy: ~0.7 s of a
    sweep's start) and hold app.compare's key derivatives (one list: aero.names)."""
    from app.compare import KEY_DERIVATIVES
    from app.sweep import columns, result_columns

    assert set(KEY_DERIVATIVES) <= set(result_columns())
    kit_path = _kit(tmp_path, SMALL)
    code = (
        "import sys; from app.sweep import columns; from geometry.kit import load_kit; "
        f"cols = columns(load_kit({str(kit_path)!r})); "
        "print(len(cols), sorted(m for m in ('trimesh', 'scipy', 'numba', 'aero.analysis', "
        "'aero.result', 'app.compare') "
        "if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=ENV, capture_output=True, text=True, check=True
    )
    assert out.stdout.split() == [str(len(columns(load_kit(kit_path)))), "[]"]
    from app.sweep import KEY_DERIVATIVES as used

    assert used is KEY_DERIVATIVES


# --------------------------------------------------------------------------- running


def _analyze_json(path: Path) -> dict:
    out = subprocess.run(
        [sys.executable, "-m", "app.cli", "analyze", str(path), "--json"],
        env=ENV,
        capture_output=True,
        text=True,
        check=False,
    )
    return json.loads(out.stdout)


def _expected_row(doc: dict) -> dict:
    """The row's numbers as the ``analyze --json`` document holds them."""
    from synth.units import px4_to_ardupilot

    exp = {
        "mass": doc["mass"]["mass"],
        "static_margin": doc["static_margin"],
        "trim_alpha_deg": doc["trim"]["alpha_deg"],
        "trim_elevator_deg": doc["trim"]["elevator_deg"],
        "warnings": " | ".join(doc["warnings"]),
    }
    exp["cg_x"], exp["cg_y"], exp["cg_z"] = doc["mass"]["cg"]
    for k in KEY_DERIVATIVES:
        exp[k] = doc["derivatives"][k]
    for m in doc["modes"]:
        exp[m["name"].replace(" ", "_") + "_wn"] = m["wn"]
        exp[m["name"].replace(" ", "_") + "_zeta"] = m["zeta"]
    for axis, px4, ap in (
        ("roll", "FW_RR", "RLL_RATE"),
        ("pitch", "FW_PR", "PTCH_RATE"),
        ("yaw", "FW_YR", "YAW_RATE"),
    ):
        for k in ("P", "I", "FF"):
            exp[f"{px4}_{k}"] = doc["gains"][axis][k]
            exp[f"{ap}_{k}"] = px4_to_ardupilot(doc["gains"][axis][k])
        exp[f"{axis}_pm_deg"] = doc["margins"][axis]["phase_margin_deg"]
        exp[f"{axis}_gm_db"] = doc["margins"][axis]["gain_margin_db"]
        exp[f"{axis}_overshoot"] = doc["step"][axis]["overshoot"]
        exp[f"{px4}_IMAX"] = doc["gains"][axis]["IMAX"]
        robust = doc["margins"][axis]["robust"]
        for k in ("worst_pm_deg", "worst_gm_db", "worst_overshoot", "worst_corner"):
            exp[f"{axis}_{k}"] = robust[k]
    exp["FW_AIRSPD_TRIM"] = doc["flight"]["airspeed"]
    exp["safe"] = doc["safety"]["safe"]
    exp["unsafe_reasons"] = "; ".join(doc["safety"]["reasons"]) or None  # empty cell
    return exp


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """The SMALL kit swept by the local pool and by a Dask LocalCluster."""
    tmp = tmp_path_factory.mktemp("sweep")
    kit = load_kit(_kit(tmp, SMALL))
    local = run_sweep(kit, tmp / "local", workers=2, progress=False, log=lambda m: None)
    dask = run_sweep(kit, tmp / "dask", workers=2, dask="local", progress=False, log=lambda m: None)
    # an existing cluster by address: the path where the client writes every file
    import logging

    from dask.distributed import LocalCluster

    with LocalCluster(
        n_workers=2, threads_per_worker=1, dashboard_address=None, silence_logs=logging.CRITICAL
    ) as cluster:
        tcp = run_sweep(
            kit, tmp / "tcp", dask=cluster.scheduler_address, progress=False, log=lambda m: None
        )
    assert tcp.computed == 6 and tcp.engine.startswith("dask tcp://")
    return kit, tmp, local, dask


def test_engines_give_the_same_table_as_single_analyze_runs(swept):
    kit, tmp, local, dask = swept
    assert local.computed == dask.computed == 6
    a, b = read_csv(tmp / "local" / "results.csv"), read_csv(tmp / "dask" / "results.csv")
    assert a == b  # to the last digit (floats are written so they read back exactly)
    assert read_csv(tmp / "tcp" / "results.csv") == a
    for d in ("dask", "tcp"):
        assert sorted(p.name for p in (tmp / d / "configs").iterdir()) == sorted(
            p.name for p in (tmp / "local" / "configs").iterdir()
        )
    assert [r["config"] for r in a] == [c.id for c in kit.configurations()]
    assert [r["ok"] for r in a] == [False, False, True, True, True, True]  # 5 m/s: untrimmable
    assert "untrimmable at 5.0 m/s" in a[0]["error"]
    for r in (a[0], a[3]):  # a failing and a flying configuration, through the real CLI
        doc = _analyze_json(tmp / "local" / "configs" / f"{r['config']}.toml")
        assert doc["errors"] == ([r["error"]] if r["error"] else [])
        if not r["ok"]:
            assert r["safe"] is False and r["unsafe_reasons"].startswith("analysis failed")
            continue
        for k, v in _expected_row(doc).items():
            assert r[k] == v, k
    flying = a[3]
    assert flying["flight.airspeed"] == 14.0 and flying["pod.mass"] == 0.9


def test_parameter_files_for_the_safe_configurations_only(swept):
    from synth.export import printed, read_ardupilot, read_px4

    _, tmp, _, _ = swept
    rows = read_csv(tmp / "local" / "results.csv")
    assert any(r["safe"] for r in rows) and not all(r["safe"] for r in rows)
    params = tmp / "local" / "params"
    for r in rows:
        px4, parm = params / f"{r['config']}.params", params / f"{r['config']}.parm"
        assert px4.is_file() == parm.is_file() == r["safe"], r["config"]
        if not r["safe"]:
            assert r["unsafe_reasons"]
            continue
        p, a = read_px4(px4), read_ardupilot(parm)
        for k in (
            "FW_RR_P",
            "FW_RR_I",
            "FW_RR_FF",
            "FW_RR_IMAX",
            "FW_PR_P",
            "FW_PR_I",
            "FW_PR_FF",
            "FW_PR_IMAX",
            "FW_YR_P",
            "FW_YR_I",
            "FW_YR_FF",
            "FW_YR_IMAX",
            "FW_AIRSPD_TRIM",
        ):
            assert p[k] == printed(r[k]), k
        for k in ("RLL_RATE_P", "PTCH_RATE_FF", "YAW_RATE_I", "SCALING_SPEED"):
            assert a[k] == printed(r[k]), k
    assert sorted(params.iterdir()) == sorted(
        params / f"{r['config']}.{ext}" for r in rows if r["safe"] for ext in ("params", "parm")
    )


def test_parquet_matches_csv(swept):
    import pyarrow.parquet as pq

    _, tmp, _, _ = swept
    rows = read_csv(tmp / "local" / "results.csv")
    table = pq.read_table(tmp / "local" / "results.parquet")
    assert table.num_rows == len(rows)
    assert table.column_names == list(rows[0])
    for r, p in zip(rows, table.to_pylist(), strict=True):
        assert {k: (None if v == "" else v) for k, v in p.items()} == r


def test_report_has_a_plot_per_axis_and_the_table(swept):
    import base64
    import re

    from app.sweep_report import axis_png

    kit, tmp, _, _ = swept
    page = (tmp / "local" / "report.html").read_text(encoding="utf-8")
    assert page.count("data:image/png;base64,") == len(kit.axes)
    # the workers render the figures: the same images as the whole table rendered here
    rows = read_csv(tmp / "local" / "results.csv")
    here = [axis_png(kit.bases, rows, a.column) for a in kit.axes]
    for d in ("local", "dask"):
        page_d = (tmp / d / "report.html").read_text(encoding="utf-8")
        found = re.findall(r"data:image/png;base64,([A-Za-z0-9+/=]+)", page_d)
        assert [base64.b64decode(b) for b in found] == here, d
    from app.sweep import Engine, _render_figures

    with Engine(None, 1) as engine:  # the workers' path itself (the client falls back to its own)
        assert [wait() for wait in _render_figures(kit, rows, engine).values()] == here
    for c in kit.configurations():
        assert c.id in page
    assert "untrimmable at 5.0 m/s" in page  # the failing ones are listed with the reason


def test_resume_recomputes_nothing(swept):
    kit, tmp, _, _ = swept
    out = tmp / "local"
    before = {p.name: p.stat().st_mtime_ns for p in (out / "rows").iterdir()}
    csv_before = (out / "results.csv").read_bytes()
    again = run_sweep(kit, out, workers=2, progress=False, log=lambda m: None)
    assert again.computed == 0 and again.skipped == 6
    assert {p.name: p.stat().st_mtime_ns for p in (out / "rows").iterdir()} == before
    assert (out / "results.csv").read_bytes() == csv_before
    # a row of another code version is recomputed, and only that one
    first = kit.configurations()[2].id
    f = out / "rows" / f"{first}.json"
    doc = json.loads(f.read_text())
    doc["row"]["code_version"] = "0.0.0+old"
    f.write_text(json.dumps(doc))
    third = run_sweep(kit, out, workers=1, progress=False, log=lambda m: None)
    assert third.computed == 1 and third.skipped == 5
    assert (out / "results.csv").read_bytes() == csv_before


def test_a_rerun_restores_parameter_files_from_the_rows(swept, tmp_path):
    """The row file is the durable record (the only file flushed to the disk); a rerun rebuilds
    a lost parameter file from it and removes one that an unsafe configuration must not have."""
    import shutil

    kit, tmp, _, _ = swept
    out = tmp_path / "copy"
    shutil.copytree(tmp / "local", out)
    rows = read_csv(out / "results.csv")
    safe = next(r["config"] for r in rows if r["safe"])
    unsafe = next(r["config"] for r in rows if not r["safe"])
    px4 = out / "params" / f"{safe}.params"
    want = px4.read_bytes()
    px4.unlink()
    (out / "params" / f"{safe}.parm").write_text("")  # as an OS crash can leave it
    stale = out / "params" / f"{unsafe}.params"
    stale.write_text("FW_RR_P 0.1\n")
    mtimes = {p.name: p.stat().st_mtime_ns for p in (out / "rows").iterdir()}
    again = run_sweep(kit, out, workers=1, progress=False, log=lambda m: None)
    assert again.computed == 0
    assert px4.read_bytes() == want
    parm = (out / "params" / f"{safe}.parm").read_text()
    assert parm == (tmp / "local" / "params" / f"{safe}.parm").read_text() and parm
    assert not stale.exists()
    assert {p.name: p.stat().st_mtime_ns for p in (out / "rows").iterdir()} == mtimes


def test_one_flush_per_configuration(swept, tmp_path, monkeypatch):
    """write_result flushes the row only; its parameter files are written atomically unflushed
    and the row holds their texts."""
    from app.sweep import write_result

    _, tmp, _, _ = swept
    rows = read_csv(tmp / "local" / "results.csv")
    cid = next(r["config"] for r in rows if r["safe"])
    doc = json.loads((tmp / "local" / "rows" / f"{cid}.json").read_text())
    for d in ("rows", "params"):
        (tmp_path / d).mkdir()
    flushed = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (flushed.append(fd), real(fd))[1])
    write_result(tmp_path, doc)
    assert len(flushed) == 1
    again = json.loads((tmp_path / "rows" / f"{cid}.json").read_text())
    assert again == doc
    assert (tmp_path / "params" / f"{cid}.params").read_text() == doc["px4"]
    assert (tmp_path / "params" / f"{cid}.parm").read_text() == doc["parm"]
    assert doc["px4"] == (tmp / "local" / "params" / f"{cid}.params").read_text()


def _sweep_cli(kit_path: Path, out: Path) -> list[str]:
    """``stripsynth sweep`` of ``kit_path`` into ``out`` on one worker, as a subprocess runs it."""
    args = ["sweep", str(kit_path), "-o", str(out), "--workers", "1"]
    return [sys.executable, "-m", "app.cli", *args]


def test_sigkill_then_rerun_leaves_one_row_per_configuration(tmp_path):
    kit_path = _kit(tmp_path, SIX)
    out = tmp_path / "out"
    cmd = _sweep_cli(kit_path, out)
    # its own session: the kill takes the pool's worker process with it, as a crash would
    proc = subprocess.Popen(
        cmd, env=ENV, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    rows = out / "rows"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if rows.is_dir() and len(list(rows.glob("*.json"))) >= 3:
            break
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = list(rows.glob("*.json"))
    assert 3 <= len(done) < 6, "the kill should land mid-run"
    for p in done:  # every row on disk is whole
        assert json.loads(p.read_text())["row"]["config"] == p.stem
    rerun = subprocess.run(cmd, env=ENV, capture_output=True, text=True, check=False)
    assert rerun.returncode == 0, rerun.stderr
    assert f"{len(done)} done already" in rerun.stderr
    table = read_csv(out / "results.csv")
    ids = [c.id for c in parse_kit(kit_path.read_text(), str(kit_path)).configurations()]
    assert [r["config"] for r in table] == ids  # exactly one row per configuration
    assert all(r["ok"] for r in table)
    assert not list(out.rglob("*.tmp"))


def test_user_airfoil_beside_the_base_goes_beside_the_configs(tmp_path):
    import shutil

    from geometry.airfoils import AIRFOIL_DIR

    base = (AIRCRAFT / "3seg_twin.toml").read_text(encoding="utf-8")
    base = base.replace('type = "wing_segment"', 'type = "wing_segment"\nairfoil = "myfoil"')
    (tmp_path / "mine.toml").write_text(base, encoding="utf-8")
    shutil.copy(AIRFOIL_DIR / "psu94097.dat", tmp_path / "myfoil.dat")  # no polar: thin airfoil
    kit_path = tmp_path / "kit.toml"
    kit_path.write_text(
        'format = 1\nbases = ["mine.toml"]\n[[vary]]\nflight = "airspeed"\nvalues = [14.0, 16.0]\n',
        encoding="utf-8",
    )
    kit = load_kit(kit_path)
    c = kit.configurations()[0]
    assert c.airfoil_files == (tmp_path / "myfoil.dat",)
    out = tmp_path / "out"
    run_sweep(kit, out, workers=1, progress=False, log=lambda m: None)
    assert (out / "configs" / "myfoil.dat").read_bytes() == (tmp_path / "myfoil.dat").read_bytes()
    rows = read_csv(out / "results.csv")
    assert all(r["ok"] for r in rows)
    assert all("airfoil 'myfoil'" in r["warnings"] for r in rows)  # it used the user file
    # the id follows the airfoil's content: other coordinates, another configuration
    (tmp_path / "myfoil.dat").write_bytes((AIRFOIL_DIR / "n63010a.dat").read_bytes())
    assert load_kit(kit_path).configurations()[0].id != c.id


def test_geometry_key_groups_configurations_that_share_strips(tmp_path):
    from app.sweep import geometry_batches
    from geometry.kit import geometry_key

    body = SMALL + '[[vary]]\nmodules = ["tail_l", "tail_r"]\nfield = "boom_length"\n'
    body += "values = [0.5, 0.6]\n"
    configs = load_kit(_kit(tmp_path, body)).configurations()
    keys = [geometry_key(c.assembly) for c in configs]
    by_boom = {}
    for c, k in zip(configs, keys, strict=True):
        by_boom.setdefault(c.values["boom_length"], set()).add(k)
    # airspeed and pod mass move no strip: one key per boom length, and the two differ
    assert all(len(v) == 1 for v in by_boom.values()) and len(set(keys)) == 2
    batches = geometry_batches(configs, keys, size=1, cap=4)
    assert sorted(len(b) for b in batches) == [2, 2, 4, 4]  # 6 per geometry, at most 4 a batch
    assert all(len({geometry_key(c.assembly) for c in b}) == 1 for b in batches)
    assert sorted(c.id for b in batches for c in b) == sorted(c.id for c in configs)


def test_balanced_batches_end_small_and_keep_each_item_once():
    from app.sweep import balanced_batches

    # 5 geometries: batches of 6 and 2 (the 48-configuration benchmark's shape, and an odd one)
    batches = [[(g, i) for i in range(6 if g % 2 == 0 else 2)] for g in range(5)]
    out = balanced_batches(batches, workers=2, size=1)
    lengths = [len(b) for b in out]
    assert lengths == [6] + [1] * 16  # largest first; at least the last 2 x 6 items one by one
    assert sorted(x for b in out for x in b) == sorted(x for b in batches for x in b)
    assert all(len({g for g, _ in b}) == 1 for b in out)  # a piece stays in one geometry
    out = balanced_batches([[(0, i) for i in range(20)], [(1, 0)]], workers=2, size=4)
    assert [len(b) for b in out] == [4] * 5 + [1]  # never below the overhead rule's size
    assert balanced_batches([], workers=2, size=1) == []


def test_table_refresh_takes_at_most_its_share_of_the_client():
    from app.sweep import MAX_OVERHEAD, TABLE_REFRESH_S, next_table_refresh

    assert next_table_refresh(100.0, 100.1) == 100.1 + TABLE_REFRESH_S  # a small table
    took = 10.0  # a 100,000-row table
    assert next_table_refresh(100.0, 100.0 + took) == 110.0 + took / MAX_OVERHEAD


def test_a_dead_worker_is_one_line_exit_1_and_the_rows_stay(tmp_path):
    kit_path = _kit(tmp_path, SIX)
    out = tmp_path / "out"
    cmd = _sweep_cli(kit_path, out)
    proc = subprocess.Popen(cmd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list((out / "rows").glob("*.json"))) < 2:
        time.sleep(0.02)
    children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()
    workers = [int(p) for p in children if "spawn_main" in Path(f"/proc/{p}/cmdline").read_text()]
    assert workers, children
    os.kill(workers[0], signal.SIGKILL)  # the worker dies as an out-of-memory kill would
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1
    last = err.strip().splitlines()[-1]
    assert last.startswith("error: a worker process died") and "rerun" in last, err
    assert "Traceback" not in err
    kept = len(list((out / "rows").glob("*.json")))
    assert kept >= 2
    rerun = subprocess.run(cmd, env=ENV, capture_output=True, text=True, check=False)
    assert rerun.returncode == 0 and f"{kept} done already" in rerun.stderr
    assert len(read_csv(out / "results.csv")) == 6


def test_a_first_run_says_the_workers_compile(swept, monkeypatch, tmp_path):
    """On a machine's first run the local workers compile the kernels (about a minute) before
    any result: the sweep says so, found without numba in the client (app.pipeline)."""
    import importlib.machinery
    import importlib.util
    import shutil

    import app.pipeline as pipeline

    assert pipeline.kernels_compiled() is True  # the fixture's workers compiled (or loaded) them
    real_find_spec = importlib.util.find_spec
    fake = importlib.machinery.ModuleSpec("synth", None, is_package=True)
    fake.submodule_search_locations = [str(tmp_path)]  # a tree whose cache is empty
    monkeypatch.setattr(importlib.util, "find_spec", lambda n: fake if n == "synth" else None)
    assert pipeline.kernels_compiled() is False
    monkeypatch.setattr(importlib.util, "find_spec", real_find_spec)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert pipeline.kernels_compiled() is None  # numba's cache elsewhere: cannot tell
    monkeypatch.delenv("NUMBA_CACHE_DIR")

    kit, tmp, _, _ = swept
    out = tmp_path / "again"
    shutil.copytree(tmp / "local", out)
    row = out / "rows" / f"{kit.configurations()[0].id}.json"
    for compiled in (False, True):
        row.unlink()  # one configuration to run again
        said: list[str] = []
        monkeypatch.setattr(pipeline, "kernels_compiled", lambda c=compiled: c)
        run_sweep(kit, out, workers=1, progress=False, log=said.append)
        assert any(pipeline.COMPILING in m for m in said) == (not compiled), said


class _WritesAtTeardown:
    """Writes its file when the interpreter's teardown collects it."""

    def __init__(self, path: str):
        # the functions themselves: module globals may be gone by the time the teardown runs
        self.path, self._open, self._close = path, os.open, os.close
        self._flags = os.O_CREAT | os.O_WRONLY

    def __del__(self):
        self._close(self._open(self.path, self._flags))


def _keep_until_exit(path: str) -> int:
    sys.modules["app.sweep"]._teardown_probe = _WritesAtTeardown(path)
    return os.getpid()


def test_pool_workers_exit_without_the_interpreter_teardown(tmp_path):
    """A pool worker's results are all back before it exits, so the sweep does not wait for
    its teardown (~0.65 s a worker): the worker exits with code 0 and an object it holds is
    never collected."""
    from app.sweep import Engine

    probe = tmp_path / "probe"
    with Engine(None, 1) as engine:
        pid = engine.submit(_keep_until_exit, str(probe))()
        procs = list(engine._pool._processes.values())
    assert pid != os.getpid() and [p.exitcode for p in procs] == [0]
    assert not probe.exists()


def test_local_cluster_workers_exit_without_the_interpreter_teardown(tmp_path):
    """The same for the LocalCluster's workers (they end with the sweep)."""
    from app.sweep import Engine

    probe = tmp_path / "probe"
    with Engine("local", 1) as engine:
        pid = engine.submit(_keep_until_exit, str(probe))()
    assert pid != os.getpid()
    assert not probe.exists()
