"""Shared fixtures: the shipped reference aircraft."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
AIRCRAFT_DIR = ROOT / "assets" / "aircraft"
REFERENCE = ("3seg_twin", "5seg_twin", "5seg_vtail")


@pytest.fixture(params=REFERENCE)
def reference_path(request) -> Path:
    """Path of each reference aircraft file in turn."""
    return AIRCRAFT_DIR / f"{request.param}.toml"


@pytest.fixture
def asm3():
    """The default aircraft (3 segments, twin tails), loaded."""
    from geometry.assembly import load_assembly

    return load_assembly(AIRCRAFT_DIR / "3seg_twin.toml")
