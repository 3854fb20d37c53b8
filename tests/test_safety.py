"""The export safety gate (synth.safety) through every way parameters leave the tool: the CLI
``export`` and ``report`` (exit 2, one line per reason, nothing written; ``--force`` writes
both files with one ``# UNSAFE: <reason>`` line per reason at the top), the GUI session's
downloads, and the verdict itself on the reference aircraft."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.cli import main
from app.pipeline import run_pipeline
from geometry.assembly import load_assembly

ROOT = Path(__file__).resolve().parent.parent
AIRCRAFT = ROOT / "assets" / "aircraft"
UNSAFE = ROOT / "tests" / "data" / "unsafe"


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture(scope="module")
def verdicts():
    return {p.stem: run_pipeline(load_assembly(p)).safety for p in sorted(UNSAFE.glob("*.toml"))}


def test_unstable_aircraft_is_refused(verdicts):
    v = verdicts["no_pod"]
    assert not v.safe
    assert any("static margin" in r and "below 2 %" in r for r in v.reasons)


def test_asymmetric_aircraft_is_refused(verdicts):
    v = verdicts["asymmetric"]
    assert not v.safe
    assert any("CG" in r and "centreline" in r for r in v.reasons)
    assert any("rolling moment" in r and "aileron" in r for r in v.reasons)


def test_untrimmable_aircraft_is_refused():
    # the tailless 3-segment wing of the bad-file set cannot trim: no aero, refused
    asm = load_assembly(AIRCRAFT / "3seg_twin.toml")
    from geometry.assembly import set_flight

    slow = set_flight(asm, "airspeed", 4.0)  # too slow to trim inside the airfoil's range
    v = run_pipeline(slow).safety
    assert not v.safe and any("analysis failed" in r for r in v.reasons)


@pytest.mark.parametrize("name", ["3seg_twin", "5seg_twin", "5seg_vtail"])
def test_reference_aircraft_pass(name):
    v = run_pipeline(load_assembly(AIRCRAFT / f"{name}.toml")).safety
    assert v.safe, v.reasons


def test_high_static_margin_warns_not_refuses():
    v = run_pipeline(load_assembly(AIRCRAFT / "5seg_vtail.toml")).safety  # 37 % MAC
    assert v.safe and any("static margin" in w and "above 35 %" in w for w in v.warnings)


@pytest.mark.parametrize("stem", ["no_pod", "asymmetric"])
def test_cli_export_refuses_and_writes_nothing(capsys, tmp_path, stem, verdicts):
    out_p, out_a = tmp_path / "a.params", tmp_path / "a.parm"
    rc, out, err = run(
        capsys, "export", UNSAFE / f"{stem}.toml", "--px4", out_p, "--ardupilot", out_a
    )
    assert rc == 2
    assert not out_p.exists() and not out_a.exists()
    refused = [ln for ln in err.splitlines() if ln.startswith("error: refused: ")]
    assert len(refused) == len(verdicts[stem].reasons)  # one line per reason
    assert "Traceback" not in err and "refused" not in out


def test_cli_force_marks_both_files_unsafe(capsys, tmp_path, verdicts):
    out_p, out_a = tmp_path / "a.params", tmp_path / "a.parm"
    rc, out, err = run(
        capsys,
        "export",
        UNSAFE / "asymmetric.toml",
        "--px4",
        out_p,
        "--ardupilot",
        out_a,
        "--force",
    )
    assert rc == 0
    reasons = verdicts["asymmetric"].reasons
    for p in (out_p, out_a):
        head = p.read_text().splitlines()[: len(reasons)]
        assert head == [f"# UNSAFE: {r}" for r in reasons]
    from synth.export import read_ardupilot, read_px4

    assert "FW_RR_P" in read_px4(out_p) and "RLL_RATE_P" in read_ardupilot(out_a)


def test_cli_reference_export_is_clean(capsys, tmp_path):
    out_p = tmp_path / "a.params"
    rc, out, err = run(capsys, "export", AIRCRAFT / "3seg_twin.toml", "--px4", out_p)
    assert rc == 0 and "UNSAFE" not in out_p.read_text()


def test_report_refuses_parameters_but_writes_the_report(capsys, tmp_path):
    rc, out, err = run(capsys, "report", UNSAFE / "asymmetric.toml", "-o", tmp_path)
    assert rc == 2
    assert (tmp_path / "report.md").exists()
    assert not list(tmp_path.glob("*.params")) and not list(tmp_path.glob("*.parm"))
    assert "Export refused by the safety gate" in (tmp_path / "report.md").read_text()
    assert "error: refused:" in err


def test_session_downloads_are_refused(tmp_path):
    from app.session import Session, SessionError

    s = Session(UNSAFE / "asymmetric.toml", recovery=False)
    try:
        s.wait_idle(120)
        with pytest.raises(SessionError, match="refused"):
            s.export("params")
        with pytest.raises(SessionError, match="refused"):
            s.export("parm")
        assert s.export("toml")  # the assembly itself still downloads
    finally:
        s.close()
