"""Shared fixtures: the shipped reference aircraft."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
AIRCRAFT_DIR = ROOT / "assets" / "aircraft"
REFERENCE = ("3seg_twin", "5seg_twin", "5seg_vtail")


#: Optional extras the suite exercises (pip install -e ".[test]" brings them all).
OPTIONAL = {"optvl": "optvl", "playwright": "playwright.sync_api"}


def in_ci() -> bool:
    """True when running under CI (``CI=true``, as .ci/run sets): optional extras are then
    required, so a missing one fails instead of skipping."""
    return os.environ.get("CI", "").strip().lower() in ("1", "true", "yes")


def optional_missing(name: str) -> bool:
    """Whether the optional extra ``name`` is absent -- a reason to skip only outside CI (in
    CI, tests/test_optional.py fails for it)."""
    import importlib.util

    try:
        present = importlib.util.find_spec(OPTIONAL[name]) is not None
    except ModuleNotFoundError:
        present = False
    return not present and not in_ci()


@pytest.fixture(params=REFERENCE)
def reference_path(request) -> Path:
    """Path of each reference aircraft file in turn."""
    return AIRCRAFT_DIR / f"{request.param}.toml"


@pytest.fixture
def asm3():
    """The default aircraft (3 segments, twin tails), loaded."""
    from geometry.assembly import load_assembly

    return load_assembly(AIRCRAFT_DIR / "3seg_twin.toml")
