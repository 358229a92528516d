"""Fixtures of the closed-loop tests."""

import sys

import pytest


@pytest.fixture
def without_carla(monkeypatch):
    """Make ``import carla`` fail, as on a machine without the CARLA client (the look-alike control path)."""
    monkeypatch.setitem(sys.modules, "carla", None)
