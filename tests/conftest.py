"""Shared fixtures and helpers: the shipped reference aircraft, the GUI app, warm timings."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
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


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    """The GUI app (default aircraft, recovery in a temporary directory), idle; one a module."""
    from app.recovery import RecoveryStore
    from app.server import create_app

    a = create_app(recovery=RecoveryStore(tmp_path_factory.mktemp("recovery")))
    assert a.wait_idle(120)
    yield a
    a.stop()


def mean_seconds(fn: Callable[[], object], repeat: int) -> float:
    """Mean wall time [s] of ``repeat`` calls of ``fn`` (warm it up first: this times only)."""
    t0 = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - t0) / repeat
