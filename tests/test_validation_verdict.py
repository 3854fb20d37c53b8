"""The validation report's verdict (scripts/validation_report.verdict) counts a missing or failed
axis as a miss, and the comparison never turns an unexpected error into a note (so a broken
synthesis cannot make the verdict look better)."""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from app import compare as C

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
from validation_report import verdict  # noqa: E402


def _comparison(cross: dict) -> C.Comparison:
    rows = tuple(C.row(k, 1.0, 1.0) for k in C.KEY_DERIVATIVES)
    return C.Comparison("x", "coupled", rows, (), C.row("static_margin", 0.1, 0.1), cross=cross)


def _results(*crosses):
    return [
        {"asm": SimpleNamespace(name=f"a{i}"), "cmp": {"coupled": _comparison(c)}}
        for i, c in enumerate(crosses)
    ]


MET = {"targets_met": True, "notes": []}


def _gain_line(lines: list[str]) -> str:
    return next(x for x in lines if x.startswith("- Gains designed"))


def test_every_axis_met_counts_the_aircraft():
    lines = verdict(_results({a: MET for a in ("roll", "pitch", "yaw")}))
    assert "**1 of 1**" in _gain_line(lines)


def test_a_missing_axis_is_a_miss():
    lines = verdict(
        _results({"roll": MET, "pitch": MET}, {a: MET for a in ("roll", "pitch", "yaw")})
    )
    line = _gain_line(lines)
    assert "**1 of 2**" in line and "a0: yaw (not designed)" in line


def test_a_failed_axis_is_a_miss_with_its_reason():
    failed = {"targets_met": False, "notes": ["phase margin 30 deg < 60 deg"]}
    lines = verdict(_results({"roll": MET, "pitch": failed, "yaw": MET}))
    line = _gain_line(lines)
    assert "**0 of 1**" in line and "phase margin 30 deg" in line


def test_an_unexpected_synthesis_error_is_not_swallowed(monkeypatch):
    """compare() catches the project's own errors only: a bug in synthesis raises."""
    import synth.design

    def broken(*a, **k):
        raise RuntimeError("bug")

    monkeypatch.setattr(synth.design, "synthesize_result", broken)
    aero = SimpleNamespace(
        derivatives={k: 1.0 for k in C.KEY_DERIVATIVES},
        trim=SimpleNamespace(alpha_deg=2.0, CL=0.5, elevator_deg=-1.0),
        neutral_point_x=0.1,
        static_margin=0.1,
        model="coupled",
        aircraft=SimpleNamespace(name="x"),
    )
    avl = SimpleNamespace(
        derivatives=dict(aero.derivatives),
        trim=aero.trim,
        neutral_point_x=0.1,
        static_margin=0.1,
        to_json=lambda: {},
    )
    with pytest.raises(RuntimeError, match="bug"):
        C.compare(aero, avl)
