"""The import-linter layer contract (pyproject.toml) names every top-level module of vlga."""

import pkgutil
import tomllib
from pathlib import Path

import vlga

ROOT = Path(__file__).parents[1]


def test_every_top_level_module_has_a_layer():
    contracts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    layers = next(c for c in contracts if c["type"] == "layers")["layers"]
    named = {m.strip() for layer in layers for m in layer.split("|")}
    modules = {f"vlga.{m.name}" for m in pkgutil.iter_modules(vlga.__path__)}
    assert modules - named == set(), "modules outside the layer contract (add them to pyproject.toml)"
    assert named - modules == set(), "the layer contract names modules that do not exist"
