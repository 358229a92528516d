"""Plug-in test helpers: the fixture package (tests/fixtures/vlga_plugin_demo) and fake distributions."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

#: A complete third-party package: an expert and a geometry backbone, each one file plus one entry point.
PLUGIN_FIXTURE = Path(__file__).parent / "fixtures" / "vlga_plugin_demo"
#: entry-point group -> the names the fixture package registers there.
PLUGIN_NAMES: dict[str, list[str]] = {
    group: sorted(names)
    for group, names in tomllib.loads((PLUGIN_FIXTURE / "pyproject.toml").read_text())["project"]["entry-points"].items()
}


def write_dist(site: Path, name: str, entry_points: str) -> None:
    """Metadata of an installed distribution ``name`` with ``entry_points`` (entry_points.txt syntax)."""
    info = site / f"{name.replace('-', '_')}-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(entry_points)


def registered(group: str, available: list) -> list[str]:
    """Every name in entry-point ``group``: the installed ones (``available()``) and the fixture package's."""
    return sorted({e.name for e in available} | set(PLUGIN_NAMES[group]))


def activate(request: pytest.FixtureRequest, group: str) -> str:
    """``request.param``; when the fixture package registers that name, it is pip-installed and on the path
    for this test (the ``with_plugin`` fixture)."""
    if request.param in PLUGIN_NAMES[group]:
        request.getfixturevalue("with_plugin")
    return request.param
