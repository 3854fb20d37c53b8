"""The optional extras the suite needs are present in CI (``CI=true``): a missing one fails the
run instead of turning its tests into skips (tests/conftest.py ``optional_missing``)."""

from __future__ import annotations

import importlib.util

import pytest
from conftest import OPTIONAL, in_ci, optional_missing


@pytest.mark.parametrize("name", sorted(OPTIONAL))
def test_optional_extra_present_in_ci(name):
    present = importlib.util.find_spec(OPTIONAL[name].split(".")[0]) is not None
    if in_ci():
        assert present, f"{name} is missing in CI: pip install -e '.[test]'"
    else:
        assert optional_missing(name) == (not present)


def test_the_guard_skips_only_outside_ci(monkeypatch):
    monkeypatch.setitem(OPTIONAL, "nothing", "no_such_module_stripsynth")
    monkeypatch.setenv("CI", "true")
    assert in_ci() and optional_missing("nothing") is False  # in CI: never a skip
    monkeypatch.setenv("CI", "")
    assert not in_ci() and optional_missing("nothing") is True
